# @package _global_
# Terrain (issue: any terrain): StickyBot's feet on their own surfaces (gecko_jax.model.terrain), lateral
# internal forces, adhesive feet (Table I, mu 1, alpha* 25 deg, F_max 3 N, a 3 N normal cap)
# against microspine toes (Asbeck et al. 2006; beta 15 deg, gamma 20 deg, 3 N). A foot's model can
# be changed alone: +experiment.terrain.contacts.foot3={model: microspine}.
experiment:
  name: rough
  kind: rough
  lateral_internal: true
  terrain:
    feet: {model: directional_adhesion, mu: 1.0, alpha_deg: 25.0, f_max: 3.0, fn_max: 3.0}
    compare: {model: microspine, beta_deg: 15.0, gamma_deg: 20.0, f_max: 3.0, fn_max: 3.0}
    tail: {model: unilateral, fn_max: null}
    cone_deg: [0.0, 10.0, 20.0, 30.0, 40.0]
    samples: 1000
    cases_written: 20
