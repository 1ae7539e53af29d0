"""The fastest safe motion along a path: the path's wrenches, its (sddot, sdot^2) polygons, TOPP-RA."""

from __future__ import annotations

import dataclasses
import typing

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
from jax.typing import DTypeLike

from ...model import scene as sc
from ...model.validation import as_finite, check_scene, is_concrete
from ...numerics.pytree import pytree_dataclass
from ..loads import load_dtype
from ..regions import Region, project
from ._wrench import check_inertia


@pytree_dataclass
class PathWrenches:
    """A body path on ``N`` grid points, each with the body-frame scene of its stance.

    ``scenes``: ``N`` unbatched scenes, one per grid point (their ``inertial`` the part of the wrench
    that does not depend on the motion: 0 for a path of a free body). ``w_u``, ``w_x``: ``(N, 6)``
    the wrench (N, N m, body frame, about the COM) the contacts supply per unit ``sddot`` and per
    unit ``sdot^2``: ``(m R^T p', I w_s)`` and ``(m R^T p'', I w_s' + w_s x I w_s)``, ``p`` the
    COM's world position, ``R`` world-from-body and ``w_s`` the body-frame angular velocity per
    unit ``s`` (``[w_s]_x = R^T R'``). ``s``: ``(N,)`` increasing.
    """

    scenes: tuple
    w_u: jax.Array
    w_x: jax.Array
    s: jax.Array

    def replace(self, **changes) -> PathWrenches:
        return dataclasses.replace(self, **changes)


def _vee(S):
    return jnp.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], -1)


def body_path(
    pose: typing.Callable,
    stances: typing.Sequence,
    s: npt.ArrayLike,
    mass: float,
    inertia: npt.ArrayLike,
) -> PathWrenches:
    """A :class:`PathWrenches` from a world-frame pose and a stance schedule.

    Args:
        pose: ``pose(s) -> (p (3,), R (3, 3))``, the COM's world position (m) and the body's
            world-from-body rotation; written in ``jax.numpy`` (its ``s``-derivatives are taken by
            ``jax.jacfwd``).
        stances: ``[(s_end, world_scene), ...]`` in order: grid points with ``s <= s_end`` stand on
            that segment's contacts, given in the world frame (positions, frames; gravity
            ``(0, 0, -1)``); the last segment must reach ``s[-1]``.
        s: ``(N,)`` grid, strictly increasing.
        mass: kg.
        inertia: ``(3, 3)`` kg m^2, body frame, about the COM.
    """
    s = as_finite("s", s)
    if s.ndim != 1 or len(s) < 2 or np.any(np.diff(s) <= 0):
        raise ValueError(f"s must be N >= 2 strictly increasing grid points; got shape {s.shape}")
    if not stances or stances[-1][0] < s[-1] - 1e-12:
        raise ValueError("stances must be [(s_end, world_scene), ...] with the last s_end >= s[-1]")
    ends = [float(e) for e, _ in stances]
    if np.any(np.diff(ends) <= 0):
        raise ValueError(f"the stances' s_end must increase; got {ends}")
    J = check_inertia(inertia)

    def p_of(t):
        return pose(t)[0]

    def R_of(t):
        return pose(t)[1]

    def w_of(t):
        R = R_of(t)
        return _vee(R.T @ jax.jacfwd(R_of)(t))

    st = jnp.asarray(s)
    P = jax.vmap(p_of)(st)
    Rs = jax.vmap(R_of)(st)
    if not (np.all(np.isfinite(np.asarray(P))) and np.all(np.isfinite(np.asarray(Rs)))):
        raise ValueError("the path's pose is not finite at some grid point")
    dP = jax.vmap(jax.jacfwd(p_of))(st)
    ddP = jax.vmap(jax.jacfwd(jax.jacfwd(p_of)))(st)
    W = jax.vmap(w_of)(st)
    dW = jax.vmap(jax.jacfwd(w_of))(st)
    _check_smooth(np.asarray(P), np.asarray(Rs), np.asarray(dP), np.asarray(W), s)
    scenes = []
    for i, si in enumerate(s):
        world = next(sc_ for e, sc_ in stances if si <= e + 1e-12)
        R, p = np.asarray(Rs[i]), np.asarray(P[i])
        shifted = world.replace(
            contacts=tuple(c.replace(position=np.asarray(c.position, float) - p) for c in world.contacts)
        )
        scenes.append(jax.tree_util.tree_map(np.asarray, sc.rotate_scene(shifted, R.T)))
    out = path_wrenches(tuple(scenes), s, mass, J, dP, ddP, W, dW, Rs)
    check_path(out)
    return out


