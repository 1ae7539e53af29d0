"""Small dense linear algebra, batch-minor: the one kernel of both solvers.

Every operand carries its batch in **trailing** axes: a matrix is ``(m, n, *batch)``,
a vector ``(n, *batch)``, and every operation is element-wise over the batch.
The single problem is the batch of no axes (``(m, n)``, ``(n,)``), which is how
:mod:`gecko_jax.solve.barrier_qp` calls it under ``vmap``; :mod:`gecko_jax.solve`
calls it on whole chunks (``(K, K, nb)``).

Why element-wise multiplies and unrolled folds, never ``dot_general`` or LAPACK:

* XLA's CPU backend fuses them into passes over the contiguous batch axis,
  several times faster on these tiny systems than a ``jnp.sum`` over a leading
  axis of the same product, and far faster than a batched dot of tiny matrices
  (docs/solver.md, "Where an iteration goes");
* jaxlib's batched LAPACK kernels (getrf, gesdd) and XLA's batched dots split
  a ``vmap``-ed batch over the CPU thread pool and wait on it from inside a
  pool thread, which can deadlock a small pool (every worker parked in
  ``ParallelBatchMap``'s ``BlockingCounter::Wait``). Element-wise reductions
  never enter that pool.

The same holds for a single problem's small products in straight-line code (a
scene's rows, its basis products, the certificate's forces): every ``dot`` is a
kernel of its own, a few KB of LLVM IR even for 3 x 3, that fuses with
nothing, so :func:`product` writes them as a multiply and a sum, which fuse with
their neighbours (docs/solver.md, "Latency").

Sizes up to :data:`UNROLL_MAX` are factored with Python-unrolled loops (XLA
fuses them into a few kernels); larger ones loop over columns with
``fori_loop``, whose compile time stays flat where an unrolled factorization's grows
with the square of the size. Unrolling pays on large batches only: a caller that
solves a few points asks for the loops and plain sums (``unroll=False``,
``fold=False``), which compile faster (the margin solver's latency path,
:data:`gecko_jax.solve.LATENCY_BATCH`).
"""

from __future__ import annotations

import itertools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "UNROLL_MAX",
    "FOLD_MAX",
    "Factor",
    "matvec",
    "rmatvec",
    "matmul",
    "product",
    "gram",
    "cholesky",
    "cho_solve",
    "spd_solve",
    "pivot_floor",
]

#: Largest system factored fully unrolled (both solvers).
UNROLL_MAX = 10

#: Most terms folded unrolled in a reduction; beyond (e.g. 26-facet measured
#: feet) the reductions are plain sums, which compile in constant time.
FOLD_MAX = 48


def pivot_floor(dtype) -> tuple[float, float]:
    """``(floor, huge)``: a Jacobi-scaled pivot (the unit diagonal's) at or below
    ``floor`` -- a direction nothing constrains, to rounding -- is replaced by
    ``huge``, which zeroes the solution along it instead of amplifying rounding
    into it (Wright's modified Cholesky for interior points)."""
    return (1e-11, 1e100) if jnp.dtype(dtype) == jnp.float64 else (1e-5, 1e18)


def _fold(terms):
    acc = terms[0]
    for t in terms[1:]:
        acc = acc + t
    return acc


def _folds(n: int, fold: bool | None) -> bool:
    return n <= FOLD_MAX if fold is None else fold


def matvec(B, z, fold: bool | None = None):
    """``B z``: ``(m, K, *b) x (K, *b) -> (m, *b)``. ``fold``: unroll the
    reduction (``None``: up to :data:`FOLD_MAX` terms); else one sum."""
    if not _folds(B.shape[1], fold):
        return jnp.sum(B * z[None], axis=1)
    return _fold([B[:, k] * z[k] for k in range(B.shape[1])])


def rmatvec(B, w, fold: bool | None = None):
    """``B^T w``: ``(m, K, *b) x (m, *b) -> (K, *b)``; ``fold`` as in :func:`matvec`."""
    if not _folds(B.shape[0], fold):
        return jnp.sum(B * w[:, None], axis=0)
    return _fold([B[r] * w[r] for r in range(B.shape[0])])


