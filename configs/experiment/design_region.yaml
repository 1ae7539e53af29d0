# @package _global_
# Foot positions (within the design envelope and spacing of experiment.design) that maximize the
# robust support region's area on a 135 deg overhang, against StickyBot's Table I layout; foot
# angles at StickyBot's best for that incline, alpha* and the tail as configured.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: design_region
  kind: design_region
  design_region:
    incline_deg: 135.0
    floor: 0.1
    directions: 32
    steps: 60
    learning_rate: 0.004
    best_step_deg: 15.0
