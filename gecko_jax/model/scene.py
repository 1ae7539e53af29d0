"""Scenes: contacts on their own surfaces, each with its own model, and gravity in any direction.

A :class:`Scene` is the one problem description that the margin solver, the
reference LP and the experiments share (docs: ``docs/model.md``, "Scenes"):

* each :class:`Contact` has a ``position`` (body frame, m, relative to the
  COM), a ``rotation`` whose columns are its own L, T, N axes in the body
  frame (N the outward surface normal), limit rows ``A f >= p`` in its own
  frame (N), a ``basis`` of the force it can carry, and per row whether the
  row counts in the margin (``margin_rows``) or is a hard constraint;
* ``gravity``: the unit direction of gravity in the body frame;
* ``mass``: kg; ``gravity_magnitude``: m/s^2 (default :data:`GRAVITY`, Earth's; Mars' 3.71
  for a planetary climber). The contacts balance ``-mass * gravity_magnitude * gravity`` and
  no moment about the COM;
* ``inertial``: the body's rate of change of momentum, ``(m a, I alpha + omega x I omega)`` (N,
  N m; body frame, about the COM; default zero: quasi-static), which the contacts supply on top
  (:mod:`gecko_jax.analyses.motion` builds it from a body state).

Today's robot on one plane (``Robot`` + incline + foot angles phi) is one
instance, :func:`from_robot`: feet rotated by phi about Z, gravity
``(0, -sin theta, -cos theta)``.

A scene may carry leading batch axes on any of its arrays (all broadcast
together): one solve then covers a batch of scenes of one structure (the
same contacts, models and row flags).

Force basis: a contact's unknowns ``u`` (``q`` of them) give its force
``basis @ u``; ``basis_frame`` says in which frame the columns are written.
``"contact"`` (default) is the contact's own frame: all three components for
a foot, the normal alone for a frictionless point. ``"body"`` is the body
frame, for a constraint of the robot's actuation rather than of the contact:
StickyBot's fore-aft-only legs fix the body-frame ``f_x``, not the foot's
``F_L``. Scene files always write the basis in the contact frame.
``"wrench"`` is an area contact that carries a moment too (a pad,
:mod:`gecko_jax.model.pads`): its ``(6, q)`` basis gives the force and the moment about its
point, both in its frame, and its rows are over that wrench.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._typing import Leaf
from ..numerics.pytree import as_leaf, pytree_dataclass
from .contact import Unilateral, model_name
from .structure import ContactStructure, Structure

__all__ = [
    "GRAVITY",
    "Contact",
    "Scene",
    "Structure",
    "contact",
    "frame_from_normal",
    "foot_rotation",
    "gravity_from_incline",
    "gravity_from_rpy",
    "from_robot",
    "scene_to_dict",
    "scene_from_dict",
    "read_field",
    "batch_shape",
    "map_leaves",
    "take",
    "stack_scenes",
    "rotate_scene",
    "FORE_AFT_BASIS",
    "WRENCH_ROWS",
]

#: Standard gravity, m/s^2.
GRAVITY = 9.81

#: All six wrench rows (force x, y, z; moment x, y, z about the COM).
WRENCH_ROWS = (0, 1, 2, 3, 4, 5)

#: Body-frame basis of a fore-aft-only leg (StickyBot): body f_y and f_z, f_x = 0.
FORE_AFT_BASIS = np.eye(3)[:, 1:]

_CORE_NDIM = dict(position=1, rotation=2, A=2, p=1, basis=2)


@pytree_dataclass(
    meta=(
        "margin_rows",
        "basis_frame",
        "name",
        "model",
    )
)
class Contact:
    """One contact of a scene.

    Attributes:
        position: ``(..., 3)`` contact point, body frame, m (relative to the COM).
        rotation: ``(..., 3, 3)`` columns L, T, N of the contact frame in the body frame.
        A: ``(..., k, 3)`` limit rows over (F_L, F_T, F_N) in the contact frame; no zero row.
            A wrench contact's ``(..., k, 6)`` are over its wrench (F_L, F_T, F_N, M_L, M_T, M_N)
            and already in N (``gecko_jax.model.statics.row_norms``).
        p: ``(..., k)`` N.
        basis: ``(..., 3, q)`` force basis (``1 <= q <= 3``, rank q), in ``basis_frame``; a wrench
            contact's ``(..., 6, q)`` (``1 <= q <= 6``).
        margin_rows: static, one bool per row: True rows count in the margin
            (their distance, N, is maximized), False rows are hard constraints.
        basis_frame: static, ``"contact"``, ``"body"`` or ``"wrench"`` (see the module docstring).
        name: static label.
        model: static model name (``directional_adhesion``, ``coulomb``, ...).
    """

    position: Leaf
    rotation: Leaf
    A: Leaf
    p: Leaf
    basis: Leaf
    margin_rows: tuple = ()
    basis_frame: str = "contact"
    name: str = ""
    model: str = "polyhedral"

    def __post_init__(self):
        for k in ("position", "rotation", "A", "p", "basis"):
            object.__setattr__(self, k, as_leaf(getattr(self, k)))
        object.__setattr__(self, "margin_rows", tuple(bool(m) for m in self.margin_rows))
        if self.basis_frame not in ("contact", "body", "wrench"):
            raise ValueError(f"Contact.basis_frame must be 'contact', 'body' or 'wrench'; got {self.basis_frame!r}")

    @property
    def n_rows(self) -> int:
        return int(np.shape(self.A)[-2])

    @property
    def q(self) -> int:
        return int(np.shape(self.basis)[-1])

    def replace(self, **changes) -> Contact:
        return dataclasses.replace(self, **changes)


@pytree_dataclass(meta=("wrench_rows",))
class Scene:
    """Contacts, gravity and mass: one margin problem (or a batch of one structure).

    Attributes:
        contacts: tuple of :class:`Contact`.
        gravity: ``(..., 3)`` unit direction of gravity, body frame.
        mass: ``(...)`` kg, > 0.
        wrench_rows: static, the equilibrium rows kept (of force x, y, z,
            moment x, y, z). A row that no contact can load and that gravity
            does not load (0 = 0) must be dropped: fore-aft-only StickyBot drops
            force x (docs/model.md, "Equilibrium").
        gravity_magnitude: ``(...)`` m/s^2, > 0 (default :data:`GRAVITY`).
        inertial: ``(..., 6)`` N and N m, the wrench the contacts supply beyond gravity's balance:
            the body's ``(m a, I alpha + omega x I omega)`` about the COM, body frame (default 0).
            Its components on dropped ``wrench_rows`` must be 0.
    """

    contacts: tuple
    gravity: Leaf
    mass: Leaf
    wrench_rows: tuple = WRENCH_ROWS
    gravity_magnitude: Leaf = GRAVITY
    inertial: Leaf = dataclasses.field(default_factory=lambda: np.zeros(6))

    def __post_init__(self):
        object.__setattr__(self, "contacts", tuple(self.contacts))
        object.__setattr__(self, "gravity", as_leaf(self.gravity))
        object.__setattr__(self, "mass", as_leaf(self.mass))
        object.__setattr__(self, "gravity_magnitude", as_leaf(self.gravity_magnitude))
        object.__setattr__(self, "inertial", as_leaf(self.inertial))
        object.__setattr__(self, "wrench_rows", tuple(int(r) for r in self.wrench_rows))

    @property
    def n_contacts(self) -> int:
        return len(self.contacts)

    @property
    def n_rows(self) -> int:
        return sum(c.n_rows for c in self.contacts)

    @property
    def margin_mask(self) -> np.ndarray:
        """``(m,)`` float: 1 for a margin row, 0 for a hard row, contact by contact."""
        return np.asarray(self.structure().mask, float)

    @property
    def lateral_internal(self) -> bool:
        """False when some contact's force is confined by a body-frame (actuation) basis."""
        return self.structure().lateral_internal

    def structure(self) -> Structure:
        """Static structure (hashable): what one compilation of the solver covers."""
        return Structure(
            self.wrench_rows,
            tuple(ContactStructure(c.n_rows, c.q, c.basis_frame, c.margin_rows, c.name) for c in self.contacts),
        )

    def replace(self, **changes) -> Scene:
        return dataclasses.replace(self, **changes)


