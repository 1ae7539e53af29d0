"""The JAX barrier solver against the exact HiGHS reference.

Tolerance: at the barrier optimum d* - m/t <= d_t <= d* (the barrier's
duality-gap bound, reported as ``gap_bound``); the solver stops at a Newton
decrement ~1e-11 in float64, so centering error is negligible against it.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gecko_jax as gj
from problems import TABLE_I_25, random_cases

CASES = random_cases(seed=20261213, count=300)


@pytest.fixture(scope="module")
def reference():
    return np.array([
        gj.lp_margin(c.robot, c.adhesion, c.incline_deg, c.angles_deg, lateral_internal=c.lateral_internal)
        for c in CASES
    ])


def _solve_all(dtype):
    return [
        gj.solve_margin(c.robot, c.adhesion, c.incline_deg, c.angles_deg,
                        lateral_internal=c.lateral_internal, dtype=dtype)
        for c in CASES
    ]


def test_random_cases_cover_the_space(reference):
    assert np.all(np.isfinite(reference))
    assert 0.2 < np.mean(reference < 0) < 0.8  # negative margins well represented
    assert {c.robot.n_feet for c in CASES} == {4, 5, 6}
    assert {c.robot.has_tail for c in CASES} == {True, False}
    assert {c.lateral_internal for c in CASES} == {True, False}


def test_float64_matches_lp_within_gap_bound(reference):
    sols = _solve_all(jnp.float64)
    got = np.array([float(s.margin) for s in sols])
    gap = np.array([float(s.gap_bound) for s in sols])
    assert all(bool(s.converged) for s in sols)
    err = got - reference
    # d_t <= d*: the barrier point is strictly feasible for the LP.
    assert err.max() <= 1e-9
    assert np.all(-err <= gap + 1e-9), np.max(-err - gap)
    assert np.abs(err).max() <= 2e-3  # the accuracy target, N
    print(f"float64: max |margin - lp| = {np.abs(err).max():.2e} N over {len(CASES)} cases")


def test_float32_error_measured_and_bounded(reference):
    sols = _solve_all(jnp.float32)
    got = np.array([float(s.margin) for s in sols])
    conv = np.array([bool(s.converged) for s in sols])
    gap = float(sols[0].gap_bound)
    assert not np.any(np.isnan(got)), "float32 must never return NaN"
    err = np.abs(got - reference)
    # Float32 default stops at t = 5e3: gap bound m/t <= 25/5e3 = 5e-3 N for 6 feet
    # with a tail; 5e-4 N more covers float32 rounding of forces of ~10 N.
    assert err[conv].max() <= 25 / 5e3 + 5e-4
    assert conv.mean() >= 0.98, f"float32 converged on {conv.mean():.1%} only"
    print(f"float32: max err {err[conv].max():.2e} N, {np.sum(~conv)} flagged of {len(CASES)}; gap {gap:.1e}")


def test_paper_numbers_from_barrier():
    rb = gj.stickybot()
    d8 = gj.margin(rb, TABLE_I_25, 90.0, gj.stickybot_angles(jnp.array([0.0, 90.0]), jnp.array([90.0, 0.0])))
    # Paper ~0.51 N; exact 0.5112, barrier lower by less than the gap 17/2e4 = 8.5e-4 N.
    np.testing.assert_allclose(np.asarray(d8), 0.5112, atol=1e-3)
    d9 = gj.margin(rb, TABLE_I_25, 180.0, gj.stickybot_angles(0.0, 180.0))
    assert round(float(d9), 3) == 0.097  # paper ~0.1 N


def test_vmap_and_jit_equal_loop():
    rb = gj.stickybot()
    rng = np.random.default_rng(1)
    inc = rng.uniform(0, 180, 7)
    ang = rng.uniform(-180, 180, (7, 4))
    batched = np.asarray(jax.jit(lambda i, a: gj.margin(rb, TABLE_I_25, i, a))(inc, ang))
    looped = np.array([float(gj.margin(rb, TABLE_I_25, inc[k], ang[k])) for k in range(7)])
    vm = np.asarray(jax.vmap(lambda i, a: gj.margin(rb, TABLE_I_25, i, a))(inc, ang))
    np.testing.assert_allclose(batched, looped, rtol=0, atol=1e-12)
    np.testing.assert_allclose(vm, looped, rtol=0, atol=1e-12)


def test_chunked_equals_unchunked():
    rb = gj.stickybot()
    rng = np.random.default_rng(2)
    inc, ang = rng.uniform(0, 180, 50), rng.uniform(-180, 180, (50, 4))
    small = dataclasses.replace(gj.BarrierSettings(), chunk_size=16)
    a = gj.margin(rb, TABLE_I_25, inc, ang, settings=small)
    b = gj.margin(rb, TABLE_I_25, inc, ang)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-12)


def test_broadcasting_and_solution_shapes():
    rb = gj.stickybot()
    sol = gj.solve_margin(rb, TABLE_I_25, jnp.array([[0.0], [90.0], [180.0]]), gj.stickybot_angles(jnp.zeros(5), 0.0))
    assert sol.margin.shape == (3, 5)
    assert sol.forces_body.shape == (3, 5, 4, 3)
    assert sol.forces_foot.shape == (3, 5, 4, 3)
    assert sol.tail_force.shape == (3, 5)
    assert sol.converged.dtype == jnp.bool_


def test_forces_are_equilibrated_and_frame_consistent():
    rb = gj.stickybot()
    sol = gj.solve_margin(rb, TABLE_I_25, 90.0, gj.stickybot_angles(30.0, 120.0))
    grav = 0.45 * 9.81 * np.array([0, -1.0, 0.0])
    total = np.asarray(sol.forces_body).sum(0) + [0, 0, float(sol.tail_force)] + grav
    np.testing.assert_allclose(total, 0, atol=1e-10)
    lp = gj.lp_solve(rb, TABLE_I_25, 90.0, np.asarray(gj.stickybot_angles(30.0, 120.0)))
    A, p = (np.asarray(x) for x in TABLE_I_25.rows())
    dist = (np.asarray(sol.forces_foot) @ A.T - p) / np.linalg.norm(A, axis=1)
    assert dist.min() > float(sol.margin)  # strictly inside: barrier slacks are positive
    assert dist.min() == pytest.approx(lp.margin, abs=float(sol.gap_bound))


def test_too_few_iterations_is_flagged_not_returned_silently():
    rb = gj.stickybot()
    crude = gj.BarrierSettings(t0=1.0, t_final=2e4, stages=2, newton_steps=1, polish_steps=0)
    sol = gj.solve_margin(rb, TABLE_I_25, 90.0, gj.stickybot_angles(0.0, 90.0), settings=crude)
    assert not bool(sol.converged)
    good = gj.solve_margin(rb, TABLE_I_25, 90.0, gj.stickybot_angles(0.0, 90.0))
    assert bool(good.converged)


def test_fast_settings_trade_accuracy_for_steps():
    rb = gj.stickybot()
    ang = gj.stickybot_angles(45.0, 45.0)
    exact = float(gj.lp_margin(rb, TABLE_I_25, 90.0, np.asarray(ang)))
    fast = gj.solve_margin(rb, TABLE_I_25, 90.0, ang, settings=gj.BarrierSettings.fast())
    assert fast.iterations < gj.BarrierSettings().iterations
    assert bool(fast.converged)
    assert 0 <= exact - float(fast.margin) <= float(fast.gap_bound)
