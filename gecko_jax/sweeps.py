"""Grid sweeps of the margin: N-D grids of named axes, chunked, with a progress bar, over all JAX devices.

Library code only (no Hydra, no plotting): the entry points in ``sweeps/``
call these functions, and the paper's figures are configs over
:func:`grid` (``configs/experiment/``). Angles in degrees, margins in N.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from . import solver as _solver
from . import statics
from .contact import DirectionalAdhesion
from .reference import lp_margin
from .robot import AngleMap, Robot, shift_com
from .solver import BarrierSettings, basis_np, check_settings, solve_batch_unchecked
from .validation import check_limit, check_problem, check_robot, flatten_problem

__all__ = [
    "SweepResult",
    "GridResult",
    "evaluate",
    "grid",
    "grid_checked",
    "grid_axis",
    "check_axes",
    "check_grid",
    "check_against_lp",
    "AXIS_UNITS",
    "POINT_FIELDS",
]

#: Units of the grid axes; an angle DOF of the robot's :class:`AngleMap` is in deg.
AXIS_UNITS = {
    "incline_deg": "deg",
    "com_dx": "m",
    "com_dy": "m",
    "mass": "kg",
    "mu": "1",
    "alpha_deg": "deg",
    "f_max": "N",
    "tail": "engaged (1) / lifted (0)",
    "lateral_internal": "lateral (1) / fore-aft only (0)",
}
_ROBOT_AXES = ("com_dx", "com_dy", "mass", "mu", "alpha_deg", "f_max")
_STRUCTURE_AXES = ("tail", "lateral_internal")
#: Per-point fields of :class:`gecko_jax.MarginSolution` a sweep can return (besides the defaults).
POINT_FIELDS = (
    "forces_body",
    "forces_foot",
    "tail_force",
    "eq_residual",
    "decrement",
    "min_slack",
    "iterations",
    "refined",
)
_DEFAULT_FIELDS = ("margin", "converged", "gap_bound", "lower", "upper")


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """Margins over a grid; every array has the grid's shape.

    ``margin`` is ``nan`` where ``converged`` is False; ``lower``/``upper``
    are the certified bracket on the exact margin at every point.
    """

    margin: np.ndarray
    converged: np.ndarray
    gap_bound: float
    lower: np.ndarray
    upper: np.ndarray
    extra: dict = dataclasses.field(default_factory=dict)

    @property
    def n_flagged(self) -> int:
        """Points whose solve did not converge (their margin is ``nan``)."""
        return int(np.sum(~self.converged))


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
            idx = _solver.refine_indices(found, n_devices)
            sub = [a[idx] if b else a for a, b in zip(args, batched, strict=True)]
            for j, (f, v) in enumerate(zip(fields, fn64(*sub), strict=True)):
                if f != "gap_bound":
                    res[j][idx] = np.asarray(v)
            if "refined" in fields:
                res[fields.index("refined")][idx] = True
        return tuple(res)

    return run


@functools.cache
def _compiled(lateral_internal, settings, dtype, n_devices, fields=_DEFAULT_FIELDS, precision=None):
    if precision == "mixed":
        f32 = _compiled(lateral_internal, settings, jnp.dtype(jnp.float32), n_devices, fields)
        f64 = _compiled(lateral_internal, settings, jnp.dtype(jnp.float64), n_devices, fields)
        return _mixed(f32, f64, (False, False, False, True, True), fields, n_devices)

    # jax.jit retraces by itself for a new robot structure (tail or not, feet count).
    def local(robot, A, p, inc, ang):
        sol = solve_batch_unchecked(robot, A, p, inc, ang, lateral_internal, settings, dtype)
        return tuple(getattr(sol, f) for f in fields)

    if n_devices > 1:
        from jax.sharding import Mesh
        from jax.sharding import PartitionSpec as P

        mesh = Mesh(np.array(jax.devices()[:n_devices]), ("batch",))
        local = jax.shard_map(
            local,
            mesh=mesh,
            in_specs=(P(), P(), P(), P("batch"), P("batch")),
            out_specs=(P("batch"),) * len(fields),
        )
    return jax.jit(local)


@functools.cache
def _compiled_robots(
    has_tail,
    lateral_internal,
    settings,
    dtype,
    n_devices,
    fields=_DEFAULT_FIELDS,
    tail_formulation="row",
    precision=None,
):
    if precision == "mixed":
        f32, f64 = (
            _compiled_robots(has_tail, lateral_internal, settings, jnp.dtype(d), n_devices, fields, tail_formulation)
            for d in (jnp.float32, jnp.float64)
        )
        return _mixed(f32, f64, (True,) * 9, fields, n_devices)

    # One robot (and contact surface) per point, vmapped: one compilation per
    # structure (feet count, tail, actuation mode) for any COM, mass or surface.
    def one(fp, tp, mass, A, p, inc, phi, N, pinv):
        robot = Robot(fp, mass, tp if has_tail else None, tail_formulation)
        sol = solve_batch_unchecked(robot, A, p, inc, phi, lateral_internal, settings, dtype, basis=(N, pinv))
        return tuple(getattr(sol, f) for f in fields)

    local = jax.vmap(one)
    if n_devices > 1:
        from jax.sharding import Mesh
        from jax.sharding import PartitionSpec as P

        mesh = Mesh(np.array(jax.devices()[:n_devices]), ("batch",))
        local = jax.shard_map(local, mesh=mesh, in_specs=(P("batch"),) * 9, out_specs=(P("batch"),) * len(fields))
    return jax.jit(local)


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


def evaluate(
    robot,
    adhesion,
    incline_deg,
    foot_angles_deg,
    *,
    lateral_internal: bool = True,
    settings: BarrierSettings | None = None,
    dtype=jnp.float64,
    chunk_size: int | None = None,
    progress: bool = True,
    devices: int | None = None,
    desc: str = "margin",
    fields: Sequence[str] = (),
    precision: str | None = None,
) -> SweepResult:
    """Evaluate the smoothed margin over a broadcast batch of points of one robot, chunk by chunk.

    Every chunk has the same padded shape (one compilation), is split evenly
    over ``devices`` JAX devices (default: all of ``jax.devices()``), and
    advances a tqdm progress bar. Returns numpy arrays of the batch shape;
    ``fields`` adds per-point solution fields (:data:`POINT_FIELDS`) to ``extra``.
    ``precision="mixed"``: each chunk in float32, its flagged points again in
    float64 (:func:`gecko_jax.solve_margin`; ``fields=("refined",)`` marks them).
    """
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    return _evaluate_points(
        robot,
        adhesion,
        incline_deg,
        foot_angles_deg,
        lateral_internal=lateral_internal,
        settings=settings,
        dtype=dtype,
        chunk_size=chunk_size,
        progress=progress,
        devices=devices,
        desc=desc,
        fields=fields,
        precision=precision,
    )


def _evaluate_points(
    robot,
    adhesion,
    incline_deg,
    foot_angles_deg,
    *,
    lateral_internal,
    settings,
    dtype,
    chunk_size,
    progress,
    devices,
    desc,
    fields,
    precision=None,
) -> SweepResult:
    """:func:`evaluate` after its input checks."""
    fields = _check_fields(fields)
    dtype, settings, chunk, n_dev = _run_settings(settings, dtype, chunk_size, devices, precision)
    inc, ang, batch = flatten_problem(incline_deg, foot_angles_deg)
    fn = _compiled(bool(lateral_internal), settings, dtype, n_dev, fields, precision)
    A, p = adhesion.rows()

    def inputs(start, stop, pad):
        ci = np.concatenate([inc[start:stop], np.repeat(inc[stop - 1 : stop], pad)])
        ca = np.concatenate([ang[start:stop], np.repeat(ang[stop - 1 : stop], pad, 0)])
        return robot, A, p, jnp.asarray(ci, dtype), jnp.asarray(ca, dtype)

    out, gap = _chunks(inc.shape[0], chunk, fn, inputs, fields, desc, progress)
    return _result(out, gap, batch)


def _check_fields(extra):
    bad = sorted(set(extra) - set(POINT_FIELDS))
    if bad:
        raise ValueError(f"fields {bad} are not per-point solution fields; accepted: {list(POINT_FIELDS)}")
    return _DEFAULT_FIELDS + tuple(f for f in POINT_FIELDS if f in extra)


def _run_settings(settings, dtype, chunk_size, devices, precision=None):
    _solver._check_precision(precision, None if precision is None else dtype, settings)
    dtype = jnp.dtype(dtype)
    settings = _solver._default_settings(settings, dtype, precision)
    # Mixed: inputs in float64, the first pass in float32 with these settings.
    check_settings(settings, jnp.float32 if precision == "mixed" else dtype)
    chunk = int(chunk_size or settings.chunk_size)
    if chunk < 1:
        raise ValueError(f"chunk_size must be >= 1 point; got {chunk_size}")
    n_dev = len(jax.devices()) if devices is None else int(devices)
    if not 1 <= n_dev <= len(jax.devices()):
        raise ValueError(f"devices must be in [1, {len(jax.devices())}]; got {devices}")
    return dtype, settings, -(-chunk // n_dev) * n_dev, n_dev


def _result(out, gap, batch):
    def rs(x):
        return x.reshape(batch + x.shape[1:])

    extra = {f: rs(v) for f, v in out.items() if f not in ("margin", "converged", "lower", "upper")}
    return SweepResult(rs(out["margin"]), rs(out["converged"]), gap, rs(out["lower"]), rs(out["upper"]), extra)


@dataclasses.dataclass(frozen=True)
class GridResult:
    """A margin over an N-D grid of named axes.

    ``coords`` maps each axis name, in the grid's axis order, to its values
    (units: :data:`AXIS_UNITS`; angle DOFs in deg). ``margin``, ``converged``,
    ``lower`` and ``upper`` have the grid's shape (N; ``margin`` is ``nan``
    where ``converged`` is False, ``lower <= d* <= upper`` is the certified
    bracket); ``extra`` holds any requested per-point fields, each with the
    grid's shape in front (e.g. ``forces_body (..., n_feet, 3)``).
    """

    coords: dict
    margin: np.ndarray
    converged: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    gap_bound: float
    angle_map: AngleMap
    extra: dict = dataclasses.field(default_factory=dict)

    @property
    def dims(self) -> tuple:
        return tuple(self.coords)

    @property
    def shape(self) -> tuple:
        return tuple(len(v) for v in self.coords.values())

    @property
    def n_flagged(self) -> int:
        return int(np.sum(~self.converged))

    def units(self) -> dict:
        return {k: AXIS_UNITS.get(k, "deg") for k in self.coords}


def grid_axis(start: float, stop: float, step: float) -> np.ndarray:
    """``start, start + step, ..., stop`` (stop included when it lies on the step)."""
    if not step > 0:
        raise ValueError(f"step must be > 0; got {step}")
    if not stop >= start:
        raise ValueError(f"empty axis: stop {stop} < start {start}")
    count = int(round((stop - start) / step)) + 1
    return np.linspace(start, stop, count)


def check_axes(
    robot: Robot, adhesion, axes: Mapping, angle_map: AngleMap, incline_deg=None, lateral_internal: bool = True
) -> dict:
    """Validate grid axes before any solve; return them as 1-D float arrays.

    Each error names the axis (``axes.<name>``) and its accepted range.
    """
    angle_map.check_robot(robot)
    known = tuple(AXIS_UNITS) + angle_map.names
    out = {}
    for name, values in axes.items():
        if name not in known:
            raise ValueError(
                f"axes.{name} is not a grid axis; accepted: {', '.join(known)} "
                f"(angle DOFs of this robot: {', '.join(angle_map.names) or 'none'})"
            )
        try:
            v = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            v = None
        if v is None or v.ndim > 1:
            raise ValueError(f"axes.{name} must be a 1-D list of numbers; got {values!r}")
        v = v.reshape(-1)
        if v.size == 0:
            raise ValueError(f"axes.{name} must hold at least one value")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"axes.{name} must be finite (no NaN or inf); got {v.tolist()}")
        if name == "incline_deg" and (v.min() < -180 or v.max() > 180):
            raise ValueError(f"axes.incline_deg must lie in [-180, 180] deg; got {v.min():g} .. {v.max():g}")
        if name == "mass" and not v.min() > 0:
            raise ValueError(f"axes.mass must be > 0 kg; got {v.min():g}")
        if name in _STRUCTURE_AXES and not np.all((v == 0) | (v == 1)):
            raise ValueError(f"axes.{name} takes 0 or 1 ({AXIS_UNITS[name]}); got {v.tolist()}")
        if name == "tail" and not robot.has_tail and v.max() == 1:
            raise ValueError("axes.tail = 1 (engaged) needs a robot with a tail_position; this robot has none")
        if name in ("mu", "alpha_deg", "f_max"):
            if not isinstance(adhesion, DirectionalAdhesion):
                raise ValueError(
                    f"axes.{name} varies a DirectionalAdhesion parameter; the contact surface is "
                    f"a {type(adhesion).__name__}"
                )
            for x in v:
                try:
                    check_limit(adhesion.replace(**{name: float(x)}))
                except ValueError as e:
                    raise ValueError(f"axes.{e}") from None
        out[name] = v
    if incline_deg is not None and "incline_deg" not in out:
        check_problem(incline_deg, np.zeros(robot.n_feet), robot.n_feet)
    # Translating the COM is a change of reference point for the moments: it
    # keeps the rank of the equilibrium matrix, so one check per structure holds for every COM.
    lats = out.get("lateral_internal", [float(lateral_internal)])
    tails = out.get("tail", [1.0 if robot.has_tail else 0.0])
    for lat in sorted(set(bool(x) for x in lats)):
        for tail in sorted(set(bool(x) for x in tails)):
            check_robot(robot if tail else robot.replace(tail_position=None), lat)
    return out


def grid(
    robot: Robot,
    adhesion,
    axes: Mapping[str, Sequence[float]],
    *,
    angle_map: AngleMap | None = None,
    incline_deg: float = 90.0,
    lateral_internal: bool = True,
    fields: Sequence[str] = (),
    settings: BarrierSettings | None = None,
    dtype=jnp.float64,
    chunk_size: int | None = None,
    progress: bool = True,
    devices: int | None = None,
    desc: str = "grid",
    precision: str | None = None,
) -> GridResult:
    """The margin over the outer product of named axes (the grid's shape is the axes' lengths, in order).

    Axes (any subset, any order): ``incline_deg`` (deg, in [-180, 180]);
    every DOF of ``angle_map`` (deg; default :meth:`AngleMap.free`, DOFs
    ``phi_1 .. phi_n``); ``com_dx``, ``com_dy`` (m, body frame: the COM moves
    over fixed contacts, so every contact moves by minus the offset);
    ``mass`` (kg); ``mu``, ``alpha_deg``, ``f_max`` (of a
    ``DirectionalAdhesion``); ``tail`` (1 engaged, 0 lifted) and
    ``lateral_internal`` (1 lateral internal forces, 0 fore-aft only).
    What is not an axis takes its value from ``robot``, ``adhesion``,
    ``incline_deg``, ``lateral_internal`` and the map's DOF defaults.

    Points of one robot share one solve (:func:`evaluate`); axes that change
    the robot or its surface batch over robots with ``vmap`` (one compilation
    per structure: feet count, tail, actuation mode). Chunked, with a progress
    bar, over ``devices`` JAX devices. Errors (``ValueError`` naming
    ``axes.<name>``) are raised before any solve.
    """
    angle_map, ax = check_grid(robot, adhesion, axes, angle_map, incline_deg, lateral_internal, fields)
    return grid_checked(
        robot,
        adhesion,
        ax,
        angle_map=angle_map,
        incline_deg=incline_deg,
        lateral_internal=lateral_internal,
        fields=fields,
        settings=settings,
        dtype=dtype,
        chunk_size=chunk_size,
        progress=progress,
        devices=devices,
        desc=desc,
        precision=precision,
    )


def check_grid(robot, adhesion, axes, angle_map, incline_deg, lateral_internal, fields=()):
    """Every check of :func:`grid`; returns ``(angle map, axes as 1-D float arrays)``."""
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    angle_map = AngleMap.free(robot.n_feet) if angle_map is None else angle_map
    ax = check_axes(robot, adhesion, axes, angle_map, incline_deg, lateral_internal)
    _check_fields(fields)
    return angle_map, ax


def grid_checked(
    robot,
    adhesion,
    ax,
    *,
    angle_map,
    incline_deg,
    lateral_internal,
    fields,
    settings,
    dtype,
    chunk_size,
    progress,
    devices,
    desc,
    precision=None,
) -> GridResult:
    """:func:`grid` on axes that :func:`check_axes` has already accepted (1-D float arrays): no checks
    here, so that a store's many blocks of one checked grid pay for the checks once."""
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
    inc = mesh.get("incline_deg", np.full(p_shape, float(incline_deg)))
    ang = angle_map.angles({k: v for k, v in mesh.items() if k != "incline_deg"})
    ang = np.broadcast_to(ang, p_shape + (robot.n_feet,))
    blocks = []
    for s_idx in np.ndindex(*s_shape):
        sv = {k: bool(ax[k][i]) for k, i in zip(struct, s_idx, strict=False)}
        rb = robot if sv.get("tail", robot.has_tail) else robot.replace(tail_position=None)
        lat = sv.get("lateral_internal", bool(lateral_internal))
        label = desc + "".join(f" {k}={int(v)}" for k, v in sv.items())
        kw = dict(settings=settings, dtype=dtype, chunk_size=chunk_size, progress=progress, devices=devices)
        kw.update(precision=precision)
        if not rob:
            res = _evaluate_points(rb, adhesion, inc, ang, lateral_internal=lat, desc=label, fields=fields, **kw)
        else:
            res = _evaluate_robots(rb, adhesion, {k: ax[k] for k in rob}, inc, ang, lat, fields, label, **kw)
        blocks.append(res)
    shape = s_shape + r_shape + p_shape

    def stack(get):
        return np.stack([get(b) for b in blocks]).reshape(shape + get(blocks[0]).shape[len(r_shape + p_shape) :])

    perm = [order.index(k) for k in dims]

    def put(x):
        return np.transpose(x, perm + list(range(len(dims), x.ndim)))

    extra = {f: put(stack(lambda b, f=f: b.extra[f])) for f in blocks[0].extra}
    return GridResult(
        coords={k: ax[k] for k in dims},
        margin=put(stack(lambda b: b.margin)),
        converged=put(stack(lambda b: b.converged)),
        lower=put(stack(lambda b: b.lower)),
        upper=put(stack(lambda b: b.upper)),
        gap_bound=max(b.gap_bound for b in blocks),
        angle_map=angle_map,
        extra=extra,
    )


