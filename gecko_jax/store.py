"""Labeled grid results (xarray Datasets) in zarr stores, written block by block, resumable and shardable.

A grid (``gecko_jax.sweeps.grid``) is cut into rectangular **blocks** of its
N-D shape; each block is solved as a sub-grid and written into the store's
arrays (one zarr chunk per block), then recorded as complete by a marker
file. A run that is killed loses at most the blocks in flight: run it again
and it skips the complete blocks. Memory is bounded by one block.

Shards (``shard``, ``num_shards``) take disjoint sets of blocks (block ``b``
belongs to shard ``b % num_shards``), write disjoint zarr chunks of the same
store, and can run as separate processes or cluster jobs at once.

A store records the **description** of what it holds (robot, contact
surface, axes and coordinates, angle map, solver settings, dtype, block
shape, a digest of the solver's source files and the package version) and its
hash. Opening a store whose description differs is refused, naming the
differing keys, unless ``overwrite=True``: an old store never mixes with a
new config.

Layout (zarr format 3, xarray's conventions): one array per variable with
``dimension_names``, one coordinate array per axis, attributes as JSON.
``open_dataset(path)`` returns it as an ``xarray.Dataset``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import typing
from collections.abc import Mapping, Sequence

import numpy as np

from . import sweeps as _sweeps
from .contact import DirectionalAdhesion
from .robot import AngleMap, Robot

__all__ = [
    "StoreStatus",
    "describe",
    "grid_to_store",
    "open_dataset",
    "to_dataset",
    "block_shape",
    "read_result",
    "version",
]

FORMAT = 1
#: Source files whose content decides the numbers in a store (a change there makes a new description).
_SOURCES = ("solver.py", "statics.py", "contact.py", "robot.py", "sweeps.py", "store.py")
#: Per-block completion flags, one zarr chunk per block so that shards never write the same file.
_DONE = "block_complete"


def version() -> str:
    """The package version (``gecko_jax.__version__``)."""
    from ._version import __version__

    return __version__


def _source_digest() -> str:
    h = hashlib.sha256()
    here = os.path.dirname(os.path.abspath(__file__))
    for name in _SOURCES:
        with open(os.path.join(here, name), "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()[:16]


def _plain(x):
    if isinstance(x, np.ndarray) or hasattr(x, "__array__"):
        return np.asarray(x).tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    return x


def describe(
    robot: Robot,
    adhesion,
    axes: Mapping,
    *,
    angle_map: AngleMap,
    incline_deg,
    lateral_internal,
    settings,
    dtype,
    fields=(),
    chunk_size,
    block,
) -> dict:
    """The JSON description a store records (and is refused against), as plain JSON types."""
    return json.loads(
        json.dumps(
            _describe(
                robot,
                adhesion,
                axes,
                angle_map,
                incline_deg,
                lateral_internal,
                settings,
                dtype,
                fields,
                chunk_size,
                block,
            )
        )
    )


def _describe(
    robot, adhesion, axes, angle_map, incline_deg, lateral_internal, settings, dtype, fields, chunk_size, block
):
    A, p = adhesion.rows()
    surface = dict(type=type(adhesion).__name__, A=_plain(A), p=_plain(p))
    if isinstance(adhesion, DirectionalAdhesion):
        surface.update(mu=float(adhesion.mu), alpha_deg=float(adhesion.alpha_deg), f_max=float(adhesion.f_max))
    return dict(
        format=FORMAT,
        package_version=version(),
        solver_source=_source_digest(),
        robot=dict(
            foot_positions=_plain(robot.foot_positions),
            mass=float(robot.mass),
            tail_position=None if robot.tail_position is None else _plain(robot.tail_position),
        ),
        contact_surface=surface,
        axes={k: _plain(v) for k, v in axes.items()},
        dims=list(axes),
        angle_map=dict((f.name, _plain(getattr(angle_map, f.name))) for f in dataclasses.fields(angle_map)),
        incline_deg=float(incline_deg),
        lateral_internal=bool(lateral_internal),
        settings=dict((f.name, _plain(getattr(settings, f.name))) for f in dataclasses.fields(settings)),
        dtype=str(np.dtype(dtype)),
        fields=list(fields),
        chunk_size=int(chunk_size),
        block=list(block),
    )


def _digest(desc: dict) -> str:
    return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()


def _differences(old: dict, new: dict, prefix="") -> list:
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _differences(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(f"{prefix}{k}")
    return out


def block_shape(shape: Sequence[int], block_points: int) -> tuple:
    """Rectangular block of at most ``block_points`` points: whole trailing axes first, then part of the next."""
    out = [1] * len(shape)
    room = max(1, int(block_points))
    for i in range(len(shape) - 1, -1, -1):
        take = min(shape[i], room)
        out[i] = take
        if take < shape[i]:
            break
        room //= max(shape[i], 1)
    return tuple(out)


@dataclasses.dataclass(frozen=True)
class StoreStatus:
    """What a :func:`grid_to_store` call left: ``blocks_done`` of ``blocks_total`` are complete."""

    path: str
    blocks_total: int
    blocks_done: int
    blocks_computed: int  # by this call
    shard: int
    num_shards: int

    @property
    def complete(self) -> bool:
        return self.blocks_done == self.blocks_total


def _block_slices(shape, block):
    counts = [-(-n // b) for n, b in zip(shape, block, strict=False)]
    for b_id, idx in enumerate(np.ndindex(*counts)):
        yield b_id, tuple(slice(i * b, min((i + 1) * b, n)) for i, b, n in zip(idx, block, shape, strict=False))


def _variables(n_feet, fields):
    """``name -> (numpy dtype, extra dims, extra shape, units, fill)`` of the stored per-point variables."""
    v = dict(
        margin=("f8", (), (), "N", np.nan),
        converged=("bool", (), (), "", False),
        lower=("f8", (), (), "N", np.nan),
        upper=("f8", (), (), "N", np.nan),
    )
    extra = dict(
        forces_body=("f8", ("foot", "component"), (n_feet, 3), "N", np.nan),
        forces_foot=("f8", ("foot", "component"), (n_feet, 3), "N", np.nan),
        tail_force=("f8", (), (), "N", np.nan),
        eq_residual=("f8", (), (), "N", np.nan),
        decrement=("f8", (), (), "", np.nan),
        min_slack=("f8", (), (), "N", np.nan),
        iterations=("i4", (), (), "", 0),
        refined=("bool", (), (), "", False),
    )
    v.update({f: extra[f] for f in fields})
    return v


def _create(path, desc, coords, units, variables, block, attrs):
    import zarr

    tmp = f"{path}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    root = zarr.open_group(tmp, mode="w", zarr_format=3)
    dims = list(coords)
    shape = tuple(len(c) for c in coords.values())
    for name, values in coords.items():
        a = root.create_array(name, shape=(len(values),), dtype="f8", dimension_names=[name])
        a[:] = np.asarray(values, float)
        a.attrs.update(units=units.get(name, ""))
    for name, (dt, edims, eshape, unit, fill) in variables.items():
        a = root.create_array(
            name,
            shape=shape + eshape,
            chunks=tuple(block) + eshape,
            dtype=dt,
            dimension_names=dims + list(edims),
            fill_value=fill,
        )
        a.attrs.update(units=unit)
    n_blocks = sum(1 for _ in _block_slices(shape, block))
    # Written after a block's data, so a block killed half-way is recomputed.
    root.create_array(_DONE, shape=(n_blocks,), chunks=(1,), dtype="bool", fill_value=False, dimension_names=["block"])
    root.attrs.update(dict(attrs, gecko_description=json.dumps(desc, sort_keys=True), gecko_digest=_digest(desc)))
    try:
        os.rename(tmp, path)  # atomic: of shards starting together, one store wins
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)


def _check_existing(path, desc):
    import zarr

    root = zarr.open_group(path, mode="r")
    old = json.loads(str(root.attrs["gecko_description"]))
    if root.attrs.get("gecko_digest") != _digest(desc):
        diff = _differences(old, desc)
        raise ValueError(
            f"store {path} holds another grid or config (differs in: {', '.join(diff) or 'its digest'}); "
            f"it is left untouched. Delete it, write elsewhere (sweep.store_dir=...), or pass overwrite=True "
            f"(sweep.overwrite=true) to replace it."
        )


def grid_to_store(
    path: str,
    robot: Robot,
    adhesion,
    axes: Mapping[str, Sequence[float]],
    *,
    angle_map: AngleMap | None = None,
    incline_deg: float = 90.0,
    lateral_internal: bool = True,
    fields: Sequence[str] = (),
    settings=None,
    dtype="float64",
    chunk_size: int | None = None,
    block_points: int | None = None,
    shard: int = 0,
    num_shards: int = 1,
    overwrite: bool = False,
    progress: bool = True,
    devices: int | None = None,
    desc: str = "grid",
    attrs: dict | None = None,
    precision: str | None = None,
) -> StoreStatus:
    """Evaluate :func:`gecko_jax.sweeps.grid` into the zarr store at ``path``, block by block.

    Complete blocks (from an earlier, possibly killed, run) are skipped.
    ``block_points`` (default: 32 solver chunks) bounds the memory. Returns a
    :class:`StoreStatus`; :func:`open_dataset` reads the result.
    ``precision="mixed"`` (float32, float64 at the flagged points) is recorded
    in the store's description, so a resume cannot mix it with a float64 run.
    """
    import jax.numpy as jnp

    from .solver import BarrierSettings

    if not (isinstance(num_shards, int) and num_shards >= 1 and isinstance(shard, int) and 0 <= shard < num_shards):
        raise ValueError(f"shard must be an integer in [0, num_shards) and num_shards >= 1; got {shard}, {num_shards}")
    angle_map, ax = _sweeps.check_grid(robot, adhesion, axes, angle_map, incline_deg, lateral_internal, fields)
    fields = tuple(f for f in _sweeps.POINT_FIELDS if f in fields)
    dt = jnp.dtype(dtype)
    if settings is None:
        settings = BarrierSettings.for_dtype(jnp.float32 if precision == "mixed" else dt)
    chunk = int(chunk_size or settings.chunk_size)
    shape = tuple(len(v) for v in ax.values())
    block = block_shape(shape, block_points or 32 * chunk)
    description = describe(
        robot,
        adhesion,
        ax,
        angle_map=angle_map,
        incline_deg=incline_deg,
        lateral_internal=lateral_internal,
        settings=settings,
        dtype=dt,
        fields=fields,
        chunk_size=chunk,
        block=block,
    )
    if precision is not None:
        description["precision"] = precision
    variables = _variables(robot.n_feet, fields)
    if os.path.exists(path) and overwrite:
        shutil.rmtree(path)
    if not os.path.exists(path):
        extra = dict(
            attrs or {},
            gap_bound=None,
            package_version=version(),
            robot=json.dumps(description["robot"]),
            contact_surface=json.dumps(description["contact_surface"]),
            solver_settings=json.dumps(description["settings"]),
            dtype=description["dtype"],
            lateral_internal=int(bool(lateral_internal)),
            incline_deg=float(incline_deg),
            angle_dofs=json.dumps(list(angle_map.names)),
        )
        _create(path, description, ax, {k: _sweeps.AXIS_UNITS.get(k, "deg") for k in ax}, variables, block, extra)
    _check_existing(path, description)
    import zarr

    root = zarr.open_group(path, mode="r+")
    arrays: dict[str, typing.Any] = {name: root[name] for name in (*variables, _DONE)}
    blocks = list(_block_slices(shape, block))
    done = np.asarray(arrays[_DONE][:])
    mine = [(b, sl) for b, sl in blocks if b % num_shards == shard and not done[b]]
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        tqdm = None
    total = int(sum(np.prod([s.stop - s.start for s in sl]) for _, sl in mine))
    bar = (
        tqdm(
            total=total,
            desc=desc + (f" shard {shard}/{num_shards}" if num_shards > 1 else ""),
            unit="pt",
            disable=not progress,
        )
        if tqdm
        else None
    )
    gap = None
    for b, sl in mine:
        sub = {k: v[s] for (k, v), s in zip(ax.items(), sl, strict=False)}
        res = _sweeps.grid_checked(
            robot,
            adhesion,
            sub,
            angle_map=angle_map,
            incline_deg=incline_deg,
            lateral_internal=lateral_internal,
            fields=fields,
            settings=settings,
            dtype=dt,
            chunk_size=chunk,
            progress=False,
            devices=devices,
            desc=desc,
            precision=precision,
        )
        gap = res.gap_bound
        for name in variables:
            value = getattr(res, name) if name in ("margin", "converged", "lower", "upper") else res.extra[name]
            arrays[name][sl] = value
        arrays[_DONE][b] = True
        if bar is not None:
            bar.update(int(res.margin.size))
            bar.set_postfix(blocks=f"{b + 1}/{len(blocks)}", refresh=False)
    if bar is not None:
        bar.close()
    if gap is not None and root.attrs.get("gap_bound") is None:
        root.attrs["gap_bound"] = float(gap)
    done = int(np.sum(arrays[_DONE][:]))
    if done == len(blocks):
        # Complete: no metadata changes after this, so one consolidated copy lets a plain
        # xarray.open_zarr(path) open it silently with one read. Shards finishing together
        # write the same bytes. zarr warns that consolidation is outside the v3 spec; xarray
        # reads and writes it all the same (to_zarr consolidates by default).
        import warnings

        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Consolidated metadata", category=UserWarning)
            zarr.consolidate_metadata(path)
    return StoreStatus(path, len(blocks), done, len(mine), shard, num_shards)


def open_dataset(path: str):
    """The store as an ``xarray.Dataset`` (lazy, backed by zarr); ``attrs["complete"]`` says whether every block is."""
    import xarray as xr
    import zarr

    root = zarr.open_group(path, mode="r")
    flag_array: typing.Any = root[_DONE]  # an Array (zarr types it Array | Group)
    flags = np.asarray(flag_array[:])
    n_done, n_blocks = int(flags.sum()), int(flags.size)
    ds = xr.open_zarr(path, consolidated=n_done == n_blocks)
    ds.attrs["complete"] = int(n_done == n_blocks)
    ds.attrs["blocks_done"], ds.attrs["blocks_total"] = n_done, n_blocks
    ds.attrs.pop("gecko_description", None)
    return ds


def read_result(path: str, angle_map: AngleMap):
    """A complete store as an in-memory :class:`gecko_jax.sweeps.GridResult` (for grids that fit in memory)."""
    ds = open_dataset(path)
    if not ds.attrs["complete"]:
        raise ValueError(f"store {path} is incomplete: {ds.attrs['blocks_done']} of {ds.attrs['blocks_total']} blocks")
    dims = list(ds["margin"].dims)
    coords = {d: np.asarray(ds[d].values) for d in dims}
    extra = {
        k: np.asarray(ds[k].values) for k in ds.data_vars if k not in ("margin", "converged", "lower", "upper", _DONE)
    }
    return _sweeps.GridResult(
        coords,
        np.asarray(ds["margin"].values),
        np.asarray(ds["converged"].values),
        np.asarray(ds["lower"].values),
        np.asarray(ds["upper"].values),
        float(ds.attrs["gap_bound"]),
        angle_map,
        extra,
    )


def to_dataset(result, attrs: dict | None = None):
    """An in-memory :class:`gecko_jax.sweeps.GridResult` as a labeled ``xarray.Dataset``."""
    import xarray as xr

    dims = list(result.dims)
    spec = _variables(result.angle_map.n_feet, tuple(result.extra))
    values = dict(
        result.extra, margin=result.margin, converged=result.converged, lower=result.lower, upper=result.upper
    )
    data = {k: (dims + list(edims), values[k], dict(units=unit)) for k, (_, edims, _, unit, _) in spec.items()}
    coords = {k: (k, v, dict(units=_sweeps.AXIS_UNITS.get(k, "deg"))) for k, v in result.coords.items()}
    return xr.Dataset(
        data, coords=coords, attrs=dict(attrs or {}, gap_bound=result.gap_bound, package_version=version())
    )
