"""The linear algebra seam of the interior point and its certificate: a form's rows.

The interior point (:mod:`._interior`) and the certificate (:mod:`._certificate`) are written
once against this interface; a form says how its rows ``s = B z + c`` are stored and how its
Newton systems are solved:

* :class:`DenseRows` (this module): the equilibrium nullspace form, a dense ``B (m, K, nb)``
  in nullspace coordinates ``z`` (``K - 1`` of them, then the margin ``d``), its Newton matrix
  ``B^T D B`` one dense ``K x K`` Cholesky a point (``O(n^3)`` in the contacts);
* :class:`gecko_jax.solve._block.BlockRows`: the original force variables with equilibrium
  as constraints, a per-contact block KKT (``O(n)``).

Every method works batch-minor: the points are the last axis.

Interface (both forms):
    ``shape``: ``(m, K, nb)``; ``dtype``.
    ``origin``: ``None`` (``z = 0`` holds equilibrium) or a ``(K, nb)`` point that does, with
        ``d = 0``: the interior point starts from it.
    ``matvec(z) -> (m, nb)``, ``rmatvec(w) -> (K, nb)``: ``B z`` and ``B^T w``.
    ``factor(D)``: a factor of the Newton matrix of row weights ``D (m, nb)``;
        ``solve(factor, g) -> (K, nb)``: the Newton direction ``H^{-1} g``, in the
        equilibrium's nullspace (a step keeps equilibrium).
    ``dual_residual(g) -> (nb,)``: the largest entry of ``g`` (a gradient ``B^T lam + e``) in
        the nullspace of the equilibrium.
    ``scale(c) -> (nb,)``: the problem's force scale, N, for the tolerances.
    ``project(lam, M, factor=None) -> (m, nb)``: ``lam`` moved, in the metric ``M``, onto the
        multipliers that balance (dual feasible but for the margin's normalization); ``factor``:
        this form's :meth:`factor` of ``M``, where the caller has it.
    ``balance(lam, z, c) -> (objective, residual)``: weak duality's ``lam . c`` in this form and
        the bound on what the balance's rounding residual can add at the primal point ``z``.
    ``equilibrate(z) -> (K, nb)``: ``z`` moved back onto equilibrium (a neighbour's iterate).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..numerics import dense
from ._kernel import _Kernel, _kernel


class DenseRows:
    """Rows ``s = B z + c`` with a dense ``B (m, K, nb)``: the equilibrium nullspace form."""

    origin = None

    def __init__(self, B, kern: _Kernel):
        self.B = B
        self.kern = kern

    @property
    def shape(self) -> tuple:
        return self.B.shape

    @property
    def dtype(self):
        return self.B.dtype

    def _reg(self) -> float:
        return 4.0 * self.B.shape[1] * float(jnp.finfo(self.B.dtype).eps)

    def matvec(self, z):
        return self.kern.matvec(self.B, z)

    def rmatvec(self, w):
        return self.kern.rmatvec(self.B, w)

    def factor(self, D):
        return self.kern.factor(self.kern.gram(self.B, D), self._reg())

    def solve(self, factor, g):
        return dense.cho_solve(factor, g)

    def dual_residual(self, g):
        return jnp.max(jnp.abs(g), axis=0)

    def scale(self, c):
        return 1.0 + jnp.max(jnp.abs(c), axis=0)

    def project(self, lam, M, factor=None):
        # The leading (K - 1) block of B^T D B is G^T D G (G = B[:, :-1]): its factor is
        # the leading block of the full one.
        K = self.B.shape[1]
        if K == 1:
            # A statically determinate scene: equilibrium fixes the forces, no internal ones
            # remain, and every multiplier balances (G has no columns).
            return lam
        G = self.B[:, :-1]
        if factor is None:
            factor = dense.cholesky(self.kern.gram(G, M), self._reg(), unroll=False)
        # Two steps with one factor (the second is iterative refinement): in float32 the
        # first leaves a residual that the certificate would reject.
        for _ in range(2):
            lam = lam - M * self.kern.matvec(G, dense.cho_solve(factor, self.kern.rmatvec(G, lam), size=K - 1))
        return lam

    def balance(self, lam, z, c):
        # Weak duality for the rounded multipliers: d <= lam . c + r . z for any feasible z,
        # with r = G^T lam the residual that rounding leaves; |r| . |z| at the primal point
        # found (the optimum's z is not known; near it the two agree).
        resid = jnp.sum(jnp.abs(self.kern.rmatvec(self.B[:, :-1], lam) * z[:-1]), axis=0)
        return jnp.sum(lam * c, axis=0), resid

    def equilibrate(self, z):
        return z


def as_rows(B, small: bool):
    """A form's rows, or a dense ``B (m, K, nb)`` as :class:`DenseRows` (``small``: its kernel, :func:`_kernel`)."""
    return DenseRows(B, _kernel(small)) if isinstance(B, jax.Array | np.ndarray) else B
