# @package _global_
# Head-down climbing: inclines -180..180 (negative: gravity towards the head), rear feet
# aligned (0), reversed (180) and at their best angle per incline (a grid search).
defaults:
  - override /adhesion: table1_a25
experiment:
  name: head_down
  kind: head_down
  axes:
    incline_deg: {start: -180.0, stop: 180.0, step: 2.0}
  rear_dof: rear
  lateral_internal: false
  best_step_deg: 2.0   # grid step of the best rear angle, deg
