"""The JAX solver against the exact HiGHS reference (scipy ``linprog``), on one shared problem definition.

Tolerances, from the solver's own guarantees:

* the bracket ``lower <= d* <= upper`` holds by weak duality for every point
  (float64: converged or not; float32: converged), up to rounding of the
  problem data: the test allows ``256 eps (1 + m g + F_max) cond(W)`` N (see
  :func:`allowance`);
* a smoothed point flagged converged certifies ``d* - bracket_tol <= margin <= d*``
  with ``bracket_tol = 1.125 m / t_final`` + the allowance (at the exact barrier
  optimum the gap is ``m / t_final``, the classic duality-gap bound);
* an exact-mode point flagged converged has ``upper - lower <= 1e-7`` N + the allowance.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    TABLE_I_25,
    allowance,
    fuzz_cases,
    grouped_scenes,
    hard_fuzz_cases,
    random_cases,
    solve_cases,
    stack_cases,
    structure,
)

import gecko_jax as gj

FUZZ = fuzz_cases(seed=20261213, count=2000)


def _reference(cases):
    return np.array(
        [
            gj.lp_margin(c.robot, c.adhesion, c.incline_deg, c.angles_deg, lateral_internal=c.lateral_internal)
            for c in cases
        ]
    )


@pytest.fixture(scope="module")
def fuzz_reference():
    return _reference(FUZZ)


def check_fuzz(cases, ref, dtype, settings=None, max_flagged=0.01):
    sol = solve_cases(cases, dtype, settings)
    allow = allowance(cases, dtype)
    conv = sol["converged"]
    outside = (sol["lower"] > ref + allow) | (sol["upper"] < ref - allow)
    if dtype == jnp.float64:
        assert not np.any(outside), f"{outside.sum()} points outside their certified bracket (any flag)"
    # float32: the bracket is certified for the problem as rounded to float32;
    # far from convergence that can differ from d* by more than the allowance.
    assert not np.any(outside & conv), f"{np.sum(outside & conv)} converged points outside their bracket"
    print(f"outside the bracket by more than the allowance: {outside.sum()} (flagged points only)")
    if settings is not None and settings.is_exact:
        tol = 1e-7 + allow
    else:
        tol = 1.125 * sol["gap_bound"] + allow
    err = sol["margin"] - ref
    wrong = conv & ((err > allow) | (-err > tol))
    assert not np.any(wrong), f"{wrong.sum()} converged points off by more than their tolerance"
    assert not np.any(np.isfinite(sol["margin"][~conv])), "a flagged point must return NaN"
    flagged = 1 - conv.mean()
    mode = "exact" if settings is not None and settings.is_exact else "smoothed"
    print(
        f"{jnp.dtype(dtype).name} {mode}: {len(cases)} fuzz cases, flagged {flagged:.2%}, max |margin - lp| "
        f"(converged) {np.abs(err[conv]).max():.2e} N, iterations mean {sol['iterations'].mean():.1f} "
        f"max {sol['iterations'].max():.0f}"
    )
    assert flagged <= max_flagged, f"flagged {flagged:.2%} > {max_flagged:.2%}"
    return sol


@pytest.mark.full
def test_fuzz_cases_cover_the_distribution(fuzz_reference):
    assert np.all(np.isfinite(fuzz_reference))
    assert 0.2 < np.mean(fuzz_reference < 0) < 0.8
    assert {c.robot.n_feet for c in FUZZ} == set(range(3, 9))
    assert {c.robot.has_tail for c in FUZZ} == {True, False}
    assert {c.lateral_internal for c in FUZZ} == {True, False}
    masses = [float(c.robot.mass) for c in FUZZ]
    assert min(masses) < 0.1 and max(masses) > 15


@pytest.mark.full
def test_fuzz_float64_smoothed(fuzz_reference):
    # Target: zero wrong-and-unflagged; flagged well under 1% (measured 0.00%).
    check_fuzz(FUZZ, fuzz_reference, jnp.float64, max_flagged=0.005)


@pytest.mark.full
def test_fuzz_float32_smoothed(fuzz_reference):
    # Measured 0.50% flagged (0.80% before the saturated certificate and the
    # 80-iteration cap; heavy robots: forces ~200 N against slacks ~1e-3 N
    # leave float32 a few ulps).
    check_fuzz(FUZZ, fuzz_reference, jnp.float32, max_flagged=0.01)


@pytest.mark.slow
def test_fuzz_float64_exact(fuzz_reference):
    sol = check_fuzz(FUZZ[:500], fuzz_reference[:500], jnp.float64, gj.BarrierSettings.exact(), max_flagged=0.01)
    assert np.nanmax(np.abs(sol["margin"] - fuzz_reference[:500])) <= 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_fuzz_ten_thousand(dtype):
    cases = fuzz_cases(seed=7, count=10_000)
    check_fuzz(cases, _reference(cases), dtype, max_flagged=0.005 if dtype == jnp.float64 else 0.01)


@pytest.mark.full
def test_bracket_holds_before_convergence():
    # Weak duality does not need convergence: every iterate's bracket holds.
    rb = gj.stickybot()
    rng = np.random.default_rng(4)
    inc, ang = rng.uniform(0, 180, 40), rng.uniform(-180, 180, (40, 4))
    ref = gj.lp_margin(rb, TABLE_I_25, inc, ang)
    for it in (2, 4, 6):
        sol = gj.solve_margin(rb, TABLE_I_25, inc, ang, settings=gj.BarrierSettings(max_iter=it))
        lo, up, conv = np.asarray(sol.lower), np.asarray(sol.upper), np.asarray(sol.converged)
        assert np.all(lo <= ref + 1e-12) and np.all(up >= ref - 1e-12)
        assert np.all(np.isnan(np.asarray(sol.margin)[~conv]))
        if it == 2:
            assert not conv.any()


@pytest.mark.full
def test_too_few_iterations_is_flagged_not_returned_silently():
    rb = gj.stickybot()
    ang = gj.stickybot_angles(0.0, 90.0)
    crude = gj.solve_margin(rb, TABLE_I_25, 90.0, ang, settings=gj.BarrierSettings(max_iter=2))
    assert not bool(crude.converged) and np.isnan(float(crude.margin))
    assert np.isfinite(float(crude.lower))  # diagnostics stay for inspection
    good = gj.solve_margin(rb, TABLE_I_25, 90.0, ang)
    assert bool(good.converged) and 5 <= int(good.iterations) <= 15


def test_exact_mode_matches_highs():
    rb = gj.stickybot()
    rng = np.random.default_rng(5)
    inc, ang = rng.uniform(0, 180, 200), rng.uniform(-180, 180, (200, 4))
    for lat in (True, False):
        ref = gj.lp_margin(rb, TABLE_I_25, inc, ang, lateral_internal=lat)
        sol = gj.solve_margin(rb, TABLE_I_25, inc, ang, lateral_internal=lat, settings=gj.BarrierSettings.exact())
        assert np.all(np.asarray(sol.converged))
        np.testing.assert_allclose(np.asarray(sol.margin), ref, atol=1e-7)
        assert np.all(np.asarray(sol.upper) - np.asarray(sol.lower) <= 1e-7 + 1e-12)


@pytest.mark.full
def test_free_force_directions_solve_to_highs():
    # Only F_N >= 0 per foot: tangential and lateral forces are free. The
    # Newton systems are singular there; the solve must still reach HiGHS'
    # value (or flag), never a silent wrong number.
    rb = gj.stickybot()
    free = gj.PolyhedralLimit(np.array([[0.0, 0.0, 1.0]]), np.zeros(1))
    rng = np.random.default_rng(6)
    inc, ang = rng.uniform(0, 180, 30), rng.uniform(-180, 180, (30, 4))
    for lat in (True, False):
        ref = gj.lp_margin(rb, free, inc, ang, lateral_internal=lat)
        for settings in (None, gj.BarrierSettings.exact()):
            sol = gj.solve_margin(rb, free, inc, ang, lateral_internal=lat, settings=settings)
            conv = np.asarray(sol.converged)
            assert conv.mean() >= 0.9, (lat, settings, conv.mean())
            tol = 1e-7 if settings is not None else float(sol.gap_bound.max()) * 1.125
            assert np.all(np.abs(np.asarray(sol.margin)[conv] - ref[conv]) <= tol + 1e-9)
            assert np.all(np.asarray(sol.lower) <= ref + 1e-9) and np.all(np.asarray(sol.upper) >= ref - 1e-9)


def test_paper_numbers_from_barrier():
    rb = gj.stickybot()
    d8 = gj.margin(rb, TABLE_I_25, 90.0, gj.stickybot_angles(jnp.array([0.0, 90.0]), jnp.array([90.0, 0.0])))
    # Paper ~0.51 N; exact 0.5112, barrier lower by less than the gap 17/2e4 = 8.5e-4 N.
    np.testing.assert_allclose(np.asarray(d8), 0.5112, atol=1e-3)
    d9 = gj.margin(rb, TABLE_I_25, 180.0, gj.stickybot_angles(0.0, 180.0))
    assert round(float(d9), 3) == 0.097  # paper ~0.1 N
    exact = gj.margin(rb, TABLE_I_25, 90.0, gj.stickybot_angles(0.0, 90.0), settings=gj.BarrierSettings.exact())
    assert float(exact) == pytest.approx(0.5112434569536828, abs=1e-7)  # HiGHS


@pytest.mark.full
def test_per_point_convergence_freezes_finished_points():
    rb = gj.stickybot()
    rng = np.random.default_rng(7)
    inc, ang = rng.uniform(0, 180, 64), rng.uniform(-180, 180, (64, 4))
    sol = gj.solve_margin(rb, TABLE_I_25, inc, ang)
    its = np.asarray(sol.iterations)
    assert its.min() < its.max()  # points stop on their own test
    easy = int(np.argmin(its))
    alone = gj.solve_margin(rb, TABLE_I_25, inc[easy], ang[easy])
    assert int(alone.iterations) == its[easy]
    assert float(alone.margin) == pytest.approx(float(sol.margin[easy]), abs=1e-14)


@pytest.mark.full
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


@pytest.mark.full
def test_vmap_over_robots_equals_loop():
    cases = [c for c in random_cases(seed=8, count=60) if structure(c) == (5, True, True)][:6]
    rb, ad, inc, ang = stack_cases(cases)
    vm = np.asarray(jax.vmap(lambda r, a, i, g: gj.margin(r, a, i, g))(rb, ad, inc, ang))
    looped = np.array([float(gj.margin(c.robot, c.adhesion, c.incline_deg, c.angles_deg)) for c in cases])
    np.testing.assert_allclose(vm, looped, rtol=0, atol=1e-10)


@pytest.mark.full
def test_chunked_equals_unchunked():
    rb = gj.stickybot()
    rng = np.random.default_rng(2)
    inc, ang = rng.uniform(0, 180, 50), rng.uniform(-180, 180, (50, 4))
    a = gj.margin(rb, TABLE_I_25, inc, ang, schedule=gj.Schedule(loop_points=16))
    b = gj.margin(rb, TABLE_I_25, inc, ang)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-12)


def _solutions_equal(a, b):
    for f in dataclasses.fields(a):
        x, y = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        assert np.array_equal(x, y, equal_nan=True), f.name


@pytest.mark.parametrize(
    "kind",
    [
        "margin rows",
        pytest.param("exact", marks=pytest.mark.full),
        pytest.param("hard rows", marks=pytest.mark.full),
        pytest.param("per-point basis", marks=pytest.mark.full),
        pytest.param("groups", marks=pytest.mark.full),
    ],
)
def test_pool_refill_equals_the_chunk_by_chunk_solve(kind, monkeypatch):
    """A batch of several chunks runs in one pool of ``loop_points`` slots (``refill=True``,
    opt-in), a stopped point's slot taking the next point. Law: every point takes the
    same steps from the same start as in its own chunk, so the pool equals the chunk-by-chunk
    solve (``refill=False``, the default, each chunk's ``while_loop`` on its own) bit for bit: margins,
    brackets, forces, iterations and flags, and the implicit gradient (for the default tier's
    kind, margin rows, in :func:`test_pool_refill_gradient_equals_the_chunk_by_chunk_gradient`,
    full tier: two gradient programs). Chunks of 16 points
    (2 slots refilled at a time) over 300 points (past LATENCY_BATCH, whose calls keep their
    chunks) cover refills, a padded last chunk and slots left empty at the end. "groups":
    chunks of 8 points (38 of them) in pools of at most 16 chunks (``POOL_CHUNKS``), so three
    groups of 13, the last chunk padded whole; its chunk size is this test's alone, so its
    compilation sees the patched constant."""
    from gecko_jax import solve as solver
    from gecko_jax.solve import _schedule

    rng = np.random.default_rng(5)
    n = solver.LATENCY_BATCH + 44
    inc, ang = rng.uniform(0, 180, n), rng.uniform(-180, 180, (n, 4))
    base = gj.BarrierSettings.exact() if kind == "exact" else gj.BarrierSettings()
    size = 16
    if kind == "groups":
        monkeypatch.setattr(_schedule, "POOL_CHUNKS", 16)
        size = 8
    pool, chunks = (gj.Schedule(loop_points=size, refill=r) for r in (True, False))
    if kind == "per-point basis":
        cases = [c for c in random_cases(seed=12, count=4000) if structure(c) == (4, True, True)]
        _, batch = grouped_scenes(cases[:n])[0]
        assert gj.model.scene.batch_shape(batch)[0] > solver.LATENCY_BATCH
        a, b = (gj.solve_scene(batch, settings=base, schedule=s) for s in (pool, chunks))
        _solutions_equal(a, b)
        assert int(np.max(np.asarray(a.iterations))) > int(np.min(np.asarray(a.iterations)))
        return
    rb = gj.stickybot(tail_formulation="support") if kind == "hard rows" else gj.stickybot()
    a, b = (gj.solve_margin(rb, TABLE_I_25, inc, ang, settings=base, schedule=s) for s in (pool, chunks))
    _solutions_equal(a, b)
    assert int(np.sum(np.asarray(a.converged))) > 0.9 * n
    if kind != "margin rows":
        _pool_gradient_equals_the_chunks(rb, inc, ang, pool, chunks, base)


def _pool_gradient_equals_the_chunks(rb, inc, ang, pool, chunks, settings=None):
    def total(angles, schedule):
        return jnp.sum(jnp.nan_to_num(gj.margin(rb, TABLE_I_25, inc, angles, settings=settings, schedule=schedule)))

    grads = [np.asarray(jax.jit(jax.grad(total), static_argnums=1)(jnp.asarray(ang), s)) for s in (pool, chunks)]
    assert np.any(grads[0] != 0.0)
    np.testing.assert_array_equal(grads[0], grads[1])


@pytest.mark.full
def test_pool_refill_gradient_equals_the_chunk_by_chunk_gradient():
    """The implicit gradient through a pool (``refill=True``) equals the chunk-by-chunk one bit
    for bit (the law of :func:`test_pool_refill_equals_the_chunk_by_chunk_solve`, whose other
    kinds check it too; all in the full tier). Two gradient programs of 300 StickyBot points
    (15-20 s of compilation each in a slow hour), so the default tier checks the pool's values
    and leaves its gradient here."""
    from gecko_jax import solve as solver

    rng = np.random.default_rng(5)
    n = solver.LATENCY_BATCH + 44
    inc, ang = rng.uniform(0, 180, n), rng.uniform(-180, 180, (n, 4))
    pool, chunks = (gj.Schedule(loop_points=16, refill=r) for r in (True, False))
    _pool_gradient_equals_the_chunks(gj.stickybot(), inc, ang, pool, chunks)


@pytest.mark.parametrize("size", [1, 200, 481, 482, 2048, 40_000, 100_003])
def test_cache_sized_chunks_cover_the_batch_evenly(size):
    """``chunk_points`` with ``loop_points=None`` (CPU): chunks of at most CHUNK_ELEMENTS
    elements of B (StickyBot: 17 rows x 8 unknowns = 481 points, plus the rounding to 8),
    equal, covering the batch, and padded by fewer than 8 points a chunk; one chunk
    (unpadded) when the batch fits; a set ``Schedule.loop_points`` is taken as it is."""
    from gecko_jax import solve as solver
    from gecko_jax.model import scene

    structure = scene.from_robot(gj.stickybot(), TABLE_I_25, 90.0, np.zeros(4)).structure()
    assert (structure.n_rows, structure.n_unknowns - len(structure.wrench_rows) + 1) == (17, 8)
    target = solver.CHUNK_ELEMENTS // (17 * 8)
    chunk = solver.chunk_points(size, structure, gj.BarrierSettings())
    n_chunks = -(-size // chunk)
    if size <= target:
        assert chunk == size
    else:
        assert chunk % 8 == 0 and chunk <= target + 8 and n_chunks * chunk - size < 8 * n_chunks
    assert solver.chunk_points(size, structure, gj.BarrierSettings(), schedule=gj.Schedule(loop_points=300)) == 300


def test_latency_and_throughput_paths_agree():
    """Batches up to LATENCY_BATCH points take the kernel's loops and sums and a
    compilation for latency; larger ones the unrolled kernel. Reference: the
    throughput path on the same points (padded past the threshold). Tolerance:
    the same arithmetic in another order, so float64 rounding only: 1e-12 N on
    margins below 1 N (measured 9e-15 N on 400 fuzz cases); 1e-10 N on uppers, a
    dual point projected through the factor, whose rounding is cond(B^T D B) times
    larger near an exact vertex (measured 2.4e-11 N on the same cases)."""
    from gecko_jax import solve as solver

    rb = gj.stickybot()
    rng = np.random.default_rng(21)
    n = 40
    inc, ang = rng.uniform(-180, 180, n), rng.uniform(-180, 180, (n, 4))
    big = solver.LATENCY_BATCH + 1
    pad_inc = np.concatenate([inc, np.full(big - n, 90.0)])
    pad_ang = np.concatenate([ang, np.zeros((big - n, 4))])
    for settings in (None, gj.BarrierSettings.exact()):
        small = gj.solve_margin(rb, TABLE_I_25, inc, ang, settings=settings)
        large = gj.solve_margin(rb, TABLE_I_25, pad_inc, pad_ang, settings=settings)
        assert bool(np.all(small.converged)) and bool(np.all(large.converged[:n]))
        np.testing.assert_allclose(np.asarray(small.margin), np.asarray(large.margin[:n]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(small.upper), np.asarray(large.upper[:n]), rtol=0, atol=1e-10)
        np.testing.assert_array_equal(np.asarray(small.iterations), np.asarray(large.iterations[:n]))


#: Feet (x, y) on an ellipse, 2 cm below the body: 6 and 8 feet with a tail.
_RING = {
    n: np.stack([0.11 * np.cos(a), 0.14 * np.sin(a), np.full(n, -0.02)], 1)
    for n, a in ((n, np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.3) for n in (6, 8))
}


@pytest.mark.full
@pytest.mark.parametrize(("n_feet", "lateral"), [(6, True), (8, False)])
def test_a_structure_past_unroll_max_against_highs_on_both_paths(n_feet, lateral):
    """A robot whose Newton system is larger than ``dense.UNROLL_MAX`` (6 feet and a tail with
    lateral internal forces: 14 unknowns; 8 feet and a tail without: 13) takes the column-loop
    factor: on a large batch with substitution solves, on the latency path with its inverse.
    Reference: HiGHS on every one of 300 random poses (past ``LATENCY_BATCH``), and the latency
    path on 40 of them. Tolerances: exact mode 1e-7 N plus :func:`allowance` (as the fuzz);
    smoothed mode below HiGHS by at most its duality-gap bound (1.125x for the stopping rule)
    plus the allowance, above by the allowance alone; the two paths 1e-12 N (one arithmetic
    in another order, float64 rounding; measured 2.8e-16 N on the hexapod)."""
    from helpers import Case

    from gecko_jax import solve as solver
    from gecko_jax.model import scene
    from gecko_jax.numerics import dense

    rng = np.random.default_rng(33)
    rb = gj.Robot(_RING[n_feet], 0.65, np.array([0.0, -0.45, -0.02]))
    n = solver.LATENCY_BATCH + 44
    inc, ang = rng.uniform(0, 180, n), rng.uniform(-180, 180, (n, n_feet))
    st = scene.from_robot(rb, TABLE_I_25, 90.0, ang[0], lateral_internal=lateral).structure()
    assert st.n_unknowns - len(st.wrench_rows) + 1 > dense.UNROLL_MAX
    ref = gj.lp_margin(rb, TABLE_I_25, inc, ang, lateral_internal=lateral)
    allow = float(allowance([Case(rb, TABLE_I_25, 0.0, ang[0], lateral)], jnp.float64)[0])
    for settings in (None, gj.BarrierSettings.exact()):
        sol = gj.solve_margin(rb, TABLE_I_25, inc, ang, lateral_internal=lateral, settings=settings)
        margin = np.asarray(sol.margin)
        assert np.all(np.asarray(sol.converged))
        assert np.all(np.asarray(sol.lower) <= ref + allow) and np.all(np.asarray(sol.upper) >= ref - allow)
        err = margin - ref
        below = 1e-7 + allow if settings is not None else 1.125 * np.asarray(sol.gap_bound) + allow
        assert np.all(err <= allow) and np.all(-err <= below), np.abs(err).max()
        small = gj.solve_margin(rb, TABLE_I_25, inc[:40], ang[:40], lateral_internal=lateral, settings=settings)
        np.testing.assert_allclose(np.asarray(small.margin), margin[:40], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(np.asarray(small.iterations), np.asarray(sol.iterations[:40]))


def test_an_xla_that_refuses_the_latency_options_compiles_without_them(monkeypatch):
    """The latency options are not probed in advance: an XLA without one (an older jaxlib)
    refuses it on the first compilation, which is then compiled again with the defaults and
    every later one takes them. Reference: the same function jitted plainly (bit for bit)."""
    from gecko_jax.solve import _compile

    monkeypatch.setattr(_compile, "LATENCY_OPTIONS", dict(_compile.LATENCY_OPTIONS, xla_cpu_no_such_option=True))
    monkeypatch.setattr(_compile, "_OPTIONS_REFUSED", [])

    def f(x):
        return jnp.sin(x) * 3.0 + 1.0

    x = np.linspace(0.0, 1.0, 5)
    fast = _compile.latency_jit(f)
    np.testing.assert_array_equal(np.asarray(fast(x)), np.asarray(jax.jit(f)(x)))
    if jax.default_backend() == "cpu":
        assert _compile._OPTIONS_REFUSED and "xla_cpu_no_such_option" in _compile._OPTIONS_REFUSED[0]
    assert _compile.latency_options() == {}
    # A genuine error is not taken for a refusal.
    with pytest.raises(TypeError):
        _compile.latency_jit(lambda x: x + "a")(x)


@pytest.mark.parametrize("lateral", [True, False])
@pytest.mark.parametrize("tail", [True, False])
def test_latency_host_basis_spans_the_scenes_equilibrium_nullspace(lateral, tail):
    """A latency call takes its basis from numpy on the host (analyses.margin._prepare_robot, from
    statics.equilibrium_matrix); the solve uses it on the scene's own equilibrium matrix
    (statics.scene_equilibrium of scene.from_robot). Reference: that matrix, traced. Tolerance:
    an SVD's orthogonality and W pinv = I hold to a few eps times cond(W) (~10 for StickyBot): 1e-12."""
    from gecko_jax.analyses import margin as margin_module
    from gecko_jax.model import scene as sc
    from gecko_jax.model import statics

    rb = gj.stickybot() if tail else gj.Robot(gj.model.robot.STICKYBOT_FOOT_POSITIONS, 0.45, None)
    settings, dtype = gj.BarrierSettings(), jnp.float64
    A, p = gj.model.contact.limit_rows(TABLE_I_25)
    ang = gj.stickybot_angles(30.0, 150.0)
    N, pinv = (
        np.asarray(x) for x in margin_module._prepare_robot(rb, A, p, 90.0, ang, lateral, settings, dtype)["basis"]
    )
    W = np.asarray(statics.scene_equilibrium(sc.from_robot(rb, TABLE_I_25, 90.0, ang, lateral_internal=lateral))[0])
    assert N.shape == (W.shape[1], W.shape[1] - W.shape[0])
    np.testing.assert_allclose(W @ N, 0.0, atol=1e-12)
    np.testing.assert_allclose(N.T @ N, np.eye(N.shape[1]), atol=1e-12)
    np.testing.assert_allclose(W @ pinv, np.eye(W.shape[0]), atol=1e-12)


def test_replayed_solve_refuses_exact_settings():
    from gecko_jax import solve as solver
    from gecko_jax.model import scene as sc

    scene = sc.from_robot(gj.stickybot(), TABLE_I_25, 90.0, gj.stickybot_angles(30.0, 150.0))
    # Traced, not run: the refusal comes before any solve, and an eager solve compiles ~200 ops.
    _, out = jax.eval_shape(
        lambda s: solver.solve_scene_unchecked(s, gj.BarrierSettings(), jnp.float64, aux=True), scene
    )
    with pytest.raises(ValueError, match="smoothed settings only"):
        jax.eval_shape(
            lambda s, g: solver.solve_scene_unchecked(s, gj.BarrierSettings.exact(), jnp.float64, given=g), scene, out
        )


def test_gradient_at_top_level_equals_gradient_under_jit():
    """jax.grad at the top level runs the latency compilations (a custom_vjp whose
    rules see concrete values: the plain call's compilation as the forward, and the
    adjoint replayed on its outputs); under an outer jit, jax.vjp of the default one.
    References: the jitted gradient (the same arithmetic compiled with other XLA
    options: rounding only, eps cond(reduced KKT) ~ 1e-12 on O(1) N/m entries;
    measured 3.6e-14), and
    central differences with h = 1e-6 m on a foot's height: their error scales as h^2
    (1.0e-4, 1.1e-6, 1.1e-8 at h = 1e-4, 1e-5, 1e-6 m), so 1e-8 at this h; 1e-7 relative."""
    fp0 = jnp.asarray(gj.model.robot.STICKYBOT_FOOT_POSITIONS)
    ang = gj.stickybot_angles(30.0, 150.0)

    def m(fp):
        return gj.margin(gj.stickybot(foot_positions=fp), TABLE_I_25, 90.0, ang)

    top = np.asarray(jax.grad(m)(fp0))
    jitted = np.asarray(jax.jit(jax.grad(m))(fp0))
    np.testing.assert_allclose(top, jitted, rtol=0, atol=1e-12)
    h, e = 1e-6, np.zeros((4, 3))
    e[0, 2] = h
    fd = (float(m(fp0 + e)) - float(m(fp0 - e))) / (2 * h)
    assert abs(top[0, 2]) > 0.5 and top[0, 2] == pytest.approx(fd, rel=1e-7)
    # The full solution's margin (another compilation) has the same gradient.
    full = jax.grad(lambda fp: gj.solve_margin(gj.stickybot(foot_positions=fp), TABLE_I_25, 90.0, ang).margin)(fp0)
    np.testing.assert_allclose(np.asarray(full), top, rtol=0, atol=1e-12)


@pytest.mark.full
def test_broadcasting_and_solution_shapes():
    rb = gj.stickybot()
    sol = gj.solve_margin(rb, TABLE_I_25, jnp.array([[0.0], [90.0], [180.0]]), gj.stickybot_angles(jnp.zeros(5), 0.0))
    assert sol.margin.shape == sol.lower.shape == sol.upper.shape == sol.iterations.shape == (3, 5)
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
    # lower is these forces' margin: the smallest distance over every row, the tail's F_N >= 0 included.
    assert min(dist.min(), float(sol.tail_force)) == pytest.approx(float(sol.lower), abs=1e-12)
    assert dist.min() == pytest.approx(lp.margin, abs=float(sol.gap_bound))


@pytest.mark.full
def test_fast_settings_trade_accuracy_for_iterations():
    rb = gj.stickybot()
    rng = np.random.default_rng(9)
    inc, ang = rng.uniform(0, 180, 200), rng.uniform(-180, 180, (200, 4))
    exact = gj.lp_margin(rb, TABLE_I_25, inc, ang)
    fast = gj.solve_margin(rb, TABLE_I_25, inc, ang, settings=gj.BarrierSettings.fast())
    default = gj.solve_margin(rb, TABLE_I_25, inc, ang)
    assert np.asarray(fast.iterations).mean() < np.asarray(default.iterations).mean()
    assert np.all(np.asarray(fast.converged))
    err = exact - np.asarray(fast.margin)
    assert np.all(err >= -1e-12) and np.all(err <= 1.125 * np.asarray(fast.gap_bound) + 1e-9)


# ----------------------------------------------------------------------------
# Mixed precision (precision="mixed"): float32, then float64 at the flagged points.

HARD = hard_fuzz_cases(seed=21, count=1000)
#: A structure of HARD in which float32 flags points (6 feet, tail, lateral forces): the
#: default tier's mixed-precision tests run on it alone (one compilation per dtype).
MIXED_STRUCTURE = (6, True, True)


def _solve_three(scene):
    st = gj.BarrierSettings.for_dtype(jnp.float32)  # the settings mixed precision defaults to
    sols = {
        "f32": gj.solve_scene(scene, settings=st, dtype=jnp.float32),
        "f64": gj.solve_scene(scene, settings=st, dtype=jnp.float64),
        "mixed": gj.solve_scene(scene, precision="mixed"),
    }
    return {k: jax.tree_util.tree_map(np.asarray, v) for k, v in sols.items()}


@pytest.fixture(scope="module")
def mixed_group():
    cases = [c for c in HARD if structure(c) == MIXED_STRUCTURE]
    ((idx, scene),) = grouped_scenes(cases)
    return cases, scene, _solve_three(scene)


def check_mixed(s):
    """Mixed against its two references: a float64 solve of the whole scene with the same
    settings at the refined points, the float32 solve (cast, exactly) elsewhere. The float64
    points agree to rounding (1e-12 of the force scale, 1 + m g + F_max <= 400 N): the mixed
    solve's equilibrium basis is computed outside jit, the whole-scene solve's inside."""
    mx, f32, f64 = s["mixed"], s["f32"], s["f64"]
    r = mx.refined
    np.testing.assert_array_equal(r, ~f32.converged)
    assert mx.margin.dtype == np.float64 and mx.forces.dtype == np.float64
    for k in ("margin", "lower", "upper", "forces", "decrement", "min_slack", "eq_residual"):
        a, b64, b32 = getattr(mx, k), getattr(f64, k), getattr(f32, k)
        # The decrement is sqrt(g . H^-1 g / mu): near the barrier point its argument cancels to
        # its rounding, ~eps, so two solves of one point agree only to sqrt(eps / mu) = 1.1e-6
        # (mixed's t_final 5e3). The nullspace form repeats its sums bit for bit in any batch; the
        # block form (9 contacts here) sums over contacts in an order XLA picks per batch shape.
        t_final = gj.BarrierSettings.for_dtype(jnp.float32).t_final
        atol = math.sqrt(float(np.finfo(np.float64).eps) * t_final) if k == "decrement" else 4e-10
        np.testing.assert_allclose(a[r], b64[r], rtol=1e-12, atol=atol, err_msg=k)
        np.testing.assert_array_equal(a[~r], b32[~r].astype(np.float64), err_msg=k)
    np.testing.assert_array_equal(mx.converged[r], f64.converged[r])
    np.testing.assert_array_equal(mx.iterations[r], f64.iterations[r])
    # No NaN where float64 converges.
    assert not np.any(np.isnan(mx.margin) & f64.converged)
    return int(r.sum())


def test_mixed_is_float64_exactly_at_the_points_float32_flags(mixed_group):
    assert check_mixed(mixed_group[2]) >= 1, "the group must exercise the re-solve (float32 flags a point)"


@pytest.mark.full
def test_mixed_under_jit_and_grad(mixed_group):
    # Traced inputs cannot size the re-solve from the flags: it has room for MIXED_CAPACITY of the
    # batch. Reference: the eager mixed solve (the same points are refined: few flags).
    _, scene, s = mixed_group
    eager = s["mixed"]
    jitted = jax.jit(lambda sc_: gj.solve_scene(sc_, precision="mixed"))(scene)
    np.testing.assert_array_equal(np.asarray(jitted.refined), eager.refined)
    np.testing.assert_allclose(np.asarray(jitted.margin), eager.margin, rtol=1e-12, atol=1e-12)

    # Each point's margin depends on its own mass only, so the gradient of the sum is per point.
    # Reference: the pure float64 gradient at the refined points, the pure float32 one elsewhere.
    def grad_of(**kw):
        def total(m):
            return jnp.nansum(gj.solve_scene(dataclasses.replace(scene, mass=m), **kw).margin)

        return np.asarray(jax.grad(total)(jnp.asarray(scene.mass)))

    r = eager.refined
    g_mx = grad_of(precision="mixed")
    g_64 = grad_of(dtype=jnp.float64, settings=gj.BarrierSettings.for_dtype(jnp.float32))
    g_32 = grad_of(dtype=jnp.float32)
    assert r.any() and np.all(np.isfinite(g_mx))
    np.testing.assert_allclose(g_mx[r], g_64[r], rtol=1e-9)
    np.testing.assert_array_equal(g_mx[~r], g_32[~r].astype(np.float64))


@pytest.mark.full
def test_hard_fuzz_against_highs_in_every_precision():
    # Issue 21's harder fuzz (robots scaled 0.2x-5x, head-down inclines) against HiGHS, with
    # the tolerances of check_fuzz: every converged point inside its certified bracket and
    # within 1.125 (float64) or 2 (float32: its default bracket_tol) gap bounds of d*.
    cases = hard_fuzz_cases(seed=21, count=1000)
    ref = _reference(cases)
    conv = {k: np.zeros(len(cases), bool) for k in ("f32", "f64", "mixed")}
    for idx, scene in grouped_scenes(cases):
        sols = _solve_three(scene)
        check_mixed(sols)
        group = [cases[i] for i in idx]
        for key, sol in sols.items():
            # Mixed: float64's tolerances at the refined points, float32's elsewhere.
            in64 = np.full(len(idx), key == "f64") | (sol.refined if key == "mixed" else False)
            allow = np.where(in64, allowance(group, jnp.float64), allowance(group, jnp.float32))
            ok, r = sol.converged, ref[idx]
            assert not np.any(ok & ((sol.lower > r + allow) | (sol.upper < r - allow))), key
            err = sol.margin - r
            tol = np.where(in64, 1.125, 2.0) * sol.gap_bound + allow
            assert not np.any(ok & ((err > allow) | (-err > tol))), key
            assert not np.any(np.isfinite(sol.margin[~ok])), key
            conv[key][idx] = ok
    flagged = {k: float(1 - v.mean()) for k, v in conv.items()}
    print(f"harder fuzz, 1000 cases, flagged: {flagged}")
    assert flagged["mixed"] == flagged["f64"] <= 0.005
    # Issue 21's goal for pure float32 on this fuzz (measured 0.60% on these 1,000 cases, 0.70% on 4,000).
    assert flagged["f32"] <= 0.01


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(precision="half"), "precision must be one of"),
        (dict(precision="mixed", dtype=jnp.float32), "dtype must be None or float64"),
        (dict(precision="mixed", settings=gj.BarrierSettings.exact()), "finite settings.t_final"),
    ],
)
def test_bad_precision_names_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        gj.solve_margin(gj.stickybot(), TABLE_I_25, 90.0, np.zeros(4), **kw)


