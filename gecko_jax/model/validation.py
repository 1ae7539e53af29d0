"""Input checks run before any solve; each error names the field and its accepted range.

Checks run on concrete values only: inside a user's ``jit``/``vmap``/``grad``
the values are tracers and cannot be inspected, so the solver's status flags
are the safeguard there.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.core import Tracer

from .contact import DirectionalAdhesion, limit_rows
from .robot import Robot
from .scene import GRAVITY, WRENCH_ROWS, Scene, batch_shape, broadcast_flat, map_leaves
from .statics import equilibrium_batched, equilibrium_matrix, scene_equilibrium

__all__ = [
    "is_concrete",
    "robot_key",
    "robot_equilibrium",
    "check_robot",
    "check_limit",
    "check_problem",
    "flatten_problem",
    "check_scene",
]


def is_concrete(*trees) -> bool:
    leaves = jax.tree_util.tree_leaves(trees)
    return not any(isinstance(x, Tracer) for x in leaves)


def as_finite(name, x):
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        shown = x.tolist() if x.size <= 24 else "an array with NaN or inf"
        raise ValueError(f"{name} must be finite (no NaN or inf); got {shown}")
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
    as_finite("foot_positions", fp)
    mass = np.asarray(robot.mass, dtype=float)
    if mass.shape != ():
        raise ValueError(f"mass must be a scalar in kg; got shape {mass.shape}")
    as_finite("mass", mass)
    if not mass > 0:
        raise ValueError(f"mass must be > 0 kg; got {float(mass)}")
    if robot.tail_position is not None:
        tp = np.asarray(robot.tail_position, dtype=float)
        if tp.shape != (3,):
            raise ValueError(f"tail_position must have shape (3,) in m or be None; got shape {tp.shape}")
        as_finite("tail_position", tp)
    rank, rows = _layout_rank(robot_key(robot, lateral_internal))
    if rank < rows:
        mode = "lateral" if lateral_internal else "fore-aft-only"
        raise ValueError(
            f"foot_positions (with tail_position) give a singular contact layout: the "
            f"equilibrium matrix has rank {rank} < {rows} ({mode} internal forces), so "
            f"some load cannot be balanced. Accepted: contacts not all on one line, with "
            f"feet spread in both x and y."
        )


def robot_key(robot: Robot, lateral_internal: bool) -> tuple:
    """A concrete robot's geometry by value (a hashable key): foot positions, tail, actuation."""
    fp = np.ascontiguousarray(robot.foot_positions, dtype=float)
    tail = None if robot.tail_position is None else np.ascontiguousarray(robot.tail_position, dtype=float).tobytes()
    return fp.tobytes(), fp.shape, tail, bool(lateral_internal)


@functools.lru_cache(maxsize=64)
def robot_equilibrium(key: tuple) -> np.ndarray:
    """The equilibrium matrix of :func:`robot_key`'s robot (numpy, read-only), remembered by value:
    a researcher's repeated calls on one robot build it once, for the layout check and the basis."""
    fp, shape, tail, lateral_internal = key
    tp = None if tail is None else np.frombuffer(tail, float)
    W = equilibrium_matrix(np.frombuffer(fp, float).reshape(shape), tp, lateral_internal, xp=np)
    W.setflags(write=False)
    return W


@functools.lru_cache(maxsize=64)
def _layout_rank(key: tuple) -> tuple[int, int]:
    """``(rank, rows)`` of a robot's equilibrium matrix, remembered by value (its SVD was a
    tenth of a warm point)."""
    W = robot_equilibrium(key)
    sv = np.linalg.svd(W, compute_uv=False)
    tol = sv[0] * max(W.shape) * 1e-10
    return int(np.sum(sv > tol)), W.shape[0]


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
            as_finite(name, v)
        if not limit.mu > 0:
            raise ValueError(f"mu must be > 0; got {float(limit.mu)}")
        if not 0 < limit.alpha_deg < 90:
            raise ValueError(
                f"alpha_deg (alpha*) must lie in the open interval (0, 90) degrees; got {float(limit.alpha_deg)}"
            )
        if not limit.f_max > 0:
            raise ValueError(f"f_max must be > 0 N; got {float(limit.f_max)}")
        if limit.fn_max is not None:
            fn = as_finite("fn_max", limit.fn_max)
            if fn.shape != () or not fn > 0:
                raise ValueError(f"fn_max must be a scalar > 0 N or None; got {fn.tolist()}")
    A, p = (np.asarray(x, dtype=float) for x in limit_rows(limit))
    name = type(limit).__name__
    if A.ndim != 2 or A.shape[1] != 3 or p.shape != (A.shape[0],):
        raise ValueError(f"{name} rows A, p must have shapes (k, 3) and (k,) with k >= 1; got {A.shape} and {p.shape}")
    if A.shape[0] == 0:
        raise ValueError(
            f"{name}.A must have at least one row (shape (k >= 1, 3)); got shape {A.shape}: a surface with "
            f"no rows sets no limit, and the margin is then unbounded"
        )
    as_finite(f"{name}.A", A)
    as_finite(f"{name}.p", p)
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
    as_finite("incline_deg", inc)
    as_finite("foot_angles_deg", ang)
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
            f"incline_deg shape {inc.shape} does not broadcast with the batch shape {ang.shape[:-1]} of foot_angles_deg"
        ) from None


