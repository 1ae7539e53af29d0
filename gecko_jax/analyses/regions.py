"""Exact robust support regions and load capacities: LPs in the contact forces and one or two load scalars.

With the contacts fixed, every question here is the margin LP's feasible set
with the margin held at a ``floor`` (N) and a load that enters equilibrium
linearly (docs/regions.md):

    max  u . y   over forces C and load scalars y
    s.t. W C = b0 + beta^T y,   every margin row's distance >= floor,   every hard row >= 0,
         E y + e >= 0 (the box, or a cap on an unbounded capacity)

``W, b0`` are the scene's equilibrium (``statics.scene_equilibrium``), and
``beta (n_y, r)`` says how each load scalar changes the wrench the contacts
must supply:

* **COM position** ``c = y_1 e_1 + y_2 e_2`` in a plane (``n_y = 2``, m): the
  contacts then hold no moment about ``c``, i.e. ``sum p_i x f_i = c x F``
  with ``F`` the contacts' total force (``-mass g``); ``beta_j = (0, e_j x F)``.
  Contact positions stay relative to the nominal COM. The region
  ``{c : margin(c) >= floor}`` is the projection of a polyhedron: a convex
  polygon (Bretl and Lall 2008), found here from its support function
  ``h(u) = max u . y`` (:func:`support`, :func:`region`).
* **Tool force** ``s`` (N) that the robot applies at a body-frame ``point``
  along unit ``direction`` (e.g. a drill pushed into the wall): the world
  pushes back, so ``beta = (d, point x d)``.
* **Payload** ``s`` (kg) hung at ``point``: a load ``s GRAVITY g`` there,
  ``beta = -(GRAVITY g, point x GRAVITY g)``.
* **Acceleration** ``s`` (m/s^2) of the COM along unit ``direction`` (no
  rotation): the contacts supply ``mass (a - GRAVITY g)``, ``beta = (mass d, 0)``.

Each LP is solved by the margin solver's interior point (``solver``'s general
mode, exact), batched, with a certified bracket (``lower``: a primal point
that holds every row; ``upper``: a dual-feasible point, weak duality) and its
gradient by the envelope theorem (the LP's Lagrangian at the primal-dual
optimum). NOTE: the paper computes none of these; they are this library's.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
from jax.typing import DTypeLike

from ..model import scene as sc
from ..model import statics
from ..model.scene import GRAVITY, Scene
from ..model.validation import as_finite, check_scene, is_concrete
from ..numerics.pytree import pytree_dataclass
from ..solve import (
    BarrierSettings,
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

__all__ = [
    "LoadSolution",
    "SupportSolution",
    "Region",
    "CapacitySolution",
    "CAPACITY_KINDS",
    "DEFAULT_PLANE",
    "support",
    "polygon_area",
    "region_area",
    "region",
    "default_box",
    "capacity",
    "capacity_load",
    "default_cap",
    "support_unchecked",
    "shift_com",
    "check_plane",
    "check_box",
    "check_floor",
]

#: The body x-y plane (at the COM's height): the default plane of a region.
DEFAULT_PLANE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))

#: The capacities :func:`capacity` computes, with the unit of each value.
CAPACITY_KINDS = {"force": "N", "payload": "kg", "acceleration": "m/s^2"}

# A load row with a normalized multiplier above this share binds (clipped
# box, capped capacity, limiting row); inactive rows end near mu / s ~ 1e-9.
_ACTIVE = 1e-5


# ----------------------------------------------------------------------------
# Input checks (before any solve; each names its field and range).


def check_plane(plane) -> np.ndarray:
    """``(2, 3)`` orthonormal body-frame axes of a region's plane, or ``ValueError``."""
    P = as_finite("plane", plane)
    if P.shape != (2, 3):
        raise ValueError(f"plane must be two body-frame unit vectors, shape (2, 3); got shape {P.shape}")
    n = np.linalg.norm(P, axis=1)
    if np.any(np.abs(n - 1.0) > 1e-6):
        raise ValueError(f"plane's two vectors must be unit length (to 1e-6); got lengths {n.tolist()}")
    if abs(float(P[0] @ P[1])) > 1e-6:
        raise ValueError(
            f"plane's two vectors must be orthogonal (|e1 . e2| <= 1e-6; a degenerate plane has no area); "
            f"got e1 . e2 = {float(P[0] @ P[1])}"
        )
    return P


