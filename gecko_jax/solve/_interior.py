"""The Mehrotra predictor-corrector interior point on ``max d s.t. s = B z + c >= 0``, batch-minor."""

from __future__ import annotations

import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._kernel import _e_last, exact_tol, feasibility_tol
from ._linear import as_rows
from .settings import BarrierSettings


def _max_step(x, dx, eta):
    """Largest step in [0, 1] keeping ``x + a dx`` a fraction ``1 - eta`` inside ``x > 0``."""
    neg = dx < 0
    ratio = jnp.where(neg, -x / jnp.where(neg, dx, -1.0), jnp.inf)
    return jnp.minimum(1.0, eta * jnp.min(ratio, axis=0))


#: A neighbour's barrier point seeds a warm start only this near the new one's: its duality
#: measure within this factor of ``mu_target`` ...
WARM_MU_RATIO = 1e3


#: ... and its multipliers' dual residual ``max |B^T lam + e_d|`` (``lam`` sums to one over
#: rows of unit norm) within this. Both bounds separate a grid neighbour (which saves
#: iterations) from an unrelated configuration (which costs them): docs/solver.md, "Warm starts".
WARM_DUAL_RESIDUAL = 0.05


class WarmStart(NamedTuple):
    """A neighbour's barrier point, the start of the next points (:func:`_warm`)."""

    z: typing.Any  # (K, nb): its iterate (lam, d) in nullspace coordinates
    lam: typing.Any  # (m, nb): its row multipliers
    warm: typing.Any  # (nb,) bool: it converged, so it may seed its successor


class IPState(NamedTuple):
    """The interior point's state of every point of a chunk, batch-minor (:func:`_ip_step`)."""

    z: typing.Any  # (K, nb): the iterate z = (lam, d)
    s: typing.Any  # (m, nb): the slack variables with hard rows, else a (1, nb) placeholder
    lam: typing.Any  # (m, nb): the row multipliers
    rd: typing.Any  # (nb,): a bound on the dual residual
    done: typing.Any  # (nb,) bool: stopped (converged, not finite, or at max_iter)
    it: typing.Any  # (nb,) int32: steps taken


class _Loop(NamedTuple):
    step: typing.Any  # the chunk's steps (its slowest point's)
    state: IPState


def _warm(rows, c, z0, lam0, start: WarmStart, mu_t):
    """The start ``(z, lam)`` from a neighbour's barrier point ``start`` (:class:`WarmStart`).

    Every row a margin row: lowering ``d`` lifts every slack alike, so the
    neighbour's point is made strictly feasible by the least lowering that
    leaves the smallest slack at ``mu_t / max lam``, the central path's
    smallest slack at the neighbour. Its multipliers are kept. A point whose
    neighbour is far (:data:`WARM_MU_RATIO`, :data:`WARM_DUAL_RESIDUAL`), not
    converged (``warm`` False) or not finite keeps the cold start ``(z0, lam0)``:
    from a far neighbour the iteration takes more steps than from cold.
    """
    lp, warm = start.lam, start.warm
    zp = rows.equilibrate(start.z)
    m, K, _ = rows.shape
    sp = rows.matvec(zp) + c
    floor = mu_t / jnp.max(lp, axis=0)
    lower = jnp.minimum(0.0, jnp.min(sp, axis=0) - floor)
    zw = zp.at[-1].add(lower)
    sw = sp - lower  # every row's last column is -1: lowering d lifts each slack by as much
    mu_w = jnp.sum(sw * lp, axis=0) / m
    rd_w = rows.dual_residual(rows.rmatvec(lp) + _e_last(K, c[0]))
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
    eta: float
    stop_dec: float
    gap_tol: jax.Array
    dual_tol: float
    e: jax.Array
    hard: bool
    generic: bool
    rp_tol: jax.Array


def _constants(rows, c, settings: BarrierSettings, mask) -> _Constants:
    """The iteration's constants for rows ``rows`` (:mod:`._linear`), ``c (m, nb)`` and margin flags ``mask``."""
    m, K, nb = rows.shape
    dtype = rows.dtype
    f64 = dtype == jnp.float64
    scale = rows.scale(c)
    return _Constants(
        m=m,
        K=K,
        nb=nb,
        dtype=dtype,
        mu_t=settings.mu_target,
        exact=settings.is_exact,
        eta=0.99 if f64 else 0.95,
        stop_dec=1e-5 if f64 else 0.1,
        gap_tol=0.1 * exact_tol(dtype, scale),
        dual_tol=1e-10 if f64 else 1e-5,
        e=_e_last(K, c[0]),
        hard=mask is not None and not np.all(np.asarray(mask) > 0),
        generic=mask is not None and not np.any(np.asarray(mask) > 0),
        rp_tol=0.1 * feasibility_tol(dtype) * scale,
    )


