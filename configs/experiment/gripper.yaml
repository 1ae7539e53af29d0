# @package _global_
# Two opposed pads on the faces of a 10 mm plate (an edge): the largest pull-out force and moments,
# adhesive (Table I) and microspine tiles, each load model against two point jaws of the same adhesive.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: gripper
  kind: gripper
