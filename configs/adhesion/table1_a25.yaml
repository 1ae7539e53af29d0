# Table I foot, alpha* = 25 deg (full preload; Figs. 8, 9).
mu: 1.0
alpha_deg: 25.0
f_max: 3.0  # N
