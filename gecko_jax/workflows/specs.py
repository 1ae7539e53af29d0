"""What a grid sweep computes and how it runs: :class:`GridSpec` (a robot on one contact
surface over named axes), :class:`SceneGridSpec` (any scene), their axes and per-point fields,
and :class:`RunOptions` (settings, precision, chunks, devices, progress, compilation).

Checked once, when built; :mod:`gecko_jax.workflows.sweeps` evaluates them. Angles in degrees.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import typing
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._version import __version__
from ..model.contact import DirectionalAdhesion, limit_rows
from ..model.robot import AngleMap, Robot
from ..model.scene import Scene, batch_shape, scene_to_dict
from ..model.validation import check_limit, check_problem, check_robot, check_scene
from ..solve import (
    BarrierSettings,
    Schedule,
    is_small,
    resolve_schedule,
    resolve_settings,
)

__all__ = [
    "GridSpec",
    "SceneGridSpec",
    "RunOptions",
    "CALL_POINTS",
    "LATENCY_SWEEP_POINTS",
    "grid_axis",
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
    """How a sweep runs: solver settings (what each point computes), precision, the solver's
    schedule, calls, devices, progress.

    Validated and resolved on construction: ``settings``, ``schedule`` and ``chunk_size``
    hold the values used, ``devices`` the count of JAX devices.

    Attributes:
        settings: :class:`gecko_jax.BarrierSettings`; default by dtype
            (float32's under ``precision="mixed"``).
        dtype: float dtype of the solve (float64 needs ``jax_enable_x64``).
        precision: ``"mixed"``: each chunk in float32, its flagged points again
            in float64 (results float64; the field ``refined`` marks them).
        schedule: :class:`gecko_jax.Schedule`, how each call's points are solved (loops, warm
            starts along the grid's last axis, the pool); default ``Schedule()``.
        chunk_size: points per solver call (default ``schedule.loop_points``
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
    schedule: Schedule | None = None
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
        schedule = resolve_schedule(self.schedule, settings)
        object.__setattr__(self, "schedule", schedule)
        chunk = self.chunk_size
        if chunk is None:
            chunk = CALL_POINTS if schedule.loop_points is None else schedule.loop_points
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
        :data:`gecko_jax.solve.LATENCY_OPTIONS`) serves them faster (docs/solver.md,
        "Latency"). A few power-of-two sizes serve every small sweep. A sweep of at most
        :data:`LATENCY_SWEEP_POINTS` points (not mixed precision, any dtype) also compiles its
        calls of ``chunk_size`` with XLA's latency options (:attr:`compile_for_latency`). Mixed
        precision and larger sweeps are returned as they are.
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
        h = typing.cast(Schedule, self.schedule)
        return dict(
            settings={f.name: _plain(getattr(s, f.name)) for f in dataclasses.fields(s)},
            schedule={f.name: _plain(getattr(h, f.name)) for f in dataclasses.fields(h)},
            dtype=self.dtype.name,
            precision=self.precision,
            chunk_size=self.chunk_size,
            compile_for_latency=self.compile_for_latency,
        )


def result_attrs(spec: GridSpec | SceneGridSpec, options: RunOptions) -> dict:
    """The attributes every grid result carries (in memory or in a store), as strings and numbers.

    The spec's (:meth:`GridSpec.attrs`: ``robot``, ``contact_surface``, ``angle_map`` as JSON, ...;
    :meth:`SceneGridSpec.attrs`: ``scene``), ``solver_settings`` and ``solver_schedule`` (JSON),
    ``dtype``, ``precision`` (``"mixed"`` or the one dtype of the solve) and ``package_version``.
    """
    return dict(package_version=__version__, **spec.attrs(), **_run_attrs(options))


def _run_attrs(options: RunOptions) -> dict:
    o = options.describe()
    return dict(
        solver_settings=json.dumps(o["settings"]),
        solver_schedule=json.dumps(o["schedule"]),
        dtype=o["dtype"],
        precision=options.precision or o["dtype"],
    )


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