# ----------------------------------------------------------------------------
# Frames and gravity.


def foot_rotation(phi_rad):
    """Rotation from a foot frame on the body's plane to the body frame, columns (L, T, N).

    ``phi_rad``: ``(...)`` angles about Z. Returns ``(..., 3, 3)``.
    """
    c, s = jnp.cos(phi_rad), jnp.sin(phi_rad)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1), jnp.stack([z, z, o], -1)], -2)


def frame_from_normal(normal, loading):
    """Contact frame ``(..., 3, 3)`` (columns L, T, N) from an outward normal and a loading direction.

    ``normal``: ``(..., 3)`` outward surface normal (any length > 0), body
    frame. ``loading``: ``(..., 3)`` the direction T should point along (the
    adhesive foot's or spine's preferred pull), projected onto the tangent
    plane; it must not be parallel to the normal. ``L = T x N`` so that
    (L, T, N) is right-handed.
    """
    n = jnp.asarray(normal, float)
    n = n / jnp.linalg.norm(n, axis=-1, keepdims=True)
    t = jnp.asarray(loading, float)
    t = t - jnp.sum(t * n, -1, keepdims=True) * n
    t = t / jnp.linalg.norm(t, axis=-1, keepdims=True)
    l_ = jnp.cross(t, n)
    return jnp.stack([l_, t, n], -1)


