"""Run one validated experiment and write its outputs; shared by the Hydra entry points."""

from __future__ import annotations

import dataclasses
import json
import os
import time

from .common import Incomplete, setup_jax, store_path
from .registry import experiment
from .schema import Config


def run_experiment(cfg: Config, run_dir: str, store_dir=None, summary_file: str = "summary.json"):
    """Run ``cfg.experiment`` and write its files into ``run_dir`` (and ``cfg.out_dir`` if set).

    A grid experiment's labeled result goes to ``<store dir>/<name>.zarr``:
    ``cfg.sweep.store_dir``, else ``cfg.out_dir``, else ``store_dir``, else ``run_dir``.
    The kind's runner comes from the registry (sweeps/registry.py); an unknown kind raises ``ConfigError``.
    """
    exp = experiment(cfg.experiment.kind)  # before anything is written
    setup_jax(cfg)
    out_dirs = [run_dir] + ([cfg.out_dir] if cfg.out_dir else [])
    for d in out_dirs:
        os.makedirs(d, exist_ok=True)
    if cfg.sweep.store_dir is None:
        where = cfg.out_dir or store_dir or run_dir
        cfg = dataclasses.replace(cfg, sweep=dataclasses.replace(cfg.sweep, store_dir=os.path.abspath(where)))
    os.makedirs(cfg.sweep.store_dir, exist_ok=True)
    t = time.perf_counter()
    if exp.grid:
        try:
            summary = exp.run(cfg, out_dirs)
        except Incomplete as inc:
            summary = inc.summary(cfg.experiment.name)
        else:
            if cfg.sweep.store:
                summary.setdefault("store", store_path(cfg))
            summary.setdefault("status", "complete")
    else:
        summary = exp.run(cfg, out_dirs)
    summary["seconds"] = round(time.perf_counter() - t, 2)
    import jax

    summary["host_devices"] = len(jax.devices())
    with open(os.path.join(run_dir, summary_file), "w") as fh:
        json.dump(summary, fh, indent=2)
    return summary
