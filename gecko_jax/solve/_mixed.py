"""Mixed precision: solve in float32, re-solve in float64 exactly the points float32 flags."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from ..model import scene as sc
from ..model import statics
from ..model.scene import Scene
from ..model.validation import (
    is_concrete,
)
from ._compile import solve_scene_compiled
from ._form import _basis, equilibrium_batched
from ._schedule import bucket, flagged_points, replace_points, solve_scene_unchecked
from .settings import BarrierSettings, Schedule
from .solution import SceneSolution

#: Traced inputs (under ``jit``/``grad``) cannot size the re-solve from the
#: flags: it then has room for this fraction of the batch (at least one
#: point); flagged points beyond it stay flagged (``converged`` False).
MIXED_CAPACITY = 0.0625


def refine_indices(found, multiple: int = 1) -> np.ndarray:
    """The flagged flat indices ``found`` (numpy, non-empty) padded to a power of two
    (rounded up to a multiple of ``multiple``, e.g. the devices) with copies of the first:
    its duplicates scatter the same values, and a few re-solve sizes cover every count."""
    cap = -(-bucket(found.size) // multiple) * multiple
    return np.concatenate([found, np.full(cap - found.size, found[0])])


def _as_float64(x):
    return x.astype(jnp.float64) if jnp.issubdtype(x.dtype, jnp.floating) else x


@jax.jit
def _cast_solution(sol: SceneSolution) -> SceneSolution:
    return jax.tree_util.tree_map(_as_float64, sol)


@functools.partial(jax.jit, static_argnames=("settings", "schedule"))
def _refine(scene: Scene, sol32: SceneSolution, idx, settings: BarrierSettings, schedule: Schedule) -> SceneSolution:
    """``sol32`` (float32, the scene's batch shape) with the flat points ``idx`` re-solved in float64."""
    f64 = jnp.float64
    batch = sc.batch_shape(scene)
    size = math.prod(batch)
    out = jax.tree_util.tree_map(lambda x: _as_float64(x.reshape((size,) + x.shape[len(batch) :])), sol32)
    flat = sc.broadcast_flat(scene, batch, f64)
    # The basis a float64 solve of the whole scene would use: its one SVD where the
    # equilibrium is shared, else the points' own (computed for the re-solved points only).
    basis = None if equilibrium_batched(scene) else _basis(statics.scene_equilibrium(sc.take(flat, 0))[0])
    # The gathered points are not neighbours: each starts cold.
    cold = dataclasses.replace(schedule, warm_start=False)
    sol64 = solve_scene_unchecked(sc.take(flat, idx), settings, f64, basis, schedule=cold)
    out, take = replace_points(out, idx, sol64)
    out = dataclasses.replace(out, refined=out.refined.at[idx].set(take))
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)


def solve_mixed_unchecked(scene: Scene, settings: BarrierSettings, schedule: Schedule = Schedule()) -> SceneSolution:
    """Solve in float32; re-solve in float64 exactly the points float32 flags.

    Every returned array is float64. At a refined point (``refined`` True)
    every field is the float64 solve's, with the same settings and the same
    equilibrium basis as a float64 solve of the whole scene (started cold,
    whatever ``schedule.warm_start`` says); elsewhere the float32 solve's, cast.
    """
    size = math.prod(sc.batch_shape(scene))
    sol32 = solve_scene_compiled(size, scene, settings=settings, dtype=jnp.float32, schedule=schedule)
    flagged = ~sol32.converged.reshape(size)
    if is_concrete(flagged):
        found = np.flatnonzero(np.asarray(flagged))
        if found.size == 0:
            return _cast_solution(sol32)
        idx = jnp.asarray(refine_indices(found))
    else:
        idx = flagged_points(flagged, MIXED_CAPACITY)
    return _refine(scene, sol32, idx, settings=settings, schedule=schedule)
