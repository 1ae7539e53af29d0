"""The stability margin in JAX: a primal-dual interior-point solve of the margin LP.

The LP (docs/model.md)::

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
the throughput (docs/model.md, solver notes). The single problem is the batch of
one; ``vmap`` of the public functions still works (e.g. over robots).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike, DTypeLike

from . import dense, implicit, simplex, statics
from . import scene as sc
from ._typing import LimitSurface
from .contact import limit_rows
from .robot import Robot
from .scene import Scene, Structure
from .validation import (
    check_limit,
    check_problem,
    check_robot,
    check_scene,
    is_concrete,
    robot_equilibrium,
    robot_key,
)

__all__ = [
    "BarrierSettings",
    "MarginSolution",
    "SceneSolution",
    "solve_margin",
    "margin",
    "solve_scene",
    "scene_margin",
    "kkt_residual",
    "check_settings",
    "resolve_settings",
    "basis_np",
    "chunk_points",
    "solve_mixed_unchecked",
    "refine_indices",
    "PRECISIONS",
]


#: The exact LP's solvers (:attr:`BarrierSettings.method`).
METHODS = ("interior", "simplex")

#: float32's default iteration cap (:meth:`BarrierSettings.for_dtype`); float64's is 40.
FLOAT32_MAX_ITER = 80


@dataclasses.dataclass(frozen=True)
class BarrierSettings:
    """Static settings of the margin solve (hashable; never traced).

    Attributes:
        t_final: barrier parameter of the returned point, 1/N; the smoothing
            bias is at most ``m / t_final`` N (the gap bound). ``math.inf``
            asks for the exact LP margin (:meth:`exact`).
        max_iter: iteration cap; a point not stopped by then is flagged
            (:meth:`for_dtype`: 40 in float64, 80 in float32).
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
            memory and keeps each pass over the chunk in cache. ``None``
            (default) sizes it by the problem (:func:`chunk_points`): on CPU
            the chunk's row matrix within :data:`CHUNK_ELEMENTS`, the batch
            cut into equal chunks.
        warm_start: ``False`` (default): every point starts cold. ``True``:
            the batch is solved along its last axis, each point started
            from its predecessor's barrier point on that axis (continuation;
            the other axes side by side, in chunks sized as ``chunk_size =
            None`` would size them). It pays where the last axis is a fine
            grid axis (docs/solver.md, "Warm starts"). Smoothed mode only; a
            structure with hard rows, or a batch with no axis, starts every
            point cold. It changes where the iteration starts, not what is
            certified.
        refill: ``False`` (default): a batch of several chunks is solved
            chunk by chunk, each chunk's loop waiting on its slowest point.
            ``True``: in one pool of ``chunk_size`` slots, a slot whose point
            has stopped taking the batch's next point (:func:`_pool`; groups
            of at most :data:`POOL_CHUNKS` chunks). Every point takes the same
            steps from the same start either way (the same numbers, bit for
            bit); the pool runs 1.2-1.3x faster but adds about 1.2 s to the
            compilation, so it pays where one compilation serves upwards of a
            million points (docs/solver.md, "A pool of slots"). A call on the
            latency path (:data:`LATENCY_BATCH`) keeps its chunks.
        method: the exact LP's solver. ``"interior"`` (default): the interior
            point, driven to the LP optimum. ``"simplex"``: a batched primal
            simplex (:mod:`gecko_jax.simplex`), exact mode only, for structures
            whose rows are all margin rows (a hard row raises); its vertex is the
            optimum to rounding, about 2x the interior point's rate on StickyBot and
            1.7x on the hexapod, one core (docs/solver.md, "The simplex"), in its
            own small chunks (:func:`chunk_points`); a point that does not reach
            the optimum within ``K + max_iter`` pivots (``K`` unknowns; a
            degenerate vertex can cycle) is flagged. No pool (``refill``). Its
            forces are the vertex's: one optimal distribution where the optimum
            is a face (the interior point's lie inside that face).
    """

    t_final: float = 2.0e4
    max_iter: int = 40
    decrement_tol: float | None = None
    bracket_tol: float | None = None
    chunk_size: int | None = None
    warm_start: bool = False
    refill: bool = False
    method: str = "interior"

    def __post_init__(self):
        if not (self.t_final > 0):
            raise ValueError(f"BarrierSettings.t_final must be > 0 (1/N) or math.inf (exact LP); got {self.t_final}")
        for name in ("max_iter", "chunk_size"):
            v = getattr(self, name)
            if v is None and name == "chunk_size":
                continue
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                accepted = "an integer >= 1" + (" or None" if name == "chunk_size" else "")
                raise ValueError(f"BarrierSettings.{name} must be {accepted}; got {v!r}")
        for name in ("warm_start", "refill"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"BarrierSettings.{name} must be True or False; got {getattr(self, name)!r}")
        if self.warm_start and self.is_exact:
            raise ValueError(
                "BarrierSettings.warm_start needs smoothed mode (a finite t_final): the exact LP's "
                "iterations from a neighbour's point, which lies near a vertex, stop on points the "
                f"certificate rejects (docs/solver.md, 'Warm starts'); got t_final inf, warm_start {self.warm_start}"
            )
        for name in ("decrement_tol", "bracket_tol"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"BarrierSettings.{name} must be > 0 or None; got {v}")
        if self.method not in METHODS:
            raise ValueError(f"BarrierSettings.method must be one of {METHODS}; got {self.method!r}")
        if self.method == "simplex" and not self.is_exact:
            raise ValueError(
                "BarrierSettings.method 'simplex' solves the exact LP: it needs t_final = inf "
                f"(BarrierSettings.exact(method='simplex')); got t_final {self.t_final}"
            )
        if self.method == "simplex" and self.refill:
            raise ValueError("BarrierSettings.refill serves the interior point; got refill True with method 'simplex'")

    @classmethod
    def for_dtype(cls, dtype) -> BarrierSettings:
        """Defaults: float64 smooths at ``t_final = 2e4`` (gap m/2e4 N) in at most
        40 iterations; float32 at ``t_final = 5e3``, where its Newton systems stay
        well conditioned, in at most 80: on heavy robots (forces of 100-300 N
        against slacks of ~1e-3 N) its full Newton steps near the barrier point
        are accurate to only a few ulps of the force scale and cut the decrement
        linearly, not quadratically (docs/solver.md, "Mixed precision")."""
        if jnp.dtype(dtype) == jnp.float64:
            return cls()
        return cls(t_final=5.0e3, max_iter=FLOAT32_MAX_ITER)

    @classmethod
    def fast(cls) -> BarrierSettings:
        """A 5x coarser gap bound (m / 4e3 N): fewer iterations on big grids."""
        return cls(t_final=4.0e3)

    @classmethod
    def exact(cls, **kw) -> BarrierSettings:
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
        min_slack: smallest slack ``s_i`` (N) at the returned point (a simplex
            vertex: zero to rounding, its working rows' slack).
        iterations: ``(...)`` interior-point iterations taken by each point
            (``method="simplex"``: pivots).
        converged: finite, strictly feasible, equilibrium held, bracket no
            wider than ``bracket_tol`` and (smoothed) decrement below
            tolerance. Where False, ``margin`` is ``nan``; the other fields
            stay for inspection.
        refined: ``(...)`` bool, ``precision="mixed"`` only: the point was
            flagged in float32 and every field comes from its float64
            re-solve (False everywhere otherwise).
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
    refined: jax.Array


jax.tree_util.register_dataclass(
    MarginSolution,
    data_fields=[
        "margin",
        "lower",
        "upper",
        "forces_body",
        "forces_foot",
        "tail_force",
        "gap_bound",
        "eq_residual",
        "decrement",
        "min_slack",
        "iterations",
        "converged",
        "refined",
    ],
    meta_fields=[],
)


@dataclasses.dataclass(frozen=True)
class _Static:
    """What one compilation covers: the scene's structure, the settings, and whether the batch
    shares one equilibrium basis."""

    structure: Structure
    settings: BarrierSettings
    shared_basis: bool = True
    #: A call of at most LATENCY_BATCH float64 points: the kernel's loops (:func:`_kernel`).
    small: bool = False

    @property
    def mask(self) -> tuple:
        return self.structure.mask


def _static_of(scene: Scene, settings: BarrierSettings, shared_basis: bool = True, small: bool = False) -> _Static:
    structure = scene.structure()
    if settings.method == "simplex" and not all(structure.mask):
        hard = [i for i, flag in enumerate(structure.mask) if not flag]
        raise ValueError(
            "BarrierSettings.method 'simplex' needs every row a margin row (its start, every internal "
            f"force zero and d = min c, holds no hard row); this scene's rows {hard} are hard rows. "
            "Accepted: method 'interior'"
        )
    return _Static(structure, settings, shared_basis, small)


def _mask(static: _Static, dtype):
    return jnp.asarray(np.asarray(static.mask), dtype)


def _theta_rows(scene, static: _Static):
    return statics.scene_rows(scene)


def _equilibrium(scene, static: _Static):
    return statics.scene_equilibrium(scene)


def kkt_residual(x, scene, t, static: _Static):
    """Optimality residual of the barrier problem, scaled by ``t``.

    ``x = concat(C, [d], nu)``; ``scene`` one unbatched :class:`Scene`. With
    ``s_i = a_i . C - p_i - w_i d`` (``w_i`` 1 for a margin row, 0 for a
    hard row) and ``L = t d + sum_i log s_i + nu . (W C - b)`` the residual
    is ``(dL/dC, dL/dd, W C - b)``; it vanishes at the barrier optimum.
    """
    W, b = _equilibrium(scene, static)
    A_hat, p_hat = _theta_rows(scene, static)
    w = _mask(static, A_hat.dtype)
    nC = W.shape[1]
    C, d, nu = x[:nC], x[nC], x[nC + 1 :]
    s = dense.product(A_hat, C) - p_hat - w * d
    inv = 1.0 / s
    r_C = dense.product(A_hat.T, inv) + dense.product(W.T, nu)
    r_d = t - jnp.sum(w * inv)
    r_nu = dense.product(W, C) - b
    return jnp.concatenate([r_C, r_d[None], r_nu])


def _lagrangian(scene, C, d, lam, nu, static: _Static):
    """LP Lagrangian ``d + lam . s + nu . (W C - b)``: its theta-gradient at a
    primal-dual optimum is the gradient of d* (envelope theorem)."""
    W, b = _equilibrium(scene, static)
    A_hat, p_hat = _theta_rows(scene, static)
    s = dense.product(A_hat, C) - p_hat - _mask(static, A_hat.dtype) * d
    return d + jnp.sum(lam * s) + jnp.sum(nu * (dense.product(W, C) - b))


def _basis(W):
    """Orthonormal nullspace ``N (nC, k)`` and a generalized inverse ``(nC, r)`` of ``W`` (full row rank).

    NOTE: the SVD is of ``W`` with its rows scaled to unit norm (the moment
    rows carry the robot's size, the force rows not): the same nullspace and
    the same minimum-norm solution ``C_p = pinv b`` in exact arithmetic, but a
    better-conditioned factorization for small or large robots, which float32
    needs (the basis' error is ``eps cond(W)``, and cond(W) grows as 1/size).
    """
    W = jax.lax.stop_gradient(W)
    w = jnp.sqrt(jnp.sum(W * W, axis=-1))
    U, S, Vt = jnp.linalg.svd(W / w[:, None], full_matrices=True)
    r = W.shape[0]
    N = Vt[r:].T
    pinv = Vt[:r].T @ (U.T / S[:, None] / w[None, :])
    return N, pinv


def basis_np(W):
    """``(N, pinv)`` of a stack of full-row-rank matrices ``(b, r, nC)`` in numpy (as :func:`_basis`).

    The host computes it where the scenes are concrete: jaxlib's batched
    LAPACK kernels can deadlock on a 2-thread pool (see gecko_jax.dense).
    """
    W = np.asarray(W)
    w = np.sqrt(np.sum(W * W, axis=-1))
    U, S, Vt = np.linalg.svd(W / w[:, :, None], full_matrices=True)
    r = W.shape[1]
    N = np.swapaxes(Vt[:, r:], 1, 2)
    pinv = np.swapaxes(Vt[:, :r], 1, 2) @ (np.swapaxes(U, 1, 2) / S[:, :, None] / w[:, None, :])
    return N, pinv


def _shared_product(a, b, static: _Static):
    """``a @ b`` where one operand (the equilibrium basis or matrix) is shared by the batch:
    one dot over the whole batch, which a large batch runs faster (a 20k-point solve ran 10%
    slower with the products); a small call's products compile faster (:func:`dense.product`)."""
    return dense.product(a, b) if static.small else a @ b


def _block_rows(scene, basis, static: _Static):
    """Rows in nullspace coordinates: ``s = G lam + c - w d``. ``G (m, k)``, ``c (m,)``, ``C_p (nC,)``."""
    N, pinv = basis
    A_hat, p_hat = _theta_rows(scene, static)
    Cp = _shared_product(pinv, statics.scene_load(scene), static)
    G = _shared_product(A_hat, N, static)
    c = dense.product(A_hat, Cp) - p_hat
    return G, c, Cp


# ----------------------------------------------------------------------------
# The interior-point iteration, batch-minor: B (m, K, nb), c (m, nb); its
# linear algebra is gecko_jax.dense (element-wise over the batch axis).

#: Chunks of at most this many points take the kernel's loops and plain sums,
#: and the public calls a compilation for latency (:func:`_jit_by_size`):
#: a researcher's few points wait on the compiler, a grid's many on the solve.
LATENCY_BATCH = 256


#: Elements of a chunk's row matrix ``B`` (rows x unknowns x points) when
#: ``BarrierSettings.chunk_size`` is None, on CPU: every iteration passes over
#: ``B`` several times, and a chunk whose arrays stay in a core's L2 cache ran
#: StickyBot's float64 solve 1.8x faster than the old fixed 2,048 points
#: (docs/solver.md, "Chunks"). 65,536 elements: 481 StickyBot points, 187 of the hexapod.
CHUNK_ELEMENTS = 65536

#: Points per chunk where the backend is not a CPU (unmeasured: no accelerator was lent).
CHUNK_POINTS_ACCELERATOR = 2048


def chunk_points(size: int, structure: Structure, settings: BarrierSettings) -> int:
    """Points per ``while_loop`` for a batch of ``size`` points of one ``structure``:
    ``settings.chunk_size`` if set, else by :data:`CHUNK_ELEMENTS` (CPU; the simplex's
    :data:`gecko_jax.simplex.CHUNK_ELEMENTS`) over the rows
    matrix ``B`` (rows x nullspace unknowns and the margin), the batch cut into equal
    chunks (a multiple of 8 points), so padding stays under 8 points a chunk."""
    if settings.chunk_size is not None:
        return int(settings.chunk_size)
    if jax.default_backend() == "cpu":
        unknowns = structure.n_unknowns - len(structure.wrench_rows) + 1
        elements = simplex.CHUNK_ELEMENTS if settings.method == "simplex" else CHUNK_ELEMENTS
        target = max(8, elements // max(1, structure.n_rows * unknowns))
    else:
        target = CHUNK_POINTS_ACCELERATOR
    n_chunks = -(-size // target)
    return 8 * -(-size // (8 * n_chunks)) if n_chunks > 1 else size


class _Kernel(NamedTuple):
    matvec: Callable
    rmatvec: Callable
    gram: Callable
    factor: Callable


def _is_small(size: int, dtype) -> bool:
    """Whether a call of ``size`` points takes the latency path: float64, at most :data:`LATENCY_BATCH`.

    float32 keeps the unrolled kernel and one compilation at every size: with the
    loops its rounding flagged 1.4% of the harder fuzz, against 1.1%, and one
    compilation keeps jit and eager float32 bit for bit equal (mixed precision's merge).
    """
    return size <= LATENCY_BATCH and jnp.dtype(dtype) == jnp.float64


def _kernel(small: bool) -> _Kernel:
    """:mod:`gecko_jax.dense` for a call: unrolled folds and Cholesky (fast to
    run), or for a small call (:func:`_is_small`) loops and sums (about half
    the compile time, docs/solver.md "Latency"); the same arithmetic to rounding."""
    if not small:
        # Past UNROLL_MAX the loop factor solves by substitution: faster to run, more loops to compile.
        return _Kernel(dense.matvec, dense.rmatvec, dense.gram, functools.partial(dense.cholesky, inverse=False))
    part = functools.partial
    return _Kernel(
        part(dense.matvec, fold=False),
        part(dense.rmatvec, fold=False),
        part(dense.gram, fold=False),
        part(dense.cholesky, unroll=False),
    )


def _max_step(x, dx, eta):
    """Largest step in [0, 1] keeping ``x + a dx`` a fraction ``1 - eta`` inside ``x > 0``."""
    neg = dx < 0
    ratio = jnp.where(neg, -x / jnp.where(neg, dx, -1.0), jnp.inf)
    return jnp.minimum(1.0, eta * jnp.min(ratio, axis=0))


def _e_last(K, like):
    return jnp.zeros((K,) + like.shape, like.dtype).at[-1].set(1.0)


#: A neighbour's barrier point seeds a warm start only this near the new one's: its duality
#: measure within this factor of ``mu_target`` ...
WARM_MU_RATIO = 1e3
#: ... and its multipliers' dual residual ``max |B^T lam + e_d|`` (``lam`` sums to one over
#: rows of unit norm) within this. Measured (docs/solver.md, "Warm starts"): neighbours on
#: 1-15 deg grids of StickyBot lie within 700 mu_t and 0.035 (99th percentiles), and take 3-6
#: iterations against 7-8 cold; random configurations lie at 1,000-5,000 mu_t and 0.07-0.25,
#: and took 16 iterations, twice the cold start's.
WARM_DUAL_RESIDUAL = 0.05


def _warm(B, c, z0, lam0, start, mu_t, kern):
    """The start ``(z, lam)`` from a neighbour's barrier point ``start = (z (K, nb), lam (m, nb), warm (nb,))``.

    Every row a margin row: lowering ``d`` lifts every slack alike, so the
    neighbour's point is made strictly feasible by the least lowering that
    leaves the smallest slack at ``mu_t / max lam``, the central path's
    smallest slack at the neighbour. Its multipliers are kept. A point whose
    neighbour is far (:data:`WARM_MU_RATIO`, :data:`WARM_DUAL_RESIDUAL`), not
    converged (``warm`` False) or not finite keeps the cold start ``(z0, lam0)``:
    from a far neighbour the iteration takes more steps than from cold.
    """
    zp, lp, warm = start
    m, K, _ = B.shape
    sp = kern.matvec(B, zp) + c
    floor = mu_t / jnp.max(lp, axis=0)
    lower = jnp.minimum(0.0, jnp.min(sp, axis=0) - floor)
    zw = zp.at[-1].add(lower)
    sw = sp - lower  # every row's last column is -1: lowering d lifts each slack by as much
    mu_w = jnp.sum(sw * lp, axis=0) / m
    rd_w = jnp.max(jnp.abs(kern.rmatvec(B, lp) + _e_last(K, c[0])), axis=0)
    near = (mu_w <= WARM_MU_RATIO * mu_t) & (rd_w <= WARM_DUAL_RESIDUAL)
    ok = warm & near & jnp.all(jnp.isfinite(zw), axis=0) & jnp.all(jnp.isfinite(lp) & (lp > 0), axis=0)
    return jnp.where(ok, zw, z0), jnp.where(ok, lp, lam0)


class _Constants(NamedTuple):
    """The iteration's constants (:func:`_constants`); the tolerances are ``(nb,)``."""

    m: int
    K: int
    nb: int
    dtype: typing.Any
    mu_t: float
    exact: bool
    reg: float
    eta: float
    stop_dec: float
    gap_tol: jax.Array
    dual_tol: float
    e: jax.Array
    hard: bool
    generic: bool
    rp_tol: jax.Array


def _constants(B, c, settings: BarrierSettings, mask) -> _Constants:
    """The iteration's constants for rows ``B (m, K, nb)``, ``c (m, nb)`` and margin flags ``mask``."""
    m, K, nb = B.shape
    dtype = B.dtype
    f64 = dtype == jnp.float64
    scale = 1.0 + jnp.max(jnp.abs(c), axis=0)
    return _Constants(
        m=m,
        K=K,
        nb=nb,
        dtype=dtype,
        mu_t=settings.mu_target,
        exact=settings.is_exact,
        reg=4.0 * K * float(jnp.finfo(dtype).eps),
        eta=0.99 if f64 else 0.95,
        stop_dec=1e-5 if f64 else 0.1,
        gap_tol=0.1 * _exact_tol(dtype, scale),
        dual_tol=1e-10 if f64 else 1e-5,
        e=_e_last(K, c[0]),
        hard=mask is not None and not np.all(np.asarray(mask) > 0),
        generic=mask is not None and not np.any(np.asarray(mask) > 0),
        rp_tol=0.1 * _feasibility_tol(dtype) * scale,
    )


def _ip_start(B, c, settings: BarrierSettings, mask, kern: _Kernel, start=None):
    """The iteration's first state ``(z, s, lam, rd, done, it)`` (:func:`_interior_point`)."""
    p = _constants(B, c, settings, mask)
    K, nb, dtype, mu_t, hard, generic = p.K, p.nb, p.dtype, p.mu_t, p.hard, p.generic
    if generic:
        # No margin rows: a general LP ``max z[-1] s.t. B z + c >= 0`` (the
        # load LPs of gecko_jax.regions). Start at z = 0 with positive slacks.
        g = jnp.abs(B[:, -1])
        d0 = jnp.where(jnp.all(jnp.isfinite(c), axis=0), 0.0, jnp.nan).astype(dtype)
        s0 = jnp.maximum(c, 1.0)
        w0 = 1.0 / s0
        lam0 = w0 / jnp.maximum(jnp.sum(g * w0, axis=0), jnp.finfo(dtype).tiny)
    elif hard:
        w = jnp.asarray(np.asarray(mask), dtype)[:, None]
        d0 = jnp.min(jnp.where(w > 0, c, jnp.inf), axis=0) - 1.0
        s0 = jnp.where(w > 0, c - d0, jnp.maximum(c, 1.0))
        w0 = 1.0 / s0
        lam0 = w0 / jnp.sum(w * w0, axis=0)
    else:
        d0 = jnp.min(c, axis=0) - 1.0
        s0 = None
        w0 = 1.0 / (c - d0)
        lam0 = w0 / jnp.sum(w0, axis=0)  # centred (s lam const) with sum lam = 1
    z0 = jnp.zeros((K, nb), dtype).at[-1].set(d0)
    if start is not None and not hard:
        z0, lam0 = _warm(B, c, z0, lam0, start, mu_t, kern)
    rd0 = jnp.max(jnp.abs(kern.rmatvec(B, lam0) + p.e), axis=0)

    # Carries derived from the data (not fresh constants) stay valid under
    # shard_map, where every carry must vary over the mesh like the data.
    done0 = ~jnp.isfinite(d0)
    s_init = s0 if hard else jnp.zeros((1, nb), dtype) + 0.0 * d0
    return z0, s_init, lam0, rd0, done0, done0.astype(jnp.int32) * 0


def _ip_step(B, c, state, settings: BarrierSettings, mask, kern: _Kernel):
    """One predictor-corrector step of every point not done (:func:`_interior_point`).

    A point is done once it stops on its test, takes a step that is not
    finite, or has taken ``settings.max_iter`` steps; its state then stays.
    """
    p = _constants(B, c, settings, mask)
    m, mu_t, reg, eta, e, hard = p.m, p.mu_t, p.reg, p.eta, p.e, p.hard
    z, s_var, lam, rd, done, it = state
    if hard:
        s = s_var
        rp = kern.matvec(B, z) + c - s
    else:
        s = kern.matvec(B, z) + c
    mu = jnp.sum(s * lam, axis=0) / m
    D = lam / s
    factor = kern.factor(kern.gram(B, D), reg)
    # Predictor: the affine-scaling direction (target mu = 0).
    if hard:
        Drp = kern.rmatvec(B, D * rp)
        dz_a = dense.cho_solve(factor, e - Drp)
        ds_a = kern.matvec(B, dz_a) + rp
    else:
        dz_a = dense.cho_solve(factor, e)
        ds_a = kern.matvec(B, dz_a)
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
    wc = (tau - cor) / s
    rhs = e + kern.rmatvec(B, wc)
    if hard:
        dz = dense.cho_solve(factor, rhs - Drp)
        ds = kern.matvec(B, dz) + rp
    else:
        dz = dense.cho_solve(factor, rhs)
        ds = kern.matvec(B, dz)
    dl = wc - lam - D * ds
    ap = _max_step(s, ds, eta)
    ad = _max_step(lam, dl, eta)
    z_new = z + ap * dz
    lam_new = lam + ad * dl
    rd_new = rd * (1.0 - ad)
    if hard:
        # Snap to the true slacks as soon as they are all positive: the
        # iterate is then primal feasible (r_p = 0) and stays so.
        s_true = kern.matvec(B, z_new) + c
        snap = jnp.all(s_true > 0, axis=0)
        s_new = jnp.where(snap, s_true, s + ap * ds)
    if p.exact:
        gap = jnp.sum((s + ap * ds) * lam_new, axis=0)
        stop = (gap <= p.gap_tol) & (rd_new <= p.dual_tol)
        if hard:
            stop = stop & ((1.0 - ap) * jnp.max(jnp.abs(rp), axis=0) <= p.rp_tol)
    else:
        # Barrier Newton decrement (dimensionless) of the point before
        # the step; after a full step the error is of its square.
        dec = jnp.sqrt(jnp.maximum(jnp.sum(rhs * dz, axis=0), 0.0) / mu_t)
        stop = floor & (ap >= 1.0) & (dec <= p.stop_dec)
        if hard:
            # The decrement measures a Newton step only from a primal-feasible point.
            stop = stop & (jnp.max(jnp.abs(rp), axis=0) <= p.rp_tol) & snap
    ok = jnp.all(jnp.isfinite(z_new), axis=0) & jnp.all(jnp.isfinite(lam_new), axis=0)
    move = ~done & ok
    z = jnp.where(move, z_new, z)
    lam = jnp.where(move, lam_new, lam)
    rd = jnp.where(move, rd_new, rd)
    if hard:
        s_var = jnp.where(move, s_new, s_var)
    it = it + (~done).astype(it.dtype)
    # A point whose step is not finite stops where it is; the certificate
    # then reports it (flagged, never NaN-poisoned).
    done = done | stop | ~ok | (it >= settings.max_iter)
    return z, s_var, lam, rd, done, it


def _interior_point(B, c, settings: BarrierSettings, mask=None, small: bool = False, start=None):
    """Mehrotra predictor-corrector on ``max d s.t. s = B z + c >= 0`` (``d = z[-1]``).

    Dual: ``min lam . c`` s.t. ``B^T lam = -e_d``, ``lam >= 0``. The centering
    target ``sigma mu`` is floored at ``mu_t = 1/t_final``: where the floor
    binds, the corrector's second-order term is dropped and the step is the
    Newton step to the central point at ``mu_t`` -- the barrier optimum.

    ``mask``: ``(m,)`` margin flags (numpy). With only margin rows every row
    has ``-d`` in it, so ``z = (0, min c - 1)`` is strictly feasible and the
    slacks stay ``B z + c`` exactly. A hard row (flag 0) has no ``d``, so no
    such start exists: the slacks become variables of their own, started
    positive, and the primal residual ``r_p = B z + c - s`` enters the Newton
    system (infeasible-start form); a full step removes it. With no margin
    row at all (every flag 0) the problem is a general LP ``max z[-1]`` with
    an arbitrary last column, started at ``z = 0`` in the same form.

    ``start``: optional ``(z, lam, warm)`` of neighbouring points (:func:`_warm`);
    a structure with hard rows starts cold.

    Returns ``(z (K, nb), lam (m, nb), iterations (nb,))``.
    """
    kern = _kernel(small)
    state = _ip_start(B, c, settings, mask, kern, start)

    def body(state):
        return (state[0] + 1,) + _ip_step(B, c, state[1:], settings, mask, kern)

    def cond(state):
        return (state[0] < settings.max_iter) & ~jnp.all(state[5])

    _, z, _, lam, _, _, it = jax.lax.while_loop(cond, body, (0,) + state)
    return z, lam, it


def _feasibility_tol(dtype) -> float:
    """Relative tolerance on equilibrium and on hard rows (times the force scale)."""
    return 1e-8 if dtype == jnp.float64 else 1e-3


def _exact_tol(dtype, scale):
    return 1e-7 + _rounding(dtype, scale)


def _headroom(dtype) -> float:
    """Default ``bracket_tol`` over ``m / t_final`` in smoothed mode: float64
    centres to a decrement of 1e-3, float32 only to its rounding floor."""
    return 1.125 if dtype == jnp.float64 else 2.0


def _rounding(dtype, scale):
    # Rounding allowance, N: a few hundred ulps of the problem's force scale.
    return 256.0 * float(jnp.finfo(dtype).eps) * scale


def _weak_duality(B, c, z, lam_p, w, generic: bool, feasible, kern: _Kernel):
    """``upper``: the dual objective of multipliers ``lam_p (m, nb)`` that balance in the nullspace
    (``G^T lam = 0`` to rounding, ``G = B[:, :-1]``), normalized here; ``inf`` where they are not
    dual feasible. ``w``: ``(m, 1)`` margin flags or None (all); ``feasible``: ``(nb,)`` the primal
    point ``z`` holds every row (to the caller's tolerance)."""
    G = B[:, :-1]
    if generic:
        # The dual normalization g . lam = -1 for the objective column g.
        total = -jnp.sum(B[:, -1] * lam_p, axis=0)
    else:
        total = jnp.sum(lam_p if w is None else w * lam_p, axis=0)
    lam_p = lam_p / jnp.where(total > 0, total, 1.0)
    # Weak duality for the rounded multipliers: d <= lam . c + r . z for any
    # feasible z, with r = G^T lam the residual that rounding leaves. ``upper``
    # adds |r| . |z| at the primal point found (the optimum's z is not known;
    # near it the two agree), and a residual above sqrt(eps) of the force
    # scale is not accepted at all.
    resid_tol = math.sqrt(float(jnp.finfo(B.dtype).eps)) * (1.0 + jnp.max(jnp.abs(c), axis=0))
    resid = jnp.sum(jnp.abs(kern.rmatvec(G, lam_p) * z[:-1]), axis=0)
    dual_ok = jnp.all(lam_p >= 0, axis=0) & (total > 0) & feasible & (resid <= resid_tol)
    return jnp.where(dual_ok, jnp.sum(lam_p * c, axis=0) + resid, jnp.inf)


def _vertex_certificate(B, c, z, lam, optimal, kern: _Kernel):
    """:func:`_certificate`'s ``(lower, upper, decrement, min_slack, lam)`` at a simplex vertex
    (every row a margin row). ``lower = d + min s`` (the primal point with ``d`` lowered to its
    smallest slack holds every row); ``upper`` by weak duality from the vertex's own
    multipliers, which balance without a projection (``B_W^T lam = -e``); a multiplier the
    optimality test let pass at ``-TOL`` counts as zero, its share left in the residual term.
    A vertex's slacks are zero on its working set: ``min_slack`` is the smallest, zero to
    rounding, and the primal point counts as feasible down to the rounding allowance. A point
    not ``optimal`` (``(nb,)``, at the pivot cap or unbounded) gets no ``upper``: flagged."""
    s = kern.matvec(B, z) + c
    smin = jnp.min(s, axis=0)
    scale = 1.0 + jnp.max(jnp.abs(c), axis=0)
    feasible = optimal & (smin >= -_rounding(B.dtype, scale))
    upper = _weak_duality(B, c, z, jnp.maximum(lam, 0.0), None, False, feasible, kern)
    return z[-1] + smin, upper, jnp.zeros_like(smin), smin, lam


#: float32 certificate: the second projection's metric saturates at this share of the largest.
SATURATION = 1e-2


def _certificate(B, c, z, lam, settings: BarrierSettings, mask=None, small: bool = False):
    """Certified bracket and barrier decrement at the returned point.

    ``lower = d + min s`` over the margin rows (a feasible primal point's
    margin; every hard row must hold, ``s > 0``). For ``upper``,
    the iteration's multipliers ``lam`` are projected onto ``G^T lam = 0`` in
    the metric ``D = lam / s`` -- which moves each multiplier by a small
    fraction of itself near the central path -- with one refinement step,
    and normalized to sum to one over the margin rows. If the result is nonnegative, ``lam . c``
    plus the rounding residual's effect at the primal point bounds d* from
    above by weak duality; else ``upper = inf``. One Cholesky factor of
    ``B^T D B`` serves the projection (its leading block) and, in smoothed
    mode, the barrier Newton decrement.
    """
    m, K, nb = B.shape
    dtype = B.dtype
    kern = _kernel(small)
    mu_t = settings.mu_target
    reg = 4.0 * K * float(jnp.finfo(dtype).eps)
    s = kern.matvec(B, z) + c
    d = z[-1]
    smin = jnp.min(s, axis=0)
    generic = mask is not None and not np.any(np.asarray(mask) > 0)
    if mask is None or np.all(np.asarray(mask) > 0):
        w = None
        lower = d + smin
        pos = s > 0
        s_safe = jnp.where(pos, s, 1.0)
    else:
        w = jnp.asarray(np.asarray(mask), dtype)[:, None]
        lower = d + jnp.min(jnp.where(w > 0, s, jnp.inf), axis=0)
        # A hard row active at the optimum (a support that carries nothing)
        # ends within the primal residual of zero: it is held to the same
        # tolerance as equilibrium (eq_tol of solve_scene_unchecked).
        allow = _feasibility_tol(dtype) * (1.0 + jnp.max(jnp.abs(c), axis=0))
        pos = jnp.where(w > 0, s > 0, s > -allow)
        s_safe = jnp.where(w > 0, jnp.where(pos, s, 1.0), jnp.maximum(s, allow))
        smin = jnp.min(jnp.where(w > 0, s, s + allow), axis=0)
        if generic:
            # A general LP's objective is z[-1] itself, certified by a primal point that holds every row.
            lower = jnp.where(jnp.all(pos, axis=0), d, -jnp.inf)
    lam_c = lam
    D = lam / s_safe
    factor = kern.factor(kern.gram(B, D), reg)
    G = B[:, :-1]

    def bound(M, fac):
        """Weak duality's ``upper`` from lam projected onto ``G^T lam = 0`` in the metric ``M``."""
        # Two steps with one factor (the second is iterative refinement): in
        # float32 the first leaves a residual that the certificate would reject.
        lam_p = lam_c
        for _ in range(2):
            lam_p = lam_p - M * kern.matvec(G, dense.cho_solve(fac, kern.rmatvec(G, lam_p), size=K - 1))
        return _weak_duality(B, c, z, lam_p, w, generic, jnp.all(pos, axis=0), kern)

    upper = bound(D, factor)
    if dtype != jnp.float64:
        # In float32 the metric D = lam / s spans ~1e10 near the optimum (lam^2/mu
        # on the active rows, mu/s^2 off them): its Gram matrix is beyond float32,
        # the pivot floor drops directions, and the residual r stays ~1e-4. The
        # saturated metric min(D, kappa max D) weighs the active rows alike, so
        # its Gram has the active rows' conditioning, and still moves every
        # inactive multiplier by a fraction of itself. Both bounds are valid:
        # the smaller is kept. Its factor takes the column loop: once per solve,
        # the unrolled factor's compile time would not pay.
        M = jnp.minimum(D, SATURATION * jnp.max(D, axis=0))
        upper = jnp.minimum(upper, bound(M, dense.cholesky(kern.gram(G, M), reg, unroll=False)))
    if settings.is_exact:
        dec = jnp.zeros_like(d)
    else:
        g = _e_last(K, d) + kern.rmatvec(B, mu_t / s_safe)
        dec = jnp.sqrt(jnp.maximum(jnp.sum(g * dense.cho_solve(factor, g), axis=0), 0.0) / mu_t)
        dec = jnp.where(jnp.all(pos, axis=0), dec, jnp.inf)
    return lower, upper, dec, smin, lam_c


# ----------------------------------------------------------------------------
# A chunk of scenes of one structure, with its implicit gradient.


def _basis_axes(static: _Static):
    return None if static.shared_basis else 0


def _chunk_rows(scenes, basis, static: _Static):
    """A chunk's rows, batch-minor: ``B (m, K, nb)``, ``c (m, nb)`` and ``C_p (nb, nC)``."""
    rows = jax.vmap(lambda sc, bs: _block_rows(sc, bs, static), in_axes=(0, _basis_axes(static)))
    G, c, Cp = jax.lax.stop_gradient(rows(scenes, basis))  # (nb, m, K-1), (nb, m), (nb, nC)
    nb, m, _ = G.shape
    w = _mask(static, G.dtype)
    B = jnp.concatenate([G, jnp.broadcast_to(-w[None, :, None], (nb, m, 1))], -1).transpose(1, 2, 0)
    return B, c.T, Cp


def _chunk_outputs(B, c, Cp, basis, z, lam, it, static: _Static, optimal=None):
    """A chunk's outputs ``(value, C, lower, upper, decrement, min_slack, iterations)`` from its
    iterate, and the adjoint's residuals ``(C, d, lam)``; ``optimal``: the simplex's flags."""
    settings = static.settings
    if settings.method == "simplex":
        lower, upper, dec, smin, lam_c = _vertex_certificate(B, c, z, lam, optimal, _kernel(static.small))
    else:
        lower, upper, dec, smin, lam_c = _certificate(B, c, z, lam, settings, np.asarray(static.mask), static.small)
    N, _ = basis
    Nz = _shared_product(N, z[:-1], static).T if static.shared_basis else jnp.einsum("bij,jb->bi", N, z[:-1])
    C = Cp + Nz
    value = lower if settings.is_exact else z[-1]
    return (value, C, lower, upper, dec, smin, it), (C, z[-1], lam_c.T)


def _chunk_forward(scenes, basis, start, static: _Static):
    B, ct, Cp = _chunk_rows(scenes, basis, static)
    if static.settings.method == "simplex":
        K = B.shape[1]
        z, lam, it, optimal = simplex.vertex(B, ct, K + static.settings.max_iter)
    else:
        z, lam, it = _interior_point(B, ct, static.settings, np.asarray(static.mask), static.small, start)
        optimal = None
    out, (C, d, lam_c) = _chunk_outputs(B, ct, Cp, basis, z, lam, it, static, optimal)
    if start is not None:
        # The next points' start (no cotangent: the barrier point does not depend on its start).
        out = out + (jax.lax.stop_gradient(z), jax.lax.stop_gradient(lam))
    return out, (scenes, basis, C, d, lam_c, start)


@functools.partial(jax.custom_vjp, nondiff_argnums=(3,))
def _solve_chunk(scenes, basis, start, static: _Static):
    """``(value, C, lower, upper, decrement, min_slack, iterations)`` of a chunk, and with a
    ``start`` (:func:`_warm`) its iterate ``(z, lam)`` for the next points."""
    return _chunk_forward(scenes, basis, start, static)[0]


def _solve_chunk_fwd(scenes, basis, start, static):
    return _chunk_forward(scenes, basis, start, static)


def _multiplier(A_hat, lam, pinv, static: _Static):
    """Equality multiplier from ``A_hat^T lam + W^T nu = 0`` (W full row rank)."""
    return -_shared_product(pinv.T, dense.product(A_hat.T, lam), static)


def _adjoint_point(rows, basis, C, d, C_bar, d_bar, static: _Static, kern: _Kernel):
    """``w = K^{-1} (C_bar, d_bar, 0)`` for the KKT matrix ``K`` of one point.

    ``K = [[Hxx, J^T], [J, 0]]`` (symmetric) is solved in the nullspace of
    ``J = [W, 0]``: ``u = Z y`` with ``Z = blkdiag(N, 1)``, so
    ``(Z^T Hxx Z) y = Z^T r``, where ``Z^T Hxx Z = -B^T diag(1/s^2) B`` is
    the reduced barrier Hessian; then ``W^T v = r_C - (Hxx u)_C``. The basis
    is only a device to solve this linear system: the result is basis-free.
    ``rows``: the point's ``(A_hat, p_hat)`` (:func:`_theta_rows`).
    """
    N, pinv = basis
    A_hat, p_hat = rows
    wm = _mask(static, A_hat.dtype)
    s = dense.product(A_hat, C) - p_hat - wm * d
    pos = jnp.all(s > 0)
    s = jnp.where(s > 0, s, 1.0)
    D2 = 1.0 / (s * s)
    B = jnp.concatenate([_shared_product(A_hat, N, static), -wm[:, None]], 1)
    H = kern.gram(B, D2)
    r = jnp.concatenate([_shared_product(N.T, C_bar, static), d_bar[None]])
    K = H.shape[0]
    y = -dense.cho_solve(kern.factor(H, 4.0 * K * float(jnp.finfo(s.dtype).eps)), r)
    u_C, u_d = _shared_product(N, y[:-1], static), y[-1]
    v = _shared_product(pinv.T, C_bar + dense.product(A_hat.T, D2 * dense.product(B, y)), static)
    w = jnp.concatenate([u_C, u_d[None], v])
    # A point without a strictly feasible iterate (flagged, margin NaN) gets
    # no gradient rather than a NaN one.
    return jnp.where(pos, w, 0.0)


def _kkt_point(rows, basis, C, d, static: _Static):
    """The barrier optimum as :func:`kkt_residual`'s ``x = (C, d, nu)``; ``rows`` as in :func:`_adjoint_point`."""
    A_hat, p_hat = rows
    s = dense.product(A_hat, C) - p_hat - _mask(static, A_hat.dtype) * d
    nu = _multiplier(A_hat, 1.0 / jnp.where(s > 0, s, 1.0), basis[1], static)
    return jnp.concatenate([C, d[None], nu])


def _solve_chunk_bwd(static, res, cts):
    scenes, basis, C, d, lam, start = res
    value_bar, C_bar = cts[0], cts[1]
    settings = static.settings
    bax = _basis_axes(static)
    if settings.is_exact:
        # Envelope theorem: d d*/d theta = dL/d theta at the primal-dual point.
        # NOTE: forces are LP vertices (piecewise constant); their cotangent is dropped.

        def lag(sc, bs, C1, d1, lam1):
            A_hat, _ = _theta_rows(sc, static)
            nu = jax.lax.stop_gradient(_multiplier(A_hat, lam1, bs[1], static))
            return _lagrangian(sc, C1, d1, lam1, nu, static)

        def envelope(sc):
            return jax.vmap(lag, in_axes=(0, bax, 0, 0, 0))(sc, basis, C, d, lam)

        _, vjp = jax.vjp(envelope, scenes)
        (sc_bar,) = vjp(value_bar)
    else:
        t = settings.t_final
        nC = C.shape[1]
        kern = _kernel(static.small)
        # The rows once for both: the adjoint's compilation is the first gradient's wait.
        rows = jax.vmap(lambda sc: _theta_rows(sc, static))(scenes)
        x = jax.vmap(lambda r, bs, C1, d1: _kkt_point(r, bs, C1, d1, static), in_axes=(0, bax, 0, 0))(rows, basis, C, d)
        adj = jax.vmap(
            lambda r, bs, C1, d1, xb: _adjoint_point(r, bs, C1, d1, xb[:nC], xb[nC], static, kern),
            in_axes=(0, bax, 0, 0, 0),
        )

        def residual(xx, sc):
            return jax.vmap(lambda s1, x1: kkt_residual(x1, s1, t, static))(sc, xx)

        # No cotangent reaches the multipliers nu (they are not an output).
        x_bar = jnp.concatenate([C_bar, value_bar[:, None], jnp.zeros_like(x[:, nC + 1 :])], 1)
        sc_bar = implicit.root_vjp(residual, x, scenes, x_bar, lambda xb: adj(rows, basis, C, d, xb))
    zeros = functools.partial(jax.tree_util.tree_map, jnp.zeros_like)
    return sc_bar, zeros(basis), None if start is None else zeros(start)


_solve_chunk.defvjp(_solve_chunk_fwd, _solve_chunk_bwd)


@functools.partial(jax.custom_vjp, nondiff_argnums=(3,))
def _replay_chunk(scenes, basis, given, static: _Static):
    """A smoothed chunk's outputs ``given`` (a solve's, :func:`_solve_chunk`), with its implicit gradient.

    The gradient of a solve that has run already: the barrier point, where the
    adjoint is taken, is the solve's output, so its pullback (a top-level
    ``jax.grad`` on the latency path, :func:`_jit_by_size`) compiles the adjoint alone,
    not the interior point and its certificate again.
    """
    return given


def _replay_chunk_fwd(scenes, basis, given, static):
    # Smoothed mode: the value is the barrier point's d; no multipliers enter the adjoint.
    return given, (scenes, basis, given[1], given[0], None, None, given)


def _replay_chunk_bwd(static, res, cts):
    sc_bar, basis_bar, _ = _solve_chunk_bwd(static, res[:6], cts)
    return sc_bar, basis_bar, jax.tree_util.tree_map(jnp.zeros_like, res[6])


_replay_chunk.defvjp(_replay_chunk_fwd, _replay_chunk_bwd)


#: A pool refills its slots once this share of them (1 / POOL_REFILL) has stopped.
POOL_REFILL = 8

#: Chunks one pool serves at most; a larger batch is cut into equal groups, one pool
#: each, one after the other. A pool holds its points' rows and starts at once (its
#: chunks' ``B``), so this bounds its memory (64 chunks of StickyBot: 33 MB in float64;
#: 10^6 points in one pool raised a process's peak from 1.7 to 3.2 GB), while its
#: drain (the last steps, with slots left empty) stays a small part of its steps.
POOL_CHUNKS = 64


def _pool(B, c, start, settings: BarrierSettings, mask, kern: _Kernel):
    """The interior point of ``n`` chunks of ``ch`` points over one pool of ``ch`` slots.

    A chunk's ``while_loop`` runs until its slowest point stops (8 iterations on
    average, 11-13 for the slowest of a cache-sized chunk of StickyBot). Here a
    slot whose point has stopped takes the next point of the batch as soon as
    ``ch / POOL_REFILL`` slots have stopped, so every step works on about as
    many points as there are slots, and one compiled step serves the batch.
    Each point takes the same steps from the same start as in its chunk.

    ``B (n, m, K, ch)``, ``c (n, m, ch)``, ``start``: :func:`_ip_start`'s state
    of every chunk stacked the same way. Returns ``z (n, K, ch)``,
    ``lam (n, m, ch)`` and ``iterations (n, ch)``.
    """
    n, _, _, ch = B.shape
    total = n * ch
    refill = max(1, ch // POOL_REFILL)

    def take(x, i):
        return jnp.moveaxis(x[i // ch, ..., i % ch], 0, -1)

    def put(x, i, v):
        # The index ``total`` marks an empty slot: its write is dropped.
        return x.at[i // ch, ..., i % ch].set(jnp.moveaxis(v, -1, 0), mode="drop")

    def write(outs, i, state):
        return tuple(put(o, i, state[k]) for o, k in zip(outs, (0, 2, 5), strict=True))

    def load(carry):
        Bs, cs, state, idx, ptr, outs = carry
        q = jnp.nonzero(state[4], size=refill, fill_value=ch)[0]
        outs = write(outs, idx[q], tuple(x[..., q] for x in state))
        new = ptr + jnp.arange(refill, dtype=ptr.dtype)
        valid = new < total
        src = jnp.minimum(new, total - 1)
        fresh = [take(x, src) for x in start]
        fresh[4] = fresh[4] | ~valid
        state = tuple(x.at[..., q].set(f) for x, f in zip(state, fresh, strict=True))
        Bs = Bs.at[..., q].set(take(B, src))
        cs = cs.at[..., q].set(take(c, src))
        idx = idx.at[q].set(jnp.where(valid, new, total))
        return Bs, cs, state, idx, jnp.minimum(ptr + refill, total), outs

    def body(carry):
        more = (carry[4] < total) & (jnp.sum(carry[2][4]) >= refill)
        Bs, cs, state, idx, ptr, outs = jax.lax.cond(more, load, lambda x: x, carry)
        return Bs, cs, _ip_step(Bs, cs, state, settings, mask, kern), idx, ptr, outs

    def cond(carry):
        return (carry[4] < total) | ~jnp.all(carry[2][4])

    # Carries derived from the data (not fresh constants) stay valid under shard_map.
    zero = start[5][0, 0]
    idx = jnp.arange(ch, dtype=zero.dtype) + zero
    first = (take(B, idx), take(c, idx), tuple(take(x, idx) for x in start), idx, zero + ch)
    outs = (start[0], start[2], start[5])
    _, _, state, idx, _, outs = jax.lax.while_loop(cond, body, first + (outs,))
    return write(outs, idx, state)


def _pool_forward(xs, basis, static: _Static):
    """The chunk outputs of chunks ``xs`` (scenes ``(n, ch, ...)``; ``basis`` shared, or per
    point ``(n, ch, ...)``) solved in one pool (:func:`_pool`), and the adjoint's residuals."""
    settings, mask, kern = static.settings, np.asarray(static.mask), _kernel(static.small)
    per_point = not static.shared_basis

    def rows(a):
        B, c, Cp = _chunk_rows(a[0], a[1] if per_point else basis, static)
        return B, c, Cp, _ip_start(B, c, settings, mask, kern)

    B, c, Cp, start = jax.lax.map(rows, (xs, basis if per_point else None))
    z, lam, it = _pool(B, c, start, settings, mask, kern)

    def outputs(a):
        B1, c1, Cp1, bs, z1, lam1, it1 = a
        return _chunk_outputs(B1, c1, Cp1, bs if per_point else basis, z1, lam1, it1, static)

    out, (C, d, lam_c) = jax.lax.map(outputs, (B, c, Cp, basis if per_point else None, z, lam, it))
    return out, (xs, basis, C, d, lam_c)


@functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
def _solve_pool(xs, basis, static: _Static):
    """The chunk outputs of chunks ``xs``, stacked ``(n, ch, ...)``, solved in one pool
    (:func:`_pool`), with the implicit gradient of :func:`_solve_chunk`, chunk by chunk."""
    return _pool_forward(xs, basis, static)[0]


def _solve_pool_fwd(xs, basis, static):
    return _pool_forward(xs, basis, static)


def _solve_pool_bwd(static, res, cts):
    xs, basis, C, d, lam = res
    per_point = not static.shared_basis

    def chunk(a):
        x, bs, C1, d1, lam1, value_bar, C_bar = a
        res1 = (x, bs if per_point else basis, C1, d1, lam1, None)
        return _solve_chunk_bwd(static, res1, (value_bar, C_bar))[0]

    sc_bar = jax.lax.map(chunk, (xs, basis if per_point else None, C, d, lam, cts[0], cts[1]))
    return sc_bar, jax.tree_util.tree_map(jnp.zeros_like, basis)


_solve_pool.defvjp(_solve_pool_fwd, _solve_pool_bwd)


# ----------------------------------------------------------------------------
# The batch.


@dataclasses.dataclass(frozen=True)
class SceneSolution:
    """Result of :func:`solve_scene`; every array has the scene's batch shape ``(...)`` in front.

    Attributes:
        margin: N, the smoothed ``d_t`` (exact mode: ``lower``); ``nan`` where not converged.
        lower, upper: the certified bracket ``lower <= d* <= upper``, N.
        forces: ``(..., n_contacts, 3)`` each contact's force of the surface on
            the robot in its own frame (F_L, F_T, F_N), N.
        forces_body: ``(..., n_contacts, 3)`` the same in the body frame, N.
        gap_bound, eq_residual, decrement, min_slack, iterations, converged, refined:
            as in :class:`MarginSolution`.
    """

    margin: jax.Array
    lower: jax.Array
    upper: jax.Array
    forces: jax.Array
    forces_body: jax.Array
    gap_bound: jax.Array
    eq_residual: jax.Array
    decrement: jax.Array
    min_slack: jax.Array
    iterations: jax.Array
    converged: jax.Array
    refined: jax.Array


jax.tree_util.register_dataclass(
    SceneSolution,
    data_fields=[
        "margin",
        "lower",
        "upper",
        "forces",
        "forces_body",
        "gap_bound",
        "eq_residual",
        "decrement",
        "min_slack",
        "iterations",
        "converged",
        "refined",
    ],
    meta_fields=[],
)


def _resolve_dtype(dtype, *arrays):
    if dtype is not None:
        return jnp.dtype(dtype)
    # numpy's view of host values: jnp.asarray would stage (compile) each one.
    dt = jnp.result_type(*[a if hasattr(a, "dtype") else np.asarray(a) for a in arrays])
    if not jnp.issubdtype(dt, jnp.floating):
        dt = jnp.result_type(float)
    return jnp.dtype(dt)


def _equilibrium_batched(scene: Scene) -> bool:
    """Whether the equilibrium matrix varies over the batch (static: from the arrays' shapes)."""
    for c in scene.contacts:
        if np.ndim(c.position) > 1:
            return True
        if c.basis_frame == "body" and np.ndim(c.basis) > 2:
            return True
        if c.basis_frame == "contact" and c.q < 3 and (np.ndim(c.rotation) > 2 or np.ndim(c.basis) > 2):
            return True
    return False


def scene_basis(scene: Scene, flat: Scene, dtype, basis=None, W0=None):
    """``((N, pinv), per_point)``: the equilibrium nullspace basis of a flat batch of scenes.

    Shared (one SVD) where the equilibrium matrix does not vary over the batch,
    else one per point (on the host where the scenes are concrete). A given
    ``basis`` is taken as it is (broadcast to the batch if it is per point).
    ``W0``: the shared equilibrium matrix where the caller has it already.
    """
    size = int(np.prod(sc.batch_shape(scene), dtype=int))
    per_point = _equilibrium_batched(scene)
    if basis is None:
        if per_point:
            Ws = jax.vmap(lambda s: statics.scene_equilibrium(s)[0])(flat)
            if is_concrete(Ws):
                basis = tuple(jnp.asarray(b, dtype) for b in basis_np(Ws))
            else:
                basis = jax.vmap(_basis)(Ws)
        else:
            basis = _basis(statics.scene_equilibrium(sc.take(flat, 0))[0] if W0 is None else W0)
    else:
        basis = tuple(jax.lax.stop_gradient(jnp.asarray(b, dtype)) for b in basis)
        per_point = basis[0].ndim == 3
        if per_point:
            basis = tuple(jnp.broadcast_to(b, (size,) + b.shape[-2:]) if b.shape[0] != size else b for b in basis)
    return basis, per_point


def _solve_runs(flat: Scene, basis, per_point: bool, static: _Static, batch: tuple):
    """The chunk's outputs for a batch solved along its last axis (``BarrierSettings.warm_start``).

    The ``lanes = prod(batch[:-1])`` runs (C order: run ``l`` holds the flat
    points ``l * steps ... (l + 1) * steps - 1``) are solved side by side,
    in groups of at most :func:`chunk_points` lanes; step ``j`` solves the
    ``j``-th point of every run of a group, started from its run's point ``j - 1``.
    """
    steps = batch[-1]
    lanes = math.prod(batch[:-1])
    group = chunk_points(lanes, static.structure, dataclasses.replace(static.settings, chunk_size=None))
    n_groups = -(-lanes // group)
    pad = n_groups * group - lanes

    def runs(x):
        # (lanes * steps, ...) -> (groups, steps, group, ...), the last lane copied into the padding.
        x = x.reshape((lanes, steps) + x.shape[1:])
        x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, 0)]).reshape((n_groups, group, steps) + x.shape[2:])
        return jnp.swapaxes(x, 1, 2)

    xs = jax.tree_util.tree_map(runs, flat)
    bs = jax.tree_util.tree_map(runs, basis) if per_point else None
    K = basis[0].shape[-1] + 1
    m = static.structure.n_rows
    tol = static.settings.tolerance(basis[0].dtype)

    def one_group(x):
        scenes, bases = x
        # Carries derived from the data (not fresh constants) stay valid under shard_map,
        # which needs them to vary over the mesh as the points do (a shared leaf does not).
        leaves = jax.tree_util.tree_leaves(scenes)
        zero = functools.reduce(jnp.add, [0.0 * jnp.sum(x[0].reshape(group, -1), -1) for x in leaves])
        start = (jnp.zeros((K, group), zero.dtype) + zero, jnp.ones((m, group), zero.dtype) + zero, zero > 1.0)

        def step(carry, y):
            out = typing.cast(tuple, _solve_chunk(y[0], basis if y[1] is None else y[1], carry, static))
            value, dec = out[0], out[4]
            # Only a converged point seeds its successor: a stalled one would pass its stall on.
            seed = jnp.isfinite(value) & (dec <= tol)
            return (out[7], out[8], seed), out[:7]

        return jax.lax.scan(step, start, (scenes, bases))[1]

    out = jax.lax.map(one_group, (xs, bs))

    def back(x):
        # (groups, steps, group, ...) -> (lanes * steps, ...)
        x = jnp.swapaxes(x, 1, 2).reshape((n_groups * group, steps) + x.shape[3:])[:lanes]
        return x.reshape((lanes * steps,) + x.shape[2:])

    return jax.tree_util.tree_map(back, out)


def solve_scene_unchecked(
    scene: Scene, settings: BarrierSettings, dtype, basis=None, given=None, aux: bool = False
) -> typing.Any:
    """The batch solve behind :func:`solve_scene`, without input checks (callers validate).

    ``basis``: optional ``(N, pinv)`` of the equilibrium matrix (shared,
    ``(nC, K)``/``(nC, r)``, or per point with the batch in front), computed
    by the caller (e.g. :func:`basis_np` on the host). ``aux``: also return the
    flat chunk outputs ``(value, C, lower, upper, decrement, min_slack, iterations)``;
    ``given``: those of an earlier solve of the same scene (smoothed mode), taken
    instead of solving (:func:`_replay_chunk`: its gradient without the solve).
    """
    batch = sc.batch_shape(scene)
    size = math.prod(batch)
    flat = sc.broadcast_flat(scene, batch, dtype)
    # A shared equilibrium matrix is traced once: for the basis and for the residual below.
    W0 = None if _equilibrium_batched(scene) else statics.scene_equilibrium(sc.take(flat, 0))[0]
    basis, per_point = scene_basis(scene, flat, dtype, basis, W0)
    static = _static_of(scene, settings, shared_basis=not per_point, small=_is_small(size, dtype))
    chunk = chunk_points(size, static.structure, settings)
    if given is not None:
        if settings.is_exact:
            raise ValueError("given (a replayed solve) serves smoothed settings only: exact mode needs multipliers")
        out = _replay_chunk(flat, basis, tuple(given), static)
    elif settings.warm_start and len(batch) > 0 and batch[-1] > 1 and all(static.mask):
        out = _solve_runs(flat, basis, per_point, static, batch)
    elif size <= chunk:
        out = _solve_chunk(flat, basis, None, static)
    else:
        # Pad with copies of the last point to whole chunks; one while_loop per chunk,
        # or one per group of chunks in a pool (in equal groups of whole chunks).
        n_chunks = -(-size // chunk)
        pool = settings.refill and not static.small
        groups = -(-n_chunks // POOL_CHUNKS) if pool else 1
        n_chunks = groups * -(-n_chunks // groups)
        pad = n_chunks * chunk - size

        def grow(x):
            return jnp.concatenate([x, jnp.repeat(x[-1:], pad, 0)]).reshape((n_chunks, chunk) + x.shape[1:])

        xs = jax.tree_util.tree_map(grow, flat)
        bs = jax.tree_util.tree_map(grow, basis) if per_point else basis
        if pool:

            def group(x):
                return x.reshape((groups, n_chunks // groups) + x.shape[1:])

            gs = jax.tree_util.tree_map(group, (xs, bs if per_point else None))
            out = jax.lax.map(lambda a: _solve_pool(a[0], a[1] if per_point else basis, static), gs)
            out = jax.tree_util.tree_map(lambda x: x.reshape((n_chunks,) + x.shape[2:]), out)
        elif per_point:
            out = jax.lax.map(lambda a: _solve_chunk(a[0], a[1], None, static), (xs, bs))
        else:
            out = jax.lax.map(lambda b: _solve_chunk(b, basis, None, static), xs)
        out = jax.tree_util.tree_map(lambda x: x.reshape((n_chunks * chunk,) + x.shape[2:])[:size], out)
    value, C, lower, upper, dec, smin, it = out  # pyright: ignore[reportGeneralTypeIssues] (a 7-tuple pytree)
    Cs = jax.lax.stop_gradient(C)
    b = jax.vmap(statics.scene_load)(flat)
    # A shared equilibrium matrix is one product for the batch, not one per point.
    WC = (
        _shared_product(Cs, W0.T, static)
        if W0 is not None
        else jnp.einsum("bij,bj->bi", jax.vmap(statics.scene_equilibrium)(flat)[0], Cs)
    )
    eq = jnp.max(jnp.abs(WC - b), axis=-1)
    f_contact, f_body = jax.vmap(statics.scene_forces)(flat, C)
    m = scene.n_rows
    pmax = jnp.max(jnp.stack([jnp.max(jnp.abs(c.p), axis=-1) for c in flat.contacts]), axis=0)
    force_scale = 1.0 + flat.mass * statics.GRAVITY + pmax
    allowance = _rounding(dtype, force_scale)
    eq_tol = _feasibility_tol(dtype) * force_scale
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
    # A simplex vertex has zero slacks on its working set (to rounding); an interior point none.
    held = smin >= -allowance if settings.method == "simplex" else smin > 0
    converged = jnp.isfinite(value) & jnp.isfinite(upper) & (width <= width_tol) & held & (eq <= eq_tol)
    if not settings.is_exact:
        converged = converged & (dec <= settings.tolerance(dtype))

    def rs(x, extra=()):
        return x.reshape(batch + extra)

    gap = 0.0 if settings.is_exact else m / settings.t_final
    n = scene.n_contacts
    sol = SceneSolution(
        margin=rs(jnp.where(converged, value, jnp.nan)),
        lower=rs(lower),
        upper=rs(upper),
        forces=rs(f_contact, (n, 3)),
        forces_body=rs(f_body, (n, 3)),
        gap_bound=jnp.full(batch, gap, dtype),
        eq_residual=rs(eq),
        decrement=rs(dec),
        min_slack=rs(smin),
        iterations=rs(it),
        converged=rs(converged),
        refined=jnp.zeros(batch, bool),
    )
    return (sol, out) if aux else sol


# ----------------------------------------------------------------------------
# Two compilations of one function: small batches for latency, large ones for throughput.

#: XLA:CPU options of the latency path. XLA's loop emitters compile the solver's
#: ~170 small fusions in about half the time of its (default) fusion emitters and
#: run small batches as fast; from about a thousand points on, the default's kernels
#: are up to 30% faster. LLVM's optimization level 1 took another 7-10% off a first
#: margin and ran 256 points as fast; level 0 ran them 2x slower (docs/solver.md, "Latency").
LATENCY_OPTIONS = {"xla_cpu_use_fusion_emitters": False, "xla_backend_optimization_level": 1}


#: The error of an XLA that refused :data:`LATENCY_OPTIONS` (its first latency
#: compilation said so); from then on every compilation takes XLA's defaults.
_OPTIONS_REFUSED: list = []


def _latency_options() -> dict:
    """:data:`LATENCY_OPTIONS` on the CPU backend, unless this XLA refused them."""
    if _OPTIONS_REFUSED or jax.default_backend() != "cpu":
        return {}
    return dict(LATENCY_OPTIONS)


def _options_jit(fn, **jit_kwargs):
    """``jax.jit`` with :func:`_latency_options`, compiled again without them where XLA refuses
    them (an older jaxlib without the option). Asking XLA on the first real compilation
    rather than probing it in advance saves a fresh process a compilation (20 ms)."""
    opts = _latency_options()
    jitted = [jax.jit(fn, **jit_kwargs, compiler_options=opts or None)]

    @functools.wraps(fn)
    def call(*args, **kwargs):
        try:
            return jitted[-1](*args, **kwargs)
        except jax.errors.JaxRuntimeError as err:
            refused = (
                len(jitted) == 1
                and opts
                and any(f"option {k}" in str(err) or f"option: '{k}'" in str(err) for k in opts)
            )
            if not refused:
                raise
            _OPTIONS_REFUSED.append(str(err))
            jitted.append(jax.jit(fn, **jit_kwargs))
            return jitted[-1](*args, **kwargs)

    call._cache_size = lambda: jitted[-1]._cache_size()  # pyright: ignore[reportAttributeAccessIssue]
    return call


def latency_jit(fn, **jit_kwargs):
    """``jax.jit(fn, **jit_kwargs)`` with :data:`LATENCY_OPTIONS`, built on the first call
    (the options need the backend, which importing must not start).

    For top-level computations over a few points that are compiled once and called
    often (a design optimizer's step): XLA's loop emitters halve their compile time.
    """
    jitted: list = []

    @functools.wraps(fn)
    def call(*args, **kwargs):
        if not jitted:
            jitted.append(_options_jit(fn, **jit_kwargs))
        return jitted[0](*args, **kwargs)

    call._cache_size = lambda: jitted[0]._cache_size() if jitted else 0  # pyright: ignore[reportAttributeAccessIssue]
    return call


def _jit_by_size(fn, static_argnames, prepare=None):
    """``fn`` jitted twice, the latency compilation chosen for float64 batches of at most
    :data:`LATENCY_BATCH` points.

    ``prepare(*args, **static) -> dict``: keyword arrays for ``fn`` computed on the host from
    the concrete arguments of a latency call (the equilibrium basis: numpy's SVD, where a
    traced one would cost its LAPACK call's lowering and jaxlib's import of scipy.linalg,
    a third of a fresh process's first margin).

    ``fn`` takes ``given`` and ``aux`` as :func:`solve_scene_unchecked` does.

    Returns ``call(size, *args, **static_kwargs)`` (``dtype`` among them). XLA takes compiler options
    on a top-level computation only, so the latency path serves concrete
    arguments: a plain call, and ``jax.grad`` at the top level (a ``custom_vjp``
    whose rules see concrete values there). Its forward is the plain call's own
    compilation, which also returns the solve's chunk outputs; its backward
    replays them (``given``, :func:`_replay_chunk`): one compilation of the
    adjoint, without the solve. Exact mode's envelope needs the multipliers:
    its forward is ``jax.vjp`` of ``fn``, and its backward that pullback. Under
    an outer ``jit`` or ``vmap`` the default compilation serves, and the
    gradient is ``jax.vjp`` of it: the same function either way.
    """
    throughput = jax.jit(fn, static_argnames=static_argnames)

    def forward(args, extra, static):
        return jax.vjp(lambda *a: fn(*a, **extra, **dict(static)), *args)

    def replay(args, extra, given, static, ct):
        return jax.vjp(lambda *a: fn(*a, **extra, **dict(static), given=given), *args)[1](ct)

    def extra_of(args, static):
        return prepare(*args, **dict(static)) if prepare is not None else {}

    def replays(static) -> bool:
        return not dict(static)["settings"].is_exact

    @functools.cache
    def latency():
        if not _latency_options():
            return None
        return (
            _options_jit(functools.partial(fn, aux=True), static_argnames=static_argnames),
            _options_jit(forward, static_argnums=2),
            _options_jit(lambda pullback, ct: pullback(ct)),
            _options_jit(replay, static_argnums=3),
        )

    def route(small, *trees):
        return latency() if small and is_concrete(trees) else None

    def solved(lat, args, static):
        extra = extra_of(args, static)
        return lat[0](*args, **extra, **dict(static)), extra

    @functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
    def routed(small, static, *args):
        lat = route(small, args)
        if lat:
            return solved(lat, args, static)[0][0]
        return throughput(*args, **dict(static))

    def routed_fwd(small, static, *args):
        lat = route(small, args)
        if lat and replays(static):
            (value, out), extra = solved(lat, args, static)
            return value, (args, extra, out)
        if lat:
            return lat[1](args, extra_of(args, static), static)
        return jax.vjp(lambda *a: throughput(*a, **dict(static)), *args)

    def routed_bwd(small, static, res, ct):
        lat = route(small, res, ct)
        if lat and replays(static):
            return lat[3](*res, static, ct)
        return lat[2](res, ct) if lat else res(ct)

    routed.defvjp(routed_fwd, routed_bwd)

    def call(size: int, *args, **static):
        small = _is_small(size, static["dtype"])
        lat = route(small, args)
        if lat:  # concrete arguments: nothing differentiates them, no custom_vjp needed
            return solved(lat, args, static)[0][0]
        return routed(small, tuple(sorted(static.items())), *args)

    return call


def host_basis(W, dtype) -> tuple:
    """``(N, pinv)`` of one full-row-rank ``W (r, nC)`` on the host (:func:`basis_np`), in ``dtype``.

    Remembered by value (the last :data:`HOST_BASES`): a researcher's repeated calls on one
    robot pay neither the SVD nor the transfer again (0.5 ms of a 1 ms warm point).
    """
    W = np.ascontiguousarray(W, float)
    return _host_basis(W.tobytes(), W.shape, jnp.dtype(dtype).name)


#: Host bases :func:`host_basis` remembers.
HOST_BASES = 64


@functools.lru_cache(maxsize=HOST_BASES)
def _host_basis(data: bytes, shape: tuple, dtype: str) -> tuple:
    N, pinv = basis_np(np.frombuffer(data, float).reshape((1,) + shape))
    return jnp.asarray(N[0], dtype), jnp.asarray(pinv[0], dtype)


def _prepare_scene(scene: Scene, settings, dtype) -> dict:
    """The latency call's host basis of a concrete scene whose equilibrium the batch shares."""
    if _equilibrium_batched(scene):
        return {}
    one = sc.map_leaves(scene, lambda x, core: np.asarray(x, float)[(0,) * (np.ndim(x) - core)])
    return {"basis": host_basis(statics.scene_equilibrium(one, xp=np)[0], dtype)}


_solve_scene = _jit_by_size(solve_scene_unchecked, static_argnames=("settings", "dtype"), prepare=_prepare_scene)


def solve_scene(
    scene: Scene,
    *,
    settings: BarrierSettings | None = None,
    dtype: DTypeLike | None = None,
    precision: str | None = None,
) -> SceneSolution:
    """Stability margin of a scene (or a batch of scenes of one structure), with its certified bracket.

    The LP: maximize ``d`` over the contact unknowns with equilibrium and, for
    every row, ``(a_i . f - p_i) / ||a_i|| >= d`` (a margin row) or ``>= 0``
    (a hard row). Differentiable with ``jax.grad`` with respect to every
    array of the scene: contact positions, rotations (hence normals), rows,
    gravity and mass.

    Args:
        scene: :class:`gecko_jax.scene.Scene`, validated by :func:`gecko_jax.scene.check_scene`.
        settings: :class:`BarrierSettings`; default by dtype (smoothed).
        dtype: float dtype; default float64 where enabled.
        precision: ``"mixed"``: solve in float32, re-solve in float64 exactly
            the points float32 flags (:func:`solve_mixed_unchecked`; returns
            float64, ``refined`` marks them; default settings float32's).

    Raises:
        ValueError: on an invalid scene (named field), before any solve.
    """
    check_scene(scene)
    if precision == "mixed":
        _, settings = resolve_settings(settings, dtype, precision)
        return solve_mixed_unchecked(scene, settings)
    dtype, settings = resolve_settings(settings, _resolve_dtype(dtype, scene.gravity), precision)
    return _solve_scene(math.prod(sc.batch_shape(scene)), scene, settings=settings, dtype=dtype)


def scene_margin(scene: Scene, **kwargs):
    """The margin, N, of :func:`solve_scene` (``nan`` where not converged); differentiable."""
    return solve_scene(scene, **kwargs).margin


class _Rows:
    """A limit given as arrays ``(A, p)`` (the robot path's shared feet)."""

    model = "directional_adhesion"

    def __init__(self, A, p):
        self.A, self.p = A, p

    def rows(self):
        return self.A, self.p


def _robot_scene(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, dtype):
    """The robot's scene (:func:`gecko_jax.scene.from_robot`), every array in ``dtype``."""

    def cast(x):
        return None if x is None else jnp.asarray(x, dtype)

    robot = type(robot)(cast(robot.foot_positions), cast(robot.mass), cast(robot.tail_position), robot.tail_formulation)
    return sc.from_robot(
        robot, _Rows(cast(A), cast(p)), cast(incline_deg), cast(foot_angles_deg), lateral_internal=lateral_internal
    )


def _margin_solution(sol: SceneSolution, robot) -> MarginSolution:
    n = robot.n_feet
    has_tail = robot.tail_position is not None
    tail_force = sol.forces[..., n, 2] if has_tail else jnp.zeros_like(sol.margin)
    return MarginSolution(
        margin=sol.margin,
        lower=sol.lower,
        upper=sol.upper,
        forces_body=sol.forces_body[..., :n, :],
        forces_foot=sol.forces[..., :n, :],
        tail_force=tail_force,
        gap_bound=sol.gap_bound,
        eq_residual=sol.eq_residual,
        decrement=sol.decrement,
        min_slack=sol.min_slack,
        iterations=sol.iterations,
        converged=sol.converged,
        refined=sol.refined,
    )


def solve_batch_unchecked(
    robot, A, p, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, basis=None, given=None, aux=False
) -> typing.Any:
    """The batch solve behind :func:`solve_margin`, without input checks (callers validate).

    Builds the robot's scene (:func:`gecko_jax.scene.from_robot`) and solves
    it. ``basis``: optional ``(N, pinv)`` of the robot's equilibrium matrix
    (see ``_basis``), computed by the caller; grids over robots pass it from
    numpy so that no LAPACK call runs under ``vmap``.
    """
    scene = _robot_scene(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, dtype)
    sol = solve_scene_unchecked(scene, settings, dtype, basis, given, aux)
    if aux:
        return _margin_solution(sol[0], robot), sol[1]
    return _margin_solution(sol, robot)


# ----------------------------------------------------------------------------
# Mixed precision: float32 everywhere, float64 where float32 flags a point.

#: ``precision`` values: ``None`` (one dtype) or ``"mixed"``.
PRECISIONS = (None, "mixed")

#: Traced inputs (under ``jit``/``grad``) cannot size the re-solve from the
#: flags: it then has room for this fraction of the batch (at least one
#: point); flagged points beyond it stay flagged (``converged`` False).
MIXED_CAPACITY = 0.0625


def _bucket(n: int) -> int:
    # Re-solves of a power-of-two size: a few compilations cover every count.
    return 0 if n == 0 else 1 << (n - 1).bit_length()


def refine_indices(found, multiple: int = 1) -> np.ndarray:
    """The flagged flat indices ``found`` (numpy, non-empty) padded to a power of two
    (rounded up to a multiple of ``multiple``, e.g. the devices) with copies of the first:
    its duplicates scatter the same values, and a few re-solve sizes cover every count."""
    cap = -(-_bucket(found.size) // multiple) * multiple
    return np.concatenate([found, np.full(cap - found.size, found[0])])


def _as_float64(x):
    return x.astype(jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x


@jax.jit
def _cast_solution(sol: SceneSolution) -> SceneSolution:
    return jax.tree_util.tree_map(_as_float64, sol)


@functools.partial(jax.jit, static_argnames=("settings",))
def _refine(scene: Scene, sol32: SceneSolution, idx, settings: BarrierSettings) -> SceneSolution:
    """``sol32`` (float32, the scene's batch shape) with the flat points ``idx`` re-solved in float64."""
    f64 = jnp.float64
    batch = sc.batch_shape(scene)
    size = math.prod(batch)
    out = jax.tree_util.tree_map(lambda x: _as_float64(x.reshape((size,) + x.shape[len(batch) :])), sol32)
    flat = sc.broadcast_flat(scene, batch, f64)
    # The basis a float64 solve of the whole scene would use: its one SVD where the
    # equilibrium is shared, else the points' own (computed for the re-solved points only).
    basis = None if _equilibrium_batched(scene) else _basis(statics.scene_equilibrium(sc.take(flat, 0))[0])
    # The gathered points are not neighbours: each starts cold.
    cold = dataclasses.replace(settings, warm_start=False)
    sol64 = solve_scene_unchecked(sc.take(flat, idx), cold, f64, basis)
    take = ~out.converged[idx]  # False only where a traced fill points at an unflagged point

    def merge(old, new):
        keep = take.reshape(take.shape + (1,) * (new.ndim - 1))
        return old.at[idx].set(jnp.where(keep, new, old[idx]))

    out = jax.tree_util.tree_map(merge, out, sol64)
    out = dataclasses.replace(out, refined=out.refined.at[idx].set(take))
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)


def solve_mixed_unchecked(scene: Scene, settings: BarrierSettings) -> SceneSolution:
    """Solve in float32; re-solve in float64 exactly the points float32 flags.

    Every returned array is float64. At a refined point (``refined`` True)
    every field is the float64 solve's, with the same settings and the same
    equilibrium basis as a float64 solve of the whole scene (started cold,
    whatever ``settings.warm_start`` says); elsewhere the float32 solve's, cast.
    """
    size = math.prod(sc.batch_shape(scene))
    sol32 = _solve_scene(size, scene, settings=settings, dtype=jnp.float32)
    flagged = ~sol32.converged.reshape(size)
    if is_concrete(flagged):
        found = np.flatnonzero(np.asarray(flagged))
        if found.size == 0:
            return _cast_solution(sol32)
        idx = jnp.asarray(refine_indices(found))
    else:
        cap = _bucket(max(1, math.ceil(MIXED_CAPACITY * size)))
        idx = jnp.nonzero(flagged, size=cap, fill_value=jnp.argmax(flagged))[0]
    return _refine(scene, sol32, idx, settings=settings)


def _check_precision(precision, dtype, settings) -> None:
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}; got {precision!r}")
    if precision is None:
        return
    if not jax.config.read("jax_enable_x64"):
        raise ValueError("precision='mixed' re-solves flagged points in float64: enable jax_enable_x64")
    if dtype is not None and jnp.dtype(dtype) != jnp.float64:
        raise ValueError(
            "precision='mixed' solves in float32 and returns float64; dtype must be None or float64, "
            f"got {jnp.dtype(dtype).name}"
        )
    if settings is not None and settings.is_exact:
        raise ValueError("precision='mixed' needs a finite settings.t_final (exact LP mode runs in float64 only)")


def resolve_settings(settings: BarrierSettings | None, dtype, precision: str | None = None):
    """The ``(dtype of the results, settings)`` a solve runs with, after every check of the three.

    ``settings=None`` gives ``BarrierSettings.for_dtype`` of the first pass: float32's under
    ``precision="mixed"``, so that both passes smooth alike and a refined point means the same
    quantity. Mixed returns float64 (``dtype`` must be None or float64).

    Raises:
        ValueError: naming ``precision``, ``dtype`` or ``settings.t_final``.
    """
    _check_precision(precision, dtype, settings)
    first = jnp.dtype(jnp.float32 if precision == "mixed" else dtype)
    settings = BarrierSettings.for_dtype(first) if settings is None else settings
    check_settings(settings, first)
    return (jnp.dtype(jnp.float64) if precision == "mixed" else first), settings


def _margin_batch_unchecked(
    robot, A, p, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, basis=None, given=None, aux=False
):
    # The margin alone: its compilations (and gradient's) drop the forces and diagnostics.
    sol = solve_batch_unchecked(
        robot, A, p, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, basis, given, aux
    )
    return (sol[0].margin, sol[1]) if aux else sol.margin


def _prepare_robot(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, settings, dtype) -> dict:
    """The latency call's host basis of a concrete robot (its equilibrium is the batch's)."""
    return {"basis": host_basis(robot_equilibrium(robot_key(robot, lateral_internal)), dtype)}


_robot_statics = ("lateral_internal", "settings", "dtype")
_solve_batch = _jit_by_size(solve_batch_unchecked, static_argnames=_robot_statics, prepare=_prepare_robot)
_margin_batch = _jit_by_size(_margin_batch_unchecked, static_argnames=_robot_statics, prepare=_prepare_robot)
_robot_scene_jit = jax.jit(_robot_scene, static_argnames=("lateral_internal", "dtype"))


def solve_margin(
    robot: Robot,
    adhesion: LimitSurface,
    incline_deg: ArrayLike,
    foot_angles_deg: ArrayLike,
    *,
    lateral_internal: bool = True,
    settings: BarrierSettings | None = None,
    dtype: DTypeLike | None = None,
    precision: str | None = None,
) -> MarginSolution:
    """Stability margin with its certified bracket, contact forces and diagnostics.

    Args:
        robot: :class:`gecko_jax.Robot` (its ``tail_formulation`` says whether
            the tail's row counts in the margin).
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
        precision: ``"mixed"``: solve in float32 and re-solve in float64
            exactly the points float32 flags; every field float64, the
            re-solved points marked ``refined`` (see :func:`solve_scene`).

    Returns:
        :class:`MarginSolution` with leading batch shape
        ``broadcast(incline_deg.shape, foot_angles_deg.shape[:-1])``.

    Raises:
        ValueError: on invalid inputs (checked on concrete values, before any solve).
    """
    sol = _solve_robot(robot, adhesion, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, precision)
    return typing.cast(MarginSolution, sol)


def _solve_robot(
    robot, adhesion, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, precision, only=False
):
    """:func:`solve_margin`; ``only``: the margin array alone (:func:`margin`)."""
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    A, p = limit_rows(adhesion)
    if precision == "mixed":
        _, settings = resolve_settings(settings, dtype, precision)
        scene = _robot_scene_jit(
            robot, A, p, incline_deg, foot_angles_deg, lateral_internal=bool(lateral_internal), dtype=jnp.float64
        )
        sol = _margin_solution(solve_mixed_unchecked(scene, settings), robot)
        return sol.margin if only else sol
    dtype, settings = resolve_settings(settings, _resolve_dtype(dtype, incline_deg, foot_angles_deg), precision)
    size = math.prod(np.broadcast_shapes(np.shape(incline_deg), np.shape(foot_angles_deg)[:-1]))
    return (_margin_batch if only else _solve_batch)(
        size,
        robot,
        A,
        p,
        incline_deg,
        foot_angles_deg,
        lateral_internal=bool(lateral_internal),
        settings=settings,
        dtype=dtype,
    )


def check_settings(settings: BarrierSettings, dtype) -> None:
    """Raise ``ValueError`` for a settings/dtype pair the solver cannot honour."""
    if not isinstance(settings, BarrierSettings):
        raise TypeError(f"settings must be a gecko_jax.BarrierSettings; got {type(settings).__name__}")
    if settings.is_exact and jnp.dtype(dtype) != jnp.float64:
        raise ValueError(
            "settings.t_final = inf (exact LP mode) needs dtype float64 (enable jax_enable_x64); "
            f"got {jnp.dtype(dtype).name}. "
            f"Accepted in float32: a finite t_final (default 5e3)."
        )


def margin(
    robot: Robot,
    adhesion: LimitSurface,
    incline_deg: ArrayLike,
    foot_angles_deg: ArrayLike,
    *,
    lateral_internal: bool = True,
    settings: BarrierSettings | None = None,
    dtype: DTypeLike | None = None,
    precision: str | None = None,
):
    """Stability margin, N, of the batch shape (see :func:`solve_margin`); ``nan``
    where the solve did not converge.

    Differentiable with ``jax.grad`` with respect to every array in ``robot``,
    ``adhesion``, ``incline_deg`` and ``foot_angles_deg``: the exact implicit
    gradient of the smoothed margin, or the dual gradient of d* in exact mode.
    """
    return _solve_robot(
        robot, adhesion, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, precision, only=True
    )
