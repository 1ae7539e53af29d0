"""Grid sweeps of the margin: N-D grids of named axes, chunked, with a progress bar, over all JAX devices.

What a grid computes is a specification, checked once when it is built:
:class:`GridSpec` (a robot on one contact surface) or :class:`SceneGridSpec`
(any scene). How it runs is :class:`RunOptions` (settings, precision, chunks,
devices, progress). :func:`grid` returns one result type, an
``xarray.Dataset``, which :mod:`gecko_jax.workflows.store` also writes and reads.

Library code only (no Hydra, no plotting): the entry points in ``sweeps/``
call these functions, and the paper's figures are configs over
:func:`grid` (``configs/experiment/``). Angles in degrees, margins in N.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import typing
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._version import __version__
from ..analyses.margin import solve_batch_unchecked
from ..analyses.selection import TIE_N, best_index
from ..model import statics
from ..model.contact import DirectionalAdhesion, limit_rows
from ..model.robot import AngleMap, Robot, shift_com
from ..model.scene import Scene, batch_shape, map_leaves, scene_to_dict
from ..model.validation import check_limit, check_problem, check_robot, check_scene, flatten_problem
from ..solve import (
    BarrierSettings,
    basis_np,
    is_small,
    latency_jit,
    refine_indices,
    resolve_settings,
    solve_scene_unchecked,
)
from ..solve.reference import lp_margin

__all__ = [
    "GridSpec",
    "SceneGridSpec",
    "RunOptions",
    "CALL_POINTS",
    "grid",
    "grid_as_run",
    "evaluate",
    "grid_axis",
    "check_against_lp",
    "n_flagged",
    "best_index",
    "TIE_N",
    "AXIS_UNITS",
    "POINT_FIELDS",
    "SCENE_AXIS_UNITS",
    "SCENE_FIELDS",
    "result_attrs",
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
#: ``name -> (numpy dtype, extra dims, units, fill)`` of every per-point variable a result can hold;
#: an extra dim ``foot`` has the robot's feet count (``contact``, a scene's contacts, in a scene
#: grid), ``component`` 3 (body frame X, Y, Z; a contact's L, T, N for ``forces``).
_VARIABLES = dict(
    margin=("f8", (), "N", np.nan),
    converged=("bool", (), "", False),
    lower=("f8", (), "N", np.nan),
    upper=("f8", (), "N", np.nan),
    forces=("f8", ("foot", "component"), "N", np.nan),
    forces_body=("f8", ("foot", "component"), "N", np.nan),
    forces_foot=("f8", ("foot", "component"), "N", np.nan),
    tail_force=("f8", (), "N", np.nan),
    eq_residual=("f8", (), "N", np.nan),
    decrement=("f8", (), "", np.nan),
    min_slack=("f8", (), "N", np.nan),
    iterations=("i4", (), "", 0),
    refined=("bool", (), "", False),
)


def _plain(x):
    """A JSON-ready value (arrays as nested lists)."""
    if isinstance(x, np.ndarray) or hasattr(x, "__array__"):
        return np.asarray(x).tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


def _check_fields(fields, accepted=POINT_FIELDS, what="per-point solution fields") -> tuple:
    """The requested per-point fields in ``accepted``'s order."""
    if isinstance(fields, str):
        fields = (fields,)
    bad = sorted(set(fields) - set(accepted))
    if bad:
        raise ValueError(f"fields {bad} are not {what}; accepted: {list(accepted)}")
    return tuple(f for f in accepted if f in fields)


class _Spec:
    """What :class:`GridSpec` and :class:`SceneGridSpec` share: named 1-D axes and a result's layout."""

    axes: Mapping[str, typing.Any]
    _UNITS: typing.ClassVar[dict] = {}

    @property
    def dims(self) -> tuple:
        """The axis names, in grid order."""
        return tuple(self.axes)

    @property
    def shape(self) -> tuple:
        return tuple(len(v) for v in self.axes.values())

    @property
    def size(self) -> int:
        return math.prod(self.shape)

    def units(self) -> dict:
        """Each axis' units (an angle DOF in deg)."""
        return {k: self._UNITS.get(k, "deg") for k in self.axes}

    def block(self, index: Sequence[slice]):
        """The sub-grid ``axes[k][index[k]]`` (already checked: slices of checked axes are valid)."""
        sub = copy.copy(self)
        axes = {k: v[s] for (k, v), s in zip(self.axes.items(), index, strict=True)}
        object.__setattr__(sub, "axes", axes)
        return sub

    def variables(self) -> dict:
        """``name -> (numpy dtype, extra dims, extra shape, units, fill)`` of the result's per-point variables."""
        raise NotImplementedError

    def describe(self) -> dict:
        """The specification as plain JSON types (what a store records)."""
        raise NotImplementedError

    def attrs(self) -> dict:
        """The specification's part of a result's attributes (strings and numbers)."""
        raise NotImplementedError


