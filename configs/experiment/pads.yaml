# @package _global_
# StickyBot with pad feet of its real toe layout (four 4 cm^2 toes spanning 90 deg, the paper's
# Fig. 2; 16 tiles a foot) against the paper's point feet: the exact margin against incline, rear
# feet aligned and reversed, for the free, elastic and shared load models; the tail a hard support
# row (so that every margin row is an adhesive element's).
defaults:
  - override /adhesion: table1_a25
experiment:
  name: pads
  kind: pads
  angles_deg: {front: 10.0}
