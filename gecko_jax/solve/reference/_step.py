"""The climbing step's references: the max-margin LP and the least-effort QP at one sample (SLSQP, HiGHS' QP)."""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import linprog

from ...model.contact import limit_rows
from ...model.statics import GRAVITY as _G
from ._robot import rot_z

_SWING, _STANCE, _PRELOAD, _RELEASE = 0, 1, 2, 3


def _step_constraints(robot, limit, step, i, lateral_internal):
    feet = np.asarray(step.foot_positions[i], dtype=float)
    n = feet.shape[0]
    tail = None if robot.tail_position is None else np.asarray(robot.tail_position, dtype=float)
    nt = 1 if tail is not None else 0
    nf = 3 * n + nt
    mode = np.asarray(step.mode[i])
    rel = np.asarray(step.release[i], dtype=float)
    pre = np.asarray(step.preload[i], dtype=float)
    phis = np.deg2rad(np.asarray(step.foot_angles_deg[i], dtype=float))
    theta = np.deg2rad(float(step.incline_deg[i]))
    mass = float(robot.mass)
    acc = np.asarray(step.com_accel[i], dtype=float)
    limits = list(limit) if isinstance(limit, (list, tuple)) else [limit] * n
    rows_of = [tuple(np.asarray(a, dtype=float) for a in limit_rows(lim)) for lim in limits]

    A_eq = np.zeros((6, nf))
    for j in range(n):
        for c in range(3):
            e = np.eye(3)[c]
            A_eq[:3, 3 * j + c] = e
            A_eq[3:, 3 * j + c] = np.cross(feet[j], e)
    if tail is not None:
        A_eq[2, 3 * n] = 1.0
        A_eq[3:, 3 * n] = np.cross(tail, [0.0, 0.0, 1.0])
    grav = mass * _G * np.array([0.0, -np.sin(theta), -np.cos(theta)])
    b_eq = np.concatenate([mass * acc - grav, np.zeros(3)])
    extra, extra_b = [], []
    for j in range(n):
        fixed = {}
        if mode[j] == _SWING or (mode[j] == _RELEASE and rel[j] <= 0):
            fixed = {0: 0.0, 1: 0.0, 2: 0.0}
        elif mode[j] == _PRELOAD:
            fixed = {2: pre[j]}
        if not lateral_internal:
            fixed.setdefault(0, 0.0)
        for c, v in fixed.items():
            row = np.zeros(nf)
            row[3 * j + c] = 1.0
            extra.append(row)
            extra_b.append(v)
    if extra:
        A_eq = np.vstack([A_eq, extra])
        b_eq = np.concatenate([b_eq, extra_b])

    margin_rows, margin_rhs, hard_rows, hard_rhs = [], [], [], []
    for j in range(n):
        R = rot_z(phis[j])
        if mode[j] in (_STANCE, _PRELOAD):
            for a, p in zip(*rows_of[j], strict=False):
                nrm = np.linalg.norm(a)
                row = np.zeros(nf)
                row[3 * j : 3 * j + 3] = (R @ a) / nrm
                margin_rows.append(row)
                margin_rhs.append(p / nrm)
        elif mode[j] == _RELEASE and rel[j] > 0:
            for a, p in zip(*rows_of[j], strict=False):
                row = np.zeros(nf)
                row[3 * j : 3 * j + 3] = R @ a
                hard_rows.append(row)
                hard_rhs.append(rel[j] * p)
            row = np.zeros(nf)
            row[3 * j + 2] = -1.0
            hard_rows.append(row)
            hard_rhs.append(-rel[j] * float(step.release_cap))
    if tail is not None:
        row = np.zeros(nf)
        row[3 * n] = 1.0
        margin_rows.append(row)
        margin_rhs.append(0.0)
    Q = np.zeros(nf)
    for j in range(n):
        Q[3 * j : 3 * j + 2] = 1.0

    def as_arr(rows):
        return np.array(rows).reshape(-1, nf)

    return dict(
        n=n,
        nf=nf,
        A_eq=A_eq,
        b_eq=b_eq,
        M=as_arr(margin_rows),
        m=np.array(margin_rhs),
        H=as_arr(hard_rows),
        h=np.array(hard_rhs),
        Q=Q,
    )


def lp_step_margin(robot, limit, step, i, *, lateral_internal=True):
    """Exact max margin (N) of sample ``i`` of a :class:`gecko_jax.analyses.gait.Step`, by HiGHS.

    Returns ``(margin, forces_body (n, 3), tail_force)``; ``nan`` if HiGHS is not optimal.
    """
    c = _step_constraints(robot, limit, step, i, lateral_internal)
    nf = c["nf"]
    # Variables (f, d): margin rows  d - M f <= -m; release rows  -H f <= -h.
    A_ub = np.vstack(
        [np.hstack([-c["M"], np.ones((len(c["m"]), 1))]), np.hstack([-c["H"], np.zeros((len(c["h"]), 1))])]
    )
    b_ub = np.concatenate([-c["m"], -c["h"]])
    A_eq = np.hstack([c["A_eq"], np.zeros((len(c["b_eq"]), 1))])
    cost = np.zeros(nf + 1)
    cost[-1] = -1.0
    res = linprog(
        cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=c["b_eq"], bounds=[(None, None)] * (nf + 1), method="highs"
    )
    if res.status != 0:
        return np.nan, np.full((c["n"], 3), np.nan), np.nan
    x = res.x
    return float(x[-1]), x[: 3 * c["n"]].reshape(-1, 3), float(x[3 * c["n"]]) if nf > 3 * c["n"] else 0.0


