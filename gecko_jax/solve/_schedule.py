"""The batch driver: chunk sizes from the working set, warm-started runs, the pool or the chunks."""

from __future__ import annotations

import dataclasses
import functools
import math
import typing

import jax
import jax.numpy as jnp

from ..model import scene as sc
from ..model import statics
from ..model.scene import Scene, Structure
from . import _block
from . import _simplex as simplex
from ._chunk import ChunkOut, _replay_chunk, _solve_chunk
from ._form import Static, _shared_product, equilibrium_batched, form_of, scene_basis, static_of
from ._interior import WarmStart
from ._kernel import _headroom, _rounding, exact_tol, feasibility_tol, is_small
from ._pool import POOL_CHUNKS, _solve_pool
from .settings import BarrierSettings, Schedule
from .solution import SceneSolution

#: Elements of a chunk's row matrix ``B`` (rows x unknowns x points) when
#: ``Schedule.loop_points`` is None, on CPU: every iteration passes over
#: ``B`` several times, so a chunk whose arrays stay in a core's L2 cache runs faster than
#: a large fixed chunk (docs/solver.md, "Chunks"). 65,536 elements: 481 StickyBot points,
#: 187 of the hexapod.
CHUNK_ELEMENTS = 65536


#: Points per chunk where the backend is not a CPU (not tuned: docs/solver.md, "Chunks").
CHUNK_POINTS_ACCELERATOR = 2048


