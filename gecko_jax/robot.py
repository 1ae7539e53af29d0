"""Robot geometry: contact positions in the body frame and the robot's mass.

Body frame (see ``shared/model.md``): origin at the centre of mass, X lateral,
Y fore-aft (up-slope, towards the head), Z the surface normal pointing away
from the surface. Contacts lie on the surface at z = -h. Units: m, kg.
"""

from __future__ import annotations

import dataclasses
from typing import Optional

import jax
import numpy as np

__all__ = ["Robot", "stickybot", "stickybot_angles", "STICKYBOT_FOOT_POSITIONS"]

#: Table I foot positions (x, y, z) in m; feet 1, 2 front, 3, 4 rear.
STICKYBOT_FOOT_POSITIONS = np.array(
    [
        [0.08, 0.14, -0.02],
        [-0.08, 0.14, -0.02],
        [-0.08, -0.14, -0.02],
        [0.08, -0.14, -0.02],
    ]
)
STICKYBOT_TAIL_POSITION = np.array([0.0, -0.47, -0.02])
STICKYBOT_MASS = 0.45


def _as_float_array(x):
    # Lists and Python scalars become numpy arrays; arrays and tracers pass
    # through untouched so that pytree unflattening (vmap, grad) is not
    # disturbed.
    if isinstance(x, (list, tuple, int, float)):
        return np.asarray(x, dtype=float)
    return x


@dataclasses.dataclass(frozen=True)
class Robot:
    """A clinging robot: point contacts (feet and an optional tail) and a mass.

    Attributes:
        foot_positions: ``(feet, 3)`` array, contact points of the feet in
            the body frame, m. At least 3 feet.
        mass: scalar, kg, > 0.
        tail_position: ``(3,)`` array or ``None``. The tail is a
            frictionless contact that carries a normal force only (F_N >= 0).
    """

    foot_positions: jax.Array
    mass: jax.Array
    tail_position: Optional[jax.Array] = None

    def __post_init__(self):
        object.__setattr__(self, "foot_positions", _as_float_array(self.foot_positions))
        object.__setattr__(self, "mass", _as_float_array(self.mass))
        object.__setattr__(self, "tail_position", _as_float_array(self.tail_position))

    @property
    def n_feet(self) -> int:
        return int(np.shape(self.foot_positions)[-2])

    @property
    def has_tail(self) -> bool:
        return self.tail_position is not None

    def replace(self, **changes) -> "Robot":
        return dataclasses.replace(self, **changes)


jax.tree_util.register_dataclass(
    Robot, data_fields=["foot_positions", "mass", "tail_position"], meta_fields=[]
)


def stickybot(**overrides) -> Robot:
    """StickyBot's Table I geometry: 0.45 kg, four feet and a tail.

    Any field of :class:`Robot` can be overridden, e.g. ``stickybot(tail_position=None)``
    for the robot without its tail.
    """
    fields = dict(
        foot_positions=STICKYBOT_FOOT_POSITIONS.copy(),
        mass=STICKYBOT_MASS,
        tail_position=STICKYBOT_TAIL_POSITION.copy(),
    )
    unknown = set(overrides) - set(fields)
    if unknown:
        raise TypeError(f"stickybot() got unknown fields {sorted(unknown)}; accepted: {sorted(fields)}")
    fields.update(overrides)
    return Robot(**fields)


def stickybot_angles(front_deg, rear_deg):
    """Foot-angle vector (phi_1..phi_4) in degrees for StickyBot's symmetric pairs.

    A front angle f gives phi_2 = f, phi_1 = -f; a rear angle r gives
    phi_3 = r, phi_4 = -r (model.md). Broadcasts: output shape ``(..., 4)``.
    Works on numpy and JAX arrays.
    """
    import jax.numpy as jnp

    f = jnp.asarray(front_deg)
    r = jnp.asarray(rear_deg)
    f, r = jnp.broadcast_arrays(f, r)
    return jnp.stack([-f, f, r, -r], axis=-1)
