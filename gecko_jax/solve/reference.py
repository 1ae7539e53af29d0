"""Exact reference: the margin LP solved with scipy's HiGHS (``linprog(method="highs")``).

Built independently of :mod:`gecko_jax.model.statics` and the JAX solver: plain
numpy, all three force components per foot kept as unknowns, and fore-aft-only
actuation imposed as explicit equalities ``f_x = 0`` (HiGHS' presolve deals
with the redundant X force balance this creates).
"""

from __future__ import annotations

import dataclasses
import typing
import warnings

import numpy as np
from scipy.optimize import linprog

from ..model.contact import limit_rows
from ..model.statics import GRAVITY as _G
from ..model.validation import check_limit, check_problem, check_robot, flatten_problem

__all__ = [
    "LPSolution",
    "SceneLP",
    "lp_solve",
    "lp_margin",
    "lp_scene",
    "lp_scene_margin",
    "torque_body_rows",
    "strip_torque_rows",
    "lp_actuated_scene",
    "TorqueLP",
    "lp_min_torques",
    "lp_step_margin",
    "qp_step_effort",
    "highs_qp_step_effort",
    "LoadLP",
    "lp_support",
    "lp_load",
    "lp_capacity",
    "load_polytope",
    "com_wrench",
]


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


def _rot(phi):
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
        R = _rot(phis[i])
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
    ff = np.stack([_rot(phis[i]).T @ fb[i] for i in range(n)])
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


# ----------------------------------------------------------------------------
# Scenes (gecko_jax.model.scene), built here from the scene's plain arrays: all three
# body-frame force components per contact, the force basis imposed as explicit
# equalities (the force has no component outside its span), every row written
# out in the body frame.


@dataclasses.dataclass(frozen=True)
class SceneLP:
    """One exact scene solve: ``margin`` d* (N, ``nan`` unless optimal), ``forces`` ``(n, 3)``
    in each contact's frame (N), HiGHS' ``status`` and ``message``."""

    margin: float
    forces: np.ndarray
    status: int
    message: str


def lp_scene(scene, body_rows=None) -> SceneLP:
    """Solve one (unbatched) scene's margin LP exactly: margin rows ``>= d``, hard rows ``>= 0``.

    ``body_rows``: optional ``{contact index: (G (k, 3), h (k,))}``, more margin
    rows ``G F <= h`` on that contact's body-frame force, each at distance
    ``(h_i - g_i . F) / |g_i| >= d`` (N): joint-torque limits written from the
    mechanics (:func:`torque_body_rows`) rather than from a scene's rows.
    """
    from ..model.validation import check_scene

    check_scene(scene)
    cs = scene.contacts
    n = len(cs)
    nv = 3 * n + 1
    idx_d = nv - 1
    A_eq, b_eq, A_ub, b_ub = _scene_constraints(scene, nv, idx_d)
    if body_rows:
        extra, extra_rhs = _body_rows(body_rows, n, nv, idx_d)
        A_ub, b_ub = np.vstack([A_ub, extra]), np.concatenate([b_ub, extra_rhs])
    cost = np.zeros(nv)
    cost[idx_d] = -1.0
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=[(None, None)] * nv, method="highs")
    if res.status != 0:
        return SceneLP(np.nan, np.full((n, 3), np.nan), int(res.status), str(res.message))
    fb = res.x[: 3 * n].reshape(n, 3)
    fc = np.stack([np.asarray(c.rotation, float).T @ fb[j] for j, c in enumerate(cs)])
    return SceneLP(float(res.x[idx_d]), fc, int(res.status), str(res.message))


