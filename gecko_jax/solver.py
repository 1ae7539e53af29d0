"""The smoothed stability margin: a log-barrier solve of the margin LP in JAX.

The LP (model.md)::

    d* = max_{C, d} d   s.t.  W C = b,   (a_i . C - p_i) / ||a_i|| >= d  for every row i

is replaced by its barrier problem at a final barrier parameter ``t``::

    d_t = argmax_{C, d}  d + (1/t) sum_i log s_i,   s_i = (a_i . C - p_i)/||a_i|| - d,   W C = b.

The returned margin is the ``d`` of the barrier optimum. At the exact
barrier optimum ``d* - m/t <= d_t <= d*`` (``m`` rows): the duality-gap bound,
reported as ``gap_bound``.

Forward solve: equilibrium is held exactly by writing ``C = C_p + N lam``
(``N`` an orthonormal nullspace basis of ``W``, ``C_p`` its pseudo-inverse
solution), computed once per robot by a rank-revealing SVD. Newton steps follow a
fixed schedule of barrier parameters (no data-dependent Python control flow,
so it jits and vmaps); each step is the longer of the damped step
``1/(1+delta)`` (``delta`` the Newton decrement; always strictly feasible for
this self-concordant barrier) and a full step cut to 90% of the way to the
boundary.

Gradient: implicit differentiation of the KKT residual of the barrier problem
in the full space ``(C, d, nu)`` (:func:`kkt_residual`), which is basis-free:
nothing is differentiated through the SVD or the Newton iterations.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from . import statics
from .validation import check_limit, check_problem, check_robot

__all__ = ["BarrierSettings", "MarginSolution", "solve_margin", "margin", "kkt_residual"]


@dataclasses.dataclass(frozen=True)
class BarrierSettings:
    """Static settings of the barrier solve (hashable; never traced).

    Attributes:
        t0: first barrier parameter, 1/N.
        t_final: last barrier parameter, 1/N; the gap bound is ``m / t_final`` N.
        stages: number of barrier parameters, geometric from ``t0`` to ``t_final``.
        newton_steps: damped Newton steps per stage.
        polish_steps: extra Newton steps at ``t_final``.
        decrement_tol: Newton decrement at the returned point above which the
            solve is flagged as not converged; ``None`` picks by dtype
            (1e-3 in float64, 3e-2 in float32).
        chunk_size: batch elements evaluated together (``lax.map`` batch size);
            bounds memory for large grids.

    The knob that trades accuracy for speed is ``t_final`` together with
    ``stages``/``newton_steps``; see :meth:`fast`.
    """

    t0: float = 3.0
    t_final: float = 2.0e4
    stages: int = 5
    newton_steps: int = 6
    polish_steps: int = 3
    decrement_tol: Optional[float] = None
    chunk_size: int = 4096

    def __post_init__(self):
        if not (self.t0 > 0 and self.t_final >= self.t0):
            raise ValueError(f"BarrierSettings: need 0 < t0 <= t_final; got t0={self.t0}, t_final={self.t_final}")
        for name in ("stages", "newton_steps", "chunk_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"BarrierSettings.{name} must be >= 1; got {getattr(self, name)}")
        if self.polish_steps < 0:
            raise ValueError(f"BarrierSettings.polish_steps must be >= 0; got {self.polish_steps}")

    @classmethod
    def for_dtype(cls, dtype) -> "BarrierSettings":
        """Defaults: float64 reaches |d_t - d*| <= m / 2e4; float32 stops at
        ``t_final = 5e3``, where its Newton systems stay well conditioned."""
        if jnp.dtype(dtype) == jnp.float64:
            return cls()
        return cls(t_final=5.0e3)

    @classmethod
    def fast(cls) -> "BarrierSettings":
        """A 5x coarser gap bound (m / 4e3) for 26 instead of 33 Newton steps."""
        return cls(t_final=4.0e3, stages=4, newton_steps=6, polish_steps=2)

    def schedule(self) -> np.ndarray:
        ts = np.geomspace(self.t0, self.t_final, self.stages)
        return np.concatenate([np.repeat(ts, self.newton_steps), np.full(self.polish_steps, self.t_final)])

    @property
    def iterations(self) -> int:
        return self.stages * self.newton_steps + self.polish_steps

    def tolerance(self, dtype) -> float:
        if self.decrement_tol is not None:
            return float(self.decrement_tol)
        return 1e-3 if jnp.dtype(dtype) == jnp.float64 else 3e-2


@dataclasses.dataclass(frozen=True)
class MarginSolution:
    """Result of :func:`solve_margin`; every array has the batch shape ``(...)`` in front.

    Attributes:
        margin: smoothed stability margin ``d_t``, N.
        forces_body: ``(..., n_feet, 3)`` contact force of the surface on the
            robot at each foot, body frame, N.
        forces_foot: ``(..., n_feet, 3)`` the same as (F_L, F_T, F_N), foot frame, N.
        tail_force: ``(...)`` tail normal force, N (0 without a tail).
        gap_bound: ``m / t_final``, N: at the barrier optimum ``d* - gap_bound <= margin <= d*``.
        eq_residual: ``max |W C - b|``, N (and N m for moments).
        decrement: Newton decrement at the returned point (dimensionless).
        min_slack: smallest normalized slack ``s_i`` at the returned point, N (> 0).
        iterations: Newton steps taken (fixed by the schedule).
        converged: finite, strictly feasible, decrement below tolerance and
            equilibrium held. Where False, ``margin`` must not be trusted.
    """

    margin: jax.Array
    forces_body: jax.Array
    forces_foot: jax.Array
    tail_force: jax.Array
    gap_bound: jax.Array
    eq_residual: jax.Array
    decrement: jax.Array
    min_slack: jax.Array
    iterations: int
    converged: jax.Array


jax.tree_util.register_dataclass(
    MarginSolution,
    data_fields=[
        "margin", "forces_body", "forces_foot", "tail_force", "gap_bound",
        "eq_residual", "decrement", "min_slack", "converged",
    ],
    meta_fields=["iterations"],
)


@dataclasses.dataclass(frozen=True)
class _Static:
    n_feet: int
    has_tail: bool
    lateral_internal: bool
    settings: BarrierSettings


def _theta_rows(theta, static: _Static):
    return statics.dense_rows(theta["A"], theta["p"], theta["phi"], static.has_tail, static.lateral_internal)


def kkt_residual(x, theta, t, static: _Static):
    """Optimality residual of the barrier problem, scaled by ``t``.

    ``x = concat(C, [d], nu)``; ``theta`` a dict with ``foot_positions (n, 3)``,
    ``tail_position (3,)`` or None, ``mass``, ``A (k, 3)``, ``p (k,)``,
    ``incline`` (rad) and ``phi (n,)`` (rad). With
    ``L = t d + sum_i log s_i + nu . (W C - b)`` the residual is
    ``(dL/dC, dL/dd, W C - b)``; it vanishes at the barrier optimum.
    """
    W = statics.equilibrium_matrix(theta["foot_positions"], theta["tail_position"], static.lateral_internal)
    b = statics.equilibrium_rhs(theta["mass"], theta["incline"], static.lateral_internal)
    A_hat, p_hat = _theta_rows(theta, static)
    nC = W.shape[1]
    C, d, nu = x[:nC], x[nC], x[nC + 1 :]
    s = A_hat @ C - p_hat - d
    inv = 1.0 / s
    r_C = A_hat.T @ inv + W.T @ nu
    r_d = t - jnp.sum(inv)
    r_nu = W @ C - b
    return jnp.concatenate([r_C, r_d[None], r_nu])


def _basis(W):
    """Orthonormal nullspace ``N (nC, k)`` and pseudo-inverse ``(nC, r)`` of ``W`` (full row rank)."""
    W = jax.lax.stop_gradient(W)
    U, S, Vt = jnp.linalg.svd(W, full_matrices=True)
    r = W.shape[0]
    N = Vt[r:].T
    pinv = Vt[:r].T @ (U.T / S[:, None])
    return N, pinv


def _block_rows(theta, basis, static: _Static):
    """Rows in nullspace coordinates: ``s = G lam + c - d``. ``G (m, k)``, ``c (m,)``."""
    N, pinv = basis
    n, lat = static.n_feet, static.lateral_internal
    E = jnp.asarray(statics.force_basis(lat), dtype=N.dtype)
    q = E.shape[1]
    A, p = theta["A"], theta["p"]
    norms = jnp.linalg.norm(A, axis=-1)
    a_q = statics.foot_rows_body(A, theta["phi"]) @ E / norms[:, None]  # (n, k, q)
    b = statics.equilibrium_rhs(theta["mass"], theta["incline"], lat)
    Cp = pinv @ b
    K = N.shape[1]
    G = jnp.einsum("nkq,nqj->nkj", a_q, N[: n * q].reshape(n, q, K)).reshape(-1, K)
    c = (jnp.einsum("nkq,nq->nk", a_q, Cp[: n * q].reshape(n, q)) - p / norms).reshape(-1)
    if static.has_tail:
        G = jnp.concatenate([G, N[-1:]], 0)
        c = jnp.concatenate([c, Cp[-1:]])
    return G, c, Cp


def _cholesky_solve(H, g):
    """Solve ``H x = g`` for a small SPD ``H`` by an unrolled Cholesky factorization.

    Unrolled over the static size so that, under ``vmap``, every operation is
    element-wise over the batch: on XLA's CPU backend that is several times
    faster than a batched LAPACK-style factorization of tiny matrices.
    """
    K = H.shape[0]
    L = [[None] * K for _ in range(K)]
    for j in range(K):
        acc = H[j, j]
        for k in range(j):
            acc = acc - L[j][k] * L[j][k]
        L[j][j] = jnp.sqrt(acc)
        inv = 1.0 / L[j][j]
        for i in range(j + 1, K):
            acc = H[i, j]
            for k in range(j):
                acc = acc - L[i][k] * L[j][k]
            L[i][j] = acc * inv
    y = [None] * K
    for i in range(K):
        acc = g[i]
        for k in range(i):
            acc = acc - L[i][k] * y[k]
        y[i] = acc / L[i][i]
    x = [None] * K
    for i in reversed(range(K)):
        acc = y[i]
        for k in range(i + 1, K):
            acc = acc - L[k][i] * x[k]
        x[i] = acc / L[i][i]
    return jnp.stack(x)


def _newton_system(B, c, z, t):
    # Products are written as broadcast-multiply-reduce rather than matmuls:
    # under vmap, XLA's CPU backend fuses these, while batched dot_generals of
    # (17 x 8) matrices run far below its element-wise throughput.
    s = jnp.sum(B * z, axis=1) + c
    w = 1.0 / s
    g = -jnp.sum(B * w[:, None], axis=0)
    g = g.at[-1].add(-t)
    Bw = B * w[:, None]
    H = jnp.sum(Bw[:, :, None] * Bw[:, None, :], axis=0)
    # Jacobi scaling: slacks span many decades near the optimum, and the
    # scaled system keeps Cholesky usable in float32.
    dinv = jax.lax.rsqrt(jnp.diagonal(H))
    dz = -dinv * _cholesky_solve(H * dinv[:, None] * dinv[None, :], g * dinv)
    ok = jnp.all(jnp.isfinite(dz))
    # A failed factorization takes no step and is reported through an
    # infinite decrement, so the point is flagged rather than poisoned.
    dz = jnp.where(ok, dz, 0.0)
    dec = jnp.where(ok, jnp.sqrt(jnp.maximum(-g @ dz, 0.0)), jnp.inf)
    return s, dz, dec


def _forward(theta, basis, static: _Static):
    settings = static.settings
    G, c, Cp = _block_rows(theta, basis, static)
    dtype = G.dtype
    B = jnp.concatenate([G, -jnp.ones((G.shape[0], 1), dtype)], 1)
    z0 = jnp.zeros(B.shape[1], dtype).at[-1].set(jnp.min(c) - 1.0)

    def step(z, t):
        s, dz, dec = _newton_system(B, c, z, t)
        ds = jnp.sum(B * dz, axis=1)
        # The damped step 1/(1+delta) is always feasible and decreases the
        # barrier (self-concordance); the longer step, a full Newton step cut
        # to 90% of the way to the nearest boundary, is taken when it is
        # longer, which shortens the path-following by about half. The cap
        # also guards the damped step against float32 rounding.
        worst = jnp.max(-ds / s)
        to_boundary = jnp.where(worst > 0, 0.9 / jnp.where(worst > 0, worst, 1.0), jnp.inf)
        safe = 1.0 / (1.0 + jnp.where(jnp.isfinite(dec), dec, 0.0))
        alpha = jnp.minimum(jnp.maximum(safe, jnp.minimum(1.0, to_boundary)), to_boundary)
        return z + alpha * dz, None

    ts = jnp.asarray(settings.schedule(), dtype)
    z, _ = jax.lax.scan(step, z0, ts)
    s, _, dec = _newton_system(B, c, z, ts[-1])
    N, _ = basis
    C = Cp + N @ z[:-1]
    return C, z[-1], dec, jnp.min(s)


@functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
def _solve_point(theta, basis, static: _Static):
    C, d, dec, smin = _forward(theta, basis, static)
    return C, d, dec, smin


def _multiplier(C, d, theta, basis, static: _Static):
    A_hat, p_hat = _theta_rows(theta, static)
    s = A_hat @ C - p_hat - d
    _, pinv = basis
    return -pinv.T @ (A_hat.T @ (1.0 / s))


def _solve_point_fwd(theta, basis, static):
    C, d, dec, smin = _forward(theta, basis, static)
    nu = _multiplier(C, d, theta, basis, static)
    return (C, d, dec, smin), (theta, basis, jnp.concatenate([C, d[None], nu]))


def _solve_point_bwd(static, res, cts):
    theta, basis, x = res
    C_bar, d_bar = cts[0], cts[1]
    t = static.settings.t_final
    nC = C_bar.shape[0]
    K = jax.jacfwd(kkt_residual)(x, theta, t, static)
    rhs = jnp.concatenate([C_bar, d_bar[None], jnp.zeros(x.shape[0] - nC - 1, x.dtype)])
    w = jnp.linalg.solve(K.T, rhs)
    _, vjp = jax.vjp(lambda th: kkt_residual(x, th, t, static), theta)
    (theta_bar,) = vjp(-w)
    return theta_bar, jax.tree_util.tree_map(jnp.zeros_like, basis)


_solve_point.defvjp(_solve_point_fwd, _solve_point_bwd)


def _solve_one(theta, basis, static: _Static):
    C, d, dec, smin = _solve_point(theta, basis, static)
    W = statics.equilibrium_matrix(theta["foot_positions"], theta["tail_position"], static.lateral_internal)
    b = statics.equilibrium_rhs(theta["mass"], theta["incline"], static.lateral_internal)
    eq = jnp.max(jnp.abs(W @ jax.lax.stop_gradient(C) - b))
    feet, tail = statics.unpack_forces(C, static.n_feet, static.has_tail, static.lateral_internal)
    R = statics.foot_rotation(theta["phi"])
    feet_foot = jnp.einsum("nji,nj->ni", R, feet)
    return d, feet, feet_foot, tail, eq, dec, smin


def _resolve_dtype(dtype, *arrays):
    if dtype is not None:
        return jnp.dtype(dtype)
    dt = jnp.result_type(*[jnp.asarray(a) for a in arrays])
    if not jnp.issubdtype(dt, jnp.floating):
        dt = jnp.result_type(float)
    return jnp.dtype(dt)


def solve_batch_unchecked(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, settings, dtype):
    """The batch solve behind :func:`solve_margin`, without input checks (callers validate)."""
    cast = lambda x: None if x is None else jnp.asarray(x, dtype)
    fp, tp, mass = cast(robot.foot_positions), cast(robot.tail_position), cast(robot.mass)
    A, p = cast(A), cast(p)
    incline = jnp.deg2rad(cast(incline_deg))
    phi = jnp.deg2rad(cast(foot_angles_deg))
    n = fp.shape[0]
    batch = jnp.broadcast_shapes(incline.shape, phi.shape[:-1])
    incline = jnp.broadcast_to(incline, batch).reshape(-1)
    phi = jnp.broadcast_to(phi, batch + (n,)).reshape(-1, n)
    static = _Static(n, tp is not None, lateral_internal, settings)
    W = statics.equilibrium_matrix(fp, tp, lateral_internal)
    basis = _basis(W)
    fixed = dict(foot_positions=fp, tail_position=tp, mass=mass, A=A, p=p)

    def one(args):
        inc, ph = args
        return _solve_one(dict(fixed, incline=inc, phi=ph), basis, static)

    size = incline.shape[0]
    if size <= settings.chunk_size:
        out = jax.vmap(one)((incline, phi))
    else:
        out = jax.lax.map(one, (incline, phi), batch_size=settings.chunk_size)
    d, feet, feet_foot, tail, eq, dec, smin = out
    tol = settings.tolerance(dtype)
    eq_tol = (1e-8 if dtype == jnp.float64 else 1e-3) * (1.0 + mass * statics.GRAVITY)
    converged = jnp.isfinite(d) & (dec <= tol) & (smin > 0) & (eq <= eq_tol)
    m = n * A.shape[0] + int(tp is not None)
    rs = lambda x, extra=(): x.reshape(batch + extra)
    return MarginSolution(
        margin=rs(d),
        forces_body=rs(feet, (n, 3)),
        forces_foot=rs(feet_foot, (n, 3)),
        tail_force=rs(tail),
        gap_bound=jnp.full(batch, m / settings.t_final, dtype),
        eq_residual=rs(eq),
        decrement=rs(dec),
        min_slack=rs(smin),
        iterations=settings.iterations,
        converged=rs(converged),
    )


_solve_batch = jax.jit(solve_batch_unchecked, static_argnames=("lateral_internal", "settings", "dtype"))


def solve_margin(
    robot,
    adhesion,
    incline_deg,
    foot_angles_deg,
    *,
    lateral_internal: bool = True,
    settings: Optional[BarrierSettings] = None,
    dtype=None,
) -> MarginSolution:
    """Smoothed stability margin with contact forces and diagnostics.

    Args:
        robot: :class:`gecko_jax.Robot`.
        adhesion: a contact limit (``DirectionalAdhesion`` or any object with
            ``rows() -> (A (k, 3), p (k,))`` in the foot frame), shared by all feet.
        incline_deg: ``(...)`` surface incline, degrees (0 floor, 90 wall, 180 ceiling).
        foot_angles_deg: ``(..., n_feet)`` foot angles phi_n about Z, degrees.
        lateral_internal: if False, the body-frame X force of every foot is
            fixed to 0 (StickyBot's fore-aft-only actuation).
        settings: :class:`BarrierSettings`; default ``BarrierSettings.for_dtype(dtype)``.
        dtype: float dtype of the solve; default inferred from the angle
            inputs (float64 needs ``jax_enable_x64``).

    Returns:
        :class:`MarginSolution` with leading batch shape
        ``broadcast(incline_deg.shape, foot_angles_deg.shape[:-1])``.

    Raises:
        ValueError: on invalid inputs (checked on concrete values, before any solve).
    """
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    dtype = _resolve_dtype(dtype, incline_deg, foot_angles_deg)
    settings = BarrierSettings.for_dtype(dtype) if settings is None else settings
    A, p = adhesion.rows()
    return _solve_batch(
        robot, A, p, incline_deg, foot_angles_deg,
        lateral_internal=bool(lateral_internal), settings=settings, dtype=dtype,
    )


def margin(robot, adhesion, incline_deg, foot_angles_deg, **kwargs):
    """Smoothed stability margin, N, of the batch shape (see :func:`solve_margin`).

    Differentiable with ``jax.grad`` with respect to every array in ``robot``,
    ``adhesion``, ``incline_deg`` and ``foot_angles_deg`` (implicit gradient of
    the barrier optimum).
    """
    return solve_margin(robot, adhesion, incline_deg, foot_angles_deg, **kwargs).margin
