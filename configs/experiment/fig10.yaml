# @package _global_
# Fig. 10: incline 0..180 at 1 deg, rear aligned / reversed, fore-aft internal forces
# only, with and without the tail.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: fig10
  kind: incline_curves
  inclines: {start: 0.0, stop: 180.0, step: 1.0}
  front_deg: 0.0
  lateral_internal: false