def check_box(box) -> np.ndarray:
    """``[u_min, u_max, v_min, v_max]`` (m, plane coordinates) with min < max, or ``ValueError``."""
    b = as_finite("box", box)
    if b.shape != (4,):
        raise ValueError(f"box must be [u_min, u_max, v_min, v_max] in m; got shape {b.shape}")
    if not (b[0] < b[1] and b[2] < b[3]):
        raise ValueError(f"box needs u_min < u_max and v_min < v_max (m); got {b.tolist()}")
    return b


def check_floor(floor) -> float:
    f = as_finite("floor", floor)
    if f.shape != ():
        raise ValueError(f"floor must be a scalar in N; got shape {f.shape}")
    if f < 0:
        raise ValueError(
            f"floor must be >= 0 N (a negative floor admits forces outside the limit surfaces, and the "
            f"region or capacity need not be bounded); got {float(f)}"
        )
    return float(f)


def _check_direction(name, d, n):
    d = as_finite(name, d)
    if d.shape[-1:] != (n,):
        raise ValueError(f"{name} must have shape (..., {n}); got shape {d.shape}")
    nrm = np.linalg.norm(d, axis=-1)
    if np.any(nrm < 1e-12):
        raise ValueError(f"{name} must have nonzero length (it is normalized); got a zero vector")
    return d


def _check_unbatched(scene: Scene, what: str):
    if sc.batch_shape(scene) != ():
        raise ValueError(f"{what} takes one unbatched scene; got batch shape {sc.batch_shape(scene)}")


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

    _, vjp = jax.vjp(lag, scenes, beta, floor)
    sc_bar, beta_bar, floor_bar = vjp(value_bar)
    zeros = jax.tree_util.tree_map(jnp.zeros_like, basis)
    # NOTE: direction, box and cap are not differentiated (their cotangents are zero): the value's
    # dependence on them is piecewise and the library's uses hold them fixed.
    fixed = tuple(jnp.zeros_like(x) for x in (u, E, e, y0))
    return (sc_bar, zeros, beta_bar, *fixed, floor_bar)


_solve_loads.defvjp(_solve_loads_fwd, _solve_loads_bwd)


