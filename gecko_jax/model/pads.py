"""Pads: area contacts of many tiles that carry a wrench (force and moment), with a load model.

A :class:`Pad` is a planar patch of tiles (positions on the pad's plane, body frame, m), each
tile with its own limit rows ``A f >= p`` in its own frame (any contact model of
:mod:`gecko_jax.model.contact`). How the pad's wrench is shared among its tiles is its
``load_model`` (docs/pads.md):

* ``"free"``: any distribution (the exact Minkowski sum of the tiles' limits, the contact wrench
  cone for friction). The tiles' forces are the unknowns: the pad becomes one point contact
  per tile (:meth:`Pad.contacts`), 3 unknowns and ``k`` rows each, which the block form
  solves in time linear in the tiles. The projected H-form (the wrench cone's faces) would be
  one 6-unknown contact, but its face count grows combinatorially with the tiles and it needs
  a polytope projection per pose; Caron et al.'s closed form covers four Coulomb corners only.
* ``"elastic"``: tiles on an elastic foundation under a rigid backing. The backing moves by
  ``(delta, theta)`` (body frame); tile ``t`` at ``r_t`` from the pad's point carries
  ``f_t = K_t (delta + theta x r_t)``, ``K_t = R_t diag(k_s, k_s, k_n) R_t^T`` (shear along
  its L and T, normal along its N). The pad's wrench about its point is ``G (delta, theta)``
  with ``G = sum_t J_t^T K_t J_t``, ``J_t = [I, -[r_t]x]``, so each tile's force is a fixed
  linear map of the wrench, ``K_t J_t G^-1``: one contact with 6 unknowns (the wrench), its
  rows the tiles' rows composed with that map. Only the stiffnesses' ratios matter.
* ``"shared"``: an ideal load-sharing (tendon) mechanism: every tile carries the same force
  ``f``; the pad's wrench is ``(N f, N c x f)`` about its point (``c`` the tiles' centroid):
  one contact with 3 unknowns and every tile's rows.

The margin rows are the tiles' own rows, in N: a pad's distance is its worst-loaded tile's.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .._typing import Leaf
from ..numerics import dense
from ..numerics.pytree import as_leaf, pytree_dataclass
from . import statics
from .contact import limit_rows, model_name
from .scene import Contact, read_field
from .validation import is_concrete

__all__ = [
    "LOAD_MODELS",
    "Pad",
    "tiled_pad",
    "toe_pad",
    "check_pad",
    "tile_forces",
    "pad_tile_forces",
    "pad_to_dict",
    "pad_from_dict",
    "pad_scene_to_dict",
]

#: The load models a pad may have.
LOAD_MODELS = ("free", "elastic", "shared")


@pytree_dataclass(meta=("load_model", "name", "model", "margin_rows"))
class Pad:
    """One pad of a scene (unbatched: a pad's arrays have no batch axes).

    Attributes:
        position: ``(3,)`` the pad's reference point, body frame, m (its wrench is about it).
        rotation: ``(3, 3)`` the pad's frame, columns L, T, N in the body frame (N the outward normal).
        tile_positions: ``(n, 3)`` body frame, m, on the pad's plane (``(x - position) . N = 0``).
        tile_rotations: ``(n, 3, 3)`` each tile's frame (L, T, N; N the pad's normal).
        A: ``(n, k, 3)`` each tile's limit rows in its frame; ``p``: ``(n, k)`` N.
        stiffness: ``(n, 2)`` each tile's (shear, normal) stiffness, N/m, > 0 (``"elastic"`` only).
        load_model: static, one of :data:`LOAD_MODELS`.
        name: static label; ``"free"`` names its tiles ``name/i``.
        model: static, the tiles' contact model name.
        margin_rows: static, one bool per tile row (True: counts in the margin).
    """

    position: Leaf
    rotation: Leaf
    tile_positions: Leaf
    tile_rotations: Leaf
    A: Leaf
    p: Leaf
    stiffness: Leaf
    load_model: str = "elastic"
    name: str = "pad"
    model: str = "polyhedral"
    margin_rows: tuple = ()

    def __post_init__(self):
        for k in ("position", "rotation", "tile_positions", "tile_rotations", "A", "p", "stiffness"):
            object.__setattr__(self, k, as_leaf(getattr(self, k)))
        k = int(np.shape(self.A)[-2]) if np.ndim(self.A) >= 2 else 0
        flags = self.margin_rows if self.margin_rows else (True,) * k
        object.__setattr__(self, "margin_rows", tuple(bool(f) for f in flags))
        if self.load_model not in LOAD_MODELS:
            raise ValueError(f"Pad.load_model must be one of {LOAD_MODELS}; got {self.load_model!r}")
        if is_concrete(self):
            check_pad(self)

    @property
    def n_tiles(self) -> int:
        return int(np.shape(self.tile_positions)[0])

    def replace(self, **changes) -> Pad:
        return dataclasses.replace(self, **changes)

    def offsets(self):
        """``(n, 3)`` tile positions relative to the pad's point, body frame, m."""
        return self.tile_positions - self.position

    def extent(self):
        """The tiles' RMS distance from their centroid, m: the length that scales a pad's moment unknowns."""
        r = self.tile_positions - jnp.mean(self.tile_positions, 0)
        return jnp.sqrt(jnp.mean(jnp.sum(r * r, -1)))

    def unit_rows(self):
        """``(n, k, 3)`` and ``(n, k)``: the tiles' rows and bounds, each row of unit norm (N)."""
        nrm = jnp.linalg.norm(self.A, axis=-1)
        return self.A / nrm[..., None], self.p / nrm

    def load_map(self):
        """``(n, 3, 6)``: each tile's body-frame force per unit of the pad's body-frame wrench (force,
        moment about its point), ``K_t J_t G^-1``: the elastic foundation's share (``"elastic"``)."""
        r = jnp.asarray(self.offsets())
        eye = jnp.broadcast_to(jnp.eye(3, dtype=r.dtype), r.shape[:-1] + (3, 3))
        J = jnp.concatenate([eye, -statics.skew(r)], -1)  # (n, 3, 6): displacement at the tile
        Rt, st = jnp.asarray(self.tile_rotations), jnp.asarray(self.stiffness)
        k = jnp.stack([st[:, 0], st[:, 0], st[:, 1]], -1)
        K = dense.product(Rt * k[:, None, :], jnp.swapaxes(Rt, -1, -2))  # R diag(k) R^T
        KJ = dense.product(K, J)
        G = jnp.sum(dense.product(jnp.swapaxes(J, -1, -2), KJ), 0)  # (6, 6), symmetric positive definite
        # K_t J_t G^-1 = (G^-1 (K_t J_t)^T)^T, G symmetric.
        return jnp.swapaxes(jnp.linalg.solve(G[None], jnp.swapaxes(KJ, -1, -2)), -1, -2)

    def contacts(self) -> tuple:
        """The pad as the scene's contacts: one per tile (``"free"``) or one wrench contact."""
        n = self.n_tiles
        if self.load_model == "free":
            x, Rt, A, p0 = (jnp.asarray(v) for v in (self.tile_positions, self.tile_rotations, self.A, self.p))
            return tuple(
                Contact(
                    x[i],
                    Rt[i],
                    A[i],
                    p0[i],
                    jnp.eye(3, dtype=A.dtype),
                    self.margin_rows,
                    "contact",
                    f"{self.name}/{i}",
                    self.model,
                )
                for i in range(n)
            )
        a, p = self.unit_rows()
        k = a.shape[1]
        Rp = self.rotation
        # Tile rows over a body-frame force: a_t R_t^T (rows "R a" as in statics).
        a_body = dense.product(a, jnp.swapaxes(self.tile_rotations, -1, -2))  # (n, k, 3)
        L = self.extent()
        if self.load_model == "shared":
            c = jnp.mean(self.offsets(), 0) @ Rp  # centroid, pad frame
            eye = jnp.eye(3, dtype=a.dtype)
            basis = float(n) * jnp.concatenate([eye, statics.skew(c)], 0)  # (6, 3): unknown f, pad frame
            # Rows over the pad-frame wrench: each tile's force is the pad's force over n.
            rows = jnp.concatenate([dense.product(a_body, Rp) / n, jnp.zeros((n, k, 3), a.dtype)], -1)
        else:
            # The unknowns are the pad-frame force and moment / L (moments in N, like the forces).
            M = self.load_map()  # (n, 3, 6) over the body-frame wrench
            R6 = jnp.zeros((6, 6), a.dtype).at[:3, :3].set(Rp).at[3:, 3:].set(Rp)
            rows = dense.product(dense.product(a_body, M), R6)  # (n, k, 6) over the pad-frame wrench
            basis = jnp.diag(jnp.concatenate([jnp.ones(3, a.dtype), jnp.full(3, L, a.dtype)]))
        return (
            Contact(
                self.position,
                Rp,
                rows.reshape(n * k, 6),
                p.reshape(n * k),
                basis,
                self.margin_rows * n,
                "wrench",
                self.name,
                f"pad_{self.load_model}",
            ),
        )


