# A six-legged climber (illustrative, not a published robot): StickyBot's width and
# mass scaled up, three mirrored leg pairs 0.13 m apart, and a tail.
# Body frame: x lateral (+ right), y fore-aft (+ up-slope, head), z surface normal; m, kg.
name: hexapod
foot_positions:
  - [0.09, 0.13, -0.02]    # 0 front right
  - [-0.09, 0.13, -0.02]   # 1 front left
  - [-0.11, 0.0, -0.02]    # 2 middle left
  - [0.11, 0.0, -0.02]     # 3 middle right
  - [0.09, -0.13, -0.02]   # 4 rear right
  - [-0.09, -0.13, -0.02]  # 5 rear left
mass: 0.65
tail_position: [0.0, -0.45, -0.02]
# Each DOF turns a left-right pair in mirror image (like StickyBot's): the
# listed feet take +angle / -angle by their signs.
angle_dofs:
  front: {feet: [1, 0], signs: [1, -1]}
  middle: {feet: [2, 3], signs: [1, -1]}
  rear: {feet: [5, 4], signs: [1, -1]}
