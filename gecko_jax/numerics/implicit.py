"""The two adjoints every solver of the package takes: implicit differentiation of a root, and the
envelope gradient of an optimal value.

A solver's output ``y*(theta)`` is defined by an optimality residual
``F(y*, theta) = 0`` (:func:`gecko_jax.solve.kkt_residual`,
:func:`gecko_jax.solve.barrier_qp.residual`). Differentiating it,
``dF/dy . dy* + dF/dtheta = 0``, so a cotangent ``y_bar`` pulls back to

    theta_bar = -(dF/dtheta)^T u,    (dF/dy)^T u = y_bar.

:func:`root_vjp` is that formula with the linear solve supplied by the caller
(the shape of jaxopt's ``implicit_diff.root_vjp``): each solver solves its own
KKT system in its own coordinates (the equalities' nullspace), and the
residual's ``theta``-vjp is taken by JAX. Nothing is differentiated through
the iterations.

An LP's optimal value ``v*(theta)`` is not smooth in its solution (a vertex moves in jumps), but it is
in ``theta`` wherever the optimum is unique: ``dv*/dtheta = dL/dtheta`` at the primal-dual optimum
``(x*, lam*)``, with ``L`` the Lagrangian (the envelope theorem; Danskin). :func:`envelope_vjp` is that
pullback; the exact margin LP (:mod:`gecko_jax.solve`) and the load LP
(:mod:`gecko_jax.analyses.loads`) take it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax

__all__ = ["root_vjp", "envelope_vjp"]


def root_vjp(
    residual: Callable[[Any, Any], Any], y: Any, theta: Any, cotangent: Any, solve: Callable[[Any], Any]
) -> Any:
    """Cotangent of ``theta`` through ``y*(theta)`` with ``residual(y*, theta) = 0``.

    Args:
        residual: ``F(y, theta)``, a pytree the shape of ``y``.
        y: the solution (treated as a constant).
        theta: the differentiable inputs (any pytree).
        cotangent: ``y_bar``, a pytree the shape of ``y``.
        solve: ``v -> u`` with ``(dF/dy)^T u = v`` at ``(y, theta)``; a
            point where the system cannot be trusted (an infeasible iterate)
            should return ``u = 0``, giving it no gradient rather than a NaN one.

    Returns:
        ``theta_bar``, a pytree the shape of ``theta``.
    """
    u = solve(cotangent)
    _, vjp = jax.vjp(lambda th: residual(y, th), theta)
    (theta_bar,) = vjp(jax.tree_util.tree_map(lambda v: -v, u))
    return theta_bar


def envelope_vjp(lagrangian: Callable[[Any], Any], theta: Any, cotangent: Any) -> Any:
    """Cotangent of ``theta`` through an optimal value ``v*(theta) = L(x*, lam*; theta)``.

    Args:
        lagrangian: ``theta -> L(x*, lam*; theta)``, the Lagrangian with the primal-dual optimum
            held fixed (closed over; a multiplier the caller recovers from ``theta`` must be wrapped
            in ``jax.lax.stop_gradient``: it is a constant of the pullback).
        theta: the differentiable inputs (any pytree).
        cotangent: ``v_bar``, the shape of ``lagrangian``'s output.

    Returns:
        ``theta_bar = (dL/dtheta)^T v_bar``, a pytree the shape of ``theta``.
    """
    _, vjp = jax.vjp(lagrangian, theta)
    (theta_bar,) = vjp(cotangent)
    return theta_bar
