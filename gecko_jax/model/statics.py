"""Statics of a clinging robot: equilibrium matrix, gravity load and contact rows.

Every contact force is expressed in the body frame, so the equilibrium matrix
depends on the contact positions alone; foot angles enter only the constraint
rows (docs/model.md, solver notes).

Unknowns ``C`` are stacked per foot, then the tail. With lateral internal
forces each foot carries (f_x, f_y, f_z); with fore-aft-only actuation the
body-frame f_x of every foot is fixed to 0 and eliminated, so each foot
carries (f_y, f_z).

NOTE: in fore-aft-only mode the X force balance is identically 0 = 0
(gravity has no X component and no contact carries f_x), so its row is
dropped from ``W``. The paper does not spell this out; keeping the row would
make ``W`` rank deficient (docs/model.md, solver notes).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..numerics import dense
from .scene import GRAVITY, Contact, Scene, foot_rotation, gravity_from_incline

__all__ = [
    "GRAVITY",
    "foot_rotation",
    "scene_equilibrium",
    "equilibrium_batched",
    "scene_load",
    "scene_rows",
    "scene_forces",
    "contact_unknowns",
    "contact_rows",
    "contact_wrench",
    "row_norms",
    "skew",
    "scene_moments",
    "gravity_body",
    "force_basis",
    "equilibrium_matrix",
    "equilibrium_rhs",
    "foot_rows_body",
    "dense_rows",
    "unpack_forces",
]


def gravity_body(mass, incline_rad):
    """Gravity force on the COM in the body frame, N: m g (0, -sin theta, -cos theta)."""
    w = jnp.asarray(mass * GRAVITY)
    return w[..., None] * gravity_from_incline(incline_rad)


def force_basis(lateral_internal: bool) -> np.ndarray:
    """``(3, q)`` map from a foot's unknowns to its body-frame force."""
    if lateral_internal:
        return np.eye(3)
    return np.eye(3)[:, 1:]


#: ``-eps_ijk``: ``skew(r)_ij = sum_k _LEVI_CIVITA[i, j, k] r_k``, so that ``skew(r) f = r x f``.
_LEVI_CIVITA = -np.array(
    [[[0, 0, 0], [0, 0, 1], [0, -1, 0]], [[0, 0, -1], [0, 0, 0], [1, 0, 0]], [[0, 1, 0], [-1, 0, 0], [0, 0, 0]]],
    dtype=float,
)


def skew(r, xp=jnp):
    """``(..., 3) -> (..., 3, 3)``: the cross-product matrix of ``r``."""
    # One product and one sum with exact 0/+-1 weights (the same numbers as placing
    # the components one by one): the equilibrium is traced in every solve, and
    # fourteen slices and stacks per contact were a fifth of its compiled program.
    return xp.sum(xp.asarray(_LEVI_CIVITA, dtype=r.dtype) * r[..., None, None, :], -1)


def equilibrium_matrix(foot_positions, tail_position, lateral_internal: bool, xp=jnp):
    """Equilibrium matrix ``W`` with ``W C = b`` (force and moment balance about the COM).

    ``foot_positions``: ``(n, 3)`` m; ``tail_position``: ``(3,)`` or None.
    Returns ``(6, nC)``, or ``(5, nC)`` without the X force row in fore-aft mode.
    ``xp``: the array module (``numpy`` for the host-side input checks, which
    then compile nothing).
    """
    eye = xp.eye(3, dtype=foot_positions.dtype)
    # Column selection rather than ``@ force_basis``: the same numbers, and no
    # dot for XLA's CPU thread pool (see gecko_jax.numerics.dense).
    keep = slice(0, 3) if lateral_internal else slice(1, 3)
    cols = []
    for n in range(foot_positions.shape[0]):
        block = xp.concatenate([eye, skew(foot_positions[n], xp)], 0)[:, keep]
        cols.append(block)
    if tail_position is not None:
        ez = xp.asarray([0.0, 0.0, 1.0], dtype=foot_positions.dtype)
        cols.append(xp.concatenate([ez, xp.cross(tail_position, ez)])[:, None])
    W = xp.concatenate(cols, 1)
    return W if lateral_internal else W[1:]


def equilibrium_rhs(mass, incline_rad, lateral_internal: bool):
    """Right-hand side ``b = -F_gravity`` (forces, then moments about the COM, which vanish)."""
    g = gravity_body(mass, incline_rad)
    b = jnp.concatenate([-g, jnp.zeros_like(g)], -1)
    return b if lateral_internal else b[..., 1:]


def foot_rows_body(A_foot, phi_rad):
    """Constraint rows of every foot in the body frame.

    ``A_foot``: ``(k, 3)`` rows in the foot frame; ``phi_rad``: ``(n,)``.
    Returns ``(n, k, 3)``: row ``a`` becomes ``R(phi) a`` so that
    ``a . f_foot = (R a) . f_body``.
    """
    return _rotate_rows(foot_rotation(phi_rad), A_foot)


