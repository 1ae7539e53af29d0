"""The load LP: the margin LP's feasible set with the margin held at a floor and one or two load
scalars that enter equilibrium linearly (docs/regions.md), batched on the LP engine
(:mod:`gecko_jax.solve`'s interior point in its general mode, exact) with a certified bracket and
the envelope gradient. :mod:`.regions` and :mod:`.capacity` build their loads on it.
"""

from __future__ import annotations

import functools
import math
import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import scene as sc
from ..model import statics
from ..model.scene import Scene
from ..numerics import implicit
from ..numerics.pytree import pytree_dataclass
from ..solve import (
    BarrierSettings,
    Certified,
    Static,
    certificate,
    check_settings,
    exact_tol,
    feasibility_tol,
    interior_point,
    is_small,
    resolve_dtype,
    scene_basis,
)

__all__ = ["LoadSolution", "solve_loads_unchecked", "load_dtype", "ACTIVE"]

# A load row with a normalized multiplier above this share binds (clipped
# box, capped capacity, limiting row); inactive rows end near mu / s ~ 1e-9.
ACTIVE = 1e-5


# ----------------------------------------------------------------------------
# The load LP, one point; batched below.


def _frame(u):
    """Orthonormal ``T (n_y, n_y)`` whose last column is the unit objective ``u``."""
    if u.shape[0] == 1:
        return u[:, None]
    return jnp.stack([jnp.stack([-u[1], u[0]]), u], axis=1)


def _rows(scene, basis, beta, u, E, e, y0, floor, mask):
    """``B (M, K)``, ``c (M,)`` of ``max t s.t. B (lam, r, t) + c >= 0`` for one point, and the maps back.

    ``y = y0 + sigma T (r, t)``: ``sigma`` scales the load columns of the force
    rows to at most 1 (like the margin LP's d column), and each box row is
    normalized to a unit coefficient, so the interior point sees one scale.
    """
    W, b0 = statics.scene_equilibrium(scene)
    A_hat, p_hat = statics.scene_rows(scene)
    N, pinv = basis
    T = _frame(u)
    P = A_hat @ (pinv @ (beta.T @ T))
    sigma = 1.0 / jnp.maximum(jnp.max(jnp.abs(P)), jnp.finfo(P.dtype).tiny)
    Cp = pinv @ (b0 + beta.T @ y0)
    B_f = jnp.concatenate([A_hat @ N, sigma * P], 1)
    c_f = A_hat @ Cp - p_hat - mask * floor
    coef = sigma * (E @ T)
    nrm = jnp.linalg.norm(coef, axis=1)
    B_e = jnp.concatenate([jnp.zeros((E.shape[0], N.shape[1]), coef.dtype), coef / nrm[:, None]], 1)
    c_e = (E @ y0 + e) / nrm
    return jnp.concatenate([B_f, B_e], 0), jnp.concatenate([c_f, c_e]), sigma, T, Cp


class _LoadOut(NamedTuple):
    """One batch of load LPs' outputs, points first (the scaled LP's ``t``: ``width_t``)."""

    value: typing.Any  # the optimum u . y
    lower: typing.Any
    upper: typing.Any
    y: typing.Any  # (nb, n_y) load scalars at the primal point
    C: typing.Any  # (nb, nC) stacked contact forces
    lam_n: typing.Any  # (nb, M) multipliers, normalized as the dual of the objective
    width_t: typing.Any  # the bracket's width in t
    min_slack: typing.Any
    iterations: typing.Any


class _LoadResiduals(NamedTuple):
    scenes: typing.Any
    beta: typing.Any
    u: typing.Any
    E: typing.Any
    e: typing.Any
    y0: typing.Any
    floor: typing.Any
    C: typing.Any
    y: typing.Any
    sigma: typing.Any
    lam_n: typing.Any


