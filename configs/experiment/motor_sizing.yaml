# @package _global_
# The least motor mass (0.051 kg per N m of effort limit: a 9 g micro servo per 0.176 N m) keeping the
# worst-case margin >= 0.5 N over five inclines with the rear feet reversed: Adam on log tau_max through
# the smoothed margin's gradient, certified with the exact margin and HiGHS, against HiGHS' global optimum
# (the margin is concave in the limits, so the design problem is one LP); and d margin / d tau_max per
# joint at the URDF's limits (which motor to upgrade first).
defaults:
  - override /robot: stickybot_legs
  - override /adhesion: table1_a25
experiment:
  name: motor_sizing
  kind: motor_sizing
  rear_dof: rear
  lateral_internal: true
  angles_deg: {front: 0.0}
  actuation:
    pad_f_max: 15.0
    sizing_inclines_deg: [0.0, 45.0, 90.0, 135.0, 180.0]
    sizing_rear_deg: 180.0
    sizing_floor: 0.5
    motor_mass_per_Nm: 0.051
    steps: 600
    learning_rate: 0.02
    penalty: 50.0
    highs_checks: 5
