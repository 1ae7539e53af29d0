# @package _global_
# Designs for survival (gecko_jax.analyses.design.optimize_committed): foot positions and angles that
# maximize the committed probability that StickyBot holds at 90, 110 and 135 deg with a 20% spread
# in every foot's F_max, against the max-margin design of the same space (design.optimize) and
# StickyBot itself, each checked by the committed and the adaptive (Monte Carlo) probability and
# the exact margin.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: design_risk
  kind: design_risk
  design:
    lateral_internal: false
    optimize_tail: false
  design_risk:
    inclines_deg: [90.0, 110.0, 135.0]
    spread: 0.2
    margin_steps: 60
    steps: 40
    learning_rate: 0.01
    samples: 100000
