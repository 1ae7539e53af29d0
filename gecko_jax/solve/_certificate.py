"""The certified bracket ``lower <= d* <= upper`` of any iterate, by weak duality."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from ._kernel import _e_last, _Kernel, _rounding, feasibility_tol
from ._linear import DenseRows, as_rows
from .settings import BarrierSettings


def _weak_duality(rows, c, z, lam_p, w, generic: bool, feasible):
    """``upper``: the dual objective of multipliers ``lam_p (m, nb)`` that balance (``rows.project``,
    to rounding), normalized here; ``inf`` where they are not dual feasible. ``rows``: the form
    (:mod:`._linear`); ``w``: ``(m, 1)`` margin flags or None (all); ``feasible``: ``(nb,)`` the
    primal point ``z`` holds every row (to the caller's tolerance)."""
    if generic:
        # The dual normalization g . lam = -1 for the objective column g.
        total = -jnp.sum(rows.B[:, -1] * lam_p, axis=0)
    else:
        total = jnp.sum(lam_p if w is None else w * lam_p, axis=0)
    lam_p = lam_p / jnp.where(total > 0, total, 1.0)
    # A balance residual above sqrt(eps) of the force scale is not accepted at all.
    resid_tol = math.sqrt(float(jnp.finfo(rows.dtype).eps)) * rows.scale(c)
    objective, resid = rows.balance(lam_p, z, c)
    dual_ok = jnp.all(lam_p >= 0, axis=0) & (total > 0) & feasible & (resid <= resid_tol)
    return jnp.where(dual_ok, objective + resid, jnp.inf)


def _vertex_certificate(B, c, z, lam, optimal, kern: _Kernel):
    """:func:`certificate`'s ``(lower, upper, decrement, min_slack, lam)`` at a simplex vertex
    (every row a margin row). ``lower = d + min s`` (the primal point with ``d`` lowered to its
    smallest slack holds every row); ``upper`` by weak duality from the vertex's own
    multipliers, which balance without a projection (``B_W^T lam = -e``); a multiplier the
    optimality test let pass at ``-TOL`` counts as zero, its share left in the residual term.
    A vertex's slacks are zero on its working set: ``min_slack`` is the smallest, zero to
    rounding, and the primal point counts as feasible down to the rounding allowance. A point
    not ``optimal`` (``(nb,)``, at the pivot cap or unbounded) gets no ``upper``: flagged."""
    rows = DenseRows(B, kern)
    s = rows.matvec(z) + c
    smin = jnp.min(s, axis=0)
    scale = 1.0 + jnp.max(jnp.abs(c), axis=0)
    feasible = optimal & (smin >= -_rounding(B.dtype, scale))
    upper = _weak_duality(rows, c, z, jnp.maximum(lam, 0.0), None, False, feasible)
    return z[-1] + smin, upper, jnp.zeros_like(smin), smin, lam


#: float32 certificate: the second projection's metric saturates at this share of the largest.
SATURATION = 1e-2


def certificate(B, c, z, lam, settings: BarrierSettings, mask=None, small: bool = False):
    """Certified bracket and barrier decrement at the returned point.

    ``B``: the rows, a dense ``(m, K, nb)`` (the nullspace form) or a form of :mod:`._linear`.
    ``lower = d + min s`` over the margin rows (a feasible primal point's
    margin; every hard row must hold, ``s > 0``). For ``upper``,
    the iteration's multipliers ``lam`` are projected onto the balanced ones
    (``G^T lam = 0`` in nullspace coordinates) in the metric ``D = lam / s`` -- which
    moves each multiplier by a small fraction of itself near the central path -- with
    one refinement step, and normalized to sum to one over the margin rows. If the
    result is nonnegative, ``lam . c`` plus the rounding residual's effect at the primal
    point bounds d* from above by weak duality; else ``upper = inf``. In the nullspace
    form one Cholesky factor of ``B^T D B`` serves the projection (its leading block)
    and, in smoothed mode, the barrier Newton decrement.
    """
    rows = as_rows(B, small)
    m, K, nb = rows.shape
    dtype = rows.dtype
    mu_t = settings.mu_target
    s = rows.matvec(z) + c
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
        allow = feasibility_tol(dtype) * rows.scale(c)
        pos = jnp.where(w > 0, s > 0, s > -allow)
        s_safe = jnp.where(w > 0, jnp.where(pos, s, 1.0), jnp.maximum(s, allow))
        smin = jnp.min(jnp.where(w > 0, s, s + allow), axis=0)
        if generic:
            # A general LP's objective is z[-1] itself, certified by a primal point that holds every row.
            lower = jnp.where(jnp.all(pos, axis=0), d, -jnp.inf)
    lam_c = lam
    D = lam / s_safe
    factor = rows.factor(D)
    feasible = jnp.all(pos, axis=0)
    upper = _weak_duality(rows, c, z, rows.project(lam_c, D, factor), w, generic, feasible)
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
        upper = jnp.minimum(upper, _weak_duality(rows, c, z, rows.project(lam_c, M), w, generic, feasible))
    if settings.is_exact:
        dec = jnp.zeros_like(d)
    else:
        g = _e_last(K, d) + rows.rmatvec(mu_t / s_safe)
        dec = jnp.sqrt(jnp.maximum(jnp.sum(g * rows.solve(factor, g), axis=0), 0.0) / mu_t)
        dec = jnp.where(jnp.all(pos, axis=0), dec, jnp.inf)
    return lower, upper, dec, smin, lam_c