def _rotate_rows(R, A, xp=jnp):
    """``R (..., 3, 3)`` applied to every row of ``A (k, 3)``: ``(..., k, 3)``, rows ``R a`` (``A R^T``)."""
    return dense.product(A, xp.swapaxes(R, -1, -2), xp)


def dense_rows(A_foot, p_foot, phi_rad, has_tail: bool, lateral_internal: bool):
    """Normalized constraint rows over the stacked unknowns ``C``.

    Returns ``(A_hat, p_hat)`` of shapes ``(m, nC)`` and ``(m,)`` with
    ``(A_hat C - p_hat)`` the distance (N) of each contact force to each plane
    of its limit surface. Rows are ordered foot by foot, the tail's
    ``F_N >= 0`` last. Used by the KKT residual (implicit gradient); the
    forward solve uses the block structure instead.
    """
    n = phi_rad.shape[0]
    k = A_foot.shape[0]
    E = jnp.asarray(force_basis(lateral_internal), dtype=A_foot.dtype)
    q = E.shape[1]
    norms = jnp.linalg.norm(A_foot, axis=-1)
    a_q = foot_rows_body(A_foot, phi_rad) @ E / norms[:, None]  # (n, k, q)
    nC = n * q + int(has_tail)
    eye_n = jnp.eye(n, dtype=A_foot.dtype)
    # Block-diagonal placement: row (n, k) touches only foot n's unknowns.
    blocks = jnp.einsum("nkq,nm->nkmq", a_q, eye_n).reshape(n * k, n * q)
    p_hat = jnp.tile(p_foot / norms, n)
    if has_tail:
        blocks = jnp.concatenate([blocks, jnp.zeros((n * k, 1), A_foot.dtype)], 1)
        tail_row = jnp.zeros((1, nC), A_foot.dtype).at[0, -1].set(1.0)
        blocks = jnp.concatenate([blocks, tail_row], 0)
        p_hat = jnp.concatenate([p_hat, jnp.zeros((1,), A_foot.dtype)])
    return blocks, p_hat


def unpack_forces(C, n_feet: int, has_tail: bool, lateral_internal: bool):
    """Split ``C`` into body-frame foot forces ``(..., n, 3)`` and the tail's normal force ``(...)``."""
    q = 3 if lateral_internal else 2
    u = C[..., : n_feet * q].reshape(C.shape[:-1] + (n_feet, q))
    feet = u if lateral_internal else jnp.concatenate([jnp.zeros_like(u[..., :1]), u], -1)
    tail = C[..., -1] if has_tail else jnp.zeros(C.shape[:-1], C.dtype)
    return feet, tail


# ----------------------------------------------------------------------------
# Scenes (gecko_jax.model.scene): one unbatched scene; batch with vmap.


def contact_unknowns(c: Contact, xp=jnp):
    """Body-frame basis ``(3, q)`` of a contact's unknowns and its rows over them ``(k, q)`` (unnormalized).

    A full contact-frame basis (q = 3) is replaced by body-frame unknowns
    (the same span): the equilibrium matrix then does not depend on the
    contact's rotation, which enters its rows alone (``R a`` per row).
    A wrench contact (``basis_frame == "wrench"``, a pad) gives ``(6, q)``: the body-frame force
    and moment about the contact point of a unit of each unknown.
    ``xp``: the array module, as in :func:`equilibrium_matrix`.
    """
    R, basis, A = xp.asarray(c.rotation), xp.asarray(c.basis), xp.asarray(c.A)
    if c.basis_frame == "wrench":
        return xp.concatenate([dense.product(R, basis[..., :3, :], xp), dense.product(R, basis[..., 3:, :], xp)], -2), (
            dense.product(A, basis, xp)
        )
    if c.basis_frame == "body":
        return basis, dense.product(_rotate_rows(R, A, xp), basis, xp)
    if c.q == 3:
        # Its unknowns are the body-frame force itself (the identity, never a product with it),
        # and its rows R a equal foot_rows_body's bit for bit.
        return xp.eye(3, dtype=R.dtype), _rotate_rows(R, A, xp)
    return dense.product(R, basis, xp), dense.product(A, basis, xp)


def contact_wrench(c: Contact, xp=jnp):
    """``(..., 6, q)``: the wrench on the body (force, then moment about the COM) of a unit of each
    of the contact's unknowns (:func:`contact_unknowns`); ``xp`` as in :func:`equilibrium_matrix`.
    Leading axes of the contact's arrays (contacts stacked) carry through."""
    Bb, _ = contact_unknowns(c, xp)
    S = skew(c.position, xp)
    if c.basis_frame == "wrench":
        force = Bb[..., :3, :]
        return xp.concatenate([force, dense.product(S, force, xp) + Bb[..., 3:, :]], -2)
    # A full contact-frame basis has the identity for Bb (contact_unknowns): its moment block is S.
    moment = S if c.q == 3 and c.basis_frame == "contact" else dense.product(S, Bb, xp)
    Bb = xp.broadcast_to(Bb, moment.shape[:-2] + Bb.shape[-2:])
    return xp.concatenate([Bb, moment], -2)


