# StickyBot, Table I: body frame (x lateral, y fore-aft, z normal), m and kg.
# Feet 0, 1 front (right, left), 2, 3 rear (left, right); 0-based here, phi_1..phi_4 in the paper.
name: stickybot
foot_positions:
  - [0.08, 0.14, -0.02]
  - [-0.08, 0.14, -0.02]
  - [-0.08, -0.14, -0.02]
  - [0.08, -0.14, -0.02]
mass: 0.45
tail_position: [0.0, -0.47, -0.02]
# Angle parameterization: mirrored pairs, phi_2 = front = -phi_1, phi_3 = rear = -phi_4 (model.md).
angle_dofs:
  front: {feet: [1, 0], signs: [1, -1]}
  rear: {feet: [2, 3], signs: [1, -1]}
