# A three-contact climber (illustrative): two front feet and one rear foot on the
# centre line, no tail; the smallest layout that balances every load.
# Body frame: x lateral (+ right), y fore-aft (+ up-slope, head), z surface normal; m, kg.
name: tripod
foot_positions:
  - [0.09, 0.12, -0.02]    # 0 front right
  - [-0.09, 0.12, -0.02]   # 1 front left
  - [0.0, -0.16, -0.02]    # 2 rear, centre
mass: 0.35
tail_position: null
angle_dofs:
  front: {feet: [1, 0], signs: [1, -1]}
  rear: {feet: [2]}
