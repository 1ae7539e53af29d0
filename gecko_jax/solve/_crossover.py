"""The exact margin LP at many contacts: the block form's barrier point, then a crossover to its vertex.

The exact LP's vertex is what the nullspace form's interior point and the simplex find, at a cost
that grows like ``n^3`` in the contacts (a dense ``K x K`` system every iteration or pivot). The
block form (:mod:`._block`) reaches a barrier point in ``O(n)`` a step, but only while its
per-contact blocks stay well conditioned: at ``t = CROSSOVER_T_FINAL`` its binding rows' slacks
are ``mu / lam`` (about 1e-5 N and less) against a tenth of a newton and more for the others,
while driven to the vertex itself (``mu -> 0``) the blocks lose their loose directions
(docs/solver.md, "Many contacts"). So the crossover:

1. the block form's barrier point at ``CROSSOVER_T_FINAL`` (smoothed, ``O(n)`` a step);
2. its forces in the nullspace coordinates ``z``, and the ``K`` rows of least slack taken as the
   vertex's working set ``W``;
3. the inverse of ``B_W`` (``K x K``, once a point: Gauss-Jordan, :func:`gecko_jax.numerics.dense.inverse`):
   the vertex ``B_W z = -c_W`` (one step of iterative refinement), and its multipliers, minus
   the inverse's last row;
4. where the vertex holds every row but a multiplier is negative, simplex pivots from it (the
   simplex's own loop, started at this vertex).

The simplex's vertex certificate then certifies it (weak duality from the vertex's own
multipliers, no projection). A vertex that breaks a row (a wrong working set: a face the barrier
point had not yet left) is flagged, and :func:`gecko_jax.solve.solve_scene_unchecked` re-solves
the flagged points by the simplex in the nullspace form. Every row must be a margin row (the
vertex certificate's normalization, as the simplex's).

NOTE: not the paper's method (it solves its LP with a generic solver): a crossover, as interior
point codes do before a simplex clean-up, checked against HiGHS (tests/test_block.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..numerics import dense
from . import _block
from . import _simplex as simplex
from ._form import Static
from ._interior import interior_point
from ._kernel import _rounding
from .settings import BarrierSettings

__all__ = ["CROSSOVER_T_FINAL", "CROSSOVER_PIVOTS", "barrier_forces", "vertex"]

#: The block form's barrier parameter before the crossover, 1/N: large enough that the binding
#: rows' slacks lie far below the others' (the working set is the ``K`` least), small enough that
#: the per-contact blocks keep their loose directions (tests/test_block.py measures the share of
#: points the crossover certifies).
CROSSOVER_T_FINAL = 1.0e7


#: Pivots the simplex may take from the crossover's vertex (a degenerate optimum's other working
#: set is a few pivots away; a point still not optimal is flagged and re-solved from cold).
CROSSOVER_PIVOTS = 16


def barrier_forces(scenes, static: Static):
    """The block form's barrier point at :data:`CROSSOVER_T_FINAL` of a chunk (scenes points first).

    Returns ``(C (nb, nC), iterations (nb,))``: the contact unknowns in the scene's order.
    """
    lay = _block.layout(static.structure)
    rows = _block.BlockRows(*jax.lax.stop_gradient(_block.chunk_groups(scenes, lay)), lay)
    smoothed = BarrierSettings(t_final=CROSSOVER_T_FINAL, max_iter=static.settings.max_iter)
    z, _, it = interior_point(rows, rows.offsets(), smoothed, lay.mask, static.small)
    z = rows.equilibrate(z)
    return z[:-1][np.asarray(lay.perm)].T, it


def vertex(B, c, z, max_pivots: int):
    """The optimal vertex from the ``K`` rows of least slack at ``z``.

    ``B (m, K, nb)``, ``c (m, nb)``: the nullspace form's rows ``s = B z + c`` (every row a margin
    row); ``z (K, nb)`` a point near the optimal face. The working rows' vertex and multipliers
    come from their inverse; where the vertex holds every row but a multiplier is
    negative (a degenerate optimum's other working set), the simplex pivots on from it
    (:func:`gecko_jax.solve._simplex.vertex`, at most ``max_pivots``).

    Returns ``(z (K, nb), lam (m, nb), pivots (nb,), optimal (nb,))`` as the simplex does; a
    vertex that breaks a row (or working rows that are dependent) is not optimal: flagged.
    """
    m, K, nb = B.shape
    s = jnp.sum(B * z[None], axis=1) + c
    work = jnp.argsort(s, axis=0)[:K]  # (K, nb): the working rows, one a position
    BW = jnp.take_along_axis(B, work[:, None, :], axis=0)  # (K positions, K unknowns, nb)
    cW = jnp.take_along_axis(c, work, axis=0)  # (K, nb)
    M = dense.inverse(BW)  # (K unknowns, K positions, nb)

    def apply(x):
        return jnp.sum(M * x[None], axis=1)

    zv = -apply(cW)
    # Rounding leaves the working rows' slacks at ~1e-13 N: one step of iterative refinement.
    zv = zv - apply(jnp.sum(BW * zv[None], axis=1) + cW)
    solved = jnp.all(jnp.isfinite(zv), axis=0) & jnp.all(jnp.isfinite(M), axis=(0, 1))
    zv = jnp.where(solved[None], zv, z)
    M = jnp.where(solved[None, None], M, 0.0)
    s_v = jnp.sum(B * zv[None], axis=1) + c
    scale = 1.0 + jnp.max(jnp.abs(c), axis=0)
    feasible = solved & (jnp.min(s_v, axis=0) >= -_rounding(B.dtype, scale))
    # Dual feasible already (M[-1] = -lam_W <= TOL), or nothing to pivot from: no pivot.
    done = ~feasible | (jnp.max(M[-1], axis=0) <= simplex.TOL)
    z, lam, pivots, optimal = simplex.vertex(B, c, max_pivots, simplex.Start(zv, M, work, done))
    return z, lam, pivots, optimal & feasible
