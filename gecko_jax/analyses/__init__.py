"""The questions a designer asks, each a problem built from a scene for the one LP engine
(:mod:`gecko_jax.solve`): the stability margin (:mod:`.margin`), support regions
(:mod:`.regions`) and load capacities (:mod:`.capacity`) on the load LP (:mod:`.loads`), the
front limbs' adhesion demand (:mod:`.demand`), a moving body (:mod:`.motion`: the gravito-inertial
margin, feasible accelerations, the fastest safe motion along a path), random strength and contact loss
(:mod:`.risk`, :mod:`.committed`), the climbing step (:mod:`.steps` what it is, :mod:`.gait` its forces),
gradient-based design studies (:mod:`.design`, :mod:`.design_region`) and choosing among solved poses
(:mod:`.selection`). Their main functions and solutions are top-level names of
:mod:`gecko_jax` (``margin``, ``solve_scene``, ``region``, ``capacity``, ...).
"""

from typing import TYPE_CHECKING

from . import capacity, committed, demand, loads, margin, motion, polygons, regions, risk, selection, steps

if TYPE_CHECKING:
    from . import design, design_region, gait

__all__ = [
    "capacity",
    "committed",
    "demand",
    "design",
    "design_region",
    "gait",
    "loads",
    "margin",
    "motion",
    "polygons",
    "regions",
    "risk",
    "selection",
    "steps",
]


def __getattr__(name):
    # The step and the design studies load optax and compile programs of their own: on first use.
    if name in ("gait", "design", "design_region"):
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
