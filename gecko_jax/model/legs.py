"""Actuated legs: serial chains from the body to the feet, their kinematics, and joint-torque rows.

A :class:`Leg` is the chain of joints between the body (the URDF's root link)
and one foot point; a :class:`LeggedRobot` is the legs, the mass they and the
body carry, and an optional passive tail (docs: ``docs/actuation.md``).

Frames and units: the *root frame* is the URDF's root link, oriented as the
body frame of ``docs/model.md`` (x lateral, y fore-aft towards the head, z
the surface normal away from the surface); the scene's body frame is the
same axes with its origin moved to the centre of mass, which moves with the
posture ``q``. Lengths m, masses kg, revolute joints rad and N m, prismatic
joints m and N. A posture is one array per leg, ``q[i]: (..., n_i)``.

Torque rows: the contact force ``F`` (body frame, of the surface on the
foot) loads joint ``k`` of the foot's leg with ``tau_k = J_k . F``, where
``J_k`` is column ``k`` of the foot point's Jacobian ``J = d p_foot / d q``
(3 x n, m/rad). A motor that can hold ``|tau_k| <= tau_max_k`` adds the two
rows ``tau_max_k -+ J_k . F >= 0``. The margin normalizes every row by its
norm, so these rows' distances are ``(tau_max_k -+ J_k . F) / |J_k|``: a
force in N, like every other margin row (a disturbance ``delta`` at the
foot changes ``tau_k`` by at most ``|J_k| |delta|``).

NOTE: the paper caps each foot's tangential force at F_max = 3 N "to account
for actuator limits"; torque rows are the actuators themselves. The ankle is
passive (no torque), so the pad's orientation on the surface (the foot
angle phi of the experiments) is independent of the leg's joints.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._typing import Leaf
from ..numerics.pytree import as_leaf, pytree_dataclass
from .scene import (
    Contact,
    Scene,
    from_robot,
)
from .validation import is_concrete

__all__ = [
    "Leg",
    "LeggedRobot",
    "zero_posture",
    "leg_kinematics",
    "foot_positions",
    "jacobians",
    "rotational_jacobians",
    "center_of_mass",
    "total_mass",
    "torque_rows",
    "wrench_torque_rows",
    "leg_scene",
    "robot_at",
    "actuate",
    "posture_for",
    "joint_torques",
    "torque_distances",
    "inverse_kinematics",
    "check_posture",
    "check_legged",
    "with_tau_max",
]

_JOINT_TYPES = ("revolute", "prismatic")


@pytree_dataclass(
    meta=(
        "joint_names",
        "joint_types",
        "foot",
    )
)
class Leg:
    """A serial chain of ``n`` joints from the root link to one foot point.

    Joint ``k``'s frame is its parent's frame moved by ``origin_xyz[k]`` and
    turned by ``origin_rot[k]`` (URDF ``<origin>``, fixed joints folded in),
    then moved by the joint itself: a turn of ``q_k`` about ``axis[k]``
    (revolute) or a slide of ``q_k`` along it (prismatic). Joint 0's parent
    is the root frame.

    Attributes:
        origin_xyz: ``(n, 3)`` m. origin_rot: ``(n, 3, 3)``. axis: ``(n, 3)`` unit, in the joint's frame.
        foot_xyz: ``(3,)`` the foot point in the last joint's frame, m.
        tau_max: ``(n,)`` effort limits, N m (N for a prismatic joint), > 0.
        lower, upper: ``(n,)`` position limits, rad (m); +-inf for a continuous joint.
        link_mass: ``(n,)`` kg moved by joint ``k`` and by no later joint (its child link and
            the links fixed to it). link_com: ``(n, 3)`` their COM in joint ``k``'s frame, m.
        joint_names, joint_types: static, one per joint (``"revolute"`` or ``"prismatic"``).
        foot: static, the foot link's name.
    """

    origin_xyz: Leaf
    origin_rot: Leaf
    axis: Leaf
    foot_xyz: Leaf
    tau_max: Leaf
    lower: Leaf
    upper: Leaf
    link_mass: Leaf
    link_com: Leaf
    joint_names: tuple = ()
    joint_types: tuple = ()
    foot: str = ""

    def __post_init__(self):
        for f in ("origin_xyz", "origin_rot", "axis", "foot_xyz", "tau_max", "lower", "upper", "link_mass", "link_com"):
            object.__setattr__(self, f, as_leaf(getattr(self, f)))
        object.__setattr__(self, "joint_names", tuple(str(n) for n in self.joint_names))
        object.__setattr__(self, "joint_types", tuple(str(t) for t in self.joint_types))
        bad = [t for t in self.joint_types if t not in _JOINT_TYPES]
        if bad:
            raise ValueError(f"Leg.joint_types must be {' or '.join(_JOINT_TYPES)}; got {bad[0]!r}")
        if len(self.joint_types) != len(self.joint_names):
            raise ValueError("Leg.joint_types needs one type per joint name")

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def replace(self, **changes) -> Leg:
        return dataclasses.replace(self, **changes)


@pytree_dataclass(meta=("name",))
class LeggedRobot:
    """Legs, the body's mass and an optional passive tail, in the root frame.

    Attributes:
        legs: tuple of :class:`Leg`, one per foot (the feet's order is the scene's).
        body_mass: kg carried by no joint (the root link and the links fixed to it), > 0.
        body_com: ``(3,)`` its COM in the root frame, m.
        tail_position: ``(3,)`` the tail's contact point in the root frame, m, or None.
            The tail is passive: a frictionless contact with no torque rows.
        name: static label.
    """

    legs: tuple
    body_mass: Leaf
    body_com: Leaf
    tail_position: Leaf | None = None
    name: str = ""

    def __post_init__(self):
        object.__setattr__(self, "legs", tuple(self.legs))
        object.__setattr__(self, "body_mass", as_leaf(self.body_mass))
        object.__setattr__(self, "body_com", as_leaf(self.body_com))
        object.__setattr__(self, "tail_position", as_leaf(self.tail_position))

    @property
    def n_feet(self) -> int:
        return len(self.legs)

    @property
    def joint_names(self) -> tuple:
        return tuple(n for leg in self.legs for n in leg.joint_names)

    def replace(self, **changes) -> LeggedRobot:
        return dataclasses.replace(self, **changes)


def zero_posture(robot: LeggedRobot) -> tuple:
    """Every joint at 0 (the URDF's reference posture): one ``(n_i,)`` array per leg."""
    return tuple(np.zeros(leg.n_joints) for leg in robot.legs)


# ----------------------------------------------------------------------------
# Kinematics: plain jnp on any leading batch axes of q (and of the leg's arrays).


def _axis_rotation(axis, angle):
    """Rodrigues: ``(..., 3, 3)`` turn by ``angle (...)`` about the unit ``axis (..., 3)``."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = jnp.cos(angle), jnp.sin(angle)
    C = 1.0 - c
    return jnp.stack(
        [
            jnp.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
            jnp.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
            jnp.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1),
        ],
        -2,
    )


def _mv(R, v):
    return jnp.einsum("...ij,...j->...i", R, v)


def leg_kinematics(leg: Leg, q):
    """Forward kinematics of one leg at ``q (..., n)``, all in the root frame.

    Returns ``(origins (..., n, 3) m, axes (..., n, 3) unit, rotations (..., n, 3, 3), foot (..., 3) m)``:
    each joint's frame after its motion, its axis, and the foot point.
    """
    q = jnp.asarray(q)
    origin_xyz, origin_rot, axis = (jnp.asarray(x) for x in (leg.origin_xyz, leg.origin_rot, leg.axis))
    batch = q.shape[:-1]
    R = jnp.broadcast_to(jnp.eye(3, dtype=q.dtype), batch + (3, 3))
    t = jnp.zeros(batch + (3,), q.dtype)
    os_, as_, Rs = [], [], []
    for k, kind in enumerate(leg.joint_types):
        t = t + _mv(R, origin_xyz[k])
        R = jnp.einsum("...ij,jk->...ik", R, origin_rot[k])
        a = _mv(R, axis[k])
        if kind == "revolute":
            R = jnp.einsum("...ij,...jk->...ik", R, _axis_rotation(axis[k], q[..., k]))
        else:
            t = t + a * q[..., k, None]
        os_.append(t)
        as_.append(a)
        Rs.append(R)
    foot = t + _mv(R, leg.foot_xyz)
    return jnp.stack(os_, -2), jnp.stack(as_, -2), jnp.stack(Rs, -3), foot


def _jacobian(leg: Leg, origins, axes, foot):
    cols = []
    for k, kind in enumerate(leg.joint_types):
        a = axes[..., k, :]
        # Revolute: the foot point moves by a x (p - o) per rad; prismatic: by a per m.
        cols.append(jnp.cross(a, foot - origins[..., k, :]) if kind == "revolute" else a)
    return jnp.stack(cols, -1)


def _rotational(leg: Leg, axes):
    """``(..., 3, n)``: the last link's angular velocity per unit joint rate (a revolute joint's axis;
    a prismatic joint turns nothing), root axes, rad/rad."""
    z = jnp.zeros_like(axes[..., 0, :])
    return jnp.stack([axes[..., k, :] if kind == "revolute" else z for k, kind in enumerate(leg.joint_types)], -1)


def _rotational_chains(robot: LeggedRobot, q):
    return tuple(_rotational(leg, leg_kinematics(leg, qi)[1]) for leg, qi in zip(robot.legs, q, strict=True))


_rotational_jacobians = jax.jit(_rotational_chains)


def rotational_jacobians(robot: LeggedRobot, q) -> tuple:
    """One ``(..., 3, n_i)`` per leg: ``d omega_foot / d q_dot`` in the root (= body) axes, rad/rad
    (zero columns for prismatic joints). With :func:`jacobians` it maps a wrench ``(F, M)`` at the
    foot (M about the foot point) to joint torques, ``tau = J^T F + J_omega^T M``."""
    return _rotational_jacobians(robot, _q(q))


def _chains(robot: LeggedRobot, q):
    """Feet ``(..., n_feet, 3)``, Jacobians (one ``(..., 3, n_i)`` per leg) and the COM ``(..., 3)``: one pass."""
    feet, Js = [], []
    s = robot.body_mass * jnp.asarray(robot.body_com)
    for leg, qi in zip(robot.legs, q, strict=True):
        o, a, R, p = leg_kinematics(leg, qi)
        feet.append(p)
        Js.append(_jacobian(leg, o, a, p))
        c = o + jnp.einsum("...kij,kj->...ki", R, jnp.asarray(leg.link_com))
        s = s + jnp.sum(jnp.asarray(leg.link_mass)[:, None] * c, -2)
    return jnp.stack(feet, -2), tuple(Js), jnp.asarray(s / total_mass(robot))


@jax.jit
def _point_and_jacobian(leg: Leg, q):
    o, a, _, p = leg_kinematics(leg, q)
    return p, _jacobian(leg, o, a, p)


# One compilation per leg structure: eagerly, the few dozen small ops of the chains would each
# compile on first use (docs/actuation.md).
_kinematics = jax.jit(_chains)


def _q(q):
    return tuple(jnp.asarray(x) for x in q)


def foot_positions(robot: LeggedRobot, q) -> jax.Array:
    """``(..., n_feet, 3)`` foot points in the root frame, m."""
    return _kinematics(robot, _q(q))[0]


def jacobians(robot: LeggedRobot, q) -> tuple:
    """One ``(..., 3, n_i)`` Jacobian per leg, ``d p_foot / d q`` in the root (= body) axes, m/rad (m/m)."""
    return _kinematics(robot, _q(q))[1]


def total_mass(robot: LeggedRobot):
    """kg: the body's and every leg link's mass."""
    return robot.body_mass + sum(jnp.sum(jnp.asarray(leg.link_mass)) for leg in robot.legs)


def center_of_mass(robot: LeggedRobot, q) -> jax.Array:
    """``(..., 3)`` the whole robot's COM in the root frame at posture ``q``, m."""
    return _kinematics(robot, _q(q))[2]


