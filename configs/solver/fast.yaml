# Coarser gap bound (m / 4e3 N) for fewer Newton steps: quick looks at big grids.
defaults:
  - default
  - _self_
t_final: 4000.0
stages: 4
newton_steps: 6
polish_steps: 2
