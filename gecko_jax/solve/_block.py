"""The block form of the margin LP: the contact forces themselves as unknowns, equilibrium as
constraints, and a Newton system solved contact by contact (``O(n)`` in the contacts).

In the nullspace form (:mod:`._form`) every iteration factors a dense ``K x K`` matrix,
``K = nC - r + 1``: ``O(n^3)``. Here the unknowns are ``z = (f, d)``, the rows
``s = A f - p - w d`` with ``A`` block diagonal (a row touches one contact's ``q`` unknowns)
and the ``r`` equilibrium rows ``E f = b`` constraints. The Newton system

    [[A^T D A, h, E^T], [h^T, w^T D w, 0], [E, 0, 0]] (df, dd, dnu) = (g_f, g_d, 0),
    h = -A^T D w,

is solved by eliminating each contact's ``q x q`` block (a batched small Cholesky), which
leaves the ``r x r`` matrix ``P = E H^{-1} E^T`` (a Cholesky) and one scalar for the margin:
``O(n (k q^2 + r q^2 + r^2 q) + r^3)`` a point. In exact arithmetic its direction is the
nullspace form's (the same iterates), so both forms share one interior point and one
certificate (:mod:`._linear`).

Contacts are grouped by structure (row count, unknowns and margin flags: StickyBot's feet are
one group, its tail another); a group's arrays stack its contacts, so a mixed-model scene pays
no padding. The unknowns are ordered group by group, each group's ``(q, n_g)`` flattened; the
rows the same way, ``(k, n_g)``; :class:`Layout` maps them to the scene's order.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model import statics
from ..model.scene import Scene, Structure
from ..numerics import dense


@dataclasses.dataclass(frozen=True)
class Group:
    """Contacts of one structure, solved as one stack: ``k`` rows over ``q`` unknowns each."""

    contacts: tuple  # indices into the scene's contacts
    k: int
    q: int
    mask: tuple  # (k,) 1.0 a margin row, 0.0 a hard row

    @property
    def n(self) -> int:
        return len(self.contacts)


@dataclasses.dataclass(frozen=True)
class Layout:
    """The block form's order of unknowns and rows (static, from a :class:`Structure`)."""

    groups: tuple
    r: int  # equilibrium rows
    perm: tuple  # (nC,): the scene's unknown i is the block form's z[perm[i]]
    row_perm: tuple  # (m,): the scene's row i is the block form's row row_perm[i]

    @property
    def n_unknowns(self) -> int:
        return sum(g.q * g.n for g in self.groups)

    @property
    def mask(self) -> np.ndarray:
        """``(m,)`` margin flags in the block form's row order."""
        return np.concatenate([np.repeat(np.asarray(g.mask, float), g.n) for g in self.groups])


@functools.lru_cache(maxsize=256)
def layout(structure: Structure) -> Layout:
    """The :class:`Layout` of a structure: contacts grouped by ``(rows, unknowns, margin flags)``, and
    apart where a wrench contact's (a pad's) ``(6, q)`` basis and 6-wide rows cannot stack with a point's."""
    keys: dict = {}
    for i, c in enumerate(structure.contacts):
        keys.setdefault((c.n_rows, c.q, tuple(float(f) for f in c.margin_rows), c.basis_frame == "wrench"), []).append(
            i
        )
    groups = tuple(Group(tuple(idx), k, q, flags) for (k, q, flags, _), idx in keys.items())
    z_of: dict = {}
    row_of: dict = {}
    zoff = roff = 0
    for g in groups:
        for j, i in enumerate(g.contacts):
            z_of[i] = [zoff + qq * g.n + j for qq in range(g.q)]
            row_of[i] = [roff + kk * g.n + j for kk in range(g.k)]
        zoff += g.q * g.n
        roff += g.k * g.n
    n = structure.n_contacts
    perm = tuple(x for i in range(n) for x in z_of[i])
    row_perm = tuple(x for i in range(n) for x in row_of[i])
    return Layout(groups, len(structure.wrench_rows), perm, row_perm)


class GroupRows(NamedTuple):
    """One group's data, batch-minor: ``A (k, q, n, nb)`` unit rows, ``p (k, n, nb)`` N,
    ``E (r, q, n, nb)`` the wrench of each unknown (force, N, then moment about the COM, N m)."""

    A: typing.Any
    p: typing.Any
    E: typing.Any


