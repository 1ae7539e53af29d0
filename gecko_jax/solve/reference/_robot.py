"""The margin LP of a robot on one plane (today's model), by HiGHS: :func:`lp_solve`, :func:`lp_margin`."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import linprog

from ...model.contact import limit_rows
from ...model.statics import GRAVITY as _G
from ...model.validation import check_limit, check_problem, check_robot, flatten_problem


@dataclasses.dataclass(frozen=True)
class LPSolution:
    """One exact solve.

    Attributes:
        margin: d*, N (``nan`` if HiGHS did not report optimal).
        forces_body: ``(n_feet, 3)`` optimal foot forces, body frame, N.
        forces_foot: ``(n_feet, 3)`` the same as (F_L, F_T, F_N), N.
        tail_force: tail normal force, N.
        status: scipy's status (0 = optimal) and ``message``.
        eq_marginals: ``(6,)`` (+ feet rows in fore-aft mode) HiGHS duals of
            the equalities, d(-d*)/d b_eq.
        ineq_marginals: ``(m,)`` duals of the rows ``d - (a_i C - p_i)/|a_i| <= 0``,
            d(-d*)/d b_ub, ordered foot by foot then the tail.
    """

    margin: float
    forces_body: np.ndarray
    forces_foot: np.ndarray
    tail_force: float
    status: int
    message: str
    eq_marginals: np.ndarray
    ineq_marginals: np.ndarray


def rot_z(phi):
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def lp_solve(
    robot, adhesion, incline_deg, foot_angles_deg, *, lateral_internal=True, validate=True, feasibility_tol=None
) -> LPSolution:
    """Solve one margin LP exactly. ``incline_deg`` scalar, ``foot_angles_deg`` ``(n_feet,)``.

    ``feasibility_tol``: HiGHS's primal and dual feasibility tolerances (None: HiGHS's own
    1e-7, whose optimal point may violate a row by up to about that much and move d* by
    up to ~1e-9 N on this LP; 1e-10 puts it on the exact vertex to rounding)."""
    if validate:
        check_robot(robot, lateral_internal)
        check_limit(adhesion)
        check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    feet = np.asarray(robot.foot_positions, dtype=float)
    n = feet.shape[0]
    tail = None if robot.tail_position is None else np.asarray(robot.tail_position, dtype=float)
    mass = float(robot.mass)
    theta = np.deg2rad(float(incline_deg))
    phis = np.deg2rad(np.asarray(foot_angles_deg, dtype=float).reshape(n))
    A_f, p_f = (np.asarray(a, dtype=float) for a in limit_rows(adhesion))
    nt = 1 if tail is not None else 0
    nv = 3 * n + nt + 1  # forces, tail, d
    idx_d = nv - 1

    # Equilibrium: sum f + F_g = 0 and sum r x f = 0.
    A_eq = np.zeros((6, nv))
    for i in range(n):
        r = feet[i]
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1.0
            A_eq[:3, 3 * i + j] = e
            A_eq[3:, 3 * i + j] = np.cross(r, e)
    if tail is not None:
        A_eq[2, 3 * n] = 1.0
        A_eq[3:, 3 * n] = np.cross(tail, [0.0, 0.0, 1.0])
    grav = mass * _G * np.array([0.0, -np.sin(theta), -np.cos(theta)])
    b_eq = np.concatenate([-grav, np.zeros(3)])
    if not lateral_internal:
        extra = np.zeros((n, nv))
        for i in range(n):
            extra[i, 3 * i] = 1.0
        A_eq = np.vstack([A_eq, extra])
        b_eq = np.concatenate([b_eq, np.zeros(n)])

    rows, rhs = [], []
    for i in range(n):
        R = rot_z(phis[i])
        for a, p in zip(A_f, p_f, strict=False):
            nrm = np.linalg.norm(a)
            row = np.zeros(nv)
            row[3 * i : 3 * i + 3] = -(R @ a) / nrm
            row[idx_d] = 1.0
            rows.append(row)
            rhs.append(-p / nrm)
    if tail is not None:
        row = np.zeros(nv)
        row[3 * n] = -1.0
        # A support tail's F_N >= 0 is a hard row (no d in it).
        row[idx_d] = 1.0 if robot.tail_formulation == "row" else 0.0
        rows.append(row)
        rhs.append(0.0)
    c = np.zeros(nv)
    c[idx_d] = -1.0
    res = linprog(
        c,
        A_ub=np.array(rows),
        b_ub=np.array(rhs),
        A_eq=A_eq,
        b_eq=b_eq,
        bounds=[(None, None)] * nv,
        method="highs",
        options=None
        if feasibility_tol is None
        else {"primal_feasibility_tolerance": feasibility_tol, "dual_feasibility_tolerance": feasibility_tol},
    )
    if res.status != 0:
        nanv = np.full(3, np.nan)
        return LPSolution(
            np.nan,
            np.tile(nanv, (n, 1)),
            np.tile(nanv, (n, 1)),
            np.nan,
            int(res.status),
            str(res.message),
            np.full(len(b_eq), np.nan),
            np.full(len(rhs), np.nan),
        )
    x = res.x
    fb = x[: 3 * n].reshape(n, 3)
    ff = np.stack([rot_z(phis[i]).T @ fb[i] for i in range(n)])
    return LPSolution(
        margin=float(x[idx_d]),
        forces_body=fb,
        forces_foot=ff,
        tail_force=float(x[3 * n]) if tail is not None else 0.0,
        status=int(res.status),
        message=str(res.message),
        eq_marginals=np.asarray(res.eqlin.marginals),
        ineq_marginals=np.asarray(res.ineqlin.marginals),
    )


def lp_margin(
    robot, adhesion, incline_deg, foot_angles_deg, *, lateral_internal=True, feasibility_tol=None
) -> np.ndarray:
    """Exact margin d* (N), looping HiGHS over the broadcast batch shape.

    ``incline_deg`` ``(...)`` and ``foot_angles_deg`` ``(..., n_feet)`` in
    degrees broadcast as in :func:`gecko_jax.margin`. Entries where HiGHS
    does not report optimality are ``nan``. ``feasibility_tol`` as in :func:`lp_solve`.
    """
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    inc, ang, batch = flatten_problem(incline_deg, foot_angles_deg)
    out = np.array(
        [
            lp_solve(
                robot,
                adhesion,
                inc[i],
                ang[i],
                lateral_internal=lateral_internal,
                validate=False,
                feasibility_tol=feasibility_tol,
            ).margin
            for i in range(inc.shape[0])
        ]
    )
    return out.reshape(batch)
