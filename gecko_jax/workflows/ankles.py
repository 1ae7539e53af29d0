"""Passive ankles: feet that turn like casters until their tangential axis T lies along their contact force.

The paper suggests passive ankles as a first step towards feet that
reorient themselves. In the model (docs/model.md), a foot at angle ``phi`` has
``T = (-sin phi, cos phi, 0)`` in the body frame, and ``F_T > 0`` is the
adhesion-producing direction. A caster foot turns until ``T`` points along
the in-plane force of the surface on it: ``phi = atan2(-F_x, F_y)``.

The forces depend on the angles (the max-margin internal forces are
re-chosen after every turn), so the ankle angles are a fixed point of
solve-and-align, found here by (relaxed) iteration, many inclines and starts
at once. Angles in degrees, forces in N.

NOTE: the model has no ankle dynamics or friction: the fixed point is the
pose a frictionless caster would settle in under the max-margin forces.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np
from jax.typing import ArrayLike

from .._typing import LimitSurface
from ..model.robot import AngleMap, Robot
from .sweeps import RunOptions, evaluate

__all__ = ["AnkleResult", "aligned_angles", "passive_fixed_point", "wrap_deg"]


def wrap_deg(x):
    """Angles (deg) wrapped to [-180, 180)."""
    return (np.asarray(x, float) + 180.0) % 360.0 - 180.0


def aligned_angles(forces_body, feet: Sequence[int]):
    """Caster angles (deg) of ``feet``: ``T`` along each foot's in-plane force.

    ``forces_body``: ``(..., n_feet, 3)`` N, body frame. Returns ``(..., len(feet))``.
    """
    F = np.asarray(forces_body)[..., list(feet), :]
    return np.rad2deg(np.arctan2(-F[..., 0], F[..., 1]))


@dataclasses.dataclass(frozen=True)
class AnkleResult:
    """Fixed points of solve-and-align per (incline, start); shapes ``(k, s)`` unless noted.

    angles_deg: ``(k, s, a)`` the ankle angles at the end, deg in [-180, 180).
    margin: the smoothed margin at those angles, N (``nan`` where flagged).
    fixed_point: the alignment residual is below ``tol_deg`` and the solve converged.
    residual_deg: ``max |wrap(aligned(F(phi)) - phi)|`` at the end, deg.
    stable: the caster iteration ``phi <- aligned(F(phi))`` is locally
        contracting there (spectral radius of its Jacobian < 1): a fixed
        point a real caster would settle into, not only pass through.
    spectral_radius: that radius.
    iterations: Newton iterations taken.
    in_plane_force: ``(k, s, a)`` the ankle feet's in-plane force magnitude, N (a
        caster with no in-plane force has no preferred angle).
    """

    angles_deg: np.ndarray
    margin: np.ndarray
    fixed_point: np.ndarray
    residual_deg: np.ndarray
    stable: np.ndarray
    spectral_radius: np.ndarray
    iterations: np.ndarray
    in_plane_force: np.ndarray


def passive_fixed_point(
    robot: Robot,
    adhesion: LimitSurface,
    incline_deg: ArrayLike,
    starts_deg: ArrayLike,
    *,
    feet: Sequence[int],
    angle_map: AngleMap | None = None,
    lateral_internal: bool = True,
    max_iter: int = 50,
    tol_deg: float = 1e-6,
    max_step_deg: float = 20.0,
    fd_step_deg: float = 1e-3,
    settings=None,
    schedule=None,
    dtype=None,
    devices=None,
    progress: bool = True,
) -> AnkleResult:
    """Solve ``g(phi) = wrap(aligned(F(phi)) - phi) = 0`` for the ankle angles by damped Newton.

    The Jacobian of ``g`` comes from central differences (``fd_step_deg``;
    the smoothed max-margin forces are smooth in the angles); each step is
    capped at ``max_step_deg``. Newton is used rather than the caster
    iteration itself because the latter moves by tiny steps along nearly
    neutral directions (hundredths of a degree per iteration on a wall), and it
    also finds the unstable fixed points, which ``stable`` then tells apart.

    Args:
        incline_deg: ``(k,)`` inclines, deg.
        starts_deg: ``(k, s, a)`` or ``(s, a)`` initial angles of the ``a`` ankle feet, deg.
        feet: the ankle feet (0-based); the other feet follow ``angle_map``'s DOF defaults.

    ``settings``, ``schedule``, ``dtype``, ``devices`` and ``progress`` are
    :class:`gecko_jax.workflows.sweeps.RunOptions`' (each Newton step's batch is one call).
    """
    feet = [int(f) for f in feet]
    angle_map = AngleMap.free(robot.n_feet) if angle_map is None else angle_map
    inc = np.asarray(incline_deg, float).reshape(-1)
    if len(feet) == 0 or len(set(feet)) != len(feet) or not all(0 <= f < robot.n_feet for f in feet):
        raise ValueError(f"feet must be distinct foot indices in [0, {robot.n_feet}); got {feet}")
    if max_iter < 1 or not tol_deg > 0 or not max_step_deg > 0 or not fd_step_deg > 0:
        raise ValueError(
            f"max_iter must be >= 1 and tol_deg, max_step_deg, fd_step_deg > 0; got "
            f"{max_iter}, {tol_deg}, {max_step_deg}, {fd_step_deg}"
        )
    starts = np.asarray(starts_deg, float)
    if starts.ndim == 2:
        starts = np.broadcast_to(starts, (inc.size,) + starts.shape)
    a = len(feet)
    if starts.ndim != 3 or starts.shape[0] != inc.size or starts.shape[-1] != a:
        raise ValueError(f"starts_deg must have shape (k, s, {a}) or (s, {a}); got {starts.shape}")
    if not np.all(np.isfinite(starts)):
        raise ValueError("starts_deg must be finite degrees")
    k, s, _ = starts.shape
    base = angle_map.angles()
    # Each Newton iteration solves the point and its 2a central-difference neighbours in one batch.
    probes = np.concatenate([np.zeros((1, a)), np.eye(a) * fd_step_deg, -np.eye(a) * fd_step_deg])
    incs = np.broadcast_to(inc[None, :, None], (len(probes), k, s))
    options = RunOptions(
        settings=settings,
        schedule=schedule,
        dtype="float64" if dtype is None else dtype,
        devices=devices,
        progress=False,
        chunk_size=incs.size,
    )

    def residual(phi):
        pts = wrap_deg(phi[None] + probes[:, None, None, :])
        ang = np.broadcast_to(base, pts.shape[:-1] + base.shape).copy()
        ang[..., feet] = pts
        res = evaluate(
            robot, adhesion, incs, ang, lateral_internal=lateral_internal, fields=("forces_body",), options=options
        )
        F = res["forces_body"].values
        g = wrap_deg(aligned_angles(F, feet) - pts)
        J = np.stack([(g[1 + j] - g[1 + a + j]) / (2 * fd_step_deg) for j in range(a)], -1)  # (k, s, a, a)
        ok = res["converged"].values.all(0)
        return g[0], J, res["margin"].values[0], ok, np.linalg.norm(F[0][..., feet, :2], axis=-1)

    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        tqdm = None
    bar = tqdm(total=max_iter, desc="passive ankles", unit="it", disable=not progress) if tqdm else None
    phi = wrap_deg(starts)
    done = np.zeros((k, s), bool)
    iters = np.zeros((k, s), int)
    for it in range(max_iter + 1):
        g, J, m, ok, force = residual(phi)
        resid = np.max(np.abs(g), -1)
        done = (resid <= tol_deg) | ~ok
        if it == max_iter or done.all():
            break
        live = ~done
        iters[live] += 1
        with np.errstate(all="ignore"):
            step = -np.linalg.solve(np.where(live[..., None, None], J, np.eye(a)), g[..., None])[..., 0]
        step = np.where(np.isfinite(step), step, -g)  # a singular Jacobian: fall back to the caster step
        big = np.max(np.abs(step), -1, keepdims=True)
        step = step * np.minimum(1.0, max_step_deg / np.maximum(big, 1e-300))
        phi = np.where(live[..., None], wrap_deg(phi + step), phi)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(settled=int(done.sum()), of=done.size, refresh=False)
    if bar is not None:
        bar.close()
    rho = np.max(np.abs(np.linalg.eigvals(J + np.eye(a))), -1)
    fixed = (resid <= tol_deg) & ok & np.isfinite(m)
    return AnkleResult(phi, np.where(ok, m, np.nan), fixed, resid, fixed & (rho < 1), rho, iters, force)
