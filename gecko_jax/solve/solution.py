"""The solve's output pytree: :class:`SceneSolution` (value, bracket, flags, forces, diagnostics),
and :class:`Status`, the one vocabulary of why a point has no certified value.
"""

from __future__ import annotations

import enum

import jax

from ..numerics.pytree import pytree_dataclass


class Status(enum.IntEnum):
    """Why a point of a solution has, or has not, a certified value.

    Every solution's ``converged`` flag is ``status == Status.SOLVED``; a solution that can fail
    in more than one way (the climbing step's :class:`~gecko_jax.analyses.gait.StepSolution`)
    also carries the code, an integer array of these values.
    """

    #: Solved: the value is certified (its bracket or gap bound holds).
    SOLVED = 0
    #: No point satisfies the rows (e.g. a release's conditions admit no force).
    INFEASIBLE = 1
    #: A margin floor at or above what the max-margin forces hold.
    FLOOR_UNREACHABLE = 2
    #: The iteration stopped without meeting its test (its cap, or a step that is not finite).
    NOT_CONVERGED = 3


@pytree_dataclass
class SceneSolution:
    """Result of :func:`solve_scene`; every array has the scene's batch shape ``(...)`` in front.

    Attributes:
        margin: N, the smoothed ``d_t`` (exact mode: ``lower``); ``nan`` where not converged.
        lower, upper: the certified bracket ``lower <= d* <= upper``, N.
        forces: ``(..., n_contacts, 3)`` each contact's force of the surface on
            the robot in its own frame (F_L, F_T, F_N), N.
        forces_body: ``(..., n_contacts, 3)`` the same in the body frame, N.
        moments: ``(..., n_contacts, 3)`` each contact's moment about its own point in its own
            frame, N m: zero for a point contact, a pad's couple (:mod:`gecko_jax.model.pads`).
        gap_bound, eq_residual, decrement, min_slack, iterations, converged, refined:
            as in :class:`MarginSolution`.
    """

    margin: jax.Array
    lower: jax.Array
    upper: jax.Array
    forces: jax.Array
    forces_body: jax.Array
    moments: jax.Array
    gap_bound: jax.Array
    eq_residual: jax.Array
    decrement: jax.Array
    min_slack: jax.Array
    iterations: jax.Array
    converged: jax.Array
    refined: jax.Array
