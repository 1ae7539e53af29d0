"""Helpers shared by the experiment runners: JAX setup, the config's robot/surface/solver, axis labels."""

from __future__ import annotations

import numpy as np

from .schema import Config

def setup_jax(cfg: Config):
    import jax

    # Float64 is a process-wide JAX switch; the entry point owns it, not the library.
    jax.config.update("jax_enable_x64", cfg.solver.dtype == "float64")


def build(cfg: Config):
    robot, adhesion = cfg.robot.robot(), cfg.adhesion.limit()
    kw = dict(settings=cfg.solver.settings(), dtype=cfg.solver.dtype, progress=cfg.solver.progress,
              devices=cfg.solver.devices)
    return robot, adhesion, kw


def dof_label(angle_map, name: str) -> str:
    """Axis label of an angle DOF, e.g. ``front foot angle $\\phi_2 = -\\phi_1$ (deg)`` (feet 1-based, as the paper)."""
    j = angle_map.names.index(name)
    feet = sorted(((i, s) for i, (d, s) in enumerate(zip(angle_map.dof_of_foot, angle_map.signs)) if d == j),
                  key=lambda t: (t[1] < 0, t[0]))
    terms = [("" if s > 0 else "-") + rf"\phi_{i + 1}" for i, s in feet]
    return f"{name} foot angle ${' = '.join(terms)}$ (deg)"


def axis_label(cfg: Config, name: str) -> str:
    from gecko_jax.sweeps import AXIS_UNITS

    am = cfg.angle_map()
    return dof_label(am, name) if name in am.names else f"{name} ({AXIS_UNITS[name]})"


def grid_of(cfg: Config, axes, **kw):
    """``gecko_jax.sweeps.grid`` with the config's robot, surface, angle map and solver settings."""
    from gecko_jax import sweeps

    robot, adh, skw = build(cfg)
    e = cfg.experiment
    args = dict(angle_map=cfg.angle_map(), incline_deg=e.incline_deg, lateral_internal=e.lateral_internal,
                desc=e.name, **skw)
    args.update(kw)
    return sweeps.grid(robot, adh, axes, **args)