# ----------------------------------------------------------------------------
# Warm starts along the batch's last axis (Schedule.warm_start).

WARM = gj.Schedule(warm_start=True)


def _orientation_map(step_front=10.0, step_rear=5.0):
    # Fig. 8's map (vertical wall), coarser: front 0..90 x rear 0..180, the rear the warm axis.
    front, rear = np.arange(0, 91.0, step_front), np.arange(0, 181.0, step_rear)
    return gj.stickybot_angles(front[:, None], rear[None, :])


@pytest.mark.full
def test_warm_start_solves_the_same_barrier_point_in_fewer_iterations():
    rb, ang = gj.stickybot(), _orientation_map()
    cold = gj.solve_margin(rb, TABLE_I_25, 90.0, ang)
    warm = gj.solve_margin(rb, TABLE_I_25, 90.0, ang, schedule=WARM)
    assert np.all(np.asarray(warm.converged)) and np.all(np.asarray(cold.converged))
    # Both stop a full Newton step after a decrement of 1e-5 at the same barrier point: their
    # margins differ by rounding (measured 5e-15 N on Fig. 8's full map), far below 1e-9 N.
    np.testing.assert_allclose(np.asarray(warm.margin), np.asarray(cold.margin), rtol=0, atol=1e-9)
    # HiGHS: the smoothed margin lies within its certified 1.125 m / t_final below d*.
    ref = gj.lp_margin(rb, TABLE_I_25, np.full(ang.shape[:-1], 90.0), ang)
    err = ref - np.asarray(warm.margin)
    assert np.all(err >= -1e-9) and np.all(err <= 1.125 * np.asarray(warm.gap_bound) + 1e-9)
    # The start is used: 3.9 iterations a point against 7.3 cold on this map (measured); the
    # first point of each run starts cold.
    it_w, it_c = np.asarray(warm.iterations), np.asarray(cold.iterations)
    np.testing.assert_array_equal(it_w[:, 0], it_c[:, 0])
    assert it_w[:, 1:].mean() <= 0.7 * it_c[:, 1:].mean()


