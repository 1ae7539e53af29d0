"""The solve's output pytree: :class:`SceneSolution` (value, bracket, flags, forces, diagnostics)."""

from __future__ import annotations

import jax

from ..numerics.pytree import pytree_dataclass


@pytree_dataclass
class SceneSolution:
    """Result of :func:`solve_scene`; every array has the scene's batch shape ``(...)`` in front.

    Attributes:
        margin: N, the smoothed ``d_t`` (exact mode: ``lower``); ``nan`` where not converged.
        lower, upper: the certified bracket ``lower <= d* <= upper``, N.
        forces: ``(..., n_contacts, 3)`` each contact's force of the surface on
            the robot in its own frame (F_L, F_T, F_N), N.
        forces_body: ``(..., n_contacts, 3)`` the same in the body frame, N.
        gap_bound, eq_residual, decrement, min_slack, iterations, converged, refined:
            as in :class:`MarginSolution`.
    """

    margin: jax.Array
    lower: jax.Array
    upper: jax.Array
    forces: jax.Array
    forces_body: jax.Array
    gap_bound: jax.Array
    eq_residual: jax.Array
    decrement: jax.Array
    min_slack: jax.Array
    iterations: jax.Array
    converged: jax.Array
    refined: jax.Array
