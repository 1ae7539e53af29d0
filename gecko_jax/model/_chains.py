"""Serial chains from the body to the feet: :class:`Leg`, :class:`LeggedRobot`, their kinematics,
Jacobians, postures and checks (re-exported by :mod:`gecko_jax.model.legs`, which adds the torque rows).

Frames and units as in :mod:`gecko_jax.model.legs`: the root frame is the URDF's root link (x lateral,
y fore-aft towards the head, z the surface normal away from it); lengths m, masses kg, revolute joints
rad, prismatic joints m. A posture is one array per leg, ``q[i]: (..., n_i)``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._typing import Leaf
from ..numerics.pytree import as_leaf, pytree_dataclass
from .validation import is_concrete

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
    return _rotational_jacobians(robot, as_posture(q))


def _one_pass(robot: LeggedRobot, q):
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
chains = jax.jit(_one_pass)


def as_posture(q):
    return tuple(jnp.asarray(x) for x in q)


def foot_positions(robot: LeggedRobot, q) -> jax.Array:
    """``(..., n_feet, 3)`` foot points in the root frame, m."""
    return chains(robot, as_posture(q))[0]


def jacobians(robot: LeggedRobot, q) -> tuple:
    """One ``(..., 3, n_i)`` Jacobian per leg, ``d p_foot / d q`` in the root (= body) axes, m/rad (m/m)."""
    return chains(robot, as_posture(q))[1]


def total_mass(robot: LeggedRobot):
    """kg: the body's and every leg link's mass."""
    return robot.body_mass + sum(jnp.sum(jnp.asarray(leg.link_mass)) for leg in robot.legs)


def center_of_mass(robot: LeggedRobot, q) -> jax.Array:
    """``(..., 3)`` the whole robot's COM in the root frame at posture ``q``, m."""
    return chains(robot, as_posture(q))[2]


def robot_at(robot: LeggedRobot, q, tail: str = "row"):
    """The point-contact :class:`gecko_jax.Robot` of the legs at posture ``q``: feet and tail relative
    to the COM, the total mass (``tail``: its ``tail_formulation``)."""
    feet, _, com = chains(robot, as_posture(q))
    return point_robot(robot, feet, com, tail)


def point_robot(robot: LeggedRobot, feet, com, tail: str):
    from .robot import Robot

    tail_p = None if robot.tail_position is None else jnp.asarray(robot.tail_position) - com
    return Robot(feet - com, total_mass(robot), tail_p, tail)


# ----------------------------------------------------------------------------
# Postures.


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