def _check_smooth(P, Rs, dP, W, s):
    """A ValueError at a grid step where the pose moves much more than its derivatives say (a jump)."""
    ds = np.diff(s)
    step = np.linalg.norm(np.diff(P, axis=0), axis=1)
    speed = np.maximum(np.linalg.norm(dP[:-1], axis=1), np.linalg.norm(dP[1:], axis=1))
    rel = np.einsum("nji,njk->nik", Rs[:-1], Rs[1:])
    turn = np.arccos(np.clip(0.5 * (np.trace(rel, axis1=1, axis2=2) - 1.0), -1.0, 1.0))
    rate = np.maximum(np.linalg.norm(W[:-1], axis=1), np.linalg.norm(W[1:], axis=1))
    bad = (step > 3.0 * speed * ds + 1e-9) | (turn > 3.0 * rate * ds + 1e-9)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"the path jumps between grid points {i} and {i + 1} (s = {s[i]:.4g} to {s[i + 1]:.4g}): it moves "
            f"{step[i]:.3g} m and turns {np.rad2deg(turn[i]):.3g} deg where its derivatives allow about "
            f"{speed[i] * ds[i]:.3g} m and {np.rad2deg(rate[i] * ds[i]):.3g} deg; a change of stance is a new segment"
        )


def path_wrenches(
    scenes: typing.Sequence,
    s: npt.ArrayLike,
    mass: float,
    inertia: npt.ArrayLike,
    p_prime: npt.ArrayLike,
    p_second: npt.ArrayLike,
    w_s: npt.ArrayLike,
    w_s_prime: npt.ArrayLike,
    R: npt.ArrayLike,
) -> PathWrenches:
    """:class:`PathWrenches` from the path's derivatives along ``s`` (``N`` grid points).

    Args:
        scenes: ``N`` unbatched scenes, the body-frame stance at each grid point.
        s: ``(N,)`` increasing path parameter.
        mass: kg.
        inertia: ``(3, 3)`` kg m^2 (body frame, about the COM).
        p_prime: ``(N, 3)`` ``dp/ds`` of the COM's world position (m).
        p_second: ``(N, 3)`` ``d^2p/ds^2``.
        w_s: ``(N, 3)`` the body-frame angular velocity per unit ``s``.
        w_s_prime: ``(N, 3)`` its ``s``-derivative.
        R: ``(N, 3, 3)`` world-from-body rotations.
    """
    J = jnp.asarray(check_inertia(inertia) if is_concrete(inertia) else inertia)
    Rt = jnp.swapaxes(jnp.asarray(R), -1, -2)
    lin_u = mass * jnp.einsum("nij,nj->ni", Rt, jnp.asarray(p_prime))
    lin_x = mass * jnp.einsum("nij,nj->ni", Rt, jnp.asarray(p_second))
    w = jnp.asarray(w_s)
    Iw = w @ J.T
    ang_x = jnp.asarray(w_s_prime) @ J.T + jnp.cross(w, Iw)
    return PathWrenches(
        tuple(scenes), jnp.concatenate([lin_u, Iw], -1), jnp.concatenate([lin_x, ang_x], -1), jnp.asarray(s, float)
    )


def check_path(path: PathWrenches) -> None:
    """A ValueError for a path with fewer than 2 grid points, a non-increasing ``s``, NaN, or counts that differ."""
    s = as_finite("path.s", path.s)
    if s.ndim != 1 or len(s) < 2:
        raise ValueError(f"path.s must have N >= 2 grid points; got shape {s.shape}")
    if np.any(np.diff(s) <= 0):
        raise ValueError("path.s must increase strictly")
    for name in ("w_u", "w_x"):
        w = as_finite(f"path.{name}", getattr(path, name))
        if w.shape != (len(s), 6):
            raise ValueError(f"path.{name} must have shape (N, 6) = ({len(s)}, 6); got {w.shape}")
    if len(path.scenes) != len(s):
        raise ValueError(f"path.scenes must hold one scene per grid point ({len(s)}); got {len(path.scenes)}")
    for i, scene in enumerate(path.scenes):
        check_scene(scene)
        if sc.batch_shape(scene) != ():
            raise ValueError(f"path.scenes[{i}] must be unbatched; got batch shape {sc.batch_shape(scene)}")