def _ip_start(rows, c, settings: BarrierSettings, mask, start=None):
    """The iteration's first :class:`IPState` (:func:`interior_point`); ``rows`` as in :func:`_ip_step`."""
    p = _constants(rows, c, settings, mask)
    # The slacks at the origin (d = 0): c itself where z = 0 holds equilibrium.
    base = c if rows.origin is None else rows.matvec(rows.origin) + c
    K, nb, dtype, mu_t, hard, generic = p.K, p.nb, p.dtype, p.mu_t, p.hard, p.generic
    if generic:
        # No margin rows: a general LP ``max z[-1] s.t. B z + c >= 0`` (the
        # load LPs of gecko_jax.analyses.loads). Start at z = 0 with positive slacks.
        g = jnp.abs(rows.B[:, -1])
        d0 = jnp.where(jnp.all(jnp.isfinite(c), axis=0), 0.0, jnp.nan).astype(dtype)
        s0 = jnp.maximum(base, 1.0)
        w0 = 1.0 / s0
        lam0 = w0 / jnp.maximum(jnp.sum(g * w0, axis=0), jnp.finfo(dtype).tiny)
    elif hard:
        w = jnp.asarray(np.asarray(mask), dtype)[:, None]
        d0 = jnp.min(jnp.where(w > 0, base, jnp.inf), axis=0) - 1.0
        s0 = jnp.where(w > 0, base - d0, jnp.maximum(base, 1.0))
        w0 = 1.0 / s0
        lam0 = w0 / jnp.sum(w * w0, axis=0)
    else:
        d0 = jnp.min(base, axis=0) - 1.0
        s0 = None
        w0 = 1.0 / (base - d0)
        lam0 = w0 / jnp.sum(w0, axis=0)  # centred (s lam const) with sum lam = 1
    z0 = (jnp.zeros((K, nb), dtype) if rows.origin is None else rows.origin).at[-1].set(d0)
    if start is not None and not hard:
        z0, lam0 = _warm(rows, c, z0, lam0, start, mu_t)
    rd0 = rows.dual_residual(rows.rmatvec(lam0) + p.e)

    # Carries derived from the data (not fresh constants) stay valid under
    # shard_map, where every carry must vary over the mesh like the data.
    done0 = ~jnp.isfinite(d0)
    s_init = s0 if hard else jnp.zeros((1, nb), dtype) + 0.0 * d0
    return IPState(z0, s_init, lam0, rd0, done0, done0.astype(jnp.int32) * 0)


def _ip_step(rows, c, state: IPState, settings: BarrierSettings, mask) -> IPState:
    """One predictor-corrector step of every point not done (:func:`interior_point`).

    ``rows``: the form's rows (:mod:`._linear`), ``c (m, nb)`` their offsets.

    A point is done once it stops on its test, takes a step that is not
    finite, or has taken ``settings.max_iter`` steps; its state then stays.
    """
    p = _constants(rows, c, settings, mask)
    m, mu_t, eta, e, hard = p.m, p.mu_t, p.eta, p.e, p.hard
    z, s_var, lam, rd, done, it = state.z, state.s, state.lam, state.rd, state.done, state.it
    if hard:
        s = s_var
        rp = rows.matvec(z) + c - s
    else:
        s = rows.matvec(z) + c
    mu = jnp.sum(s * lam, axis=0) / m
    D = lam / s
    factor = rows.factor(D)
    # Predictor: the affine-scaling direction (target mu = 0).
    if hard:
        Drp = rows.rmatvec(D * rp)
        dz_a = rows.solve(factor, e - Drp)
        ds_a = rows.matvec(dz_a) + rp
    else:
        dz_a = rows.solve(factor, e)
        ds_a = rows.matvec(dz_a)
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
    rhs = e + rows.rmatvec(wc)
    if hard:
        dz = rows.solve(factor, rhs - Drp)
        ds = rows.matvec(dz) + rp
    else:
        dz = rows.solve(factor, rhs)
        ds = rows.matvec(dz)
    dl = wc - lam - D * ds
    ap = _max_step(s, ds, eta)
    ad = _max_step(lam, dl, eta)
    z_new = z + ap * dz
    lam_new = lam + ad * dl
    rd_new = rd * (1.0 - ad)
    if hard:
        # Snap to the true slacks as soon as they are all positive: the
        # iterate is then primal feasible (r_p = 0) and stays so.
        s_true = rows.matvec(z_new) + c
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
    return IPState(z, s_var, lam, rd, done, it)


def interior_point(B, c, settings: BarrierSettings, mask=None, small: bool = False, start=None):
    """Mehrotra predictor-corrector on ``max d s.t. s = B z + c >= 0`` (``d = z[-1]``).

    ``B``: the rows, a dense ``(m, K, nb)`` (the nullspace form) or a form of :mod:`._linear`.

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

    ``start``: optional :class:`WarmStart` of neighbouring points (:func:`_warm`);
    a structure with hard rows starts cold.

    Returns ``(z (K, nb), lam (m, nb), iterations (nb,))``.
    """
    rows = as_rows(B, small)
    state = _ip_start(rows, c, settings, mask, start)

    def body(loop: _Loop) -> _Loop:
        return _Loop(loop.step + 1, _ip_step(rows, c, loop.state, settings, mask))

    def cond(loop: _Loop):
        return (loop.step < settings.max_iter) & ~jnp.all(loop.state.done)

    final = jax.lax.while_loop(cond, body, _Loop(0, state)).state
    return final.z, final.lam, final.it