@pytest.mark.full
def test_warm_start_gradient_equals_the_cold_one():
    # The implicit gradient is taken at the barrier point, wherever the iteration started:
    # the two agree to the points' rounding (measured 6.6e-13 of a gradient of 160).
    ang = jnp.asarray(_orientation_map(30.0, 15.0))

    def total(fp, schedule):
        return jnp.sum(gj.margin(gj.stickybot(foot_positions=fp), TABLE_I_25, 90.0, ang, schedule=schedule))

    fp = jnp.asarray(gj.model.robot.STICKYBOT_FOOT_POSITIONS)
    g_cold = np.asarray(jax.grad(total)(fp, gj.Schedule()))
    g_warm = np.asarray(jax.jit(jax.grad(total), static_argnums=1)(fp, WARM))
    np.testing.assert_allclose(g_warm, g_cold, rtol=0, atol=1e-8 * np.abs(g_cold).max())


def test_warm_start_from_far_neighbours_falls_back_to_cold():
    # Random configurations side by side: no neighbour is near (measured 1,000-5,000 mu_t, dual
    # residual 0.07-0.25), so every point keeps the cold start and its iterations.
    rng = np.random.default_rng(21)
    inc, ang = rng.uniform(0, 180, (4, 40)), rng.uniform(-180, 180, (4, 40, 4))
    cold = gj.solve_margin(gj.stickybot(), TABLE_I_25, inc, ang)
    warm = gj.solve_margin(gj.stickybot(), TABLE_I_25, inc, ang, schedule=WARM)
    np.testing.assert_array_equal(np.asarray(warm.converged), np.asarray(cold.converged))
    np.testing.assert_array_equal(np.asarray(warm.iterations), np.asarray(cold.iterations))
    np.testing.assert_allclose(np.asarray(warm.margin), np.asarray(cold.margin), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(warm_start=1), r"Schedule.warm_start must be True or False"),
        (dict(refill="yes"), r"Schedule.refill must be True or False"),
        (dict(loop_points=0), r"Schedule.loop_points must be an integer >= 1 or None"),
        (dict(loop_points=True), r"Schedule.loop_points must be an integer >= 1 or None"),
    ],
)
def test_bad_schedule_names_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        gj.Schedule(**kw)


