"""The dense barrier QP solver: its optimum against scipy's trust-constr, its gradient against
finite differences and against jaxopt's implicit-differentiation adjoint of the same residual."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize

from gecko_jax.solve.barrier_qp import QP, QPSettings, residual, solve_qp


def _random_qp(seed):
    rng = np.random.default_rng(seed)
    n, m = 6, 10
    G = rng.normal(size=(m, n))
    x0 = rng.normal(size=n)
    h = G @ x0 - rng.uniform(0.2, 1.0, m)
    # The last equality row and the last inequality row are switched off.
    E = np.vstack([rng.normal(size=(2, n)), rng.normal(size=(1, n))])
    e = E @ x0
    e[-1] += 5.0  # switched off, so its (inconsistent) value must not matter
    w = np.ones(m)
    w[-1] = 0.0
    h[-1] = G[-1] @ x0 + 10.0  # violated by x0: must be ignored
    qp = QP(
        *(
            jnp.asarray(a)
            for a in (rng.normal(size=n), rng.uniform(0.1, 2.0, n), G, h, w, E, e, np.array([1.0, 1.0, 0.0]))
        )
    )
    return qp, jnp.asarray(x0)


@jax.jit
def _value(qp, x0):
    x = solve_qp(qp, x0, QPSettings()).x
    return jnp.sum(qp.c * x) + 0.5 * jnp.sum(qp.q * x * x)


@pytest.mark.parametrize("seed", range(3))
def test_optimum_within_gap_bound_of_trust_constr(seed):
    qp, x0 = _random_qp(seed)
    sol = solve_qp(qp, x0)
    assert bool(sol.converged)
    a = {k: np.asarray(getattr(qp, k)) for k in ("c", "q", "G", "h", "w", "E", "e")}
    on = a["w"] > 0

    def f(x):
        return a["c"] @ x + 0.5 * np.sum(a["q"] * x * x)

    ref = minimize(
        f,
        np.asarray(x0),
        jac=lambda x: a["c"] + a["q"] * x,
        hess=lambda x: np.diag(a["q"]),
        method="trust-constr",
        constraints=[
            LinearConstraint(a["G"][on], a["h"][on], np.inf),
            LinearConstraint(a["E"][:2], a["e"][:2], a["e"][:2]),
        ],
        options=dict(gtol=1e-12, xtol=1e-14, barrier_tol=1e-12, maxiter=5000),
    )
    ours = float(f(np.asarray(sol.x)))
    gap = on.sum() / QPSettings().t_final
    # Barrier duality gap: f* <= f(x_t) <= f* + m/t; trust-constr's own error is far below m/t here.
    assert -1e-7 <= ours - ref.fun <= gap + 1e-7
    assert float(sol.eq_residual) <= 1e-12
    assert float(sol.min_slack) > 0


def test_gradient_matches_finite_differences_and_jaxopt():
    qp, x0 = _random_qp(0)
    settings = QPSettings()
    g = jax.grad(_value)(qp, x0)

    # Central differences of the (smooth) barrier optimum; h = 1e-6 keeps the
    # truncation error (curvature ~ t at active rows times h^2) below 1e-6.
    h = 1e-6
    for name, entries in (("c", range(6)), ("h", (0, 4, 8)), ("e", (0, 1))):
        arr = np.asarray(getattr(qp, name))
        fd = []
        for i in entries:
            d = np.zeros_like(arr)
            d.flat[i] = h
            plus = QP(**{**qp.__dict__, name: jnp.asarray(arr + d)})
            minus = QP(**{**qp.__dict__, name: jnp.asarray(arr - d)})
            fd.append((float(_value(plus, x0)) - float(_value(minus, x0))) / (2 * h))
        ours = np.asarray(getattr(g, name)).ravel()[list(entries)]
        np.testing.assert_allclose(ours, fd, rtol=1e-5, atol=1e-6, err_msg=name)

    # A second adjoint: jaxopt's custom_root differentiates the same residual
    # with a dense LU solve of the full KKT matrix (ours works in the nullspace).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import jaxopt
    t = settings.t_final

    n = x0.shape[0]

    def res(y, p):
        return jnp.concatenate(residual((y[:n], y[n:]), p, t))

    @jaxopt.implicit_diff.custom_root(res, solve=jaxopt.linear_solve.solve_lu)
    def point(_init, p):
        sol = solve_qp(p, x0, settings)
        return jax.lax.stop_gradient(jnp.concatenate([sol.x, sol.nu]))

    def value_jaxopt(p):
        x = point(None, p)[:n]
        return jnp.sum(p.c * x) + 0.5 * jnp.sum(p.q * x * x)

    g2 = jax.jit(jax.grad(value_jaxopt))(qp)  # one compilation, not one per eager op
    for name in ("c", "q", "G", "h", "E", "e"):
        np.testing.assert_allclose(
            np.asarray(getattr(g, name)), np.asarray(getattr(g2, name)), rtol=1e-6, atol=1e-8, err_msg=name
        )


def test_bad_settings_name_the_field():
    with pytest.raises(ValueError, match=r"QPSettings\.growth must be > 1"):
        QPSettings(growth=1.0)
    with pytest.raises(ValueError, match=r"QPSettings\.t_final and t_init"):
        QPSettings(t_final=-1.0)