def row_norms(c: Contact, xp=jnp):
    """``(..., k)``: what a contact's rows are divided by to measure a distance in N.

    A point contact's row ``a`` (over its force, N) by its norm. A wrench contact's rows are in N
    as given: a pad's are its tiles' unit rows composed with its load model
    (:mod:`gecko_jax.model.pads`), and a norm over force and moment together would mix units.
    """
    A = xp.asarray(c.A)
    if c.basis_frame == "wrench":
        return xp.ones(A.shape[:-1], A.dtype)
    return xp.linalg.norm(A, axis=-1)


def contact_rows(c: Contact):
    """A contact's normalized rows over its unknowns: ``(a_hat (..., k, q), p_hat (..., k))``, each
    row's ``a_hat u - p_hat`` its distance, N (:func:`row_norms`)."""
    _, a = contact_unknowns(c)
    norms = row_norms(c)
    return a / norms[..., None], c.p / norms


def equilibrium_batched(scene: Scene) -> bool:
    """Whether the equilibrium matrix varies over the batch (static: from the arrays' shapes)."""
    for c in scene.contacts:
        if np.ndim(c.position) > 1:
            return True
        if c.basis_frame == "body" and np.ndim(c.basis) > 2:
            return True
        if c.basis_frame == "contact" and c.q < 3 and (np.ndim(c.rotation) > 2 or np.ndim(c.basis) > 2):
            return True
        if c.basis_frame == "wrench" and (np.ndim(c.rotation) > 2 or np.ndim(c.basis) > 2):
            return True
    return False


def scene_equilibrium(scene: Scene, xp=jnp):
    """``W (r, nC)`` and ``b (r,)`` with ``W C = b``: the contacts balance gravity, no moment about the COM.

    ``r = len(scene.wrench_rows)``; the unknowns ``C`` are stacked contact by contact.
    ``xp``: the array module, as in :func:`equilibrium_matrix` (one unbatched scene with ``numpy``).
    """
    W = xp.concatenate([contact_wrench(c, xp) for c in scene.contacts], 1)
    b = scene_load(scene, xp)
    if tuple(scene.wrench_rows) == (0, 1, 2, 3, 4, 5):
        return W, b
    return W[np.asarray(scene.wrench_rows)], b


def scene_load(scene: Scene, xp=jnp):
    """``b (r,)`` of :func:`scene_equilibrium` alone: minus gravity's wrench on the COM (its moment
    vanishes) plus the body's rate of change of momentum (``scene.inertial``)."""
    g = scene.mass * scene.gravity_magnitude * scene.gravity
    b = xp.concatenate([-g, xp.zeros_like(g)], -1) + scene.inertial
    if tuple(scene.wrench_rows) == (0, 1, 2, 3, 4, 5):
        return b
    return b[np.asarray(scene.wrench_rows)]


def scene_rows(scene: Scene):
    """Normalized rows ``(A_hat (m, nC), p_hat (m,))``: ``A_hat C - p_hat`` is each row's distance, N.

    Rows are stacked contact by contact in each contact's row order; the
    margin flags are ``scene.margin_mask`` in the same order.
    """
    blocks, ps = [], []
    qs = [c.q for c in scene.contacts]
    nC = sum(qs)
    off = 0
    for c, q in zip(scene.contacts, qs, strict=False):
        a, p = contact_rows(c)
        blocks.append(
            jnp.concatenate(
                [jnp.zeros((a.shape[0], off), a.dtype), a, jnp.zeros((a.shape[0], nC - off - q), a.dtype)], 1
            )
        )
        ps.append(p)
        off += q
    return jnp.concatenate(blocks, 0), jnp.concatenate(ps)


def scene_forces(scene: Scene, C):
    """Contact forces from the stacked unknowns ``C (nC,)``: ``(contact frame (n, 3), body frame (n, 3))``, N.

    A wrench contact's (a pad's) force is its resultant; :func:`scene_moments` gives its moment."""
    fb, fc = [], []
    off = 0
    for c in scene.contacts:
        Bb, _ = contact_unknowns(c)
        u = C[off : off + c.q]
        off += c.q
        if c.basis_frame == "wrench":
            fc.append(dense.product(c.basis[..., :3, :], u))
            fb.append(dense.product(Bb[..., :3, :], u))
        elif c.basis_frame == "contact" and c.q < 3:
            fc.append(dense.product(c.basis, u))
            fb.append(dense.product(Bb, u))
        else:
            f = u if (c.basis_frame == "contact") else dense.product(Bb, u)
            fb.append(f)
            fc.append(dense.product(jnp.swapaxes(c.rotation, -1, -2), f))
    return jnp.stack(fc), jnp.stack(fb)


def scene_moments(scene: Scene, C):
    """``(n, 3)``: each contact's moment about its own point, N m, in its own frame, from ``C (nC,)``
    (zero for a point contact; a pad's couple)."""
    out = []
    off = 0
    for c in scene.contacts:
        u = C[off : off + c.q]
        off += c.q
        out.append(dense.product(c.basis[..., 3:, :], u) if c.basis_frame == "wrench" else jnp.zeros(3, C.dtype))
    return jnp.stack(out)