def path_polygons(
    path: PathWrenches,
    *,
    floor: float = 0.0,
    u_max: float = 100.0,
    x_max: float = 100.0,
    tol: float = 0.005,
    max_rounds: int = 12,
    dtype: DTypeLike | None = None,
) -> list[Region]:
    """Per grid point the certified polygons of ``(u, x) = (sddot, sdot^2)`` with margin ``>= floor``,
    within the box ``|u| <= u_max``, ``0 <= x <= x_max`` (1/s^2): the grid points of one stance
    structure are refined together (one batch per structure)."""
    check_path(path)
    if not (np.isfinite(u_max) and u_max > 0 and np.isfinite(x_max) and x_max > 0):
        raise ValueError(f"u_max and x_max must be finite and > 0 (1/s^2); got {u_max}, {x_max}")
    beta = np.stack([np.asarray(path.w_u, float), np.asarray(path.w_x, float)], 1)  # (N, 2, 6)
    groups: dict = {}
    for i, scene in enumerate(path.scenes):
        groups.setdefault(scene.structure(), []).append(i)
    out: list = [None] * len(path.scenes)
    for idx in groups.values():
        batch = sc.stack_scenes([path.scenes[i] for i in idx])
        regions = project(
            batch, beta[idx], [-u_max, u_max, 0.0, x_max], floor=floor, tol=tol, max_rounds=max_rounds, dtype=dtype
        )
        for i, r in zip(idx, typing.cast(list, regions), strict=True):
            out[i] = r
    return out


def path_duration(
    path: PathWrenches,
    directions: int = 32,
    *,
    floor: float = 0.0,
    u_max: float = 100.0,
    x_max: float = 100.0,
    dtype: DTypeLike | None = None,
) -> Profile:
    """TOPP-RA on each grid point's outer polygon of ``directions`` fixed directions (the certified
    supporting lines ``u_k . y <= h_k`` and the box): a differentiable duration.

    Its ``duration`` bounds the true time-optimal duration from below (the polygons contain the true
    sets) and converges to it as ``directions`` grows; ``jax.grad`` of it flows to every array of
    ``path`` (the scenes' positions, rows, mass, the wrenches) through the support values'
    envelope gradients and the recursion's binding vertices. Every scene of the path must have one
    structure (one batched solve). NOTE: for a certified-safe profile use :func:`topp` on
    :func:`path_polygons`' inner polygons.
    """
    n = len(path.scenes)
    if len({scene.structure() for scene in path.scenes}) != 1:
        raise ValueError("path_duration needs one stance structure along the path (a switch: use path_polygons + topp)")
    if int(directions) < 8:
        raise ValueError(f"directions must be >= 8; got {directions}")
    dtype = load_dtype(dtype, path.scenes[0])
    ang = 2 * np.pi * (np.arange(int(directions)) + 0.5) / int(directions)
    D = np.stack([np.cos(ang), np.sin(ang)], 1)
    batch = jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x, dtype) for x in xs]), *path.scenes)
    rows = np.asarray(path.scenes[0].wrench_rows)
    beta = jnp.stack([jnp.asarray(path.w_u, dtype), jnp.asarray(path.w_x, dtype)], 1)[..., rows]
    box = jnp.broadcast_to(jnp.asarray([-u_max, u_max, 0.0, x_max], dtype), (n, 4))
    dirs = jnp.broadcast_to(jnp.asarray(D, dtype), (n,) + D.shape)
    return _duration_jit(batch, beta, dirs, box, floor, jnp.asarray(path.s, dtype), u_max, x_max, dtype=dtype)


def _duration(batch, beta, dirs, box, floor, s, u_max, x_max, dtype):
    from ..regions import load_support_unchecked

    n = dirs.shape[0]
    sol = load_support_unchecked(batch, beta, dirs, box, floor, dtype)
    # A direction whose optimum the interior point cannot certify (a degenerate vertex) is retried
    # 1e-3 rad off, as the region's refinement does; one that fails both is dropped (the polygon
    # stays an outer one).
    c, t = np.cos(1e-3), np.sin(1e-3)
    turned = dirs @ jnp.asarray([[c, t], [-t, c]], dtype)
    again = load_support_unchecked(batch, beta, turned, box, floor, dtype)
    use_first = sol.converged
    G_dirs = jnp.where(use_first[..., None], dirs, turned)
    value = jnp.where(use_first, sol.value, again.value)
    ok = use_first | again.converged
    G_dirs = jnp.where(ok[..., None], G_dirs, 0.0)
    value = jnp.where(ok, value, 1.0)  # 0 . y <= 1
    box_G = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    G = jnp.concatenate([G_dirs, jnp.broadcast_to(jnp.asarray(box_G, dtype), (n, 4, 2))], 1)
    edge = jnp.stack([u_max, u_max, x_max, 0.0]).astype(dtype)
    h = jnp.concatenate([value, jnp.broadcast_to(edge, (n, 4))], 1)
    return topp_unchecked(G, h, s)


