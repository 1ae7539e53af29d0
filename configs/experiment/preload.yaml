# @package _global_
# Fig. 3's preload dependence through the climbing step: alpha* rises with the preload at
# touchdown (15 deg at the light 0.3 N preload, saturating to 25 deg above ~1 N), while the
# preload's push-off must be balanced by the other feet. StickyBot's fig11 step on a wall.
defaults:
  - override /adhesion: table1_a15
experiment:
  name: preload
  kind: preload
  incline_deg: 90.0
  lateral_internal: false
  gait:
    pairs: [[1, 3], [0, 2]]
    stride_hz: 0.5
    stride_length: 0.12       # m: 6 cm/s at 0.5 Hz
    duty_factor: 0.6
    preload: 0.3              # N (replaced by each swept preload)
  preload:
    alpha_full_deg: 25.0
    alpha_light_deg: 15.0
    preload_light: 0.3
    preloads: {start: 0.05, stop: 2.0, step: 0.05}
    dynamic: true
