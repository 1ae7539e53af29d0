"""Figures: the paper's Figs. 8-11 from sweep results, the studies beside them, terrain, regions,
legs, risk, motion and pads, and a multirun comparison (one module per topic, every figure a public name here).

The only subpackage that imports matplotlib (with the non-interactive Agg backend).
"""

from ._legs import plot_actuation, plot_motor_sizing, plot_posture
from ._motion import plot_accel, plot_motion_overview, plot_transition, plot_yaw_turn
from ._pads import plot_gripper, plot_pad_feet, plot_pad_scaling, plot_pads_overview, plot_tile_loss
from ._paper import (
    plot_comparison,
    plot_design,
    plot_fig10,
    plot_fig11,
    plot_grid,
    plot_limit_3d,
    plot_limit_sections,
    plot_orientation_map,
    plot_tradeoff,
)
from ._risk import plot_contingency, plot_design_risk, plot_risk
from ._studies import (
    plot_active_tail,
    plot_head_down,
    plot_passive_ankle,
    plot_preload,
    plot_support_region,
    plot_tail_study,
)
from ._terrain import (
    plot_capacity,
    plot_design_region,
    plot_regions,
    plot_terrain_curves,
    plot_terrain_overview,
    plot_terrain_pole,
    plot_terrain_rough,
)

__all__ = [
    "plot_accel",
    "plot_transition",
    "plot_yaw_turn",
    "plot_motion_overview",
    "plot_pad_scaling",
    "plot_pad_feet",
    "plot_gripper",
    "plot_tile_loss",
    "plot_pads_overview",
    "plot_orientation_map",
    "plot_fig10",
    "plot_comparison",
    "plot_design",
    "plot_limit_sections",
    "plot_limit_3d",
    "plot_fig11",
    "plot_tradeoff",
    "plot_grid",
    "plot_active_tail",
    "plot_head_down",
    "plot_support_region",
    "plot_passive_ankle",
    "plot_tail_study",
    "plot_preload",
    "plot_terrain_curves",
    "plot_terrain_pole",
    "plot_terrain_rough",
    "plot_terrain_overview",
    "plot_regions",
    "plot_capacity",
    "plot_design_region",
    "plot_actuation",
    "plot_posture",
    "plot_motor_sizing",
    "plot_risk",
    "plot_contingency",
    "plot_design_risk",
]
