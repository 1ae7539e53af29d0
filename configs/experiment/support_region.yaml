# @package _global_
# Robust support region: the COM positions (relative to the contacts) where the margin stays
# >= 0 and >= a floor, on level ground (the classic support polygon's case), a wall, an
# overhang and a ceiling, with each incline's best angles at the nominal COM.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: support_region
  kind: support_region
  lateral_internal: true
  support_region:
    inclines_deg: [0.0, 90.0, 135.0, 180.0]
    # COM grid: the contacts' extent (feet and tail) plus margin_m on every side, step_m apart;
    # or set com_dx / com_dy: {start, stop, step} (m) yourself.
    margin_m: 0.15
    step_m: 0.0125
    floor: 0.1
    angles: best
    best_step_deg: 15.0