def test_a_schedule_the_settings_cannot_run_is_refused_before_any_solve():
    """A warm start asks for the smoothed barrier point (its neighbour's start); the exact LP
    refuses it, as the simplex refuses the pool, naming both fields, from every entry point."""
    exact = gj.BarrierSettings.exact()
    with pytest.raises(ValueError, match=r"Schedule.warm_start needs smoothed mode"):
        gj.solve_margin(gj.stickybot(), TABLE_I_25, 90.0, np.zeros(4), settings=exact, schedule=WARM)
    scene = gj.model.scene.from_robot(gj.stickybot(), TABLE_I_25, 90.0, np.zeros(4))
    simplex = gj.BarrierSettings.exact(method="simplex")
    with pytest.raises(ValueError, match=r"Schedule.refill serves the interior point"):
        gj.solve_scene(scene, settings=simplex, schedule=gj.Schedule(refill=True))
    with pytest.raises(TypeError, match=r"schedule must be a gecko_jax.Schedule"):
        gj.solve_scene(scene, schedule=gj.BarrierSettings())


def test_every_solution_speaks_the_one_status():
    """Every solution type answers ``status`` in :class:`gecko_jax.solve.Status` codes. Reference:
    the solution's own certificate flag (``converged``): an engine solve proves its value or
    nothing, so ``SOLVED`` where converged and ``NOT_CONVERGED`` elsewhere (a 2-iteration cap
    leaves every point unproven); the step keeps its own field (it also names infeasible
    releases and unreachable floors)."""
    from gecko_jax.analyses import capacity, committed, gait, loads, regions, risk
    from gecko_jax.solve import Certified, Status, barrier_qp

    kinds = (
        gj.SceneSolution,
        gj.MarginSolution,
        loads.LoadSolution,
        capacity.CapacitySolution,
        regions.SupportSolution,
        committed.CommittedProbability,
        risk.Contingency,
        barrier_qp.QPSolution,
    )
    assert all(issubclass(k, Certified) for k in kinds)
    assert "status" in {f.name for f in dataclasses.fields(gait.StepSolution)}
    inc, ang = np.array([90.0, 150.0]), np.zeros((2, 4))
    ok = gj.solve_margin(gj.stickybot(), TABLE_I_25, inc, ang)
    capped = gj.solve_margin(gj.stickybot(), TABLE_I_25, inc, ang, settings=gj.BarrierSettings(max_iter=2))
    assert np.all(np.asarray(ok.converged)) and not np.any(np.asarray(capped.converged))
    np.testing.assert_array_equal(np.asarray(ok.status), int(Status.SOLVED))
    np.testing.assert_array_equal(np.asarray(capped.status), int(Status.NOT_CONVERGED))
    traced = jax.jit(lambda i: gj.solve_margin(gj.stickybot(), TABLE_I_25, i, ang).status)(jnp.asarray(inc))
    assert traced.dtype == jnp.int32 and np.array_equal(np.asarray(traced), np.asarray(ok.status))
