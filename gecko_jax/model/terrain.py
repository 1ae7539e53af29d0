"""Terrain: a robot's feet put on surfaces of their own (an inside corner, a pole, the wall-to-ceiling
edge, rough rock), as :class:`gecko_jax.model.scene.Scene` objects.

Every builder keeps the robot's body frame (X lateral, Y fore-aft towards the head, Z away from the
mean surface; docs/model.md) and its foot coordinates as a reference, and gives each foot the position
and contact frame of the surface it stands on; feet keep their angle ``phi`` (deg) as a turn of the
loading direction T about the local normal. Contacts carry full 3-D forces (lateral internal forces):
on curved or folded terrain the body-frame fore-aft constraint has no meaning of its own.

NOTE: the paper treats one plane only; these geometries, and the tail as a unilateral contact along the
body's Z wherever the terrain puts it, are ours.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .contact import Unilateral
from .scene import Scene, contact, stack_scenes

__all__ = ["foot_frame", "corner_scene", "pole_scene", "wall_to_ceiling_scene", "rough_scenes", "cone_normals", "sweep"]

_Y = np.array([0.0, 1.0, 0.0])
_Z = np.array([0.0, 0.0, 1.0])


def foot_frame(normal, up, phi_deg=0.0):
    """Contact frame ``(..., 3, 3)`` (columns L, T, N) of a foot on a surface of outward ``normal (..., 3)``.

    T is ``up`` (projected onto the tangent plane) turned by ``phi_deg`` about
    the normal, as a foot angle turns T about Z on the robot's plane:
    ``foot_frame(Z, Y, phi)`` equals ``scene.foot_rotation(phi)``. numpy; broadcasts.
    """
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    up = np.asarray(up, float)
    t0 = up - np.sum(up * n, -1, keepdims=True) * n
    norm = np.linalg.norm(t0, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError(f"the loading direction {up.tolist()} is parallel to the normal {n.tolist()}")
    t0 = t0 / norm
    ph = np.deg2rad(np.asarray(phi_deg, float))[..., None]
    t = np.cos(ph) * t0 + np.sin(ph) * np.cross(n, t0)
    return np.stack([np.cross(t, n), t, n], -1)


def _angles(robot, foot_angles_deg):
    a = np.zeros(robot.n_feet) if foot_angles_deg is None else np.asarray(foot_angles_deg, float)
    if a.shape != (robot.n_feet,):
        raise ValueError(f"foot_angles_deg must have shape ({robot.n_feet},) in deg; got {a.shape}")
    return a


def _limits(robot, limit):
    limits = list(limit) if isinstance(limit, (list, tuple)) else [limit] * robot.n_feet
    if len(limits) != robot.n_feet:
        raise ValueError(f"give one contact model, or one per foot ({robot.n_feet}); got {len(limits)}")
    return limits


def _tail(robot, tail_limit, normal=_Z, up=_Y):
    if robot.tail_position is None:
        return []
    lim = Unilateral() if tail_limit is None else tail_limit
    margin = robot.tail_formulation == "row"
    return [
        contact(lim, np.asarray(robot.tail_position, float), foot_frame(normal, up), margin_rows=margin, name="tail")
    ]


def corner_scene(
    robot, limit, corner_deg: float, *, foot_angles_deg=None, tail_limit=None, gravity=(0.0, -1.0, 0.0)
) -> Scene:
    """A vertical inside corner: two walls meeting at ``corner_deg`` (in (0, 180]; 180 is one flat wall).

    The edge runs along the body's Y (vertical: the robot climbs it head up,
    gravity ``(0, -1, 0)`` by default) below the COM at the feet's depth. Feet
    with ``x >= 0`` stand on the right wall, the others on the left, each at
    its distance ``|x|`` from the edge along its wall. Wall normals lean
    ``90 - corner_deg / 2`` deg off the body's Z; at 180 every foot is where
    the robot's plane puts it (the flat wall of Fig. 10 at 90 deg).
    """
    if not 0 < corner_deg <= 180:
        raise ValueError(f"corner_deg must lie in (0, 180] deg (180: a flat wall); got {corner_deg}")
    half = np.deg2rad(corner_deg) / 2.0
    fp = np.asarray(robot.foot_positions, float)
    ang = _angles(robot, foot_angles_deg)
    cs = []
    for i, (lim, r) in enumerate(zip(_limits(robot, limit), fp, strict=False)):
        s = 1.0 if r[0] >= 0 else -1.0
        along = np.array([s * np.sin(half), 0.0, np.cos(half)])
        n = np.array([-s * np.cos(half), 0.0, np.sin(half)])
        pos = np.array([0.0, r[1], r[2]]) + abs(r[0]) * along
        cs.append(contact(lim, pos, foot_frame(n, _Y, ang[i]), name=f"foot{i + 1}"))
    cs += _tail(robot, tail_limit)
    return Scene(tuple(cs), np.asarray(gravity, float), robot.mass)


def pole_scene(
    robot, limit, radius: float, spread_deg: float, *, foot_angles_deg=None, tail_limit=None, gravity=(0.0, -1.0, 0.0)
) -> Scene:
    """A vertical pole (or trunk) of ``radius`` m along the body's Y, its top line at the feet's depth.

    Feet with ``x >= 0`` grip at ``+spread_deg / 2`` around the pole from the
    top line, the others at ``-spread_deg / 2`` (``spread_deg`` in (0, 360)),
    at their own fore-aft ``y``; the loading direction T is up the pole.
    """
    if not radius > 0:
        raise ValueError(f"radius must be > 0 m; got {radius}")
    if not 0 < spread_deg < 360:
        raise ValueError(f"spread_deg must lie in (0, 360) deg; got {spread_deg}")
    fp = np.asarray(robot.foot_positions, float)
    ang = _angles(robot, foot_angles_deg)
    cs = []
    for i, (lim, r) in enumerate(zip(_limits(robot, limit), fp, strict=False)):
        psi = np.deg2rad(spread_deg) / 2.0 * (1.0 if r[0] >= 0 else -1.0)
        n = np.array([np.sin(psi), 0.0, np.cos(psi)])
        axis = np.array([0.0, r[1], r[2] - radius])
        cs.append(contact(lim, axis + radius * n, foot_frame(n, _Y, ang[i]), name=f"foot{i + 1}"))
    cs += _tail(robot, tail_limit)
    return Scene(tuple(cs), np.asarray(gravity, float), robot.mass)


def wall_to_ceiling_scene(robot, limit, pitch_deg: float, *, foot_angles_deg=None, tail_limit=None) -> Scene:
    """The concave edge where a vertical wall meets a ceiling, the body pitched by ``pitch_deg`` in [0, 90].

    At pitch 0 the body lies on the wall, head up; at 90 on the ceiling, head
    away from the wall. Feet behind the COM (``y < 0``) and the tail stay on
    the wall (normal ``(0, sin b, cos b)``, loading up the wall), feet ahead
    of it are on the ceiling (normal ``(0, -cos b, sin b)``, loading away from
    the wall); gravity is ``(0, -cos b, sin b)``. The feet keep their body
    coordinates: compliant legs meet each surface where they reach it.
    """
    if not 0 <= pitch_deg <= 90:
        raise ValueError(f"pitch_deg must lie in [0, 90] deg; got {pitch_deg}")
    b = np.deg2rad(pitch_deg)
    n_wall, up_wall = np.array([0.0, np.sin(b), np.cos(b)]), np.array([0.0, np.cos(b), -np.sin(b)])
    n_ceil, up_ceil = np.array([0.0, -np.cos(b), np.sin(b)]), n_wall
    fp = np.asarray(robot.foot_positions, float)
    ang = _angles(robot, foot_angles_deg)
    cs = []
    for i, (lim, r) in enumerate(zip(_limits(robot, limit), fp, strict=False)):
        n, up = (n_ceil, up_ceil) if r[1] > 0 else (n_wall, up_wall)
        cs.append(contact(lim, r, foot_frame(n, up, ang[i]), name=f"foot{i + 1}"))
    cs += _tail(robot, tail_limit, normal=n_wall, up=up_wall)
    return Scene(tuple(cs), np.array([0.0, -np.cos(b), np.sin(b)]), robot.mass)


def cone_normals(rng, cone_deg: float, shape) -> np.ndarray:
    """Unit normals ``shape + (3,)`` uniform on the spherical cap within ``cone_deg`` of +Z."""
    u = rng.uniform(0.0, 1.0, shape)
    cos_t = 1.0 - u * (1.0 - np.cos(np.deg2rad(cone_deg)))
    sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t**2))
    az = rng.uniform(0.0, 2 * np.pi, shape)
    return np.stack([sin_t * np.cos(az), sin_t * np.sin(az), cos_t], -1)


def rough_scenes(
    robot,
    limit,
    cone_deg: float,
    samples: int,
    rng,
    *,
    incline_deg: float = 90.0,
    foot_angles_deg=None,
    tail_limit=None,
) -> Scene:
    """``samples`` scenes of rough rock on an incline: every foot's normal random within ``cone_deg``
    of the mean normal (uniform on the cap), the feet at their positions, T the foot's direction
    projected onto its facet. Returns one scene batched over the samples (rotations ``(S, 3, 3)``).
    """
    if not 0 <= cone_deg < 90:
        raise ValueError(f"cone_deg must lie in [0, 90) deg; got {cone_deg}")
    if samples < 1:
        raise ValueError(f"samples must be >= 1; got {samples}")
    normals = cone_normals(rng, cone_deg, (samples, robot.n_feet))
    ang = _angles(robot, foot_angles_deg)
    th = np.deg2rad(incline_deg)
    g = np.array([0.0, -np.sin(th), -np.cos(th)])
    fp = np.asarray(robot.foot_positions, float)
    limits = _limits(robot, limit)
    # One contact per foot with its rotations batched over the samples: one solve for all.
    cs = [
        contact(lim, r, foot_frame(normals[:, i], _Y, ang[i]), name=f"foot{i + 1}")
        for i, (lim, r) in enumerate(zip(limits, fp, strict=False))
    ]
    cs += _tail(robot, tail_limit)
    return Scene(tuple(cs), g, robot.mass)


def sweep(builder, values: Sequence[float], robot, limit, *args, **kwargs) -> Scene:
    """``builder(robot, limit, value, *args, **kwargs)`` over ``values``, stacked into one batch."""
    return stack_scenes([builder(robot, limit, float(v), *args, **kwargs) for v in values])
