"""The problem form of the margin LP: its compile key (:class:`Static`), the rows in the
equilibrium nullspace coordinates ``s = B z + c``, and the nullspace bases (one SVD per
structure, cached on the host), prepared once per solve.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..model import scene as sc
from ..model import statics
from ..model.scene import Scene, Structure
from ..model.statics import equilibrium_batched
from ..model.validation import (
    is_concrete,
)
from ..numerics import dense
from .settings import BarrierSettings, Schedule


@dataclasses.dataclass(frozen=True)
class Static:
    """What one compilation covers: the scene's structure, the settings and schedule, and whether
    the batch shares one equilibrium basis."""

    structure: Structure
    settings: BarrierSettings
    shared_basis: bool = True
    #: A call of at most LATENCY_BATCH float64 points: the kernel's loops (:func:`_kernel`).
    small: bool = False
    #: The problem form, resolved (:attr:`BarrierSettings.form`): ``"nullspace"`` or ``"block"``.
    form: str = "nullspace"
    schedule: Schedule = Schedule()

    @property
    def mask(self) -> tuple:
        return self.structure.mask


def static_of(
    scene: Scene,
    settings: BarrierSettings,
    shared_basis: bool = True,
    small: bool = False,
    dtype=None,
    schedule: Schedule = Schedule(),
) -> Static:
    structure = scene.structure()
    if settings.method == "simplex" and not all(structure.mask):
        hard = [i for i, flag in enumerate(structure.mask) if not flag]
        raise ValueError(
            "BarrierSettings.method 'simplex' needs every row a margin row (its start, every internal "
            f"force zero and d = min c, holds no hard row); this scene's rows {hard} are hard rows. "
            "Accepted: method 'interior'"
        )
    form = form_of(structure, settings, dtype, schedule)
    if settings.is_exact and form == "block" and not all(structure.mask):
        hard = [i for i, flag in enumerate(structure.mask) if not flag]
        raise ValueError(
            "BarrierSettings.form 'block' in exact mode needs every row a margin row (its vertex is "
            f"certified as a vertex, as the simplex's); this scene's rows {hard} are hard rows. Accepted: form "
            "'auto' or 'nullspace'"
        )
    return Static(structure, settings, shared_basis, small, form, schedule)


#: ``BarrierSettings.form="auto"`` takes the block form from this many contacts on
#: (benchmarks/contacts.py measures the crossover).
BLOCK_CONTACTS = 8


def form_of(structure: Structure, settings: BarrierSettings, dtype=None, schedule: Schedule = Schedule()) -> str:
    """The form a solve of ``structure`` in ``dtype`` takes: ``"nullspace"`` or ``"block"``
    (:attr:`BarrierSettings.form`); ``"auto"`` picks the block form in float64 alone, not in
    the pool (:attr:`Schedule.refill`)."""
    if settings.form != "auto":
        return settings.form
    # NOTE: in float32 the block form's per-contact factors leave Newton steps less accurate
    # than the nullspace form's reduced matrix; on the hard fuzz it converges on far fewer
    # points (docs/solver.md, "Many contacts").
    if settings.is_exact or schedule.refill or dtype is None or jnp.dtype(dtype) != jnp.float64:
        return "nullspace"
    return "block" if structure.n_contacts >= BLOCK_CONTACTS else "nullspace"


def _mask(static: Static, dtype):
    return jnp.asarray(np.asarray(static.mask), dtype)


def _theta_rows(scene, static: Static):
    return statics.scene_rows(scene)


def _equilibrium(scene, static: Static):
    return statics.scene_equilibrium(scene)


def kkt_residual(x, scene, t, static: Static):
    """Optimality residual of the barrier problem, scaled by ``t``.

    ``x = concat(C, [d], nu)``; ``scene`` one unbatched :class:`Scene`. With
    ``s_i = a_i . C - p_i - w_i d`` (``w_i`` 1 for a margin row, 0 for a
    hard row) and ``L = t d + sum_i log s_i + nu . (W C - b)`` the residual
    is ``(dL/dC, dL/dd, W C - b)``; it vanishes at the barrier optimum.
    """
    W, b = _equilibrium(scene, static)
    A_hat, p_hat = _theta_rows(scene, static)
    w = _mask(static, A_hat.dtype)
    nC = W.shape[1]
    C, d, nu = x[:nC], x[nC], x[nC + 1 :]
    s = dense.product(A_hat, C) - p_hat - w * d
    inv = 1.0 / s
    r_C = dense.product(A_hat.T, inv) + dense.product(W.T, nu)
    r_d = t - jnp.sum(w * inv)
    r_nu = dense.product(W, C) - b
    return jnp.concatenate([r_C, r_d[None], r_nu])


def _lagrangian(scene, C, d, lam, nu, static: Static):
    """LP Lagrangian ``d + lam . s + nu . (W C - b)``: its theta-gradient at a
    primal-dual optimum is the gradient of d* (envelope theorem)."""
    W, b = _equilibrium(scene, static)
    A_hat, p_hat = _theta_rows(scene, static)
    s = dense.product(A_hat, C) - p_hat - _mask(static, A_hat.dtype) * d
    return d + jnp.sum(lam * s) + jnp.sum(nu * (dense.product(W, C) - b))


def _basis(W):
    """Orthonormal nullspace ``N (nC, k)`` and a generalized inverse ``(nC, r)`` of ``W`` (full row rank).

    NOTE: the SVD is of ``W`` with its rows scaled to unit norm (the moment
    rows carry the robot's size, the force rows not): the same nullspace and
    the same minimum-norm solution ``C_p = pinv b`` in exact arithmetic, but a
    better-conditioned factorization for small or large robots, which float32
    needs (the basis' error is ``eps cond(W)``, and cond(W) grows as 1/size).
    """
    W = jax.lax.stop_gradient(W)
    w = jnp.sqrt(jnp.sum(W * W, axis=-1))
    U, S, Vt = jnp.linalg.svd(W / w[:, None], full_matrices=True)
    r = W.shape[0]
    N = Vt[r:].T
    pinv = Vt[:r].T @ (U.T / S[:, None] / w[None, :])
    return N, pinv


def basis_np(W):
    """``(N, pinv)`` of a stack of full-row-rank matrices ``(b, r, nC)`` in numpy (as :func:`_basis`).

    The host computes it where the scenes are concrete: jaxlib's batched
    LAPACK kernels can deadlock on a 2-thread pool (see gecko_jax.numerics.dense).
    """
    W = np.asarray(W)
    w = np.sqrt(np.sum(W * W, axis=-1))
    U, S, Vt = np.linalg.svd(W / w[:, :, None], full_matrices=True)
    r = W.shape[1]
    N = np.swapaxes(Vt[:, r:], 1, 2)
    pinv = np.swapaxes(Vt[:, :r], 1, 2) @ (np.swapaxes(U, 1, 2) / S[:, :, None] / w[:, None, :])
    return N, pinv


def _shared_product(a, b, static: Static):
    """``a @ b`` where one operand (the equilibrium basis or matrix) is shared by the batch:
    one dot over the whole batch, which a large batch runs faster (a 20k-point solve ran 10%
    slower with the products); a small call's products compile faster (:func:`dense.product`)."""
    return dense.product(a, b) if static.small else a @ b


def _block_rows(scene, basis, static: Static):
    """Rows in nullspace coordinates: ``s = G lam + c - w d``. ``G (m, k)``, ``c (m,)``, ``C_p (nC,)``."""
    N, pinv = basis
    A_hat, p_hat = _theta_rows(scene, static)
    Cp = _shared_product(pinv, statics.scene_load(scene), static)
    G = _shared_product(A_hat, N, static)
    c = dense.product(A_hat, Cp) - p_hat
    return G, c, Cp


def _basis_axes(static: Static):
    return None if static.shared_basis else 0


def _chunk_rows(scenes, basis, static: Static):
    """A chunk's rows, batch-minor: ``B (m, K, nb)``, ``c (m, nb)`` and ``C_p (nb, nC)``."""
    rows = jax.vmap(lambda sc, bs: _block_rows(sc, bs, static), in_axes=(0, _basis_axes(static)))
    G, c, Cp = jax.lax.stop_gradient(rows(scenes, basis))  # (nb, m, K-1), (nb, m), (nb, nC)
    nb, m, _ = G.shape
    w = _mask(static, G.dtype)
    B = jnp.concatenate([G, jnp.broadcast_to(-w[None, :, None], (nb, m, 1))], -1).transpose(1, 2, 0)
    return B, c.T, Cp


def scene_basis(scene: Scene, flat: Scene, dtype, basis=None, W0=None):
    """``((N, pinv), per_point)``: the equilibrium nullspace basis of a flat batch of scenes.

    Shared (one SVD) where the equilibrium matrix does not vary over the batch,
    else one per point (on the host where the scenes are concrete). A given
    ``basis`` is taken as it is (broadcast to the batch if it is per point).
    ``W0``: the shared equilibrium matrix where the caller has it already.
    """
    size = int(np.prod(sc.batch_shape(scene), dtype=int))
    per_point = equilibrium_batched(scene)
    if basis is None:
        if per_point:
            Ws = jax.vmap(lambda s: statics.scene_equilibrium(s)[0])(flat)
            if is_concrete(Ws):
                basis = tuple(jnp.asarray(b, dtype) for b in basis_np(Ws))
            else:
                basis = jax.vmap(_basis)(Ws)
        else:
            basis = _basis(statics.scene_equilibrium(sc.take(flat, 0))[0] if W0 is None else W0)
    else:
        basis = tuple(jax.lax.stop_gradient(jnp.asarray(b, dtype)) for b in basis)
        per_point = basis[0].ndim == 3
        if per_point:
            basis = tuple(jnp.broadcast_to(b, (size,) + b.shape[-2:]) if b.shape[0] != size else b for b in basis)
    return basis, per_point


def host_basis(W, dtype) -> tuple:
    """``(N, pinv)`` of one full-row-rank ``W (r, nC)`` on the host (:func:`basis_np`), in ``dtype``.

    Remembered by value (the last :data:`HOST_BASES`): a researcher's repeated calls on one
    robot pay neither the SVD nor the transfer again (most of a warm point's time).
    """
    W = np.ascontiguousarray(W, float)
    return _host_basis(W.tobytes(), W.shape, jnp.dtype(dtype).name)


#: Host bases :func:`host_basis` remembers.
HOST_BASES = 64


@functools.lru_cache(maxsize=HOST_BASES)
def _host_basis(data: bytes, shape: tuple, dtype: str) -> tuple:
    N, pinv = basis_np(np.frombuffer(data, float).reshape((1,) + shape))
    return jnp.asarray(N[0], dtype), jnp.asarray(pinv[0], dtype)