def _layout(fields, n_contacts: int, contact_dim: str) -> dict:
    extent = {contact_dim: n_contacts, "component": 3}
    out = {}
    for k in ("margin", "converged", "lower", "upper", *fields):
        dt, edims, unit, fill = _VARIABLES[k]
        edims = tuple(contact_dim if d == "foot" else d for d in edims)
        out[k] = (dt, edims, tuple(extent[d] for d in edims), unit, fill)
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class GridSpec(_Spec):
    """What a grid computes: a robot on one contact surface over the outer product of named axes.

    Validated once, on construction (each ``ValueError`` names ``axes.<name>``
    or the robot's field and the accepted range); a run never checks it again.

    Attributes:
        robot: :class:`gecko_jax.Robot` (body frame, m, kg).
        adhesion: the contact limit every foot shares (``DirectionalAdhesion``,
            ``PolyhedralLimit``, ...; foot frame, N).
        axes: ``{name: values}`` in grid order; after construction, 1-D float
            arrays. Names and units: :data:`AXIS_UNITS`, plus every DOF of
            ``angle_map`` (deg). ``incline_deg`` in [-180, 180]; ``com_dx``,
            ``com_dy`` move the COM over fixed contacts (body frame);
            ``mu``, ``alpha_deg``, ``f_max`` vary a ``DirectionalAdhesion``;
            ``tail`` (1 engaged, 0 lifted) and ``lateral_internal`` (1 lateral
            internal forces, 0 fore-aft only) take 0 or 1.
        angle_map: foot angles from named DOFs; default :meth:`AngleMap.free`
            (``phi_1 .. phi_n``). Its defaults fix the DOFs that are not axes.
        incline_deg: the incline where it is not an axis, deg.
        lateral_internal: the actuation mode where it is not an axis.
        fields: per-point solution fields to return besides the margin, its
            bracket and the converged flag (:data:`POINT_FIELDS`).
    """

    robot: Robot
    adhesion: typing.Any
    axes: Mapping[str, typing.Any]
    angle_map: AngleMap | None = None
    incline_deg: float = 90.0
    lateral_internal: bool = True
    fields: Sequence[str] = ()

    def __post_init__(self):
        check_robot(self.robot, self.lateral_internal)
        check_limit(self.adhesion)
        am = AngleMap.free(self.robot.n_feet) if self.angle_map is None else self.angle_map
        object.__setattr__(self, "angle_map", am)
        object.__setattr__(self, "fields", _check_fields(self.fields))
        incline = np.asarray(self.incline_deg, dtype=float)
        if incline.shape != ():
            raise ValueError(f"incline_deg must be one number (deg) where it is not an axis; got {self.incline_deg!r}")
        object.__setattr__(self, "incline_deg", float(incline))
        object.__setattr__(self, "lateral_internal", bool(self.lateral_internal))
        object.__setattr__(
            self, "axes", _check_axes(self.robot, self.adhesion, self.axes, am, incline, self.lateral_internal)
        )

    _UNITS: typing.ClassVar[dict] = AXIS_UNITS

    def variables(self) -> dict:
        return _layout(self.fields, self.robot.n_feet, "foot")

    def describe(self) -> dict:
        """The specification as plain JSON types (what a store records)."""
        A, p = limit_rows(self.adhesion)
        surface = dict(type=type(self.adhesion).__name__, A=_plain(A), p=_plain(p))
        if isinstance(self.adhesion, DirectionalAdhesion):
            surface.update(
                mu=float(self.adhesion.mu), alpha_deg=float(self.adhesion.alpha_deg), f_max=float(self.adhesion.f_max)
            )
        rb = self.robot
        am = typing.cast(AngleMap, self.angle_map)  # resolved on construction
        return dict(
            robot=dict(
                foot_positions=_plain(rb.foot_positions),
                mass=float(rb.mass),
                tail_position=None if rb.tail_position is None else _plain(rb.tail_position),
                tail_formulation=rb.tail_formulation,
            ),
            contact_surface=surface,
            axes={k: _plain(v) for k, v in self.axes.items()},
            dims=list(self.axes),
            angle_map={f.name: _plain(getattr(am, f.name)) for f in dataclasses.fields(am)},
            incline_deg=self.incline_deg,
            lateral_internal=self.lateral_internal,
            fields=list(self.fields),
        )

    def attrs(self) -> dict:
        d = self.describe()
        return dict(
            robot=json.dumps(d["robot"]),
            contact_surface=json.dumps(d["contact_surface"]),
            angle_map=json.dumps(d["angle_map"]),
            angle_dofs=json.dumps(d["angle_map"]["names"]),
            lateral_internal=int(self.lateral_internal),
            incline_deg=self.incline_deg,
        )