def check_pad(pad: Pad) -> None:
    """Bad input, named, before any solve: shapes, a degenerate patch (fewer than three tiles, or
    collinear ones), tiles off the pad's plane, non-positive stiffness, an unknown load model."""
    who = f"pad {pad.name!r}"
    if pad.load_model not in LOAD_MODELS:
        raise ValueError(f"{who}: load_model must be one of {LOAD_MODELS}; got {pad.load_model!r}")
    x = np.asarray(pad.tile_positions, float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"{who}: tile_positions must have shape (n, 3), m, body frame; got {x.shape}")
    n = x.shape[0]
    if n < 3:
        raise ValueError(f"{who}: a pad needs at least 3 tiles not on one line; got {n}")
    shapes = dict(position=(3,), rotation=(3, 3), tile_rotations=(n, 3, 3), stiffness=(n, 2))
    for key, shape in shapes.items():
        got = np.shape(getattr(pad, key))
        if got != shape:
            raise ValueError(f"{who}: {key} must have shape {shape}; got {got}")
    A, p = np.asarray(pad.A, float), np.asarray(pad.p, float)
    if A.ndim != 3 or A.shape[0] != n or A.shape[2] != 3 or A.shape[1] == 0 or p.shape != A.shape[:2]:
        raise ValueError(
            f"{who}: A must have shape (n, k >= 1, 3) and p (n, k), n = {n} tiles; got {A.shape}, {p.shape}"
        )
    if len(pad.margin_rows) != A.shape[1]:
        raise ValueError(f"{who}: margin_rows needs one flag per tile row ({A.shape[1]}); got {len(pad.margin_rows)}")
    for key in ("position", "rotation", "tile_positions", "tile_rotations", "A", "p", "stiffness"):
        if not np.all(np.isfinite(np.asarray(getattr(pad, key), float))):
            raise ValueError(f"{who}: {key} must be finite")
    if np.any(np.linalg.norm(A, axis=-1) < 1e-12):
        raise ValueError(f"{who}: A must have no zero row (each row's norm sets its distance in N)")
    R = np.asarray(pad.rotation, float)
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError(f"{who}: rotation must be a rotation (R^T R = I to 1e-6, det +1; columns L, T, N)")
    Rt = np.asarray(pad.tile_rotations, float)
    if np.abs(np.swapaxes(Rt, -1, -2) @ Rt - np.eye(3)).max() > 1e-6 or np.any(np.linalg.det(Rt) < 0):
        raise ValueError(f"{who}: tile_rotations must be rotations (R^T R = I to 1e-6, det +1)")
    r = x - x.mean(0)
    size = float(np.sqrt(np.mean(np.sum(r * r, -1))))
    off = np.abs((x - np.asarray(pad.position, float)) @ R[:, 2])
    # Relative to the pad's size and distance from the COM: rounded file values or float32 leaves.
    if off.max() > 1e-7 * (size + float(np.linalg.norm(np.asarray(pad.position, float)))) + 1e-12:
        i = int(np.argmax(off))
        raise ValueError(
            f"{who}: tiles must lie on the pad's plane (through position, normal rotation[:, 2]); "
            f"tile {i} is {off[i]:.3g} m off it"
        )
    sv = np.linalg.svd(r, compute_uv=False)
    if sv[1] <= 1e-9 * max(sv[0], 1e-300):
        raise ValueError(
            f"{who}: a degenerate patch: its {n} tiles are collinear (it cannot carry a moment about their line); "
            f"spread them in two directions"
        )
    tilt = np.abs(Rt[:, :, 2] @ R[:, 2] - 1.0)
    if tilt.max() > 1e-6:
        raise ValueError(f"{who}: each tile's N axis (tile_rotations[:, :, 2]) must be the pad's normal")
    k = np.asarray(pad.stiffness, float)
    if np.any(k <= 0):
        i = int(np.argmin(k.min(1)))
        raise ValueError(
            f"{who}: stiffness must be > 0 N/m (shear, normal) on every tile; tile {i} has {k[i].tolist()}"
        )


