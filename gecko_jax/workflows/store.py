"""Labeled grid results (xarray Datasets) in zarr stores, written block by block, resumable and shardable.

A grid (``gecko_jax.workflows.sweeps.grid``) is cut into rectangular **blocks** of its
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
from collections.abc import Sequence

import numpy as np

from .specs import GridSpec, RunOptions, SceneGridSpec, result_attrs
from .sweeps import grid_as_run

__all__ = [
    "StoreStatus",
    "describe",
    "grid_to_store",
    "open_dataset",
    "block_shape",
    "version",
]

FORMAT = 2
#: Source files (and folders: every ``.py`` in them) under the package whose content decides the
#: numbers in a store (a change there makes a new description).
_SOURCES = (
    "solve",
    "analyses/margin.py",
    "model/statics.py",
    "model/contact.py",
    "model/robot.py",
    "model/scene.py",
    "workflows/specs.py",
    "workflows/sweeps.py",
    "workflows/store.py",
)
#: Per-block completion flags, one zarr chunk per block so that shards never write the same file.
_DONE = "block_complete"


def version() -> str:
    """The package version (``gecko_jax.__version__``)."""
    from .._version import __version__

    return __version__


def _source_digest() -> str:
    h = hashlib.sha256()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for name in _SOURCES:
        path = os.path.join(root, name)
        files = [path]
        if os.path.isdir(path):
            files = sorted(os.path.join(path, f) for f in os.listdir(path) if f.endswith(".py"))
        for file in files:
            with open(file, "rb") as fh:
                h.update(fh.read())
    return h.hexdigest()[:16]


def describe(spec: GridSpec | SceneGridSpec, options: RunOptions, block: Sequence[int]) -> dict:
    """The JSON description a store records (and is refused against): the spec, what of the options
    decides the numbers, the block shape, the format, the package version and the solver's source digest."""
    return json.loads(
        json.dumps(
            dict(
                format=FORMAT,
                package_version=version(),
                solver_source=_source_digest(),
                **spec.describe(),
                **options.describe(),
                block=list(block),
            )
        )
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
    spec: GridSpec | SceneGridSpec,
    options: RunOptions | None = None,
    *,
    block_points: int | None = None,
    shard: int = 0,
    num_shards: int = 1,
    overwrite: bool = False,
    attrs: dict | None = None,
) -> StoreStatus:
    """Evaluate :func:`gecko_jax.workflows.sweeps.grid` of ``spec`` into the zarr store at ``path``, block by block.

    Complete blocks (from an earlier, possibly killed, run) are skipped.
    ``block_points`` (default: 32 solver chunks) bounds the memory; ``shard``
    of ``num_shards`` takes blocks ``b % num_shards == shard``; ``attrs`` are
    added to the store's attributes. Returns a :class:`StoreStatus`;
    :func:`open_dataset` reads the result (the Dataset :func:`~gecko_jax.workflows.sweeps.grid` returns).
    The options that decide the numbers (settings, dtype, precision, chunk size) are part of the
    store's description, so a resume cannot mix, e.g., a mixed-precision run with a float64 one.
    """
    if not isinstance(spec, (GridSpec, SceneGridSpec)):
        raise TypeError(f"grid_to_store takes a GridSpec or SceneGridSpec (and RunOptions); got {type(spec).__name__}")
    if not (isinstance(num_shards, int) and num_shards >= 1 and isinstance(shard, int) and 0 <= shard < num_shards):
        raise ValueError(f"shard must be an integer in [0, num_shards) and num_shards >= 1; got {shard}, {num_shards}")
    if block_points is not None and not (isinstance(block_points, int) and block_points >= 1):
        raise ValueError(f"block_points must be an integer >= 1 or None; got {block_points!r}")
    # The whole grid's options (RunOptions.for_points), every block run with them: a block of a
    # few points computes what the in-memory grid computes there, and the description records them.
    options = (RunOptions() if options is None else options).for_points(spec.size)
    shape = spec.shape
    block = block_shape(shape, block_points or 32 * typing.cast(int, options.chunk_size))
    description = describe(spec, options, block)
    variables = spec.variables()
    if os.path.exists(path) and overwrite:
        shutil.rmtree(path)
    if not os.path.exists(path):
        extra = dict(attrs or {}, **result_attrs(spec, options), gap_bound=None)
        _create(path, description, spec.axes, spec.units(), variables, block, extra)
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
    label = options.desc + (f" shard {shard}/{num_shards}" if num_shards > 1 else "")
    bar = tqdm(total=total, desc=label, unit="pt", disable=not options.progress) if tqdm else None
    gap = None
    quiet = dataclasses.replace(options, progress=False)
    for b, sl in mine:
        part = grid_as_run(spec.block(sl), quiet)
        gap = part.attrs["gap_bound"]
        for name in variables:
            arrays[name][sl] = part[name].values
        arrays[_DONE][b] = True
        if bar is not None:
            bar.update(int(part["margin"].size))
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
    """The store as an ``xarray.Dataset`` (lazy, backed by zarr): the variables, coordinates and
    attributes of :func:`gecko_jax.workflows.sweeps.grid`'s result, plus ``attrs["complete"]`` (whether every
    block is), ``blocks_done`` and ``blocks_total``. ``.load()`` reads it into memory."""
    import xarray as xr
    import zarr

    root = zarr.open_group(path, mode="r")
    flag_array: typing.Any = root[_DONE]  # an Array (zarr types it Array | Group)
    flags = np.asarray(flag_array[:])
    n_done, n_blocks = int(flags.sum()), int(flags.size)
    ds = xr.open_zarr(path, consolidated=n_done == n_blocks, drop_variables=[_DONE])
    ds.attrs["complete"] = int(n_done == n_blocks)
    ds.attrs["blocks_done"], ds.attrs["blocks_total"] = n_done, n_blocks
    ds.attrs.pop("gecko_description", None)
    ds.attrs.pop("gecko_digest", None)
    return ds