#: Axes of a :class:`SceneGridSpec` and their units.
SCENE_AXIS_UNITS = {"roll_deg": "deg", "pitch_deg": "deg", "mass": "kg"}
#: Per-point fields of :class:`gecko_jax.SceneSolution` a scene grid can return (besides the defaults).
SCENE_FIELDS = ("forces", "forces_body", "eq_residual", "decrement", "min_slack", "iterations", "refined")


@dataclasses.dataclass(frozen=True, eq=False)
class SceneGridSpec(_Spec):
    """What a scene grid computes: one scene (any contacts, contact models and terrain) over the
    outer product of body orientations and masses.

    Validated once, on construction (:func:`gecko_jax.model.scene.check_scene`, then each axis).

    Attributes:
        scene: one unbatched :class:`gecko_jax.Scene` (contacts in the body frame, m; its gravity
            a unit direction in the body frame; mass, kg).
        axes: ``{name: values}`` in grid order (1-D float arrays after construction):
            ``roll_deg``, ``pitch_deg`` (deg, in [-180, 180]) turn the body, contacts with it, by
            ``R = Ry(pitch) Rx(roll)`` in the world, so the body sees gravity ``R^T g`` (``g``
            the scene's; for ``g = (0, 0, -1)`` this is :func:`gecko_jax.model.scene.gravity_from_rpy`,
            and roll alone is the incline); ``mass`` (kg, > 0) replaces the scene's mass.
        fields: per-point solution fields besides the margin, its bracket and the converged flag
            (:data:`SCENE_FIELDS`; ``forces`` and ``forces_body`` have dims ``(contact, component)``).
    """

    scene: Scene
    axes: Mapping[str, typing.Any]
    fields: Sequence[str] = ()
    _UNITS: typing.ClassVar[dict] = SCENE_AXIS_UNITS

    def __post_init__(self):
        check_scene(self.scene)
        if batch_shape(self.scene) != ():
            raise ValueError(
                f"scene must be one problem (no batch); got batch shape {batch_shape(self.scene)}: "
                f"a scene grid's axes make its batch"
            )
        object.__setattr__(
            self, "fields", _check_fields(self.fields, SCENE_FIELDS, "per-point fields of a scene's solution")
        )
        if not isinstance(self.axes, Mapping):
            raise TypeError(f"axes must be a mapping {{name: values}}; got {type(self.axes).__name__}")
        out = {}
        for name, values in self.axes.items():
            if name not in SCENE_AXIS_UNITS:
                raise ValueError(f"axes.{name} is not a scene grid axis; accepted: {', '.join(SCENE_AXIS_UNITS)}")
            v = _axis_values(name, values)
            if name in ("roll_deg", "pitch_deg") and (v.min() < -180 or v.max() > 180):
                raise ValueError(f"axes.{name} must lie in [-180, 180] deg; got {v.min():g} .. {v.max():g}")
            if name == "mass" and not v.min() > 0:
                raise ValueError(f"axes.mass must be > 0 kg; got {v.min():g}")
            out[name] = v
        object.__setattr__(self, "axes", out)

    def variables(self) -> dict:
        return _layout(self.fields, self.scene.n_contacts, "contact")

    def describe(self) -> dict:
        return dict(
            scene=scene_to_dict(self.scene),
            axes={k: _plain(v) for k, v in self.axes.items()},
            dims=list(self.axes),
            fields=list(self.fields),
        )

    def attrs(self) -> dict:
        return dict(scene=json.dumps(scene_to_dict(self.scene)), lateral_internal=int(self.scene.lateral_internal))


#: Points per solver call of a sweep by default: a progress-bar step of tens of
#: milliseconds, and few enough calls that their dispatch is noise.
CALL_POINTS = 2048