def _scene_groups(scene: Scene, lay: Layout):
    """One unbatched scene's groups (contact axis first) and its load ``b (r,)``.

    A group's contacts are stacked into one :class:`Contact` first: its rows and wrenches are
    then one vectorized computation, so the program does not grow with the contacts.
    """
    rows = np.asarray(scene.wrench_rows)
    out = []
    for g in lay.groups:
        cs = [scene.contacts[i] for i in g.contacts]
        c = cs[0].replace(
            **{
                k: jnp.stack([jnp.asarray(getattr(x, k)) for x in cs])
                for k in ("position", "rotation", "A", "p", "basis")
            }
        )
        a, p = statics.contact_rows(c)
        out.append(GroupRows(a, p, statics.contact_wrench(c)[:, rows]))
    return tuple(out), statics.scene_load(scene)


def chunk_groups(scenes: Scene, lay: Layout):
    """A chunk's groups (:class:`GroupRows`, batch-minor) and loads ``b (r, nb)``; scenes points first."""
    groups, b = jax.vmap(lambda s: _scene_groups(s, lay))(scenes)
    # (nb, n, k, q) -> (k, q, n, nb); (nb, n, k) -> (k, n, nb); (nb, n, r, q) -> (r, q, n, nb).
    groups = tuple(
        GroupRows(g.A.transpose(2, 3, 1, 0), g.p.transpose(2, 1, 0), g.E.transpose(2, 3, 1, 0)) for g in groups
    )
    return groups, b.T


class BlockFactor(NamedTuple):
    """:meth:`BlockRows.factor`'s pieces: per group the inverse of ``H_g = A_g^T D A_g``, ``h_g``,
    ``H_g^{-1} E_g^T`` and ``H_g^{-1} h_g``; the factor of ``P``, ``P^{-1} u`` and the margin's
    Schur complement ``gamma``."""

    H: tuple
    h: tuple
    YE: tuple  # (r, q, n, nb) each
    Yh: tuple  # (q, n, nb) each
    P: typing.Any
    Pu: typing.Any  # (r, nb)
    gamma: typing.Any  # (nb,)
    D: typing.Any  # (m, nb) the row weights


def _reg(q: int, dtype) -> float:
    return 4.0 * q * float(jnp.finfo(dtype).eps)


def _apply(Hinv, g):
    """``H^{-1} g`` per contact: ``(q, q, n, nb) x (q, n, nb) -> (q, n, nb)``."""
    return sum(Hinv[:, j] * g[j][None] for j in range(g.shape[0]))


def _dot_E(E, y):
    """``sum_(q, n) E[:, q, n] y[q, n]``: ``(r, q, n, nb) x (q, n, nb) -> (r, nb)``."""
    return jnp.sum(E * y[None], axis=(1, 2))


