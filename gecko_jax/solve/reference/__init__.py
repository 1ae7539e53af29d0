"""Exact reference: the margin LP solved with scipy's HiGHS (``linprog(method="highs")``).

Built independently of :mod:`gecko_jax.model.statics` and the JAX solver: plain
numpy, all three force components per foot kept as unknowns (a pad's force and moment), and fore-aft-only
actuation imposed as explicit equalities ``f_x = 0`` (HiGHS' presolve deals
with the redundant X force balance this creates).
"""

from ._committed import committed_log_p_at, cvxpy_committed, cvxpy_committed_problem, slsqp_committed
from ._loads import LoadLP, com_wrench, load_polytope, lp_capacity, lp_load, lp_support
from ._robot import LPSolution, lp_margin, lp_solve
from ._scene import (
    SceneLP,
    TorqueLP,
    lp_actuated_scene,
    lp_min_torques,
    lp_scene,
    lp_scene_margin,
    scene_constraints,
    scene_unknowns,
    strip_torque_rows,
    torque_body_rows,
)
from ._step import highs_qp_step_effort, lp_step_margin, qp_step_effort

__all__ = [
    "LPSolution",
    "SceneLP",
    "lp_solve",
    "lp_margin",
    "lp_scene",
    "lp_scene_margin",
    "scene_constraints",
    "scene_unknowns",
    "torque_body_rows",
    "strip_torque_rows",
    "lp_actuated_scene",
    "TorqueLP",
    "lp_min_torques",
    "lp_step_margin",
    "qp_step_effort",
    "highs_qp_step_effort",
    "LoadLP",
    "lp_support",
    "lp_load",
    "lp_capacity",
    "load_polytope",
    "com_wrench",
    "committed_log_p_at",
    "slsqp_committed",
    "cvxpy_committed_problem",
    "cvxpy_committed",
]