def _scene_constraints(scene, nv, idx_d=None, floor=0.0):
    """A scene's LP over body-frame forces (3 per contact, first in ``nv`` variables), in HiGHS' form.

    ``A_eq x = b_eq``: the six wrench rows, then each contact's force held in
    its basis' span. ``A_ub x <= b_ub``: every limit row's distance ``>= d``
    (``x[idx_d]``) on a margin row, ``>= floor`` on a margin row when
    ``idx_d`` is None, ``>= 0`` on a hard row.
    """
    cs = scene.contacts
    A_eq, b_eq = np.zeros((6, nv)), np.zeros(6)
    for j, c in enumerate(cs):
        r = np.asarray(c.position, float)
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            A_eq[:3, 3 * j + k] = e
            A_eq[3:, 3 * j + k] = np.cross(r, e)
    b_eq[:3] = -float(scene.mass) * float(scene.gravity_magnitude) * np.asarray(scene.gravity, float)
    b_eq += np.asarray(scene.inertial, float)
    eqs, eq_rhs = [A_eq], [b_eq]
    rows, rhs = [], []
    for j, c in enumerate(cs):
        R = np.asarray(c.rotation, float)
        basis = np.asarray(c.basis, float)
        span = basis if c.basis_frame == "body" else R @ basis
        # The force lies in the span: it is orthogonal to the span's complement.
        U, S, _ = np.linalg.svd(span, full_matrices=True)
        perp = U[:, span.shape[1] :]
        for v in perp.T:
            row = np.zeros(nv)
            row[3 * j : 3 * j + 3] = v
            eqs.append(row[None])
            eq_rhs.append(np.zeros(1))
        for a, p, flag in zip(np.asarray(c.A, float), np.asarray(c.p, float), c.margin_rows, strict=False):
            nrm = np.linalg.norm(a)
            row = np.zeros(nv)
            row[3 * j : 3 * j + 3] = -(R @ a) / nrm
            if idx_d is not None:
                row[idx_d] = 1.0 if flag else 0.0
            rows.append(row)
            rhs.append(-p / nrm - (floor if (flag and idx_d is None) else 0.0))
    return np.vstack(eqs), np.concatenate(eq_rhs), np.array(rows), np.array(rhs)


def torque_body_rows(J, tau_max):
    """``(G, h)`` of ``|J_k . F| <= tau_max_k`` for every column ``k`` of a foot's Jacobian ``J (3, n)``.

    ``tau_k = J_k . F`` is the torque the contact force ``F`` (body frame, N)
    puts on joint ``k`` (virtual work: ``J`` maps joint rates to the foot's
    velocity). Returns ``G (2n, 3)`` (``J_k^T`` then ``-J_k^T``) and ``h (2n,)``.
    """
    J = np.asarray(J, float)
    t = np.asarray(tau_max, float)
    return np.vstack([J.T, -J.T]), np.concatenate([t, t])


def _body_rows(body_rows, n, nv, idx_d):
    """Rows ``d - (h_i - g_i . F) / |g_i| <= 0`` of :func:`lp_scene`'s ``body_rows``, in HiGHS' form."""
    rows, rhs = [], []
    for j, (G, h) in body_rows.items():
        if not 0 <= int(j) < n:
            raise ValueError(f"body_rows: contact {j} does not exist; the scene has {n} contacts")
        for g, hi in zip(np.asarray(G, float), np.asarray(h, float), strict=True):
            nrm = np.linalg.norm(g)
            row = np.zeros(nv)
            row[3 * int(j) : 3 * int(j) + 3] = g / nrm
            row[idx_d] = 1.0
            rows.append(row)
            rhs.append(hi / nrm)
    return np.array(rows), np.array(rhs)


def strip_torque_rows(scene, n_joints):
    """The scene without the torque rows :func:`~gecko_jax.model.legs.actuate` put last on contacts
    ``0 .. len(n_joints)-1``.

    ``n_joints``: each leg's joint count (``2 n_i`` rows dropped from contact ``i``).
    """
    cs = list(scene.contacts)
    for i, n in enumerate(n_joints):
        c, k = cs[i], cs[i].n_rows - 2 * int(n)
        if k < 1:
            raise ValueError(f"contact {i} ({c.name!r}) has {c.n_rows} rows: fewer than its {n} joints' 2 each + 1")
        cs[i] = c.replace(A=np.asarray(c.A)[..., :k, :], p=np.asarray(c.p)[..., :k], margin_rows=c.margin_rows[:k])
    return scene.replace(contacts=tuple(cs))


