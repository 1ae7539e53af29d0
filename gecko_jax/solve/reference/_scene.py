"""The margin LP of any scene by HiGHS, with joint-torque rows and the least-torque LP."""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import linprog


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
    from ...model.validation import check_scene

    check_scene(scene)
    cs = scene.contacts
    n = len(cs)
    nv = scene_unknowns(scene) + 1
    idx_d = nv - 1
    A_eq, b_eq, A_ub, b_ub = scene_constraints(scene, nv, idx_d)
    if body_rows:
        offs = np.concatenate([[0], np.cumsum(contact_widths(scene))]).astype(int)
        extra, extra_rhs = _body_rows(body_rows, n, nv, idx_d, offs)
        A_ub, b_ub = np.vstack([A_ub, extra]), np.concatenate([b_ub, extra_rhs])
    cost = np.zeros(nv)
    cost[idx_d] = -1.0
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=[(None, None)] * nv, method="highs")
    if res.status != 0:
        return SceneLP(np.nan, np.full((n, 3), np.nan), int(res.status), str(res.message))
    offs = np.concatenate([[0], np.cumsum(contact_widths(scene))]).astype(int)
    fb = np.stack([res.x[offs[j] : offs[j] + 3] for j in range(n)])
    fc = np.stack([np.asarray(c.rotation, float).T @ fb[j] for j, c in enumerate(cs)])
    return SceneLP(float(res.x[idx_d]), fc, int(res.status), str(res.message))


def contact_widths(scene) -> list:
    """The reference's unknowns per contact: 3 (its body-frame force) or 6 (a wrench contact's
    body-frame force and moment about its point)."""
    return [6 if c.basis_frame == "wrench" else 3 for c in scene.contacts]


def scene_unknowns(scene) -> int:
    """How many of the first variables :func:`scene_constraints` takes: the contacts' forces (and moments)."""
    return sum(contact_widths(scene))


def scene_constraints(scene, nv, idx_d=None, floor=0.0):
    """A scene's LP over body-frame forces (3 per contact; 6 per wrench contact: force and moment
    about its point), the first :func:`scene_unknowns` of ``nv`` variables, in HiGHS' form.

    ``A_eq x = b_eq``: the six wrench rows, then each contact's force held in
    its basis' span. ``A_ub x <= b_ub``: every limit row's distance ``>= d``
    (``x[idx_d]``) on a margin row, ``>= floor`` on a margin row when
    ``idx_d`` is None, ``>= 0`` on a hard row.
    """
    cs = scene.contacts
    widths = contact_widths(scene)
    offs = np.concatenate([[0], np.cumsum(widths)]).astype(int)
    A_eq, b_eq = np.zeros((6, nv)), np.zeros(6)
    for j, c in enumerate(cs):
        r = np.asarray(c.position, float)
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            A_eq[:3, offs[j] + k] = e
            A_eq[3:, offs[j] + k] = np.cross(r, e)
            if widths[j] == 6:
                A_eq[3 + k, offs[j] + 3 + k] = 1.0  # the wrench contact's own moment
    b_eq[:3] = -float(scene.mass) * float(scene.gravity_magnitude) * np.asarray(scene.gravity, float)
    b_eq += np.asarray(scene.inertial, float)
    eqs, eq_rhs = [A_eq], [b_eq]
    rows, rhs = [], []
    for j, c in enumerate(cs):
        R = np.asarray(c.rotation, float)
        basis = np.asarray(c.basis, float)
        wj, o = widths[j], offs[j]
        # A wrench contact's force and moment both turn with its frame.
        Rw = R if wj == 3 else np.kron(np.eye(2), R)
        span = basis if c.basis_frame == "body" else Rw @ basis
        # The force lies in the span: it is orthogonal to the span's complement.
        U, S, _ = np.linalg.svd(span, full_matrices=True)
        perp = U[:, span.shape[1] :]
        for v in perp.T:
            row = np.zeros(nv)
            row[o : o + wj] = v
            eqs.append(row[None])
            eq_rhs.append(np.zeros(1))
        for a, p, flag in zip(np.asarray(c.A, float), np.asarray(c.p, float), c.margin_rows, strict=False):
            # A wrench contact's rows are in N as given (statics.row_norms says why).
            nrm = np.linalg.norm(a) if wj == 3 else 1.0
            row = np.zeros(nv)
            row[o : o + wj] = -(Rw @ a) / nrm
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


def _body_rows(body_rows, n, nv, idx_d, offsets):
    """Rows ``d - (h_i - g_i . F) / |g_i| <= 0`` of :func:`lp_scene`'s ``body_rows``, in HiGHS' form
    (``offsets``: each contact's first variable; a row reads a contact's body-frame force)."""
    rows, rhs = [], []
    for j, (G, h) in body_rows.items():
        if not 0 <= int(j) < n:
            raise ValueError(f"body_rows: contact {j} does not exist; the scene has {n} contacts")
        for g, hi in zip(np.asarray(G, float), np.asarray(h, float), strict=True):
            nrm = np.linalg.norm(g)
            row = np.zeros(nv)
            row[offsets[int(j)] : offsets[int(j)] + 3] = g / nrm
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
    pads = [i for i in range(len(Js)) if scene.contacts[i].basis_frame == "wrench"]
    if pads:
        raise ValueError(
            f"lp_actuated_scene: contact {pads[0]} is a pad, whose torques read its moment too "
            "(J_omega^T M); write those rows by hand (tests/test_pads.py does)"
        )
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
    if any(c.basis_frame == "wrench" for s in scenes for c in s.contacts):
        raise ValueError("lp_min_torques: legs carry point contacts here; a scene has a wrench contact (a pad)")
    nF = sum(3 * len(s.contacts) for s in scenes)
    nv = nF + nj
    eqs, eq_rhs, ubs, ub_rhs = [], [], [], []
    col = 0
    for s in scenes:
        nc = len(s.contacts)
        A_eq, b_eq, A_ub, b_ub = scene_constraints(s, 3 * nc, None, floor)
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
    from ...model.scene import batch_shape, broadcast_flat, take

    batch = batch_shape(scene)
    flat = broadcast_flat(scene, batch, np.float64)
    size = int(np.prod(batch, dtype=int))

    import jax

    out = np.array([lp_scene(jax.tree_util.tree_map(np.asarray, take(flat, i))).margin for i in range(size)])
    return out.reshape(batch)