def robot_at(robot: LeggedRobot, q, tail: str = "row"):
    """The point-contact :class:`gecko_jax.Robot` of the legs at posture ``q``: feet and tail relative
    to the COM, the total mass (``tail``: its ``tail_formulation``)."""
    feet, _, com = _kinematics(robot, _q(q))
    return _point_robot(robot, feet, com, tail)


def _point_robot(robot: LeggedRobot, feet, com, tail: str):
    from .robot import Robot

    tail_p = None if robot.tail_position is None else jnp.asarray(robot.tail_position) - com
    return Robot(feet - com, total_mass(robot), tail_p, tail)


# ----------------------------------------------------------------------------
# Torque rows and the scene.


def wrench_torque_rows(J, J_omega, tau_max, rotation):
    # NOTE: a joint on the foot's own axis (J_k = 0) is refused by actuate even under a pad, whose
    # moment would load it through J_omega_k: its row's distance in N (over |J_k|) is undefined.
    """The rows of ``|J_k . F + J_omega_k . M| <= tau_max_k`` over a wrench contact's (a pad's)
    contact-frame wrench ``(f, m)`` (``F = R f``, ``M = R m``, M about the foot point): ``A (..., 2n, 6)``,
    ``p (..., 2n)``, each row divided by ``|J_k|`` so that its distance is in N, a point foot's
    (:func:`torque_rows`): the force at the foot that would use up the torque's reserve."""
    R = jnp.asarray(rotation)
    a = jnp.concatenate(
        [
            jnp.einsum("...ji,...jk->...ki", R, jnp.asarray(J)),
            jnp.einsum("...ji,...jk->...ki", R, jnp.asarray(J_omega)),
        ],
        -1,
    )  # (..., n, 6)
    nrm = jnp.linalg.norm(jnp.asarray(J), axis=-2)  # (..., n)
    a = a / nrm[..., None]
    A = jnp.stack([-a, a], -2).reshape(a.shape[:-2] + (2 * a.shape[-2], 6))
    tm = jnp.asarray(tau_max) / nrm
    p = -jnp.stack([tm, tm], -1).reshape(tm.shape[:-1] + (2 * tm.shape[-1],))
    return A, p


