"""The stability margin of a scene or a robot (the paper's margin LP) on the one LP engine.

:func:`solve_scene` / :func:`scene_margin` for any scene; :func:`solve_margin` / :func:`margin`
for a robot on one plane (Table I's StickyBot and its relatives), with a :class:`MarginSolution`
in the foot frames. The LP, its bracket and its gradients: :mod:`gecko_jax.solve`.
"""

from __future__ import annotations

import math
import typing

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike, DTypeLike

from .._typing import LimitSurface
from ..model import scene as sc
from ..model.contact import limit_rows
from ..model.robot import Robot
from ..model.scene import Scene
from ..model.validation import (
    check_limit,
    check_problem,
    check_robot,
    check_scene,
    robot_equilibrium,
    robot_key,
)
from ..numerics.pytree import pytree_dataclass
from ..solve import (
    BarrierSettings,
    Certified,
    SceneSolution,
    Schedule,
    host_basis,
    jit_by_size,
    resolve_dtype,
    resolve_schedule,
    resolve_settings,
    solve_mixed_unchecked,
    solve_scene_compiled,
    solve_scene_unchecked,
)

__all__ = ["MarginSolution", "solve_margin", "margin", "solve_scene", "scene_margin", "solve_batch_unchecked"]


@pytree_dataclass
class MarginSolution(Certified):
    """Result of :func:`solve_margin`; every array has the batch shape ``(...)`` in front.

    Attributes:
        margin: the margin, N: the smoothed ``d_t`` (or, in exact mode, ``lower``);
            ``nan`` where ``converged`` is False.
        lower: certified lower bound on the exact LP margin d*, N: the margin
            of the primal point found (its forces are ``forces_*``). Always
            ``margin <= lower`` in smoothed mode.
        upper: certified upper bound on d*, N (a dual objective); ``inf`` where
            no dual-feasible point was found.
        forces_body: ``(..., n_feet, 3)`` contact force of the surface on the
            robot at each foot, body frame, N.
        forces_foot: ``(..., n_feet, 3)`` the same as (F_L, F_T, F_N), foot frame, N.
        tail_force: ``(...)`` tail normal force, N (0 without a tail).
        gap_bound: smoothing bias bound ``m / t_final``, N (0 in exact mode):
            at the barrier optimum ``d* - gap_bound <= margin <= d*``.
        eq_residual: ``max |W C - b|``, N (and N m for moments).
        decrement: barrier Newton decrement at the returned point
            (dimensionless; 0 in exact mode).
        min_slack: smallest slack ``s_i`` (N) at the returned point (a simplex
            vertex: zero to rounding, its working rows' slack).
        iterations: ``(...)`` interior-point iterations taken by each point
            (``method="simplex"``: pivots).
        converged: finite, strictly feasible, equilibrium held, bracket no
            wider than ``bracket_tol`` and (smoothed) decrement below
            tolerance. Where False, ``margin`` is ``nan``; the other fields
            stay for inspection.
        refined: ``(...)`` bool, ``precision="mixed"`` only: the point was
            flagged in float32 and every field comes from its float64
            re-solve (False everywhere otherwise).
    """

    margin: jax.Array
    lower: jax.Array
    upper: jax.Array
    forces_body: jax.Array
    forces_foot: jax.Array
    tail_force: jax.Array
    gap_bound: jax.Array
    eq_residual: jax.Array
    decrement: jax.Array
    min_slack: jax.Array
    iterations: jax.Array
    converged: jax.Array
    refined: jax.Array


def solve_scene(
    scene: Scene,
    *,
    settings: BarrierSettings | None = None,
    schedule: Schedule | None = None,
    dtype: DTypeLike | None = None,
    precision: str | None = None,
) -> SceneSolution:
    """Stability margin of a scene (or a batch of scenes of one structure), with its certified bracket.

    The LP: maximize ``d`` over the contact unknowns with equilibrium and, for
    every row, ``(a_i . f - p_i) / ||a_i|| >= d`` (a margin row) or ``>= 0``
    (a hard row). Differentiable with ``jax.grad`` with respect to every
    array of the scene: contact positions, rotations (hence normals), rows,
    gravity and mass.

    Args:
        scene: :class:`gecko_jax.model.scene.Scene`, validated by :func:`gecko_jax.model.validation.check_scene`.
        settings: :class:`BarrierSettings`; default by dtype (smoothed).
        schedule: :class:`Schedule` (how the batch runs: loops, warm starts, the pool); default
            ``Schedule()``.
        dtype: float dtype; default float64 where enabled.
        precision: ``"mixed"``: solve in float32, re-solve in float64 exactly
            the points float32 flags (:func:`solve_mixed_unchecked`; returns
            float64, ``refined`` marks them; default settings float32's).

    Raises:
        ValueError: on an invalid scene (named field), before any solve.
    """
    check_scene(scene)
    if precision == "mixed":
        _, settings = resolve_settings(settings, dtype, precision)
        return solve_mixed_unchecked(scene, settings, resolve_schedule(schedule, settings))
    dtype, settings = resolve_settings(settings, resolve_dtype(dtype, scene.gravity), precision)
    schedule = resolve_schedule(schedule, settings)
    return solve_scene_compiled(
        math.prod(sc.batch_shape(scene)), scene, settings=settings, dtype=dtype, schedule=schedule
    )


