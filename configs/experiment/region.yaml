# @package _global_
# Exact robust support regions (gecko_jax.analyses.regions): the COM positions in the body's x-y plane where
# the margin stays >= a floor, as certified inner and outer polygons, for StickyBot on level ground,
# a wall, an overhang and a ceiling (each incline's best angles at the nominal COM), the hexapod on
# the overhang and StickyBot in a vertical inside corner (non-coplanar); drawn over, and checked
# against, today's grid-based support region.
defaults:
  - override /adhesion: table1_a25
experiment:
  name: region
  kind: region
  lateral_internal: true
  region:
    inclines_deg: [0.0, 90.0, 135.0, 180.0]
    floor: 0.1
    tol: 0.01
    margin_m: 0.15
    angles: best
    best_step_deg: 15.0
    grid_step_m: 0.0125
    other_robots: [hexapod]
    other_incline_deg: 135.0
    corner_deg: 120.0
    highs_directions: 24