def torque_rows(J, tau_max, rotation):
    """The rows ``A f >= p`` of ``|J_k . F| <= tau_max_k`` over the contact-frame force ``f``.

    ``J``: ``(..., 3, n)`` the foot's Jacobian, body axes; ``tau_max``: ``(..., n)``;
    ``rotation``: ``(..., 3, 3)`` the contact frame (``F = R f``). Returns
    ``A (..., 2n, 3)`` and ``p (..., 2n)``: row ``2k`` is ``tau_max_k - J_k . F >= 0``,
    row ``2k + 1`` is ``tau_max_k + J_k . F >= 0``.
    """
    a = jnp.einsum("...ji,...jk->...ki", jnp.asarray(rotation), jnp.asarray(J))  # R^T J_k, (..., n, 3)
    A = jnp.stack([-a, a], -2).reshape(a.shape[:-2] + (2 * a.shape[-2], 3))
    tm = jnp.asarray(tau_max)
    p = -jnp.stack([tm, tm], -1).reshape(tm.shape[:-1] + (2 * tm.shape[-1],))
    return A, p


def with_tau_max(robot: LeggedRobot, tau_max: Sequence) -> LeggedRobot:
    """The robot with each leg's effort limits replaced: ``tau_max[i]`` ``(n_i,)`` N m."""
    legs = tuple(leg.replace(tau_max=t) for leg, t in zip(robot.legs, tau_max, strict=True))
    return robot.replace(legs=legs)


