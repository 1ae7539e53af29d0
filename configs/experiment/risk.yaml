# @package _global_
# Random pad strength (gecko_jax.analyses.risk, .committed): StickyBot on the wall, at 110 and at
# 135 deg with F_max ~ N(3 N, spread x 3 N) on every foot: the committed and the adaptive (Monte
# Carlo, 10^5 samples, Wilson 95%) probability that it holds against the spread, the
# chance-constrained margins at eps = 1% and 5%, and the safety factor on F_max a deterministic
# design needs for the same probability.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: risk
  kind: risk
  lateral_internal: false
  angles_deg: {front: 10.0, rear: 180.0}
  risk:
    inclines_deg: [90.0, 110.0, 135.0]
    spreads: [0.0, 0.05, 0.10, 0.15, 0.20, 0.25, 0.30]
    eps: [0.01, 0.05]
    floor: 0.0
    samples: 100000
    highs_checks: 3
    highs_samples: 100