def gravity_from_incline(incline_rad):
    """Gravity direction in the body frame on an incline theta: ``(0, -sin theta, -cos theta)``.

    0 floor, pi/2 wall (head up), pi ceiling; the body's Y points up-slope.
    """
    s, c = jnp.sin(incline_rad), jnp.cos(incline_rad)
    return jnp.stack([jnp.zeros_like(s), -s, -c], -1)


def gravity_from_rpy(roll, pitch, yaw=0.0):
    """Gravity direction in the body frame for a body orientation (roll, pitch, yaw), rad.

    The body's orientation in the world is ``Rz(yaw) Ry(pitch) Rx(roll)``;
    world gravity is ``(0, 0, -1)``. Roll alone is the incline:
    ``gravity_from_rpy(theta, 0) == gravity_from_incline(theta)``; yaw about
    the world vertical does not change it.
    """
    cr, sr = jnp.cos(roll), jnp.sin(roll)
    cp, sp = jnp.cos(pitch), jnp.sin(pitch)
    del yaw  # gravity is invariant to yaw about the vertical
    # R^T (0, 0, -1) with R = Rz Ry Rx: minus R's last row.
    return -jnp.stack([-sp + 0.0 * cr, cp * sr, cp * cr], -1)


# ----------------------------------------------------------------------------
# Builders.


def contact(
    limit, position, rotation=None, *, margin_rows=True, name: str = "", basis=None, basis_frame: str = "contact"
) -> Contact:
    """A :class:`Contact` from a contact model (any object with ``rows()``).

    ``rotation`` defaults to the identity (the body's plane). ``margin_rows``:
    True (every row in the margin), False (every row hard) or one bool per
    row. ``basis`` defaults to the model's ``force_basis()`` or all three
    components.
    """
    A, p = limit.rows()
    k = int(np.shape(A)[-2])
    if isinstance(margin_rows, (bool, np.bool_)):
        margin_rows = (bool(margin_rows),) * k
    if basis is None:
        basis = limit.force_basis() if hasattr(limit, "force_basis") else np.eye(3)
    rot = np.eye(3) if rotation is None else rotation
    return Contact(position, rot, A, p, basis, tuple(margin_rows), basis_frame, name, model_name(limit))