def matmul(A, B, fold: bool | None = None):
    """``A B``: ``(m, k, *b) x (k, n, *b) -> (m, n, *b)``; ``fold`` as in :func:`matvec`."""
    if not _folds(A.shape[1], fold):
        return jnp.sum(A[:, :, None] * B[None], axis=1)
    return _fold([A[:, j, None] * B[j][None] for j in range(A.shape[1])])


def product(a, b, xp=jnp):
    """``a @ b`` with the batch in **leading** axes (one problem's products, and under ``vmap``):
    ``(..., m, k) x (..., k, n) -> (..., m, n)`` (leading axes broadcast) or
    ``(..., m, k) x (k,) -> (..., m)``, as one multiply and one sum (never a ``dot``).
    ``xp``: ``jax.numpy`` or ``numpy`` (host checks).

    Equal to ``a @ b`` to rounding: XLA sums the ``k`` terms in its own order.
    """
    if xp.ndim(b) == 1:
        return xp.sum(a * b, -1)
    return xp.sum(a[..., :, :, None] * b[..., None, :, :], -2)


def gram(B, D, fold: bool | None = None):
    """The lower triangle of ``B^T diag(D) B``: ``(m, K, *b), (m, *b) -> (K, K, *b)``, zero
    above the diagonal (:func:`cholesky` reads the lower triangle alone); ``fold`` as in
    :func:`matvec`.

    Folded, it is built column by column, ``H[j:, j] = sum_r D_r B[r, j:] B[r, j]``: the
    fold of whole ``K x K`` outer products computed the upper triangle too, and XLA fused
    it into the factor's many consumers, a slower solve (docs/solver.md, "Where an
    iteration goes"). The lower entries are the same sums in the same order either way.
    """
    Bw = B * D[:, None]
    K = B.shape[1]
    if not _folds(B.shape[0], fold):
        lower = np.tril(np.ones((K, K), bool)).reshape((K, K) + (1,) * (B.ndim - 2))
        return jnp.where(lower, jnp.sum(Bw[:, :, None] * B[:, None, :], axis=0), 0.0)
    cols = []
    for j in range(K):
        col = _fold([Bw[r, j:] * B[r, j] for r in range(B.shape[0])])
        if j:
            col = jnp.concatenate([jnp.zeros((j,) + col.shape[1:], col.dtype), col])
        cols.append(col)
    return jnp.stack(cols, 1)


class Factor(NamedTuple):
    """A Jacobi-scaled Cholesky factor: ``L L^T = S H S + reg I``, ``S = diag(dinv)``.

    ``L`` is a list of lists of ``(*b)`` arrays (unrolled) or a ``(K, K, *b)``
    array (loop path); ``dinv`` is ``(K, *b)``. The loop path carries, unless asked not to
    (:func:`cholesky`'s ``inverse``), ``Linv = L^(-1) (K, K, *b)``, built in the
    factorization's own loop, so that its solves are two plain sums each, not two more
    loops: a solver's iteration solves with one factor two or three times, and every loop
    is a compilation of its own (docs/solver.md, "Latency"). Without it (``Linv`` None)
    the solves substitute.
    """

    L: list | jax.Array
    dinv: jax.Array
    Linv: jax.Array | None = None


def _pivot(acc):
    floor, huge = pivot_floor(acc.dtype)
    small = acc <= floor
    return jnp.where(small, huge, jnp.sqrt(jnp.where(small, 1.0, acc)))


