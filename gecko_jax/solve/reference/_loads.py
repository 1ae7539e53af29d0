"""The load LP by HiGHS: support functions and capacities, the wrenches written out."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import linprog

from ._scene import scene_constraints, scene_unknowns


@dataclasses.dataclass(frozen=True)
class LoadLP:
    """One exact load LP: ``value`` (``nan`` unless optimal), the load scalars ``y``, HiGHS' ``status``."""

    value: float
    y: np.ndarray
    status: int
    message: str


def load_polytope(scene, wrench, floor=0.0):
    """The load LP's polyhedron over ``x = (f_1 .. f_n body frame, y_1 .. y_k)`` (a wrench contact's
    ``f_j`` its force and moment, :func:`scene_constraints`) in the standard form of
    HiGHS and of projection tools (pypoman): ``A_ub x <= b_ub``, ``A_eq x = b_eq``.

    The contacts balance gravity plus ``sum_j y_j wrench[j]`` (6-vectors: the wrench the contacts must
    add per unit ``y_j``); every margin row ``>= floor``, hard rows ``>= 0``.
    """
    nF = scene_unknowns(scene)
    nv = nF + len(wrench)
    A_eq, b_eq, A_ub, b_ub = scene_constraints(scene, nv, None, floor)
    for j, w in enumerate(wrench):
        A_eq[:6, nF + j] = -np.asarray(w, float)
    return A_ub, b_ub, A_eq, b_eq


def com_wrench(scene, plane):
    """The two wrenches of a COM shift along the plane's axes (per m): ``(0, e_j x F)``, ``F = -mass g``.

    Moving the COM to ``c`` keeps the contacts' total force ``F`` and asks them for the moment
    ``c x F`` about the old COM (no moment about ``c``).
    """
    F = -float(scene.mass) * float(scene.gravity_magnitude) * np.asarray(scene.gravity, float)
    F = F + np.asarray(scene.inertial, float)[:3]  # the inertial force acts at the COM too
    P = np.asarray(plane, float)
    return [np.concatenate([np.zeros(3), np.cross(P[j], F)]) for j in range(2)]


def lp_load(scene, wrench, objective, bounds, floor=0.0) -> LoadLP:
    """``max objective . y`` over :func:`load_polytope` with ``bounds`` on ``y`` (``[(lo, hi), ...]``,
    ``None`` for none): HiGHS on the load LP, the wrenches (6-vectors per unit ``y_j``) as given."""
    n = scene_unknowns(scene)
    A_ub, b_ub, A_eq, b_eq = load_polytope(scene, wrench, floor)
    cost = np.zeros(A_ub.shape[1])
    cost[n:] = -np.asarray(objective, float)
    res = linprog(
        cost,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=A_eq,
        b_eq=b_eq,
        bounds=[(None, None)] * n + list(bounds),
        method="highs",
    )
    if res.status != 0:
        return LoadLP(np.nan, np.full(len(objective), np.nan), int(res.status), str(res.message))
    return LoadLP(float(-res.fun), res.x[n:], int(res.status), str(res.message))


def lp_support(scene, direction, plane, box, floor=0.0) -> LoadLP:
    """Support function ``max u . y`` of ``{COM y_1 e1 + y_2 e2 in box : margin >= floor}`` (HiGHS)."""
    wrench = com_wrench(scene, plane)
    u = np.asarray(direction, float)
    u = u / np.linalg.norm(u)
    return lp_load(scene, wrench, u, [(box[0], box[1]), (box[2], box[3])], floor)


def lp_capacity(scene, kind, *, direction=None, point=None, floor=0.0, cap=None) -> LoadLP:
    """The largest tool force (N), payload (kg) or COM acceleration (m/s^2) that keeps every margin row
    ``>= floor`` (HiGHS; conventions of :func:`gecko_jax.analyses.capacity.capacity`); ``cap`` bounds the value."""
    g = np.asarray(scene.gravity, float)
    if kind == "payload":
        f = -float(scene.gravity_magnitude) * g
        w = np.concatenate([f, np.cross(np.asarray(point, float), f)])
    else:
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        if kind == "force":
            w = np.concatenate([d, np.cross(np.asarray(point, float), d)])
        else:
            w = np.concatenate([float(scene.mass) * d, np.zeros(3)])
    return lp_load(scene, [w], [1.0], [(None, cap)], floor)
