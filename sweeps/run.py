"""Run one validated experiment and write its outputs; shared by the Hydra entry points."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import time

import numpy as np

from .common import setup_jax
from .schema import GRID_KINDS, Config


def run_experiment(cfg: Config, run_dir: str):
    """Run ``cfg.experiment`` and write its files into ``run_dir`` (and ``cfg.out_dir`` if set)."""
    setup_jax(cfg)
    out_dirs = [run_dir] + ([cfg.out_dir] if cfg.out_dir else [])
    for d in out_dirs:
        os.makedirs(d, exist_ok=True)
    t = time.perf_counter()
    kind = cfg.experiment.kind
    if kind in GRID_KINDS:
        from .grid_run import RUNNERS

        summary = RUNNERS[kind](cfg, out_dirs)
    elif kind == "climbing_step":
        from .gait_run import run_climbing_step

        summary = run_climbing_step(cfg, out_dirs)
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
