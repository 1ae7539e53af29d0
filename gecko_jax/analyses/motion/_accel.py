"""Feasible accelerations at a stance: the support function, 2-D slices and the largest ball."""

from __future__ import annotations

import dataclasses
import typing

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
from jax.typing import DTypeLike
from scipy.spatial import ConvexHull

from ...model import scene as sc
from ...model.scene import Scene
from ...model.validation import as_finite, check_scene, is_concrete
from ..capacity import CapacitySolution, load_capacity
from ..loads import load_dtype
from ..regions import Region, check_direction, check_floor, project
from ._wrench import check_inertia


def accel_load(scene: Scene, inertia, direction):
    """``(..., 6)``: the wrench per unit of ``(a, alpha) = t d`` for a unit ``direction d (..., 6)``
    (m/s^2 then rad/s^2; normalized here): ``(m d_a, I d_alpha)``."""
    d = jnp.asarray(direction)
    d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
    m = jnp.asarray(scene.mass, d.dtype)[..., None]
    J = jnp.asarray(inertia, d.dtype)
    return jnp.concatenate([m * d[..., :3], jnp.einsum("ij,...j->...i", J, d[..., 3:])], -1)


def accel_capacity(
    scene: Scene,
    inertia,
    direction: npt.ArrayLike,
    *,
    floor: float = 0.0,
    cap: float | None = None,
    dtype: DTypeLike | None = None,
) -> CapacitySolution:
    """The largest ``t`` with ``(a, alpha) = t d`` and every margin row ``>= floor``: the support function
    of the feasible accelerations in the unit direction ``d`` (``direction (..., 6)``, normalized).

    ``value`` is in the direction's own units (m/s^2 for a linear direction, rad/s^2 for an angular
    one; mixed, their Euclidean combination), certified by ``lower``/``upper``, ``inf`` up to
    ``cap`` (default 1e3 G), differentiable. ``scene.inertial`` (a turning body's ``omega x I
    omega``, say) stays as it is. A linear direction gives :func:`~.capacity.capacity`'s
    ``"acceleration"`` kind.
    """
    check_scene(scene)
    J = check_inertia(inertia)
    dtype = load_dtype(dtype, scene)
    if is_concrete(direction, floor):
        check_direction("direction", direction, 6)
        check_floor(floor)
    if cap is None:
        cap = 1e3 * float(np.max(np.asarray(scene.gravity_magnitude)))
    if not (np.isfinite(cap) and cap > 0):
        raise ValueError(f"cap must be finite and > 0 (the direction's unit); got {cap}")
    w = accel_load(
        jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene),
        jnp.asarray(J, dtype),
        jnp.asarray(direction, dtype),
    )
    beta = w[..., np.asarray(scene.wrench_rows)][..., None, :]
    batch = jnp.broadcast_shapes(sc.batch_shape(scene), beta.shape[:-2], jnp.shape(floor))
    beta = jnp.broadcast_to(beta, batch + beta.shape[-2:])
    floors = jnp.broadcast_to(jnp.asarray(floor, dtype), batch)
    return load_capacity(scene, beta, floors, float(cap), dtype=dtype)


def accel_slice(
    scene: Scene,
    inertia,
    axes: npt.ArrayLike,
    box: npt.ArrayLike,
    *,
    floor: float = 0.0,
    tol: float = 0.01,
    max_rounds: int = 12,
    dtype: DTypeLike | None = None,
) -> Region:
    """A 2-D slice ``{(y1, y2) : (a, alpha) = y1 e1 + y2 e2 keeps margin >= floor}`` as certified polygons.

    ``axes (2, 6)``: the slice's two directions in ``(a, alpha)`` (m/s^2, rad/s^2; not normalized:
    ``y`` counts multiples of them); ``box`` ``[y1_min, y1_max, y2_min, y2_max]``.
    """
    J = check_inertia(inertia)
    E = as_finite("axes", axes)
    if E.shape != (2, 6) or np.any(np.linalg.norm(E, axis=1) == 0):
        raise ValueError(f"axes must be two nonzero (a, alpha) directions, shape (2, 6); got {E.shape}")
    m = np.asarray(scene.mass, float)[..., None, None]
    beta = np.concatenate([m * E[:, :3], E[:, 3:] @ J.T], -1)
    out = project(scene, beta, box, floor=floor, tol=tol, max_rounds=max_rounds, dtype=dtype)
    return typing.cast(Region, out)


