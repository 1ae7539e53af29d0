"""One chunk's solve (rows, interior point or simplex, certificate) and its one adjoint:
implicit differentiation of the barrier optimum (smoothed) or the envelope gradient (exact),
and the replay of an earlier solve.
"""

from __future__ import annotations

import functools
import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..numerics import dense, implicit
from . import _block, _crossover
from . import _simplex as simplex
from ._certificate import _vertex_certificate, certificate
from ._form import Static, _basis_axes, _chunk_rows, _lagrangian, _mask, _shared_product, _theta_rows, kkt_residual
from ._interior import interior_point
from ._kernel import _Kernel, _kernel


class ChunkOut(NamedTuple):
    """One chunk's outputs, each with the chunk's points first.

    ``value`` (the margin, N: the barrier point's ``d``, or ``lower`` when exact), ``C`` the
    stacked contact forces ``(points, nC)``, the bracket ``lower <= d* <= upper``, the Newton
    ``decrement``, the smallest row slack ``min_slack`` and the ``iterations``; with a warm
    start also the final iterate ``z (K, points)``, ``lam (m, points)`` for the next points.
    """

    value: typing.Any
    C: typing.Any
    lower: typing.Any
    upper: typing.Any
    decrement: typing.Any
    min_slack: typing.Any
    iterations: typing.Any
    z: typing.Any = None
    lam: typing.Any = None


class ChunkResiduals(NamedTuple):
    """What the adjoint of a chunk keeps from its forward solve."""

    scenes: typing.Any  # the chunk's scenes (points first)
    basis: typing.Any  # (N, pinv), shared or per point; None in the block form
    C: typing.Any  # (points, nC) forces at the solution
    d: typing.Any  # (points,) its margin variable
    lam: typing.Any  # (points, m) row multipliers (exact mode), else None
    start: typing.Any  # the warm start it was given, or None


def _chunk_outputs(B, c, Cp, basis, z, lam, it, static: Static, optimal=None):
    """A chunk's :class:`ChunkOut` from its iterate, and the adjoint's residuals ``(C, d, lam)``;
    ``optimal``: a simplex vertex's flags: its certificate is the vertex's."""
    settings = static.settings
    if optimal is not None:
        lower, upper, dec, smin, lam_c = _vertex_certificate(B, c, z, lam, optimal, _kernel(static.small))
    else:
        lower, upper, dec, smin, lam_c = certificate(B, c, z, lam, settings, np.asarray(static.mask), static.small)
    N, _ = basis
    Nz = _shared_product(N, z[:-1], static).T if static.shared_basis else jnp.einsum("bij,jb->bi", N, z[:-1])
    C = Cp + Nz
    value = lower if settings.is_exact else z[-1]
    return ChunkOut(value, C, lower, upper, dec, smin, it), (C, z[-1], lam_c.T)


def _block_forward(scenes, start, static: Static):
    """:func:`_chunk_forward` in the block form (:mod:`._block`): no basis; the forces are the unknowns."""
    settings = static.settings
    lay = _block.layout(static.structure)
    rows = _block.BlockRows(*jax.lax.stop_gradient(_block.chunk_groups(scenes, lay)), lay)
    c = rows.offsets()
    z, lam, it = interior_point(rows, c, settings, lay.mask, static.small, start)
    # Rounding moves the iterate off equilibrium by a few ulps a step: back onto it once.
    z = rows.equilibrate(z)
    lower, upper, dec, smin, _ = certificate(rows, c, z, lam, settings, lay.mask, static.small)
    C = z[:-1][np.asarray(lay.perm)].T
    # Smoothed mode only (BarrierSettings.form): the value is the barrier point's margin.
    out = ChunkOut(z[-1], C, lower, upper, dec, smin, it)
    if start is not None:
        out = out._replace(z=jax.lax.stop_gradient(z), lam=jax.lax.stop_gradient(lam))
    return out, ChunkResiduals(scenes, None, C, z[-1], None, start)