class BlockRows:
    """Rows ``s = B z + c`` of a chunk in the block form (:mod:`._linear`'s interface).

    ``groups``: :class:`GroupRows` per group of ``lay``; ``b (r, nb)``: the load. ``c`` (the
    rows' offsets the caller passes) is ``-p`` in the block form's row order (:meth:`offsets`).
    """

    def __init__(self, groups, b, lay: Layout):
        self.groups = groups
        self.b = b
        self.lay = lay
        self.r, self.nb = b.shape
        self._dtype = b.dtype
        self.m = sum(g.k * g.n for g in lay.groups)
        self.K = lay.n_unknowns + 1
        # E E^T (r x r, every point): the least-squares multipliers and the equilibrium's projection.
        EE = sum(jnp.sum(gr.E[:, None] * gr.E[None], axis=(2, 3)) for gr in groups)
        self._EE = dense.cholesky(EE, _reg(self.r, self._dtype))
        f0 = self.transpose_wrench(dense.cho_solve(self._EE, b))
        self.origin = jnp.concatenate([f0, jnp.zeros((1, self.nb), self._dtype)])

    # -- layout -----------------------------------------------------------------------------
    @property
    def shape(self) -> tuple:
        return (self.m, self.K, self.nb)

    @property
    def dtype(self):
        return self._dtype

    def offsets(self):
        """``c = -p (m, nb)`` in the block form's row order."""
        return jnp.concatenate([-gr.p.reshape(-1, self.nb) for gr in self.groups])

    def _split(self, x, lead):
        """``x (sum_g lead(g) n_g, ...)`` cut into its groups, each ``(lead(g), n_g, ...)``."""
        out, off = [], 0
        for g in self.lay.groups:
            size = lead(g) * g.n
            out.append(x[off : off + size].reshape((lead(g), g.n) + x.shape[1:]))
            off += size
        return out

    def _split_z(self, z):
        return self._split(z, lambda g: g.q)

    def _split_rows(self, w):
        return self._split(w, lambda g: g.k)

    def _flat(self, parts):
        return jnp.concatenate([x.reshape((-1,) + x.shape[2:]) for x in parts])

    def transpose_wrench(self, nu):
        """``E^T nu``: ``(r, nb) -> (nC, nb)`` in the block order."""
        return self._flat([jnp.sum(gr.E * nu[:, None, None], axis=0) for gr in self.groups])

    def wrench(self, z):
        """``E f``, N and N m, of an iterate ``z`` (its forces; a trailing margin entry is ignored): ``(r, nb)``."""
        fz = z[: self.K - 1]
        return sum(_dot_E(gr.E, f) for gr, f in zip(self.groups, self._split_z(fz), strict=True))

    # -- products ---------------------------------------------------------------------------
    def _matvec_f(self, fz):
        # s_g[i] = sum_j A_g[i, j] f_g[j], one fused multiply-add per unknown (q <= 3).
        parts = []
        for gr, f, g in zip(self.groups, self._split_z(fz), self.lay.groups, strict=True):
            parts.append(sum(gr.A[:, j] * f[j][None] for j in range(g.q)))
        return self._flat(parts)

    def matvec(self, z):
        s = self._matvec_f(z[:-1])
        return s - jnp.asarray(self.lay.mask, self._dtype)[:, None] * z[-1][None]

    def _rmatvec_f(self, w):
        return self._flat(
            [jnp.sum(gr.A * x[:, None], axis=0) for gr, x in zip(self.groups, self._split_rows(w), strict=True)]
        )

    def rmatvec(self, w):
        d = -jnp.sum(jnp.asarray(self.lay.mask, self._dtype)[:, None] * w, axis=0)
        return jnp.concatenate([self._rmatvec_f(w), d[None]])

    # -- the Newton system --------------------------------------------------------------------
    def factor(self, D):
        mask = jnp.asarray(self.lay.mask, self._dtype)[:, None]
        Hs, hs, YE, Yh = [], [], [], []
        for gr, Dg, wg, g in zip(
            self.groups, self._split_rows(D), self._split_rows(mask * D), self.lay.groups, strict=True
        ):
            # The block's inverse, column by column: q <= 3, so each later solve is q^2
            # multiply-adds over the batch, and H^{-1} E^T keeps the batch minor.
            H = dense.cholesky(dense.gram(gr.A, Dg), _reg(g.q, self._dtype))
            eye = jnp.eye(g.q, dtype=self._dtype)[:, :, None, None] + jnp.zeros_like(Dg[:1])[None]
            Hinv = jnp.stack([dense.cho_solve(H, eye[:, j]) for j in range(g.q)], 1)  # (q, q, n, nb)
            h = -jnp.sum(gr.A * wg[:, None], axis=0)  # (q, n, nb)
            Hs.append(Hinv)
            hs.append(h)
            YE.append(jnp.sum(Hinv[None] * gr.E[:, None], axis=2))  # (r, q, n, nb)
            Yh.append(_apply(Hinv, h))
        P = sum(jnp.sum(gr.E[:, None] * Y[None], axis=(2, 3)) for gr, Y in zip(self.groups, YE, strict=True))
        u = sum(_dot_E(gr.E, Y) for gr, Y in zip(self.groups, Yh, strict=True))
        ch = sum(jnp.sum(h * Y, axis=(0, 1)) for h, Y in zip(hs, Yh, strict=True))
        Pf = dense.cholesky(P, _reg(self.r, self._dtype), unroll=False)
        Pu = dense.cho_solve(Pf, u)
        gamma = jnp.sum(mask * D, axis=0) - ch + jnp.sum(u * Pu, axis=0)
        return BlockFactor(tuple(Hs), tuple(hs), tuple(YE), tuple(Yh), Pf, Pu, gamma, D)

    def _kkt_once(self, F: BlockFactor, g_f, g_d, g_e, coupled: bool):
        t = [_apply(Hinv, x) for Hinv, x in zip(F.H, self._split_z(g_f), strict=True)]
        yE = sum(_dot_E(gr.E, x) for gr, x in zip(self.groups, t, strict=True)) - g_e
        if coupled:
            yh = sum(jnp.sum(h * x, axis=(0, 1)) for h, x in zip(F.h, t, strict=True))
            dd = (g_d - yh + jnp.sum(F.Pu * yE, axis=0)) / F.gamma
            dnu = dense.cho_solve(F.P, yE) - F.Pu * dd
        else:
            dd = jnp.zeros_like(g_d)
            dnu = dense.cho_solve(F.P, yE)
        df = []
        for x, YE, Yh in zip(t, F.YE, F.Yh, strict=True):
            y = x - jnp.sum(YE * dnu[:, None, None], axis=0)
            df.append(y - Yh * dd if coupled else y)
        return self._flat(df), dd, dnu

    def _kkt(self, F: BlockFactor, g_f, g_d, coupled: bool):
        # Two passes of one solve: the second is a step of iterative refinement on the
        # unfactored system (the per-contact factors lose a few digits as the slacks
        # spread; the residual is exact). One loop body: the solve compiles once.
        def refine(_, x):
            df, dd, dnu = x
            if coupled:
                Hz = self.rmatvec(F.D * self.matvec(jnp.concatenate([df, dd[None]])))
                r_d = g_d - Hz[-1]
            else:
                Hz = self._rmatvec_f(F.D * self._matvec_f(df))
                r_d = g_d
            r_f = g_f - Hz[: self.K - 1] - self.transpose_wrench(dnu)
            ef, ed, en = self._kkt_once(F, r_f, r_d, -self.wrench(df), coupled)
            return df + ef, dd + ed, dnu + en

        zero = (jnp.zeros_like(g_f), jnp.zeros_like(g_d), jnp.zeros_like(self.b))
        return jax.lax.fori_loop(0, 2, refine, zero)

    def kkt(self, F: BlockFactor, g_f, g_d):
        """``(df (nC, nb), dd (nb,), dnu (r, nb))`` of the Newton system with right-hand side ``(g_f, g_d, 0)``."""
        return self._kkt(F, g_f, g_d, True)

    def kkt_forces(self, F: BlockFactor, g_f):
        """``(df, dnu)`` of the forces' system alone ``[[A^T D A, E^T], [E, 0]] (df, dnu) = (g_f, 0)``."""
        df, _, dnu = self._kkt(F, g_f, jnp.zeros_like(g_f[0]), False)
        return df, dnu

    def solve(self, F, g):
        df, dd, _ = self.kkt(F, g[:-1], g[-1])
        return jnp.concatenate([df, dd[None]])

    # -- the certificate's pieces -------------------------------------------------------------
    def _lsq(self, g_f):
        """Least-squares multipliers ``nu (r, nb)`` of ``E^T nu ~ g_f`` and the residual ``g_f - E^T nu``."""
        nu = dense.cho_solve(self._EE, self.wrench(g_f))
        return nu, g_f - self.transpose_wrench(nu)

    def multipliers(self, w):
        """``nu (r, nb)`` with ``E^T nu`` nearest ``A^T w`` (row weights ``w (m, nb)``), least squares."""
        return self._lsq(self._rmatvec_f(w))[0]

    def dual_residual(self, g):
        _, r = self._lsq(g[:-1])
        return jnp.maximum(jnp.max(jnp.abs(r), axis=0), jnp.abs(g[-1]))

    def scale(self, c):
        return 1.0 + jnp.maximum(jnp.max(jnp.abs(c), axis=0), jnp.max(jnp.abs(self.b), axis=0))

    def project(self, lam, M, factor=None):
        # The forces' system is the factor's without the margin: one factor of D serves both.
        F = self.factor(M) if factor is None else factor
        for _ in range(2):
            y, _ = self.kkt_forces(F, self._rmatvec_f(lam))
            lam = lam - M * self._matvec_f(y)
        return lam

    def balance(self, lam, z, c):
        # d <= lam . (A f) + lam . c for a feasible (f, d) with w . lam = 1, and
        # A^T lam = E^T nu + r, E f = b: lam . (A f) = nu . b + r . f.
        nu, r = self._lsq(self._rmatvec_f(lam))
        objective = jnp.sum(lam * c, axis=0) + jnp.sum(nu * self.b, axis=0)
        return objective, jnp.sum(jnp.abs(r * z[:-1]), axis=0)

    def equilibrate(self, z):
        fix = self.transpose_wrench(dense.cho_solve(self._EE, self.b - self.wrench(z)))
        return z.at[:-1].add(fix)