@pytree_dataclass
class LoadSolution:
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
    force_scale = jax.lax.stop_gradient(1.0 + flat.mass * GRAVITY + pmax)
    converged = (
        jnp.isfinite(value)
        & jnp.isfinite(upper)
        & (width_t <= exact_tol(dtype, force_scale))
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


def _dtype(dtype, scene):
    dtype = resolve_dtype(dtype, scene.gravity)
    check_settings(BarrierSettings.exact(), dtype)
    return dtype


# ----------------------------------------------------------------------------
# Support function and regions.


def shift_com(scene: Scene, com) -> Scene:
    """The same contacts seen from a COM moved by ``com`` (``(..., 3)``, body frame, m): positions minus ``com``."""
    com = jnp.asarray(com)
    return scene.replace(contacts=tuple(c.replace(position=c.position - com) for c in scene.contacts))


def default_box(scene: Scene, plane=DEFAULT_PLANE, margin_m: float = 0.15) -> np.ndarray:
    """The contacts' extent in the plane's coordinates widened by ``margin_m`` (m) on every side."""
    P = check_plane(plane)
    pos = np.stack([np.asarray(c.position, float) for c in scene.contacts])
    uv = pos @ P.T
    lo, hi = uv.min(0) - margin_m, uv.max(0) + margin_m
    return np.array([lo[0], hi[0], lo[1], hi[1]])


def _com_beta(scene, plane):
    """``(..., 2, r)``: the wrench the contacts must add per metre of COM shift along each plane axis."""
    F = -jnp.asarray(scene.mass)[..., None] * GRAVITY * jnp.asarray(scene.gravity)
    cols = [jnp.concatenate([jnp.zeros_like(F), jnp.cross(plane[j], F)], -1) for j in range(2)]
    return jnp.stack(cols, -2)[..., np.asarray(scene.wrench_rows)]


# The box as rows E y + e >= 0: u >= u_min, u <= u_max, v >= v_min, v <= v_max.
_BOX_E = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def _box_e(box):
    return np.array([-box[0], box[1], -box[2], box[3]])


@pytree_dataclass
class SupportSolution:
    """The region's support function in ``K`` directions (plane coordinates).

    Attributes:
        value: ``(K,)`` ``h(u) = max u . y`` over the region within the box, m
            (``nan`` where not converged); differentiable (envelope theorem).
        upper: ``(K,)`` certified upper bound on ``h``, m (a dual point).
        point: ``(K, 2)`` the maximizing COM offset in plane coordinates, m:
            its forces hold every margin row at ``>= floor`` (a primal point).
        clipped: ``(K,)`` the box, not the contacts, bounds the region there.
        converged: ``(K,)``.
    """

    value: jax.Array
    upper: jax.Array
    point: jax.Array
    clipped: jax.Array
    converged: jax.Array


def support_unchecked(scene, directions, plane, box, floor, dtype):
    """:func:`support` without input checks (jittable), for a batch of scenes too.

    ``scene`` of batch shape ``S``; ``directions (S..., K, 2)``; ``plane (2, 3)``; ``box (S..., 4)``;
    ``floor`` broadcasts to ``S``. Every field of the result has shape ``S + (K,)``.
    """
    u = directions / jnp.linalg.norm(directions, axis=-1, keepdims=True)

    def with_k(x, core):
        x = jnp.asarray(x, dtype)
        return jnp.expand_dims(x, x.ndim - core) if x.ndim > core else x

    scene = sc.map_leaves(scene, with_k)
    beta = _com_beta(scene, jnp.asarray(plane, dtype))
    box = jnp.asarray(box, dtype)
    e = jnp.stack([-box[..., 0], box[..., 1], -box[..., 2], box[..., 3]], -1)[..., None, :]
    y0 = jnp.stack([0.5 * (box[..., 0] + box[..., 1]), 0.5 * (box[..., 2] + box[..., 3])], -1)[..., None, :]
    floor = jnp.broadcast_to(jnp.asarray(floor, dtype)[..., None], u.shape[:-1])
    sol = solve_loads_unchecked(scene, beta, u, _BOX_E, e, y0, floor, dtype)
    m = scene.n_rows
    clipped = jnp.max(sol.multipliers[..., m:], axis=-1) > _ACTIVE
    return SupportSolution(sol.value, sol.upper, sol.y, clipped, sol.converged)


_support_jit = jax.jit(support_unchecked, static_argnames=("dtype",))


def support(
    scene: Scene,
    directions: npt.ArrayLike,
    *,
    plane: npt.ArrayLike = DEFAULT_PLANE,
    box: npt.ArrayLike | None = None,
    floor: float = 0.0,
    dtype: DTypeLike | None = None,
) -> SupportSolution:
    """Support function of the robust support region ``{c : margin(c) >= floor} within box``.

    Args:
        scene: one unbatched :class:`gecko_jax.Scene` (positions relative to the nominal COM).
        directions: ``(K, 2)`` directions in plane coordinates (normalized here).
        plane: two orthonormal body-frame axes ``(e1, e2)``; COM ``= y_1 e1 + y_2 e2``.
        box: ``[u_min, u_max, v_min, v_max]`` (m); default :func:`default_box`.
        floor: N, >= 0.

    Returns:
        :class:`SupportSolution`. ``jax.grad`` of ``value`` flows to every
        array of the scene (positions, rotations, rows, mass, gravity) and ``floor``.
    """
    check_scene(scene)
    _check_unbatched(scene, "support")
    dtype = _dtype(dtype, scene)
    if is_concrete(directions, plane, box, floor):
        _check_direction("directions", directions, 2)
        plane = check_plane(plane)
        box = default_box(scene, plane) if box is None else check_box(box)
        check_floor(floor)
    return _support_jit(scene, jnp.asarray(directions, dtype), plane, box, floor, dtype=dtype)


def polygon_area(directions, h):
    """Area (m^2) of ``{y : u_k . y <= h_k}`` from support values ``h (K,)`` in directions ``(K, 2)``.

    The directions must be sorted counter-clockwise with gaps below 180 deg
    and every line supporting (true of a support function): vertex k is then
    where lines k and k+1 meet. Differentiable in ``h`` (``dA/dh_k`` is edge
    k's length).
    """
    u = directions / jnp.linalg.norm(directions, axis=-1, keepdims=True)
    u1, h1 = jnp.roll(u, -1, 0), jnp.roll(h, -1)
    det = u[:, 0] * u1[:, 1] - u[:, 1] * u1[:, 0]
    vx = (h * u1[:, 1] - h1 * u[:, 1]) / det
    vy = (u[:, 0] * h1 - u1[:, 0] * h) / det
    return 0.5 * jnp.abs(jnp.sum(vx * jnp.roll(vy, -1) - jnp.roll(vx, -1) * vy))


def region_area(scene: Scene, directions, *, plane=DEFAULT_PLANE, box=None, floor: float = 0.0, dtype=None):
    """Area (m^2) of the outer polygon of the region's support values in ``directions`` (sorted ccw): a
    differentiable measure of the region (it converges to the region's area as the directions refine)."""
    return polygon_area(
        jnp.asarray(directions), support(scene, directions, plane=plane, box=box, floor=floor, dtype=dtype).value
    )


def _hull(points):
    """Convex hull, counter-clockwise (Andrew's monotone chain), collinear points dropped."""
    pts = sorted(set(map(tuple, np.round(np.asarray(points, float), 15))))
    if len(pts) < 3:
        return np.asarray(pts, float).reshape(-1, 2)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-18:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-18:
            upper.pop()
        upper.append(p)
    return np.asarray(lower[:-1] + upper[:-1], float)


def _area(poly):
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))