def from_robot(robot, limit, incline_deg, foot_angles_deg, *, lateral_internal: bool = True, tail=None) -> Scene:
    """The scene of a robot on one plane: today's model (docs/model.md).

    ``robot``: :class:`gecko_jax.Robot`; ``limit``: the feet's contact model
    (every foot the same), or a sequence of one per foot; ``incline_deg`` ``(...)`` and ``foot_angles_deg``
    ``(..., n_feet)`` in degrees broadcast to the scene's batch shape.
    ``tail``: ``"row"`` (the tail's ``F_N >= 0`` counts in the margin: the
    paper's numbers) or ``"support"`` (a hard row outside the margin);
    default the robot's ``tail_formulation``.
    """
    tail = robot.tail_formulation if tail is None else tail
    if tail not in ("row", "support"):
        raise ValueError(f"tail must be 'row' (a margin row) or 'support' (a hard row); got {tail!r}")
    inc = jnp.deg2rad(jnp.asarray(incline_deg))
    phi = jnp.deg2rad(jnp.asarray(foot_angles_deg))
    batch = jnp.broadcast_shapes(inc.shape, phi.shape[:-1])
    R = foot_rotation(jnp.broadcast_to(phi, batch + phi.shape[-1:]))
    per_foot = isinstance(limit, (list, tuple))
    if per_foot and len(limit) != robot.n_feet:
        raise ValueError(f"limit: give one contact limit, or one per foot ({robot.n_feet}); got {len(limit)}")
    limits = list(limit) if per_foot else [limit] * robot.n_feet
    rows = [lim.rows() for lim in limits] if per_foot else [limit.rows()] * robot.n_feet
    fp = robot.foot_positions
    basis, frame = (np.eye(3), "contact") if lateral_internal else (FORE_AFT_BASIS, "body")
    contacts = [
        Contact(
            fp[i], R[..., i, :, :], A, p, basis, (True,) * int(np.shape(A)[-2]), frame, f"foot{i + 1}", model_name(lim)
        )
        for i, (lim, (A, p)) in enumerate(zip(limits, rows, strict=True))
    ]
    if robot.tail_position is not None:
        uA, up = Unilateral().rows()
        contacts.append(
            Contact(
                robot.tail_position,
                np.eye(3),
                uA,
                up,
                Unilateral().force_basis(),
                (tail == "row",),
                "contact",
                "tail",
                "unilateral",
            )
        )
    g = gravity_from_incline(jnp.broadcast_to(inc, batch))
    rows = WRENCH_ROWS if lateral_internal else WRENCH_ROWS[1:]
    return Scene(tuple(contacts), g, robot.mass, rows)


# ----------------------------------------------------------------------------
# Batches.


def _leaf_batch(name, x, core):
    shape = np.shape(x)
    if len(shape) < core:
        raise ValueError(f"{name} must have at least {core} dimensions; got shape {shape}")
    return tuple(shape[: len(shape) - core])


def batch_shape(scene: Scene) -> tuple:
    """The broadcast batch shape of a scene's arrays."""
    shapes = [
        _leaf_batch("gravity", scene.gravity, 1),
        _leaf_batch("mass", scene.mass, 0),
        _leaf_batch("gravity_magnitude", scene.gravity_magnitude, 0),
        _leaf_batch("inertial", scene.inertial, 1),
    ]
    for c in scene.contacts:
        for k, core in _CORE_NDIM.items():
            shapes.append(_leaf_batch(f"contact {c.name!r} {k}", getattr(c, k), core))
    try:
        return tuple(np.broadcast_shapes(*shapes))
    except ValueError:
        raise ValueError(f"the scene's arrays have batch shapes {sorted(set(shapes))} that do not broadcast") from None


def map_leaves(scene: Scene, fn) -> Scene:
    """Apply ``fn(x, core_ndim)`` to every array of the scene."""
    cs = tuple(c.replace(**{k: fn(getattr(c, k), core) for k, core in _CORE_NDIM.items()}) for c in scene.contacts)
    return scene.replace(
        contacts=cs,
        gravity=fn(scene.gravity, 1),
        mass=fn(scene.mass, 0),
        gravity_magnitude=fn(scene.gravity_magnitude, 0),
        inertial=fn(scene.inertial, 1),
    )


def broadcast_flat(scene: Scene, batch: tuple, dtype=None) -> Scene:
    """Every array broadcast to ``batch`` and flattened to one leading axis of ``prod(batch)``."""
    size = int(np.prod(batch, dtype=int))

    def fn(x, core):
        x = jnp.asarray(x, dtype)
        core_shape = x.shape[x.ndim - core :]
        return jnp.broadcast_to(x, batch + core_shape).reshape((size,) + core_shape)

    return map_leaves(scene, fn)