def _evaluate_robots(
    robot,
    adhesion,
    raxes,
    inc,
    ang,
    lateral_internal,
    fields,
    desc,
    *,
    settings,
    dtype,
    chunk_size,
    progress,
    devices,
    precision=None,
) -> SweepResult:
    """Points ``(robot axes..., point axes...)``: every point its own robot and surface (vmapped)."""
    fields = _check_fields(fields)
    dtype, settings, chunk, n_dev = _run_settings(settings, dtype, chunk_size, devices, precision)
    r_shape = tuple(len(v) for v in raxes.values())
    p_size = inc.size
    total = int(np.prod(r_shape, dtype=int)) * p_size
    inc_f, ang_f = inc.reshape(-1), ang.reshape(p_size, -1)
    has_tail = robot.has_tail
    fn = _compiled_robots(
        has_tail, bool(lateral_internal), settings, dtype, n_dev, fields, robot.tail_formulation, precision
    )
    W_of = _equilibrium_matrices(has_tail, bool(lateral_internal))
    base = dict(mass=float(robot.mass), com_dx=0.0, com_dy=0.0)
    if isinstance(adhesion, DirectionalAdhesion):
        base.update(mu=float(adhesion.mu), alpha_deg=float(adhesion.alpha_deg), f_max=float(adhesion.f_max))
    A0, p0 = (np.asarray(x, float) for x in adhesion.rows())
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
            return jnp.asarray(x, dtype)

        return tuple(map(cast, (fp, tp, val["mass"], A, p, inc_f[p_idx], ang_f[p_idx], N, pinv)))

    out, gap = _chunks(total, chunk, fn, inputs, fields, desc, progress)
    return _result(out, gap, r_shape + inc.shape)


def check_against_lp(robot, adhesion, incline_deg, angles_deg, smoothed, *, lateral_internal=True, method="jax"):
    """Exact margins at given points and the max |smoothed - exact| there (over finite points).

    ``method="jax"``: the solver's exact LP mode (certified to 1e-7 N), with
    HiGHS for any point it flags; ``"highs"``: scipy's HiGHS at every point.
    """
    if method == "highs":
        exact = lp_margin(robot, adhesion, incline_deg, angles_deg, lateral_internal=lateral_internal)
    elif method == "jax":
        exact = np.asarray(
            evaluate(
                robot,
                adhesion,
                incline_deg,
                angles_deg,
                lateral_internal=lateral_internal,
                settings=BarrierSettings.exact(),
                progress=False,
            ).margin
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
