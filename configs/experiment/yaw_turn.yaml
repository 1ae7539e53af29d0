# @package _global_
# A moving StickyBot (gecko_jax.analyses.motion; docs/motion.md): kind 'yaw_turn'. The body's inertia is
# an assumption (a uniform 0.45 kg box, experiment.motion.inertia_box); Table I feet, full 3-D forces.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: yaw_turn
  kind: yaw_turn
  lateral_internal: true
  angles_deg: {front: 0.0, rear: 180.0}
  motion:
    floor: 0.1
