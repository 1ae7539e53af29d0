"""The exact margin LP at many contacts: the block form's barrier point, then a crossover to its
vertex, solved contact by contact (``O(n)`` a point).

The exact LP's vertex is what the nullspace form's interior point and the simplex find, at a cost
that grows like ``n^3`` in the contacts (a dense ``K x K`` system every iteration or pivot). The
block form (:mod:`._block`) reaches a barrier point in ``O(n)`` a step, but only while its
per-contact blocks stay well conditioned: at ``t = CROSSOVER_T_FINAL`` its binding rows' slacks
are ``mu / lam`` (about 1e-5 N and less) against a tenth of a newton and more for the others,
while driven to the vertex itself (``mu -> 0``) the blocks lose their loose directions
(docs/solver.md, "Many contacts"). So the crossover:

1. the block form's barrier point at ``CROSSOVER_T_FINAL`` (smoothed, ``O(n)`` a step);
2. the ``nC + 1 - r`` rows of least slack taken as the vertex's working set;
3. the vertex of the working rows and equilibrium, ``a_i . f_c - w_i d = p_i`` (``i`` working)
   and ``E f = b``, by blocks (:func:`vertex`): each contact's working rows are made
   orthonormal (Gram-Schmidt), which gives its force as ``f_c = alpha_c + beta_c d + P_c v_c``
   (``P_c`` the projector on the directions its rows leave free), and a working row that depends on the
   contact's others (four rows of a 3-force contact) an equation in ``d`` alone; what is left
   is equilibrium's ``r`` rows and that one equation, an ``(r + 1) x (r + 1)`` system (its
   normal form, one Cholesky, then two steps of iterative refinement on the vertex's own
   equations). Its multipliers come from the same factor and the contacts' triangles. A
   degenerate optimum has more rows at zero slack than the vertex needs: working rows that add
   no equation (a dependent row without ``d``; every row that fixes ``d`` but one) are left
   out and the working set grows past them (``WORKING_ROUNDS``);
4. where the vertex's multipliers have a negative entry (a degenerate vertex whose working rows
   are the wrong choice among its tight rows), the barrier's own multipliers on the tight rows,
   purified (:func:`purify`: equilibrium's multipliers projected onto the null space that the
   tight rows leave, then each contact's nearest balancing multipliers, a ``q x q`` solve);
5. the vertex certificate: ``lower = d + min s`` (the primal point, every row held), ``upper``
   by weak duality from those multipliers (:meth:`._block.BlockRows.balance`).

A point whose vertex breaks a row (a wrong working set: a face the barrier point had not yet
left, or rows weakly active at the optimum that its slacks do not tell apart) or whose
multipliers stay negative is flagged, and :func:`gecko_jax.solve.solve_scene_unchecked`
re-solves the flagged points by the simplex in the nullspace form. Every row must be a margin
row (the vertex certificate's normalization, as the simplex's).

NOTE: not the paper's method (it solves its LP with a generic solver): a crossover, as interior
point codes do before a simplex clean-up, checked against HiGHS (tests/test_block.py).
"""

from __future__ import annotations

import math
import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..numerics import dense
from . import _block
from . import _simplex as simplex
from ._certificate import _weak_duality
from ._form import Static
from ._interior import interior_point
from ._kernel import _rounding
from .settings import BarrierSettings

__all__ = ["CROSSOVER_T_FINAL", "Vertex", "barrier_point", "vertex", "purify", "certificate", "forces"]

#: The block form's barrier parameter before the crossover, 1/N: large enough that the binding
#: rows' slacks lie far below the others' (the working set is the ``nC + 1 - r`` least), small
#: enough that the per-contact blocks keep their loose directions (benchmarks/crossover.py
#: measures the share of points the crossover certifies).
CROSSOVER_T_FINAL = 1.0e7

#: A row whose slack at the vertex is at most this share of the force scale is tight there.
TIGHT = 1e-9

#: Rounds in which the working set grows past its redundant rows (:func:`vertex`).
WORKING_ROUNDS = 3