def lp_actuated_scene(scene, jacobians, tau_max) -> SceneLP:
    """HiGHS' margin of one legged scene, its torque rows rebuilt from the mechanics.

    The scene's own torque rows (as :func:`gecko_jax.model.legs.actuate` writes them) are dropped and
    ``|J_k . F| <= tau_max_k`` is added from each leg's ``jacobians[i] (3, n_i)`` and ``tau_max[i]``
    on contact ``i`` (:func:`torque_body_rows`), so the reference shares no row with the solver's scene.
    """
    Js = [np.asarray(J, float) for J in jacobians]
    rows = {i: torque_body_rows(J, t) for i, (J, t) in enumerate(zip(Js, tau_max, strict=True))}
    return lp_scene(strip_torque_rows(scene, [J.shape[1] for J in Js]), body_rows=rows)


@dataclasses.dataclass(frozen=True)
class TorqueLP:
    """The least weighted torque budget of :func:`lp_min_torques`.

    Attributes:
        tau_max: ``(n_joints,)`` N m, the joints in the order of ``jacobians``' columns, leg by leg.
        budget: ``weights . tau_max``.
        status, message: scipy's (0 = optimal).
    """

    tau_max: np.ndarray
    budget: float
    status: int
    message: str


def lp_min_torques(scenes, jacobians, weights, floor) -> TorqueLP:
    """The smallest ``weights . tau_max`` whose torque rows keep every scene's margin ``>= floor`` (one LP).

    ``scenes``: unbatched scenes (the pads' and tail's rows, no torque rows),
    one per load case, the same legged robot in each; ``jacobians``: one
    ``(3, n_i)`` per leg, leg ``i`` carrying contact ``i``; ``weights``
    ``(sum n_i,)`` (e.g. motor mass per N m). The margin is concave in the
    limits, so this LP is the design problem's global optimum: every scene
    has its own forces, all share ``tau_max >= 0``; every margin row keeps
    ``>= floor`` N and every torque row ``(tau_k -+ J_k . F) / |J_k| >= floor``.
    """
    Js = [np.asarray(J, float) for J in jacobians]
    nj = sum(J.shape[1] for J in Js)
    w = np.asarray(weights, float)
    if w.shape != (nj,):
        raise ValueError(f"weights needs one weight per joint ({nj}); got shape {w.shape}")
    nF = sum(3 * len(s.contacts) for s in scenes)
    nv = nF + nj
    eqs, eq_rhs, ubs, ub_rhs = [], [], [], []
    col = 0
    for s in scenes:
        nc = len(s.contacts)
        A_eq, b_eq, A_ub, b_ub = _scene_constraints(s, 3 * nc, None, floor)
        for M, rhs, dest, dest_rhs in ((A_eq, b_eq, eqs, eq_rhs), (A_ub, b_ub, ubs, ub_rhs)):
            out = np.zeros((M.shape[0], nv))
            out[:, col : col + 3 * nc] = M  # this scene's forces; the shared limits are the last nj columns
            dest.append(out)
            dest_rhs.append(rhs)
        off = nF
        for i, J in enumerate(Js):
            # +-J_k . F - tau_k <= -floor |J_k|: the rows of torque_body_rows with tau_max a variable.
            G, _ = torque_body_rows(J, np.zeros(J.shape[1]))
            T = np.zeros((G.shape[0], nv))
            T[:, col + 3 * i : col + 3 * i + 3] = G
            T[np.arange(G.shape[0]), off + np.tile(np.arange(J.shape[1]), 2)] = -1.0
            ubs.append(T)
            ub_rhs.append(-floor * np.linalg.norm(G, axis=1))
            off += J.shape[1]
        col += 3 * nc
    cost = np.concatenate([np.zeros(nF), w])
    bounds = [(None, None)] * nF + [(0.0, None)] * nj
    res = linprog(
        cost,
        A_ub=np.vstack(ubs),
        b_ub=np.concatenate(ub_rhs),
        A_eq=np.vstack(eqs),
        b_eq=np.concatenate(eq_rhs),
        bounds=bounds,
        method="highs",
    )
    if res.status != 0:
        return TorqueLP(np.full(nj, np.nan), np.nan, int(res.status), str(res.message))
    tau = np.asarray(res.x[nF:])
    return TorqueLP(tau, float(w @ tau), 0, str(res.message))