def _clip(poly, u, h):
    """Convex polygon ``poly`` (ccw) cut by ``u . y <= h`` (Sutherland-Hodgman, one half-plane)."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        fa, fb = u @ a - h, u @ b - h
        if fa <= 0:
            out.append(a)
        if (fa < 0 < fb) or (fb < 0 < fa):
            out.append(a + (b - a) * (fa / (fa - fb)))
    return np.asarray(out, float).reshape(-1, 2)


def _outer(box, dirs, upper, interior=None):
    """The box cut by ``u_k . y <= upper_k``: Qhull's half-space intersection about a strictly interior
    point (the inner polygon's centroid), else one half-plane at a time."""
    if interior is not None:
        from scipy.spatial import HalfspaceIntersection

        hs = np.concatenate(
            [np.concatenate([dirs, -upper[:, None]], 1), np.concatenate([_BOX_E, -_box_e(box)[:, None]], 1)]
        )
        hs[-4:, :2] *= -1.0
        if np.all(hs[:, :2] @ interior + hs[:, 2] < -1e-12):
            try:
                return _hull(HalfspaceIntersection(hs, interior).intersections)
            except Exception:  # noqa: BLE001 -- a Qhull precision error: fall back to exact clipping
                pass
    poly = np.array([[box[0], box[2]], [box[1], box[2]], [box[1], box[3]], [box[0], box[3]]])
    for u, h in zip(dirs, upper, strict=True):
        poly = _clip(poly, u, h)
        if len(poly) == 0:
            break
    return poly


@dataclasses.dataclass(frozen=True)
class Region:
    """A robust support region: certified inner and outer polygons (numpy, plane coordinates, m).

    Attributes:
        inner: ``(n, 2)`` counter-clockwise: the hull of COM positions whose
            forces hold every margin row at ``>= floor`` (each a primal point).
        outer: ``(n, 2)`` counter-clockwise: the box cut by the certified
            supporting lines ``u . y <= upper(u)``; it contains the region.
        area_inner, area_outer: m^2.
        directions: ``(K, 2)`` every direction solved (unit).
        support_lower, support_upper: ``(K,)`` m; the bracket on ``h(u)``.
        points: ``(K, 2)`` the maximizing COM offsets.
        clipped: ``(K,)`` whether the box bounds the region in that direction
            (a wall's region is an unbounded band).
        converged: ``(K,)`` per direction (only converged ones enter the
            polygons); ``status``: ``"ok"`` (gap <= tol), ``"max_rounds"``
            (the gap is still above tol) or ``"empty"`` (no direction found a
            COM that holds the floor: the region within the box is empty, or
            every solve failed; the polygons are then empty).
        plane, box, floor, tol, rounds: as asked and used.
    """

    inner: np.ndarray
    outer: np.ndarray
    area_inner: float
    area_outer: float
    directions: np.ndarray
    support_lower: np.ndarray
    support_upper: np.ndarray
    points: np.ndarray
    clipped: np.ndarray
    converged: np.ndarray
    status: str
    plane: np.ndarray
    box: np.ndarray
    floor: float
    tol: float
    rounds: int

    @property
    def gap(self) -> float:
        """``area_outer - area_inner``, m^2: the region's area lies in between."""
        return self.area_outer - self.area_inner

    @property
    def any_clipped(self) -> bool:
        return bool(np.any(self.clipped))

    def com(self, uv) -> np.ndarray:
        """Body-frame COM offsets (m) of plane coordinates ``uv (..., 2)``."""
        return np.asarray(uv, float) @ self.plane


def region(
    scene: Scene,
    *,
    plane: npt.ArrayLike = DEFAULT_PLANE,
    box: npt.ArrayLike | None = None,
    floor: float = 0.0,
    tol: float = 0.01,
    per_round: int = 16,
    max_rounds: int = 12,
    dtype: DTypeLike | None = None,
) -> Region | list[Region]:
    """The robust support region ``{c in plane : margin(c) >= floor}`` within ``box``, as certified polygons.

    Incremental projection by ray shooting on the support function: ``per_round``
    directions are solved together (one batched exact LP solve, one
    compilation per scene structure), then new directions are added at the
    inner polygon's edges where the outer polygon lies farthest outside, until
    ``area_outer - area_inner <= tol * area_outer`` or ``max_rounds``.

    A batched ``scene`` (batch shape ``S``) gives a list of ``prod(S)`` regions in its flattened
    order, all refined together: every round is one solve over every scene's new directions.
    ``box`` is then ``(4,)`` or ``(prod(S), 4)``; default each scene's :func:`default_box`.

    Returns:
        :class:`Region` (one scene) or a list of them (a batch).

    Raises:
        ValueError: on a bad scene, plane (not two orthonormal vectors), box
            (min >= max), floor (< 0 or not finite) or tol, before any solve.
    """
    check_scene(scene)
    P = check_plane(plane)
    floor = check_floor(floor)
    if not (0 < tol < 1):
        raise ValueError(f"tol must lie in (0, 1) (a fraction of the outer area); got {tol}")
    if int(per_round) < 4 or int(max_rounds) < 1:
        raise ValueError(f"need per_round >= 4 and max_rounds >= 1; got {per_round}, {max_rounds}")
    dtype = _dtype(dtype, scene)
    shape = sc.batch_shape(scene)
    n = int(np.prod(shape, dtype=int))
    flat = jax.tree_util.tree_map(np.asarray, sc.broadcast_flat(scene, shape) if shape else scene)
    if box is None:
        ones = [jax.tree_util.tree_map(np.asarray, sc.take(flat, i)) for i in range(n)] if shape else [flat]
        boxes = np.stack([default_box(o, P) for o in ones])
    else:
        b = np.asarray(box, float)
        boxes = np.stack([check_box(bb) for bb in np.broadcast_to(b, (n, 4)).reshape(n, 4)])
    ang = 2 * np.pi * np.arange(per_round) / per_round
    first = np.stack([np.cos(ang), np.sin(ang)], 1)
    state = [_RegionState(boxes[i]) for i in range(n)]
    new = [first] * n
    for rnd in range(1, max_rounds + 1):
        live = [i for i in range(n) if state[i].status is None]
        if not live:
            break
        batch = np.stack([_pad(new[i] if state[i].status is None else first[:1], per_round) for i in range(n)])
        arg = (flat, jnp.asarray(batch if shape else batch[0], dtype), P, boxes if shape else boxes[0], floor)
        sol = jax.tree_util.tree_map(np.asarray, _support_jit(*arg, dtype=dtype))
        if not shape:
            sol = jax.tree_util.tree_map(lambda x: x[None], sol)
        for i in live:
            new[i] = state[i].update(
                batch[i][: len(new[i])], jax.tree_util.tree_map(lambda x, i=i: x[i], sol), tol, per_round, rnd
            )
    out = [st.result(P, floor, tol) for st in state]
    return out if shape else out[0]


def _pad(d, k):
    return np.concatenate([d, np.repeat(d[-1:], k - len(d), 0)]) if len(d) < k else d


class _RegionState:
    """One region's directions and polygons through the rounds (host side)."""

    def __init__(self, box):
        self.box = box
        self.dirs, self.lo, self.up = np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        self.pts, self.clip, self.ok = np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0, bool)
        self.inner = self.outer = np.zeros((0, 2))
        self.a_in = self.a_out = 0.0
        self.status, self.rounds = None, 0

    def update(self, dirs, s, tol, per_round, rnd):
        k = len(dirs)
        self.rounds = rnd
        self.dirs = np.concatenate([self.dirs, dirs])
        self.lo = np.concatenate([self.lo, s.value[:k]])
        self.up = np.concatenate([self.up, s.upper[:k]])
        self.pts = np.concatenate([self.pts, s.point[:k]])
        self.clip = np.concatenate([self.clip, s.clipped[:k]])
        self.ok = np.concatenate([self.ok, s.converged[:k]])
        if not self.ok.any():
            self.status = "empty"
            return dirs[:0]
        # Only certified directions enter the polygons; a flagged one (a degenerate optimum the
        # interior point could not certify) is retried 1e-3 rad off, where any direction serves.
        ok = self.ok
        self.inner = _hull(self.pts[ok])
        centre = self.inner.mean(0) if len(self.inner) >= 3 else None
        self.outer = _outer(self.box, self.dirs[ok], self.up[ok], centre)
        self.a_in, self.a_out = _area(self.inner), _area(self.outer)
        if self.a_out - self.a_in <= tol * self.a_out:
            self.status = "ok"
            return dirs[:0]
        failed = dirs[~s.converged[:k]]
        ang = np.arctan2(failed[:, 1], failed[:, 0]) + 1e-3
        retry = np.stack([np.cos(ang), np.sin(ang)], 1)
        new = np.concatenate([retry, _refine(self.inner, self.outer, self.dirs, per_round)])[:per_round]
        if len(new) == 0:
            self.status = "max_rounds"
        return new

    def result(self, P, floor, tol) -> Region:
        order = np.argsort(np.arctan2(self.dirs[:, 1], self.dirs[:, 0]))
        return Region(
            inner=self.inner,
            outer=self.outer,
            area_inner=self.a_in,
            area_outer=self.a_out,
            directions=self.dirs[order],
            support_lower=self.lo[order],
            support_upper=self.up[order],
            points=self.pts[order],
            clipped=self.clip[order],
            converged=self.ok[order],
            status=self.status or "max_rounds",
            plane=P,
            box=np.asarray(self.box, float),
            floor=floor,
            tol=float(tol),
            rounds=self.rounds,
        )