def barrier_point(scenes, static: Static):
    """The block form's rows of a chunk (scenes points first) and its barrier point at
    :data:`CROSSOVER_T_FINAL`: ``(rows, z (nC + 1, nb), lam (m, nb), iterations (nb,))``, ``z``
    and the rows' multipliers ``lam`` in the block form's order (:class:`._block.Layout`)."""
    lay = _block.layout(static.structure)
    rows = _block.BlockRows(*jax.lax.stop_gradient(_block.chunk_groups(scenes, lay)), lay)
    smoothed = BarrierSettings(t_final=CROSSOVER_T_FINAL, max_iter=static.settings.max_iter)
    z, lam, it = interior_point(rows, rows.offsets(), smoothed, lay.mask, static.small)
    return rows, rows.equilibrate(z), lam, it


class _Rows(NamedTuple):
    """One group's working rows made orthonormal, batch-minor (``q`` slots, ``k`` rows, ``n``
    contacts, ``nb`` points): ``Q (q, q, n, nb)`` the slots' unit vectors (zero where unused),
    ``L (q, q, n, nb)`` lower triangular with ``L[j, l] = a_row(j) . Q_l`` (unit diagonal where
    unused), ``S (k, q, n, nb)`` the one-hot of each independent working row's slot, ``dep (k, n, nb)``
    the working rows that depend on the contact's others."""

    Q: typing.Any
    L: typing.Any
    S: typing.Any
    dep: typing.Any


def _orthonormal(A, work, tol: float) -> _Rows:
    """:class:`_Rows` of one group's unit rows ``A (k, q, n, nb)`` and working flags ``work (k, n, nb)``
    by Gram-Schmidt (twice, for orthogonality to rounding), in row order: one ``scan`` over the
    rows (the program does not grow with them)."""
    q = A.shape[1]
    slots = jnp.arange(q)[:, None, None]

    def row(carry, x):
        Q, L, rank = carry
        a, wk = x
        res, coef = a, jnp.zeros_like(Q[:, 0])
        for _ in range(2):
            c = jnp.sum(res[None] * Q, axis=1)  # (q slots, n, nb)
            res = res - jnp.sum(c[:, None] * Q, axis=0)
            coef = coef + c
        norm = jnp.sqrt(jnp.sum(res * res, axis=0))
        indep = wk & (norm > tol) & (rank < q)
        at = (slots == rank[None]) & indep[None]  # (q, n, nb): the slot it takes
        Q = jnp.where(at[:, None], (res / jnp.where(indep, norm, 1.0))[None], Q)
        L = jnp.where(at[:, None], (coef + jnp.where(at, norm[None], 0.0))[None], L)
        return (Q, L, rank + indep), (at.astype(A.dtype), wk & ~indep)

    Q0 = jnp.zeros((q,) + A.shape[1:], A.dtype)
    (Q, L, rank), (S, dep) = jax.lax.scan(row, (Q0, Q0, jnp.zeros(A.shape[2:], jnp.int32)), (A, work))
    unused = slots >= rank[None]
    L = L + jnp.eye(q, dtype=A.dtype)[:, :, None, None] * unused[:, None]
    return _Rows(Q, L, S, dep)


def _free(R: _Rows, x):
    """``P x``: the part of ``x (q, n, nb)`` in the directions the working rows leave free."""
    return x - jnp.sum(R.Q * jnp.sum(R.Q * x[None], axis=1)[:, None], axis=0)


def _free_gram(rows, Rs):
    """``sum_c E_c P_c E_c^T (r, r, nb)`` over the groups' contacts (``Rs``: each group's :class:`_Rows`)."""
    P = jnp.zeros((rows.r, rows.r, rows.nb), rows.dtype)
    for gr, R in zip(rows.groups, Rs, strict=True):
        EQ = jnp.sum(gr.E[:, None] * R.Q[None], axis=2)  # (r, q slots, n, nb)
        P = P + jnp.sum(gr.E[:, None] * gr.E[None], axis=(2, 3)) - jnp.sum(EQ[:, None] * EQ[None], axis=(2, 3))
    return P


def _forward(R: _Rows, t):
    """The contact forces in the working rows' span with ``a_i . f = t_i`` on the independent
    working rows: ``t (k, n, nb) -> (q, n, nb)`` (forward substitution in slot order)."""
    ts = jnp.sum(R.S * t[:, None], axis=0)  # (q slots, n, nb)
    q = ts.shape[0]
    c: list = []
    for j in range(q):
        acc = ts[j] - sum((R.L[j, i] * c[i] for i in range(j)), jnp.zeros_like(ts[j]))
        c.append(acc / R.L[j, j])
    return jnp.sum(jnp.stack(c)[:, None] * R.Q, axis=0)


