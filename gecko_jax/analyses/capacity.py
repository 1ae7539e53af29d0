"""Load capacities: the largest tool force, payload or acceleration a stance holds with every
margin row at a floor (docs/regions.md), on the load LP (:mod:`.loads`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
from jax.typing import DTypeLike

from ..model import scene as sc
from ..model.scene import Scene
from ..model.validation import as_finite, check_scene, is_concrete
from ..numerics.pytree import pytree_dataclass
from ..solve import Certified
from .loads import ACTIVE, load_dtype, solve_loads_unchecked
from .regions import check_direction, check_floor

__all__ = ["CapacitySolution", "CAPACITY_KINDS", "capacity", "capacity_load", "load_capacity", "default_cap"]

#: The capacities :func:`capacity` computes, with the unit of each value.
CAPACITY_KINDS = {"force": "N", "payload": "kg", "acceleration": "m/s^2"}


# ----------------------------------------------------------------------------
# Capacities.


@pytree_dataclass
class CapacitySolution(Certified):
    """The largest load at which every margin row still holds ``>= floor``; batch shape ``(...)`` in front.

    Attributes:
        value: N (force), kg (payload) or m/s^2 (acceleration); ``inf`` where
            unbounded up to the cap, ``nan`` where not converged (or no load
            at all holds the floor). Differentiable (envelope theorem).
        lower, upper: certified bracket on the value.
        forces, forces_body: ``(..., n_contacts, 3)`` at the optimum, N.
        limiting_contact, limiting_row: ``(...)`` the contact (index) and its
            row (index within the contact) with the largest multiplier: what
            limits first.
        unbounded: ``(...)`` the cap binds instead of a contact row.
        converged: ``(...)``.
    """

    value: jax.Array
    lower: jax.Array
    upper: jax.Array
    forces: jax.Array
    forces_body: jax.Array
    limiting_contact: jax.Array
    limiting_row: jax.Array
    unbounded: jax.Array
    converged: jax.Array


def capacity_load(scene: Scene, kind: str, direction=None, point=None):
    """``beta (..., 1, r)`` of a capacity (see the module docstring); ``direction`` normalized here."""
    g = jnp.asarray(scene.gravity)
    rows = np.asarray(scene.wrench_rows)
    if kind == "payload":
        r = jnp.asarray(point, g.dtype)
        shape = jnp.broadcast_shapes(r.shape, g.shape)
        gm = jnp.asarray(scene.gravity_magnitude, g.dtype)[..., None]
        f, r = jnp.broadcast_to(-gm * g, shape), jnp.broadcast_to(r, shape)
        b = jnp.concatenate([f, jnp.cross(r, f)], -1)
    else:
        d = jnp.asarray(direction)
        d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        if kind == "force":
            r = jnp.asarray(point, d.dtype)
            r = jnp.broadcast_to(r, jnp.broadcast_shapes(r.shape, d.shape))
            d = jnp.broadcast_to(d, r.shape)
            b = jnp.concatenate([d, jnp.cross(r, d)], -1)
        else:
            m = jnp.asarray(scene.mass)[..., None]
            b = jnp.concatenate([m * d, jnp.zeros_like(m * d)], -1)
    return b[..., rows][..., None, :]


def _load_capacity(scene, beta, floor, cap, dtype):
    """The largest ``t`` (up to ``cap``) of a load ``t beta`` that keeps every margin row ``>= floor``
    (no input checks; jittable): ``beta (..., 1, r)`` over the scene's wrench rows and ``floor
    (...)`` already broadcast to the batch (:func:`capacity`, :func:`~.motion.accel_capacity`)."""
    one = jnp.ones(floor.shape + (1,), dtype)
    sol = solve_loads_unchecked(scene, beta, one, -one[..., None], cap * one, 0.0 * one, floor, dtype)
    m = scene.n_rows
    lam = sol.multipliers
    unbounded = sol.converged & (lam[..., m] > ACTIVE)
    flat_row = jnp.argmax(lam[..., :m], axis=-1)
    offsets = np.cumsum([0] + [c.n_rows for c in scene.contacts])
    contact = jnp.searchsorted(jnp.asarray(offsets[1:]), flat_row, side="right")
    row = flat_row - jnp.asarray(offsets)[contact]
    value = jnp.where(unbounded, jnp.inf, sol.value)
    return CapacitySolution(
        value=value,
        lower=sol.lower,
        upper=jnp.where(unbounded, jnp.inf, sol.upper),
        forces=sol.forces,
        forces_body=sol.forces_body,
        limiting_contact=jnp.where(unbounded, -1, contact),
        limiting_row=jnp.where(unbounded, -1, row),
        unbounded=unbounded,
        converged=sol.converged,
    )


# One compilation per scene structure serves every kind (the kind only changes beta), and the
# accelerations of a moving body (:mod:`.motion`) too.
load_capacity = jax.jit(_load_capacity, static_argnames=("dtype",))


def default_cap(scene: Scene, kind: str) -> float:
    """1e3 times the (largest) weight in N, mass in kg, or gravity in m/s^2: beyond it a capacity is unbounded."""
    gm = float(np.max(np.asarray(scene.gravity_magnitude)))
    if kind == "acceleration":
        return 1e3 * gm
    mass = float(np.max(np.asarray(scene.mass)))
    return 1e3 * (mass * gm if kind == "force" else mass)


def capacity(
    scene: Scene,
    kind: str,
    *,
    direction: npt.ArrayLike | None = None,
    point: npt.ArrayLike | None = None,
    floor: float = 0.0,
    cap: float | None = None,
    dtype: DTypeLike | None = None,
) -> CapacitySolution:
    """The largest tool force, payload or acceleration that keeps every margin row ``>= floor``.

    Args:
        scene: :class:`gecko_jax.Scene`, batched or not (every array broadcasts).
        kind: ``"force"`` (N: the force the robot applies at ``point`` along
            ``direction``, e.g. ``-N`` to push a drill into the wall; a tether
            pulling the robot along ``v`` is ``direction = -v``), ``"payload"``
            (kg hung at ``point``) or ``"acceleration"`` (m/s^2 of the COM along
            ``direction``, no rotation).
        direction: ``(..., 3)`` body frame, nonzero (normalized); force and acceleration.
        point: ``(..., 3)`` body frame, m, relative to the COM; force and payload.
        floor: N, >= 0.
        cap: the largest value looked for (the kind's unit): a capacity that
            reaches it is reported unbounded (``inf``). Default 1e3 times the
            weight (N), the mass (kg) or the scene's gravity (m/s^2).

    A negative value is a load the robot needs the other way (e.g. a lift) to
    hold the floor. ``jax.grad`` of ``value`` flows to the scene, ``direction``,
    ``point`` and ``floor``.
    """
    if kind not in CAPACITY_KINDS:
        raise ValueError(f"kind must be one of {sorted(CAPACITY_KINDS)}; got {kind!r}")
    check_scene(scene)
    dtype = load_dtype(dtype, scene)
    need_dir, need_point = kind in ("force", "acceleration"), kind in ("force", "payload")
    for name, v, need in (("direction", direction, need_dir), ("point", point, need_point)):
        if need and v is None:
            raise ValueError(f"capacity kind {kind!r} needs {name} (3 body-frame components)")
        if not need and v is not None:
            raise ValueError(f"capacity kind {kind!r} takes no {name}")
    if is_concrete(direction, point, floor):
        if need_dir:
            check_direction("direction", direction, 3)
        if need_point:
            pt = as_finite("point", point)
            if pt.shape[-1:] != (3,):
                raise ValueError(f"point must have shape (..., 3) (body frame, m); got shape {pt.shape}")
        check_floor(floor)
    if cap is None:
        if kind != "acceleration" and not is_concrete(scene.mass):
            raise ValueError("capacity needs an explicit cap when the scene's mass is traced")
        cap = default_cap(scene, kind)
    if not (np.isfinite(cap) and cap > 0):
        raise ValueError(f"cap must be finite and > 0 (the kind's unit); got {cap}")
    direction = None if direction is None else jnp.asarray(direction, dtype)
    point = None if point is None else jnp.asarray(point, dtype)
    beta = capacity_load(jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype), scene), kind, direction, point)
    batch = jnp.broadcast_shapes(sc.batch_shape(scene), beta.shape[:-2], jnp.shape(floor))
    beta = jnp.broadcast_to(beta, batch + beta.shape[-2:])
    floors = jnp.broadcast_to(jnp.asarray(floor, dtype), batch)
    return load_capacity(scene, beta, floors, float(cap), dtype=dtype)