def take(scene: Scene, index) -> Scene:
    """The scene (or sub-batch) at ``index`` of a flat-batched scene (every array with one leading axis)."""
    return jax.tree_util.tree_map(lambda x: x[index], scene)


def stack_scenes(scenes: Sequence[Scene]) -> Scene:
    """Stack scenes of one structure along a new leading batch axis."""
    s0 = scenes[0]
    for i, s in enumerate(scenes[1:], 1):
        if s.structure() != s0.structure():
            raise ValueError(f"scene {i} has another structure than scene 0 (contacts, row counts, bases, row flags)")
    b = [batch_shape(s) for s in scenes]
    if any(bb != () for bb in b):
        raise ValueError("stack_scenes takes unbatched scenes")
    return jax.tree_util.tree_map(lambda *xs: jnp.stack([jnp.asarray(x, float) for x in xs]), *scenes)


def rotate_scene(scene: Scene, R) -> Scene:
    """The same scene seen from a body frame rotated by ``R (3, 3)``: positions,
    contact frames, body-frame bases and gravity all rotate; the margin is unchanged."""
    R = jnp.asarray(R)

    def rot_contact(c: Contact) -> Contact:
        # A contact-frame basis (a pad's wrench basis too) turns with its contact's rotation.
        b = c.basis if c.basis_frame in ("contact", "wrench") else jnp.einsum("ij,...jq->...iq", R, c.basis)
        return c.replace(
            position=jnp.einsum("ij,...j->...i", R, c.position),
            rotation=jnp.einsum("ij,...jk->...ik", R, c.rotation),
            basis=b,
        )

    if scene.wrench_rows != WRENCH_ROWS:
        raise ValueError("rotate_scene needs all six wrench rows (a dropped row is tied to the body's axes)")
    w = jnp.asarray(scene.inertial)
    inertial = jnp.concatenate(
        [jnp.einsum("ij,...j->...i", R, w[..., :3]), jnp.einsum("ij,...j->...i", R, w[..., 3:])], -1
    )
    return scene.replace(
        contacts=tuple(rot_contact(c) for c in scene.contacts),
        gravity=jnp.einsum("ij,...j->...i", R, scene.gravity),
        inertial=inertial,
    )


# ----------------------------------------------------------------------------
# Scene files (docs/model.md, "Scene files").


def _row_flags(flags):
    return bool(flags[0]) if len(set(flags)) == 1 else [bool(f) for f in flags]


def scene_to_dict(scene: Scene, forces=None) -> dict:
    """The scene's fields as plain JSON values (one unbatched scene).

    ``forces``: optional ``(n_contacts, 3)`` contact-frame forces (N) to store
    as each contact's ``force``. Bases are written in the contact frame.
    """
    out = dict(
        gravity_body=np.asarray(scene.gravity, float).tolist(),
        gravity_magnitude=float(scene.gravity_magnitude),
        mass=float(scene.mass),
        lateral_internal=scene.lateral_internal,
        contacts=[],
    )
    for j, c in enumerate(scene.contacts):
        R = np.asarray(c.rotation, float)
        b = np.asarray(c.basis, float)
        if c.basis_frame == "body":
            b = R.T @ b
        d = dict(
            name=c.name,
            model=c.model,
            position=np.asarray(c.position, float).tolist(),
            rotation=R.tolist(),
            force_basis=b.tolist(),
            rows=np.asarray(c.A, float).tolist(),
            p=np.asarray(c.p, float).tolist(),
            margin_rows=_row_flags(c.margin_rows),
        )
        if c.basis_frame == "body":
            d["basis_body"] = np.asarray(c.basis, float).tolist()
        if c.basis_frame == "wrench":
            d["basis_wrench"] = d.pop("force_basis")
        if forces is not None:
            d["force"] = np.asarray(forces[j], float).tolist()
        out["contacts"].append(d)
    if scene.wrench_rows != WRENCH_ROWS:
        out["wrench_rows"] = list(scene.wrench_rows)
    w = np.asarray(scene.inertial, float)
    if np.any(w != 0):
        out["inertial"] = w.tolist()
    return out


