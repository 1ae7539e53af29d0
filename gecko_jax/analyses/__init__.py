"""The questions a designer asks, each a problem built from a scene for the one LP engine
(:mod:`gecko_jax.solve`): the stability margin (:mod:`.margin`), support regions and load
capacities (:mod:`.regions`), the front limbs' adhesion demand (:mod:`.demand`), the climbing
step (:mod:`.gait`), gradient-based design studies (:mod:`.design`) and choosing among solved
poses (:mod:`.selection`).

The margin itself, ``margin(robot, ...)``, is :func:`gecko_jax.margin` (the module
:mod:`.margin` keeps the name here).
"""

from typing import TYPE_CHECKING

from . import demand, margin, regions, selection
from .demand import FrontAdhesion, front_adhesion
from .margin import MarginSolution, scene_margin, solve_margin, solve_scene
from .regions import CapacitySolution, Region, capacity, region

if TYPE_CHECKING:
    from . import design, gait

__all__ = [
    "demand",
    "design",
    "gait",
    "margin",
    "regions",
    "selection",
    "MarginSolution",
    "solve_margin",
    "solve_scene",
    "scene_margin",
    "FrontAdhesion",
    "front_adhesion",
    "Region",
    "region",
    "CapacitySolution",
    "capacity",
]


def __getattr__(name):
    # The step and the design studies compile programs of their own and load optax: on first use.
    if name in ("gait", "design"):
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