def _load_forward(scenes, basis, beta, u, E, e, y0, floor, static: Static):
    settings = static.settings
    mask_np = np.asarray(static.mask)
    bax = None if static.shared_basis else 0
    mask = jnp.asarray(mask_np, beta.dtype)

    def one(scn, bs, bt, u1, E1, e1, y1, f1):
        return _rows(scn, bs, bt, u1, E1, e1, y1, f1, mask)

    rows = jax.vmap(one, in_axes=(0, bax, 0, 0, 0, 0, 0, 0))
    B, c, sigma, T, Cp = jax.lax.stop_gradient(rows(scenes, basis, beta, u, E, e, y0, floor))
    generic = np.zeros(B.shape[1])
    Bt, ct = B.transpose(1, 2, 0), c.T
    z, lam, it = interior_point(Bt, ct, settings, generic, static.small)
    lower_t, upper_t, _, smin, lam_c = certificate(Bt, ct, z, lam, settings, generic, static.small)
    n_y = u.shape[-1]
    zy = z[-n_y:].T  # (nb, n_y)
    y = y0 + sigma[:, None] * jnp.einsum("bij,bj->bi", T, zy)
    N, pinv = basis
    zl = z[:-n_y]
    load = jnp.einsum("bjr,bj->br", beta, y - y0)
    if static.shared_basis:
        C = Cp + (N @ zl).T + load @ pinv.T
    else:
        C = Cp + jnp.einsum("bij,jb->bi", N, zl) + jnp.einsum("bir,br->bi", pinv, load)
    uy0 = jnp.sum(u * y0, -1)
    value = uy0 + sigma * z[-1]
    lower = uy0 + sigma * lower_t
    upper = uy0 + sigma * upper_t
    total = -jnp.sum(Bt[:, -1] * lam_c, axis=0)
    lam_n = (lam_c / jnp.where(total > 0, total, 1.0)).T  # (nb, M), dual normalization of t
    width_t = upper_t - lower_t
    out = _LoadOut(value, lower, upper, y, C, lam_n, width_t, smin, it)
    return out, _LoadResiduals(scenes, beta, u, E, e, y0, floor, C, y, sigma, lam_n)


def _lagrangian(scene, beta, floor, C, y, lam_f, pinv, mask):
    """The load LP's Lagrangian without its objective: its theta-gradient at the
    primal-dual optimum, times ``sigma``, is the value's gradient (envelope theorem)."""
    W, b0 = statics.scene_equilibrium(scene)
    A_hat, p_hat = statics.scene_rows(scene)
    nu = jax.lax.stop_gradient(-pinv.T @ (A_hat.T @ lam_f))
    s = A_hat @ C - p_hat - mask * floor
    return lam_f @ s + nu @ (W @ C - b0 - beta.T @ y)


@functools.partial(jax.custom_vjp, nondiff_argnums=(8,))
def _solve_loads(scenes, basis, beta, u, E, e, y0, floor, static: Static):
    return _load_forward(scenes, basis, beta, u, E, e, y0, floor, static)[0]


def _solve_loads_fwd(scenes, basis, beta, u, E, e, y0, floor, static):
    out, res = _load_forward(scenes, basis, beta, u, E, e, y0, floor, static)
    return out, (res, basis)


def _solve_loads_bwd(static, res, cts: _LoadOut):
    r, basis = res
    scenes, beta, floor, C, y, lam_n = r.scenes, r.beta, r.floor, r.C, r.y, r.lam_n
    u, E, e, y0 = r.u, r.E, r.e, r.y0
    value_bar = cts.value * r.sigma
    m = len(static.mask)
    mask = jnp.asarray(np.asarray(static.mask), beta.dtype)
    pinv = basis[1]
    pax = None if static.shared_basis else 0

    def lag(scn, bt, fl):
        return jax.vmap(
            lambda s1, b1, f1, C1, y1, l1, p1: _lagrangian(s1, b1, f1, C1, y1, l1[:m], p1, mask),
            in_axes=(0, 0, 0, 0, 0, 0, pax),
        )(scn, bt, fl, C, y, lam_n, pinv)

    sc_bar, beta_bar, floor_bar = implicit.envelope_vjp(lambda th: lag(*th), (scenes, beta, floor), value_bar)
    zeros = jax.tree_util.tree_map(jnp.zeros_like, basis)
    # NOTE: direction, box and cap are not differentiated (their cotangents are zero): the value's
    # dependence on them is piecewise and the library's uses hold them fixed.
    fixed = tuple(jnp.zeros_like(x) for x in (u, E, e, y0))
    return (sc_bar, zeros, beta_bar, *fixed, floor_bar)


_solve_loads.defvjp(_solve_loads_fwd, _solve_loads_bwd)


