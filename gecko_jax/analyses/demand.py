"""Adhesion demand: the least adhesion a set of contacts (the front feet) must supply.

The paper's claim about the tail (Sec. V) is about this, not the margin: "the
tail is particularly helpful on steep slopes to reduce the necessary
adhesive force at the front limbs". The LP (docs/model.md, "Adhesion demand")::

    minimize_{forces}  max_{i in front} (-F_N,i)
    s.t. equilibrium,  every row of every contact  a . f >= p  (hard),
         the tail F_N >= 0 (hard)

is the scene LP with the limit rows hard and one margin row ``F_N,i >= d``
per front foot: ``d* = max min_i F_N,i`` and the demand is ``-d*`` (N;
negative means every front foot can press). It is solved by the margin
solver (:func:`gecko_jax.analyses.margin.solve_scene`), so it has the same certified
bracket, exact and smoothed modes and implicit gradients.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ..model.scene import Scene, from_robot
from ..numerics.pytree import pytree_dataclass
from ..solve import BarrierSettings, SceneSolution
from .margin import solve_scene

__all__ = ["demand_scene", "front_adhesion", "FrontAdhesion"]


def demand_scene(scene: Scene, front: Sequence[int]) -> Scene:
    """The demand LP's scene: every row of ``scene`` hard, plus ``F_N >= d`` (a margin row) on each ``front``
    contact."""
    front = tuple(int(i) for i in front)
    if not front:
        raise ValueError("front must name at least one contact")
    bad = [i for i in front if not 0 <= i < scene.n_contacts]
    if bad:
        raise ValueError(f"front names contact {bad[0]}; the scene's contacts are 0..{scene.n_contacts - 1}")
    cs = []
    for j, c in enumerate(scene.contacts):
        c = c.replace(margin_rows=(False,) * c.n_rows)
        if j in front:
            A = jnp.asarray(c.A)
            # F_N >= 0 (a pad's rows are over its wrench, the normal force its third component).
            e_n = np.eye(A.shape[-1])[2]
            row = jnp.broadcast_to(jnp.asarray(e_n, A.dtype), A.shape[:-2] + (1, A.shape[-1]))
            p = jnp.asarray(c.p)
            c = c.replace(
                A=jnp.concatenate([A, row], -2),
                p=jnp.concatenate([p, jnp.zeros(p.shape[:-1] + (1,), p.dtype)], -1),
                margin_rows=c.margin_rows + (True,),
            )
        cs.append(c)
    return scene.replace(contacts=tuple(cs))


@pytree_dataclass
class FrontAdhesion:
    """Result of :func:`front_adhesion`; arrays of the batch shape.

    Attributes:
        demand: N, ``max_i (-F_N,i)`` over the front feet at the optimum
            (``nan`` where not converged or infeasible). Smoothed mode: the
            barrier optimum's value, within ``gap_bound`` above the exact demand.
        lower, upper: certified bracket on the exact demand (``-upper(d) <= demand* <= -lower(d)``).
        solution: the underlying :class:`SceneSolution` of the max-min LP.
    """

    demand: jax.Array
    lower: jax.Array
    upper: jax.Array
    solution: SceneSolution


def front_adhesion(
    robot,
    limit,
    incline_deg,
    foot_angles_deg,
    *,
    front: Sequence[int] | None = None,
    lateral_internal: bool = True,
    settings: BarrierSettings | None = None,
    dtype=None,
) -> FrontAdhesion:
    """The least adhesion the front feet must supply, N (negative: they can all press).

    ``front``: 0-based foot indices; default the feet ahead of the COM
    (``y > 0``: StickyBot's feet 1 and 2). The robot's tail, if any, is a
    hard ``F_N >= 0`` row. Where no forces satisfy every limit the LP is
    infeasible and the point is flagged (``nan``); a margin with
    ``upper < 0`` (:func:`gecko_jax.solve_margin`) certifies that case.
    """
    if front is None:
        y = np.asarray(robot.foot_positions, float)[:, 1]
        front = tuple(int(i) for i in np.nonzero(y > 0)[0])
    scene = from_robot(robot, limit, incline_deg, foot_angles_deg, lateral_internal=lateral_internal, tail="support")
    sol = solve_scene(demand_scene(scene, front), settings=settings, dtype=dtype)
    return FrontAdhesion(-sol.margin, -sol.upper, -sol.lower, sol)