def _crossover_forward(scenes, static: Static):
    """The exact LP in the block form: its barrier point, then the vertex of its least slacks,
    by blocks (:mod:`._crossover`), certified as a vertex; no basis."""
    rows, z0, lam0, it = _crossover.barrier_point(scenes, static)
    v = _crossover.purify(rows, _crossover.vertex(rows, z0), lam0)
    lower, upper, smin = _crossover.certificate(rows, v)
    C = _crossover.forces(rows, v.z)
    out = ChunkOut(lower, C, lower, upper, jnp.zeros_like(smin), smin, it)
    return out, ChunkResiduals(scenes, None, C, v.z[-1], v.lam.T, None)


def _chunk_forward(scenes, basis, start, static: Static):
    if static.form == "block":
        if static.settings.is_exact:
            return _crossover_forward(scenes, static)
        return _block_forward(scenes, start, static)
    B, ct, Cp = _chunk_rows(scenes, basis, static)
    if static.settings.method == "simplex":
        K = B.shape[1]
        z, lam, it, optimal = simplex.vertex(B, ct, K + static.settings.max_iter)
    else:
        z, lam, it = interior_point(B, ct, static.settings, np.asarray(static.mask), static.small, start)
        optimal = None
    out, (C, d, lam_c) = _chunk_outputs(B, ct, Cp, basis, z, lam, it, static, optimal)
    if start is not None:
        # The next points' start (no cotangent: the barrier point does not depend on its start).
        out = out._replace(z=jax.lax.stop_gradient(z), lam=jax.lax.stop_gradient(lam))
    return out, ChunkResiduals(scenes, basis, C, d, lam_c, start)


@functools.partial(jax.custom_vjp, nondiff_argnums=(3,))
def _solve_chunk(scenes, basis, start, static: Static):
    """The :class:`ChunkOut` of a chunk; with a ``start`` (:func:`_warm`) it holds its iterate
    ``(z, lam)`` for the next points."""
    return _chunk_forward(scenes, basis, start, static)[0]


def _solve_chunk_fwd(scenes, basis, start, static):
    return _chunk_forward(scenes, basis, start, static)


def _multiplier(A_hat, lam, pinv, static: Static):
    """Equality multiplier from ``A_hat^T lam + W^T nu = 0`` (W full row rank)."""
    return -_shared_product(pinv.T, dense.product(A_hat.T, lam), static)


def _adjoint_point(rows, basis, C, d, C_bar, d_bar, static: Static, kern: _Kernel):
    """``w = K^{-1} (C_bar, d_bar, 0)`` for the KKT matrix ``K`` of one point.

    ``K = [[Hxx, J^T], [J, 0]]`` (symmetric) is solved in the nullspace of
    ``J = [W, 0]``: ``u = Z y`` with ``Z = blkdiag(N, 1)``, so
    ``(Z^T Hxx Z) y = Z^T r``, where ``Z^T Hxx Z = -B^T diag(1/s^2) B`` is
    the reduced barrier Hessian; then ``W^T v = r_C - (Hxx u)_C``. The basis
    is only a device to solve this linear system: the result is basis-free.
    ``rows``: the point's ``(A_hat, p_hat)`` (:func:`_theta_rows`).
    """
    N, pinv = basis
    A_hat, p_hat = rows
    wm = _mask(static, A_hat.dtype)
    s = dense.product(A_hat, C) - p_hat - wm * d
    pos = jnp.all(s > 0)
    s = jnp.where(s > 0, s, 1.0)
    D2 = 1.0 / (s * s)
    B = jnp.concatenate([_shared_product(A_hat, N, static), -wm[:, None]], 1)
    H = kern.gram(B, D2)
    r = jnp.concatenate([_shared_product(N.T, C_bar, static), d_bar[None]])
    K = H.shape[0]
    y = -dense.cho_solve(kern.factor(H, 4.0 * K * float(jnp.finfo(s.dtype).eps)), r)
    u_C, u_d = _shared_product(N, y[:-1], static), y[-1]
    v = _shared_product(pinv.T, C_bar + dense.product(A_hat.T, D2 * dense.product(B, y)), static)
    w = jnp.concatenate([u_C, u_d[None], v])
    # A point without a strictly feasible iterate (flagged, margin NaN) gets
    # no gradient rather than a NaN one.
    return jnp.where(pos, w, 0.0)


