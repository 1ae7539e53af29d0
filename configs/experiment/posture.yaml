# @package _global_
# The margin against body height (crouch) at 90 and 135 deg, rear feet aligned and reversed: the feet
# stay where the nominal posture puts them, the joints are re-solved by inverse kinematics, the torque
# rows follow the new Jacobians. The tail is taken as compliant (it keeps touching the surface).
defaults:
  - override /robot: stickybot_legs
  - override /adhesion: table1_a25
experiment:
  name: posture
  kind: posture
  rear_dof: rear
  lateral_internal: true
  angles_deg: {front: 0.0}
  actuation:
    pad_f_max: 15.0
    heights: {start: 0.008, stop: 0.032, step: 0.001}
    posture_inclines_deg: [90.0, 135.0]
    highs_checks: 5
