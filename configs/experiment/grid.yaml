# @package _global_
# A general grid: any named axes (incline_deg, the robot's angle DOFs, com_dx, com_dy, mass,
# mu, alpha_deg, f_max, tail, lateral_internal). Writes grid.npz (one array per axis, margin,
# converged, lower, upper) and grid.png. Example: margin over incline x friction.
#   gecko-sweep experiment=grid '+experiment.axes.mass={values:[0.3,0.45,0.6]}'
defaults:
  - override /adhesion: table1_a25
experiment:
  name: grid
  kind: grid
  axes:
    incline_deg: {start: 0.0, stop: 180.0, step: 5.0}
    mu: {values: [0.25, 0.5, 0.75, 1.0, 1.5]}