def _refine(inner, outer, dirs, k):
    """Up to ``k`` new directions: the outward normals of the inner edges with the most outer area beyond them."""
    if len(inner) < 3:
        ang = np.linspace(0, 2 * np.pi, 2 * len(dirs) + 1)[1::2][:k]
        return np.stack([np.cos(ang), np.sin(ang)], 1)
    a, b = inner, np.roll(inner, -1, 0)
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    n = np.stack([edge[:, 1], -edge[:, 0]], 1) / np.maximum(length, 1e-300)[:, None]
    depth = np.max(outer @ n.T, axis=0) - np.sum(n * a, axis=1)
    score = 0.5 * length * depth
    known = np.arctan2(dirs[:, 1], dirs[:, 0])
    picks = []
    for i in np.argsort(-score):
        if score[i] <= 1e-14 or len(picks) == k:
            break
        ang = np.arctan2(n[i, 1], n[i, 0])
        if np.min(np.abs(np.angle(np.exp(1j * (known - ang))))) < 1e-9:
            continue
        picks.append(n[i])
    return np.asarray(picks, float).reshape(-1, 2)


# ----------------------------------------------------------------------------
# Capacities.


@pytree_dataclass
class CapacitySolution:
    """The largest load at which every margin row still holds ``>= floor``; batch shape ``(...)`` in front.

    Attributes:
        value: N (force), kg (payload) or m/s^2 (acceleration); ``inf`` where
            unbounded up to the cap, ``nan`` where not converged (or no load
            at all holds the floor). Differentiable (envelope theorem).
        lower, upper: certified bracket on the value.
        forces, forces_body: ``(..., n_contacts, 3)`` at the optimum, N.
        limiting_contact, limiting_row: ``(...)`` the contact (index) and its
            row (index within the contact) with the largest multiplier: what
            limits first.
        unbounded: ``(...)`` the cap binds instead of a contact row.
        converged: ``(...)``.
    """

    value: jax.Array
    lower: jax.Array
    upper: jax.Array
    forces: jax.Array
    forces_body: jax.Array
    limiting_contact: jax.Array
    limiting_row: jax.Array
    unbounded: jax.Array
    converged: jax.Array


