"""The tail's two formulations, the front-limb adhesion LP (gecko_jax.analyses.demand) and preload-dependent
adhesion through the step (gecko_jax.model.contact.PreloadAdhesion, gait.preload_stride_margin).

References: HiGHS (``reference.lp_solve``, which writes the support tail as a hard row itself, and
``reference.lp_scene``), and central finite differences. Smoothed values lie within the gap bound
m/t below the exact optimum (the barrier's duality-gap bound); exact mode within its 1e-7 N bracket.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import TABLE_I_25

import gecko_jax as gj
from gecko_jax.analyses import demand, gait
from gecko_jax.model import scene
from gecko_jax.model.contact import PreloadAdhesion
from gecko_jax.solve import reference

HIGHS_TOL = 1e-9
EXACT_TOL = 1e-7


def _cases(seed, count):
    rng = np.random.default_rng(seed)
    inc = rng.uniform(0.0, 150.0, count)
    ang = gj.stickybot_angles(
        rng.uniform(-60, 60, count), rng.choice([0.0, 180.0], count) + rng.uniform(-30, 30, count)
    )
    return inc, np.asarray(ang)


@pytest.mark.parametrize("formulation", ["row", pytest.param("support", marks=pytest.mark.full)])
def test_tail_formulations_against_highs(formulation):
    inc, ang = _cases(1, 12)
    rb = gj.stickybot(tail_formulation=formulation)
    sol = gj.solve_margin(rb, TABLE_I_25, inc, ang, lateral_internal=False)
    ex = gj.solve_margin(rb, TABLE_I_25, inc, ang, lateral_internal=False, settings=gj.BarrierSettings.exact())
    ref = gj.lp_margin(rb, TABLE_I_25, inc, ang, lateral_internal=False)
    assert np.all(sol.converged) and np.all(ex.converged)
    assert np.all(np.asarray(sol.margin) <= ref + HIGHS_TOL)
    assert np.all(np.asarray(sol.margin) >= ref - np.asarray(sol.gap_bound) - HIGHS_TOL)
    np.testing.assert_allclose(np.asarray(ex.margin), ref, atol=EXACT_TOL)
    # The scene reference (its own LP from the scene's arrays) agrees with the robot reference.
    sc = scene.from_robot(rb, TABLE_I_25, inc[:3], ang[:3], lateral_internal=False)
    np.testing.assert_allclose(reference.lp_scene_margin(sc), ref[:3], atol=1e-8)


@pytest.mark.full
def test_support_is_looser_than_row_and_equals_no_tail_where_the_tail_is_idle():
    # A hard F_N >= 0 is looser than the margin row F_N >= d when d >= 0, so the support margin is
    # at least the row margin there. (For d < 0 the margin row lets the tail pull by |d|: then
    # the order flips.) Where the support tail carries no force, it is the tailless problem.
    inc, ang = _cases(2, 16)
    ex = gj.BarrierSettings.exact()
    row = gj.solve_margin(gj.stickybot(), TABLE_I_25, inc, ang, lateral_internal=False, settings=ex)
    sup = gj.solve_margin(
        gj.stickybot(tail_formulation="support"), TABLE_I_25, inc, ang, lateral_internal=False, settings=ex
    )
    none = gj.solve_margin(gj.stickybot(tail_position=None), TABLE_I_25, inc, ang, lateral_internal=False, settings=ex)
    pos = np.asarray(row.margin) >= 0
    assert pos.sum() >= 4
    assert np.all(np.asarray(sup.margin)[pos] >= np.asarray(row.margin)[pos] - EXACT_TOL)
    assert np.all(np.asarray(sup.margin) >= np.asarray(none.margin) - EXACT_TOL)  # the tail only adds freedom
    idle = np.abs(np.asarray(sup.tail_force)) < 1e-6
    assert idle.sum() >= 2
    np.testing.assert_allclose(np.asarray(sup.margin)[idle], np.asarray(none.margin)[idle], atol=EXACT_TOL)


@pytest.mark.full
def test_front_adhesion_against_highs_and_gradient():
    inc, ang = _cases(3, 10)
    ex = gj.BarrierSettings.exact()
    for rb in (gj.stickybot(), gj.stickybot(tail_position=None)):
        fa = gj.front_adhesion(rb, TABLE_I_25, inc, ang, lateral_internal=False, settings=ex)
        feasible = (
            np.asarray(
                gj.solve_margin(
                    rb.replace(tail_formulation="support"), TABLE_I_25, inc, ang, lateral_internal=False, settings=ex
                ).upper
            )
            >= 0
        )
        conv = np.asarray(fa.solution.converged)
        # Flagged exactly where no forces satisfy every limit (certified by the margin's upper < 0).
        assert np.all(conv | ~feasible) and np.any(conv)
        for i in np.nonzero(conv)[0]:
            sc = demand.demand_scene(
                scene.from_robot(rb, TABLE_I_25, inc[i], ang[i], lateral_internal=False, tail="support"), (0, 1)
            )
            ref = -reference.lp_scene(sc).margin
            assert abs(float(fa.demand[i]) - ref) <= EXACT_TOL
            assert float(fa.lower[i]) - EXACT_TOL <= ref <= float(fa.upper[i]) + EXACT_TOL
    # Implicit gradient of the smoothed demand with respect to the incline, against central differences.
    rb = gj.stickybot()

    def f(th):
        return gj.front_adhesion(rb, TABLE_I_25, th, gj.stickybot_angles(0.0, 0.0), lateral_internal=False).demand

    g = float(jax.grad(f)(60.0))
    h = 1e-3
    fd = float((f(60.0 + h) - f(60.0 - h)) / (2 * h))
    assert abs(g - fd) <= 1e-5 * max(1.0, abs(fd))
    assert abs(g) > 1e-3


def test_preload_curve_limits():
    m = PreloadAdhesion()
    P = np.array([1e-6, 0.05, 0.3, 3 * m.preload_scale, 1.0, 5.0, 50.0])  # 3 P_c = 0.98 N
    a = np.asarray(m.alpha_deg(P))
    assert a[0] < 1e-3  # no preload, no adhesion
    assert abs(a[2] - 15.0) < 1e-9  # the light anchor
    assert abs(a[3] - 0.95 * 25.0) < 0.02  # 95% of the rise at 3 P_c (0.98 N): "saturates above ~1 N"
    assert abs(a[-1] - 25.0) < 1e-9 and np.all(np.diff(a) > 0)
    with pytest.raises(ValueError, match="alpha_light_deg"):
        PreloadAdhesion(alpha_light_deg=30.0)
    with pytest.raises(ValueError, match="preload must be > 0"):
        m.at(0.0)


@pytest.mark.full
def test_preload_gradient_matches_finite_differences():
    rb = gj.stickybot()
    model = PreloadAdhesion()
    unit = gait.trot_step(rb, preload=1.0, incline_deg=90.0, inertia=False, samples_per_phase=3)

    def f(x):
        return gait.preload_stride_margin(rb, model, unit, x, lateral_internal=False)[0]

    for x in (0.2, 1.2):
        g = float(jax.grad(f)(jnp.asarray(x)))
        h = 1e-4
        fd = float((f(x + h) - f(x - h)) / (2 * h))
        # The barrier solves stop at a decrement of 1e-5 (value error ~1e-10 N): over h = 1e-4 the
        # difference quotient carries ~1e-6 of noise.
        assert abs(g - fd) <= 2e-5 * max(1.0, abs(fd)), (x, g, fd)
    # Light preload: more adhesion helps (d/dP > 0); heavy: the push-off dominates (d/dP < 0).
    assert float(jax.grad(f)(jnp.asarray(0.2))) > 0 > float(jax.grad(f)(jnp.asarray(1.2)))


def test_each_foot_gets_the_surface_of_its_own_preload():
    # Feet 1 and 3 touch down with 0.2 N, feet 2 and 4 with 0.8 N: each stance gets its own alpha*.
    rb = gj.stickybot()
    model = PreloadAdhesion()
    unit = gait.trot_step(rb, preload=1.0, incline_deg=90.0, inertia=False, samples_per_phase=3)
    scale = np.array([0.2, 0.8, 0.2, 0.8])
    step = unit.replace(preload=np.asarray(unit.preload) * scale)
    P = np.asarray(gait.touchdown_preloads(step))
    np.testing.assert_allclose(P, scale)
    _, sol = gait.preload_step_margin(rb, model, step, lateral_internal=False)
    limits = [model.at(float(x)) for x in P]
    gap = np.asarray(sol.gap_bound)
    for k in (int(np.argmin(np.asarray(sol.margin))), 5, 11):
        ref = reference.lp_step_margin(rb, limits, step, k, lateral_internal=False)[0]
        assert ref - gap[k] - 1e-9 <= float(sol.margin[k]) <= ref + 1e-9
    # One surface for all (the light one) gives other margins: the per-foot surfaces are used.
    light = gait.max_margin(rb, model.at(0.2), step, lateral_internal=False)
    assert np.max(np.abs(np.asarray(light.margin) - np.asarray(sol.margin))) > 1e-3
