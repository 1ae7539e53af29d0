"""The batched primal simplex (``gecko_jax.solve._simplex``, ``BarrierSettings.exact(method="simplex")``).

References and tolerances:

* scipy's HiGHS with its feasibility tolerances at 1e-10 (``feasibility_tol``): at its default
  1e-7 its optimal point can violate a row by ~2e-8 and its d* move by ~5e-10 N (measured on
  the fuzz), more than a vertex's own rounding. Against it a converged simplex point is held
  to 1e-9 N (ten times HiGHS's tolerance on rows of unit norm, whose multipliers sum to one)
  plus the fuzz's rounding allowance (``helpers.allowance``);
* the vertex's bracket is exact to rounding: ``upper - lower`` within the same allowance;
* the exact interior point's certified bracket (within its 1e-7 N ``bracket_tol``);
* gradients: the interior point's envelope gradient (same multipliers where the dual is
  unique) and central differences.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import allowance, fuzz_cases, hard_fuzz_cases, solve_cases
from scipy.optimize import linprog

import gecko_jax as gj
from gecko_jax.solve import _simplex as simplex

SIMPLEX = gj.BarrierSettings.exact(method="simplex")
TIGHT = 1e-10  # HiGHS's feasibility tolerances for these references
ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def _random_lp(rng, m, K, nb):
    """``B (m, K, nb)``, ``c (m, nb)`` of bounded LPs ``max z[-1] s.t. B z + c >= 0``, every row a
    margin row (last column -1) and ``c > 0`` (so ``z = 0`` is interior)."""
    G = rng.normal(size=(m, K - 1, nb))
    B = np.concatenate([G, -np.ones((m, 1, nb))], 1)
    return B, rng.uniform(0.1, 2.0, (m, nb))


def test_vertex_against_highs_on_random_lps():
    rng = np.random.default_rng(3)
    m, K, nb = 24, 6, 64
    B, c = _random_lp(rng, m, K, nb)
    z, lam, pivots, optimal = (np.asarray(x) for x in simplex.vertex(jnp.asarray(B), jnp.asarray(c), 60))
    e = np.zeros(K)
    e[-1] = 1.0
    for k in range(nb):
        # linprog: min -z_K s.t. -B z <= c.
        res = linprog(
            -e,
            A_ub=-B[:, :, k],
            b_ub=c[:, k],
            bounds=[(None, None)] * K,
            method="highs",
            options={"primal_feasibility_tolerance": TIGHT, "dual_feasibility_tolerance": TIGHT},
        )
        if res.status == 3:  # unbounded: the simplex must say so
            assert not optimal[k]
            continue
        assert res.status == 0
        assert optimal[k]
        # Both are vertices of the same LP in float64; 1e-9 as in the module docstring (HiGHS at 1e-10).
        assert abs(z[-1, k] + res.fun) <= 1e-9
    assert optimal.mean() > 0.9, "random LPs of 4x as many rows as unknowns are bounded far more often"
    s = np.einsum("mkn,kn->mn", B, z) + c
    ok = optimal
    assert np.min(s[:, ok]) >= -1e-12
    # Its multipliers are a dual point: nonnegative, B^T lam = -e, complementary.
    assert np.min(lam[:, ok]) >= -simplex.TOL
    assert np.max(np.abs(np.einsum("mkn,mn->kn", B, lam)[:, ok] + e[:, None])) <= 1e-12
    assert np.max(np.abs(lam * s)[:, ok]) <= 1e-12
    assert np.all(pivots[ok] >= K), "the K artificial rows leave first"


def test_a_bounded_direction_of_no_gain_still_reaches_a_vertex():
    # max d s.t. d <= 1 - x, d <= 1 + x, d <= 3 - y, d <= 3 + y: y has no gain at the start
    # (the optimum d = 1 is a face in y); its artificial row must still leave for a vertex.
    B = np.array([[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, -1.0, -1.0], [0.0, 1.0, -1.0]])[:, :, None]
    c = np.array([1.0, 1.0, 3.0, 3.0])[:, None]
    z, lam, _, optimal = (np.asarray(x) for x in simplex.vertex(jnp.asarray(B), jnp.asarray(c), 20))
    assert optimal[0]
    assert z[-1, 0] == pytest.approx(1.0, abs=1e-15)
    assert np.sum(lam) == pytest.approx(1.0, abs=1e-15)


def test_a_direction_of_no_gain_unbounded_one_way_turns_the_other():
    # As above without d <= 3 - y: +y blocks nowhere (an uncapped direction), so y's artificial row
    # must leave along -y, where d <= 3 + y blocks (y = d - 3), for a vertex.
    B = np.array([[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 1.0, -1.0]])[:, :, None]
    c = np.array([1.0, 1.0, 3.0])[:, None]
    z, lam, _, optimal = (np.asarray(x) for x in simplex.vertex(jnp.asarray(B), jnp.asarray(c), 20))
    assert optimal[0]
    assert z[-1, 0] == pytest.approx(1.0, abs=1e-15)
    assert z[1, 0] == pytest.approx(-2.0, abs=1e-15)
    assert np.sum(lam) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.full
@pytest.mark.parametrize("fuzz", ["fuzz", "harder fuzz"])
def test_fuzz_against_tight_highs(fuzz):
    # Issue 21's harder fuzz: robots scaled 0.2x-5x, head-down inclines.
    cases = fuzz_cases(seed=20261213, count=400) if fuzz == "fuzz" else hard_fuzz_cases(seed=21, count=400)
    ref = np.array(
        [
            gj.lp_margin(
                c.robot,
                c.adhesion,
                c.incline_deg,
                c.angles_deg,
                lateral_internal=c.lateral_internal,
                feasibility_tol=TIGHT,
            )
            for c in cases
        ]
    )
    sol = solve_cases(cases, jnp.float64, SIMPLEX)
    allow = allowance(cases, jnp.float64)
    conv = sol["converged"]
    assert conv.mean() >= 0.995, f"flagged {1 - conv.mean():.2%}"
    assert not np.any(np.isfinite(sol["margin"][~conv])), "a flagged point returns NaN"
    err = np.abs(sol["margin"] - ref)[conv]
    assert np.max(err - allow[conv]) <= 1e-9, f"max |margin - HiGHS| {err.max():.1e} N"
    assert np.all(sol["upper"][conv] - sol["lower"][conv] <= allow[conv])
    assert np.all((sol["lower"] <= ref + allow + 1e-9) & (ref <= sol["upper"] + allow + 1e-9))


def test_simplex_equals_the_interior_point_and_its_gradient():
    rob = gj.stickybot()
    rng = np.random.default_rng(5)
    inc, ang = rng.uniform(0, 180, 300), rng.uniform(-180, 180, (300, 4))
    a = gj.solve_margin(rob, ADH, inc, ang, settings=SIMPLEX)
    b = gj.solve_margin(rob, ADH, inc, ang, settings=gj.BarrierSettings.exact())
    assert bool(np.all(a.converged)) and bool(np.all(b.converged))
    ref = gj.lp_margin(rob, ADH, inc[:60], ang[:60], feasibility_tol=TIGHT)
    # HiGHS at 1e-10 feasibility (the module docstring's tolerance).
    assert np.max(np.abs(np.asarray(a.margin[:60]) - ref)) <= 1e-9
    # The vertex lies in the interior point's certified bracket (1e-7 N wide at most).
    assert np.all((b.lower - 1e-12 <= a.margin) & (a.margin <= b.upper + 1e-12))
    # One point (the latency path, its own compilation) equals the batch's.
    one = gj.solve_margin(rob, ADH, inc[7], ang[7], settings=SIMPLEX)
    assert float(one.margin) == pytest.approx(float(a.margin[7]), abs=1e-12)

    ang0 = gj.stickybot_angles(0.0, 180.0)

    def f(fp, settings):
        return gj.margin(gj.stickybot(foot_positions=fp), ADH, 90.0, ang0, settings=settings)

    fp = jnp.asarray(gj.model.robot.STICKYBOT_FOOT_POSITIONS)
    g_s = np.asarray(jax.grad(f)(fp, SIMPLEX))
    g_i = np.asarray(jax.grad(f)(fp, gj.BarrierSettings.exact()))
    # Both are lam^T d(rows)/d(feet) at this point's unique dual: the interior point's multipliers
    # within its 1e-7 N bracket of the vertex's.
    np.testing.assert_allclose(g_s, g_i, atol=1e-6)
    h = 1e-6
    fd = np.zeros_like(g_s)
    for idx in np.ndindex(fp.shape):
        d = np.zeros(fp.shape)
        d[idx] = h
        fd[idx] = (float(f(fp + d, SIMPLEX)) - float(f(fp - d, SIMPLEX))) / (2 * h)
    # Central differences of an exact LP value, piecewise linear in the feet: exact within a piece
    # up to the value's rounding over h (1e-15 / 1e-6).
    np.testing.assert_allclose(g_s, fd, atol=1e-7)


def test_the_pivot_cap_flags_and_never_returns_a_number():
    rng = np.random.default_rng(6)
    inc, ang = rng.uniform(0, 180, 64), rng.uniform(-180, 180, (64, 4))
    few = gj.BarrierSettings.exact(method="simplex", max_iter=1)
    sol = gj.solve_margin(gj.stickybot(), ADH, inc, ang, settings=few)
    conv = np.asarray(sol.converged)
    assert conv.mean() < 0.5, "K + 1 pivots reach few optima (StickyBot: 10.3 a point)"
    assert np.all(np.isnan(np.asarray(sol.margin)[~conv]))
    assert np.all(np.isinf(np.asarray(sol.upper)[~conv]))


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"method": "lp"}, "method must be one of"),
        ({"method": "simplex", "t_final": 2e4}, "needs t_final = inf"),
    ],
)
def test_bad_method_settings_name_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        gj.BarrierSettings(**kw)


def test_a_hard_row_is_refused_before_the_solve():
    rob = gj.stickybot().replace(tail_formulation="support")
    with pytest.raises(ValueError, match="'simplex' needs every row a margin row"):
        gj.margin(rob, ADH, 90.0, gj.stickybot_angles(0.0, 180.0), settings=SIMPLEX)
