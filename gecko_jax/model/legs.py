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

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._chains import (
    Leg,
    LeggedRobot,
    as_posture,
    center_of_mass,
    chains,
    check_legged,
    check_posture,
    foot_positions,
    inverse_kinematics,
    jacobians,
    leg_kinematics,
    point_robot,
    posture_for,
    robot_at,
    rotational_jacobians,
    total_mass,
    zero_posture,
)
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
    feet, Js, com = chains(robot, as_posture(q))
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
    feet, Js, com = chains(robot, as_posture(q))
    _check_jacobians(robot, Js)
    args = (robot, feet, Js, com, limit, incline_deg, foot_angles_deg, tail, lateral_internal, torque_margin)
    # A limit that is not a registered pytree (any object with rows()) cannot enter jit.
    if any(jax.tree_util.tree_leaves(x) == [x] for x in (limit if isinstance(limit, (list, tuple)) else [limit])):
        return _leg_scene(*args)
    return _leg_scene_jit(*args)


def _leg_scene(robot, feet, Js, com, limit, incline_deg, foot_angles_deg, tail, lateral_internal, torque_margin):
    base = from_robot(
        point_robot(robot, feet, com, tail),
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
