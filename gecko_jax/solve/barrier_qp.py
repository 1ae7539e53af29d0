"""A small dense log-barrier solver for convex quadratic programs, with exact implicit gradients.

One instance (batch it with ``jax.vmap``)::

    minimize   c . x + 1/2 sum_j q_j x_j^2
    subject to E_k . x = e_k       for every equality row with active_k = 1
               G_i . x - h_i >= 0  for every inequality row with w_i = 1

Rows with ``active_k = 0`` or ``w_i = 0`` are switched off, so problems whose
sets of contacts differ (a swinging foot, a releasing one) share one shape and
one compilation. The solve returns the barrier optimum

    x_t = argmin  t (c . x + 1/2 sum q x^2) - sum_i w_i log(G_i . x - h_i)   s.t. E x = e

at ``t = t_final``: a smooth function of every input, within ``m / t_final``
(``m`` active rows; objective units) of the QP's optimal value (the barrier's
duality-gap bound). It is reached by a barrier schedule (t grows by
``growth`` once the point is centred) of damped Newton steps on the equality-
constrained problem, taken in the nullspace of the active equalities (so they
hold to rounding throughout; the active rows must be independent), from a strictly feasible start supplied by the
caller.

Gradients: ``jax.grad`` through ``x`` is the implicit derivative of the optimality residual :func:`residual`
(``custom_vjp``), not a derivative through the iterations. Points that did not
converge get a zero gradient.

The solver used by :mod:`gecko_jax.solve` for the margin LP is specialised
(nullspace form, batch-minor, certified brackets); this one is general and
dense, for the problems of :mod:`gecko_jax.analyses.gait`, which mix equalities that
change per sample with a quadratic objective. Float64 is expected: with
``t_final = 1e6`` the Newton systems are too ill-conditioned for float32.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp

from ..numerics import dense, implicit
from ..numerics.pytree import pytree_dataclass
from .solution import Certified

__all__ = ["QP", "QPSettings", "QPSolution", "solve_qp", "residual", "affine_point", "matvec"]


# The kernel's loops and plain sums (``fold=False``, ``unroll=False``), not its unrolled folds:
# vmapped over a step's samples (gecko_jax.analyses.gait) they compile in less time and run as fast
# (docs/step.md, "Compilation").


def matvec(A, x):
    """``A @ x`` for ``A (m, n)``, ``x (n,)`` (element-wise: see :mod:`gecko_jax.numerics.dense`)."""
    return dense.matvec(A, x, fold=False)


_mv = matvec


_rmv = functools.partial(dense.rmatvec, fold=False)


_mm = functools.partial(dense.matmul, fold=False)


def _factor(H):
    return dense.cholesky(H, unroll=False)


@pytree_dataclass
class QP:
    """One convex QP with switchable rows (arrays; a pytree).

    Attributes:
        c: ``(n,)`` linear objective.
        q: ``(n,)`` diagonal of the quadratic objective, >= 0.
        G: ``(m, n)``, h: ``(m,)`` inequality rows ``G x - h >= 0``.
        w: ``(m,)`` 1 for an active inequality row, 0 for a switched-off one.
        E: ``(k, n)``, e: ``(k,)`` equality rows ``E x = e``.
        active: ``(k,)`` 1 for an active equality row, 0 for a switched-off one.
            The active rows must be linearly independent.
    """

    c: jax.Array
    q: jax.Array
    G: jax.Array
    h: jax.Array
    w: jax.Array
    E: jax.Array
    e: jax.Array
    active: jax.Array


@dataclasses.dataclass(frozen=True)
class QPSettings:
    """Static settings of :func:`solve_qp` (hashable; never traced).

    Attributes:
        t_final: barrier parameter of the returned point (1 / objective
            unit); the optimal value is approximated within ``m / t_final``.
        t_init: barrier parameter of the first stage.
        growth: factor by which t grows once a stage is centred (> 1).
        max_iter: Newton steps in all; a point not finished by then is flagged.
        centering_tol: a stage is centred when half the squared Newton
            decrement (dimensionless) is below this.
        regularization: added to the Hessian's diagonal (in the Newton step and
            the implicit gradient) so that a direction no row and no objective
            term sees gives a zero step instead of a singular system; far below
            any curvature a row contributes (1 / slack^2 >= 1e-2 for slacks up
            to 10 N).
        line_search_steps: backtracking halvings tried per Newton step.
        stop_above: for a feasibility phase: stop at the first centred point
            whose last coordinate exceeds this (``None``: run to ``t_final``).
    """

    t_final: float = 1.0e6
    t_init: float = 1.0
    growth: float = 10.0
    max_iter: int = 400
    centering_tol: float = 1e-10
    regularization: float = 1e-10
    line_search_steps: int = 30
    stop_above: float | None = None

    def __post_init__(self):
        if not (self.t_final > 0 and self.t_init > 0 and self.t_init <= self.t_final):
            raise ValueError(
                f"QPSettings.t_final and t_init must be > 0 with t_init <= t_final; got {self.t_init}, {self.t_final}"
            )
        if not self.growth > 1:
            raise ValueError(f"QPSettings.growth must be > 1; got {self.growth}")
        for name in ("max_iter", "line_search_steps"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"QPSettings.{name} must be >= 1; got {getattr(self, name)}")
        for name in ("centering_tol", "regularization"):
            if not getattr(self, name) > 0:
                raise ValueError(f"QPSettings.{name} must be > 0; got {getattr(self, name)}")


@pytree_dataclass
class QPSolution(Certified):
    """Result of :func:`solve_qp`.

    Attributes:
        x: ``(n,)`` the barrier optimum at ``t`` (differentiable).
        nu: ``(k,)`` equality multipliers (0 on switched-off rows); no gradient.
        t: barrier parameter reached (``t_final`` when converged).
        iterations: Newton steps taken.
        decrement: half the squared Newton decrement at ``x``.
        eq_residual: ``max |E x - e|`` over active rows.
        min_slack: smallest ``G x - h`` over active rows (``inf`` if none).
        converged: reached ``t_final``, centred, strictly feasible, finite.
    """

    x: jax.Array
    nu: jax.Array
    t: jax.Array
    iterations: jax.Array
    decrement: jax.Array
    eq_residual: jax.Array
    min_slack: jax.Array
    converged: jax.Array


def _slacks(qp: QP, x):
    s = _mv(qp.G, x) - qp.h
    on = qp.w > 0
    # Switched-off rows get slack 1: their log and 1/s terms vanish, NaN-free under grad.
    return jnp.where(on, s, 1.0), on


def _barrier_value(qp: QP, x, t):
    s, on = _slacks(qp, x)
    logs = jnp.where(on & (s > 0), jnp.log(jnp.where(s > 0, s, 1.0)), jnp.where(on, -jnp.inf, 0.0))
    return t * (jnp.sum(qp.c * x) + 0.5 * jnp.sum(qp.q * x * x)) - jnp.sum(qp.w * logs)


def residual(y, qp: QP, t):
    """Optimality residual of the barrier problem at ``y = (x, nu)``; zero at the solution.

    ``[t (c + q x) - G^T (w / s) + E_a^T nu,  E_a x - e_a - (1 - active) nu]``
    with ``E_a`` the active equality rows (the last block also pins the
    multipliers of switched-off rows to 0).
    """
    x, nu = y
    s, _ = _slacks(qp, x)
    Ea = qp.E * qp.active[:, None]
    r1 = t * (qp.c + qp.q * x) - _rmv(qp.G, qp.w / s) + _rmv(Ea, nu)
    r2 = _mv(Ea, x) - qp.e * qp.active - (1.0 - qp.active) * nu
    return r1, r2


def _hessian(qp: QP, x, t, reg):
    s, _ = _slacks(qp, x)
    H = _mm(qp.G.T * (qp.w / s**2), qp.G) + jnp.diag(t * qp.q + reg)
    g = t * (qp.c + qp.q * x) - _rmv(qp.G, qp.w / s)
    return H, g, s


def _equality_basis(qp: QP):
    """``(P, Ea, Lk)``: the orthogonal projector ``(n, n)`` onto the active
    equalities' nullspace, the active rows, and the Cholesky factor of
    ``Ea Ea^T + D`` (``D`` = 1 on switched-off rows, which are zero in ``Ea``;
    positive definite because the active rows are independent, checked before
    the solve)."""
    Ea = qp.E * qp.active[:, None]
    n = Ea.shape[1]
    EEt = _mm(Ea, Ea.T) + jnp.diag(1.0 - qp.active)
    Lk = _factor(EEt)
    Einv_E = dense.cho_solve(Lk, Ea)  # (k, n): (E E^T + D)^-1 E
    P = jnp.eye(n, dtype=Ea.dtype) - _mm(Ea.T, Einv_E)
    return P, Ea, Lk


def affine_point(E, e, active, x):
    """The point nearest ``x`` with ``E_a x = e_a`` (active rows; independent)."""
    Ea = E * active[:, None]
    EEt = _mm(Ea, Ea.T) + jnp.diag(1.0 - active)
    return x - _rmv(Ea, dense.spd_solve(EEt, _mv(Ea, x) - e * active, unroll=False))


def _reduced_solve(P, H, b):
    """The step ``x`` in the nullspace (``P x = x``) with ``P H x = P b``."""
    n = H.shape[0]
    eye = jnp.eye(n, dtype=H.dtype)
    Hr = _mm(P, _mm(H, P)) + (eye - P)
    return _mv(P, dense.spd_solve(Hr, _mv(P, b), unroll=False))


def _iterate(qp: QP, x0, settings: QPSettings):
    dt = x0.dtype
    reg = jnp.asarray(settings.regularization, dt)
    t_final = jnp.asarray(settings.t_final, dt)
    alphas_rel = 0.5 ** jnp.arange(settings.line_search_steps, dtype=dt)
    # Steps stay in the equalities' nullspace, so E x = e holds to rounding
    # throughout (a full KKT solve drifts off it: its matrix reaches cond ~1e24).
    P, Ea, Lk = _equality_basis(qp)
    x0 = x0 - _rmv(Ea, dense.cho_solve(Lk, _mv(Ea, x0) - qp.e * qp.active))

    def step(state):
        x, t, it, dec, done = state
        H, g, s = _hessian(qp, x, t, reg)
        dx = _reduced_solve(P, H, -g)
        dec2 = -0.5 * jnp.sum(g * dx)
        centred = dec2 <= settings.centering_tol
        finished = centred & (t >= t_final)
        if settings.stop_above is not None:
            finished = finished | (centred & (x[-1] > settings.stop_above))
        # Largest step that keeps every active row strictly feasible, then backtracking (Armijo).
        Gd = _mv(qp.G, dx)
        shrink = (qp.w > 0) & (Gd < 0)
        a_max = jnp.minimum(1.0, 0.99 * jnp.min(jnp.where(shrink, -s / jnp.where(shrink, Gd, -1.0), jnp.inf)))
        alphas = a_max * alphas_rel
        phi0 = _barrier_value(qp, x, t)
        # Along the step the slacks are linear in alpha and the objective quadratic.
        on = qp.w > 0
        sa = s[None, :] + alphas[:, None] * Gd[None, :]
        logs = jnp.where(on & (sa > 0), jnp.log(jnp.where(sa > 0, sa, 1.0)), jnp.where(on, -jnp.inf, 0.0))
        xa = x[None, :] + alphas[:, None] * dx[None, :]
        obj = jnp.sum(qp.c * xa, -1) + 0.5 * jnp.sum(qp.q * xa * xa, -1)
        phis = t * obj - jnp.sum(qp.w * logs, -1)
        # Near the optimum at large t the decrease falls below phi's rounding
        # (eps |phi|, with |phi| ~ t * objective): accept a step within it.
        noise = 64.0 * jnp.finfo(dt).eps * (1.0 + jnp.abs(phi0))
        ok = phis <= phi0 + 0.25 * alphas * jnp.sum(g * dx) + noise
        alpha = jnp.where(jnp.any(ok), alphas[jnp.argmax(ok)], 0.0)
        x_next = jnp.where(centred, x, x + alpha * dx)
        t_next = jnp.where(centred, jnp.minimum(t * settings.growth, t_final), t)
        return x_next, jnp.where(finished, t, t_next), it + 1, dec2, finished

    def cond(state):
        *_, it, _, done = state
        return (~done) & (it < settings.max_iter)

    init = (
        x0,
        jnp.asarray(settings.t_init, dt),
        jnp.asarray(0, jnp.int32),
        jnp.asarray(jnp.inf, dt),
        jnp.asarray(False),
    )
    x, t, it, dec, done = jax.lax.while_loop(cond, step, init)
    _, g, _ = _hessian(qp, x, t, reg)
    nu = -dense.cho_solve(Lk, _mv(Ea, g))
    s = _mv(qp.G, x) - qp.h
    min_slack = jnp.min(jnp.where(qp.w > 0, s, jnp.inf))
    eq = jnp.max(jnp.where(qp.active > 0, jnp.abs(_mv(qp.E, x) - qp.e), 0.0))
    converged = done & jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(nu)) & (min_slack > 0)
    return QPSolution(x, nu, t, it, dec, eq, min_slack, converged)


@functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
def _solve(qp: QP, x0, settings: QPSettings) -> QPSolution:
    return _iterate(qp, x0, settings)


def _solve_fwd(qp, x0, settings):
    sol = _iterate(qp, x0, settings)
    return sol, (sol, qp, x0)


def _solve_bwd(settings, res, cot):
    sol, qp, x0 = res
    t = jax.lax.stop_gradient(sol.t)
    H, _, _ = _hessian(qp, sol.x, t, settings.regularization)
    P, Ea, Lk = _equality_basis(qp)

    def solve(y_bar):
        # The KKT system [[H, E_a^T], [E_a, -D]] (symmetric) against (x_bar, 0),
        # solved in the nullspace like the forward steps.
        x_bar, _ = y_bar
        u_x = _reduced_solve(P, H, x_bar)
        return u_x, dense.cho_solve(Lk, _mv(Ea, x_bar - _mv(H, u_x)))

    y_bar = (cot.x, jnp.zeros_like(sol.nu))
    qp_bar = implicit.root_vjp(lambda y, p: residual(y, p, t), (sol.x, sol.nu), qp, y_bar, solve)
    ok = sol.converged
    qp_bar = jax.tree_util.tree_map(lambda g: jnp.where(ok & jnp.isfinite(g), g, 0.0), qp_bar)
    return qp_bar, jnp.zeros_like(x0)


_solve.defvjp(_solve_fwd, _solve_bwd)


def solve_qp(qp: QP, x0, settings: QPSettings = QPSettings()) -> QPSolution:
    """Solve one switchable-row QP from a strictly feasible ``x0`` (``G x0 - h > 0``
    on active rows; ``x0`` is first projected onto ``E x = e``).

    ``x0`` gets no gradient: the solution does not depend on it.
    """
    return _solve(qp, jax.lax.stop_gradient(x0), settings)