#: A sweep of at most this many points (not mixed precision) compiles its calls with the
#: solver's latency options (:data:`gecko_jax.solve.LATENCY_OPTIONS`, :attr:`RunOptions.compile_for_latency`):
#: its time is its compilation's, which those options shorten, while the slower kernels they
#: compile cost a larger sweep more than they save (docs/sweeps.md, "Compilation").
LATENCY_SWEEP_POINTS = 1 << 16


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How a sweep runs (never what it computes): solver settings, precision, chunks, devices, progress.

    Validated and resolved on construction: ``settings`` and ``chunk_size``
    hold the values used, ``devices`` the count of JAX devices.

    Attributes:
        settings: :class:`gecko_jax.BarrierSettings`; default by dtype
            (float32's under ``precision="mixed"``).
        dtype: float dtype of the solve (float64 needs ``jax_enable_x64``).
        precision: ``"mixed"``: each chunk in float32, its flagged points again
            in float64 (results float64; the field ``refined`` marks them).
        chunk_size: points per solver call (default ``settings.chunk_size``
            if set, else :data:`CALL_POINTS`); every chunk has this padded
            size, so one compilation serves them all. The solver cuts each
            call into its own cache-sized chunks (:func:`gecko_jax.solve.chunk_points`).
            A float64 sweep that fits in one call of at most
            :data:`gecko_jax.solve.LATENCY_BATCH` points runs in one call of
            its own size (:meth:`for_points`), compiled for latency.
        devices: JAX devices to split each chunk over (default: all).
        progress: a tqdm progress bar.
        desc: the progress bar's label.
        compile_for_latency: compile every call with the solver's latency options
            (:data:`gecko_jax.solve.LATENCY_OPTIONS`), whatever its size; :meth:`for_points`
            sets it for a sweep of at most :data:`LATENCY_SWEEP_POINTS` points.
    """

    settings: BarrierSettings | None = None
    dtype: typing.Any = "float64"
    precision: str | None = None
    chunk_size: int | None = None
    devices: int | None = None
    progress: bool = True
    desc: str = "grid"
    compile_for_latency: bool = False

    def __post_init__(self):
        dtype = None if self.precision == "mixed" and self.dtype is None else jnp.dtype(self.dtype)
        dtype, settings = resolve_settings(self.settings, dtype, self.precision)
        object.__setattr__(self, "dtype", dtype)
        object.__setattr__(self, "settings", settings)
        chunk = self.chunk_size
        if chunk is None:
            chunk = CALL_POINTS if settings.chunk_size is None else settings.chunk_size
        if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
            raise ValueError(f"chunk_size must be an integer >= 1 point; got {self.chunk_size!r}")
        object.__setattr__(self, "chunk_size", int(chunk))
        n = len(jax.devices())
        dev = n if self.devices is None else self.devices
        if isinstance(dev, bool) or not isinstance(dev, (int, np.integer)) or not 1 <= dev <= n:
            raise ValueError(
                f"devices must be an integer in [1, {n}] (the JAX devices) or None (all); got {self.devices!r}"
            )
        object.__setattr__(self, "devices", int(dev))

    def for_points(self, points: int) -> RunOptions:
        """These options for a sweep of ``points`` points (what it records and runs with).

        A float64 sweep (not ``precision="mixed"``) whose points all fit in one call of at
        most :data:`gecko_jax.solve.LATENCY_BATCH` takes a call of the next power of two
        (at least 8 points, a multiple of ``devices``) instead of ``chunk_size``: a few
        points padded to :data:`CALL_POINTS` compiled the batched program, where the solver's
        latency compilation (its loops, XLA's loop emitters:
        :data:`gecko_jax.solve.LATENCY_OPTIONS`) serves them (StickyBot over 37 inclines,
        a fresh process's first grid: 6.6 s before, 1.4 s; docs/solver.md, "Latency"). A few
        power-of-two sizes serve every small sweep. A sweep of at most
        :data:`LATENCY_SWEEP_POINTS` points (not mixed precision) also compiles its calls of
        ``chunk_size`` with XLA's latency options (:attr:`compile_for_latency`). Other options
        are returned as they are (float32's compilation is the batched one at every size).
        """
        o = self
        if self.precision is None and int(points) <= LATENCY_SWEEP_POINTS:
            o = dataclasses.replace(o, compile_for_latency=True)
        n = typing.cast(int, o.devices)  # resolved
        call = max(8, 1 << max(0, int(points) - 1).bit_length())
        call = -(-call // n) * n
        if call > o.padded_chunk or not (o.precision is None and is_small(call, o.dtype)):
            return o
        return dataclasses.replace(o, chunk_size=call)

    def latency_at(self, call: int) -> bool:
        """Whether calls of ``call`` points compile with the latency options: float64 calls of at
        most :data:`gecko_jax.solve.LATENCY_BATCH` points, or any call under
        :attr:`compile_for_latency`; never mixed precision."""
        return self.precision is None and (self.compile_for_latency or is_small(call, self.dtype))

    @property
    def latency(self) -> bool:
        """:meth:`latency_at` of this options' own call size."""
        return self.latency_at(self.padded_chunk)

    @property
    def padded_chunk(self) -> int:
        """Points per chunk, rounded up to a multiple of ``devices`` (each device gets the same share)."""
        chunk, n = typing.cast(int, self.chunk_size), typing.cast(int, self.devices)  # resolved
        return -(-chunk // n) * n

    def describe(self) -> dict:
        """What decides the numbers, as plain JSON types (what a store records)."""
        s = typing.cast(BarrierSettings, self.settings)  # resolved on construction
        return dict(
            settings={f.name: _plain(getattr(s, f.name)) for f in dataclasses.fields(s)},
            dtype=self.dtype.name,
            precision=self.precision,
            chunk_size=self.chunk_size,
            compile_for_latency=self.compile_for_latency,
        )


def result_attrs(spec: GridSpec | SceneGridSpec, options: RunOptions) -> dict:
    """The attributes every grid result carries (in memory or in a store), as strings and numbers.

    The spec's (:meth:`GridSpec.attrs`: ``robot``, ``contact_surface``, ``angle_map`` as JSON, ...;
    :meth:`SceneGridSpec.attrs`: ``scene``), ``solver_settings`` (JSON), ``dtype``, ``precision``
    (``"mixed"`` or the one dtype of the solve) and ``package_version``.
    """
    return dict(package_version=__version__, **spec.attrs(), **_run_attrs(options))


def _run_attrs(options: RunOptions) -> dict:
    o = options.describe()
    return dict(solver_settings=json.dumps(o["settings"]), dtype=o["dtype"], precision=options.precision or o["dtype"])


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
    lateral_internal, settings, dtype, n_devices, fields=_DEFAULT_FIELDS, precision=None, run=1, latency=False
):
    """A chunk's solve; ``run > 1``: its points are runs of ``run`` along the grid's last axis
    (``settings.warm_start``: each point started from its predecessor in the run)."""
    if precision == "mixed":
        f32 = _compiled(lateral_internal, settings, jnp.dtype(jnp.float32), n_devices, fields, run=run)
        # The re-run's gathered points are not neighbours: one run each (cold).
        f64 = _compiled(lateral_internal, settings, jnp.dtype(jnp.float64), n_devices, fields)
        return _mixed(f32, f64, _POINT_ARGS, fields, n_devices)

    # jax.jit retraces by itself for a new robot structure (tail or not, feet count).
    def local(robot, A, p, inc, ang):
        if run == 1:  # the cold chunk: one flat batch
            sol = solve_batch_unchecked(robot, A, p, inc, ang, lateral_internal, settings, dtype)
            return tuple(getattr(sol, f) for f in fields)
        n = inc.shape[0]
        inc, ang = inc.reshape(-1, run), ang.reshape((-1, run) + ang.shape[1:])
        sol = solve_batch_unchecked(robot, A, p, inc, ang, lateral_internal, settings, dtype)
        return tuple(getattr(sol, f).reshape((n,) + getattr(sol, f).shape[2:]) for f in fields)

    return _jit_on_devices(local, _POINT_ARGS, len(fields), n_devices, latency)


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
    latency=False,
):
    if precision == "mixed":
        f32, f64 = (
            _compiled_robots(has_tail, lateral_internal, settings, jnp.dtype(d), n_devices, fields, tail_formulation)
            for d in (jnp.float32, jnp.float64)
        )
        return _mixed(f32, f64, _ROBOT_ARGS, fields, n_devices)

    # One robot (and contact surface) per point, vmapped: one compilation per
    # structure (feet count, tail, actuation mode) for any COM, mass or surface.
    def one(fp, tp, mass, A, p, inc, phi, N, pinv):
        robot = Robot(fp, mass, tp if has_tail else None, tail_formulation)
        sol = solve_batch_unchecked(robot, A, p, inc, phi, lateral_internal, settings, dtype, basis=(N, pinv))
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


#: Runs per solver call of a warm-started sweep (``settings.warm_start``): the solver
#: steps through a call's runs side by side, so a call holds at least a cache-sized chunk of them.
WARM_LANES = 512


def _evaluate_points(robot, adhesion, inc, ang, lateral_internal, fields, options: RunOptions, desc, run=1):
    """Points ``inc (B,)``, ``ang (B, n)`` of one robot (checked); returns ``({name: (B, ...)}, gap bound)``.

    ``run``: the length of the grid's last axis (``B`` a multiple of it, C order). With
    ``settings.warm_start`` every call holds whole runs, solved along them.
    """
    o = options
    sfields = _solve_fields(fields)
    settings = typing.cast(BarrierSettings, o.settings)  # resolved on construction
    warm = settings.warm_start and run > 1 and inc.shape[0] % run == 0
    run = run if warm else 1
    A, p = limit_rows(adhesion)
    chunk = o.padded_chunk
    if warm:
        lanes = min(WARM_LANES, inc.shape[0] // run)
        devices = typing.cast(int, o.devices)  # resolved on construction
        chunk = run * devices * -(-lanes // devices)
    fn = _compiled(lateral_internal, o.settings, o.dtype, o.devices, sfields, o.precision, run, o.latency_at(chunk))

    def inputs(start, stop, pad):
        ci = np.concatenate([inc[start:stop], np.repeat(inc[stop - 1 : stop], pad)])
        ca = np.concatenate([ang[start:stop], np.repeat(ang[stop - 1 : stop], pad, 0)])
        return robot, A, p, jnp.asarray(ci, o.dtype), jnp.asarray(ca, o.dtype)

    return _chunks(inc.shape[0], chunk, fn, inputs, sfields, desc, o.progress)


def grid_axis(start: float, stop: float, step: float) -> np.ndarray:
    """``start, start + step, ..., stop`` (stop included when it lies on the step)."""
    if not step > 0:
        raise ValueError(f"step must be > 0; got {step}")
    if not stop >= start:
        raise ValueError(f"empty axis: stop {stop} < start {start}")
    count = int(round((stop - start) / step)) + 1
    return np.linspace(start, stop, count)


def _axis_values(name: str, values) -> np.ndarray:
    """An axis as a non-empty, finite 1-D float array (errors name ``axes.<name>``)."""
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
    return v


def _check_axes(robot: Robot, adhesion, axes: Mapping, angle_map: AngleMap, incline_deg, lateral_internal) -> dict:
    """:class:`GridSpec`'s checks of its axes; returns them as 1-D float arrays."""
    if not isinstance(axes, Mapping):
        raise TypeError(f"axes must be a mapping {{name: values}}; got {type(axes).__name__}")
    angle_map.check_robot(robot)
    known = tuple(AXIS_UNITS) + angle_map.names
    out = {}
    for name, values in axes.items():
        if name not in known:
            raise ValueError(
                f"axes.{name} is not a grid axis; accepted: {', '.join(known)} "
                f"(angle DOFs of this robot: {', '.join(angle_map.names) or 'none'})"
            )
        v = _axis_values(name, values)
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
    if "incline_deg" not in out:
        check_problem(incline_deg, np.zeros(robot.n_feet), robot.n_feet)
    # Translating the COM is a change of reference point for the moments: it
    # keeps the rank of the equilibrium matrix, so one check per structure holds for every COM.
    lats = out.get("lateral_internal", [float(lateral_internal)])
    tails = out.get("tail", [1.0 if robot.has_tail else 0.0])
    for lat in sorted(set(bool(x) for x in lats)):
        for tail in sorted(set(bool(x) for x in tails)):
            check_robot(robot if tail else robot.replace(tail_position=None), lat)
    return out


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
def _compiled_scene(settings, dtype, n_devices, fields, precision=None, latency=False):
    if precision == "mixed":
        f32, f64 = (_compiled_scene(settings, jnp.dtype(d), n_devices, fields) for d in (jnp.float32, jnp.float64))
        return _mixed(f32, f64, _SCENE_ARGS, fields, n_devices)

    # One compilation per scene structure (jax.jit retraces for a new one) for any gravity or mass.
    def local(scene, gravity, mass):
        sol = solve_scene_unchecked(scene.replace(gravity=gravity, mass=mass), settings, dtype)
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
    fn = _compiled_scene(o.settings, o.dtype, o.devices, sfields, o.precision, o.latency)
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
