# @package _global_
# Design study over every incline from floor to ceiling in 15 degree steps.
experiment:
  name: design_all_inclines
  kind: design
  design:
    inclines_deg: [0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0, 150.0, 165.0, 180.0]
