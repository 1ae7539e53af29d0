"""The experiment kinds: each runner module declares its own; this module collects them.

A runner module lists its kinds in a module-level ``EXPERIMENTS`` tuple of :class:`Experiment`;
:func:`experiments` reads that tuple from every module of :data:`RUNNER_MODULES` (imported on
first use, so that ``schema.py``, which the runner modules import, may call it inside its
checks) and refuses a kind declared twice.

A new kind: its runner ``run(cfg, out_dirs) -> summary dict`` and its :class:`Experiment` in a
runner module (a new module joins :data:`RUNNER_MODULES`), and its config in
``configs/experiment/``.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from functools import cache
from types import MappingProxyType, ModuleType
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .schema import Config

#: The modules (of this package) that declare experiments; their kinds are listed in this order.
RUNNER_MODULES = (
    "grid_run",
    "studies_run",
    "design_run",
    "limit_run",
    "gait_run",
    "claims_run",
    "terrain_run",
    "region_run",
    "actuation_run",
    "risk_run",
    "motion_run",
    "pads_run",
)


@dataclass(frozen=True)
class Experiment:
    """One experiment kind: its runner and what the rest of the package needs to know about it.

    ``grid``: it evaluates a margin grid: its axes and angle DOFs are checked when the config is
    validated, and a sharded run whose store is not complete yet reports ``status: incomplete``.
    ``turns_rear``: it turns ``experiment.rear_dof`` (aligned 0 / reversed 180), checked at validation.
    ``sections``: the structured sections of ``experiment`` it reads (``experiment.<section>``); a
    section's checks that need the robot run only for the kinds that read it.
    ``needs_legs`` / ``needs_tail``: the robot must have legs (``robot.urdf``) / a tail.
    ``check``: the kind's own checks of the validated config (raise ``ConfigError``), run last.
    """

    kind: str
    run: Callable[[Config, list[str]], dict[str, Any]]
    grid: bool = False
    turns_rear: bool = False
    sections: tuple[str, ...] = ()
    needs_legs: bool = False
    needs_tail: bool = False
    check: Callable[[Config], None] | None = None


def collect(modules: Iterable[ModuleType]) -> dict[str, Experiment]:
    """``{kind: Experiment}`` from the ``EXPERIMENTS`` of ``modules``, in order; a kind declared twice raises."""
    from .schema import ExperimentConfig

    known = {f.name for f in dataclasses.fields(ExperimentConfig)}
    out: dict[str, Experiment] = {}
    where: dict[str, str] = {}
    for module in modules:
        for exp in module.EXPERIMENTS:
            if not isinstance(exp, Experiment):
                raise TypeError(f"{module.__name__}.EXPERIMENTS holds {exp!r}, not an Experiment")
            if exp.kind in out:
                raise ValueError(
                    f"experiment kind {exp.kind!r} is declared twice: in {where[exp.kind]} and {module.__name__}"
                )
            unknown = [s for s in exp.sections if s not in known]
            if unknown:
                raise ValueError(f"experiment kind {exp.kind!r} reads experiment.{unknown[0]}, which the schema lacks")
            out[exp.kind] = exp
            where[exp.kind] = module.__name__
    return out


@cache
def experiments() -> Mapping[str, Experiment]:
    """Every registered experiment, ``{kind: Experiment}`` (read-only), in the order of :data:`RUNNER_MODULES`."""
    package = __name__.rpartition(".")[0]
    return MappingProxyType(collect(importlib.import_module(f"{package}.{m}") for m in RUNNER_MODULES))


def kinds() -> tuple[str, ...]:
    """The registered kinds, in order."""
    return tuple(experiments())


def experiment(kind: str) -> Experiment:
    """The :class:`Experiment` of ``kind``; an unknown kind raises ``ConfigError`` naming every known one."""
    from .schema import ConfigError

    try:
        return experiments()[kind]
    except KeyError:
        raise ConfigError(f"experiment.kind must be one of {kinds()}; got {kind!r}") from None