@pytree_dataclass
class LoadSolution(Certified):
    """One batch of load LPs (``(...)`` the batch shape in front of every array).

    Attributes:
        value: the optimum ``u . y`` (the load's unit); ``nan`` where not converged.
        lower, upper: certified ``lower <= optimum <= upper``.
        y: ``(..., n_y)`` the load scalars at the primal point.
        forces, forces_body: ``(..., n_contacts, 3)`` contact forces (contact / body frame), N.
        multipliers: ``(..., M)`` row multipliers normalized as the dual of the
            objective (force rows contact by contact, then the extra rows).
        eq_residual: ``max |W C - b0 - beta^T y|``, N (N m).
        iterations, converged: as in :class:`gecko_jax.SceneSolution`.
    """

    value: jax.Array
    lower: jax.Array
    upper: jax.Array
    y: jax.Array
    forces: jax.Array
    forces_body: jax.Array
    multipliers: jax.Array
    eq_residual: jax.Array
    iterations: jax.Array
    converged: jax.Array


def solve_loads_unchecked(scene: Scene, beta, u, E, e, y0, floor, dtype) -> LoadSolution:
    """The batched load LP (no input checks; callers validate). Every array broadcasts to the scene's batch.

    ``beta (..., n_y, r)`` over the scene's wrench rows; ``u (..., n_y)`` unit;
    ``E (..., n_e, n_y)``, ``e (..., n_e)``: extra rows ``E y + e >= 0``;
    ``y0 (..., n_y)`` a reference load (the box's centre); ``floor (...)`` N.
    """
    batch = jnp.broadcast_shapes(sc.batch_shape(scene), jnp.shape(floor), jnp.shape(u)[:-1])
    size = math.prod(batch)
    flat = sc.broadcast_flat(scene, batch, dtype)
    basis, per_point = scene_basis(scene, flat, dtype)

    def fl(x, core):
        x = jnp.asarray(x, dtype)
        return jnp.broadcast_to(x, batch + x.shape[x.ndim - core :]).reshape((size,) + x.shape[x.ndim - core :])

    beta, u, E, e, y0, floor = fl(beta, 2), fl(u, 1), fl(E, 2), fl(e, 1), fl(y0, 1), fl(floor, 0)
    u, E, e, y0 = (jax.lax.stop_gradient(x) for x in (u, E, e, y0))
    # The margin solver's compilation key: the load LP is solved exactly.
    static = Static(scene.structure(), BarrierSettings.exact(), not per_point, is_small(size, dtype))
    out = typing.cast(_LoadOut, _solve_loads(flat, basis, beta, u, E, e, y0, floor, static))
    value, lower, upper, y, C, lam_n = out.value, out.lower, out.upper, out.y, out.C, out.lam_n
    width_t, smin, it = out.width_t, out.min_slack, out.iterations
    W, b0 = jax.vmap(statics.scene_equilibrium)(flat)
    Cs, ys = jax.lax.stop_gradient(C), jax.lax.stop_gradient(y)
    rhs = b0 + jnp.einsum("bji,bj->bi", beta, ys)
    eq = jnp.max(jnp.abs(jnp.einsum("bij,bj->bi", W, Cs) - jax.lax.stop_gradient(rhs)), axis=-1)
    f_contact, f_body = jax.vmap(statics.scene_forces)(flat, Cs)
    pmax = jnp.max(jnp.stack([jnp.max(jnp.abs(c.p), axis=-1) for c in flat.contacts]), axis=0)
    force_scale = jax.lax.stop_gradient(
        1.0 + flat.mass * flat.gravity_magnitude + jnp.max(jnp.abs(flat.inertial), axis=-1) + pmax
    )
    converged = (
        jnp.isfinite(value)
        & jnp.isfinite(upper)
        # A dual bound below the primal point's value (width < 0) certifies nothing: an infeasible LP's iterates.
        & (jnp.abs(width_t) <= exact_tol(dtype, force_scale))
        & (smin > 0)
        & (eq <= feasibility_tol(dtype) * force_scale)
    )

    def rs(x, extra=()):
        return x.reshape(batch + extra)

    n = scene.n_contacts
    return LoadSolution(
        value=rs(jnp.where(converged, value, jnp.nan)),
        lower=rs(jnp.where(converged, lower, -jnp.inf)),
        upper=rs(upper),
        y=rs(y, y.shape[1:]),
        forces=rs(f_contact, (n, 3)),
        forces_body=rs(f_body, (n, 3)),
        multipliers=rs(lam_n, lam_n.shape[1:]),
        eq_residual=rs(eq),
        iterations=rs(it),
        converged=rs(converged),
    )


_solve_loads_jit = jax.jit(solve_loads_unchecked, static_argnames=("dtype",))


def load_dtype(dtype, scene):
    dtype = resolve_dtype(dtype, scene.gravity)
    check_settings(BarrierSettings.exact(), dtype)
    return dtype
