# @package _global_
# The paper's tail claim in its own terms (Sec. V: "the tail is particularly helpful on steep
# slopes to reduce the necessary adhesive force at the front limbs"), in Fig. 10's setting:
# margin with the tail as a margin row (the paper's numbers), as a support (a hard F_N >= 0 row)
# and without it; and the least adhesion the front feet must supply with and without the tail.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: tail_study
  kind: tail_study
  lateral_internal: false
  angles_deg: {front: 0.0, rear: 0.0}
  tail_study:
    inclines_deg: {start: 0.0, stop: 180.0, step: 1.0}
    front_feet: null   # the feet ahead of the COM: feet 1 and 2
