# Coarser gap bound (m / 4e3 N), fewer iterations: quick looks at big grids.
defaults:
  - default
  - _self_
t_final: 4000.0
