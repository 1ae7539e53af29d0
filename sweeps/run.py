"""Run one validated experiment and write its outputs; shared by the Hydra entry points."""

from __future__ import annotations

import dataclasses
import json
import os
import time

from .common import setup_jax
from .schema import GRID_KINDS, Config


def run_experiment(cfg: Config, run_dir: str, store_dir=None):
    """Run ``cfg.experiment`` and write its files into ``run_dir`` (and ``cfg.out_dir`` if set).

    A grid experiment's labeled result goes to ``<store dir>/<name>.zarr``:
    ``cfg.sweep.store_dir``, else ``cfg.out_dir``, else ``store_dir``, else ``run_dir``.
    """
    setup_jax(cfg)
    out_dirs = [run_dir] + ([cfg.out_dir] if cfg.out_dir else [])
    for d in out_dirs:
        os.makedirs(d, exist_ok=True)
    if cfg.sweep.store_dir is None:
        where = cfg.out_dir or store_dir or run_dir
        cfg = dataclasses.replace(cfg, sweep=dataclasses.replace(cfg.sweep, store_dir=os.path.abspath(where)))
    os.makedirs(cfg.sweep.store_dir, exist_ok=True)
    t = time.perf_counter()
    kind = cfg.experiment.kind
    if kind in GRID_KINDS:
        from .common import Incomplete
        from .grid_run import RUNNERS

        try:
            summary = RUNNERS[kind](cfg, out_dirs)
        except Incomplete as inc:
            st = inc.status
            summary = dict(
                figure=cfg.experiment.name,
                status="incomplete",
                message=str(inc),
                store=st.path,
                blocks_done=st.blocks_done,
                blocks_total=st.blocks_total,
                shard=st.shard,
                num_shards=st.num_shards,
                blocks_computed=st.blocks_computed,
            )
        else:
            if cfg.sweep.store:
                from .common import store_path

                summary.setdefault("store", store_path(cfg))
            summary.setdefault("status", "complete")
    elif kind == "climbing_step":
        from .gait_run import run_climbing_step

        summary = run_climbing_step(cfg, out_dirs)
    elif kind in ("corner", "pole", "wall_to_ceiling", "rough"):
        from .terrain_run import RUNNERS as TERRAIN

        summary = TERRAIN[kind](cfg, out_dirs)
    elif kind in ("tail_study", "preload"):
        from .claims_run import RUNNERS as CLAIMS

        summary = CLAIMS[kind](cfg, out_dirs)
    elif kind in ("region", "capacity", "design_region"):
        from .region_run import RUNNERS as REGIONS

        summary = REGIONS[kind](cfg, out_dirs)
    elif kind in ("actuation", "posture", "motor_sizing"):
        from .actuation_run import RUNNERS as ACTUATION

        summary = ACTUATION[kind](cfg, out_dirs)
    elif kind == "design":
        from .design_run import run_design

        summary = run_design(cfg, out_dirs)
    else:
        from .limit_run import run_limit_surface

        summary = run_limit_surface(cfg, out_dirs)
    summary["seconds"] = round(time.perf_counter() - t, 2)
    import jax

    summary["host_devices"] = len(jax.devices())
    with open(os.path.join(run_dir, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    return summary
