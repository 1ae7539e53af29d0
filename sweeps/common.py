"""Helpers shared by the experiment runners: JAX setup, the config's robot/surface/solver, axis labels,
and the files they write (CSV tables, JSON files that several experiments share)."""

from __future__ import annotations

import csv
import json
import math
import os

import numpy as np

from .schema import Config


def setup_jax(cfg: Config):
    import jax

    # Float64 is a process-wide JAX switch; the entry point owns it, not the library.
    jax.config.update("jax_enable_x64", cfg.solver.dtype == "float64")


def build(cfg: Config):
    """The config's ``(robot, contact surface)``."""
    return cfg.robot.robot(), cfg.adhesion.limit()


def run_options(cfg: Config, **overrides):
    """The config's :class:`gecko_jax.workflows.sweeps.RunOptions` (``solver.*``), then ``overrides``."""
    from gecko_jax.workflows.sweeps import RunOptions

    args = dict(
        settings=cfg.solver.settings(),
        schedule=cfg.solver.schedule(),
        dtype=cfg.solver.dtype,
        precision=cfg.solver.precision,
        chunk_size=cfg.solver.chunk_size,
        devices=cfg.solver.devices,
        progress=cfg.solver.progress,
        desc=cfg.experiment.name,
    )
    return RunOptions(**dict(args, **overrides))


def solver_keywords(cfg: Config) -> dict:
    """The config's :func:`run_options` as the ``settings``, ``schedule``, ``dtype``, ``devices`` and
    ``progress`` keywords of the library functions that take them one by one (``workflows.ankles``)."""
    opts = run_options(cfg)
    return dict(
        settings=opts.settings, schedule=opts.schedule, dtype=opts.dtype, devices=opts.devices, progress=opts.progress
    )


def summary_of(cfg: Config, **fields) -> dict:
    """A runner's summary: the figure (the experiment's name) and the robot, then ``fields``."""
    return dict(figure=cfg.experiment.name, robot=cfg.robot.name, **fields)


def default_dofs(angle_map) -> dict:
    """The angle map's DOF values where a grid does not vary them (``defaults_deg``), by DOF name."""
    return dict(zip(angle_map.names, angle_map.defaults_deg, strict=False))


def dof_label(angle_map, name: str) -> str:
    """Axis label of an angle DOF, e.g. ``front foot angle $\\phi_2 = -\\phi_1$ (deg)`` (feet 1-based, as the paper)."""
    j = angle_map.names.index(name)
    feet = sorted(
        ((i, s) for i, (d, s) in enumerate(zip(angle_map.dof_of_foot, angle_map.signs, strict=False)) if d == j),
        key=lambda t: (t[1] < 0, t[0]),
    )
    terms = [("" if s > 0 else "-") + rf"\phi_{i + 1}" for i, s in feet]
    return f"{name} foot angle ${' = '.join(terms)}$ (deg)"


def axis_label(cfg: Config, name: str) -> str:
    from gecko_jax.workflows.sweeps import AXIS_UNITS

    am = cfg.angle_map()
    return dof_label(am, name) if name in am.names else f"{name} ({AXIS_UNITS[name]})"


class Incomplete(Exception):
    """A sharded grid whose store is not complete yet: this job did its blocks; another builds the figures."""

    def __init__(self, status):
        super().__init__(
            f"{status.path}: {status.blocks_done} of {status.blocks_total} blocks complete "
            f"(this was shard {status.shard} of {status.num_shards}); the figures are built by the "
            f"run that completes the store (or re-run without sweep.shard)"
        )
        self.status = status

    def summary(self, figure: str) -> dict:
        """The summary of the job that stopped here: the store and its block counts."""
        st = self.status
        summary = dict(figure=figure, status="incomplete", message=str(self), store=st.path)
        summary.update(
            (k, getattr(st, k)) for k in ("blocks_done", "blocks_total", "shard", "num_shards", "blocks_computed")
        )
        return summary


def enable_compile_cache(cfg: Config):
    """Turn on JAX's persistent compilation cache (entry points only: the library sets no global switch)."""
    import jax

    if not cfg.compile_cache.enabled:
        return None
    path = cfg.compile_cache.path()
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(cfg.compile_cache.min_compile_seconds))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path


def store_path(cfg: Config) -> str:
    return os.path.join(cfg.sweep.store_dir, f"{cfg.experiment.name}.zarr")


_SPEC_KEYS = ("angle_map", "incline_deg", "lateral_internal", "fields")


def grid_spec(cfg: Config, axes, **overrides):
    """The config's :class:`gecko_jax.workflows.sweeps.GridSpec` over ``axes``; ``overrides`` of its other fields."""
    from gecko_jax.workflows.sweeps import GridSpec

    robot, adh = build(cfg)
    e = cfg.experiment
    args = dict(angle_map=cfg.angle_map(), incline_deg=e.incline_deg, lateral_internal=e.lateral_internal)
    return GridSpec(robot, adh, axes, **dict(args, **overrides))


def _split(kw):
    spec = {k: v for k, v in kw.items() if k in _SPEC_KEYS}
    return spec, {k: v for k, v in kw.items() if k not in _SPEC_KEYS}


