# @package _global_
# Sec. II: a DPS patch's failure forces (synthetic stand-in for the 4-hour test, or a CSV via
# experiment.limit_surface.csv=path), the Eq. 1 fit, and the 4-toe foot by Minkowski sum.
experiment:
  name: limit_surface
  kind: limit_surface
  limit_surface:
    patch_mu: 0.75
    patch_alpha_deg: 25.0
    patch_f_max: 7.0
    paths: 300
    repeats: 3
    noise: 0.04
    toe_angles_deg: [-45.0, -15.0, 15.0, 45.0]   # toes span 90 deg (Fig. 2)
