"""The stability margin in JAX: a primal-dual interior-point solve of the margin LP.

The LP (model.md)::

    d* = max_{C, d} d   s.t.  W C = b,   (a_i . C - p_i) / ||a_i|| >= d  for every row i

Two values can be asked of it (:class:`BarrierSettings`):

* the **smoothed margin** (default, ``t_final`` finite): the ``d`` of the
  log-barrier optimum ``argmax d + (1/t) sum_i log s_i`` with
  ``s_i = (a_i . C - p_i)/||a_i|| - d``; it is a smooth function of every
  input, ``d* - m/t <= d_t <= d*`` (``m`` rows, the gap bound), and
  ``jax.grad`` through it is exact (implicit differentiation of its
  optimality conditions, :func:`kkt_residual`);
* the **exact LP margin** (``t_final = inf``, :meth:`BarrierSettings.exact`):
  the same method driven to the LP optimum; its gradient is the
  envelope-theorem (dual) gradient of ``d*``.

Every point also gets a **certified bracket** ``lower <= d* <= upper``:
``lower`` is the margin of the primal point returned (it satisfies
equilibrium exactly and every row with slack ``>= lower``), ``upper`` the
objective of a dual-feasible point (nonnegative row multipliers that sum to
one and balance in the nullspace), so the bracket holds by weak duality, up to
floating-point rounding, whether or not the iteration converged.

Forward solve: equilibrium is held exactly by writing ``C = C_p + N lam``
(``N`` an orthonormal nullspace basis of ``W``, ``C_p`` its pseudo-inverse
solution, both from a rank-revealing SVD once per robot). In these
coordinates the problem is ``max d s.t. s = B z + c >= 0`` with ``z = (lam, d)``.
A Mehrotra predictor-corrector method runs on it with a centering target
floored at ``mu = 1/t_final`` (so it ends on the barrier optimum, not at the
LP vertex), each point stopping on its own test; a chunk's ``while_loop``
ends when all its points have stopped.

NOTE: the iteration is written batch-minor (every array ``(..., batch)``,
small dimensions unrolled in Python) rather than as a ``vmap`` of the
single-problem solve: on XLA's CPU backend that layout fuses the per-point
arithmetic into element-wise passes over the batch and measured about twice
the throughput (model.md, solver notes). The single problem is the batch of
one; ``vmap`` of the public functions still works (e.g. over robots).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from . import statics
from .validation import check_limit, check_problem, check_robot

__all__ = ["BarrierSettings", "MarginSolution", "solve_margin", "margin", "kkt_residual", "check_settings"]


@dataclasses.dataclass(frozen=True)
class BarrierSettings:
    """Static settings of the margin solve (hashable; never traced).

    Attributes:
        t_final: barrier parameter of the returned point, 1/N; the smoothing
            bias is at most ``m / t_final`` N (the gap bound). ``math.inf``
            asks for the exact LP margin (:meth:`exact`).
        max_iter: iteration cap; a point not stopped by then is flagged.
        decrement_tol: smoothed mode: the barrier Newton decrement
            (dimensionless) at the returned point above which it is flagged;
            ``None`` picks by dtype (1e-3 float64; 0.25 float32, whose
            rounding floor it is on heavy robots). The margin's accuracy is
            certified by the bracket; the decrement guards the implicit
            gradient, which assumes the barrier optimum.
        bracket_tol: N. Smoothed mode: largest ``upper - margin`` accepted
            (so ``d* - bracket_tol <= margin <= d*`` is certified); ``None``
            is ``1.125 m / t_final`` in float64 and ``2 m / t_final`` in
            float32 (the exact barrier optimum has ``upper - margin = m /
            t_final``; the rest is headroom for a point centred only to the
            decrement tolerance, or in float32 to its rounding floor) plus a
            rounding allowance. Exact mode: largest ``upper - lower``;
            ``None`` is 1e-7 N plus the allowance. Exact mode needs float64:
            in float32 the LP's own conditioning leaves its last digits to
            rounding.
        chunk_size: points solved together (one ``while_loop``); bounds
            memory and keeps each pass over the chunk in cache.
    """

    t_final: float = 2.0e4
    max_iter: int = 40
    decrement_tol: Optional[float] = None
    bracket_tol: Optional[float] = None
    chunk_size: int = 2048

    def __post_init__(self):
        if not (self.t_final > 0):
            raise ValueError(f"BarrierSettings.t_final must be > 0 (1/N) or math.inf (exact LP); got {self.t_final}")
        for name in ("max_iter", "chunk_size"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"BarrierSettings.{name} must be >= 1; got {getattr(self, name)}")
        for name in ("decrement_tol", "bracket_tol"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"BarrierSettings.{name} must be > 0 or None; got {v}")

    @classmethod
    def for_dtype(cls, dtype) -> "BarrierSettings":
        """Defaults: float64 smooths at ``t_final = 2e4`` (gap m/2e4 N); float32
        at ``t_final = 5e3``, where its Newton systems stay well conditioned."""
        if jnp.dtype(dtype) == jnp.float64:
            return cls()
        return cls(t_final=5.0e3)

    @classmethod
    def fast(cls) -> "BarrierSettings":
        """A 5x coarser gap bound (m / 4e3 N): fewer iterations on big grids."""
        return cls(t_final=4.0e3)

    @classmethod
    def exact(cls, **kw) -> "BarrierSettings":
        """The exact LP margin d* (``t_final = inf``), certified to ``bracket_tol``."""
        return cls(t_final=math.inf, **kw)

    @property
    def is_exact(self) -> bool:
        return math.isinf(self.t_final)

    @property
    def mu_target(self) -> float:
        return 0.0 if self.is_exact else 1.0 / self.t_final

    def tolerance(self, dtype) -> float:
        """The decrement tolerance used for ``converged`` (smoothed mode)."""
        if self.decrement_tol is not None:
            return float(self.decrement_tol)
        return 1e-3 if jnp.dtype(dtype) == jnp.float64 else 0.25


@dataclasses.dataclass(frozen=True)
class MarginSolution:
    """Result of :func:`solve_margin`; every array has the batch shape ``(...)`` in front.

    Attributes:
        margin: the margin, N: the smoothed ``d_t`` (or, in exact mode, ``lower``);
            ``nan`` where ``converged`` is False.
        lower: certified lower bound on the exact LP margin d*, N: the margin
            of the primal point found (its forces are ``forces_*``). Always
            ``margin <= lower`` in smoothed mode.
        upper: certified upper bound on d*, N (a dual objective); ``inf`` where
            no dual-feasible point was found.
        forces_body: ``(..., n_feet, 3)`` contact force of the surface on the
            robot at each foot, body frame, N.
        forces_foot: ``(..., n_feet, 3)`` the same as (F_L, F_T, F_N), foot frame, N.
        tail_force: ``(...)`` tail normal force, N (0 without a tail).
        gap_bound: smoothing bias bound ``m / t_final``, N (0 in exact mode):
            at the barrier optimum ``d* - gap_bound <= margin <= d*``.
        eq_residual: ``max |W C - b|``, N (and N m for moments).
        decrement: barrier Newton decrement at the returned point
            (dimensionless; 0 in exact mode).
        min_slack: smallest slack ``s_i`` (N) at the returned point.
        iterations: ``(...)`` interior-point iterations taken by each point.
        converged: finite, strictly feasible, equilibrium held, bracket no
            wider than ``bracket_tol`` and (smoothed) decrement below
            tolerance. Where False, ``margin`` is ``nan``; the other fields
            stay for inspection.
    """

    margin: jax.Array
    lower: jax.Array
    upper: jax.Array
    forces_body: jax.Array
    forces_foot: jax.Array
    tail_force: jax.Array
    gap_bound: jax.Array
    eq_residual: jax.Array
    decrement: jax.Array
    min_slack: jax.Array
    iterations: jax.Array
    converged: jax.Array


jax.tree_util.register_dataclass(
    MarginSolution,
    data_fields=[
        "margin", "lower", "upper", "forces_body", "forces_foot", "tail_force", "gap_bound",
        "eq_residual", "decrement", "min_slack", "iterations", "converged",
    ],
    meta_fields=[],
)


@dataclasses.dataclass(frozen=True)
class _Static:
    n_feet: int
    has_tail: bool
    lateral_internal: bool
    settings: BarrierSettings


def _theta_rows(theta, static: _Static):
    return statics.dense_rows(theta["A"], theta["p"], theta["phi"], static.has_tail, static.lateral_internal)


def _equilibrium(theta, static: _Static):
    W = statics.equilibrium_matrix(theta["foot_positions"], theta["tail_position"], static.lateral_internal)
    b = statics.equilibrium_rhs(theta["mass"], theta["incline"], static.lateral_internal)
    return W, b


def kkt_residual(x, theta, t, static: _Static):
    """Optimality residual of the barrier problem, scaled by ``t``.

    ``x = concat(C, [d], nu)``; ``theta`` a dict with ``foot_positions (n, 3)``,
    ``tail_position (3,)`` or None, ``mass``, ``A (k, 3)``, ``p (k,)``,
    ``incline`` (rad) and ``phi (n,)`` (rad). With
    ``L = t d + sum_i log s_i + nu . (W C - b)`` the residual is
    ``(dL/dC, dL/dd, W C - b)``; it vanishes at the barrier optimum.
    """
    W, b = _equilibrium(theta, static)
    A_hat, p_hat = _theta_rows(theta, static)
    nC = W.shape[1]
    C, d, nu = x[:nC], x[nC], x[nC + 1 :]
    s = A_hat @ C - p_hat - d
    inv = 1.0 / s
    r_C = A_hat.T @ inv + W.T @ nu
    r_d = t - jnp.sum(inv)
    r_nu = W @ C - b
    return jnp.concatenate([r_C, r_d[None], r_nu])


def _lagrangian(theta, C, d, lam, nu, static: _Static):
    """LP Lagrangian ``d + lam . s + nu . (W C - b)``: its theta-gradient at a
    primal-dual optimum is the gradient of d* (envelope theorem)."""
    W, b = _equilibrium(theta, static)
    A_hat, p_hat = _theta_rows(theta, static)
    s = A_hat @ C - p_hat - d
    return d + lam @ s + nu @ (W @ C - b)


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


# ----------------------------------------------------------------------------
# Small dense linear algebra over arrays ``(K, K, ...)``: every operation is
# element-wise over the trailing batch axes. On XLA's CPU backend that is
# several times faster than a batched LAPACK-style factorization of tiny
# matrices.


#: Largest system size factored fully unrolled; larger ones use a loop over
#: columns (more flops, but compile time stays flat: an unrolled K = 20
#: factorization took ~25 s to compile).
UNROLL_MAX = 10


def _cholesky(H, reg):
    """Jacobi-scaled, regularized Cholesky factor of ``H (K, K, ...)``.

    Returns ``(L, dinv)`` with ``L L^T = S H S + reg I``, ``S = diag(dinv)``.
    The scaling keeps the factorization usable in float32 as slacks span many
    decades. A pivot below ``PIVOT_FLOOR`` (a direction that no row, or
    only rounding, constrains: a force the limit surfaces leave free) is
    replaced by a huge one, which zeroes the step along it instead of
    amplifying rounding into it (Wright's modified Cholesky for interior
    points). ``L`` is a list of lists (unrolled, K <= :data:`UNROLL_MAX`) or
    a ``(K, K, ...)`` array.
    """
    K = H.shape[0]
    diag = jnp.stack([H[i, i] for i in range(K)])
    # The floor (eps of the largest diagonal) keeps a column that no row
    # touches -- zero up to rounding -- from being scaled up to unit size,
    # which would amplify its rounding into a huge step along a free force.
    # The last column (d's, all -1) has the largest diagonal, sum_i D_i: the
    # other columns' entries are rows of norm <= 1 in an orthonormal basis.
    floor = float(jnp.finfo(H.dtype).eps) * H[K - 1, K - 1] + jnp.finfo(H.dtype).tiny
    dinv = jax.lax.rsqrt(jnp.maximum(diag, floor))
    if K > UNROLL_MAX:
        return _cholesky_loop(H * dinv[:, None] * dinv[None, :], reg), dinv
    L = [[None] * K for _ in range(K)]
    for j in range(K):
        acc = H[j, j] * dinv[j] * dinv[j] + reg
        for k in range(j):
            acc = acc - L[j][k] * L[j][k]
        L[j][j] = _pivot(acc)
        inv = 1.0 / L[j][j]
        for i in range(j + 1, K):
            acc = H[i, j] * dinv[i] * dinv[j]
            for k in range(j):
                acc = acc - L[i][k] * L[j][k]
            L[i][j] = acc * inv
    return L, dinv


def _pivot(acc):
    small = acc <= _PIVOT_FLOOR[acc.dtype == jnp.float64]
    return jnp.where(small, _HUGE[acc.dtype == jnp.float64], jnp.sqrt(jnp.where(small, 1.0, acc)))


#: Pivot floor (relative to the unit scaled diagonal) and the pivot that
#: replaces a smaller one, for (float32, float64).
_PIVOT_FLOOR = (1e-5, 1e-11)
_HUGE = (1e18, 1e100)


def _cholesky_loop(Hs, reg):
    """Right-looking Cholesky of ``Hs + reg I`` as a ``fori_loop`` over columns."""
    K = Hs.shape[0]
    idx = jnp.arange(K).reshape((K,) + (1,) * (Hs.ndim - 2))
    Hs = Hs + reg * (idx == idx.reshape((1, K) + (1,) * (Hs.ndim - 2)))

    def column(j, A):
        ljj = _pivot(A[j, j])
        below = jnp.where(idx > j, A[:, j] / ljj, 0.0)
        A = A - below[:, None] * below[None, :]
        return A.at[:, j].set(jnp.where(idx == j, ljj, below))

    A = jax.lax.fori_loop(0, K, column, Hs)
    return jnp.where(idx >= idx.reshape((1, K) + (1,) * (Hs.ndim - 2)), A, 0.0)


def _chol_solve(factor, g, size=None):
    """Solve ``H x = g`` with the factor of :func:`_cholesky`; ``size`` uses the
    leading ``size x size`` block only (it factors the leading block of ``H``)."""
    L, dinv = factor
    K = len(L) if size is None else size
    if not isinstance(L, list):
        return _chol_solve_loop(L[:K, :K], g[:K] * dinv[:K]) * dinv[:K]
    g = [g[i] * dinv[i] for i in range(K)]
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
    return jnp.stack([x[i] * dinv[i] for i in range(K)])


def _chol_solve_loop(L, g):
    K = L.shape[0]

    def forward(i, y):
        return y.at[i].set((g[i] - jnp.sum(L[i] * y, axis=0)) / L[i, i])

    def backward(k, x):
        i = K - 1 - k
        return x.at[i].set((y[i] - jnp.sum(L[:, i] * x, axis=0)) / L[i, i])

    y = jax.lax.fori_loop(0, K, forward, jnp.zeros_like(g))
    return jax.lax.fori_loop(0, K, backward, jnp.zeros_like(g))


# ----------------------------------------------------------------------------
# The interior-point iteration, batch-minor: B (m, K, nb), c (m, nb).


# Reductions are written as unrolled folds over the small axis: XLA's CPU
# backend then emits element-wise passes over the contiguous batch axis, which
# measured 2-20x faster than jnp.sum over a leading or middle axis of the same
# product (and far faster than a batched dot_general of tiny matrices).


#: Most rows folded unrolled; beyond (e.g. 26-facet measured feet) the
#: reductions are plain sums, which compile in constant time.
FOLD_MAX = 48


def _matvec(B, z):
    """``(m, K, nb) x (K, nb) -> (m, nb)``."""
    if B.shape[1] > FOLD_MAX:
        return jnp.sum(B * z[None], axis=1)
    acc = B[:, 0] * z[0]
    for k in range(1, B.shape[1]):
        acc = acc + B[:, k] * z[k]
    return acc


def _rmatvec(B, w):
    """``(m, K, nb)^T x (m, nb) -> (K, nb)``."""
    if B.shape[0] > FOLD_MAX:
        return jnp.sum(B * w[:, None], axis=0)
    acc = B[0] * w[0]
    for r in range(1, B.shape[0]):
        acc = acc + B[r] * w[r]
    return acc


def _gram(B, D):
    """``B^T diag(D) B``: ``(m, K, nb), (m, nb) -> (K, K, nb)``."""
    Bw = B * D[:, None]
    if B.shape[0] > FOLD_MAX:
        return jnp.sum(Bw[:, :, None] * B[:, None, :], axis=0)
    acc = Bw[0][:, None] * B[0][None]
    for r in range(1, B.shape[0]):
        acc = acc + Bw[r][:, None] * B[r][None]
    return acc


def _max_step(x, dx, eta):
    """Largest step in [0, 1] keeping ``x + a dx`` a fraction ``1 - eta`` inside ``x > 0``."""
    neg = dx < 0
    ratio = jnp.where(neg, -x / jnp.where(neg, dx, -1.0), jnp.inf)
    return jnp.minimum(1.0, eta * jnp.min(ratio, axis=0))


def _e_last(K, like):
    return jnp.zeros((K,) + like.shape, like.dtype).at[-1].set(1.0)


def _interior_point(B, c, settings: BarrierSettings):
    """Mehrotra predictor-corrector on ``max d s.t. s = B z + c >= 0`` (``d = z[-1]``).

    Dual: ``min lam . c`` s.t. ``B^T lam = -e_d``, ``lam >= 0``. The centering
    target ``sigma mu`` is floored at ``mu_t = 1/t_final``: where the floor
    binds, the corrector's second-order term is dropped and the step is the
    Newton step to the central point at ``mu_t`` -- the barrier optimum.

    Returns ``(z (K, nb), lam (m, nb), iterations (nb,))``.
    """
    m, K, nb = B.shape
    dtype = B.dtype
    f64 = dtype == jnp.float64
    mu_t = settings.mu_target
    exact = settings.is_exact
    reg = 4.0 * K * float(jnp.finfo(dtype).eps)
    eta = 0.99 if f64 else 0.95
    stop_dec = 1e-5 if f64 else 0.1
    scale = 1.0 + jnp.max(jnp.abs(c), axis=0)
    gap_tol = 0.1 * _exact_tol(dtype, scale)
    dual_tol = 1e-10 if f64 else 1e-5
    e = _e_last(K, c[0])

    d0 = jnp.min(c, axis=0) - 1.0
    z0 = jnp.zeros((K, nb), dtype).at[-1].set(d0)
    w0 = 1.0 / (c - d0)
    lam0 = w0 / jnp.sum(w0, axis=0)  # centred (s lam const) with sum lam = 1
    rd0 = jnp.max(jnp.abs(_rmatvec(B, lam0) + e), axis=0)

    def body(state):
        k, z, lam, rd, done, it = state
        s = _matvec(B, z) + c
        mu = jnp.sum(s * lam, axis=0) / m
        D = lam / s
        factor = _cholesky(_gram(B, D), reg)
        # Predictor: the affine-scaling direction (target mu = 0).
        dz_a = _chol_solve(factor, e)
        ds_a = _matvec(B, dz_a)
        dl_a = -lam - D * ds_a
        ap = _max_step(s, ds_a, 1.0)
        ad = _max_step(lam, dl_a, 1.0)
        mu_a = jnp.sum((s + ap * ds_a) * (lam + ad * dl_a), axis=0) / m
        target = (mu_a / mu) ** 3 * mu
        floor = target <= mu_t
        tau = jnp.maximum(target, mu_t)
        cor = jnp.where(floor, 0.0, ds_a * dl_a)
        # Corrector: H dz = e + B^T w with w = (tau - ds_a dl_a) / s; the dual
        # residual drops out of the right-hand side (infeasible-start form).
        w = (tau - cor) / s
        rhs = e + _rmatvec(B, w)
        dz = _chol_solve(factor, rhs)
        ds = _matvec(B, dz)
        dl = w - lam - D * ds
        ap = _max_step(s, ds, eta)
        ad = _max_step(lam, dl, eta)
        z_new = z + ap * dz
        lam_new = lam + ad * dl
        rd_new = rd * (1.0 - ad)
        if exact:
            gap = jnp.sum((s + ap * ds) * lam_new, axis=0)
            stop = (gap <= gap_tol) & (rd_new <= dual_tol)
        else:
            # Barrier Newton decrement (dimensionless) of the point before
            # the step; after a full step the error is of its square.
            dec = jnp.sqrt(jnp.maximum(jnp.sum(rhs * dz, axis=0), 0.0) / mu_t)
            stop = floor & (ap >= 1.0) & (dec <= stop_dec)
        ok = jnp.all(jnp.isfinite(z_new), axis=0) & jnp.all(jnp.isfinite(lam_new), axis=0)
        move = ~done & ok
        z = jnp.where(move, z_new, z)
        lam = jnp.where(move, lam_new, lam)
        rd = jnp.where(move, rd_new, rd)
        it = it + (~done).astype(it.dtype)
        # A point whose step is not finite stops where it is; the certificate
        # then reports it (flagged, never NaN-poisoned).
        done = done | stop | ~ok
        return k + 1, z, lam, rd, done, it

    def cond(state):
        k, *_, done, _ = state
        return (k < settings.max_iter) & ~jnp.all(done)

    # Carries derived from the data (not fresh constants) stay valid under
    # shard_map, where every carry must vary over the mesh like the data.
    done0 = ~jnp.isfinite(d0)
    state = (0, z0, lam0, rd0, done0, done0.astype(jnp.int32) * 0)
    _, z, lam, _, _, it = jax.lax.while_loop(cond, body, state)
    return z, lam, it


def _exact_tol(dtype, scale):
    return 1e-7 + _rounding(dtype, scale)


def _headroom(dtype) -> float:
    """Default ``bracket_tol`` over ``m / t_final`` in smoothed mode: float64
    centres to a decrement of 1e-3, float32 only to its rounding floor."""
    return 1.125 if dtype == jnp.float64 else 2.0


def _rounding(dtype, scale):
    # Rounding allowance, N: a few hundred ulps of the problem's force scale.
    return 256.0 * float(jnp.finfo(dtype).eps) * scale


def _certificate(B, c, z, lam, settings: BarrierSettings):
    """Certified bracket and barrier decrement at the returned point.

    ``lower = d + min s`` (a feasible primal point's margin). For ``upper``,
    the iteration's multipliers ``lam`` are projected onto ``G^T lam = 0`` in
    the metric ``D = lam / s`` -- which moves each multiplier by a small
    fraction of itself near the central path -- with one refinement step,
    and normalized to sum to one. If the result is nonnegative, ``lam . c``
    plus the rounding residual's effect at the primal point bounds d* from
    above by weak duality; else ``upper = inf``. One Cholesky factor of
    ``B^T D B`` serves the projection (its leading block) and, in smoothed
    mode, the barrier Newton decrement.
    """
    m, K, nb = B.shape
    dtype = B.dtype
    mu_t = settings.mu_target
    reg = 4.0 * K * float(jnp.finfo(dtype).eps)
    s = _matvec(B, z) + c
    d = z[-1]
    smin = jnp.min(s, axis=0)
    lower = d + smin
    pos = s > 0
    s_safe = jnp.where(pos, s, 1.0)
    lam_c = lam
    D = lam / s_safe
    factor = _cholesky(_gram(B, D), reg)
    G = B[:, :-1]
    r = _rmatvec(G, lam_c)
    lam_p = lam_c - D * _matvec(G, _chol_solve(factor, r, size=K - 1))
    # One step of iterative refinement with the same factor: in float32 the
    # first projection leaves a residual that the certificate would reject.
    lam_p = lam_p - D * _matvec(G, _chol_solve(factor, _rmatvec(G, lam_p), size=K - 1))
    total = jnp.sum(lam_p, axis=0)
    lam_p = lam_p / jnp.where(total > 0, total, 1.0)
    # Weak duality for the rounded multipliers: d <= lam . c + r . z for any
    # feasible z, with r = G^T lam the residual that rounding leaves. ``upper``
    # adds |r| . |z| at the primal point found (the optimum's z is not known;
    # near it the two agree), and a residual above sqrt(eps) of the force
    # scale is not accepted at all.
    resid = jnp.sum(jnp.abs(_rmatvec(G, lam_p) * z[:-1]), axis=0)
    resid_tol = math.sqrt(float(jnp.finfo(dtype).eps)) * (1.0 + jnp.max(jnp.abs(c), axis=0))
    dual_ok = jnp.all(lam_p >= 0, axis=0) & (total > 0) & jnp.all(pos, axis=0) & (resid <= resid_tol)
    upper = jnp.where(dual_ok, jnp.sum(lam_p * c, axis=0) + resid, jnp.inf)
    if settings.is_exact:
        dec = jnp.zeros_like(d)
    else:
        g = _e_last(K, d) + _rmatvec(B, mu_t / s_safe)
        dec = jnp.sqrt(jnp.maximum(jnp.sum(g * _chol_solve(factor, g), axis=0), 0.0) / mu_t)
        dec = jnp.where(jnp.all(pos, axis=0), dec, jnp.inf)
    return lower, upper, dec, smin, lam_c


# ----------------------------------------------------------------------------
# A chunk of points of one robot, with its implicit gradient.


def _chunk_forward(shared, batched, basis, static: _Static):
    settings = static.settings
    rows = jax.vmap(lambda b: _block_rows(dict(shared, **b), basis, static))
    G, c, Cp = jax.lax.stop_gradient(rows(batched))  # (nb, m, K-1), (nb, m), (nb, nC)
    nb, m, _ = G.shape
    B = jnp.concatenate([G, -jnp.ones((nb, m, 1), G.dtype)], -1).transpose(1, 2, 0)
    ct = c.T
    z, lam, it = _interior_point(B, ct, settings)
    lower, upper, dec, smin, lam_c = _certificate(B, ct, z, lam, settings)
    N, _ = basis
    C = Cp + (N @ z[:-1]).T
    value = lower if settings.is_exact else z[-1]
    out = (value, C, lower, upper, dec, smin, it)
    return out, (shared, batched, basis, C, z[-1], lam_c.T)


@functools.partial(jax.custom_vjp, nondiff_argnums=(3,))
def _solve_chunk(shared, batched, basis, static: _Static):
    return _chunk_forward(shared, batched, basis, static)[0]


def _solve_chunk_fwd(shared, batched, basis, static):
    return _chunk_forward(shared, batched, basis, static)


def _multiplier(A_hat, lam, pinv):
    """Equality multiplier from ``A_hat^T lam + W^T nu = 0`` (W full row rank)."""
    return -pinv.T @ (A_hat.T @ lam)


def _adjoint_point(theta, basis, C, d, C_bar, d_bar, static: _Static):
    """Cotangent ``-w`` for the KKT residual's theta-vjp, ``w = K^{-1} (C_bar, d_bar, 0)``.

    ``K = [[Hxx, J^T], [J, 0]]`` (symmetric) is solved in the nullspace of
    ``J = [W, 0]``: ``u = Z y`` with ``Z = blkdiag(N, 1)``, so
    ``(Z^T Hxx Z) y = Z^T r``, where ``Z^T Hxx Z = -B^T diag(1/s^2) B`` is
    the reduced barrier Hessian; then ``W^T v = r_C - (Hxx u)_C``. The basis
    is only a device to solve this linear system: the result is basis-free.
    """
    N, pinv = basis
    A_hat, p_hat = _theta_rows(theta, static)
    s = A_hat @ C - p_hat - d
    pos = jnp.all(s > 0)
    s = jnp.where(s > 0, s, 1.0)
    D2 = 1.0 / (s * s)
    B = jnp.concatenate([A_hat @ N, -jnp.ones((s.shape[0], 1), s.dtype)], 1)
    H = jnp.sum((B * D2[:, None])[:, :, None] * B[:, None, :], axis=0)
    r = jnp.concatenate([N.T @ C_bar, d_bar[None]])
    K = H.shape[0]
    y = -_chol_solve(_cholesky(H, 4.0 * K * float(jnp.finfo(s.dtype).eps)), r)
    u_C, u_d = N @ y[:-1], y[-1]
    v = pinv.T @ (C_bar + A_hat.T @ (D2 * (B @ y)))
    nu = _multiplier(A_hat, 1.0 / s, pinv)
    w = jnp.concatenate([u_C, u_d[None], v])
    # A point without a strictly feasible iterate (flagged, margin NaN) gets
    # no gradient rather than a NaN one.
    return jnp.where(pos, -w, 0.0), jnp.concatenate([C, d[None], nu])


def _solve_chunk_bwd(static, res, cts):
    shared, batched, basis, C, d, lam = res
    value_bar, C_bar = cts[0], cts[1]
    settings = static.settings
    theta_of = lambda sh, b: dict(sh, **b)
    if settings.is_exact:
        # Envelope theorem: d d*/d theta = dL/d theta at the primal-dual point.
        # NOTE: forces are LP vertices (piecewise constant); their cotangent is dropped.
        _, pinv = basis

        def lag(sh, b, C1, d1, lam1):
            theta = theta_of(sh, b)
            A_hat, _ = _theta_rows(theta, static)
            nu = jax.lax.stop_gradient(_multiplier(A_hat, lam1, pinv))
            return _lagrangian(theta, C1, d1, lam1, nu, static)

        fn = lambda sh, b: jax.vmap(lag, in_axes=(None, 0, 0, 0, 0))(sh, b, C, d, lam)
        _, vjp = jax.vjp(fn, shared, batched)
        sh_bar, b_bar = vjp(value_bar)
    else:
        t = settings.t_final
        adj = jax.vmap(lambda b, C1, d1, Cb, db: _adjoint_point(theta_of(shared, b), basis, C1, d1, Cb, db, static))
        ct, x = adj(batched, C, d, C_bar, value_bar)
        fn = lambda sh, b: jax.vmap(lambda bb, xx: kkt_residual(xx, theta_of(sh, bb), t, static))(b, x)
        _, vjp = jax.vjp(fn, shared, batched)
        sh_bar, b_bar = vjp(ct)
    return sh_bar, b_bar, jax.tree_util.tree_map(jnp.zeros_like, basis)


_solve_chunk.defvjp(_solve_chunk_fwd, _solve_chunk_bwd)


# ----------------------------------------------------------------------------
# The batch.


def _resolve_dtype(dtype, *arrays):
    if dtype is not None:
        return jnp.dtype(dtype)
    dt = jnp.result_type(*[jnp.asarray(a) for a in arrays])
    if not jnp.issubdtype(dt, jnp.floating):
        dt = jnp.result_type(float)
    return jnp.dtype(dt)


def solve_batch_unchecked(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, basis=None):
    """The batch solve behind :func:`solve_margin`, without input checks (callers validate).

    ``basis``: optional ``(N, pinv)`` of the robot's equilibrium matrix (see
    ``_basis``), computed by the caller; grids over robots pass it from
    numpy so that no LAPACK call runs under ``vmap``.
    """
    cast = lambda x: None if x is None else jnp.asarray(x, dtype)
    fp, tp, mass = cast(robot.foot_positions), cast(robot.tail_position), cast(robot.mass)
    A, p = cast(A), cast(p)
    incline = jnp.deg2rad(cast(incline_deg))
    phi = jnp.deg2rad(cast(foot_angles_deg))
    n = fp.shape[0]
    batch = jnp.broadcast_shapes(incline.shape, phi.shape[:-1])
    size = math.prod(batch)
    incline = jnp.broadcast_to(incline, batch).reshape(-1)
    phi = jnp.broadcast_to(phi, batch + (n,)).reshape(-1, n)
    static = _Static(n, tp is not None, lateral_internal, settings)
    W = statics.equilibrium_matrix(fp, tp, lateral_internal)
    basis = _basis(W) if basis is None else tuple(jax.lax.stop_gradient(jnp.asarray(b, dtype)) for b in basis)
    shared = dict(foot_positions=fp, tail_position=tp, mass=mass, A=A, p=p)
    chunk = settings.chunk_size
    if size <= chunk:
        out = _solve_chunk(shared, dict(incline=incline, phi=phi), basis, static)
    else:
        # Pad with copies of the last point to whole chunks; one while_loop per chunk.
        n_chunks = -(-size // chunk)
        pad = n_chunks * chunk - size
        grow = lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, 0)]).reshape((n_chunks, chunk) + x.shape[1:])
        xs = dict(incline=grow(incline), phi=grow(phi))
        out = jax.lax.map(lambda b: _solve_chunk(shared, b, basis, static), xs)
        out = jax.tree_util.tree_map(lambda x: x.reshape((n_chunks * chunk,) + x.shape[2:])[:size], out)
    value, C, lower, upper, dec, smin, it = out
    b = statics.equilibrium_rhs(mass, incline, lateral_internal)
    eq = jnp.max(jnp.abs(jax.lax.stop_gradient(C) @ W.T - b), axis=-1)
    feet, tail = statics.unpack_forces(C, n, tp is not None, lateral_internal)
    R = statics.foot_rotation(phi)
    feet_foot = jnp.einsum("bnji,bnj->bni", R, feet)
    m = n * A.shape[0] + int(tp is not None)
    force_scale = 1.0 + mass * statics.GRAVITY + jnp.max(jnp.abs(p))
    allowance = _rounding(dtype, force_scale)
    eq_tol = (1e-8 if dtype == jnp.float64 else 1e-3) * force_scale
    # Smoothed: upper - margin <= m/t certifies d* - m/t <= margin <= d*
    # (margin <= lower <= d* always). Exact: the bracket's width itself.
    if settings.bracket_tol is not None:
        width_tol = settings.bracket_tol + allowance
    elif settings.is_exact:
        width_tol = _exact_tol(dtype, force_scale)
    else:
        width_tol = _headroom(dtype) * m / settings.t_final + allowance
    width = upper - (lower if settings.is_exact else value)
    # The primal point certifies ``lower`` only if it holds equilibrium.
    lower = jnp.where(eq <= eq_tol, lower, -jnp.inf)
    converged = (
        jnp.isfinite(value) & jnp.isfinite(upper) & (width <= width_tol)
        & (smin > 0) & (eq <= eq_tol)
    )
    if not settings.is_exact:
        converged = converged & (dec <= settings.tolerance(dtype))
    rs = lambda x, extra=(): x.reshape(batch + extra)
    gap = 0.0 if settings.is_exact else m / settings.t_final
    return MarginSolution(
        margin=rs(jnp.where(converged, value, jnp.nan)),
        lower=rs(lower),
        upper=rs(upper),
        forces_body=rs(feet, (n, 3)),
        forces_foot=rs(feet_foot, (n, 3)),
        tail_force=rs(tail),
        gap_bound=jnp.full(batch, gap, dtype),
        eq_residual=rs(eq),
        decrement=rs(dec),
        min_slack=rs(smin),
        iterations=rs(it),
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
    """Stability margin with its certified bracket, contact forces and diagnostics.

    Args:
        robot: :class:`gecko_jax.Robot`.
        adhesion: a contact limit (``DirectionalAdhesion`` or any object with
            ``rows() -> (A (k, 3), p (k,))`` in the foot frame), shared by all feet.
        incline_deg: ``(...)`` surface incline, degrees, in [-180, 180]
            (0 floor, 90 wall, 180 ceiling; negative: head-down).
        foot_angles_deg: ``(..., n_feet)`` foot angles phi_n about Z, degrees.
        lateral_internal: if False, the body-frame X force of every foot is
            fixed to 0 (StickyBot's fore-aft-only actuation).
        settings: :class:`BarrierSettings`; default ``BarrierSettings.for_dtype(dtype)``
            (smoothed margin); ``BarrierSettings.exact()`` for the exact LP margin.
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
    check_settings(settings, dtype)
    A, p = adhesion.rows()
    return _solve_batch(
        robot, A, p, incline_deg, foot_angles_deg,
        lateral_internal=bool(lateral_internal), settings=settings, dtype=dtype,
    )


def check_settings(settings: BarrierSettings, dtype) -> None:
    """Raise ``ValueError`` for a settings/dtype pair the solver cannot honour."""
    if not isinstance(settings, BarrierSettings):
        raise TypeError(f"settings must be a gecko_jax.BarrierSettings; got {type(settings).__name__}")
    if settings.is_exact and jnp.dtype(dtype) != jnp.float64:
        raise ValueError(
            f"settings.t_final = inf (exact LP mode) needs dtype float64 (enable jax_enable_x64); got {jnp.dtype(dtype).name}. "
            f"Accepted in float32: a finite t_final (default 5e3)."
        )


def margin(robot, adhesion, incline_deg, foot_angles_deg, **kwargs):
    """Stability margin, N, of the batch shape (see :func:`solve_margin`); ``nan``
    where the solve did not converge.

    Differentiable with ``jax.grad`` with respect to every array in ``robot``,
    ``adhesion``, ``incline_deg`` and ``foot_angles_deg``: the exact implicit
    gradient of the smoothed margin, or the dual gradient of d* in exact mode.
    """
    return solve_margin(robot, adhesion, incline_deg, foot_angles_deg, **kwargs).margin
