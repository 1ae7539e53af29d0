# @package _global_
# Fig. 10: incline 0..180 at 1 deg, rear feet (experiment.rear_dof) aligned (0) / reversed (180),
# fore-aft internal forces only, with and without the tail: a grid over
# incline_deg x rear {0, 180} x tail {1, 0}.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: fig10
  kind: incline_curves
  axes:
    incline_deg: {start: 0.0, stop: 180.0, step: 1.0}
  rear_dof: rear
  lateral_internal: false
  paper_text: reversed wins on level ground, aligned on steep slopes, aligned fails on overhangs; reversed clings at theta = 110 (20 deg overhang)
