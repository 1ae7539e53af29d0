# @package _global_
# Fig. 11: one climbing step of StickyBot's front-left foot on a vertical wall, fore-aft
# internal forces only, alpha* = 15 deg (light preload, Sec. IV): max margin vs least
# effort, quasi-static vs at 6 cm/s with a 0.5 Hz stride, and the margin vs stride frequency.
defaults:
  - override /adhesion: table1_a15
experiment:
  name: fig11
  kind: climbing_step
  incline_deg: 90.0
  lateral_internal: false
  gait:
    pairs: [[1, 3], [0, 2]]   # feet 2 (front left) and 4, then 1 and 3 (0-based)
    stride_hz: 0.5
    stride_length: 0.12       # m: 6 cm/s at 0.5 Hz
    duty_factor: 0.6
    preload: 0.3              # N
    floor: 0.1                # N
    speed_hz: {start: 0.25, stop: 2.0, step: 0.05}
