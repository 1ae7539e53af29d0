"""The exact margin LP's vertex by a batched primal simplex (``BarrierSettings.exact(method="simplex")``).

The LP is the solver's own form (:mod:`gecko_jax.solve`)::

    max z[-1]   s.t.   s = B z + c >= 0,     B (m, K), c (m,), z free,

where every row is a margin row (its last column is ``-1``), so that
``z = (0, d)`` is feasible for every ``d <= min c`` and no phase one is needed.

The method: a working set of ``K`` rows whose inverse ``M`` (``K x K``) is kept,
started with ``K`` artificial rows ``z_k = 0`` (the identity, its own inverse), of
which the margin's leaves at once in closed form: ``d = min c``, the row of least
``c`` taking its place (``[[I, 0], [g^T, -1]]`` is its own inverse). A pivot
moves one position's row off (the objective's gain is ``M[K-1, j]``, the negated
multiplier ``lam_j``) along column ``j`` of ``M`` until a row outside the
working set blocks (the ratio test), and that row takes position ``j``: the inverse
is updated in product form (``w = b^T M``, ``M e_j / w_j`` in column ``j``, the
others less ``M e_j w / w_j``). An artificial row leaves first, in whichever
direction gains (any direction where its gain is zero: the row that blocks first);
then Dantzig's rule, the most negative multiplier. The vertex is optimal when no
multiplier is negative (to :data:`TOL`); its multipliers solve ``B_W^T lam = -e``
and so sum to one: the dual point of the certificate (``solver``'s weak-duality
bound), which needs no projection.

Per pivot a point does a rank-one update of ``M`` and two products of ``B`` with a
vector, a third of an interior-point iteration's arithmetic (the Gram matrix and its
factor); it takes more steps (StickyBot: 10.3 pivots a point, 8 of them leaving the
artificial rows, against 7.2 interior-point iterations), in chunks small enough that
``B`` stays in the core's L1 cache (:data:`CHUNK_ELEMENTS`). docs/solver.md, "The
simplex", has the measurements.

NOTE: the paper solves its LP with a generic solver; this is not the paper's method,
only another exact solver of the same LP, checked against HiGHS (tests/test_simplex.py).
A degenerate vertex can make Dantzig's rule cycle: such a point runs to its pivot cap
and is flagged (never a wrong number).

Every array is batch-minor, ``(..., nb)``, as in :mod:`gecko_jax.numerics.dense`.
"""

from __future__ import annotations

import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["vertex", "CHUNK_ELEMENTS", "TOL"]

#: Below this a multiplier counts as zero and a direction's row product as no block
#: (float64; the rows are in N over unit directions, the unknowns in N).
TOL = 1e-12

#: Points per chunk on CPU: the chunk's row matrix ``B`` (rows x unknowns x points) within
#: this many elements, 17 KB in float64 (StickyBot's 16 points): each pivot reads ``B`` twice
#: and ``M`` twice, and once they outgrow a core's L1 data cache the pivots run slower
#: (python benchmarks/simplex.py measures the chunk size; docs/solver.md, "The simplex").
CHUNK_ELEMENTS = 2176


class _Pivots(NamedTuple):
    """The pivot loop's carry, batch-minor: ``step``, the vertex ``z (K, nb)`` and its slacks
    ``s (m, nb)``, the working rows' inverse ``M (K, K, nb)``, ``art (K, nb)`` the positions still
    artificial, ``in_w (m, nb)`` the working rows, ``row_of (K, nb)`` the row at each position,
    ``done (nb,)`` and the ``pivots (nb,)`` each point took."""

    step: typing.Any
    z: typing.Any
    s: typing.Any
    M: typing.Any
    art: typing.Any
    in_w: typing.Any
    row_of: typing.Any
    done: typing.Any
    pivots: typing.Any


