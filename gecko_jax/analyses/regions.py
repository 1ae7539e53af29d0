"""Exact robust support regions: LPs in the contact forces and the COM position (:mod:`.loads`).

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
* **Payload** ``s`` (kg) hung at ``point``: a load ``s G g`` there (``G`` the scene's
  ``gravity_magnitude``), ``beta = -(G g, point x G g)``.
* **Acceleration** ``s`` (m/s^2) of the COM along unit ``direction`` (no
  rotation): the contacts supply ``mass (a - G g)``, ``beta = (mass d, 0)``.

Each LP is solved by the margin solver's interior point (``solver``'s general
mode, exact), batched, with a certified bracket (``lower``: a primal point
that holds every row; ``upper``: a dual-feasible point, weak duality) and its
gradient by the envelope theorem (the LP's Lagrangian at the primal-dual
optimum). NOTE: the paper computes none of these; they are this library's.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
from jax.typing import DTypeLike

from ..model import scene as sc
from ..model.scene import Scene
from ..model.validation import as_finite, check_scene, is_concrete
from ..numerics.pytree import pytree_dataclass
from ..solve import Certified
from . import polygons
from .loads import ACTIVE, load_dtype, solve_loads_unchecked

__all__ = [
    "SupportSolution",
    "Region",
    "DEFAULT_PLANE",
    "support",
    "polygon_area",
    "region_area",
    "region",
    "default_box",
    "support_unchecked",
    "load_support_unchecked",
    "project",
    "shift_com",
    "check_plane",
    "check_box",
    "check_floor",
    "check_direction",
]

#: The body x-y plane (at the COM's height): the default plane of a region.
DEFAULT_PLANE = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0))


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


def check_direction(name, d, n):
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
    F = -(jnp.asarray(scene.mass) * jnp.asarray(scene.gravity_magnitude))[..., None] * jnp.asarray(scene.gravity)
    F = F + jnp.asarray(scene.inertial)[..., :3]  # the inertial force acts at the COM too
    cols = [jnp.concatenate([jnp.zeros_like(F), jnp.cross(plane[j], F)], -1) for j in range(2)]
    return jnp.stack(cols, -2)[..., np.asarray(scene.wrench_rows)]


@pytree_dataclass
class SupportSolution(Certified):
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


def load_support_unchecked(scene, beta, directions, box, floor, dtype):
    """The support function of any two load scalars' feasible set within a box (no input checks; jittable).

    ``scene`` of batch shape ``S``; ``beta (S..., 2, r)`` the wrench each load scalar adds (over the
    scene's wrench rows); ``directions (S..., K, 2)``; ``box (S..., 4)`` ``[y1_min, y1_max,
    y2_min, y2_max]``; ``floor`` broadcasts to ``S``. Every field of the result has shape ``S + (K,)``.
    """
    u = directions / jnp.linalg.norm(directions, axis=-1, keepdims=True)

    def with_k(x, core):
        x = jnp.asarray(x, dtype)
        return jnp.expand_dims(x, x.ndim - core) if x.ndim > core else x

    scene = sc.map_leaves(scene, with_k)
    beta = with_k(beta, 2)
    box = jnp.asarray(box, dtype)
    e = jnp.stack([-box[..., 0], box[..., 1], -box[..., 2], box[..., 3]], -1)[..., None, :]
    y0 = jnp.stack([0.5 * (box[..., 0] + box[..., 1]), 0.5 * (box[..., 2] + box[..., 3])], -1)[..., None, :]
    floor = jnp.broadcast_to(jnp.asarray(floor, dtype)[..., None], u.shape[:-1])
    sol = solve_loads_unchecked(scene, beta, u, polygons.BOX_ROWS, e, y0, floor, dtype)
    m = scene.n_rows
    clipped = jnp.max(sol.multipliers[..., m:], axis=-1) > ACTIVE
    return SupportSolution(sol.value, sol.upper, sol.y, clipped, sol.converged)


def support_unchecked(scene, directions, plane, box, floor, dtype):
    """:func:`support` without input checks (jittable), for a batch of scenes too.

    ``scene`` of batch shape ``S``; ``directions (S..., K, 2)``; ``plane (2, 3)``; ``box (S..., 4)``;
    ``floor`` broadcasts to ``S``. Every field of the result has shape ``S + (K,)``.
    """
    beta = _com_beta(sc.map_leaves(scene, lambda x, core: jnp.asarray(x, dtype)), jnp.asarray(plane, dtype))
    return load_support_unchecked(scene, beta, directions, box, floor, dtype)


_support_jit = jax.jit(support_unchecked, static_argnames=("dtype",))
_load_support_jit = jax.jit(load_support_unchecked, static_argnames=("dtype",))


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
    dtype = load_dtype(dtype, scene)
    if is_concrete(directions, plane, box, floor):
        check_direction("directions", directions, 2)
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
        plane, box, floor, tol, rounds: as asked and used (``plane`` is ``None`` for a
            projection of other loads, :func:`project`: its coordinates are the loads').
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
    plane: np.ndarray | None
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
        if self.plane is None:
            raise ValueError("a projection of loads (project) has no COM plane")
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
    P = check_plane(plane)
    floor, dtype, shape, n, flat = _checked_flat(scene, floor, tol, per_round, max_rounds, dtype)
    if box is None:
        ones = [jax.tree_util.tree_map(np.asarray, sc.take(flat, i)) for i in range(n)] if shape else [flat]
        boxes = np.stack([default_box(o, P) for o in ones])
    else:
        boxes = _checked_boxes(box, n)
    beta = np.asarray(_com_beta(flat, jnp.asarray(P)))
    out = _project(flat, beta, boxes, floor, tol, per_round, max_rounds, dtype, P)
    return out if shape else out[0]


def project(
    scene: Scene,
    beta: npt.ArrayLike,
    box: npt.ArrayLike,
    *,
    floor: float = 0.0,
    tol: float = 0.01,
    per_round: int = 16,
    max_rounds: int = 12,
    dtype: DTypeLike | None = None,
) -> Region | list[Region]:
    """The feasible set of two load scalars ``y`` (``W C = b0 + beta^T y``, every margin row ``>= floor``)
    within ``box``, as certified inner and outer polygons: :func:`region`'s projection for any load.

    Args:
        scene: unbatched or batched ``S`` (then a list of ``prod(S)`` polygons, refined together).
        beta: ``(2, 6)`` (or ``(S..., 2, 6)``) the wrench (force, moment about the COM; body
            frame) each load scalar asks the contacts for, per unit of it.
        box: ``[y1_min, y1_max, y2_min, y2_max]`` in the loads' units (or ``(S..., 4)``).

    Returns:
        :class:`Region` (``plane`` is ``None``; the coordinates are ``y``) or a list of them.
    """
    floor, dtype, shape, n, flat = _checked_flat(scene, floor, tol, per_round, max_rounds, dtype)
    B = as_finite("beta", beta)
    if B.shape[-2:] != (2, 6):
        raise ValueError(f"beta must have shape (..., 2, 6) (two load scalars' wrenches, N and N m); got {B.shape}")
    B = np.broadcast_to(B, (n, 2, 6)).reshape(n, 2, 6)[..., np.asarray(scene.wrench_rows)]
    boxes = _checked_boxes(box, n)
    out = _project(flat, B if shape else B[0], boxes, floor, tol, per_round, max_rounds, dtype, None)
    return out if shape else out[0]


def _checked_flat(scene, floor, tol, per_round, max_rounds, dtype):
    """:func:`region`'s and :func:`project`'s checks, then the scene flat on the host:
    ``(floor, dtype, batch shape, batch size, flat scene)``."""
    check_scene(scene)
    floor = check_floor(floor)
    _check_rounds(tol, per_round, max_rounds)
    dtype = load_dtype(dtype, scene)
    shape = sc.batch_shape(scene)
    flat = jax.tree_util.tree_map(np.asarray, sc.broadcast_flat(scene, shape) if shape else scene)
    return floor, dtype, shape, int(np.prod(shape, dtype=int)), flat


def _checked_boxes(box, n: int) -> np.ndarray:
    """``(n, 4)`` one checked box per scene of the batch, ``box`` broadcast."""
    return np.stack([check_box(bb) for bb in np.broadcast_to(np.asarray(box, float), (n, 4)).reshape(n, 4)])


def _project(flat, beta, boxes, floor, tol, per_round, max_rounds, dtype, plane):
    """The rounds of :func:`region` and :func:`project`: every scene's new directions solved in one batch."""
    shape = sc.batch_shape(flat)
    n = len(boxes)
    ang = 2 * np.pi * np.arange(per_round) / per_round
    first = np.stack([np.cos(ang), np.sin(ang)], 1)
    state = [_RegionState(boxes[i]) for i in range(n)]
    new = [first] * n
    for rnd in range(1, max_rounds + 1):
        live = [i for i in range(n) if state[i].status is None]
        if not live:
            break
        batch = np.stack([_pad(new[i] if state[i].status is None else first[:1], per_round) for i in range(n)])
        arg = (flat, beta, jnp.asarray(batch if shape else batch[0], dtype), boxes if shape else boxes[0], floor)
        sol = jax.tree_util.tree_map(np.asarray, _load_support_jit(*arg, dtype=dtype))
        if not shape:
            sol = jax.tree_util.tree_map(lambda x: x[None], sol)
        for i in live:
            new[i] = state[i].update(
                batch[i][: len(new[i])], jax.tree_util.tree_map(lambda x, i=i: x[i], sol), tol, per_round, rnd
            )
    return [st.result(plane, floor, tol) for st in state]


def _check_rounds(tol, per_round, max_rounds):
    if not (0 < tol < 1):
        raise ValueError(f"tol must lie in (0, 1) (a fraction of the outer area); got {tol}")
    if int(per_round) < 4 or int(max_rounds) < 1:
        raise ValueError(f"need per_round >= 4 and max_rounds >= 1; got {per_round}, {max_rounds}")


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
        self.inner = polygons.hull(self.pts[ok])
        centre = self.inner.mean(0) if len(self.inner) >= 3 else None
        self.outer = polygons.outer(self.box, self.dirs[ok], self.up[ok], centre)
        self.a_in, self.a_out = polygons.area(self.inner), polygons.area(self.outer)
        if self.a_out - self.a_in <= tol * self.a_out:
            self.status = "ok"
            return dirs[:0]
        failed = dirs[~s.converged[:k]]
        ang = np.arctan2(failed[:, 1], failed[:, 0]) + 1e-3
        retry = np.stack([np.cos(ang), np.sin(ang)], 1)
        new = np.concatenate([retry, polygons.refine_directions(self.inner, self.outer, self.dirs, per_round)])[
            :per_round
        ]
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