def lp_scene_margin(scene) -> np.ndarray:
    """Exact margins (N) of a batched scene, looping HiGHS over its batch (``nan`` where not optimal)."""
    from ..model.scene import batch_shape, broadcast_flat, take

    batch = batch_shape(scene)
    flat = broadcast_flat(scene, batch, np.float64)
    size = int(np.prod(batch, dtype=int))

    import jax

    out = np.array([lp_scene(jax.tree_util.tree_map(np.asarray, take(flat, i))).margin for i in range(size)])
    return out.reshape(batch)


# ----------------------------------------------------------------------------
# One sample of a climbing step (gecko_jax.analyses.gait), built here independently of
# gait's switchable-row barrier: plain numpy, all three force components per
# foot, every condition an explicit equality or inequality.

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
        R = _rot(phis[j])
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


# ----------------------------------------------------------------------------
# Load LPs (gecko_jax.analyses.regions), built here from the scene's fields and the
# mechanics directly: body-frame forces, the load's wrench written out.


@dataclasses.dataclass(frozen=True)
class LoadLP:
    """One exact load LP: ``value`` (``nan`` unless optimal), the load scalars ``y``, HiGHS' ``status``."""

    value: float
    y: np.ndarray
    status: int
    message: str


def load_polytope(scene, wrench, floor=0.0):
    """The load LP's polyhedron over ``x = (f_1 .. f_n body frame, y_1 .. y_k)`` in the standard form of
    HiGHS and of projection tools (pypoman): ``A_ub x <= b_ub``, ``A_eq x = b_eq``.

    The contacts balance gravity plus ``sum_j y_j wrench[j]`` (6-vectors: the wrench the contacts must
    add per unit ``y_j``); every margin row ``>= floor``, hard rows ``>= 0``.
    """
    n = len(scene.contacts)
    nv = 3 * n + len(wrench)
    A_eq, b_eq, A_ub, b_ub = _scene_constraints(scene, nv, None, floor)
    for j, w in enumerate(wrench):
        A_eq[:6, 3 * n + j] = -np.asarray(w, float)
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
    n = len(scene.contacts)
    A_ub, b_ub, A_eq, b_eq = load_polytope(scene, wrench, floor)
    cost = np.zeros(A_ub.shape[1])
    cost[3 * n :] = -np.asarray(objective, float)
    res = linprog(
        cost,
        A_ub=A_ub,
        b_ub=b_ub,
        A_eq=A_eq,
        b_eq=b_eq,
        bounds=[(None, None)] * (3 * n) + list(bounds),
        method="highs",
    )
    if res.status != 0:
        return LoadLP(np.nan, np.full(len(objective), np.nan), int(res.status), str(res.message))
    return LoadLP(float(-res.fun), res.x[3 * n :], int(res.status), str(res.message))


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


# ----------------------------------------------------------------------------
# The committed hold probability (gecko_jax.analyses.committed): its exact value at given forces,
# scipy's SLSQP, and cvxpy as ReachBot's planner writes it.


def _committed_rows(scene, p_std):
    """The committed program's data in :func:`gecko_jax.model.statics.scene_rows`' unknowns ``C``: rows
    ``A C >= p`` (unit rows), equilibrium ``W C = b``, each row's sigma in the unit rows' scale, its
    contact, whether it is random, and the contacts that have a random row."""
    from ..model import statics

    A, p = (np.asarray(x, float) for x in statics.scene_rows(scene))
    W, b = (np.asarray(x, float) for x in statics.scene_equilibrium(scene))
    norms = np.concatenate([np.linalg.norm(np.asarray(c.A), axis=-1) for c in scene.contacts])
    sig = np.concatenate([np.asarray(s, float) for s in p_std]) / norms
    owner = np.concatenate([np.full(c.n_rows, i) for i, c in enumerate(scene.contacts)])
    rand = sig > 0
    return A, p, W, b, sig, owner, rand, sorted({int(o) for o in owner[rand]})


def committed_log_p_at(scene, p_std, C) -> float:
    """The exact ``log P_hold`` (scipy's ``log_ndtr``) of the unknowns ``C`` (``scene_rows``' columns):
    ``sum_c log Phi(min_j (a_j . f_c - pbar_j) / sigma_j)`` over the contacts with random rows."""
    import scipy.special

    A, p, _, _, sig, owner, rand, has = _committed_rows(scene, p_std)
    score = (A @ np.asarray(C, float) - p) / np.where(rand, sig, 1.0)
    return float(sum(scipy.special.log_ndtr(score[rand & (owner == c)].min()) for c in has))


