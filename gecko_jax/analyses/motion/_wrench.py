"""The gravito-inertial wrench: inertia, the body's ``(m a, I alpha + omega x I omega)``, the moving margin."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ...model.scene import Scene
from ...model.validation import as_finite, is_concrete


def box_inertia(mass: float, size) -> np.ndarray:
    """``(3, 3)`` kg m^2: a uniform box of ``mass`` (kg) and edge lengths ``size (3,)`` (m) about its centre."""
    a, b, c = (float(x) for x in size)
    return float(mass) / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])


#: StickyBot's inertia about its COM (body frame, kg m^2). NOTE: an assumption, not a measurement:
#: the paper gives none; a uniform 0.45 kg box of 0.16 m (X, the feet's width) x 0.40 m (Y, the
#: body and the tail's root) x 0.04 m (Z).
STICKYBOT_INERTIA = box_inertia(0.45, (0.16, 0.40, 0.04))


def check_inertia(inertia) -> np.ndarray:
    """``inertia`` as a float ``(3, 3)`` array, or a ValueError: symmetric (to 1e-9 relative), positive
    definite, and the triangle inequalities of a rigid body (``I_1 + I_2 >= I_3``)."""
    J = as_finite("inertia", inertia)
    if J.shape != (3, 3):
        raise ValueError(f"inertia must have shape (3, 3) (kg m^2, body frame, about the COM); got {J.shape}")
    scale = float(np.max(np.abs(J))) or 1.0
    if np.max(np.abs(J - J.T)) > 1e-9 * scale:
        raise ValueError(f"inertia must be symmetric; got max |I - I^T| = {np.max(np.abs(J - J.T)):.3g}")
    ev = np.linalg.eigvalsh(0.5 * (J + J.T))
    if ev[0] <= 0:
        raise ValueError(f"inertia must be positive definite (eigenvalues > 0 kg m^2); got eigenvalues {ev.tolist()}")
    if ev[0] + ev[1] < ev[2] * (1 - 1e-9):
        raise ValueError(f"inertia violates the triangle inequality I1 + I2 >= I3 of a rigid body: {ev.tolist()}")
    return J


def inertial_wrench(mass, inertia, a=0.0, omega=0.0, alpha=0.0):
    """``(..., 6)``: ``(m a, I alpha + omega x I omega)``, N and N m, body frame, about the COM.

    ``a``, ``omega``, ``alpha``: ``(..., 3)`` (or 0) in m/s^2, rad/s, rad/s^2; ``inertia (3, 3)``
    kg m^2; ``mass`` kg. Differentiable in every argument.
    """
    J = jnp.asarray(inertia)
    a, w, al = (jnp.asarray(x, J.dtype) * jnp.ones(3, J.dtype) for x in (a, omega, alpha))
    Iw = jnp.einsum("ij,...j->...i", J, w)
    moment = jnp.einsum("ij,...j->...i", J, al) + jnp.cross(w, Iw)
    force = jnp.asarray(mass, J.dtype)[..., None] * a
    force, moment = jnp.broadcast_arrays(force, moment)
    return jnp.concatenate([force, moment], -1)


def moving_scene(scene: Scene, inertia, a=0.0, omega=0.0, alpha=0.0) -> Scene:
    """The scene whose contacts also supply the body's ``(m a, I alpha + omega x I omega)`` (its ``inertial``
    leaf; batched by broadcasting ``a``, ``omega``, ``alpha (..., 3)`` against the scene)."""
    if is_concrete(inertia):
        check_inertia(inertia)
    for name, x in (("a", a), ("omega", omega), ("alpha", alpha)):
        if is_concrete(x):
            v = as_finite(name, x)
            if v.ndim and v.shape[-1] != 3:
                raise ValueError(f"{name} must have shape (..., 3) (body frame) or be 0; got {v.shape}")
    w = inertial_wrench(scene.mass, inertia, a, omega, alpha)
    return scene.replace(inertial=jnp.asarray(scene.inertial) + w)


def motion_margin(scene: Scene, inertia, a=0.0, omega=0.0, alpha=0.0, *, settings=None, dtype=None):
    """:func:`gecko_jax.solve_scene` of :func:`moving_scene`: the margin of a moving body, certified."""
    from ..margin import solve_scene

    return solve_scene(moving_scene(scene, inertia, a, omega, alpha), settings=settings, dtype=dtype)