def scene_margin(scene: Scene, **kwargs):
    """The margin, N, of :func:`solve_scene` (``nan`` where not converged); differentiable."""
    return solve_scene(scene, **kwargs).margin


class _Rows:
    """A limit given as arrays ``(A, p)`` (the robot path's shared feet)."""

    model = "directional_adhesion"

    def __init__(self, A, p):
        self.A, self.p = A, p

    def rows(self):
        return self.A, self.p


def _robot_scene(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, dtype):
    """The robot's scene (:func:`gecko_jax.model.scene.from_robot`), every array in ``dtype``."""

    def cast(x):
        return None if x is None else jnp.asarray(x, dtype)

    robot = type(robot)(cast(robot.foot_positions), cast(robot.mass), cast(robot.tail_position), robot.tail_formulation)
    return sc.from_robot(
        robot, _Rows(cast(A), cast(p)), cast(incline_deg), cast(foot_angles_deg), lateral_internal=lateral_internal
    )


def _margin_solution(sol: SceneSolution, robot) -> MarginSolution:
    n = robot.n_feet
    has_tail = robot.tail_position is not None
    tail_force = sol.forces[..., n, 2] if has_tail else jnp.zeros_like(sol.margin)
    return MarginSolution(
        margin=sol.margin,
        lower=sol.lower,
        upper=sol.upper,
        forces_body=sol.forces_body[..., :n, :],
        forces_foot=sol.forces[..., :n, :],
        tail_force=tail_force,
        gap_bound=sol.gap_bound,
        eq_residual=sol.eq_residual,
        decrement=sol.decrement,
        min_slack=sol.min_slack,
        iterations=sol.iterations,
        converged=sol.converged,
        refined=sol.refined,
    )


def solve_batch_unchecked(
    robot,
    A,
    p,
    incline_deg,
    foot_angles_deg,
    lateral_internal,
    settings,
    dtype,
    basis=None,
    given=None,
    aux=False,
    schedule: Schedule = Schedule(),
) -> typing.Any:
    """The batch solve behind :func:`solve_margin`, without input checks (callers validate).

    Builds the robot's scene (:func:`gecko_jax.model.scene.from_robot`) and solves
    it. ``basis``: optional ``(N, pinv)`` of the robot's equilibrium matrix
    (see ``_basis``), computed by the caller; grids over robots pass it from
    numpy so that no LAPACK call runs under ``vmap``.
    """
    scene = _robot_scene(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, dtype)
    sol = solve_scene_unchecked(scene, settings, dtype, basis, given, aux, schedule)
    if aux:
        return _margin_solution(sol[0], robot), sol[1]
    return _margin_solution(sol, robot)


def _margin_batch_unchecked(*args, aux=False, **kwargs):
    """:func:`solve_batch_unchecked`'s margin alone (its arguments): its compilations (and its
    gradient's) drop the forces and diagnostics."""
    sol = solve_batch_unchecked(*args, aux=aux, **kwargs)
    return (sol[0].margin, sol[1]) if aux else sol.margin


def _prepare_robot(robot, A, p, incline_deg, foot_angles_deg, lateral_internal, settings, dtype, schedule=None) -> dict:
    """The latency call's host basis of a concrete robot (its equilibrium is the batch's)."""
    return {"basis": host_basis(robot_equilibrium(robot_key(robot, lateral_internal)), dtype)}


_robot_statics = ("lateral_internal", "settings", "dtype", "schedule")


_solve_batch = jit_by_size(solve_batch_unchecked, static_argnames=_robot_statics, prepare=_prepare_robot)


_margin_batch = jit_by_size(_margin_batch_unchecked, static_argnames=_robot_statics, prepare=_prepare_robot)