def cholesky(H, reg=0.0, unroll: bool | None = None, inverse: bool = True) -> Factor:
    """Jacobi-scaled, regularized Cholesky factor of a symmetric positive
    (semi)definite ``H (K, K, *b)``.

    The scaling ``S = diag(H)^(-1/2)`` keeps the factor usable in float32 as
    an interior point's slacks span many decades; a diagonal below ``eps``
    of the largest (a column nothing touches, zero up to rounding) is scaled
    as if it were that floor, so its rounding is not blown up to unit size.
    ``reg`` (dimensionless) is added to the scaled diagonal. Pivots follow
    :func:`pivot_floor`. ``unroll``: ``None`` unrolls for ``K <=`` :data:`UNROLL_MAX`.
    ``inverse`` (loop path): carry ``L^(-1)``, so that each solve is two plain sums (fewer
    loops to compile: the latency path); ``False`` factors in phases (:func:`_cholesky_loop`)
    and solves by substitution, two loops a solve, which run faster (docs/solver.md, "Where
    an iteration goes").
    """
    K = H.shape[0]
    unroll = K <= UNROLL_MAX if unroll is None else unroll
    # One strided slice of the flattened matrix: K slices and a stack compiled a kernel each from K ~ 14.
    diag = H.reshape((K * K,) + H.shape[2:])[:: K + 1]
    floor = float(jnp.finfo(H.dtype).eps) * jnp.max(diag, axis=0) + jnp.finfo(H.dtype).tiny
    dinv = jax.lax.rsqrt(jnp.maximum(diag, floor))
    if not unroll:
        L, Linv = _cholesky_loop(H * dinv[:, None] * dinv[None, :], reg, inverse)
        return Factor(L, dinv, Linv)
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
    return Factor(L, dinv)


#: Columns a phase of the loop factor computes at most, when it carries no inverse
#: (:func:`_cholesky_loop`): ``ceil(K / PHASE_COLUMNS)`` phases of equal width.
PHASE_COLUMNS = 7