def stored_grid(cfg: Config, axes, **kw):
    """Evaluate the experiment's main grid into its store (resuming, this job's shard); return the store's path.

    ``kw``: :class:`~gecko_jax.workflows.sweeps.GridSpec` or :class:`~gecko_jax.workflows.sweeps.RunOptions` fields.
    Raises :class:`Incomplete` when other shards' blocks are still missing.
    """
    from gecko_jax.workflows import store

    e, sw = cfg.experiment, cfg.sweep
    spec_kw, opt_kw = _split(kw)
    status = store.grid_to_store(
        store_path(cfg),
        grid_spec(cfg, axes, **spec_kw),
        run_options(cfg, **opt_kw),
        block_points=sw.block_points,
        shard=sw.shard,
        num_shards=sw.num_shards,
        overwrite=sw.overwrite,
        attrs=dict(experiment=e.name, robot_name=cfg.robot.name, kind=e.kind),
    )
    if not status.complete:
        raise Incomplete(status)
    return status.path


def grid_of(cfg: Config, axes, *, stored: bool = False, **kw):
    """The config's grid over ``axes``, an ``xarray.Dataset`` in memory; ``stored``: computed through the
    experiment's zarr store (if enabled) and read from it. ``kw`` as :func:`stored_grid`."""
    from gecko_jax.workflows import store, sweeps

    if stored and cfg.sweep.store:
        return store.open_dataset(stored_grid(cfg, axes, **kw)).load()
    spec_kw, opt_kw = _split(kw)
    return sweeps.grid(grid_spec(cfg, axes, **spec_kw), run_options(cfg, **opt_kw))


def grid_coords(ds) -> dict:
    """``{axis: values}`` of a grid result, in its axis order."""
    return {d: np.asarray(ds[d].values) for d in ds["margin"].dims}


def write_dataset(cfg: Config, ds):
    """Write an in-memory ``xarray.Dataset`` as ``<name>.zarr`` in the store dir (small experiments)."""
    import shutil

    if not cfg.sweep.store:
        return
    path = store_path(cfg)
    shutil.rmtree(path, ignore_errors=True)
    ds.to_zarr(path, mode="w", consolidated=False)


def to_numpy(tree):
    """Every array leaf of a pytree (a scene, a solution) as a numpy array."""
    import jax

    return jax.tree_util.tree_map(np.asarray, tree)


def json_number(v):
    """A float for a JSON file, ``None`` where it is not finite (a flagged point)."""
    v = float(v)
    return v if np.isfinite(v) else None


def spread_indices(n: int, k: int):
    """At most ``k`` indices spread evenly over ``0 .. n - 1`` (both ends kept): the points checked against HiGHS."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).astype(int))


def grid_points(g) -> np.ndarray:
    """The points of a ``{start, stop, step}`` config grid: ``np.arange`` from ``start``, ``stop`` included
    when it lies on the step (within half a step)."""
    return np.arange(g.start, g.stop + 0.5 * g.step, g.step)


def intervals(x, mask) -> list:
    """``[[start, stop], ...]``: the runs of ``mask`` over the sorted grid ``x``, as floats."""
    out, start, prev = [], None, None
    for xi, mi in zip(x, mask, strict=False):
        if mi and start is None:
            start = xi
        if not mi and start is not None:
            out.append([float(start), float(prev)])
            start = None
        prev = xi
    if start is not None:
        out.append([float(start), float(prev)])
    return out


def write_csv(path: str, columns, data, first: str = "g", rest: str = ".6f", nan: str | None = None):
    """``data[c]`` for each of ``columns`` as a CSV table, one row per point: the first column in the format
    ``first``, the others in ``rest``; ``nan``: the text of a float NaN (``None``: the format's)."""

    def cell(v, fmt):
        return nan if nan is not None and isinstance(v, float) and math.isnan(v) else format(v, fmt)

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for row in zip(*(data[c] for c in columns), strict=False):
            w.writerow([cell(row[0], first)] + [cell(v, rest) for v in row[1:]])


def write_table_figure(out_dirs, name, columns, data, plot, title, csv_format=None, **plot_kw):
    """Into each output folder: ``<name>.csv``, the table of ``data[c]`` for each of ``columns``
    (:func:`write_csv`, ``csv_format`` its format keywords), and ``<name>.png``, drawn by
    ``plot(data, path, title=title, **plot_kw)``."""
    for d in out_dirs:
        write_csv(os.path.join(d, f"{name}.csv"), columns, data, **(csv_format or {}))
        plot(data, os.path.join(d, f"{name}.png"), title=title, **plot_kw)


def merge_into_json(path: str, name: str, cases: list, curves, statement: str, replaces) -> dict:
    """Merge one experiment's ``cases``, ``curves`` and summary ``statement`` into the JSON file that several
    experiments share (``{"cases": [...], "curves": {name: ...}, "summaries": {name: ...}}``), keeping the
    others' entries; ``replaces(case)``: whether an old case is this experiment's. Returns the merged data."""
    data = {"cases": [], "curves": {}, "summaries": {}}
    if os.path.exists(path):
        with open(path) as fh:
            data = json.load(fh)
    data["cases"] = [c for c in data.get("cases", []) if not replaces(c)] + cases
    data.setdefault("curves", {})[name] = curves
    data.setdefault("summaries", {})[name] = statement
    with open(path, "w") as fh:
        json.dump(data, fh, indent=1)
    return data