def _backward(R: _Rows, g):
    """Multipliers ``lam (k, n, nb)`` of the independent working rows with ``A_W^T lam = g``,
    ``g (q, n, nb)`` in their span (back substitution in slot order)."""
    h = jnp.sum(R.Q * g[None], axis=1)  # (q slots, n, nb)
    q = h.shape[0]
    lam: list = [None] * q
    for j in reversed(range(q)):
        acc = h[j] - sum((R.L[i, j] * lam[i] for i in range(j + 1, q)), jnp.zeros_like(h[j]))
        lam[j] = acc / R.L[j, j]
    return jnp.sum(R.S * jnp.stack(lam)[None], axis=1)


class Vertex(NamedTuple):
    """:func:`vertex`'s answer, batch-minor in the block form's order: ``z (nC + 1, nb)`` the
    forces and the margin, ``lam (m, nb)`` the rows' multipliers (zero off the working set),
    ``solved (nb,)``: every number finite (the certificate decides the rest)."""

    z: typing.Any
    lam: typing.Any
    solved: typing.Any


def vertex(rows: _block.BlockRows, z) -> Vertex:
    """The vertex of the ``nC + 1 - r`` rows of least slack at ``z (nC + 1, nb)``, by blocks.

    With each contact's working rows orthonormal (:func:`_orthonormal`), its force is
    ``alpha_c + beta_c d + P_c E_c^T y`` (``P_c`` the projector on the directions its rows leave
    free) and a dependent working row an equation ``gamma d = rho``; equilibrium and that
    equation are the system ``G x = h`` in ``x = (d, v)``, solved as ``x = G^T y``,
    ``(G G^T) y = h``: ``G G^T = [[u u^T + sum_c E_c P_c E_c^T, u gamma], [gamma u^T, gamma^2]]``,
    ``u = sum_c E_c beta_c`` (``(r + 1) x (r + 1)``; a unit last pivot without a dependent row).
    The multipliers solve ``G^T (nu, mu) = (-1, 0)``, ``(nu, mu) = -(G G^T)^{-1} (u, gamma)``:
    the same factor; then each contact's by back substitution. The free components ``P_c f_c``
    are kept from ``z`` where equilibrium leaves them free (an optimal face, not a vertex: the
    point nearest ``z`` on it). A working row that adds no equation is left out and the working
    set grows by as many rows, up to :data:`WORKING_ROUNDS` times.
    """
    lay = rows.lay
    dtype = rows.dtype
    m, K, nb = rows.shape
    r = rows.r
    s = rows.matvec(z) + rows.offsets()
    rank = jnp.argsort(jnp.argsort(s, axis=0), axis=0)  # (m, nb): each row's place by slack
    tol = math.sqrt(float(jnp.finfo(dtype).eps))

    def working(extra):
        # The K - r + extra rows of least slack, each group's made orthonormal, and each
        # dependent working row's coefficient of d (zero: the row is redundant).
        work = rank < (K - r + extra)[None]
        out = []
        for gr, wk, g in zip(rows.groups, rows._split_rows(work), lay.groups, strict=True):
            R = _orthonormal(gr.A, wk, tol)
            w = jnp.broadcast_to(jnp.asarray(g.mask, dtype)[:, None, None], gr.p.shape)
            beta = _forward(R, w)
            out.append((R, beta, jnp.where(R.dep, jnp.sum(gr.A * beta[None], axis=1) - w, 0.0)))
        return out

    def redundant(groups):
        # Working rows that add no equation: a dependent row without d (a contact's rows through
        # one point for every d), and every row that fixes d but the first.
        gam = jnp.abs(rows._flat([gm for _, _, gm in groups]))
        dep = rows._flat([R.dep for R, _, _ in groups])
        fixes = jnp.sum(dep & (gam > tol), axis=0)
        return jnp.sum(dep & (gam <= tol), axis=0) + jnp.maximum(fixes - 1, 0)

    # A degenerate optimum has more rows at zero slack than the vertex needs, some of them
    # redundant (StickyBot's capped Coulomb feet: four pyramid faces through one point): the
    # working set grows past them, a few rounds.
    class Grow(NamedTuple):
        extra: typing.Any  # (nb,) rows past K - r in the working set
        groups: typing.Any  # working(extra)
        done: typing.Any  # (nb,) its redundant rows are as many as extra
        rounds: typing.Any

    def grow(st: Grow) -> Grow:
        groups = working(st.extra)
        need = redundant(groups)
        return Grow(need, groups, need == st.extra, st.rounds + 1)

    # One compiled copy of the working set's factor: the first round runs it with extra = 0, and
    # a chunk without a redundant working row stops there.
    zero = jnp.zeros(nb, rank.dtype)
    shapes = jax.eval_shape(working, zero)
    init = Grow(zero, jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), shapes), zero < 0, 0)
    st = jax.lax.while_loop(
        lambda st: (st.rounds == 0) | (~jnp.all(st.done) & (st.rounds <= WORKING_ROUNDS)), grow, init
    )
    groups = st.groups
    Rs = [R for R, _, _ in groups]
    betas = [beta for _, beta, _ in groups]
    gammas = [gm for _, _, gm in groups]
    alphas = [_forward(R, gr.p) for R, gr in zip(Rs, rows.groups, strict=True)]
    # The dependent row that fixes d of largest coefficient is kept; the others are left out
    # (their multipliers zero): at the vertex they hold with it.
    flat_gamma = jnp.abs(rows._flat(gammas))
    one = jnp.max(flat_gamma, axis=0) > tol
    keep = (jnp.arange(m)[:, None] == jnp.argmax(flat_gamma, axis=0)[None]) & one[None]
    Rs = [R._replace(dep=x) for R, x in zip(Rs, rows._split_rows(keep), strict=True)]
    P = _free_gram(rows, Rs)
    u = jnp.zeros((r, nb), dtype)
    gamma = rho = jnp.zeros(nb, dtype)
    for gr, R, alpha, beta, gm in zip(rows.groups, Rs, alphas, betas, gammas, strict=True):
        u = u + _block._dot_E(gr.E, beta)
        dep = R.dep.astype(dtype)
        gamma = gamma + jnp.sum(dep * gm, axis=(0, 1))
        rho = rho + jnp.sum(dep * (gr.p - jnp.sum(gr.A * alpha[None], axis=1)), axis=(0, 1))
    T = jnp.zeros((r + 1, r + 1, nb), dtype)
    T = T.at[:r, :r].set(P + u[:, None] * u[None]).at[:r, r].set(u * gamma).at[r, :r].set(u * gamma)
    T = T.at[r, r].set(jnp.where(one, gamma * gamma, 1.0))
    F = dense.cholesky(T, 4.0 * (r + 1) * float(jnp.finfo(dtype).eps), unroll=True)
    ug = jnp.concatenate([u, gamma[None]])

    def solve(t_rows, e_eq, rho_dep, f0=None):
        # (t_rows per group (k, n, nb), e_eq (r, nb), rho_dep (nb,)) -> (f per group, d);
        # f0: a point whose free components (P_c f0_c) the solution keeps where it can.
        alphas_t = [_forward(R, t) for R, t in zip(Rs, t_rows, strict=True)]
        if f0 is not None:
            alphas_t = [a + _free(R, x) for a, R, x in zip(alphas_t, Rs, f0, strict=True)]
        e = e_eq - sum(_block._dot_E(gr.E, a) for gr, a in zip(rows.groups, alphas_t, strict=True))
        y = dense.cho_solve(F, jnp.concatenate([e, jnp.where(one, rho_dep, 0.0)[None]]))
        d = jnp.sum(ug * y, axis=0)
        fs = []
        for gr, R, a, b_ in zip(rows.groups, Rs, alphas_t, betas, strict=True):
            Ety = jnp.sum(gr.E * y[:r, None, None], axis=0)  # (q, n, nb)
            free = _free(R, Ety)
            fs.append(a + b_ * d[None, None] + free)
        return fs, d

    fs, d = solve([gr.p for gr in rows.groups], rows.b, rho, rows._split_z(z[:-1]))
    zv = jnp.concatenate([rows._flat(fs), d[None]])
    # The normal system squares the working rows' condition: two steps of iterative refinement
    # on the vertex's own equations.
    for _ in range(2):
        resid = rows._split_rows(rows.matvec(zv) + rows.offsets())
        e_eq = rows.b - rows.wrench(zv)
        rho_r = sum(
            jnp.sum(R.dep * (-x - jnp.sum(gr.A * _forward(R, -x)[None], axis=1)), axis=(0, 1))
            for R, gr, x in zip(Rs, rows.groups, resid, strict=True)
        )
        dfs, dd = solve([-x for x in resid], e_eq, rho_r)
        zv = zv + jnp.concatenate([rows._flat(dfs), dd[None]])

    def dual(rho_f, rho_d):
        # The multipliers with A_W^T lam + E^T nu = rho_f (per group (q, n, nb)) and w . lam = rho_d:
        # (nu, mu) = (G G^T)^{-1} G (-g_d, Z^T rho_f), g_d = rho_d - sum_c beta_c . rho_c.
        g_d = rho_d - sum(jnp.sum(b_ * x, axis=(0, 1)) for b_, x in zip(betas, rho_f, strict=True))
        free = sum(_block._dot_E(gr.E, _free(R, x)) for gr, R, x in zip(rows.groups, Rs, rho_f, strict=True))
        eta = dense.cho_solve(F, jnp.concatenate([free - u * g_d, -gamma[None] * g_d]))
        nu, mu = eta[:r], jnp.where(one, eta[r], 0.0)
        lams = []
        for gr, R, x in zip(rows.groups, Rs, rho_f, strict=True):
            dep = R.dep.astype(dtype)
            g = x - jnp.sum(gr.E * nu[:, None, None], axis=0) - jnp.sum(gr.A * (dep * mu)[:, None], axis=0)
            lams.append(_backward(R, g) + dep * mu)
        return lams, nu

    lams, nu = dual([jnp.zeros_like(b_) for b_ in betas], jnp.ones(nb, dtype))
    # And one step of iterative refinement on the multipliers' own equations.
    rho_f = [
        -jnp.sum(gr.A * x[:, None], axis=0) - jnp.sum(gr.E * nu[:, None, None], axis=0)
        for gr, x in zip(rows.groups, lams, strict=True)
    ]
    w_all = jnp.asarray(lay.mask, dtype)[:, None]
    dlams, _ = dual(rho_f, 1.0 - jnp.sum(w_all * rows._flat(lams), axis=0))
    lam = rows._flat(lams) + rows._flat(dlams)
    solved = jnp.all(jnp.isfinite(zv), axis=0) & jnp.all(jnp.isfinite(lam), axis=0)
    return Vertex(jnp.where(solved[None], zv, z), jnp.where(solved[None], lam, 0.0), solved)