def _kkt_point(rows, basis, C, d, static: Static):
    """The barrier optimum as :func:`kkt_residual`'s ``x = (C, d, nu)``; ``rows`` as in :func:`_adjoint_point`."""
    A_hat, p_hat = rows
    s = dense.product(A_hat, C) - p_hat - _mask(static, A_hat.dtype) * d
    nu = _multiplier(A_hat, 1.0 / jnp.where(s > 0, s, 1.0), basis[1], static)
    return jnp.concatenate([C, d[None], nu])


def _block_bwd(static: Static, res: ChunkResiduals, value_bar, C_bar):
    """:func:`_chunk_bwd` in the block form: the implicit gradient of the barrier optimum, the
    KKT system solved by blocks."""
    lay = _block.layout(static.structure)
    perm = np.asarray(lay.perm)
    settings = static.settings
    C, d = res.C, res.d
    z = jnp.concatenate([jnp.zeros_like(C.T).at[perm].set(C.T), d[None]])

    def rows_of(sc):
        return _block.BlockRows(*_block.chunk_groups(sc, lay), lay)

    # Smoothed mode only: the exact block form's gradient is _block_envelope_bwd's.
    t = settings.t_final
    rows = _block.BlockRows(*jax.lax.stop_gradient(_block.chunk_groups(res.scenes, lay)), lay)
    s = rows.matvec(z) + rows.offsets()
    pos = jnp.all(s > 0, axis=0)
    s = jnp.where(s > 0, s, 1.0)
    # The barrier optimum's equality multipliers: A^T (1/s) + E^T nu = 0.
    nu = -rows.multipliers(1.0 / s)
    e = jnp.zeros_like(z).at[-1].set(t)

    def residual(x, sc):
        zz, nn = x
        rw = rows_of(sc)
        inv = 1.0 / (rw.matvec(zz) + rw.offsets())
        r_z = rw.rmatvec(inv) + jnp.concatenate([rw.transpose_wrench(nn), jnp.zeros_like(nn[:1])]) + e
        return r_z, rw.wrench(zz) - rw.b

    factor = rows.factor(1.0 / (s * s))

    def solve(xb):
        zb, _ = xb
        # dF/dx = [[-H, E^T], [E, 0]] (H the barrier Hessian): u = (-y, v) with H y + E^T v = zb, E y = 0.
        df, dd, dnu = rows.kkt(factor, zb[:-1], zb[-1])
        u = (-jnp.concatenate([df, dd[None]]), dnu)
        # A point without a strictly feasible iterate (flagged, margin NaN) gets no gradient.
        return jax.tree_util.tree_map(lambda v: jnp.where(pos, v, 0.0), u)

    z_bar = jnp.concatenate([jnp.zeros_like(C_bar.T).at[perm].set(C_bar.T), value_bar[None]])
    return implicit.root_vjp(residual, (z, nu), res.scenes, (z_bar, jnp.zeros_like(nu)), solve)


def _block_envelope_bwd(static: Static, res: ChunkResiduals, value_bar):
    """:func:`_chunk_bwd` of the exact block form: the envelope gradient at the crossover's vertex,
    ``dL/dtheta`` of ``L = d + lam . s + nu . (E f - b)`` with ``nu`` from ``A^T lam + E^T nu = 0``."""
    lay = _block.layout(static.structure)
    perm = np.asarray(lay.perm)
    z = jnp.concatenate([jnp.zeros_like(res.C.T).at[perm].set(res.C.T), res.d[None]])
    lam = res.lam.T
    rows = _block.BlockRows(*jax.lax.stop_gradient(_block.chunk_groups(res.scenes, lay)), lay)
    nu = jax.lax.stop_gradient(-rows.multipliers(lam))

    def envelope(sc):
        rw = _block.BlockRows(*_block.chunk_groups(sc, lay), lay)
        slack = rw.matvec(z) + rw.offsets()
        return z[-1] + jnp.sum(lam * slack, axis=0) + jnp.sum(nu * (rw.wrench(z) - rw.b), axis=0)

    # NOTE: forces are LP vertices (piecewise constant); their cotangent is dropped.
    return implicit.envelope_vjp(envelope, res.scenes, value_bar)