@dataclasses.dataclass(frozen=True)
class Ball:
    """The largest ball about zero inside the feasible (linear or angular) accelerations, bracketed.

    ``lower <= r* <= upper`` (m/s^2 or rad/s^2): ``lower`` is the inner polytope's (the hull of
    certified support points) least facet distance, ``upper`` the least certified support value
    ``h(u) >= r*`` over the directions solved; ``direction`` the weakest one (unit, body frame);
    ``status`` ``"ok"`` (``upper - lower <= tol * upper``), ``"max_rounds"``, or ``"empty"``
    (zero acceleration does not hold the floor: no ball).
    """

    lower: float
    upper: float
    direction: np.ndarray
    directions: int
    status: str


def _sphere(n):
    """``n`` roughly uniform unit vectors (a Fibonacci lattice)."""
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    r = np.sqrt(1 - z * z)
    phi = np.pi * (1 + 5**0.5) * k
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], 1)


def accel_ball(
    scene: Scene,
    inertia,
    *,
    angular: bool = False,
    floor: float = 0.0,
    tol: float = 0.02,
    per_round: int = 32,
    max_rounds: int = 8,
    dtype: DTypeLike | None = None,
) -> Ball:
    """The largest ball of linear (``angular=False``, m/s^2) or angular (rad/s^2) accelerations about zero
    that keeps every margin row ``>= floor``: the acceleration a disturbance may impose in any direction.

    The set is a convex polytope ``P`` (containing 0 when the stance holds the floor at rest); its
    support values in many directions give an inner polytope (their points' hull) and the bound
    ``r* <= h(u)``; new directions are the inner hull's facet normals nearest zero, until the bracket
    closes to ``tol`` (relative).
    """
    check_scene(scene)
    if sc.batch_shape(scene) != ():
        raise ValueError(f"accel_ball takes one unbatched scene; got batch shape {sc.batch_shape(scene)}")
    J = check_inertia(inertia)
    floor = check_floor(floor)
    if not (0 < tol < 1) or int(per_round) < 8 or int(max_rounds) < 1:
        raise ValueError(f"need 0 < tol < 1, per_round >= 8, max_rounds >= 1; got {tol}, {per_round}, {max_rounds}")
    dirs = _sphere(per_round)
    pts, ups, used = [], [], []
    status = "max_rounds"
    lower = upper = 0.0
    weakest = dirs[0]
    for _ in range(max_rounds):
        d6 = (
            np.concatenate([np.zeros_like(dirs), dirs], 1)
            if angular
            else np.concatenate([dirs, np.zeros_like(dirs)], 1)
        )
        sol = accel_capacity(scene, J, d6, floor=floor, dtype=dtype)
        ok = np.asarray(sol.converged) & np.isfinite(np.asarray(sol.lower))
        lo = np.asarray(sol.lower)
        up = np.where(np.asarray(sol.unbounded), np.inf, np.asarray(sol.upper))
        if np.any(ok & (up < 0)):
            return Ball(0.0, 0.0, dirs[np.argmin(up)], len(used) + len(dirs), "empty")
        pts.append(dirs[ok] * lo[ok, None])
        ups.append(up[ok])
        used.append(dirs[ok])
        U, H, D = np.concatenate(ups), np.concatenate(pts), np.concatenate(used)
        upper = float(np.min(U))
        weakest = D[np.argmin(U)]
        hull = ConvexHull(H)
        normals, offsets = hull.equations[:, :3], -hull.equations[:, 3]  # n . x <= offset, |n| = 1
        if np.any(offsets <= 0):
            lower = 0.0
        else:
            lower = float(np.min(offsets))
        if upper - lower <= tol * upper:
            status = "ok"
            break
        order = np.argsort(offsets)
        new = normals[order[:per_round]]
        known = D / np.linalg.norm(D, axis=1, keepdims=True)
        new = np.array([n for n in new if np.min(np.linalg.norm(known - n, axis=1)) > 1e-9])
        if len(new) == 0:
            break
        dirs = new
    return Ball(lower, upper, weakest, int(sum(len(u) for u in used)), status)
