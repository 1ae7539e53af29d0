# A StickyBot-like climber with actuated legs (configs/robot/stickybot_legs.urdf): four legs of three
# revolute joints (hip yaw, hip pitch, knee), 0.176 N m each; the feet sit at Table I's positions and
# the tail at (0, -0.47, -0.02) m at the zero posture, and the whole robot weighs 0.45 kg. Masses and
# torque limits are assumptions stated in the URDF's header. foot_positions, mass and tail_position
# come from the URDF at posture_rad (relative to the COM).
name: stickybot_legs
urdf: stickybot_legs.urdf
feet_links: [fr_foot, fl_foot, rl_foot, rr_foot]  # feet 0..3 as in stickybot.yaml
tail_link: tail_tip
posture_rad: {}  # every joint at 0: the nominal posture
angle_dofs:
  front: {feet: [1, 0], signs: [1, -1]}
  rear: {feet: [2, 3], signs: [1, -1]}
