# @package _global_
# Fig. 10 with an active tail (the paper's future work): at each incline the tail is engaged
# or lifted, whichever gives the larger margin.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: active_tail
  kind: active_tail
  axes:
    incline_deg: {start: 0.0, stop: 180.0, step: 1.0}
  rear_dof: rear
  lateral_internal: false
