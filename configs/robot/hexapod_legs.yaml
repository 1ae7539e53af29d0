# The hexapod of configs/robot/hexapod.yaml with actuated legs (configs/robot/hexapod_legs.urdf): six
# legs of three revolute joints, 0.176 N m each, 0.65 kg; masses and torque limits are assumptions
# stated in the URDF's header. foot_positions, mass and tail_position come from the URDF.
name: hexapod_legs
urdf: hexapod_legs.urdf
feet_links: [fr_foot, fl_foot, ml_foot, mr_foot, rr_foot, rl_foot]  # feet 0..5 as in hexapod.yaml
tail_link: tail_tip
posture_rad: {}
angle_dofs:
  front: {feet: [1, 0], signs: [1, -1]}
  middle: {feet: [2, 3], signs: [1, -1]}
  rear: {feet: [5, 4], signs: [1, -1]}