def _check_jacobians(robot: LeggedRobot, Js) -> None:
    if not is_concrete(Js):
        return
    for leg, J in zip(robot.legs, Js, strict=True):
        norms = np.linalg.norm(np.asarray(J), axis=-2)
        for k in range(leg.n_joints):
            nrm = float(np.min(norms[..., k]))
            if not nrm > 1e-9:
                raise ValueError(
                    f"q: joint {leg.joint_names[k]!r} has a zero Jacobian column at this posture "
                    f"(|J_k| = {nrm:.1e} m/rad: the foot lies on its axis), so its torque row has no "
                    f"direction; move the posture off the singularity"
                )


def actuate(scene: Scene, robot: LeggedRobot, q, *, torque_margin: bool = True, tol: float | None = 1e-6) -> Scene:
    """Any scene with its first ``n_feet`` contacts carried by ``robot``'s legs at posture ``q``.

    Contact ``i`` gets leg ``i``'s ``2 n_i`` torque rows (:func:`torque_rows`)
    after its own rows, whatever its contact model and surface (a terrain
    scene's corner or pole included; a pad's over its force and moment, :func:`wrench_torque_rows`:
    the pad is held rigidly by the leg's last link, so its moment loads the joints too);
    ``torque_margin``: they count in the margin (default) or are hard rows. ``tol`` (m): each such contact must sit
    where the leg puts its foot, relative to the COM at ``q``, to this distance
    (None: not checked); :func:`posture_for` finds the posture that does.

    Raises ``ValueError`` (before any solve) on a posture outside the joint
    limits, NaN, a contact the leg's foot is not at, or a joint whose Jacobian
    column vanishes (its torque does not depend on the foot force, so its row
    has no direction).
    """
    check_posture(robot, q)
    if scene.n_contacts < robot.n_feet:
        raise ValueError(f"scene has {scene.n_contacts} contacts; the robot's {robot.n_feet} legs need one each")
    feet, Js, com = _kinematics(robot, _q(q))
    if tol is not None and is_concrete(scene, feet, com):
        for i, leg in enumerate(robot.legs):
            c = scene.contacts[i]
            miss = float(np.max(np.linalg.norm(np.asarray(c.position) - np.asarray(feet[i] - com), axis=-1)))
            if not miss <= tol:
                raise ValueError(
                    f"scene.contacts[{i}] ({c.name!r}) lies {miss:.2e} m from where the leg puts foot "
                    f"{leg.foot!r} at q (relative to the COM); accepted: {tol:g} m (legs.posture_for finds q)"
                )
    _check_jacobians(robot, Js)
    pads = any(scene.contacts[i].basis_frame == "wrench" for i in range(robot.n_feet))
    Jws = rotational_jacobians(robot, q) if pads else None
    return _with_torque_rows(scene, robot, Js, torque_margin, Jws)


