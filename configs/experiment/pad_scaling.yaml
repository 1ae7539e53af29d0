# @package _global_
# Pads, not points (gecko_jax.model.pads): one square pad of Table I tiles (2 mm, F_max in proportion
# to area) under a shear with a pull of 0.2 x the shear, its side from 2 to 200 tiles (4 decades of
# area): the largest load per area for the free, elastic (tile stiffness scatter, log-sd 0.3) and
# shared (tendon) load models, with the power law of each beside Hawkes et al. (2015).
defaults:
  - override /adhesion: table1_a25
experiment:
  name: pad_scaling
  kind: pad_scaling
