# @package _global_
# Fig. 9: inverted surface, front and rear angles over -180..180 at 2 deg.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: fig9
  kind: orientation_map
  incline_deg: 180.0
  axes:
    front: {start: -180.0, stop: 180.0, step: 2.0}
    rear: {start: -180.0, stop: 180.0, step: 2.0}
  paper_value: 0.1
  paper_text: optimum ~0.1 N on an inverted surface, feet in opposition