def flatten_problem(incline_deg, foot_angles_deg):
    """Broadcast ``(...)`` inclines with ``(..., n)`` angles; return ``(inc (B,), ang (B, n), batch shape)``
    in numpy."""
    inc = np.asarray(incline_deg, dtype=float)
    ang = np.asarray(foot_angles_deg, dtype=float)
    n = ang.shape[-1]
    batch = np.broadcast_shapes(inc.shape, ang.shape[:-1])
    return np.broadcast_to(inc, batch).reshape(-1), np.broadcast_to(ang, batch + (n,)).reshape(-1, n), batch


# ----------------------------------------------------------------------------
# Scenes (gecko_jax.model.scene).


def check_scene(scene: Scene) -> None:
    """Raise ``ValueError`` naming the field for a scene the solver cannot take.

    Checks: shapes, finiteness, rotations (orthonormal, det +1, to 1e-6), a
    unit gravity direction (to 1e-6), mass > 0, rows (k >= 1, no zero row,
    one flag per row), bases (3 x q, rank q), at least one margin row, and
    that the contacts can balance every load (the equilibrium matrix has
    full row rank over ``wrench_rows``, and dropped rows are identically zero).
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a gecko_jax.model.scene.Scene; got {type(scene).__name__}")
    if not scene.contacts:
        raise ValueError("scene.contacts is empty; a scene needs contacts")
    batch = batch_shape(scene)
    if not is_concrete(scene):
        return
    if not set(scene.wrench_rows) <= set(WRENCH_ROWS) or len(set(scene.wrench_rows)) != len(scene.wrench_rows):
        raise ValueError(f"scene.wrench_rows must be distinct indices in 0..5; got {scene.wrench_rows}")
    g = as_finite("scene.gravity", scene.gravity)
    if g.shape[-1:] != (3,):
        raise ValueError(f"scene.gravity must have shape (..., 3) (a unit direction, body frame); got {g.shape}")
    gn = np.linalg.norm(g, axis=-1)
    if np.any(np.abs(gn - 1.0) > 1e-6):
        raise ValueError(
            f"scene.gravity must be a unit vector (|g| = 1 to 1e-6; the load is mass * gravity_magnitude * g); "
            f"got |g| = {float(gn.ravel()[np.argmax(np.abs(gn - 1.0).ravel())])}"
        )
    mass = as_finite("scene.mass", scene.mass)
    if np.any(mass <= 0):
        raise ValueError(f"scene.mass must be > 0 kg; got {float(mass.min())}")
    gm = as_finite("scene.gravity_magnitude", scene.gravity_magnitude)
    if np.any(gm <= 0):
        raise ValueError(
            f"scene.gravity_magnitude must be > 0 m/s^2 (default {GRAVITY}, Earth's); got {float(gm.min())}"
        )
    w = as_finite("scene.inertial", scene.inertial)
    if w.shape[-1:] != (6,):
        raise ValueError(
            f"scene.inertial must have shape (..., 6) (N, N m: m a, I alpha + omega x I omega); got {w.shape}"
        )
    dropped = [r for r in WRENCH_ROWS if r not in scene.wrench_rows]
    if dropped and np.any(w[..., dropped] != 0):
        raise ValueError(
            f"scene.inertial must be 0 on the dropped wrench rows {dropped} (no contact can supply them); "
            f"got {w[..., dropped].reshape(-1, len(dropped))[0].tolist()}"
        )
    n_margin = 0
    for j, c in enumerate(scene.contacts):
        who = f"contacts[{j}] ({c.name or 'unnamed'})"
        pos = as_finite(f"{who}.position", c.position)
        if pos.shape[-1:] != (3,):
            raise ValueError(f"{who}.position must have shape (..., 3) in m; got {pos.shape}")
        R = as_finite(f"{who}.rotation", c.rotation)
        if R.shape[-2:] != (3, 3):
            raise ValueError(f"{who}.rotation must have shape (..., 3, 3); got {R.shape}")
        err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
        if err > 1e-6 or np.any(np.linalg.det(R) < 0):
            raise ValueError(
                f"{who}.rotation must be a rotation (R^T R = I to 1e-6, det +1; columns L, T, N); got "
                f"max |R^T R - I| = {err:.3g}, det = {float(np.linalg.det(R).ravel()[0]):.3g}"
            )
        A = as_finite(f"{who}.A", c.A)
        p = as_finite(f"{who}.p", c.p)
        width = 6 if c.basis_frame == "wrench" else 3
        if A.ndim < 2 or A.shape[-1] != width or A.shape[-2] == 0:
            if A.ndim >= 2 and A.shape[-2] == 0:
                raise ValueError(f"{who} has no rows: A must have shape (..., k >= 1, {width}); got {A.shape}")
            over = "the contact wrench (a wrench contact)" if width == 6 else "the contact force"
            raise ValueError(f"{who}.A must have shape (..., k >= 1, {width}) (rows over {over}); got {A.shape}")
        if p.shape[-1:] != A.shape[-2:-1]:
            raise ValueError(f"{who}.p must have shape (..., k) = (..., {A.shape[-2]}); got {p.shape}")
        zero = np.nonzero(np.any(np.linalg.norm(A, axis=-1).reshape(-1, A.shape[-2]) < 1e-12, axis=0))[0]
        if zero.size:
            raise ValueError(
                f"{who}.A must have no zero row (each row's norm sets its distance in N); rows {zero.tolist()} are zero"
            )
        if len(c.margin_rows) != A.shape[-2]:
            raise ValueError(f"{who}.margin_rows must have one flag per row ({A.shape[-2]}); got {len(c.margin_rows)}")
        n_margin += sum(c.margin_rows)
        b = as_finite(f"{who}.basis", c.basis)
        if b.ndim < 2 or b.shape[-2] != width or not 1 <= b.shape[-1] <= width:
            raise ValueError(
                f"{who}.basis (force_basis) must have shape (..., {width}, q) with 1 <= q <= {width}; got {b.shape}"
            )
        sv = np.linalg.svd(b.reshape((-1,) + b.shape[-2:]), compute_uv=False)
        if np.any(sv[:, -1] < 1e-9 * np.maximum(sv[:, 0], 1e-300)):
            raise ValueError(f"{who}.basis (force_basis) must have rank q = {b.shape[-1]} (independent columns)")
    if n_margin == 0:
        raise ValueError("the scene has no margin row (every contact's margin_rows is False): the margin is undefined")
    _check_rank(scene, batch)


def _check_rank(scene: Scene, batch) -> None:
    with jax.ensure_compile_time_eval():
        dtype = jnp.float64 if jax.config.read("jax_enable_x64") else None
        if batch == ():
            # One scene: numpy on the host (no compilation; a jit would cost a compilation on a structure's
            # first call, eager jnp a compilation per operation).
            one = jax.tree_util.tree_map(lambda x: np.asarray(x, float), scene.replace(wrench_rows=WRENCH_ROWS))
            W0, b0 = scene_equilibrium(one, xp=np)
            W, b = W0[None], b0[None]
        elif not equilibrium_batched(scene) and is_concrete(scene):
            # The batch shares one equilibrium matrix: one scene's on the host, and the loads
            # (gravity and mass alone) in numpy; an eager vmap would dispatch each operation.
            one = jax.tree_util.tree_map(lambda x: np.asarray(x, float), scene.replace(wrench_rows=WRENCH_ROWS))
            one = map_leaves(one, lambda x, core: x[(0,) * (np.ndim(x) - core)])
            W = scene_equilibrium(one, xp=np)[0][None]
            weight = np.asarray(scene.mass, float) * np.asarray(scene.gravity_magnitude, float)
            g = weight[..., None] * np.asarray(scene.gravity, float)
            b = np.concatenate([-g, np.zeros_like(g)], -1).reshape(-1, 6)
        else:
            flat_full = broadcast_flat(scene, batch, dtype).replace(wrench_rows=WRENCH_ROWS)
            W, b = (np.asarray(x) for x in jax.vmap(scene_equilibrium)(flat_full))
    kept = list(scene.wrench_rows)
    dropped = [r for r in WRENCH_ROWS if r not in kept]
    names = ("force x", "force y", "force z", "moment x", "moment y", "moment z")
    scale = max(1.0, float(np.abs(W).max()))
    for r in dropped:
        if np.abs(W[:, r]).max() > 1e-9 * scale or np.abs(b[:, r]).max() > 1e-9 * (1.0 + np.abs(b).max()):
            raise ValueError(
                f"scene.wrench_rows drops the {names[r]} row, but a contact or gravity loads it; "
                f"keep it (only a row that reads 0 = 0 may be dropped)"
            )
    Wk = W[:, kept]
    sv = np.linalg.svd(Wk, compute_uv=False)
    tol = sv[:, :1] * max(Wk.shape[1:]) * 1e-10
    rank = np.sum(sv > tol, axis=1)
    if np.any(rank < len(kept)):
        i = int(np.argmin(rank))
        raise ValueError(
            f"the scene's contacts cannot balance every load: the equilibrium matrix has rank {int(rank[i])} < "
            f"{len(kept)} (scene {i} of the batch); add contacts, spread them, or give them more force "
            f"components (force_basis)"
        )