_duration_jit = jax.jit(_duration, static_argnames=("dtype",))


def h_form(poly, k: int | None = None):
    """``(G (k, 2), h (k,))`` with ``poly = {y : G y <= h}`` for a convex polygon's vertices ``(n, 2)``
    (counter-clockwise); padded to ``k`` rows with ``0 . y <= 1``. An empty polygon gives ``0 <= -1``."""
    P = np.asarray(poly, float)
    if len(P) < 3:
        G, h = np.zeros((1, 2)), -np.ones(1)
    else:
        e = np.roll(P, -1, 0) - P
        n = np.stack([e[:, 1], -e[:, 0]], 1)
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
        G, h = n, np.sum(n * P, axis=1)
    if k is not None:
        if len(G) > k:
            raise ValueError(f"the polygon has {len(G)} edges, more than k = {k}")
        G = np.concatenate([G, np.zeros((k - len(G), 2))])
        h = np.concatenate([h, np.ones(k - len(h))])
    return G, h


@pytree_dataclass
class Profile:
    """A time-optimal profile along ``s`` (TOPP-RA on the polygons given).

    Attributes:
        s: ``(N,)``. x: ``(N,)`` ``sdot^2`` (1/s^2). sdot: ``(N,)`` 1/s. u: ``(N - 1,)`` ``sddot`` on
            each interval (1/s^2). duration: s (``inf`` where infeasible).
        controllable: ``(N, 2)`` each grid point's controllable interval of ``x`` (backward pass).
        feasible: a profile exists (``x`` from rest at ``s_0`` to rest at ``s_N`` within the sets).
    """

    s: jax.Array
    x: jax.Array
    sdot: jax.Array
    u: jax.Array
    duration: jax.Array
    controllable: jax.Array
    feasible: jax.Array


def _lp2(G, h, c, tol):
    """``max c . y`` over ``{y in R^2 : G y <= h}`` (k rows; tiny, by its vertices). ``-inf`` if empty."""
    k = G.shape[0]
    i, j = np.triu_indices(k, 1)
    A = jnp.stack([G[i], G[j]], 1)  # (pairs, 2, 2)
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    ok = jnp.abs(det) > 1e-12
    safe = jnp.where(ok, det, 1.0)
    bi, bj = h[i], h[j]
    y = jnp.stack([(bi * A[:, 1, 1] - A[:, 0, 1] * bj) / safe, (A[:, 0, 0] * bj - A[:, 1, 0] * bi) / safe], -1)
    feas = ok & jnp.all(y @ G.T <= h + tol, axis=-1)
    val = jnp.where(feas, y @ c, -jnp.inf)
    return jnp.max(val)


