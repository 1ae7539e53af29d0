"""gecko_jax: stability margins of climbing robots with directional dry-adhesive feet.

Implements and extends Santos et al., *Gecko-Inspired Climbing Behaviors on
Vertical and Overhanging Surfaces* (StickyBot). Units: N, m, kg; angles in
degrees at the interface. Frames and signs: ``docs/model.md``.

The package is four layers, each importing only those below it (``.ci/run`` checks the order
with import-linter): :mod:`gecko_jax.model` (robots, contacts, scenes, statics, legs),
:mod:`gecko_jax.solve` (the one LP engine and the HiGHS reference), :mod:`gecko_jax.analyses`
(margin, regions and capacities, risk, demand, the step, design) and :mod:`gecko_jax.workflows`
(grids, stores, devices, plotting), over :mod:`gecko_jax.numerics` (dense kernels, the
implicit adjoint). The names below are the public API.
"""

from typing import TYPE_CHECKING

from . import analyses, model, numerics, solve, workflows
from ._version import __version__
from .analyses.capacity import CapacitySolution, capacity
from .analyses.committed import CommittedProbability, committed_probability
from .analyses.demand import FrontAdhesion, front_adhesion
from .analyses.margin import MarginSolution, margin, scene_margin, solve_margin, solve_scene
from .analyses.regions import Region, region
from .analyses.risk import Contingency, HoldProbability, chance_margin, contingency, hold_probability
from .model.contact import Coulomb, DirectionalAdhesion, Microspine, PolyhedralLimit, PreloadAdhesion, Unilateral
from .model.legs import Leg, LeggedRobot, leg_scene
from .model.pads import Pad, tiled_pad
from .model.robot import AngleMap, Robot, stickybot, stickybot_angles
from .model.scene import Contact, Scene
from .model.urdf import load_urdf
from .solve.settings import BarrierSettings, Schedule
from .solve.solution import SceneSolution, Status
from .workflows.devices import use_host_devices

__all__ = [
    "__version__",
    "model",
    "solve",
    "analyses",
    "workflows",
    "numerics",
    "Robot",
    "AngleMap",
    "stickybot",
    "stickybot_angles",
    "DirectionalAdhesion",
    "PolyhedralLimit",
    "Coulomb",
    "Unilateral",
    "Microspine",
    "PreloadAdhesion",
    "Contact",
    "Pad",
    "tiled_pad",
    "Scene",
    "SceneSolution",
    "Status",
    "solve_scene",
    "scene_margin",
    "FrontAdhesion",
    "front_adhesion",
    "lp_scene",
    "BarrierSettings",
    "Schedule",
    "MarginSolution",
    "margin",
    "solve_margin",
    "LPSolution",
    "lp_margin",
    "lp_solve",
    "use_host_devices",
    "Region",
    "region",
    "CapacitySolution",
    "capacity",
    "chance_margin",
    "committed_probability",
    "CommittedProbability",
    "hold_probability",
    "HoldProbability",
    "contingency",
    "Contingency",
    "lp_support",
    "lp_capacity",
    "Leg",
    "LeggedRobot",
    "leg_scene",
    "load_urdf",
]

# The HiGHS reference pulls in scipy.optimize (a large part of the package's import time,
# python -X importtime): it loads on first use of one of its names.
_LAZY = ("LPSolution", "lp_capacity", "lp_margin", "lp_scene", "lp_solve", "lp_support")

if TYPE_CHECKING:
    from .solve.reference import LPSolution, lp_capacity, lp_margin, lp_scene, lp_solve, lp_support


def __getattr__(name):
    if name in _LAZY:
        from .solve import reference

        return getattr(reference, name)
    raise AttributeError(f"module 'gecko_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
