# @package _global_
# Fig. 8: vertical wall, front angle 0..90, rear 0..180 at 1 deg, alpha* = 25, F_max = 3.
# An orientation map: the margin over two axes of the general grid (gecko_jax.workflows.sweeps.grid).
defaults:
  - override /adhesion: table1_a25
experiment:
  name: fig8
  kind: orientation_map
  incline_deg: 90.0
  axes:
    front: {start: 0.0, stop: 90.0, step: 1.0}
    rear: {start: 0.0, stop: 180.0, step: 1.0}
  paper_value: 0.51
  paper_text: plateau of maximum margin ~0.51 N (vertical wall)
