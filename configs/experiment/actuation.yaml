# @package _global_
# Fig. 10 with joint-torque limits in place of F_max (gecko_jax.model.legs): StickyBot-like legs from URDF
# (three revolute joints each, 0.176 N m), pads capped at their own 15 N, margin against incline with
# the rear feet aligned and reversed, beside the paper's F_max = 3 N model on the same geometry; and
# which joint limits the margin at each incline. Lateral internal forces: the legs' hips and knees
# can push sideways (the paper's Fig. 10 is fore-aft only: experiment.lateral_internal=false).
defaults:
  - override /robot: stickybot_legs
  - override /adhesion: table1_a25
experiment:
  name: actuation
  kind: actuation
  rear_dof: rear
  lateral_internal: true
  angles_deg: {front: 0.0}
  actuation:
    pad_f_max: 15.0
    inclines: {start: 0.0, stop: 180.0, step: 2.0}
    case_every_deg: 15.0
    highs_checks: 8
