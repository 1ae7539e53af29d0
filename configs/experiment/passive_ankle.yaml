# @package _global_
# Passive ankles (the paper's suggested first step): the rear feet (experiment.rear_dof) turn
# like casters until each foot's T axis lies along its in-plane contact force. Solve-and-align
# to a fixed point per incline from several starts; compare with fixed and optimal rear angles.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: passive_ankle
  kind: passive_ankle
  axes:
    incline_deg: {start: 0.0, stop: 180.0, step: 15.0}
  rear_dof: rear
  lateral_internal: true
  best_step_deg: 5.0   # grid step of the optimal rear angle, deg
  passive_ankle:
    starts: 6
    max_iter: 100
    tol_deg: 1.0e-6
