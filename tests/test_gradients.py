"""Gradients of the smoothed margin: finite differences, a second adjoint (jaxopt), LP duals."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import TABLE_I_25, random_case

import gecko_jax as gj
from gecko_jax.analyses import margin as M
from gecko_jax.model import scene, statics
from gecko_jax.solve import _chunk, _form

INCLINE = 60.0
ANGLES = np.array([-20.0, 20.0, 150.0, -150.0])


def _margin_of(params, lateral_internal=True):
    robot = gj.Robot(params["foot_positions"], params["mass"], params["tail_position"])
    adh = gj.DirectionalAdhesion(params["mu"], params["alpha_deg"], params["f_max"])
    return gj.margin(robot, adh, params["incline_deg"], params["foot_angles_deg"], lateral_internal=lateral_internal)


def _params(robot, adh, incline, angles):
    return dict(
        foot_positions=jnp.asarray(robot.foot_positions),
        mass=jnp.asarray(robot.mass),
        tail_position=jnp.asarray(robot.tail_position),
        mu=jnp.asarray(adh.mu),
        alpha_deg=jnp.asarray(adh.alpha_deg),
        f_max=jnp.asarray(adh.f_max),
        incline_deg=jnp.asarray(incline),
        foot_angles_deg=jnp.asarray(angles),
    )


def _central_fd(fun, params, name, h):
    x = np.asarray(params[name], dtype=float)
    out = np.zeros_like(x)
    for idx in np.ndindex(x.shape):
        e = np.zeros_like(x)
        e[idx] = h
        up = dict(params, **{name: jnp.asarray(x + e)})
        dn = dict(params, **{name: jnp.asarray(x - e)})
        out[idx] = (float(fun(up)) - float(fun(dn))) / (2 * h)
    return out


# Steps: central differences err O(h^2 f'''); the barrier optimum is solved to
# a Newton decrement below ~1e-9 (a full step from a decrement <= 1e-5), so
# the value noise (~1e-14 N) over h stays below 1e-8. The 1e-5 relative + 1e-6 absolute
# tolerance covers the h^2 term at the curvature seen here (margins vary on scales of ~1e-2 m and ~1 degree).
STEPS = dict(
    foot_positions=1e-6,
    mass=1e-6,
    tail_position=1e-6,
    mu=1e-6,
    alpha_deg=1e-5,
    f_max=1e-6,
    incline_deg=1e-5,
    foot_angles_deg=1e-5,
)


@pytest.mark.full
@pytest.mark.parametrize(
    "lateral_internal, incline, angles",
    # Points where every parameter, F_max included, moves the margin.
    [(True, INCLINE, ANGLES), (False, 150.0, np.array([-10.0, 10.0, 170.0, -170.0]))],
)
def test_grad_matches_central_differences(lateral_internal, incline, angles):
    params = _params(gj.stickybot(), TABLE_I_25, incline, angles)

    def fun(p):
        return _margin_of(p, lateral_internal)

    grads = jax.grad(fun)(params)
    for name, h in STEPS.items():
        fd = _central_fd(fun, params, name, h)
        np.testing.assert_allclose(np.asarray(grads[name]), fd, rtol=1e-5, atol=1e-6, err_msg=name)
        assert np.any(np.abs(fd) > 1e-4), f"{name}: gradient is trivially zero at this point"  # 100x atol


def test_grad_matches_central_differences_random_geometry():
    rng = np.random.default_rng(11)
    case = random_case(rng, lateral_internal=True)
    while case.robot.tail_position is None:
        case = random_case(rng, lateral_internal=True)
    params = _params(case.robot, case.adhesion, case.incline_deg, case.angles_deg)
    grads = jax.grad(_margin_of)(params)
    for name in ("foot_positions", "foot_angles_deg", "mass", "f_max"):
        fd = _central_fd(_margin_of, params, name, STEPS[name])
        np.testing.assert_allclose(np.asarray(grads[name]), fd, rtol=1e-5, atol=1e-6, err_msg=name)


@pytest.mark.full
def test_grad_matches_jaxopt_adjoint():
    # jaxopt's custom_root differentiates the same KKT residual with its own
    # adjoint (a dense LU solve of the full KKT matrix); ours solves it in
    # the nullspace with the reduced barrier Hessian.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import jaxopt
    settings = gj.BarrierSettings()
    t = settings.t_final

    def scene_of(th):
        robot = gj.Robot(th["foot_positions"], th["mass"], th["tail_position"])
        return scene.from_robot(
            robot, M._Rows(th["A"], th["p"]), jnp.rad2deg(th["incline"]), jnp.rad2deg(th["phi"]), lateral_internal=True
        )

    def basis(sc):
        return _form._basis(statics.scene_equilibrium(sc)[0])

    rb = gj.stickybot()
    A, p = TABLE_I_25.rows()
    theta = dict(
        foot_positions=jnp.asarray(rb.foot_positions),
        tail_position=jnp.asarray(rb.tail_position),
        mass=jnp.asarray(0.45),
        A=A,
        p=p,
        incline=jnp.deg2rad(INCLINE),
        phi=jnp.deg2rad(jnp.asarray(ANGLES)),
    )
    static = _form.static_of(scene_of(theta), settings)

    def one(sc):
        return jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], sc)

    def residual(x, theta):
        return _form.kkt_residual(x, scene_of(theta), t, static)

    @jaxopt.implicit_diff.custom_root(residual, solve=jaxopt.linear_solve.solve_lu)
    def barrier_point(_init, theta):
        sc = scene_of(theta)
        out, _ = _chunk._chunk_forward(one(sc), basis(sc), None, static)
        d, C = out[0][0], out[1][0]
        A_hat, p_hat = _form._theta_rows(sc, static)
        nu = _chunk._multiplier(A_hat, 1.0 / (A_hat @ C - p_hat - d), basis(sc)[1], static)
        return jnp.concatenate([C, d[None], nu])

    nC = 13
    g_jaxopt = jax.grad(lambda th: barrier_point(None, th)[nC])(theta)

    def ours(th):
        sc = scene_of(th)
        return _chunk._solve_chunk(one(sc), basis(sc), None, static)[0][0]

    g_ours = jax.grad(ours)(theta)
    for k in theta:
        np.testing.assert_allclose(np.asarray(g_ours[k]), np.asarray(g_jaxopt[k]), rtol=1e-7, atol=1e-9, err_msg=k)


def _lp_sensitivities(robot, adh, incline, angles):
    sol = gj.lp_solve(robot, adh, incline, angles)
    th = np.deg2rad(incline)
    g = 9.81
    # linprog minimizes -d; marginals are d(-d*)/d(rhs).
    d_mass = -sol.eq_marginals[:3] @ np.array([0.0, g * np.sin(th), g * np.cos(th)])
    d_incl = -sol.eq_marginals[:3] @ (float(robot.mass) * g * np.array([0.0, np.cos(th), -np.sin(th)])) * np.pi / 180
    d_fmax = -np.sum(sol.ineq_marginals[3:16:4])  # row 3 of each foot: F_T <= F_max, rhs = F_max
    return dict(mass=d_mass, incline_deg=d_incl, f_max=d_fmax)


@pytest.mark.full
def test_grad_converges_to_lp_dual_sensitivity():
    # At a non-degenerate LP vertex the barrier's multipliers converge to the
    # LP duals as O(1/t): the smoothed gradient must approach HiGHS' sensitivity
    # and do so faster as t grows.
    rb = gj.stickybot()
    lp = _lp_sensitivities(rb, TABLE_I_25, INCLINE, ANGLES)
    params = _params(rb, TABLE_I_25, INCLINE, ANGLES)
    errs = {}
    for t_final in (2e3, 2e4, 2e5):
        settings = gj.BarrierSettings(t_final=t_final)

        def fun(p):
            robot = gj.Robot(p["foot_positions"], p["mass"], p["tail_position"])
            adh = gj.DirectionalAdhesion(p["mu"], p["alpha_deg"], p["f_max"])
            return gj.margin(robot, adh, p["incline_deg"], p["foot_angles_deg"], settings=settings)  # noqa: B023

        g = jax.grad(fun)(params)
        errs[t_final] = {k: abs(float(g[k]) - lp[k]) / max(abs(lp[k]), 1e-3) for k in lp}
    for k in lp:
        assert errs[2e4][k] < 0.05, (k, errs)
        assert errs[2e5][k] < errs[2e3][k] / 5, (k, errs)  # O(1/t) convergence


@pytest.mark.full
def test_vmap_grad_equals_loop_of_grad():
    rb = gj.stickybot()
    rng = np.random.default_rng(3)
    inc = jnp.asarray(rng.uniform(20, 160, 5))
    ang = jnp.asarray(rng.uniform(-180, 180, (5, 4)))

    def f(robot, i, a):
        return gj.margin(robot, TABLE_I_25, i, a)

    vg = jax.vmap(jax.grad(f, argnums=(0, 1, 2)), in_axes=(None, 0, 0))(rb, inc, ang)
    for k in range(5):
        lg = jax.grad(f, argnums=(0, 1, 2))(rb, inc[k], ang[k])
        np.testing.assert_allclose(np.asarray(vg[0].foot_positions[k]), np.asarray(lg[0].foot_positions), atol=1e-12)
        np.testing.assert_allclose(np.asarray(vg[1][k]), np.asarray(lg[1]), atol=1e-12)
        np.testing.assert_allclose(np.asarray(vg[2][k]), np.asarray(lg[2]), atol=1e-12)


@pytest.mark.full
def test_grad_of_batch_sum_equals_sum_of_grads():
    rb = gj.stickybot()
    inc = jnp.array([30.0, 90.0, 150.0])
    ang = gj.stickybot_angles(jnp.array([10.0, 0.0, 0.0]), jnp.array([170.0, 90.0, 180.0]))
    g_batch = jax.grad(lambda r: gj.margin(r, TABLE_I_25, inc, ang).sum())(rb)
    g_loop = sum(
        np.asarray(jax.grad(lambda r, k=k: gj.margin(r, TABLE_I_25, inc[k], ang[k]))(rb).mass) for k in range(3)
    )
    np.testing.assert_allclose(np.asarray(g_batch.mass), g_loop, rtol=1e-10)


@pytest.mark.full
def test_exact_mode_gradient_is_the_lp_dual_sensitivity():
    # Envelope theorem: at a non-degenerate LP vertex d d*/d theta is the
    # Lagrangian's partial derivative at the optimal duals, which HiGHS reports.
    rb = gj.stickybot()
    lp = _lp_sensitivities(rb, TABLE_I_25, INCLINE, ANGLES)
    params = _params(rb, TABLE_I_25, INCLINE, ANGLES)
    exact = gj.BarrierSettings.exact()

    def fun(p):
        robot = gj.Robot(p["foot_positions"], p["mass"], p["tail_position"])
        adh = gj.DirectionalAdhesion(p["mu"], p["alpha_deg"], p["f_max"])
        return gj.margin(robot, adh, p["incline_deg"], p["foot_angles_deg"], settings=exact)

    g = jax.grad(fun)(params)
    for k in lp:
        assert float(g[k]) == pytest.approx(lp[k], rel=1e-5, abs=1e-7), k
    # ... and it agrees with central differences of d* itself (d* is piecewise
    # linear; the step stays within one piece here).
    for name in ("mass", "f_max", "incline_deg", "foot_positions"):
        fd = _central_fd(fun, params, name, 1e-6)
        np.testing.assert_allclose(np.asarray(g[name]), fd, rtol=1e-4, atol=1e-5, err_msg=name)


@pytest.mark.full
def test_gradient_of_flagged_point_is_zero_not_nan():
    # A point that did not converge returns NaN; its gradient must not poison a batch sum.
    rb = gj.stickybot()
    crude = gj.BarrierSettings(max_iter=2)
    inc = jnp.array([90.0, 45.0])
    ang = gj.stickybot_angles(jnp.array([0.0, 10.0]), jnp.array([90.0, 170.0]))
    g = jax.grad(lambda r: jnp.nansum(gj.margin(r, TABLE_I_25, inc, ang, settings=crude)))(rb)
    assert np.all(np.isfinite(np.asarray(g.foot_positions))) and np.isfinite(float(g.mass))
