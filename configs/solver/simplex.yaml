# The exact LP margin d* by the batched primal simplex (gecko_jax.solve._simplex): its vertex to rounding,
# 2x the exact interior point's rate on one core (docs/solver.md, "The simplex"); float64 only, every
# row a margin row (a support tail's hard row is refused).
defaults:
  - exact
  - _self_
method: simplex
