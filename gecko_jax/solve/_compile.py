"""Compilation by size: the latency program for a few points, the throughput program for many."""

from __future__ import annotations

import functools

import jax
import numpy as np

from ..model import scene as sc
from ..model import statics
from ..model.scene import Scene
from ..model.validation import (
    is_concrete,
)
from ._form import equilibrium_batched, form_of, host_basis
from ._kernel import is_small
from ._schedule import solve_scene_unchecked
from .settings import Schedule

#: XLA:CPU options of the latency path. XLA's loop emitters compile the solver's many small
#: fusions faster than its (default) fusion emitters and run small batches as fast (large
#: batches run faster with the defaults); LLVM's optimization level 1 compiles faster still
#: without slowing a small batch, where level 0 would (docs/solver.md, "Latency").
LATENCY_OPTIONS = {"xla_cpu_use_fusion_emitters": False, "xla_backend_optimization_level": 1}


#: The error of an XLA that refused :data:`LATENCY_OPTIONS` (its first latency
#: compilation said so); from then on every compilation takes XLA's defaults.
_OPTIONS_REFUSED: list = []


def latency_options() -> dict:
    """:data:`LATENCY_OPTIONS` on the CPU backend, unless this XLA refused them."""
    if _OPTIONS_REFUSED or jax.default_backend() != "cpu":
        return {}
    return dict(LATENCY_OPTIONS)


def _options_jit(fn, **jit_kwargs):
    """``jax.jit`` with :func:`latency_options`, compiled again without them where XLA refuses
    them (an older jaxlib without the option). Asking XLA on the first real compilation
    rather than probing it in advance saves a fresh process a compilation."""
    opts = latency_options()
    jitted = [jax.jit(fn, **jit_kwargs, compiler_options=opts or None)]

    @functools.wraps(fn)
    def call(*args, **kwargs):
        try:
            return jitted[-1](*args, **kwargs)
        except jax.errors.JaxRuntimeError as err:
            refused = (
                len(jitted) == 1
                and opts
                and any(f"option {k}" in str(err) or f"option: '{k}'" in str(err) for k in opts)
            )
            if not refused:
                raise
            _OPTIONS_REFUSED.append(str(err))
            jitted.append(jax.jit(fn, **jit_kwargs))
            return jitted[-1](*args, **kwargs)

    call._cache_size = lambda: jitted[-1]._cache_size()  # pyright: ignore[reportAttributeAccessIssue]
    return call


def latency_jit(fn, **jit_kwargs):
    """``jax.jit(fn, **jit_kwargs)`` with :data:`LATENCY_OPTIONS`, built on the first call
    (the options need the backend, which importing must not start).

    For top-level computations over a few points that are compiled once and called
    often (a design optimizer's step): XLA's loop emitters halve their compile time.
    """
    jitted: list = []

    @functools.wraps(fn)
    def call(*args, **kwargs):
        if not jitted:
            jitted.append(_options_jit(fn, **jit_kwargs))
        return jitted[0](*args, **kwargs)

    call._cache_size = lambda: jitted[0]._cache_size() if jitted else 0  # pyright: ignore[reportAttributeAccessIssue]
    return call


def jit_by_size(fn, static_argnames, prepare=None):
    """``fn`` jitted twice, the latency compilation chosen for float64 batches of at most
    :data:`LATENCY_BATCH` points.

    ``prepare(*args, **static) -> dict``: keyword arrays for ``fn`` computed on the host from
    the concrete arguments of a latency call (the equilibrium basis: numpy's SVD, where a
    traced one would cost its LAPACK call's lowering and jaxlib's import of scipy.linalg,
    a third of a fresh process's first margin).

    ``fn`` takes ``given`` and ``aux`` as :func:`solve_scene_unchecked` does.

    Returns ``call(size, *args, **static_kwargs)`` (``dtype`` among them). XLA takes compiler options
    on a top-level computation only, so the latency path serves concrete
    arguments: a plain call, and ``jax.grad`` at the top level (a ``custom_vjp``
    whose rules see concrete values there). Its forward is the plain call's own
    compilation, which also returns the solve's chunk outputs; its backward
    replays them (``given``, :func:`_replay_chunk`): one compilation of the
    adjoint, without the solve. Exact mode's envelope needs the multipliers:
    its forward is ``jax.vjp`` of ``fn``, and its backward that pullback. Under
    an outer ``jit`` or ``vmap`` the default compilation serves, and the
    gradient is ``jax.vjp`` of it: the same function either way.
    """
    throughput = jax.jit(fn, static_argnames=static_argnames)

    def forward(args, extra, static):
        return jax.vjp(lambda *a: fn(*a, **extra, **dict(static)), *args)

    def replay(args, extra, given, static, ct):
        return jax.vjp(lambda *a: fn(*a, **extra, **dict(static), given=given), *args)[1](ct)

    def extra_of(args, static):
        return prepare(*args, **dict(static)) if prepare is not None else {}

    def replays(static) -> bool:
        return not dict(static)["settings"].is_exact

    @functools.cache
    def latency():
        if not latency_options():
            return None
        return (
            _options_jit(functools.partial(fn, aux=True), static_argnames=static_argnames),
            _options_jit(forward, static_argnums=2),
            _options_jit(lambda pullback, ct: pullback(ct)),
            _options_jit(replay, static_argnums=3),
        )

    def route(small, *trees):
        return latency() if small and is_concrete(trees) else None

    def solved(lat, args, static):
        extra = extra_of(args, static)
        return lat[0](*args, **extra, **dict(static)), extra

    @functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
    def routed(small, static, *args):
        lat = route(small, args)
        if lat:
            return solved(lat, args, static)[0][0]
        return throughput(*args, **dict(static))

    def routed_fwd(small, static, *args):
        lat = route(small, args)
        if lat and replays(static):
            (value, out), extra = solved(lat, args, static)
            return value, (args, extra, out)
        if lat:
            return lat[1](args, extra_of(args, static), static)
        return jax.vjp(lambda *a: throughput(*a, **dict(static)), *args)

    def routed_bwd(small, static, res, ct):
        lat = route(small, res, ct)
        if lat and replays(static):
            return lat[3](*res, static, ct)
        return lat[2](res, ct) if lat else res(ct)

    routed.defvjp(routed_fwd, routed_bwd)

    def call(size: int, *args, **static):
        small = is_small(size, static["dtype"])
        lat = route(small, args)
        if lat:  # concrete arguments: nothing differentiates them, no custom_vjp needed
            return solved(lat, args, static)[0][0]
        return routed(small, tuple(sorted(static.items())), *args)

    return call


def _prepare_scene(scene: Scene, settings, dtype, schedule=Schedule()) -> dict:
    """The latency call's host basis of a concrete scene whose equilibrium the batch shares."""
    if equilibrium_batched(scene) or form_of(scene.structure(), settings, dtype, schedule) == "block":
        return {}
    one = sc.map_leaves(scene, lambda x, core: np.asarray(x, float)[(0,) * (np.ndim(x) - core)])
    return {"basis": host_basis(statics.scene_equilibrium(one, xp=np)[0], dtype)}


solve_scene_compiled = jit_by_size(
    solve_scene_unchecked, static_argnames=("settings", "dtype", "schedule"), prepare=_prepare_scene
)