def capacity_load(scene: Scene, kind: str, direction=None, point=None):
    """``beta (..., 1, r)`` of a capacity (see the module docstring); ``direction`` normalized here."""
    g = jnp.asarray(scene.gravity)
    rows = np.asarray(scene.wrench_rows)
    if kind == "payload":
        r = jnp.asarray(point, g.dtype)
        shape = jnp.broadcast_shapes(r.shape, g.shape)
        f, r = jnp.broadcast_to(-GRAVITY * g, shape), jnp.broadcast_to(r, shape)
        b = jnp.concatenate([f, jnp.cross(r, f)], -1)
    else:
        d = jnp.asarray(direction)
        d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        if kind == "force":
            r = jnp.asarray(point, d.dtype)
            r = jnp.broadcast_to(r, jnp.broadcast_shapes(r.shape, d.shape))
            d = jnp.broadcast_to(d, r.shape)
            b = jnp.concatenate([d, jnp.cross(r, d)], -1)
        else:
            m = jnp.asarray(scene.mass)[..., None]
            b = jnp.concatenate([m * d, jnp.zeros_like(m * d)], -1)
    return b[..., rows][..., None, :]


def _capacity(scene, beta, floor, cap, dtype):
    """``beta (..., 1, r)`` and ``floor (...)`` already broadcast to the batch by :func:`capacity`."""
    one = jnp.ones(floor.shape + (1,), dtype)
    sol = solve_loads_unchecked(scene, beta, one, -one[..., None], cap * one, 0.0 * one, floor, dtype)
    m = scene.n_rows
    lam = sol.multipliers
    unbounded = sol.converged & (lam[..., m] > _ACTIVE)
    flat_row = jnp.argmax(lam[..., :m], axis=-1)
    offsets = np.cumsum([0] + [c.n_rows for c in scene.contacts])
    contact = jnp.searchsorted(jnp.asarray(offsets[1:]), flat_row, side="right")
    row = flat_row - jnp.asarray(offsets)[contact]
    value = jnp.where(unbounded, jnp.inf, sol.value)
    return CapacitySolution(
        value=value,
        lower=sol.lower,
        upper=jnp.where(unbounded, jnp.inf, sol.upper),
        forces=sol.forces,
        forces_body=sol.forces_body,
        limiting_contact=jnp.where(unbounded, -1, contact),
        limiting_row=jnp.where(unbounded, -1, row),
        unbounded=unbounded,
        converged=sol.converged,
    )


