"""Contact limit surfaces in the foot frame.

Foot frame (model.md): L = (cos phi, sin phi, 0), T = (-sin phi, cos phi, 0),
N = Z of the body frame. A force f = (F_L, F_T, F_N) (N) of the surface on
the robot is admissible when every row of ``A f >= p`` holds. F_N > 0 is
compression, F_T > 0 the preferred (adhesion-producing) direction.

Any object with a ``rows()`` method returning ``(A, p)`` -- ``A`` of shape
``(k, 3)`` and ``p`` of shape ``(k,)``, in the foot frame -- is a contact limit
and can be passed to :func:`gecko_jax.margin` and :func:`gecko_jax.lp_margin`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["DirectionalAdhesion", "PolyhedralLimit"]


def _as_float_array(x):
    if isinstance(x, (list, tuple, int, float)):
        return np.asarray(x, dtype=float)
    return x


@dataclasses.dataclass(frozen=True)
class DirectionalAdhesion:
    """The linearized directional-adhesion limit surface of Eq. 1.

    Rows, in the foot frame::

        F_T + mu F_N                      >= 0
        F_N + F_T tan(alpha*) - F_L / mu  >= 0
        F_N + F_T tan(alpha*) + F_L / mu  >= 0
        F_max - F_T                       >= 0

    Attributes:
        mu: friction coefficient in the lateral and negative tangential
            directions, > 0 (dimensionless).
        alpha_deg: adhesion angle alpha*, degrees, in (0, 90).
        f_max: maximum tangential force, N, > 0.
    """

    mu: jax.Array
    alpha_deg: jax.Array
    f_max: jax.Array

    def __post_init__(self):
        for name in ("mu", "alpha_deg", "f_max"):
            object.__setattr__(self, name, _as_float_array(getattr(self, name)))

    def rows(self):
        """Return ``(A, p)``: ``A`` is ``(4, 3)`` over (F_L, F_T, F_N), ``p`` is ``(4,)``."""
        mu = jnp.asarray(self.mu)
        ta = jnp.tan(jnp.deg2rad(jnp.asarray(self.alpha_deg)))
        fmax = jnp.asarray(self.f_max)
        zero = jnp.zeros_like(mu * ta * fmax)
        one = zero + 1.0
        A = jnp.stack(
            [
                jnp.stack([zero, one, mu + zero]),
                jnp.stack([-1.0 / mu + zero, ta + zero, one]),
                jnp.stack([1.0 / mu + zero, ta + zero, one]),
                jnp.stack([zero, -one, zero]),
            ]
        )
        p = jnp.stack([zero, zero, zero, -fmax + zero])
        return A, p

    def replace(self, **changes) -> "DirectionalAdhesion":
        return dataclasses.replace(self, **changes)


jax.tree_util.register_dataclass(
    DirectionalAdhesion, data_fields=["mu", "alpha_deg", "f_max"], meta_fields=[]
)


@dataclasses.dataclass(frozen=True)
class PolyhedralLimit:
    """A general convex polyhedral limit surface ``A f >= p`` in the foot frame.

    Attributes:
        A: ``(rows, 3)`` array over (F_L, F_T, F_N); no zero rows.
        p: ``(rows,)`` array, N.

    The margin is well defined only if the admissible set, combined with the
    equilibrium, bounds the margin; Eq. 1 does. A surface that contains the
    origin strictly (``p < 0``) or on its boundary is the physical case.
    """

    A: jax.Array
    p: jax.Array

    def __post_init__(self):
        object.__setattr__(self, "A", _as_float_array(self.A))
        object.__setattr__(self, "p", _as_float_array(self.p))

    def rows(self):
        return jnp.asarray(self.A), jnp.asarray(self.p)

    @classmethod
    def from_adhesion(cls, adhesion: DirectionalAdhesion) -> "PolyhedralLimit":
        A, p = adhesion.rows()
        return cls(np.asarray(A), np.asarray(p))


jax.tree_util.register_dataclass(PolyhedralLimit, data_fields=["A", "p"], meta_fields=[])
