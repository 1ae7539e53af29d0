"""The committed hold probability's references: SLSQP with scipy's exact log_ndtr, and cvxpy's formulation."""

from __future__ import annotations

import typing

import numpy as np


def _committed_rows(scene, p_std):
    """The committed program's data in :func:`gecko_jax.model.statics.scene_rows`' unknowns ``C``: rows
    ``A C >= p`` (unit rows), equilibrium ``W C = b``, each row's sigma in the unit rows' scale, its
    contact, whether it is random, and the contacts that have a random row."""
    from ...model import statics

    A, p = (np.asarray(x, float) for x in statics.scene_rows(scene))
    W, b = (np.asarray(x, float) for x in statics.scene_equilibrium(scene))
    norms = np.concatenate([statics.row_norms(c, np) for c in scene.contacts])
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