def chunk_points(
    size: int, structure: Structure, settings: BarrierSettings, form: str | None = None, schedule: Schedule = Schedule()
) -> int:
    """Points per ``while_loop`` for a batch of ``size`` points of one ``structure``:
    ``schedule.loop_points`` if set, else by :data:`CHUNK_ELEMENTS` (CPU; the simplex's
    :data:`gecko_jax.solve._simplex.CHUNK_ELEMENTS`) over the working set of a point (the
    nullspace form's rows matrix ``B``, rows x nullspace unknowns and the margin; the block
    form's rows and equilibrium columns), the batch cut into equal chunks (a multiple of 8
    points), so padding stays under 8 points a chunk. ``form``: the solve's
    (:func:`form_of`; None: float64's)."""
    if schedule.loop_points is not None:
        return int(schedule.loop_points)
    if jax.default_backend() == "cpu":
        if (form or form_of(structure, settings, jnp.float64, schedule)) == "block":
            # The block form's working set a point: its rows (3 per row), the equilibrium
            # columns and their solves (2 r per unknown), the blocks' inverses (3 per unknown).
            per_point = 3 * structure.n_rows + (2 * len(structure.wrench_rows) + 3) * structure.n_unknowns
            return _equal_chunks(size, max(16, CHUNK_ELEMENTS // per_point))
        unknowns = structure.n_unknowns - len(structure.wrench_rows) + 1
        elements = simplex.CHUNK_ELEMENTS if settings.method == "simplex" else CHUNK_ELEMENTS
        target = max(8, elements // max(1, structure.n_rows * unknowns))
    else:
        target = CHUNK_POINTS_ACCELERATOR
    return _equal_chunks(size, target)


def _equal_chunks(size: int, target: int) -> int:
    """Points per chunk for chunks of about ``target``: the batch cut into equal chunks (a multiple of 8)."""
    n_chunks = -(-size // target)
    return 8 * -(-size // (8 * n_chunks)) if n_chunks > 1 else size


def _solve_runs(flat: Scene, basis, per_point: bool, static: Static, batch: tuple):
    """The chunk's outputs for a batch solved along its last axis (:attr:`Schedule.warm_start`).

    The ``lanes = prod(batch[:-1])`` runs (C order: run ``l`` holds the flat
    points ``l * steps ... (l + 1) * steps - 1``) are solved side by side,
    in groups of at most :func:`chunk_points` lanes; step ``j`` solves the
    ``j``-th point of every run of a group, started from its run's point ``j - 1``.
    """
    steps = batch[-1]
    lanes = math.prod(batch[:-1])
    group = chunk_points(lanes, static.structure, static.settings, static.form)
    n_groups = -(-lanes // group)
    pad = n_groups * group - lanes

    def runs(x):
        # (lanes * steps, ...) -> (groups, steps, group, ...), the last lane copied into the padding.
        x = x.reshape((lanes, steps) + x.shape[1:])
        x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, 0)]).reshape((n_groups, group, steps) + x.shape[2:])
        return jnp.swapaxes(x, 1, 2)

    xs = jax.tree_util.tree_map(runs, flat)
    bs = jax.tree_util.tree_map(runs, basis) if per_point else None
    K = _block.layout(static.structure).n_unknowns + 1 if static.form == "block" else basis[0].shape[-1] + 1
    m = static.structure.n_rows
    tol = static.settings.tolerance(jax.tree_util.tree_leaves(flat)[0].dtype)

    def one_group(x):
        scenes, bases = x
        # Carries derived from the data (not fresh constants) stay valid under shard_map,
        # which needs them to vary over the mesh as the points do (a shared leaf does not).
        leaves = jax.tree_util.tree_leaves(scenes)
        zero = functools.reduce(jnp.add, [0.0 * jnp.sum(x[0].reshape(group, -1), -1) for x in leaves])
        start = WarmStart(jnp.zeros((K, group), zero.dtype) + zero, jnp.ones((m, group), zero.dtype) + zero, zero > 1.0)

        def step(carry, y):
            out = typing.cast(ChunkOut, _solve_chunk(y[0], basis if y[1] is None else y[1], carry, static))
            # Only a converged point seeds its successor: a stalled one would pass its stall on.
            seed = jnp.isfinite(out.value) & (out.decrement <= tol)
            return WarmStart(out.z, out.lam, seed), out._replace(z=None, lam=None)

        return jax.lax.scan(step, start, (scenes, bases))[1]

    out = jax.lax.map(one_group, (xs, bs))

    def back(x):
        # (groups, steps, group, ...) -> (lanes * steps, ...)
        x = jnp.swapaxes(x, 1, 2).reshape((n_groups * group, steps) + x.shape[3:])[:lanes]
        return x.reshape((lanes * steps,) + x.shape[2:])

    return jax.tree_util.tree_map(back, out)


def solve_scene_unchecked(
    scene: Scene,
    settings: BarrierSettings,
    dtype,
    basis=None,
    given=None,
    aux: bool = False,
    schedule: Schedule = Schedule(),
) -> typing.Any:
    """The batch solve behind :func:`solve_scene`, without input checks (callers validate).

    ``basis``: optional ``(N, pinv)`` of the equilibrium matrix (shared,
    ``(nC, K)``/``(nC, r)``, or per point with the batch in front), computed
    by the caller (e.g. :func:`basis_np` on the host). ``aux``: also return the
    flat chunk outputs (a :class:`~gecko_jax.solve._chunk.ChunkOut`);
    ``given``: those of an earlier solve of the same scene (smoothed mode), taken
    instead of solving (:func:`_replay_chunk`: its gradient without the solve).
    """
    batch = sc.batch_shape(scene)
    size = math.prod(batch)
    flat = sc.broadcast_flat(scene, batch, dtype)
    # A shared equilibrium matrix is traced once: for the basis and for the residual below.
    W0 = None if equilibrium_batched(scene) else statics.scene_equilibrium(sc.take(flat, 0))[0]
    if form_of(scene.structure(), settings, dtype, schedule) == "block":
        # The block form needs no basis (the forces are its unknowns): a given one is not used.
        basis, per_point = None, False
    else:
        basis, per_point = scene_basis(scene, flat, dtype, basis, W0)
    static = static_of(
        scene, settings, shared_basis=not per_point, small=is_small(size, dtype), dtype=dtype, schedule=schedule
    )
    chunk = chunk_points(size, static.structure, settings, static.form, schedule)
    if given is not None:
        if settings.is_exact:
            raise ValueError("given (a replayed solve) serves smoothed settings only: exact mode needs multipliers")
        out = _replay_chunk(flat, basis, ChunkOut(*given), static)
    elif schedule.warm_start and len(batch) > 0 and batch[-1] > 1 and all(static.mask):
        out = _solve_runs(flat, basis, per_point, static, batch)
    elif size <= chunk:
        out = _solve_chunk(flat, basis, None, static)
    else:
        # Pad with copies of the last point to whole chunks; one while_loop per chunk,
        # or one per group of chunks in a pool (in equal groups of whole chunks).
        n_chunks = -(-size // chunk)
        pool = schedule.refill and not static.small and static.form == "nullspace"
        groups = -(-n_chunks // POOL_CHUNKS) if pool else 1
        n_chunks = groups * -(-n_chunks // groups)
        pad = n_chunks * chunk - size

        def grow(x):
            return jnp.concatenate([x, jnp.repeat(x[-1:], pad, 0)]).reshape((n_chunks, chunk) + x.shape[1:])

        xs = jax.tree_util.tree_map(grow, flat)
        bs = jax.tree_util.tree_map(grow, basis) if per_point else basis
        if pool:

            def group(x):
                return x.reshape((groups, n_chunks // groups) + x.shape[1:])

            gs = jax.tree_util.tree_map(group, (xs, bs if per_point else None))
            out = jax.lax.map(lambda a: _solve_pool(a[0], a[1] if per_point else basis, static), gs)
            out = jax.tree_util.tree_map(lambda x: x.reshape((n_chunks,) + x.shape[2:]), out)
        elif per_point:
            out = jax.lax.map(lambda a: _solve_chunk(a[0], a[1], None, static), (xs, bs))
        else:
            out = jax.lax.map(lambda b: _solve_chunk(b, basis, None, static), xs)
        out = jax.tree_util.tree_map(lambda x: x.reshape((n_chunks * chunk,) + x.shape[2:])[:size], out)
    out = typing.cast(ChunkOut, out)
    value, C, lower, upper = out.value, out.C, out.lower, out.upper
    dec, smin, it = out.decrement, out.min_slack, out.iterations
    Cs = jax.lax.stop_gradient(C)
    b = jax.vmap(statics.scene_load)(flat)
    # A shared equilibrium matrix is one product for the batch, not one per point.
    WC = (
        _shared_product(Cs, W0.T, static)
        if W0 is not None
        else jnp.einsum("bij,bj->bi", jax.vmap(statics.scene_equilibrium)(flat)[0], Cs)
    )
    eq = jnp.max(jnp.abs(WC - b), axis=-1)
    f_contact, f_body = jax.vmap(statics.scene_forces)(flat, C)
    moments = jax.vmap(statics.scene_moments)(flat, C)
    m = scene.n_rows
    pmax = jnp.max(jnp.stack([jnp.max(jnp.abs(c.p), axis=-1) for c in flat.contacts]), axis=0)
    force_scale = 1.0 + flat.mass * flat.gravity_magnitude + jnp.max(jnp.abs(flat.inertial), axis=-1) + pmax
    allowance = _rounding(dtype, force_scale)
    eq_tol = feasibility_tol(dtype) * force_scale
    # Smoothed: upper - margin <= m/t certifies d* - m/t <= margin <= d*
    # (margin <= lower <= d* always). Exact: the bracket's width itself.
    if settings.bracket_tol is not None:
        width_tol = settings.bracket_tol + allowance
    elif settings.is_exact:
        width_tol = exact_tol(dtype, force_scale)
    else:
        width_tol = _headroom(dtype) * m / settings.t_final + allowance
    width = upper - (lower if settings.is_exact else value)
    # The primal point certifies ``lower`` only if it holds equilibrium.
    lower = jnp.where(eq <= eq_tol, lower, -jnp.inf)
    # A simplex vertex has zero slacks on its working set (to rounding); an interior point none.
    vertex = settings.method == "simplex" or (static.form == "block" and settings.is_exact)
    held = smin >= -allowance if vertex else smin > 0
    # A bound below the primal point's value certifies nothing (width < 0: an infeasible LP's iterates).
    converged = jnp.isfinite(value) & jnp.isfinite(upper) & (jnp.abs(width) <= width_tol) & held & (eq <= eq_tol)
    if not settings.is_exact:
        converged = converged & (dec <= settings.tolerance(dtype))

    def rs(x, extra=()):
        return x.reshape(batch + extra)

    gap = 0.0 if settings.is_exact else m / settings.t_final
    n = scene.n_contacts
    sol = SceneSolution(
        margin=rs(jnp.where(converged, value, jnp.nan)),
        lower=rs(lower),
        upper=rs(upper),
        forces=rs(f_contact, (n, 3)),
        forces_body=rs(f_body, (n, 3)),
        moments=rs(moments, (n, 3)),
        gap_bound=jnp.full(batch, gap, dtype),
        eq_residual=rs(eq),
        decrement=rs(dec),
        min_slack=rs(smin),
        iterations=rs(it),
        converged=rs(converged),
        refined=jnp.zeros(batch, bool),
    )
    if static.form == "block" and settings.is_exact and given is None:
        sol = _resolve_flagged(sol, flat, settings, dtype, batch)
    return (sol, out) if aux else sol


#: The share of a batch the exact block form's crossover may leave to the simplex (a traced
#: batch's fixed capacity; beyond it a point stays flagged, never wrong).
CROSSOVER_CAPACITY = 0.0625


#: Points the exact block form's simplex re-solve takes at a time: a loop runs as many such
#: groups as there are flagged points (up to the capacity), so a batch pays for the points it
#: flags, not for the capacity.
RESOLVE_POINTS = 2


def _resolve_flagged(sol: SceneSolution, flat: Scene, settings, dtype, batch):
    """``sol`` of the exact block form with the points its crossover did not certify re-solved by the
    simplex in the nullspace form (their own bases), every field theirs; at most
    :data:`CROSSOVER_CAPACITY` of the batch, :data:`RESOLVE_POINTS` at a time."""
    size = math.prod(batch)
    out = jax.tree_util.tree_map(lambda x: x.reshape((size,) + x.shape[len(batch) :]), sol)
    simplex = dataclasses.replace(settings, method="simplex", form="nullspace")
    flagged = ~out.converged
    idx = flagged_points(flagged, CROSSOVER_CAPACITY)
    group = min(RESOLVE_POINTS, idx.shape[0])
    count = jnp.minimum(jnp.sum(flagged), idx.shape[0])

    # Their bases once, outside the loop (an SVD a point: no library call inside a loop).
    picked = sc.take(flat, idx)
    basis, _ = scene_basis(picked, picked, dtype)

    def resolve(i, out):
        sub = jax.lax.dynamic_slice_in_dim(idx, i * group, group)
        bs = tuple(jax.lax.dynamic_slice_in_dim(b, i * group, group) for b in basis)
        return replace_points(out, sub, solve_scene_unchecked(sc.take(flat, sub), simplex, dtype, bs))[0]

    def body(i, out):
        # A fixed trip count (reverse-mode differentiable); the groups past the flagged points skip.
        return jax.lax.cond(i * group < count, resolve, lambda _, o: o, i, out)

    out = jax.lax.fori_loop(0, idx.shape[0] // group, body, out)
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)


def bucket(n: int) -> int:
    """``n`` rounded up to a power of two (0 stays 0): re-solves of a few sizes, a few compilations."""
    return 0 if n == 0 else 1 << (n - 1).bit_length()


def flagged_points(flagged, share: float):
    """The flat indices of the ``flagged (size,)`` points of a traced batch, room for ``share`` of it
    (at least one point; :func:`bucket`), padded with the first flagged one (or point 0)."""
    cap = bucket(max(1, math.ceil(share * flagged.shape[0])))
    return jnp.nonzero(flagged, size=cap, fill_value=jnp.argmax(flagged))[0]


def replace_points(out: SceneSolution, idx, new: SceneSolution):
    """``out`` (flat) with every field of its flagged points ``idx`` taken from ``new`` (their
    re-solve); returns it and ``take (len(idx),)``: False only where a padding index points at a
    point that was not flagged, which keeps its own values."""
    take = ~out.converged[idx]

    def merge(old, fresh):
        keep = take.reshape(take.shape + (1,) * (fresh.ndim - 1))
        return old.at[idx].set(jnp.where(keep, fresh, old[idx]))

    return jax.tree_util.tree_map(merge, out, new), take
