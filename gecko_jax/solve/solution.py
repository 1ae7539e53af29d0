"""The solve's output pytree: :class:`SceneSolution` (value, bracket, flags, forces, diagnostics),
and :class:`Status`, the one vocabulary of why a point has no certified value.
"""

from __future__ import annotations

import enum
import typing

import jax
import jax.numpy as jnp

from ..numerics.pytree import pytree_dataclass


class Status(enum.IntEnum):
    """Why a point of a solution has, or has not, a certified value.

    Every solution's ``converged`` flag is ``status == Status.SOLVED``, and every solution has a
    ``status``: an integer array of these values. A solve whose certificate either holds or not
    (the LP engine's margin and load LPs, the barrier QP, the risk programs: :class:`Certified`)
    reports ``SOLVED`` or ``NOT_CONVERGED``; one that can fail in more than one way (the climbing
    step's :class:`~gecko_jax.analyses.gait.StepSolution`) carries its code as a field.
    """

    #: Solved: the value is certified (its bracket or gap bound holds).
    SOLVED = 0
    #: No point satisfies the rows (e.g. a release's conditions admit no force).
    INFEASIBLE = 1
    #: A margin floor at or above what the max-margin forces hold.
    FLOOR_UNREACHABLE = 2
    #: The iteration stopped without meeting its test (its cap, or a step that is not finite).
    NOT_CONVERGED = 3


class Certified:
    """A solution whose points are certified or not (its ``converged`` field): its :class:`Status`.

    The engine's certificate proves a value (a bracket, a gap bound) or proves nothing; it does not
    prove infeasibility, so a point that is not ``SOLVED`` is ``NOT_CONVERGED``.
    """

    converged: typing.Any

    @property
    def status(self) -> jax.Array:
        """``(...)`` int32 :class:`Status` codes: ``SOLVED`` where ``converged``, else ``NOT_CONVERGED``."""
        return jnp.where(jnp.asarray(self.converged), int(Status.SOLVED), int(Status.NOT_CONVERGED)).astype(jnp.int32)


@pytree_dataclass
class SceneSolution(Certified):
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
