# @package _global_
# A 10 x 10-tile pad losing 10% of its tiles at random (200 draws): the capacity kept and the margin
# at 0.8 of the intact capacity, elastic (rigid backing) against shared (tendon).
defaults:
  - override /adhesion: table1_a25
experiment:
  name: tile_loss
  kind: tile_loss
