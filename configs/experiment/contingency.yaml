# @package _global_
# Contact loss (gecko_jax.analyses.risk.contingency): StickyBot and the hexapod with every set of
# one and of two contacts removed, against the incline (each incline's best foot angles, intact),
# the worst subset named; and StickyBot's climbing step (Fig. 11's trot on the wall) with each
# holding foot removed at every sample of the cycle.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: contingency
  kind: contingency
  incline_deg: 90.0
  lateral_internal: true
  contingency:
    inclines: {start: 0.0, stop: 180.0, step: 15.0}
    k: [1, 2]
    other_robots: [hexapod]
    angles: best
    best_step_deg: 15.0
    step: true
    highs_checks: 4