def _chunk_bwd(static: Static, res: ChunkResiduals, value_bar, C_bar):
    """The chunk's scenes' cotangent from those of its values and forces."""
    if static.form == "block":
        if static.settings.is_exact:
            return _block_envelope_bwd(static, res, value_bar)
        return _block_bwd(static, res, value_bar, C_bar)
    scenes, basis, C, d, lam = res.scenes, res.basis, res.C, res.d, res.lam
    settings = static.settings
    bax = _basis_axes(static)
    if settings.is_exact:
        # Envelope theorem: d d*/d theta = dL/d theta at the primal-dual point.
        # NOTE: forces are LP vertices (piecewise constant); their cotangent is dropped.

        def lag(sc, bs, C1, d1, lam1):
            A_hat, _ = _theta_rows(sc, static)
            nu = jax.lax.stop_gradient(_multiplier(A_hat, lam1, bs[1], static))
            return _lagrangian(sc, C1, d1, lam1, nu, static)

        def envelope(sc):
            return jax.vmap(lag, in_axes=(0, bax, 0, 0, 0))(sc, basis, C, d, lam)

        sc_bar = implicit.envelope_vjp(envelope, scenes, value_bar)
    else:
        t = settings.t_final
        nC = C.shape[1]
        kern = _kernel(static.small)
        # The rows once for both: the adjoint's compilation is the first gradient's wait.
        rows = jax.vmap(lambda sc: _theta_rows(sc, static))(scenes)
        x = jax.vmap(lambda r, bs, C1, d1: _kkt_point(r, bs, C1, d1, static), in_axes=(0, bax, 0, 0))(rows, basis, C, d)
        adj = jax.vmap(
            lambda r, bs, C1, d1, xb: _adjoint_point(r, bs, C1, d1, xb[:nC], xb[nC], static, kern),
            in_axes=(0, bax, 0, 0, 0),
        )

        def residual(xx, sc):
            return jax.vmap(lambda s1, x1: kkt_residual(x1, s1, t, static))(sc, xx)

        # No cotangent reaches the multipliers nu (they are not an output).
        x_bar = jnp.concatenate([C_bar, value_bar[:, None], jnp.zeros_like(x[:, nC + 1 :])], 1)
        sc_bar = implicit.root_vjp(residual, x, scenes, x_bar, lambda xb: adj(rows, basis, C, d, xb))
    return sc_bar


def _solve_chunk_bwd(static, res: ChunkResiduals, cts: ChunkOut):
    zeros = functools.partial(jax.tree_util.tree_map, jnp.zeros_like)
    sc_bar = _chunk_bwd(static, res, cts.value, cts.C)
    return sc_bar, zeros(res.basis), None if res.start is None else zeros(res.start)


_solve_chunk.defvjp(_solve_chunk_fwd, _solve_chunk_bwd)


@functools.partial(jax.custom_vjp, nondiff_argnums=(3,))
def _replay_chunk(scenes, basis, given, static: Static):
    """A smoothed chunk's outputs ``given`` (a solve's, :func:`_solve_chunk`), with its implicit gradient.

    The gradient of a solve that has run already: the barrier point, where the
    adjoint is taken, is the solve's output, so its pullback (a top-level
    ``jax.grad`` on the latency path, :func:`jit_by_size`) compiles the adjoint alone,
    not the interior point and its certificate again.
    """
    return given


def _replay_chunk_fwd(scenes, basis, given, static):
    # Smoothed mode: the value is the barrier point's d; no multipliers enter the adjoint.
    return given, (ChunkResiduals(scenes, basis, given.C, given.value, None, None), given)


def _replay_chunk_bwd(static, res, cts: ChunkOut):
    chunk, given = res
    sc_bar, basis_bar, _ = _solve_chunk_bwd(static, chunk, cts)
    return sc_bar, basis_bar, jax.tree_util.tree_map(jnp.zeros_like, given)


_replay_chunk.defvjp(_replay_chunk_fwd, _replay_chunk_bwd)
