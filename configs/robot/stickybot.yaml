# StickyBot, Table I: body frame (x lateral, y fore-aft, z normal), m and kg.
foot_positions:
  - [0.08, 0.14, -0.02]
  - [-0.08, 0.14, -0.02]
  - [-0.08, -0.14, -0.02]
  - [0.08, -0.14, -0.02]
mass: 0.45
tail_position: [0.0, -0.47, -0.02]