def _with_torque_rows(scene: Scene, robot: LeggedRobot, Js, torque_margin: bool, Jws=None) -> Scene:
    """The scene with leg ``i``'s torque rows after contact ``i``'s own (``Js`` checked by the caller;
    ``Jws`` the rotational Jacobians, needed where a leg carries a pad: its moment loads the joints too)."""
    contacts = list(scene.contacts)
    for i, (leg, J) in enumerate(zip(robot.legs, Js, strict=True)):
        c: Contact = contacts[i]
        if c.basis_frame == "wrench":
            assert Jws is not None
            At, pt = wrench_torque_rows(J, Jws[i], leg.tau_max, c.rotation)
        else:
            At, pt = torque_rows(J, leg.tau_max, c.rotation)
        A0, p0 = jnp.asarray(c.A), jnp.asarray(c.p)
        # Rows and limits broadcast to one batch shape: scenes that differ only in which of them vary
        # (inclines, or torque limits) then share one compilation of the solver.
        batch = jnp.broadcast_shapes(A0.shape[:-2], At.shape[:-2], p0.shape[:-1], pt.shape[:-1])
        A = jnp.concatenate(
            [jnp.broadcast_to(A0, batch + A0.shape[-2:]), jnp.broadcast_to(At, batch + At.shape[-2:])], -2
        )
        p = jnp.concatenate(
            [jnp.broadcast_to(p0, batch + p0.shape[-1:]), jnp.broadcast_to(pt, batch + pt.shape[-1:])], -1
        )
        flags = c.margin_rows + (bool(torque_margin),) * (2 * leg.n_joints)
        contacts[i] = c.replace(A=A, p=p, margin_rows=flags, model=f"{c.model}+torque")
    return scene.replace(contacts=tuple(contacts))


def leg_scene(
    robot: LeggedRobot,
    q,
    limit,
    incline_deg,
    foot_angles_deg,
    *,
    tail: str = "row",
    lateral_internal: bool = True,
    torque_margin: bool = True,
) -> Scene:
    """The scene of a legged robot on one plane at posture ``q``: today's model plus torque rows.

    Each foot carries ``limit``'s rows (the pad's limit surface, foot angle
    phi about the normal) followed by its leg's ``2 n_i`` torque rows
    (:func:`actuate`); contact positions are the feet relative to the COM at
    ``q``, the mass the robot's total (:func:`robot_at`). ``incline_deg`` and
    ``foot_angles_deg`` broadcast as in :func:`gecko_jax.model.scene.from_robot`;
    ``q`` is one posture (no batch axes: stack scenes of several postures).
    Raises as :func:`actuate`.
    """
    check_posture(robot, q)
    feet, Js, com = _kinematics(robot, _q(q))
    _check_jacobians(robot, Js)
    args = (robot, feet, Js, com, limit, incline_deg, foot_angles_deg, tail, lateral_internal, torque_margin)
    # A limit that is not a registered pytree (any object with rows()) cannot enter jit.
    if any(jax.tree_util.tree_leaves(x) == [x] for x in (limit if isinstance(limit, (list, tuple)) else [limit])):
        return _leg_scene(*args)
    return _leg_scene_jit(*args)