# One compilation per scene structure serves every kind: the kind only changes beta.
_capacity_jit = jax.jit(_capacity, static_argnames=("dtype",))


def default_cap(scene: Scene, kind: str) -> float:
    """1e3 times the (largest) weight in N, mass in kg, or GRAVITY in m/s^2: beyond it a capacity is unbounded."""
    if kind == "acceleration":
        return 1e3 * GRAVITY
    mass = float(np.max(np.asarray(scene.mass)))
    return 1e3 * (mass * GRAVITY if kind == "force" else mass)


def capacity(
    scene: Scene,
    kind: str,
    *,
    direction: npt.ArrayLike | None = None,
    point: npt.ArrayLike | None = None,
    floor: float = 0.0,
    cap: float | None = None,
    dtype: DTypeLike | None = None,
) -> CapacitySolution:
    """The largest tool force, payload or acceleration that keeps every margin row ``>= floor``.

    Args:
        scene: :class:`gecko_jax.Scene`, batched or not (every array broadcasts).
        kind: ``"force"`` (N: the force the robot applies at ``point`` along
            ``direction``, e.g. ``-N`` to push a drill into the wall; a tether
            pulling the robot along ``v`` is ``direction = -v``), ``"payload"``
            (kg hung at ``point``) or ``"acceleration"`` (m/s^2 of the COM along
            ``direction``, no rotation).
        direction: ``(..., 3)`` body frame, nonzero (normalized); force and acceleration.
        point: ``(..., 3)`` body frame, m, relative to the COM; force and payload.
        floor: N, >= 0.
        cap: the largest value looked for (the kind's unit): a capacity that
            reaches it is reported unbounded (``inf``). Default 1e3 times the
            weight (N), the mass (kg) or GRAVITY (m/s^2).

    A negative value is a load the robot needs the other way (e.g. a lift) to
    hold the floor. ``jax.grad`` of ``value`` flows to the scene, ``direction``,
    ``point`` and ``floor``.
    """
    if kind not in CAPACITY_KINDS:
        raise ValueError(f"kind must be one of {sorted(CAPACITY_KINDS)}; got {kind!r}")
    check_scene(scene)
    dtype = _dtype(dtype, scene)
    need_dir, need_point = kind in ("force", "acceleration"), kind in ("force", "payload")
    for name, v, need in (("direction", direction, need_dir), ("point", point, need_point)):
        if need and v is None:
            raise ValueError(f"capacity kind {kind!r} needs {name} (3 body-frame components)")
        if not need and v is not None:
            raise ValueError(f"capacity kind {kind!r} takes no {name}")
    if is_concrete(direction, point, floor):
        if need_dir:
            _check_direction("direction", direction, 3)
        if need_point:
            pt = as_finite("point", point)
            if pt.shape[-1:] != (3,):
                raise ValueError(f"point must have shape (..., 3) (body frame, m); got shape {pt.shape}")
        check_floor(floor)
    if cap is None:
        if kind != "acceleration" and not is_concrete(scene.mass):
            raise ValueError("capacity needs an explicit cap when the scene's mass is traced")
        cap = default_cap(scene, kind)
    if not (np.isfinite(cap) and cap > 0):
        raise ValueError(f"cap must be finite and > 0 (the kind's unit); got {cap}")
    direction = None if direction is None else jnp.asarray(direction, dtype)
    point = None if point is None else jnp.asarray(point, dtype)
    beta = capacity_load(jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene), kind, direction, point)
    batch = jnp.broadcast_shapes(sc.batch_shape(scene), beta.shape[:-2], jnp.shape(floor))
    beta = jnp.broadcast_to(beta, batch + beta.shape[-2:])
    floors = jnp.broadcast_to(jnp.asarray(floor, dtype), batch)
    return _capacity_jit(scene, beta, floors, float(cap), dtype=dtype)
