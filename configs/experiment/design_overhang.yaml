# @package _global_
# Design study: feet (x, y), angles per task, alpha* in [15, 25] and tail y for a wall and overhangs.
experiment:
  name: design_overhang
  kind: design
  design:
    inclines_deg: [90.0, 110.0, 135.0, 180.0]
