# Table I foot, alpha* = 15 deg (light preload while climbing, Sec. IV).
mu: 1.0
alpha_deg: 15.0
f_max: 3.0  # N
