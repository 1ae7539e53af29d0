# @package _global_
# Load capacities (gecko_jax.analyses.regions.capacity) at a margin floor: the largest tool force StickyBot can
# push into a vertical wall 10 cm ahead of its COM against its rear foot angle, with and without the
# tail; the largest payload at the COM and the largest up-slope acceleration against the incline.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: capacity
  kind: capacity
  lateral_internal: true
  angles_deg: {front: 0.0, rear: 90.0}
  capacity:
    floor: 0.1
    tool_point: [0.0, 0.10, 0.0]
    tool_incline_deg: 90.0
    tool_dof: rear
    tool_angles: {start: 0.0, stop: 180.0, step: 15.0}
    payload_point: [0.0, 0.0, 0.0]
    inclines: {start: 0.0, stop: 180.0, step: 15.0}
    highs_checks: 6