def topp_unchecked(G, h, s, x_end: float = 0.0, tol: float = 1e-8) -> Profile:
    """TOPP-RA (backward controllable sets, forward greedy pass) on polygons ``{(u, x) : G_i (u, x) <= h_i}``.

    ``G (N, k, 2)``, ``h (N, k)``, ``s (N,)``; from rest (``x_0 = 0``) to ``x_N = x_end``. Jittable and
    differentiable in ``G``, ``h`` (through the binding vertices; piecewise smooth). ``tol`` (relative
    to the polygons' size, ``1 + max |h|``): how far outside a polygon a point may lie and count (a
    certified inner polygon's primal points sit ~1e-9 inside its true edge, rest ``x = 0`` included).
    """
    G, h = jnp.asarray(G), jnp.asarray(h)
    s = jnp.asarray(s, G.dtype)
    tol_abs = tol * (1.0 + jax.lax.stop_gradient(jnp.max(jnp.abs(h))))
    dt = jnp.diff(s)
    big = jnp.asarray(1e12, G.dtype)
    zero_x = jnp.array([[0.0, -1.0]], G.dtype)  # -x <= 0

    def x_range(Gi, hi_, lo_next, hi_next, d):
        # x + 2 d u in [lo_next, hi_next], x >= 0, on polygon i: the extreme x.
        strip = jnp.array([[2.0, 1.0], [-2.0, -1.0]], G.dtype) * jnp.array([[d, 1.0], [d, 1.0]], G.dtype)
        GG = jnp.concatenate([Gi, strip, zero_x])
        hh = jnp.concatenate([hi_, jnp.stack([hi_next, -lo_next]), jnp.zeros(1, G.dtype)])
        top = _lp2(GG, hh, jnp.array([0.0, 1.0], G.dtype), tol_abs)
        bottom = -_lp2(GG, hh, jnp.array([0.0, -1.0], G.dtype), tol_abs)
        return bottom, top

    # The last grid point: x_N = x_end must lie in polygon N's x-range.
    last = jnp.concatenate([G[-1], zero_x])
    last_h = jnp.concatenate([h[-1], jnp.zeros(1, G.dtype)])
    top_n = _lp2(last, last_h, jnp.array([0.0, 1.0], G.dtype), tol_abs)
    bot_n = -_lp2(last, last_h, jnp.array([0.0, -1.0], G.dtype), tol_abs)
    ok_n = (bot_n <= x_end + tol_abs) & (x_end <= top_n + tol_abs)
    K_n = jnp.stack([jnp.asarray(x_end, G.dtype), jnp.asarray(x_end, G.dtype)])

    def back(K_next, inp):
        Gi, hi_, d = inp
        lo, hi = x_range(Gi, hi_, K_next[0], K_next[1], d)
        return jnp.stack([lo, hi]), jnp.stack([lo, hi])

    _, Ks = jax.lax.scan(back, K_n, (G[:-1], h[:-1], dt), reverse=True)
    K = jnp.concatenate([Ks, K_n[None]])
    feasible = ok_n & jnp.all(K[:, 0] <= K[:, 1] + tol_abs) & (K[0, 0] <= tol_abs)

    def fwd(x, inp):
        Gi, hi_, d, K_next = inp
        a, b = Gi[:, 0], hi_ - Gi[:, 1] * x  # a u <= b
        up = jnp.min(jnp.where(a > 1e-15, b / jnp.where(a > 1e-15, a, 1.0), big))
        up = jnp.minimum(up, (K_next[1] - x) / (2 * d))
        u = up
        x_next = jnp.maximum(x + 2 * d * u, 0.0)
        return x_next, (u, x_next)

    _, (u, xs) = jax.lax.scan(fwd, jnp.asarray(0.0, G.dtype), (G[:-1], h[:-1], dt, K[1:]))
    x = jnp.concatenate([jnp.zeros(1, G.dtype), xs])
    pos = x > 0
    sd = jnp.where(pos, jnp.sqrt(jnp.where(pos, x, 1.0)), 0.0)  # no inf * 0 in the gradient at rest
    dur = jnp.sum(2 * dt / jnp.maximum(sd[:-1] + sd[1:], 1e-300))
    dur = jnp.where(feasible, dur, jnp.inf)
    return Profile(s, x, sd, u, dur, K, feasible)


def topp(polygons: typing.Sequence, s, *, x_end: float = 0.0) -> Profile:
    """TOPP-RA on one polygon per grid point (``(n_i, 2)`` counter-clockwise vertices of ``(u, x)``, e.g.
    each :class:`~.regions.Region`'s ``inner`` or ``outer``), from rest to ``sdot^2 = x_end`` at the end."""
    s = as_finite("s", s)
    if s.ndim != 1 or len(s) < 2 or np.any(np.diff(s) <= 0):
        raise ValueError(f"s must be N >= 2 strictly increasing grid points; got {s.tolist()[:6]}")
    if len(polygons) != len(s):
        raise ValueError(f"give one polygon per grid point ({len(s)}); got {len(polygons)}")
    if not np.isfinite(x_end) or x_end < 0:
        raise ValueError(f"x_end must be sdot^2 >= 0 (1/s^2); got {x_end}")
    k = max(max(len(p) for p in polygons), 3)
    Gh = [h_form(p, k) for p in polygons]
    G = np.stack([g for g, _ in Gh])
    h = np.stack([hh for _, hh in Gh])
    return _topp_jit(G, h, s, float(x_end))


_topp_jit = jax.jit(topp_unchecked)
