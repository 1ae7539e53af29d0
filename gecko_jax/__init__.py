"""gecko_jax: stability margins of climbing robots with directional dry-adhesive feet.

Implements and extends Santos et al., *Gecko-Inspired Climbing Behaviors on
Vertical and Overhanging Surfaces* (StickyBot). Units: N, m, kg; angles in
degrees at the interface. Frames and signs: ``docs/model.md``.
"""

from typing import TYPE_CHECKING

from ._version import __version__
from .contact import Coulomb, DirectionalAdhesion, Microspine, PolyhedralLimit, PreloadAdhesion, Unilateral
from .demand import FrontAdhesion, front_adhesion
from .devices import use_host_devices
from .legs import Leg, LeggedRobot, leg_scene
from .regions import CapacitySolution, Region, capacity, region
from .robot import AngleMap, Robot, stickybot, stickybot_angles
from .scene import Contact, Scene
from .solver import BarrierSettings, MarginSolution, SceneSolution, margin, scene_margin, solve_margin, solve_scene
from .urdf import load_urdf

__all__ = [
    "__version__",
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
    "Scene",
    "SceneSolution",
    "solve_scene",
    "scene_margin",
    "FrontAdhesion",
    "front_adhesion",
    "lp_scene",
    "BarrierSettings",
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
    "lp_support",
    "lp_capacity",
    "Leg",
    "LeggedRobot",
    "leg_scene",
    "load_urdf",
]

# The HiGHS reference pulls in scipy.optimize (0.33 s of the package's 1.4 s import, measured with
# python -X importtime): it loads on first use of one of its names.
_LAZY = ("LPSolution", "lp_capacity", "lp_margin", "lp_scene", "lp_solve", "lp_support")

if TYPE_CHECKING:
    from .reference import LPSolution, lp_capacity, lp_margin, lp_scene, lp_solve, lp_support


def __getattr__(name):
    if name in _LAZY:
        from . import reference

        return getattr(reference, name)
    raise AttributeError(f"module 'gecko_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