def read_field(d: dict, key: str, where: str, shape: tuple, default=None):
    """``d[key]`` as a float array of ``shape`` (``None`` entries: any length), or a ValueError naming it."""
    if key not in d:
        if default is not None:
            return np.asarray(default, float)
        raise ValueError(f"{where}: the field {key!r} is missing")
    try:
        x = np.asarray(d[key], float)
    except (TypeError, ValueError):
        raise ValueError(f"{where}.{key}: must be numbers of shape {_shape_text(shape)}; got {d[key]!r:.60}") from None
    if x.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, x.shape, strict=True)):
        raise ValueError(f"{where}.{key}: must have shape {_shape_text(shape)}; got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{where}.{key}: must be finite; got {x.tolist()}")
    return x


def _shape_text(shape: tuple) -> str:
    return "(" + ", ".join("k" if n is None else str(n) for n in shape) + ("," if len(shape) == 1 else "") + ")"


def scene_from_dict(d: dict, where: str = "scene") -> Scene:
    """Inverse of :func:`scene_to_dict` (and the reader of the terrain/region files' ``scene`` fields).

    ``where`` names the scene in errors (a data file's case, say).

    Raises:
        ValueError: naming ``where`` and the field, for a missing field or one of the wrong type or
            shape (the scene itself is checked by :func:`~gecko_jax.model.validation.check_scene`
            when it is solved).
    """
    if not isinstance(d, dict):
        raise ValueError(f"{where}: a scene is a mapping of its fields; got {type(d).__name__}")
    cs = d.get("contacts")
    if not isinstance(cs, list) or not cs or not all(isinstance(c, dict) for c in cs):
        got = "nothing" if cs is None else repr(cs)[:60]
        raise ValueError(f"{where}.contacts: must be a non-empty list of contacts (mappings); got {got}")
    contacts = []
    for j, c in enumerate(cs):
        at = f"{where}.contacts[{j}]" + (f" ({c['name']!r})" if "name" in c else "")
        if "tiles" in c:
            from .pads import pad_from_dict  # pads builds on this module's Contact

            contacts.extend(pad_from_dict(c, at).contacts())
            continue
        wrench = "basis_wrench" in c
        A = read_field(c, "rows", at, (None, 6 if wrench else 3))
        k = len(A)
        flags = c.get("margin_rows", True)
        if isinstance(flags, bool):
            flags = (flags,) * k
        elif isinstance(flags, list) and len(flags) == k and all(isinstance(f, bool) for f in flags):
            flags = tuple(flags)
        else:
            raise ValueError(f"{at}.margin_rows: must be true, false or {k} booleans (one per row); got {flags!r:.60}")
        if "basis_body" in c:
            basis, frame = read_field(c, "basis_body", at, (3, None)), "body"
        elif wrench:
            basis, frame = read_field(c, "basis_wrench", at, (6, None)), "wrench"
        else:
            basis, frame = read_field(c, "force_basis", at, (3, None)), "contact"
        contacts.append(
            Contact(
                read_field(c, "position", at, (3,)),
                read_field(c, "rotation", at, (3, 3)),
                A,
                read_field(c, "p", at, (k,)),
                basis,
                flags,
                frame,
                str(c.get("name", f"c{j}")),
                str(c.get("model", "polyhedral")),
            )
        )
    rows = d.get("wrench_rows", WRENCH_ROWS)
    if not isinstance(rows, (list, tuple)) or not all(isinstance(r, int) and 0 <= r < 6 for r in rows):
        raise ValueError(f"{where}.wrench_rows: must be a list of row indices in 0..5; got {rows!r:.60}")
    # Files written before the gravity_magnitude field: Earth's.
    g = float(read_field(d, "gravity_magnitude", where, (), default=GRAVITY))
    mass = float(read_field(d, "mass", where, ()))
    inertial = read_field(d, "inertial", where, (6,), default=np.zeros(6))  # absent: quasi-static
    return Scene(tuple(contacts), read_field(d, "gravity_body", where, (3,)), mass, tuple(rows), g, inertial)