def slsqp_committed(scene, p_std):
    """``log P_hold`` of the committed forces (gecko_jax.analyses.committed.committed_probability) by
    scipy's SLSQP on the program in epigraph form, with scipy's exact ``log_ndtr``;
    started from a strictly feasible point that scipy's ``linprog`` finds (HiGHS)."""
    import scipy.optimize
    import scipy.special

    A, p, W, b, sig, owner, rand, has = _committed_rows(scene, p_std)
    nC = A.shape[1]
    col = {c: i for i, c in enumerate(has)}
    # Phase one (linprog): max d, every row's distance >= d, the random rows relaxed by 8 sigma.
    shift = np.where(rand, 8.0 * sig, 0.0)
    res = scipy.optimize.linprog(
        np.r_[np.zeros(nC), -1.0],
        A_ub=np.c_[-A, np.ones(len(p))],
        b_ub=-(p - shift),
        A_eq=np.c_[W, np.zeros(len(b))],
        b_eq=b,
        bounds=[(None, None)] * nC + [(None, 1.0)],
        method="highs",
    )
    C0 = res.x[:nC]
    score0 = (A @ C0 - p) / np.where(rand, sig, 1.0)
    t0 = np.array([score0[rand & (owner == c)].min() - 0.5 for c in has])

    def cons(x):
        C, t = x[:nC], x[nC:]
        dist = A @ C - p
        out = [dist[~rand]]
        for j in np.flatnonzero(rand):
            out.append([dist[j] / sig[j] - t[col[int(owner[j])]]])
        return np.concatenate(out)

    sol = scipy.optimize.minimize(
        lambda x: -np.sum(scipy.special.log_ndtr(x[nC:])),
        np.r_[C0, t0],
        method="SLSQP",
        constraints=[{"type": "eq", "fun": lambda x: W @ x[:nC] - b}, {"type": "ineq", "fun": cons}],
        options={"ftol": 1e-14, "maxiter": 2000},
    )
    if not sol.success:
        raise RuntimeError(f"SLSQP did not converge on the committed program: {sol.message}")
    return -sol.fun


def cvxpy_committed_problem(scene, p_std):
    """The committed program as ReachBot's planner writes it (``reachbot_manipulation``'s
    ``tension_planner.py`` and ``metrics.py``): cvxpy's ``log_normcdf``, a quadratic approximation of
    ``log Phi``, on the epigraph form (one score per contact with random rows), its load a DPP
    parameter so that one problem re-solves warm for another load (the planner re-solves so).

    Returns ``(problem, b, C)``: the ``cvxpy.Problem``, the load ``Parameter`` (set to the scene's) and
    the unknowns' ``Variable`` (:func:`gecko_jax.model.statics.scene_rows`' columns). Needs cvxpy (the
    test extra).
    """
    import cvxpy as cp

    A, p, W, b0, sig, owner, rand, has = _committed_rows(scene, p_std)
    b = cp.Parameter(W.shape[0], value=b0)
    C = cp.Variable(A.shape[1])
    t = cp.Variable(len(has))
    cons = [W @ C == b, A[~rand] @ C >= p[~rand]]
    for k, c in enumerate(has):
        rows = rand & (owner == c)
        cons.append((A[rows] @ C - p[rows]) / sig[rows] >= t[k])
    return cp.Problem(cp.Maximize(cp.sum(cp.log_normcdf(t))), cons), b, C


def cvxpy_committed(scene, p_std):
    """:func:`cvxpy_committed_problem` solved by Clarabel: ``(value, C)``, cvxpy's objective (its
    approximate ``log P``) and the unknowns it chose."""
    import cvxpy as cp

    prob, _, C = cvxpy_committed_problem(scene, p_std)
    prob.solve(solver=cp.CLARABEL)
    if prob.status != cp.OPTIMAL:
        raise RuntimeError(f"cvxpy did not solve the committed program: {prob.status}")
    return float(typing.cast(float, prob.value)), np.asarray(C.value, float)