def _leg_scene(robot, feet, Js, com, limit, incline_deg, foot_angles_deg, tail, lateral_internal, torque_margin):
    base = from_robot(
        _point_robot(robot, feet, com, tail),
        limit,
        incline_deg,
        foot_angles_deg,
        lateral_internal=lateral_internal,
        tail=tail,
    )
    return _with_torque_rows(base, robot, Js, torque_margin)


# One compilation per leg structure and batch shape, as the kinematics': eagerly, the scene's
# rotations, rows and broadcasts would compile dozens of small programs on a first call
# (docs/actuation.md).
_leg_scene_jit = jax.jit(_leg_scene, static_argnums=(7, 8, 9))


def posture_for(robot: LeggedRobot, positions, q0=None, *, tol: float = 1e-10, max_iter: int = 20) -> tuple:
    """The posture putting each foot at ``positions (n_feet, 3)``, m, **relative to the COM** (a scene's).

    The COM moves with the legs, so the root-frame targets are found by a
    fixed point: ``targets = positions + com(q)``, inverse kinematics, repeat
    until the COM moves by less than ``tol`` m. Raises as
    :func:`inverse_kinematics`, or when the iteration does not settle.
    """
    positions = np.asarray(positions, float)
    q = zero_posture(robot) if q0 is None else q0
    com = np.asarray(center_of_mass(robot, q))
    for _ in range(max_iter):
        q = inverse_kinematics(robot, positions + com, q, tol=tol * 1e-1)
        new = np.asarray(center_of_mass(robot, q))
        if np.linalg.norm(new - com) <= tol:
            return q
        com = new
    raise ValueError(f"positions: the COM did not settle within {tol:g} m in {max_iter} steps")


def joint_torques(robot: LeggedRobot, q, forces_body) -> tuple:
    """``tau_i = J_i^T F_i`` per leg, ``(..., n_i)`` N m, from body-frame contact forces ``(..., n_contacts, 3)``
    (point feet; a pad's moment adds ``J_omega_i^T M_i``, :func:`rotational_jacobians`)."""
    return _torques(jacobians(robot, q), forces_body)


def _torques(Js, forces_body):
    F = jnp.asarray(forces_body)
    return tuple(jnp.einsum("...jk,...j->...k", J, F[..., i, :]) for i, J in enumerate(Js))


def torque_distances(robot: LeggedRobot, q, forces_body) -> tuple:
    """Each joint's distance to its torque limit as a foot force, ``(tau_max - |tau|) / |J_k|`` per leg, N
    (point feet, as :func:`joint_torques`)."""
    Js = jacobians(robot, q)
    return tuple(
        (jnp.asarray(leg.tau_max) - jnp.abs(tau)) / jnp.linalg.norm(J, axis=-2)
        for leg, J, tau in zip(robot.legs, Js, _torques(Js, forces_body), strict=True)
    )


# ----------------------------------------------------------------------------
# Postures.