def qp_step_effort(robot, limit, step, i, floor, *, lateral_internal=True, x0=None):
    """Least effort (N^2) of sample ``i`` with margin >= ``floor`` (N), by scipy's
    ``minimize(method="trust-constr")`` from the HiGHS max-margin forces.

    Returns ``(effort, forces_body (n, 3), result)``; ``effort`` is ``nan`` if the
    result violates a constraint by more than 1e-7 (an unreachable floor).
    """
    from scipy.optimize import LinearConstraint, minimize

    c = _step_constraints(robot, limit, step, i, lateral_internal)
    if x0 is None:
        _, fb, tail = lp_step_margin(robot, limit, step, i, lateral_internal=lateral_internal)
        x0 = np.concatenate([fb.reshape(-1), [tail] if c["nf"] > 3 * c["n"] else []])
    Q = c["Q"]
    cons = [LinearConstraint(c["A_eq"], c["b_eq"], c["b_eq"]), LinearConstraint(c["M"], c["m"] + floor, np.inf)]
    if len(c["h"]):
        cons.append(LinearConstraint(c["H"], c["h"], np.inf))
    with warnings.catch_warnings():
        # Fore-aft mode's equalities are redundant by construction (f_x = 0 and the X
        # force balance); trust-constr warns and factors them by SVD, as asked.
        warnings.filterwarnings("ignore", message="Singular Jacobian matrix")
        res = minimize(
            lambda x: float(np.sum(Q * x * x)),
            x0,
            jac=lambda x: 2 * Q * x,
            hess=lambda x: np.diag(2 * Q),
            method="trust-constr",
            constraints=cons,
            options=dict(
                gtol=1e-12, xtol=1e-14, barrier_tol=1e-12, maxiter=20000, factorization_method="SVDFactorization"
            ),
        )
    x = res.x
    # An infeasible floor leaves trust-constr at a point that violates it: report nan.
    viol = max(
        float(np.max(np.abs(c["A_eq"] @ x - c["b_eq"]))),
        float(np.max(c["m"] + floor - c["M"] @ x)),
        float(np.max(c["h"] - c["H"] @ x)) if len(c["h"]) else 0.0,
    )
    effort = float(res.fun) if viol <= 1e-7 else np.nan
    return effort, x[: 3 * c["n"]].reshape(-1, 3), res


def highs_qp_step_effort(robot, limit, step, i, floor, *, lateral_internal=True, tol=1e-10):
    """Least effort (N^2) of sample ``i`` with margin >= ``floor`` (N), by HiGHS' QP solver
    (``highspy``: an active-set method on the convex QP, to primal and dual feasibility ``tol``).

    The same QP as :func:`qp_step_effort` (``min sum Q f^2`` over the body-frame forces subject to
    equilibrium, every margin row ``>= floor`` and the release rows), solved exactly where
    trust-constr's barrier can stall at its iteration cap (docs/step.md).
    Returns ``(effort, forces_body (n, 3), status)``: ``effort`` is ``nan`` unless HiGHS reports
    the model ``Optimal`` (``status``, its model status string, says why).
    """
    import highspy

    c = _step_constraints(robot, limit, step, i, lateral_internal)
    Q = np.asarray(c["Q"], float)
    n = Q.size
    blocks = [(c["A_eq"], c["b_eq"], c["b_eq"]), (c["M"], c["m"] + floor, np.full(len(c["m"]), np.inf))]
    if len(c["h"]):
        blocks.append((c["H"], c["h"], np.full(len(c["h"]), np.inf)))
    A = np.vstack([b[0] for b in blocks])
    # Column-wise sparse storage (HiGHS' kColwise) of the dense rows.
    rows = [np.nonzero(A[:, j])[0] for j in range(n)]
    start = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int32)
    index = np.concatenate(rows).astype(np.int32)
    value = np.concatenate([A[r, j] for j, r in enumerate(rows)]).astype(np.float64)
    inf = highspy.kHighsInf
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n, A.shape[0]
    lp.col_cost_ = np.zeros(n)
    lp.col_lower_, lp.col_upper_ = np.full(n, -inf), np.full(n, inf)
    lp.row_lower_ = np.concatenate([b[1] for b in blocks])
    lp.row_upper_ = np.minimum(np.concatenate([b[2] for b in blocks]), inf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = start, index, value
    hessian = highspy.HighsHessian()
    hessian.dim_, hessian.format_ = n, highspy.HessianFormat.kTriangular
    hessian.start_ = np.arange(n + 1, dtype=np.int32)
    hessian.index_ = np.arange(n, dtype=np.int32)
    hessian.value_ = 2.0 * Q
    model = highspy.HighsModel()
    model.lp_, model.hessian_ = lp, hessian
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("primal_feasibility_tolerance", tol)
    h.setOptionValue("dual_feasibility_tolerance", tol)
    h.passModel(model)
    h.run()
    status = h.modelStatusToString(h.getModelStatus())
    x = np.asarray(h.getSolution().col_value, float)
    if status != "Optimal":
        return np.nan, np.full((c["n"], 3), np.nan), status
    return float(np.sum(Q * x * x)), x[: 3 * c["n"]].reshape(-1, 3), status
