"""Grid sweeps of the margin: N-D grids of named axes, chunked, with a progress bar, over all JAX devices.

What a grid computes is a specification, checked once when it is built:
:class:`GridSpec` (a robot on one contact surface) or :class:`SceneGridSpec`
(any scene). How it runs is :class:`RunOptions` (settings, precision, chunks,
devices, progress). All three live in :mod:`gecko_jax.workflows.specs` and are
names of this module too. :func:`grid` returns one result type, an
``xarray.Dataset``, which :mod:`gecko_jax.workflows.store` also writes and reads.

Library code only (no Hydra, no plotting): the entry points in ``sweeps/``
call these functions, and the paper's figures are configs over
:func:`grid` (``configs/experiment/``). Angles in degrees, margins in N.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import typing
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._version import __version__
from ..analyses.margin import solve_batch_unchecked
from ..analyses.selection import TIE_N, best_index
from ..model import statics
from ..model.contact import DirectionalAdhesion, limit_rows
from ..model.robot import AngleMap, Robot, shift_com
from ..model.scene import map_leaves
from ..model.validation import check_limit, check_problem, check_robot, flatten_problem
from ..solve import (
    BarrierSettings,
    Schedule,
    basis_np,
    latency_jit,
    refine_indices,
    solve_scene_unchecked,
)
from ..solve.reference import lp_margin
from . import specs
from .specs import (
    _DEFAULT_FIELDS,
    _ROBOT_AXES,
    _STRUCTURE_AXES,
    _VARIABLES,
    GridSpec,
    RunOptions,
    SceneGridSpec,
    _check_fields,
    _run_attrs,
    result_attrs,
)

# The rest of specs.__all__, which this module re-exports (below) without using it.
from .specs import AXIS_UNITS as AXIS_UNITS
from .specs import CALL_POINTS as CALL_POINTS
from .specs import LATENCY_SWEEP_POINTS as LATENCY_SWEEP_POINTS
from .specs import POINT_FIELDS as POINT_FIELDS
from .specs import SCENE_AXIS_UNITS as SCENE_AXIS_UNITS
from .specs import SCENE_FIELDS as SCENE_FIELDS
from .specs import grid_axis as grid_axis

__all__ = ["grid", "grid_as_run", "evaluate", "check_against_lp", "n_flagged", "best_index", "TIE_N"]
# The specifications and their vocabulary (gecko_jax.workflows.specs) are names of this module too.
__all__ += specs.__all__


def n_flagged(result) -> int:
    """Points of a result (``xarray.Dataset``) whose solve did not converge (their margin is ``nan``)."""
    return int((~result["converged"]).sum())


def _mixed(fn32, fn64, batched, fields, n_devices):
    """A chunk run in float32, its flagged points re-run in float64 (``precision="mixed"``).

    ``batched``: which arguments carry the chunk's points (gathered for the re-run).
    The re-run's size is a power of two (a multiple of ``n_devices``): a few compilations.
    """
    ci = fields.index("converged")

    def run(*args):
        res = [np.asarray(v) for v in fn32(*args)]
        res = [v.astype(np.float64) if v.dtype.kind == "f" else v.copy() for v in res]
        found = np.flatnonzero(~res[ci])
        if found.size:
            idx = refine_indices(found, n_devices)
            sub = [a[idx] if b else a for a, b in zip(args, batched, strict=True)]
            for j, (f, v) in enumerate(zip(fields, fn64(*sub), strict=True)):
                if f != "gap_bound":
                    res[j][idx] = np.asarray(v)
            if "refined" in fields:
                res[fields.index("refined")][idx] = True
        return tuple(res)

    return run


# Which arguments of each compiled chunk carry its points: (robot, A, p, incline, angles);
# per-point (feet, tail, mass, A, p, incline, angles, N, pinv); (scene, gravity, mass).
_POINT_ARGS = (False, False, False, True, True)


_ROBOT_ARGS = (True,) * 9


_SCENE_ARGS = (False, True, True)


def _jit_on_devices(local, batched, n_out, n_devices, latency=False):
    """``jax.jit(local)``, each chunk split over ``n_devices`` (``shard_map``) when there are several.

    ``batched``: per argument, whether it carries the chunk's points (split) or is shared (replicated).
    ``latency``: compiled with the solver's latency options (:func:`gecko_jax.solve.latency_jit`;
    :attr:`RunOptions.latency`).
    """
    if n_devices > 1:
        from jax.sharding import Mesh
        from jax.sharding import PartitionSpec as P

        mesh = Mesh(np.array(jax.devices()[:n_devices]), ("batch",))
        in_specs = tuple(P("batch") if b else P() for b in batched)
        local = jax.shard_map(local, mesh=mesh, in_specs=in_specs, out_specs=(P("batch"),) * n_out)
    return latency_jit(local) if latency else jax.jit(local)


@functools.cache
def _compiled(
    lateral_internal, settings, schedule, dtype, n_devices, fields=_DEFAULT_FIELDS, precision=None, run=1, latency=False
):
    """A chunk's solve; ``run > 1``: its points are runs of ``run`` along the grid's last axis
    (``schedule.warm_start``: each point started from its predecessor in the run). ``run == 1``:
    the points are no run (a flat chunk, or mixed precision's gathered points), each started cold."""
    if run == 1 and schedule.warm_start:
        # A flat chunk's neighbours are not a grid axis's: the solver would chain them all.
        schedule = dataclasses.replace(schedule, warm_start=False)
    if precision == "mixed":
        f32 = _compiled(lateral_internal, settings, schedule, jnp.dtype(jnp.float32), n_devices, fields, run=run)
        # The re-run's gathered points are not neighbours: one run each (cold).
        f64 = _compiled(lateral_internal, settings, schedule, jnp.dtype(jnp.float64), n_devices, fields)
        return _mixed(f32, f64, _POINT_ARGS, fields, n_devices)

    # jax.jit retraces by itself for a new robot structure (tail or not, feet count).
    def local(robot, A, p, inc, ang):
        if run == 1:  # the cold chunk: one flat batch
            sol = solve_batch_unchecked(robot, A, p, inc, ang, lateral_internal, settings, dtype, schedule=schedule)
            return tuple(getattr(sol, f) for f in fields)
        n = inc.shape[0]
        inc, ang = inc.reshape(-1, run), ang.reshape((-1, run) + ang.shape[1:])
        sol = solve_batch_unchecked(robot, A, p, inc, ang, lateral_internal, settings, dtype, schedule=schedule)
        return tuple(getattr(sol, f).reshape((n,) + getattr(sol, f).shape[2:]) for f in fields)

    return _jit_on_devices(local, _POINT_ARGS, len(fields), n_devices, latency)


@functools.cache
def _compiled_robots(
    has_tail,
    lateral_internal,
    settings,
    schedule,
    dtype,
    n_devices,
    fields=_DEFAULT_FIELDS,
    tail_formulation="row",
    precision=None,
    latency=False,
):
    if precision == "mixed":
        f32, f64 = (
            _compiled_robots(
                has_tail, lateral_internal, settings, schedule, jnp.dtype(d), n_devices, fields, tail_formulation
            )
            for d in (jnp.float32, jnp.float64)
        )
        return _mixed(f32, f64, _ROBOT_ARGS, fields, n_devices)

    # One robot (and contact surface) per point, vmapped: one compilation per
    # structure (feet count, tail, actuation mode) for any COM, mass or surface.
    def one(fp, tp, mass, A, p, inc, phi, N, pinv):
        robot = Robot(fp, mass, tp if has_tail else None, tail_formulation)
        sol = solve_batch_unchecked(
            robot, A, p, inc, phi, lateral_internal, settings, dtype, basis=(N, pinv), schedule=schedule
        )
        return tuple(getattr(sol, f) for f in fields)

    return _jit_on_devices(jax.vmap(one), _ROBOT_ARGS, len(fields), n_devices, latency)


@functools.cache
def _equilibrium_matrices(has_tail, lateral_internal):
    # Cached: a new jit object per call would recompile for every chunk.
    return jax.jit(jax.vmap(lambda f, t: statics.equilibrium_matrix(f, t if has_tail else None, lateral_internal)))


def _chunks(total, chunk, fn, inputs, fields, desc, progress):
    """Run ``fn`` over ``[0, total)`` in padded chunks; ``inputs(start, stop, pad)`` gives a chunk's arguments."""
    out: dict[str, typing.Any] = {f: None for f in fields if f != "gap_bound"}
    gap = None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        tqdm = None
    bar = tqdm(total=total, desc=desc, unit="pt", disable=not progress) if tqdm else None
    flagged = 0
    for start in range(0, total, chunk):
        stop = min(start + chunk, total)
        res = fn(*inputs(start, stop, chunk - (stop - start)))
        k = stop - start
        for f, v in zip(fields, res, strict=False):
            v = np.asarray(v)
            if f == "gap_bound":
                gap = float(v[0])
                continue
            if out[f] is None:
                out[f] = np.empty((total,) + v.shape[1:], v.dtype)
            out[f][start:stop] = v[:k]
        flagged += int(np.sum(~out["converged"][start:stop]))
        if bar is not None:
            bar.update(k)
            bar.set_postfix(flagged=flagged, refresh=False)
    if bar is not None:
        bar.close()
    return out, gap


def _solve_fields(fields) -> tuple:
    return _DEFAULT_FIELDS + tuple(fields)


def evaluate(
    robot: Robot,
    adhesion,
    incline_deg,
    foot_angles_deg,
    *,
    lateral_internal: bool = True,
    fields: Sequence[str] = (),
    options: RunOptions | None = None,
):
    """The margin at a broadcast batch of points of one robot, chunk by chunk, as an ``xarray.Dataset``.

    The result has dims ``point_0 .. point_{k-1}`` (the broadcast batch shape
    of ``incline_deg (...)`` and ``foot_angles_deg (..., n_feet)``, deg), the
    inputs as coordinates ``incline_deg`` and ``foot_angles_deg``, and the
    variables and attributes of :func:`grid`. Every chunk has the same padded
    shape (one compilation), is split evenly over ``options.devices`` and
    advances a progress bar. ``fields`` adds per-point solution fields (:data:`POINT_FIELDS`).
    """
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    fields = _check_fields(fields)
    options = RunOptions(desc="margin") if options is None else options
    inc, ang, batch = flatten_problem(incline_deg, foot_angles_deg)
    options = options.for_points(inc.shape[0])
    run = batch[-1] if batch else 1
    values, gap = _evaluate_points(
        robot, adhesion, inc, ang, bool(lateral_internal), fields, options, options.desc, run
    )
    import xarray as xr

    dims = [f"point_{i}" for i in range(len(batch))]
    n_feet = robot.n_feet
    data = {}
    for k, v in values.items():
        dt, edims, unit, _ = _VARIABLES[k]
        data[k] = (dims + list(edims), v.reshape(batch + v.shape[1:]).astype(dt), dict(units=unit))
    coords = dict(
        incline_deg=(dims, inc.reshape(batch), dict(units="deg")),
        foot_angles_deg=(dims + ["foot"], ang.reshape(batch + (n_feet,)), dict(units="deg")),
    )
    spec_attrs = dict(
        package_version=__version__,
        **_run_attrs(options),
        lateral_internal=int(bool(lateral_internal)),
    )
    return xr.Dataset(data, coords=coords, attrs=dict(spec_attrs, gap_bound=gap))


#: Runs per solver call of a warm-started sweep (``Schedule.warm_start``): the solver
#: steps through a call's runs side by side, so a call holds at least a cache-sized chunk of them.
WARM_LANES = 512


def _evaluate_points(robot, adhesion, inc, ang, lateral_internal, fields, options: RunOptions, desc, run=1):
    """Points ``inc (B,)``, ``ang (B, n)`` of one robot (checked); returns ``({name: (B, ...)}, gap bound)``.

    ``run``: the length of the grid's last axis (``B`` a multiple of it, C order). With
    ``schedule.warm_start`` every call holds whole runs, solved along them.
    """
    o = options
    sfields = _solve_fields(fields)
    schedule = typing.cast(Schedule, o.schedule)  # resolved on construction
    warm = schedule.warm_start and run > 1 and inc.shape[0] % run == 0
    run = run if warm else 1
    A, p = limit_rows(adhesion)
    chunk = o.padded_chunk
    if warm:
        lanes = min(WARM_LANES, inc.shape[0] // run)
        devices = typing.cast(int, o.devices)  # resolved on construction
        chunk = run * devices * -(-lanes // devices)
    fn = _compiled(
        lateral_internal, o.settings, o.schedule, o.dtype, o.devices, sfields, o.precision, run, o.latency_at(chunk)
    )

    def inputs(start, stop, pad):
        ci = np.concatenate([inc[start:stop], np.repeat(inc[stop - 1 : stop], pad)])
        ca = np.concatenate([ang[start:stop], np.repeat(ang[stop - 1 : stop], pad, 0)])
        return robot, A, p, jnp.asarray(ci, o.dtype), jnp.asarray(ca, o.dtype)

    return _chunks(inc.shape[0], chunk, fn, inputs, sfields, desc, o.progress)


def grid(spec: GridSpec | SceneGridSpec, options: RunOptions | None = None):
    """The margin over the outer product of ``spec.axes``, as an ``xarray.Dataset``.

    The result has one dim per axis (in ``spec``'s order, coordinates with
    their ``units``), the variables ``margin`` (N, ``nan`` where
    ``converged`` is False), ``converged``, ``lower`` and ``upper`` (N; the
    certified bracket ``lower <= d* <= upper``) and every requested field
    (``forces_body`` has dims ``(..., foot, component)``; a scene's
    ``(..., contact, component)``), and the attributes :func:`result_attrs`
    plus ``gap_bound`` (N). A store (:func:`gecko_jax.workflows.store.grid_to_store`)
    holds the same Dataset.

    A :class:`GridSpec`: points of one robot share one solve; axes that change
    the robot or its surface batch over robots with ``vmap`` (one compilation
    per structure: feet count, tail, actuation mode). A :class:`SceneGridSpec`:
    one compilation per scene structure; its axes change gravity and mass only,
    so every point shares one equilibrium basis. Chunked, with a progress bar,
    over ``options.devices`` JAX devices.
    """
    if not isinstance(spec, (GridSpec, SceneGridSpec)):
        raise TypeError(f"grid takes a GridSpec or SceneGridSpec (and RunOptions); got {type(spec).__name__}")
    options = RunOptions() if options is None else options
    return grid_as_run(spec, options.for_points(spec.size))


def grid_as_run(spec: GridSpec | SceneGridSpec, options: RunOptions):
    """:func:`grid` with ``options`` taken as they are, not :meth:`RunOptions.for_points` of
    ``spec``: a store's blocks run with the options of the whole grid, so that a block of a few
    points computes what the in-memory grid computes there."""
    if isinstance(spec, GridSpec):
        values, gap = _grid_values(spec, options)
    else:
        values, gap = _scene_values(spec, options)
    return _dataset(spec, options, values, gap)


def _dataset(spec: GridSpec | SceneGridSpec, options: RunOptions, values: dict, gap):
    import xarray as xr

    dims = list(spec.dims)
    # The variables' declared dtypes (a store's too): a float32 solve's margins are held exactly in float64.
    data = {
        k: (dims + list(edims), values[k].astype(dt), dict(units=unit))
        for k, (dt, edims, _, unit, _) in spec.variables().items()
    }
    units = spec.units()
    coords = {k: (k, v, dict(units=units[k])) for k, v in spec.axes.items()}
    return xr.Dataset(data, coords=coords, attrs=dict(result_attrs(spec, options), gap_bound=gap))


def _grid_values(spec: GridSpec, options: RunOptions):
    """``({variable: array of the grid's shape (+ extra dims)}, gap bound)`` of a checked spec."""
    ax = spec.axes
    dims = list(ax)
    struct = [k for k in dims if k in _STRUCTURE_AXES]
    rob = [k for k in dims if k in _ROBOT_AXES]
    point = [k for k in dims if k not in _STRUCTURE_AXES and k not in _ROBOT_AXES]
    order = struct + rob + point
    s_shape = tuple(len(ax[k]) for k in struct)
    r_shape = tuple(len(ax[k]) for k in rob)
    p_shape = tuple(len(ax[k]) for k in point)
    # The point axes: inclines and foot angles, meshed in axis order.
    mesh = dict(zip(point, np.meshgrid(*[ax[k] for k in point], indexing="ij"), strict=False)) if point else {}
    inc = mesh.get("incline_deg", np.full(p_shape, spec.incline_deg))
    ang = typing.cast(AngleMap, spec.angle_map).angles({k: v for k, v in mesh.items() if k != "incline_deg"})
    ang = np.broadcast_to(ang, p_shape + (spec.robot.n_feet,))
    blocks, gaps = [], []
    for s_idx in np.ndindex(*s_shape):
        sv = {k: bool(ax[k][i]) for k, i in zip(struct, s_idx, strict=False)}
        rb = spec.robot if sv.get("tail", spec.robot.has_tail) else spec.robot.replace(tail_position=None)
        lat = sv.get("lateral_internal", spec.lateral_internal)
        label = options.desc + "".join(f" {k}={int(v)}" for k, v in sv.items())
        if not rob:
            flat_a = ang.reshape(-1, spec.robot.n_feet)
            run = p_shape[-1] if p_shape else 1
            flat_i = inc.reshape(-1)
            out, gap = _evaluate_points(rb, spec.adhesion, flat_i, flat_a, lat, spec.fields, options, label, run)
        else:
            out, gap = _evaluate_robots(
                rb, spec.adhesion, {k: ax[k] for k in rob}, inc, ang, lat, spec.fields, options, label
            )
        blocks.append(out)
        gaps.append(gap)
    shape = s_shape + r_shape + p_shape
    perm = [order.index(k) for k in dims]

    def assemble(f):
        x = np.stack([b[f] for b in blocks])
        x = x.reshape(shape + x.shape[2:])
        return np.transpose(x, perm + list(range(len(dims), x.ndim)))

    return {f: assemble(f) for f in blocks[0]}, max(gaps)


def _rotated_gravity(g, roll_deg, pitch_deg):
    """``R^T g`` for ``R = Ry(pitch) Rx(roll)``: gravity seen by a body turned by ``R``; ``(n, 3)``."""
    r, p = np.radians(roll_deg), np.radians(pitch_deg)
    cr, sr, cp, sp = np.cos(r), np.sin(r), np.cos(p), np.sin(p)
    # Ry^T g, then Rx^T of that.
    x = cp * g[0] - sp * g[2]
    z1 = sp * g[0] + cp * g[2]
    y = cr * g[1] + sr * z1
    z = -sr * g[1] + cr * z1
    return np.stack(np.broadcast_arrays(x, y, z), -1)


@functools.cache
def _compiled_scene(settings, schedule, dtype, n_devices, fields, precision=None, latency=False):
    # A scene grid's flat chunks are no grid axis: every point starts cold.
    schedule = dataclasses.replace(schedule, warm_start=False)
    if precision == "mixed":
        f32, f64 = (
            _compiled_scene(settings, schedule, jnp.dtype(d), n_devices, fields) for d in (jnp.float32, jnp.float64)
        )
        return _mixed(f32, f64, _SCENE_ARGS, fields, n_devices)

    # One compilation per scene structure (jax.jit retraces for a new one) for any gravity or mass.
    def local(scene, gravity, mass):
        sol = solve_scene_unchecked(scene.replace(gravity=gravity, mass=mass), settings, dtype, schedule=schedule)
        return tuple(getattr(sol, f) for f in fields)

    return _jit_on_devices(local, _SCENE_ARGS, len(fields), n_devices, latency)


def _scene_values(spec: SceneGridSpec, options: RunOptions):
    """``({variable: array of the grid's shape (+ extra dims)}, gap bound)`` of a checked scene spec."""
    o = options
    sfields = _solve_fields(spec.fields)
    ax = spec.axes
    mesh = dict(zip(ax, np.meshgrid(*ax.values(), indexing="ij"), strict=True)) if ax else {}
    shape = spec.shape
    g0 = np.asarray(spec.scene.gravity, float)
    roll = mesh.get("roll_deg", np.zeros(shape)).reshape(-1)
    pitch = mesh.get("pitch_deg", np.zeros(shape)).reshape(-1)
    gravity = _rotated_gravity(g0, roll, pitch) if {"roll_deg", "pitch_deg"} & set(ax) else np.tile(g0, (roll.size, 1))
    mass = mesh.get("mass", np.full(shape, float(np.asarray(spec.scene.mass)))).reshape(-1)
    fn = _compiled_scene(o.settings, o.schedule, o.dtype, o.devices, sfields, o.precision, o.latency)
    template = map_leaves(spec.scene, lambda x, core: np.asarray(x, float))

    def inputs(start, stop, pad):
        idx = np.arange(start, stop + pad).clip(max=gravity.shape[0] - 1)
        return template, jnp.asarray(gravity[idx], o.dtype), jnp.asarray(mass[idx], o.dtype)

    out, gap = _chunks(gravity.shape[0], o.padded_chunk, fn, inputs, sfields, o.desc, o.progress)
    return {k: v.reshape(shape + v.shape[1:]) for k, v in out.items()}, gap


def _evaluate_robots(robot, adhesion, raxes, inc, ang, lateral_internal, fields, options: RunOptions, desc):
    """Points ``(robot axes..., point axes...)``: every point its own robot and surface (vmapped).

    Returns ``({name: (points, ...)}, gap bound)``, points in C order of the robot then the point axes.
    """
    o = options
    sfields = _solve_fields(fields)
    r_shape = tuple(len(v) for v in raxes.values())
    p_size = inc.size
    total = math.prod(r_shape) * p_size
    inc_f, ang_f = inc.reshape(-1), ang.reshape(p_size, -1)
    has_tail = robot.has_tail
    fn = _compiled_robots(
        has_tail,
        lateral_internal,
        o.settings,
        o.schedule,
        o.dtype,
        o.devices,
        sfields,
        robot.tail_formulation,
        o.precision,
        o.latency,
    )
    W_of = _equilibrium_matrices(has_tail, lateral_internal)
    base = dict(mass=float(robot.mass), com_dx=0.0, com_dy=0.0)
    if isinstance(adhesion, DirectionalAdhesion):
        base.update(mu=float(adhesion.mu), alpha_deg=float(adhesion.alpha_deg), f_max=float(adhesion.f_max))
    A0, p0 = (np.asarray(x, float) for x in limit_rows(adhesion))
    fp0 = np.asarray(robot.foot_positions, float)
    tp0 = np.zeros(3) if not has_tail else np.asarray(robot.tail_position, float)

    def inputs(start, stop, pad):
        idx = np.arange(start, stop + pad).clip(max=total - 1)
        r_idx, p_idx = np.divmod(idx, p_size)
        sub = np.unravel_index(r_idx, r_shape)
        val: dict[str, typing.Any] = {k: np.full(idx.shape, base[k]) if k in base else None for k in _ROBOT_AXES}
        for (k, v), i in zip(raxes.items(), sub, strict=False):
            val[k] = v[i]
        moved = shift_com(Robot(fp0, 1.0, tp0), val["com_dx"], val["com_dy"])
        fp, tp = np.asarray(moved.foot_positions), np.asarray(moved.tail_position)
        if "mu" in base:
            A, p = DirectionalAdhesion(val["mu"], val["alpha_deg"], val["f_max"]).rows()
            A, p = np.moveaxis(np.asarray(A), -1, 0), np.moveaxis(np.asarray(p), -1, 0)
        else:
            A, p = np.broadcast_to(A0, idx.shape + A0.shape), np.broadcast_to(p0, idx.shape + p0.shape)
        N, pinv = basis_np(np.asarray(W_of(jnp.asarray(fp), jnp.asarray(tp)), float))

        def cast(x):
            return jnp.asarray(x, o.dtype)

        return tuple(map(cast, (fp, tp, val["mass"], A, p, inc_f[p_idx], ang_f[p_idx], N, pinv)))

    return _chunks(total, o.padded_chunk, fn, inputs, sfields, desc, o.progress)


def check_against_lp(robot, adhesion, incline_deg, angles_deg, smoothed, *, lateral_internal=True, method="jax"):
    """Exact margins at given points and the max |smoothed - exact| there (over finite points).

    ``method="jax"``: the solver's exact LP mode (certified to 1e-7 N), with
    HiGHS for any point it flags; ``"highs"``: scipy's HiGHS at every point.
    """
    if method == "highs":
        exact = lp_margin(robot, adhesion, incline_deg, angles_deg, lateral_internal=lateral_internal)
    elif method == "jax":
        opts = RunOptions(settings=BarrierSettings.exact(), progress=False)
        exact = np.array(
            evaluate(robot, adhesion, incline_deg, angles_deg, lateral_internal=lateral_internal, options=opts)[
                "margin"
            ].values
        )
        bad = ~np.isfinite(exact)
        if bad.any():
            inc, ang, _ = flatten_problem(incline_deg, angles_deg)
            flat = exact.reshape(-1)
            flat[bad.reshape(-1)] = lp_margin(
                robot, adhesion, inc[bad.reshape(-1)], ang[bad.reshape(-1)], lateral_internal=lateral_internal
            )
            exact = flat.reshape(exact.shape)
    else:
        raise ValueError(f"method must be 'jax' or 'highs'; got {method!r}")
    return exact, float(np.nanmax(np.abs(np.asarray(smoothed) - exact)))
