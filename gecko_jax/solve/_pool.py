"""The refill pool: a chunk's lanes take the next points as theirs converge."""

from __future__ import annotations

import functools
import typing
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._chunk import ChunkResiduals, _chunk_bwd, _chunk_outputs
from ._form import Static, _chunk_rows
from ._interior import IPState, _ip_start, _ip_step
from ._kernel import _Kernel, _kernel
from ._linear import DenseRows
from .settings import BarrierSettings


class PoolOut(NamedTuple):
    """What the pool keeps of every point, stacked like its chunks."""

    z: typing.Any  # (n, K, ch)
    lam: typing.Any  # (n, m, ch)
    it: typing.Any  # (n, ch)


class _PoolCarry(NamedTuple):
    B: typing.Any  # (m, K, ch): the slots' rows
    c: typing.Any  # (m, ch)
    state: IPState  # the slots' iterates
    idx: typing.Any  # (ch,): each slot's point (``total``: empty)
    ptr: typing.Any  # the next point to load
    outs: PoolOut


#: A pool refills its slots once this share of them (1 / POOL_REFILL) has stopped.
POOL_REFILL = 8


#: Chunks one pool serves at most; a larger batch is cut into equal groups, one pool
#: each, one after the other. A pool holds its points' rows and starts at once (its
#: chunks' ``B``), so this bounds its memory (docs/solver.md, "A pool of slots"), while its
#: drain (the last steps, with slots left empty) stays a small part of its steps.
POOL_CHUNKS = 64


def _pool(B, c, start, settings: BarrierSettings, mask, kern: _Kernel):
    """The interior point of ``n`` chunks of ``ch`` points over one pool of ``ch`` slots.

    A chunk's ``while_loop`` runs until its slowest point stops (8 iterations on
    average, 11-13 for the slowest of a cache-sized chunk of StickyBot). Here a
    slot whose point has stopped takes the next point of the batch as soon as
    ``ch / POOL_REFILL`` slots have stopped, so every step works on about as
    many points as there are slots, and one compiled step serves the batch.
    Each point takes the same steps from the same start as in its chunk.

    ``B (n, m, K, ch)``, ``c (n, m, ch)``, ``start``: :func:`_ip_start`'s state
    of every chunk stacked the same way. Returns ``z (n, K, ch)``,
    ``lam (n, m, ch)`` and ``iterations (n, ch)``.
    """
    n, _, _, ch = B.shape
    total = n * ch
    refill = max(1, ch // POOL_REFILL)

    def take(x, i):
        return jnp.moveaxis(x[i // ch, ..., i % ch], 0, -1)

    def put(x, i, v):
        # The index ``total`` marks an empty slot: its write is dropped.
        return x.at[i // ch, ..., i % ch].set(jnp.moveaxis(v, -1, 0), mode="drop")

    def write(outs: PoolOut, i, state: IPState) -> PoolOut:
        return PoolOut(put(outs.z, i, state.z), put(outs.lam, i, state.lam), put(outs.it, i, state.it))

    def load(carry: _PoolCarry) -> _PoolCarry:
        state, idx, ptr = carry.state, carry.idx, carry.ptr
        q = jnp.nonzero(state.done, size=refill, fill_value=ch)[0]
        outs = write(carry.outs, idx[q], jax.tree_util.tree_map(lambda x: x[..., q], state))
        new = ptr + jnp.arange(refill, dtype=ptr.dtype)
        valid = new < total
        src = jnp.minimum(new, total - 1)
        fresh = jax.tree_util.tree_map(lambda x: take(x, src), start)
        fresh = fresh._replace(done=fresh.done | ~valid)
        state = jax.tree_util.tree_map(lambda x, f: x.at[..., q].set(f), state, fresh)
        Bs = carry.B.at[..., q].set(take(B, src))
        cs = carry.c.at[..., q].set(take(c, src))
        idx = idx.at[q].set(jnp.where(valid, new, total))
        return _PoolCarry(Bs, cs, state, idx, jnp.minimum(ptr + refill, total), outs)

    def body(carry: _PoolCarry) -> _PoolCarry:
        more = (carry.ptr < total) & (jnp.sum(carry.state.done) >= refill)
        carry = jax.lax.cond(more, load, lambda x: x, carry)
        return carry._replace(state=_ip_step(DenseRows(carry.B, kern), carry.c, carry.state, settings, mask))

    def cond(carry: _PoolCarry):
        return (carry.ptr < total) | ~jnp.all(carry.state.done)

    # Carries derived from the data (not fresh constants) stay valid under shard_map.
    zero = start.it[0, 0]
    idx = jnp.arange(ch, dtype=zero.dtype) + zero
    state0 = jax.tree_util.tree_map(lambda x: take(x, idx), start)
    first = _PoolCarry(take(B, idx), take(c, idx), state0, idx, zero + ch, PoolOut(start.z, start.lam, start.it))
    final = jax.lax.while_loop(cond, body, first)
    return write(final.outs, final.idx, final.state)


def _pool_forward(xs, basis, static: Static):
    """The chunk outputs of chunks ``xs`` (scenes ``(n, ch, ...)``; ``basis`` shared, or per
    point ``(n, ch, ...)``) solved in one pool (:func:`_pool`), and the adjoint's residuals."""
    settings, mask, kern = static.settings, np.asarray(static.mask), _kernel(static.small)
    per_point = not static.shared_basis

    def rows(a):
        B, c, Cp = _chunk_rows(a[0], a[1] if per_point else basis, static)
        return B, c, Cp, _ip_start(DenseRows(B, kern), c, settings, mask)

    B, c, Cp, start = jax.lax.map(rows, (xs, basis if per_point else None))
    z, lam, it = _pool(B, c, start, settings, mask, kern)

    def outputs(a):
        B1, c1, Cp1, bs, z1, lam1, it1 = a
        return _chunk_outputs(B1, c1, Cp1, bs if per_point else basis, z1, lam1, it1, static)

    out, (C, d, lam_c) = jax.lax.map(outputs, (B, c, Cp, basis if per_point else None, z, lam, it))
    return out, (xs, basis, C, d, lam_c)


@functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
def _solve_pool(xs, basis, static: Static):
    """The chunk outputs of chunks ``xs``, stacked ``(n, ch, ...)``, solved in one pool
    (:func:`_pool`), with the implicit gradient of :func:`_solve_chunk`, chunk by chunk."""
    return _pool_forward(xs, basis, static)[0]


def _solve_pool_fwd(xs, basis, static):
    return _pool_forward(xs, basis, static)


def _solve_pool_bwd(static, res, cts):
    xs, basis, C, d, lam = res
    per_point = not static.shared_basis

    def chunk(a):
        x, bs, C1, d1, lam1, value_bar, C_bar = a
        return _chunk_bwd(static, ChunkResiduals(x, bs if per_point else basis, C1, d1, lam1, None), value_bar, C_bar)

    sc_bar = jax.lax.map(chunk, (xs, basis if per_point else None, C, d, lam, cts.value, cts.C))
    return sc_bar, jax.tree_util.tree_map(jnp.zeros_like, basis)


_solve_pool.defvjp(_solve_pool_fwd, _solve_pool_bwd)