_robot_scene_jit = jax.jit(_robot_scene, static_argnames=("lateral_internal", "dtype"))


def solve_margin(
    robot: Robot,
    adhesion: LimitSurface,
    incline_deg: ArrayLike,
    foot_angles_deg: ArrayLike,
    *,
    lateral_internal: bool = True,
    settings: BarrierSettings | None = None,
    schedule: Schedule | None = None,
    dtype: DTypeLike | None = None,
    precision: str | None = None,
) -> MarginSolution:
    """Stability margin with its certified bracket, contact forces and diagnostics.

    Args:
        robot: :class:`gecko_jax.Robot` (its ``tail_formulation`` says whether
            the tail's row counts in the margin).
        adhesion: a contact limit (``DirectionalAdhesion`` or any object with
            ``rows() -> (A (k, 3), p (k,))`` in the foot frame), shared by all feet.
        incline_deg: ``(...)`` surface incline, degrees, in [-180, 180]
            (0 floor, 90 wall, 180 ceiling; negative: head-down).
        foot_angles_deg: ``(..., n_feet)`` foot angles phi_n about Z, degrees.
        lateral_internal: if False, the body-frame X force of every foot is
            fixed to 0 (StickyBot's fore-aft-only actuation).
        settings: :class:`BarrierSettings`; default ``BarrierSettings.for_dtype(dtype)``
            (smoothed margin); ``BarrierSettings.exact()`` for the exact LP margin.
        schedule: :class:`Schedule`, how the batch runs (default ``Schedule()``).
        dtype: float dtype of the solve; default inferred from the angle
            inputs (float64 needs ``jax_enable_x64``).
        precision: ``"mixed"``: solve in float32 and re-solve in float64
            exactly the points float32 flags; every field float64, the
            re-solved points marked ``refined`` (see :func:`solve_scene`).

    Returns:
        :class:`MarginSolution` with leading batch shape
        ``broadcast(incline_deg.shape, foot_angles_deg.shape[:-1])``.

    Raises:
        ValueError: on invalid inputs (checked on concrete values, before any solve).
    """
    sol = _solve_robot(
        robot, adhesion, incline_deg, foot_angles_deg, lateral_internal, settings, schedule, dtype, precision
    )
    return typing.cast(MarginSolution, sol)


def _solve_robot(
    robot, adhesion, incline_deg, foot_angles_deg, lateral_internal, settings, schedule, dtype, precision, only=False
):
    """:func:`solve_margin`; ``only``: the margin array alone (:func:`margin`)."""
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    A, p = limit_rows(adhesion)
    if precision == "mixed":
        _, settings = resolve_settings(settings, dtype, precision)
        schedule = resolve_schedule(schedule, settings)
        scene = _robot_scene_jit(
            robot, A, p, incline_deg, foot_angles_deg, lateral_internal=bool(lateral_internal), dtype=jnp.float64
        )
        sol = _margin_solution(solve_mixed_unchecked(scene, settings, schedule), robot)
        return sol.margin if only else sol
    dtype, settings = resolve_settings(settings, resolve_dtype(dtype, incline_deg, foot_angles_deg), precision)
    schedule = resolve_schedule(schedule, settings)
    size = math.prod(np.broadcast_shapes(np.shape(incline_deg), np.shape(foot_angles_deg)[:-1]))
    return (_margin_batch if only else _solve_batch)(
        size,
        robot,
        A,
        p,
        incline_deg,
        foot_angles_deg,
        lateral_internal=bool(lateral_internal),
        settings=settings,
        dtype=dtype,
        schedule=schedule,
    )


def margin(
    robot: Robot,
    adhesion: LimitSurface,
    incline_deg: ArrayLike,
    foot_angles_deg: ArrayLike,
    *,
    lateral_internal: bool = True,
    settings: BarrierSettings | None = None,
    schedule: Schedule | None = None,
    dtype: DTypeLike | None = None,
    precision: str | None = None,
):
    """Stability margin, N, of the batch shape (see :func:`solve_margin`); ``nan``
    where the solve did not converge.

    Differentiable with ``jax.grad`` with respect to every array in ``robot``,
    ``adhesion``, ``incline_deg`` and ``foot_angles_deg``: the exact implicit
    gradient of the smoothed margin, or the dual gradient of d* in exact mode.
    """
    return _solve_robot(
        robot, adhesion, incline_deg, foot_angles_deg, lateral_internal, settings, schedule, dtype, precision, only=True
    )
