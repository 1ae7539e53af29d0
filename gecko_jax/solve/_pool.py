"""The refill pool: a chunk's lanes take the next points as theirs converge."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ._chunk import _chunk_outputs, _solve_chunk_bwd
from ._form import Static, _chunk_rows
from ._interior import _ip_start, _ip_step
from ._kernel import _Kernel, _kernel
from .settings import BarrierSettings

#: A pool refills its slots once this share of them (1 / POOL_REFILL) has stopped.
POOL_REFILL = 8


#: Chunks one pool serves at most; a larger batch is cut into equal groups, one pool
#: each, one after the other. A pool holds its points' rows and starts at once (its
#: chunks' ``B``), so this bounds its memory (64 chunks of StickyBot: 33 MB in float64;
#: 10^6 points in one pool raised a process's peak from 1.7 to 3.2 GB), while its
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

    def write(outs, i, state):
        return tuple(put(o, i, state[k]) for o, k in zip(outs, (0, 2, 5), strict=True))

    def load(carry):
        Bs, cs, state, idx, ptr, outs = carry
        q = jnp.nonzero(state[4], size=refill, fill_value=ch)[0]
        outs = write(outs, idx[q], tuple(x[..., q] for x in state))
        new = ptr + jnp.arange(refill, dtype=ptr.dtype)
        valid = new < total
        src = jnp.minimum(new, total - 1)
        fresh = [take(x, src) for x in start]
        fresh[4] = fresh[4] | ~valid
        state = tuple(x.at[..., q].set(f) for x, f in zip(state, fresh, strict=True))
        Bs = Bs.at[..., q].set(take(B, src))
        cs = cs.at[..., q].set(take(c, src))
        idx = idx.at[q].set(jnp.where(valid, new, total))
        return Bs, cs, state, idx, jnp.minimum(ptr + refill, total), outs

    def body(carry):
        more = (carry[4] < total) & (jnp.sum(carry[2][4]) >= refill)
        Bs, cs, state, idx, ptr, outs = jax.lax.cond(more, load, lambda x: x, carry)
        return Bs, cs, _ip_step(Bs, cs, state, settings, mask, kern), idx, ptr, outs

    def cond(carry):
        return (carry[4] < total) | ~jnp.all(carry[2][4])

    # Carries derived from the data (not fresh constants) stay valid under shard_map.
    zero = start[5][0, 0]
    idx = jnp.arange(ch, dtype=zero.dtype) + zero
    first = (take(B, idx), take(c, idx), tuple(take(x, idx) for x in start), idx, zero + ch)
    outs = (start[0], start[2], start[5])
    _, _, state, idx, _, outs = jax.lax.while_loop(cond, body, first + (outs,))
    return write(outs, idx, state)


def _pool_forward(xs, basis, static: Static):
    """The chunk outputs of chunks ``xs`` (scenes ``(n, ch, ...)``; ``basis`` shared, or per
    point ``(n, ch, ...)``) solved in one pool (:func:`_pool`), and the adjoint's residuals."""
    settings, mask, kern = static.settings, np.asarray(static.mask), _kernel(static.small)
    per_point = not static.shared_basis

    def rows(a):
        B, c, Cp = _chunk_rows(a[0], a[1] if per_point else basis, static)
        return B, c, Cp, _ip_start(B, c, settings, mask, kern)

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
        res1 = (x, bs if per_point else basis, C1, d1, lam1, None)
        return _solve_chunk_bwd(static, res1, (value_bar, C_bar))[0]

    sc_bar = jax.lax.map(chunk, (xs, basis if per_point else None, C, d, lam, cts[0], cts[1]))
    return sc_bar, jax.tree_util.tree_map(jnp.zeros_like, basis)


_solve_pool.defvjp(_solve_pool_fwd, _solve_pool_bwd)