def _rot_about_normal(R, angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.asarray(R, float) @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def tiled_pad(
    tile_limit,
    size,
    grid,
    *,
    position=(0.0, 0.0, 0.0),
    rotation=None,
    load_model: str = "elastic",
    stiffness=(1.0e4, 1.0e4),
    tile_angle_rad=0.0,
    margin_rows=True,
    name: str = "pad",
) -> Pad:
    """A rectangular pad of ``grid = (nx, ny)`` equal tiles filling ``size = (a, b)`` (m, along the
    pad's L and T), centred on ``position`` (body frame, m), each tile the contact model
    ``tile_limit`` turned by ``tile_angle_rad`` about the normal. ``stiffness``: each tile's
    (shear, normal) in N/m, or ``(n, 2)`` per tile (tiles ordered along L first)."""
    R = np.eye(3) if rotation is None else np.asarray(rotation, float)
    pos = np.asarray(position, float)
    tiles = _grid_tiles(size, grid, pos, R)
    n = tiles.shape[0]
    A, p = _tile_rows(tile_limit)
    k = np.broadcast_to(np.asarray(stiffness, float), (n, 2))
    flags = _flags(margin_rows, A.shape[0])
    Rt = np.broadcast_to(_rot_about_normal(R, tile_angle_rad), (n, 3, 3))
    return Pad(
        pos,
        R,
        tiles,
        Rt.copy(),
        np.broadcast_to(A, (n,) + A.shape).copy(),
        np.broadcast_to(p, (n,) + p.shape).copy(),
        k.copy(),
        load_model,
        name,
        model_name(tile_limit),
        flags,
    )


def toe_pad(
    tile_limit,
    *,
    toes: int = 4,
    spread_deg: float = 90.0,
    radius: float = 0.03,
    toe_size=(0.01, 0.04),
    toe_grid=(1, 4),
    position=(0.0, 0.0, 0.0),
    rotation=None,
    load_model: str = "elastic",
    stiffness=(1.0e4, 1.0e4),
    margin_rows=True,
    name: str = "foot",
) -> Pad:
    """A foot of ``toes`` straight toes fanned over ``spread_deg`` about the foot's T axis (StickyBot's
    foot: four toes spanning 90 deg, each a 4 cm^2 patch loaded along its own length; the paper's
    Fig. 2), as one pad. Toe ``j`` points at ``beta_j`` from T (evenly over the spread), its centre
    ``radius`` (m) out along it, ``toe_size = (width, length)`` m in ``toe_grid`` tiles, each tile's
    T along its toe. The tiles are shifted so that their centroid is ``position`` (the point
    foot's contact point). ``stiffness`` as in :func:`tiled_pad` (tiles toe by toe)."""
    if int(toes) < 1:
        raise ValueError(f"toe_pad: toes must be >= 1; got {toes}")
    R = np.eye(3) if rotation is None else np.asarray(rotation, float)
    betas = np.deg2rad(np.linspace(-spread_deg / 2, spread_deg / 2, int(toes))) if toes > 1 else np.zeros(1)
    pos = np.asarray(position, float)
    x, Rt = [], []
    for b in betas:
        Rb = _rot_about_normal(np.eye(3), b)  # the toe's frame in the foot's
        x.append(_grid_tiles(toe_size, toe_grid, radius * Rb[:, 1], Rb))
        Rt.append(np.broadcast_to(R @ Rb, (len(x[-1]), 3, 3)))
    local = np.concatenate(x)
    local = local - local.mean(0)
    n = local.shape[0]
    A, p = _tile_rows(tile_limit)
    return Pad(
        pos,
        R,
        pos + local @ R.T,
        np.concatenate(Rt),
        np.broadcast_to(A, (n,) + A.shape).copy(),
        np.broadcast_to(p, (n,) + p.shape).copy(),
        np.broadcast_to(np.asarray(stiffness, float), (n, 2)).copy(),
        load_model,
        name,
        model_name(tile_limit),
        _flags(margin_rows, A.shape[0]),
    )


def _grid_tiles(size, grid, position, R) -> np.ndarray:
    """``(nx ny, 3)`` the centres of a ``grid`` of equal cells filling ``size`` (m, along ``R``'s L
    and T) about ``position``, L first."""
    nx, ny = (int(g) for g in grid)
    a, b = (float(v) for v in size)
    if nx < 1 or ny < 1:
        raise ValueError(f"grid must be two tile counts >= 1; got {grid}")
    if not (a > 0 and b > 0):
        raise ValueError(f"size must be two lengths > 0 m; got {size}")
    u = ((np.arange(nx) + 0.5) / nx - 0.5) * a
    v = ((np.arange(ny) + 0.5) / ny - 0.5) * b
    uu, vv = np.meshgrid(u, v, indexing="xy")
    local = np.stack([uu.ravel(), vv.ravel(), np.zeros(uu.size)], -1)
    return np.asarray(position, float) + local @ np.asarray(R, float).T


def _tile_rows(limit):
    A, p = limit_rows(limit)
    return np.asarray(A, float), np.asarray(p, float)


def _flags(margin_rows, k: int) -> tuple:
    return (bool(margin_rows),) * k if isinstance(margin_rows, (bool, np.bool_)) else tuple(margin_rows)


def tile_forces(pad: Pad, force, moment):
    """``(n, 3)`` each tile's force in its own frame, N, from the pad's force and moment about its
    point in the pad's frame (a :class:`~gecko_jax.solve.solution.SceneSolution`'s ``forces`` and
    ``moments`` of its contact). ``"free"`` has no such map: its tiles' forces are its contacts'."""
    Rp, Rt = jnp.asarray(pad.rotation), jnp.asarray(pad.tile_rotations)
    if pad.load_model == "shared":
        f_body = Rp @ jnp.asarray(force) / pad.n_tiles
        return jnp.einsum("tji,j->ti", Rt, f_body)
    if pad.load_model == "elastic":
        W = jnp.concatenate([Rp @ jnp.asarray(force), Rp @ jnp.asarray(moment)])
        return jnp.einsum("tji,tj->ti", Rt, dense.product(pad.load_map(), W))
    raise ValueError("tile_forces: a 'free' pad's tiles are contacts of their own (their forces are the solution's)")


def pad_to_dict(pad: Pad) -> dict:
    """A pad as a scene file's contact entry (the terrain files' fields plus ``tiles``,
    ``load_model`` and ``stiffness``: docs/pads.md)."""
    k = np.asarray(pad.stiffness, float)
    same = bool(np.all(k == k[0]))
    return dict(
        name=pad.name,
        model=pad.model,
        position=np.asarray(pad.position, float).tolist(),
        rotation=np.asarray(pad.rotation, float).tolist(),
        load_model=pad.load_model,
        margin_rows=pad.margin_rows[0] if len(set(pad.margin_rows)) == 1 else list(pad.margin_rows),
        stiffness=(
            {"shear": float(k[0, 0]), "normal": float(k[0, 1])}
            if same
            else [{"shear": float(s), "normal": float(nn)} for s, nn in k]
        ),
        tiles=[
            {
                "position": np.asarray(pad.tile_positions, float)[i].tolist(),
                "rotation": np.asarray(pad.tile_rotations, float)[i].tolist(),
                "rows": np.asarray(pad.A, float)[i].tolist(),
                "p": np.asarray(pad.p, float)[i].tolist(),
            }
            for i in range(pad.n_tiles)
        ],
    )


def pad_from_dict(d: dict, where: str = "pad") -> Pad:
    """Inverse of :func:`pad_to_dict`; ``where`` names the entry in errors."""
    tiles = d.get("tiles")
    if not isinstance(tiles, list) or not tiles or not all(isinstance(t, dict) for t in tiles):
        raise ValueError(f"{where}.tiles: must be a non-empty list of tiles (mappings); got {repr(tiles)[:60]}")
    pos = [read_field(t, "position", f"{where}.tiles[{i}]", (3,)) for i, t in enumerate(tiles)]
    rot = [read_field(t, "rotation", f"{where}.tiles[{i}]", (3, 3)) for i, t in enumerate(tiles)]
    A = [read_field(t, "rows", f"{where}.tiles[{i}]", (None, 3)) for i, t in enumerate(tiles)]
    k = len(A[0])
    if any(len(a) != k for a in A):
        raise ValueError(f"{where}.tiles: every tile needs the same number of rows; got {[len(a) for a in A]}")
    p = [read_field(t, "p", f"{where}.tiles[{i}]", (k,)) for i, t in enumerate(tiles)]
    st = d.get("stiffness", {"shear": 1.0e4, "normal": 1.0e4})
    entries = st if isinstance(st, list) else [st] * len(tiles)
    if len(entries) != len(tiles) or not all(isinstance(e, dict) for e in entries):
        raise ValueError(f"{where}.stiffness: one {{'shear', 'normal'}} (N/m) for the pad or one per tile")
    stiff = np.array([[float(e.get("shear", np.nan)), float(e.get("normal", np.nan))] for e in entries])
    flags = d.get("margin_rows", True)
    if isinstance(flags, bool):
        flags = (flags,) * k
    elif isinstance(flags, list) and len(flags) == k and all(isinstance(f, bool) for f in flags):
        flags = tuple(flags)
    else:
        raise ValueError(
            f"{where}.margin_rows: must be true, false or {k} booleans (one per tile row); got {flags!r:.60}"
        )
    return Pad(
        read_field(d, "position", where, (3,)),
        read_field(d, "rotation", where, (3, 3)),
        np.stack(pos),
        np.stack(rot),
        np.stack(A),
        np.stack(p),
        stiff,
        str(d.get("load_model", "")),
        str(d.get("name", "pad")),
        str(d.get("model", "polyhedral")),
        flags,
    )


def _pad_indices(scene, pad: Pad) -> list:
    """The indices of ``pad``'s contacts in ``scene`` (found by name: ``name`` or ``name/i``)."""
    index = {c.name: i for i, c in enumerate(scene.contacts)}
    want = [f"{pad.name}/{i}" for i in range(pad.n_tiles)] if pad.load_model == "free" else [pad.name]
    missing = [w for w in want if w not in index]
    if missing:
        raise ValueError(f"pad {pad.name!r}: the scene has no contact {missing[0]!r} (build it from pad.contacts())")
    return [index[w] for w in want]


def pad_tile_forces(scene, solution, pad: Pad):
    """``(..., n, 3)`` the tiles' forces in their own frames, N, of ``pad`` in a solved ``scene``
    (``solution``: its :class:`~gecko_jax.solve.solution.SceneSolution`; batch axes in front)."""
    idx = _pad_indices(scene, pad)
    if pad.load_model == "free":
        return jnp.asarray(solution.forces)[..., np.asarray(idx), :]
    j = idx[0]
    f, m = jnp.asarray(solution.forces)[..., j, :], jnp.asarray(solution.moments)[..., j, :]
    flat_f, flat_m = f.reshape(-1, 3), m.reshape(-1, 3)
    out = jnp.stack([tile_forces(pad, a, b) for a, b in zip(flat_f, flat_m, strict=True)])
    return out.reshape(f.shape[:-1] + out.shape[-2:])


def pad_scene_to_dict(scene, pad_list) -> dict:
    """:func:`~gecko_jax.model.scene.scene_to_dict` with each pad written as one entry
    (:func:`pad_to_dict`) where its contacts stand; the file reads back with
    :func:`~gecko_jax.model.scene.scene_from_dict`."""
    from .scene import scene_to_dict

    d = scene_to_dict(scene)
    owner = {}
    for p in pad_list:
        built = p.contacts()
        for i, c in zip(_pad_indices(scene, p), built, strict=True):
            mine = scene.contacts[i]
            same = all(
                np.shape(getattr(mine, k)) == np.shape(getattr(c, k))
                and np.allclose(
                    np.asarray(getattr(mine, k), float), np.asarray(getattr(c, k), float), rtol=1e-12, atol=1e-15
                )
                for k in ("position", "rotation", "A", "p", "basis")
            )
            if not same or mine.margin_rows != c.margin_rows:
                raise ValueError(
                    f"pad {p.name!r}: the scene's contact {mine.name!r} is not what the pad builds (its rows, "
                    "bounds, pose or flags changed since, e.g. a leg's torque rows or a moved COM); write the "
                    "scene with scene_to_dict instead"
                )
            owner[i] = p
    out, done = [], set()
    for i, c in enumerate(d["contacts"]):
        p = owner.get(i)
        if p is None:
            out.append(c)
        elif p.name not in done:
            out.append(pad_to_dict(p))
            done.add(p.name)
    d["contacts"] = out
    return d
