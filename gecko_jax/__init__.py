"""gecko_jax: stability margins of climbing robots with directional dry-adhesive feet.

Implements and extends Santos et al., *Gecko-Inspired Climbing Behaviors on
Vertical and Overhanging Surfaces* (StickyBot). Units: N, m, kg; angles in
degrees at the interface. Frames and signs: ``shared/model.md``.
"""

from .contact import DirectionalAdhesion, PolyhedralLimit
from .devices import use_host_devices
from .reference import LPSolution, lp_margin, lp_solve
from .robot import AngleMap, Robot, stickybot, stickybot_angles
from .solver import BarrierSettings, MarginSolution, margin, solve_margin

__all__ = [
    "Robot",
    "AngleMap",
    "stickybot",
    "stickybot_angles",
    "DirectionalAdhesion",
    "PolyhedralLimit",
    "BarrierSettings",
    "MarginSolution",
    "margin",
    "solve_margin",
    "LPSolution",
    "lp_margin",
    "lp_solve",
    "use_host_devices",
]
