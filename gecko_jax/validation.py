"""Input checks run before any solve; each error names the field and its accepted range.

Checks run on concrete values only: inside a user's ``jit``/``vmap``/``grad``
the values are tracers and cannot be inspected, so the solver's status flags
are the safeguard there.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .contact import DirectionalAdhesion
from .robot import Robot
from .statics import equilibrium_matrix

__all__ = ["is_concrete", "check_robot", "check_limit", "check_problem", "flatten_problem"]


def is_concrete(*trees) -> bool:
    leaves = jax.tree_util.tree_leaves(trees)
    return not any(isinstance(x, jax.core.Tracer) for x in leaves)


def _finite(name, x):
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite (no NaN or inf); got {x.tolist()}")
    return x


def check_robot(robot: Robot, lateral_internal: bool = True) -> None:
    if not isinstance(robot, Robot):
        raise TypeError(f"robot must be a gecko_jax.Robot, got {type(robot).__name__}")
    if not is_concrete(robot):
        return
    fp = np.asarray(robot.foot_positions, dtype=float)
    if fp.ndim != 2 or fp.shape[1] != 3:
        raise ValueError(f"foot_positions must have shape (n_feet, 3) in m; got shape {fp.shape}")
    if fp.shape[0] < 3:
        raise ValueError(f"foot_positions must hold at least 3 feet; got {fp.shape[0]}")
    _finite("foot_positions", fp)
    mass = np.asarray(robot.mass, dtype=float)
    if mass.shape != ():
        raise ValueError(f"mass must be a scalar in kg; got shape {mass.shape}")
    _finite("mass", mass)
    if not mass > 0:
        raise ValueError(f"mass must be > 0 kg; got {float(mass)}")
    if robot.tail_position is not None:
        tp = np.asarray(robot.tail_position, dtype=float)
        if tp.shape != (3,):
            raise ValueError(f"tail_position must have shape (3,) in m or be None; got shape {tp.shape}")
        _finite("tail_position", tp)
    # Concrete evaluation even when called while an outer jit is tracing.
    with jax.ensure_compile_time_eval():
        W = np.asarray(
            equilibrium_matrix(
                jnp.asarray(fp),
                None if robot.tail_position is None else jnp.asarray(robot.tail_position),
                lateral_internal,
            )
        )
    sv = np.linalg.svd(W, compute_uv=False)
    tol = sv[0] * max(W.shape) * 1e-10
    rank = int(np.sum(sv > tol))
    if rank < W.shape[0]:
        mode = "lateral" if lateral_internal else "fore-aft-only"
        raise ValueError(
            f"foot_positions (with tail_position) give a singular contact layout: the "
            f"equilibrium matrix has rank {rank} < {W.shape[0]} ({mode} internal forces), so "
            f"some load cannot be balanced. Accepted: contacts not all on one line, with "
            f"feet spread in both x and y."
        )


def check_limit(limit) -> None:
    if not hasattr(limit, "rows"):
        raise TypeError(
            f"adhesion must be a contact limit with a rows() method (DirectionalAdhesion, "
            f"PolyhedralLimit); got {type(limit).__name__}"
        )
    if not is_concrete(limit):
        return
    if isinstance(limit, DirectionalAdhesion):
        for name in ("mu", "alpha_deg", "f_max"):
            v = np.asarray(getattr(limit, name), dtype=float)
            if v.shape != ():
                raise ValueError(f"{name} must be a scalar; got shape {v.shape}")
            _finite(name, v)
        if not limit.mu > 0:
            raise ValueError(f"mu must be > 0; got {float(limit.mu)}")
        if not 0 < limit.alpha_deg < 90:
            raise ValueError(f"alpha_deg (alpha*) must lie in the open interval (0, 90) degrees; got {float(limit.alpha_deg)}")
        if not limit.f_max > 0:
            raise ValueError(f"f_max must be > 0 N; got {float(limit.f_max)}")
    with jax.ensure_compile_time_eval():
        A, p = limit.rows()
        A, p = np.asarray(A, dtype=float), np.asarray(p, dtype=float)
    name = type(limit).__name__
    if A.ndim != 2 or A.shape[1] != 3 or p.shape != (A.shape[0],):
        raise ValueError(f"{name} rows A, p must have shapes (k, 3) and (k,) with k >= 1; got {A.shape} and {p.shape}")
    if A.shape[0] == 0:
        raise ValueError(
            f"{name}.A must have at least one row (shape (k >= 1, 3)); got shape {A.shape}: a surface with "
            f"no rows sets no limit, and the margin is then unbounded"
        )
    _finite(f"{name}.A", A)
    _finite(f"{name}.p", p)
    zero = np.nonzero(np.linalg.norm(A, axis=1) < 1e-12)[0]
    if zero.size:
        raise ValueError(
            f"{name}.A must have no zero row (each row needs a norm > 0 to measure a distance in N); "
            f"rows {zero.tolist()} are zero"
        )


def check_problem(incline_deg, foot_angles_deg, n_feet: int) -> None:
    if not is_concrete(incline_deg, foot_angles_deg):
        return
    inc = np.asarray(incline_deg, dtype=float)
    ang = np.asarray(foot_angles_deg, dtype=float)
    _finite("incline_deg", inc)
    _finite("foot_angles_deg", ang)
    if inc.size and (inc.min() < -180.0 or inc.max() > 180.0):
        bad = inc[(inc < -180.0) | (inc > 180.0)].ravel()[0]
        raise ValueError(
            f"incline_deg must lie in [-180, 180] degrees (0 floor, 90 wall, 180 ceiling; negative: "
            f"head-down); got {float(bad)}"
        )
    if ang.ndim < 1 or ang.shape[-1] != n_feet:
        raise ValueError(
            f"foot_angles_deg must have shape (..., n_feet) = (..., {n_feet}) in degrees; got shape {ang.shape}"
        )
    try:
        np.broadcast_shapes(inc.shape, ang.shape[:-1])
    except ValueError:
        raise ValueError(
            f"incline_deg shape {inc.shape} does not broadcast with the batch shape "
            f"{ang.shape[:-1]} of foot_angles_deg"
        ) from None


def flatten_problem(incline_deg, foot_angles_deg):
    """Broadcast ``(...)`` inclines with ``(..., n)`` angles; return ``(inc (B,), ang (B, n), batch shape)`` in numpy."""
    inc = np.asarray(incline_deg, dtype=float)
    ang = np.asarray(foot_angles_deg, dtype=float)
    n = ang.shape[-1]
    batch = np.broadcast_shapes(inc.shape, ang.shape[:-1])
    return np.broadcast_to(inc, batch).reshape(-1), np.broadcast_to(ang, batch + (n,)).reshape(-1, n), batch