def purify(rows: _block.BlockRows, v: Vertex, lam0) -> Vertex:
    """``v`` with the barrier's multipliers ``lam0 (m, nb)``, purified (:func:`_purified`), where its
    own have a negative entry: a degenerate vertex whose working rows are not the choice of its
    tight rows that balances with nonnegative multipliers. Only a chunk with such a point pays."""
    ok = jnp.min(v.lam, axis=0) >= -simplex.TOL
    tol = math.sqrt(float(jnp.finfo(rows.dtype).eps))

    def purified():
        lam = _purified(rows, v.z, lam0, tol)
        # Normalized as the vertex's (w . lam = 1): the envelope gradient takes them as they are.
        total = jnp.sum(jnp.asarray(rows.lay.mask, rows.dtype)[:, None] * lam, axis=0)
        lam = jnp.where(ok[None], v.lam, lam / jnp.where(total > 0, total, 1.0)[None])
        return jnp.where(jnp.all(jnp.isfinite(lam), axis=0)[None], lam, 0.0)

    return v._replace(lam=jax.lax.cond(jnp.all(ok), lambda: v.lam, purified))


def _purified(rows: _block.BlockRows, zv, lam0, tol: float):
    """Dual multipliers ``(m, nb)`` on the rows tight at the vertex ``zv`` from the barrier's ``lam0``.

    Off the tight rows ``lam0`` is dropped; the equilibrium multipliers are the least-squares
    ``nu`` of ``E^T nu ~ -A^T lam0`` projected onto the null space of
    ``P = sum_c E_c P_c E_c^T`` (``P_c`` the projector on the directions contact ``c``'s tight
    rows leave free: only there can ``A_c^T lam_c = -E_c^T nu`` hold), by inverse iteration;
    then each contact's multipliers are the nearest to ``lam0`` (metric ``1 / lam0^2``, so a
    change is relative) that balance: ``lam_c = lam0_c + D_c A_c Q_c^T x_c``,
    ``(Q_c A_c^T D_c A_c Q_c^T) x_c = Q_c (-E_c^T nu - A_c^T lam0_c)``, a ``q x q`` Cholesky.
    Not normalized (the certificate normalizes); negative where no such choice exists."""
    dtype = rows.dtype
    c = rows.offsets()
    tight = rows.matvec(zv) + c <= TIGHT * rows.scale(c)[None]
    lam0 = jnp.where(tight, lam0, 0.0)
    nu = -rows.multipliers(lam0)
    r = rows.r
    parts = [
        (_orthonormal(gr.A, wk, tol), lg)
        for gr, wk, lg in zip(rows.groups, rows._split_rows(tight), rows._split_rows(lam0), strict=True)
    ]
    P = _free_gram(rows, [R for R, _ in parts])
    # In the metric of E E^T's diagonal (fixed: P's own diagonal vanishes along a null axis):
    # x <- reg (P_s + reg I)^{-1} x, P_s = S P S, keeps the null components and shrinks the others.
    reg = 1e-10
    scale = jax.lax.rsqrt(sum(jnp.sum(gr.E * gr.E, axis=(1, 2)) for gr in rows.groups) + jnp.finfo(dtype).tiny)
    Ps = P * scale[:, None] * scale[None, :]
    F = dense.cholesky(Ps + reg * jnp.eye(r, dtype=dtype)[:, :, None], 0.0, unroll=True)
    nu = nu / scale
    for _ in range(3):
        nu = reg * dense.cho_solve(F, nu)
    nu = nu * scale
    out = []
    for gr, (R, lg) in zip(rows.groups, parts, strict=True):
        q = R.Q.shape[0]
        AQ = jnp.sum(gr.A[:, None] * R.Q[None], axis=2)  # (k, q slots, n, nb): a_i . Q_l
        D = lg * lg
        G = jnp.sum(D[:, None, None] * AQ[:, :, None] * AQ[:, None, :], axis=0)
        used = jnp.any(R.S > 0, axis=0)  # (q slots, n, nb)
        G = G + jnp.eye(q, dtype=dtype)[:, :, None, None] * (~used)[:, None]
        g = -jnp.sum(gr.E * nu[:, None, None], axis=0) - jnp.sum(gr.A * lg[:, None], axis=0)
        h = jnp.sum(R.Q * g[None], axis=1)
        x = dense.cho_solve(dense.cholesky(G, 0.0, unroll=True), h)
        out.append(lg + D * jnp.sum(AQ * x[None], axis=1))
    return rows._flat(out)


def certificate(rows: _block.BlockRows, v: Vertex):
    """``(lower, upper, min_slack)`` of a :func:`vertex` (every row a margin row): ``lower = d + min s``
    (the primal point with ``d`` lowered to its smallest slack holds every row), ``upper`` by weak
    duality from the vertex's multipliers (its own, or the purified ones: :func:`purify`) where they
    are all nonnegative (to :data:`._simplex.TOL`) and the vertex holds every row (to rounding);
    else ``inf``: flagged."""
    c = rows.offsets()
    s = rows.matvec(v.z) + c
    smin = jnp.min(s, axis=0)
    scale = rows.scale(c)
    feasible = v.solved & (smin >= -_rounding(rows.dtype, scale)) & (jnp.min(v.lam, axis=0) >= -simplex.TOL)
    upper = _weak_duality(rows, c, v.z, jnp.maximum(v.lam, 0.0), None, False, feasible)
    return v.z[-1] + smin, upper, smin


def forces(rows: _block.BlockRows, z):
    """``C (nb, nC)``: the contact unknowns of a block-form ``z`` in the scene's order."""
    return z[:-1][np.asarray(rows.lay.perm)].T