def check_legged(robot: LeggedRobot) -> None:
    """Raise ``ValueError`` naming the field for a hand-built robot the kinematics cannot take."""
    if not is_concrete(robot):
        return
    if robot.n_feet < 3:
        raise ValueError(f"LeggedRobot.legs must hold at least 3 legs; got {robot.n_feet}")
    bm = np.asarray(robot.body_mass, float)
    if not (bm.shape == () and np.isfinite(bm) and bm > 0):
        raise ValueError(f"LeggedRobot.body_mass must be a finite scalar > 0 kg; got {bm.tolist()}")
    for leg in robot.legs:
        n, key = leg.n_joints, f"leg of foot {leg.foot!r}"
        shapes = dict(
            origin_xyz=(n, 3),
            origin_rot=(n, 3, 3),
            axis=(n, 3),
            foot_xyz=(3,),
            lower=(n,),
            upper=(n,),
            link_mass=(n,),
            link_com=(n, 3),
        )
        for f, shp in shapes.items():
            x = np.asarray(getattr(leg, f), float)
            if x.shape != shp:
                raise ValueError(f"{key}: {f} must have shape {shp}; got {x.shape}")
            if f not in ("lower", "upper") and not np.all(np.isfinite(x)):
                raise ValueError(f"{key}: {f} must be finite (no NaN or inf)")
        tau = np.asarray(leg.tau_max, float)
        if tau.shape[-1:] != (n,) or not np.all(np.isfinite(tau)) or not np.all(tau > 0):
            raise ValueError(f"{key}: tau_max must be finite and > 0 N m, one per joint ({n}); got {tau.tolist()}")
        if not np.allclose(np.linalg.norm(np.asarray(leg.axis, float), axis=-1), 1.0, atol=1e-9):
            raise ValueError(f"{key}: axis must hold unit vectors (to 1e-9)")
        if np.any(np.asarray(leg.link_mass, float) < 0):
            raise ValueError(f"{key}: link_mass must be >= 0 kg")


def check_posture(robot: LeggedRobot, q) -> None:
    """Raise ``ValueError`` naming the joint when ``q`` has the wrong shape, NaN or lies outside a joint's limits."""
    if len(q) != robot.n_feet:
        raise ValueError(f"q needs one posture array per leg ({robot.n_feet}); got {len(q)}")
    if not is_concrete(q, robot):
        return
    check_legged(robot)
    for leg, qi in zip(robot.legs, q, strict=True):
        qi = np.asarray(qi, float)
        if qi.shape[-1:] != (leg.n_joints,):
            raise ValueError(
                f"q for the leg of foot {leg.foot!r} needs {leg.n_joints} joint values; got shape {qi.shape}"
            )
        lo, hi = np.asarray(leg.lower, float), np.asarray(leg.upper, float)
        for k, name in enumerate(leg.joint_names):
            v = qi[..., k]
            if not np.all(np.isfinite(v)):
                raise ValueError(f"q: joint {name!r} must be finite; got {v.tolist()}")
            if np.any(v < lo[k] - 1e-12) or np.any(v > hi[k] + 1e-12):
                raise ValueError(
                    f"q: joint {name!r} = {np.ravel(v).tolist()} lies outside its limits [{lo[k]:g}, {hi[k]:g}]"
                )


def inverse_kinematics(robot: LeggedRobot, targets, q0=None, *, tol: float = 1e-10, max_iter: int = 50) -> tuple:
    """Joint values putting each foot at ``targets (n_feet, 3)`` (root frame, m), by damped Gauss-Newton.

    Starts from ``q0`` (default the zero posture) and keeps the solution
    branch nearest it. Raises ``ValueError`` naming the foot when a target is
    out of reach (residual above ``tol`` m after ``max_iter`` steps) or its
    solution breaks a joint limit.
    """
    targets = np.asarray(targets, float)
    if targets.shape != (robot.n_feet, 3) or not np.all(np.isfinite(targets)):
        raise ValueError(f"targets must be finite with shape ({robot.n_feet}, 3) in m; got shape {targets.shape}")
    q0 = zero_posture(robot) if q0 is None else q0
    out = []
    for i, (leg, qi) in enumerate(zip(robot.legs, q0, strict=True)):
        q = np.asarray(qi, float).copy()
        for _ in range(max_iter):
            p, J = (np.asarray(x) for x in _point_and_jacobian(leg, jnp.asarray(q)))
            r = targets[i] - p
            if np.linalg.norm(r) <= tol:
                break
            # Levenberg damping keeps the step bounded near a stretched-out (singular) leg.
            q = q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(3), r)
        res = np.linalg.norm(targets[i] - np.asarray(_point_and_jacobian(leg, jnp.asarray(q))[0]))
        if not res <= tol:
            raise ValueError(
                f"targets[{i}]: foot {leg.foot!r} cannot reach {targets[i].tolist()} m "
                f"(residual {res:.2e} m after {max_iter} steps)"
            )
        out.append(q)
    check_posture(robot, tuple(out))
    return tuple(out)
