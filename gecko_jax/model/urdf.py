"""Robots from URDF: the link tree read by yourdfpy, turned into :class:`gecko_jax.model.legs.LeggedRobot`.

yourdfpy (a maintained, pure-Python URDF reader) parses the file; this
module only walks its link tree: for each named foot link, the chain of
joints from the root link down to it (fixed joints folded into the next
joint's origin), the effort and position limits, and every link's mass and
COM assigned to the last joint that moves it. Kinematics then run in JAX
(:mod:`gecko_jax.model.legs`), differentiable in the posture, the link origins
and the limits.

NOTE: a moving joint that leads to no named foot (an actuated tail, a head)
is held at 0: its links count as fixed to their parent. The root link is the
body; its frame must be oriented as the body frame (x lateral, y fore-aft,
z the surface normal).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

import numpy as np

from .legs import Leg, LeggedRobot

__all__ = ["load_urdf", "urdf_inertia"]

_MOVING = {"revolute": "revolute", "continuous": "revolute", "prismatic": "prismatic"}


def _origin(joint_or_inertial):
    T = getattr(joint_or_inertial, "origin", None)
    return np.eye(4) if T is None else np.asarray(T, float)


def _parse(path):
    try:
        import yourdfpy
    except ImportError as e:  # pragma: no cover - a declared dependency
        raise ImportError("robots from URDF need yourdfpy (pip install yourdfpy)") from e
    if not os.path.isfile(path):
        raise ValueError(f"urdf: no such file {path!r}")
    try:
        model = yourdfpy.URDF.load(path, build_scene_graph=False, load_meshes=False)
    except Exception as e:  # lxml and yourdfpy raise several kinds
        raise ValueError(f"urdf: {path!r} does not parse as URDF: {type(e).__name__}: {e}") from None
    return model.robot


def load_urdf(
    path: str,
    feet: Sequence[str],
    *,
    tail: str | None = None,
    effort: Mapping[str, float] | None = None,
    name: str | None = None,
) -> LeggedRobot:
    """A :class:`~gecko_jax.model.legs.LeggedRobot` from a URDF file.

    Args:
        path: the URDF file.
        feet: the foot links, in the scene's foot order; each foot point is its link's origin.
        tail: a link whose origin is the passive tail's contact point (no torque rows), or None.
        effort: joint name -> effort limit (N m, or N for a prismatic joint) replacing or supplying the
            URDF's ``<limit effort=...>``.
        name: a label (default the URDF's robot name).

    Raises:
        ValueError: a file that does not parse, a foot or tail link that does not exist, two feet sharing
            a joint, a joint without a positive effort limit (and none in ``effort``), a floating or
            planar joint, a body without mass.
    """
    robot = _parse(path)
    effort = dict(effort or {})
    links = {lk.name: lk for lk in robot.links}
    joints = {j.name: j for j in robot.joints}
    unknown = sorted(set(effort) - set(joints))
    if unknown:
        raise ValueError(f"effort: {unknown[0]!r} is not a joint of {path!r}; its joints: {sorted(joints)}")
    parent_joint = {j.child: j for j in robot.joints}
    roots = [n for n in links if n not in parent_joint]
    if len(roots) != 1:
        raise ValueError(f"urdf: {path!r} must have one root link; found {roots}")
    root = roots[0]
    if len(feet) < 3:
        raise ValueError(f"feet must name at least 3 foot links; got {list(feet)}")
    for f in list(feet) + ([tail] if tail else []):
        if f not in links:
            raise ValueError(f"feet/tail: {f!r} is not a link of {path!r}; its links: {sorted(links)}")

    def chain(link):
        out = []
        while link in parent_joint:
            j = parent_joint[link]
            out.append(j)
            link = j.parent
        return out[::-1]

    on_leg = {}
    for f in feet:
        for j in chain(f):
            if j.type in _MOVING:
                if j.name in on_leg and on_leg[j.name] != f:
                    raise ValueError(
                        f"feet: {on_leg[j.name]!r} and {f!r} share joint {j.name!r}; each leg needs its own"
                    )
                on_leg[j.name] = f

    # Where each link sits: (moving joint that last moves it or None for the body, transform from that joint's frame).
    placed: dict[str, tuple] = {root: (None, np.eye(4))}

    def place(link):
        if link in placed:
            return placed[link]
        j = parent_joint[link]
        owner, T = place(j.parent)
        if j.type in _MOVING and j.name in on_leg:
            placed[link] = (j.name, np.eye(4))
        else:
            if j.type not in _MOVING and j.type != "fixed":
                raise ValueError(
                    f"joint {j.name!r}: type {j.type!r} is not supported (revolute, continuous, prismatic, fixed)"
                )
            placed[link] = (owner, T @ _origin(j))
        return placed[link]

    for lk in links:
        place(lk)

    legs = []
    mass_of, com_of = {}, {}
    body_m, body_s = 0.0, np.zeros(3)
    for lk in robot.links:
        if lk.inertial is None or lk.inertial.mass is None:
            continue
        m = float(lk.inertial.mass)
        owner, T = placed[lk.name]
        c = (T @ _origin(lk.inertial))[:3, 3]
        if owner is None:
            body_m, body_s = body_m + m, body_s + m * c
        else:
            mass_of[owner] = mass_of.get(owner, 0.0) + m
            com_of[owner] = com_of.get(owner, np.zeros(3)) + m * c

    for f in feet:
        xyz, rot, axes, tau, lo, hi, lm, lc, names, kinds = ([] for _ in range(10))
        T = np.eye(4)
        for j in chain(f):
            T = T @ _origin(j)
            if j.type not in _MOVING:  # fixed (place() refused every other type): folded into the next origin
                continue
            a = np.asarray(j.axis if j.axis is not None else [1.0, 0.0, 0.0], float)
            if not np.linalg.norm(a) > 0:
                raise ValueError(f"joint {j.name!r}: axis must be non-zero")
            e = effort.get(j.name)
            if e is None:
                e = None if j.limit is None else j.limit.effort
            if e is None or not np.isfinite(e) or not e > 0:
                raise ValueError(
                    f"joint {j.name!r} has no effort limit > 0 in {path!r} (got {e}); give one in the "
                    f"robot config's effort (N m)"
                )
            if j.type == "continuous" or j.limit is None or j.limit.lower is None or j.limit.upper is None:
                low, high = -np.inf, np.inf
            else:
                low, high = float(j.limit.lower), float(j.limit.upper)
            if not low <= high:
                raise ValueError(f"joint {j.name!r}: limits lower {low} > upper {high}")
            xyz.append(T[:3, 3].copy())
            rot.append(T[:3, :3].copy())
            axes.append(a / np.linalg.norm(a))
            tau.append(float(e))
            lo.append(low)
            hi.append(high)
            m = mass_of.get(j.name, 0.0)
            lm.append(m)
            lc.append(com_of[j.name] / m if m > 0 else np.zeros(3))
            names.append(j.name)
            kinds.append(_MOVING[j.type])
            T = np.eye(4)
        if not names:
            raise ValueError(f"feet: {f!r} has no moving joint between it and the root link {root!r}")
        legs.append(
            Leg(
                np.array(xyz),
                np.array(rot),
                np.array(axes),
                T[:3, 3].copy(),
                np.array(tau),
                np.array(lo),
                np.array(hi),
                np.array(lm),
                np.array(lc),
                tuple(names),
                tuple(kinds),
                f,
            )
        )
    if not body_m > 0:
        raise ValueError(
            f"urdf: {path!r}: the body (root link and links fixed to it) needs a mass > 0 kg; got {body_m}"
        )
    tail_p = None
    if tail is not None:
        owner, T = placed[tail]
        if owner is not None:
            raise ValueError(f"tail: link {tail!r} is moved by joint {owner!r}; the tail must be fixed to the body")
        tail_p = T[:3, 3].copy()
    return LeggedRobot(tuple(legs), body_m, body_s / body_m, tail_p, name or robot.name)


def urdf_inertia(path: str) -> tuple[float, np.ndarray, np.ndarray]:
    """The whole robot's ``(mass (kg), com (3,), inertia (3, 3))`` at its zero posture (every joint at 0),
    in the root link's frame; the inertia about the total COM (kg m^2), each link's ``<inertia>``
    turned into the root frame and moved by the parallel-axis theorem.

    Raises:
        ValueError: a file that does not parse, more than one root, or no link with mass.
    """
    robot = _parse(path)
    parent_joint = {j.child: j for j in robot.joints}
    roots = [lk.name for lk in robot.links if lk.name not in parent_joint]
    if len(roots) != 1:
        raise ValueError(f"urdf: {path!r} must have one root link; found {roots}")

    def pose(link):
        T = np.eye(4)
        while link in parent_joint:
            j = parent_joint[link]
            T = _origin(j) @ T
            link = j.parent
        return T

    masses, coms, tensors = [], [], []
    for lk in robot.links:
        if lk.inertial is None or lk.inertial.mass is None or not float(lk.inertial.mass) > 0:
            continue
        T = pose(lk.name) @ _origin(lk.inertial)
        In = np.asarray(lk.inertial.inertia if lk.inertial.inertia is not None else np.zeros((3, 3)), float)
        masses.append(float(lk.inertial.mass))
        coms.append(T[:3, 3])
        tensors.append(T[:3, :3] @ In @ T[:3, :3].T)
    if not masses:
        raise ValueError(f"urdf: {path!r} has no link with a mass > 0")
    m = np.array(masses)
    c = np.sum(m[:, None] * np.array(coms), 0) / m.sum()
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in zip(m, coms, tensors, strict=True):
        d = ci - c
        inertia += Ii + mi * (d @ d * np.eye(3) - np.outer(d, d))
    return float(m.sum()), c, inertia