def _phases(K: int, inverse: bool) -> list[int]:
    """The loop factor's phase bounds ``[0, ..., K]``: one phase with the inverse (one loop to compile)."""
    n = 1 if inverse else -(-K // PHASE_COLUMNS)
    return [round(i * K / n) for i in range(n + 1)]


def _cholesky_loop(Hs, reg, inverse: bool = True):
    """``(L, L^(-1))`` of ``Hs + reg I`` (``L^(-1)`` None unless ``inverse``): a left-looking
    Cholesky, column by column. Step ``j`` computes ``L``'s column ``j`` from the columns
    before it, which completes ``L``'s row ``j``, and then ``L^(-1)``'s row ``j`` by forward
    substitution on ``e_j`` from the rows before it.

    With the inverse (the latency path), one ``fori_loop`` over all columns, each step
    reading all of ``L`` and ``L^(-1)``: one loop to compile. Without it, the columns run in
    phases (:func:`_phases`): the phase of columns ``[a, b)`` carries only the block
    ``L[a:, :b]`` (the rows above ``a`` are done, the columns from ``b`` on still zero), so a
    step reads the ``(K - a) x b`` entries it needs, not ``K x K``, and sums its ``b`` terms as
    an unrolled fold (one fused loop over the points, not a reduction over the middle axis),
    which pays for one more loop per factor. A right-looking form rewrites the whole trailing
    matrix and inverse every step, and XLA recomputes the pivot's square root and division in
    every element of that update (both measured in docs/solver.md, "Where an iteration goes").
    """
    K = Hs.shape[0]
    tail = (1,) * (Hs.ndim - 2)
    eye = jnp.arange(K).reshape((K, 1) + tail) == jnp.arange(K).reshape((1, K) + tail)
    Hs = Hs + reg * eye
    L = jnp.zeros_like(Hs)
    X = jnp.zeros_like(Hs) if inverse else None
    for a, b in itertools.pairwise(_phases(K, inverse)):
        idx = jnp.arange(a, K).reshape((K - a,) + tail)  # row index of a column's block (K - a, *b)

        def column(j, carry, a=a, b=b, idx=idx, Hb=Hs[a:]):
            Lb, X = carry  # Lb = L[a:, :b]
            row = jax.lax.dynamic_index_in_dim(Lb, j - a, 0, keepdims=False)  # L[j, :b], zeros from j on
            # With the inverse (the latency path) the plain sum: its numbers stay those of before.
            dot = jnp.sum(Lb * row[None], axis=1) if X is not None else _fold([Lb[:, k] * row[k] for k in range(b)])
            col = jax.lax.dynamic_index_in_dim(Hb, j, 1, keepdims=False) - dot
            ljj = _pivot(jax.lax.dynamic_index_in_dim(col, j - a, 0, keepdims=False))
            col = jnp.where(idx > j, col / ljj, jnp.where(idx == j, ljj, 0.0))
            Lb = jax.lax.dynamic_update_index_in_dim(Lb, col, j, 1)
            if X is None:
                return Lb, X
            # X's rows from j on are still zero, so the sum runs over k < j alone.
            xj = (jnp.where(idx == j, 1.0, 0.0) - jnp.sum(row[:, None] * X, axis=0)) / ljj
            return Lb, jax.lax.dynamic_update_index_in_dim(X, xj, j, 0)

        Lb, X = jax.lax.fori_loop(a, b, column, (L[a:, :b], X))
        L = Lb if (a, b) == (0, K) else L.at[a:, :b].set(Lb)
    return L, X


def cho_solve(factor: Factor, g, size: int | None = None):
    """Solve ``H x = g`` with :func:`cholesky`'s factor of ``H``.

    ``g`` is ``(K, *b, *extra)``: trailing ``extra`` axes (several right-hand
    sides) broadcast against the factor. ``size`` uses the leading
    ``size x size`` block only (the factor of ``H``'s leading block).
    """
    L, dinv = factor.L, factor.dinv
    K = (len(L) if isinstance(L, list) else L.shape[0]) if size is None else size
    extra = g.ndim - dinv.ndim

    def ex(v):
        return v.reshape(v.shape + (1,) * extra)

    if not isinstance(L, list):
        # Leading blocks: L's is the leading block's factor, and L^-1's its inverse (L is lower triangular).
        d = ex(dinv[:K])
        if factor.Linv is None:
            return _substitute(ex(L[:K, :K]), g[:K] * d) * d
        X = ex(factor.Linv[:K, :K])
        v = jnp.sum(X * (g[:K] * d)[None], axis=1)
        return jnp.sum(X * v[:, None], axis=0) * d
    gs = [g[i] * ex(dinv[i]) for i in range(K)]
    Lx: list[list[Any]] = [[ex(L[i][j]) if j <= i else None for j in range(K)] for i in range(K)]
    y: list[Any] = [None] * K
    for i in range(K):
        acc = gs[i]
        for k in range(i):
            acc = acc - Lx[i][k] * y[k]
        y[i] = acc / Lx[i][i]
    x: list[Any] = [None] * K
    for i in reversed(range(K)):
        acc = y[i]
        for k in range(i + 1, K):
            acc = acc - Lx[k][i] * x[k]
        x[i] = acc / Lx[i][i]
    return jnp.stack([x[i] * ex(dinv[i]) for i in range(K)])


def _substitute(L, g):
    """``L^(-T) L^(-1) g`` for the loop path's lower-triangular ``L (K, K, ...)`` (zeros above),
    ``g (K, ...)``: forward, then backward substitution, one ``fori_loop`` each. An entry not
    yet computed is zero, so each step's sum over all ``K`` terms is its sum over the solved ones."""
    K = L.shape[0]

    def forward(i, y):
        row = jax.lax.dynamic_index_in_dim(L, i, 0, keepdims=False)
        yi = (jax.lax.dynamic_index_in_dim(g, i, 0, keepdims=False) - jnp.sum(row * y, axis=0)) / (
            jax.lax.dynamic_index_in_dim(row, i, 0, keepdims=False)
        )
        return jax.lax.dynamic_update_index_in_dim(y, yi, i, 0)

    # Derived from the data (not a fresh constant): under shard_map the loops' carries must vary
    # over the mesh as their outputs do (a constant start failed inside a sharded sweep).
    zero = jnp.zeros(jnp.broadcast_shapes(g.shape, L.shape[1:]), jnp.result_type(L, g)) + 0.0 * (g + L[0, 0])
    y = jax.lax.fori_loop(0, K, forward, zero)

    def backward(t, x):
        i = K - 1 - t
        col = jax.lax.dynamic_index_in_dim(L, i, 1, keepdims=False)
        yi = jax.lax.dynamic_index_in_dim(y, i, 0, keepdims=False)
        xi = (yi - jnp.sum(col * x, axis=0)) / jax.lax.dynamic_index_in_dim(col, i, 0, keepdims=False)
        return jax.lax.dynamic_update_index_in_dim(x, xi, i, 0)

    return jax.lax.fori_loop(0, K, backward, zero)


def spd_solve(H, g, reg=0.0, unroll: bool | None = None):
    """Solve ``H x = g`` for symmetric positive definite ``H (K, K, *b)`` (one factorization)."""
    return cho_solve(cholesky(H, reg, unroll), g)
