"""The dense kernels a solve uses (chosen by batch size and dtype) and the tolerances of each dtype."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from ..numerics import dense

#: Chunks of at most this many points take the kernel's loops and plain sums,
#: and the public calls a compilation for latency (:func:`jit_by_size`):
#: a researcher's few points wait on the compiler, a grid's many on the solve.
LATENCY_BATCH = 256


class _Kernel(NamedTuple):
    matvec: Callable
    rmatvec: Callable
    gram: Callable
    factor: Callable


def is_small(size: int, dtype) -> bool:
    """Whether a call of ``size`` points takes the latency path: float64, at most :data:`LATENCY_BATCH`.

    float32 keeps the unrolled kernel and one compilation at every size: with the
    loops its rounding flagged 1.4% of the harder fuzz, against 1.1%, and one
    compilation keeps jit and eager float32 bit for bit equal (mixed precision's merge).
    """
    return size <= LATENCY_BATCH and jnp.dtype(dtype) == jnp.float64


def _kernel(small: bool) -> _Kernel:
    """:mod:`gecko_jax.numerics.dense` for a call: unrolled folds and Cholesky (fast to
    run), or for a small call (:func:`is_small`) loops and sums (about half
    the compile time, docs/solver.md "Latency"); the same arithmetic to rounding."""
    if not small:
        # Past UNROLL_MAX the loop factor solves by substitution: faster to run, more loops to compile.
        return _Kernel(dense.matvec, dense.rmatvec, dense.gram, functools.partial(dense.cholesky, inverse=False))
    part = functools.partial
    return _Kernel(
        part(dense.matvec, fold=False),
        part(dense.rmatvec, fold=False),
        part(dense.gram, fold=False),
        part(dense.cholesky, unroll=False),
    )


def _e_last(K, like):
    return jnp.zeros((K,) + like.shape, like.dtype).at[-1].set(1.0)


def feasibility_tol(dtype) -> float:
    """Relative tolerance on equilibrium and on hard rows (times the force scale)."""
    return 1e-8 if dtype == jnp.float64 else 1e-3


def exact_tol(dtype, scale):
    return 1e-7 + _rounding(dtype, scale)


def _headroom(dtype) -> float:
    """Default ``bracket_tol`` over ``m / t_final`` in smoothed mode: float64
    centres to a decrement of 1e-3, float32 only to its rounding floor."""
    return 1.125 if dtype == jnp.float64 else 2.0


def _rounding(dtype, scale):
    # Rounding allowance, N: a few hundred ulps of the problem's force scale.
    return 256.0 * float(jnp.finfo(dtype).eps) * scale
