# The exact LP margin d* (certified to 1e-7 N); float64 only. Not differentiable in the forces.
defaults:
  - default
  - _self_
t_final: .inf