def vertex(B, c, max_pivots: int):
    """The optimal vertex of ``max z[-1] s.t. B z + c >= 0`` for every point of a chunk.

    ``B (m, K, nb)``, ``c (m, nb)``: every row a margin row (``B[:, -1] = -1``).
    ``max_pivots``: the cap on pivots, the ``K`` that leave the artificial start included.

    Returns ``(z (K, nb), lam (m, nb), pivots (nb,), optimal (nb,))``: the vertex, its row
    multipliers (zero off the working set, ``B^T lam = -e_K`` to rounding), the pivots taken,
    and whether the point stopped optimal (not at the cap, not unbounded, no artificial row left).
    """
    m, K, nb = B.shape
    pos, rows = jnp.arange(K)[:, None], jnp.arange(m)[:, None]
    # The first pivot in closed form: d rises from any feasible start until the row of least c
    # blocks (d = min c, every slack c - d >= 0), and that row b = (g, -1) takes position K-1.
    # The working matrix [[I, 0], [g^T, -1]] is its own inverse.
    first = jnp.argmin(c, axis=0)
    at_first = rows == first[None]
    g = jnp.sum(jnp.where(at_first[:, None], B, 0.0), axis=0)  # (K, nb): b, its last entry -1
    eye = jnp.broadcast_to(jnp.eye(K, dtype=B.dtype)[:, :, None], (K, K, nb))
    M = jnp.where((pos == K - 1)[:, :, None] & jnp.ones((1, K, 1), bool), g[None], eye)
    z = jnp.zeros((K, nb), B.dtype).at[-1].set(jnp.min(c, axis=0))

    def body(state: _Pivots) -> _Pivots:
        z, s, M, art, in_w, row_of, done = state.z, state.s, state.M, state.art, state.in_w, state.row_of, state.done
        gain = M[-1]
        # An artificial row with any gain leaves first (in its gaining direction); one with
        # none only when no other position gains, below; a real row only where it gains.
        score = jnp.where(art & (jnp.abs(gain) > TOL), jnp.inf, jnp.where(art, 0.0, gain))
        stuck = art & (jnp.abs(gain) <= TOL)
        optimal = (jnp.max(score, axis=0) <= TOL) & ~jnp.any(stuck, axis=0)
        # No position gains but an artificial row is left: it leaves in any direction that blocks.
        score = jnp.where(jnp.max(score, axis=0) <= TOL, jnp.where(stuck, 1.0, -jnp.inf), score)
        j = jnp.argmax(score, axis=0)
        at_j = pos == j[None]
        col = jnp.sum(jnp.where(at_j[None], M, 0.0), axis=1)
        g_j = jnp.sum(jnp.where(at_j, gain, 0.0), axis=0)
        dz = jnp.where(jnp.any(at_j & art, axis=0) & (g_j < 0), -col, col)
        ds = jnp.sum(B * dz[None], axis=1)
        free = ~in_w
        r = jnp.maximum(s, 0.0) / jnp.where(jnp.abs(ds) > TOL, jnp.abs(ds), 1.0)
        ratio = jnp.where(free & (ds < -TOL), r, jnp.inf)
        t = jnp.min(ratio, axis=0)
        blocked = jnp.any(at_j & stuck, axis=0) & ~jnp.isfinite(t)

        def flipped(args):
            # A gainless artificial row may move either way: the other way where this one does not
            # block. Rare (an unbounded face direction: an uncapped friction cone), so skipped
            # unless a point of the chunk needs it (7% of StickyBot's time a point).
            ratio, dz, ds = args
            back = jnp.where(free & (ds > TOL), r, jnp.inf)
            flip = blocked & jnp.isfinite(jnp.min(back, axis=0))
            return jnp.where(flip, back, ratio), jnp.where(flip, -dz, dz), jnp.where(flip, -ds, ds)

        ratio, dz, ds = jax.lax.cond(jnp.any(blocked), flipped, lambda args: args, (ratio, dz, ds))
        i, t = jnp.argmin(ratio, axis=0), jnp.min(ratio, axis=0)
        unbounded = ~jnp.isfinite(t)
        at_i = rows == i[None]
        w = jnp.sum(jnp.sum(jnp.where(at_i[:, None], B, 0.0), axis=0)[:, None] * M, axis=0)  # b^T M
        new_col = col / jnp.sum(jnp.where(at_j, w, 0.0), axis=0)
        M_new = jnp.where(at_j[None], new_col[:, None], M - new_col[:, None] * jnp.where(at_j, 0.0, w)[None])
        move = ~done & ~optimal & ~unbounded
        t = jnp.where(unbounded, 0.0, t)
        left = (rows == jnp.sum(jnp.where(at_j, row_of, 0), axis=0)[None]) & jnp.any(at_j & ~art, axis=0)
        z = jnp.where(move, z + t * dz, z)
        s = jnp.where(move, s + t * ds, s)
        M = jnp.where(move, M_new, M)
        in_w = jnp.where(move, (in_w | at_i) & ~left, in_w)
        row_of = jnp.where(move & at_j, i[None].astype(row_of.dtype), row_of)
        art = art & ~(move & at_j)
        return _Pivots(state.step + 1, z, s, M, art, in_w, row_of, done | optimal | unbounded, state.pivots + move)

    # Every per-point start derives from the data (done0: False unless c is not finite), so
    # that under shard_map it varies over the mesh as the loop's outputs do.
    done0 = ~jnp.isfinite(z[-1])
    state = _Pivots(
        step=1,
        z=z,
        s=c - z[-1],
        M=M,
        art=(pos < K - 1) & (done0 | ~done0)[None],
        in_w=at_first,
        row_of=jnp.where(pos == K - 1, first[None], 0).astype(jnp.int32),
        done=done0,
        pivots=done0.astype(jnp.int32) * 0 + 1,
    )
    state = jax.lax.while_loop(lambda q: (q.step < max_pivots) & ~jnp.all(q.done), body, state)
    z, M, art, row_of, pivots = state.z, state.M, state.art, state.row_of, state.pivots
    at_row = (rows[:, None] == row_of[None]) & ~art[None]  # (m, K, nb): row i holds position j
    # The steps' rounding leaves the working rows' slacks at ~1e-13 N, not zero: one step of
    # iterative refinement, z - M s_W, puts the vertex on them to rounding again.
    s_w = jnp.sum(jnp.where(at_row, (jnp.sum(B * z[None], axis=1) + c)[:, None], 0.0), axis=0)
    z = z - jnp.sum(M * s_w[None], axis=1)
    lam = jnp.sum(jnp.where(at_row, jnp.where(art, 0.0, -M[-1])[None], 0.0), axis=1)
    optimal = ~jnp.any(art, axis=0) & (jnp.max(M[-1], axis=0) <= TOL)
    return z, lam, pivots, optimal
