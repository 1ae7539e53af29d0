"""Robot geometry: contact positions in the body frame and the robot's mass.

Body frame (see ``docs/model.md``): origin at the centre of mass, X lateral,
Y fore-aft (up-slope, towards the head), Z the surface normal pointing away
from the surface. Contacts lie on the surface at z = -h. Units: m, kg.
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping, Sequence

import jax
import numpy as np

from .._typing import Leaf
from ..numerics.pytree import as_leaf, pytree_dataclass

__all__ = [
    "Robot",
    "AngleMap",
    "stickybot",
    "stickybot_angles",
    "shift_com",
    "support_polygon",
    "inside_polygon",
    "STICKYBOT_FOOT_POSITIONS",
]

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


@pytree_dataclass(meta=("tail_formulation",))
class Robot:
    """A clinging robot: point contacts (feet and an optional tail) and a mass.

    Attributes:
        foot_positions: ``(feet, 3)`` array, contact points of the feet in
            the body frame, m. At least 3 feet.
        mass: scalar, kg, > 0.
        tail_position: ``(3,)`` array or ``None``. The tail is a
            frictionless contact that carries a normal force only (F_N >= 0).
        tail_formulation: static. ``"row"`` (default): the tail's
            ``F_N >= 0`` is a margin row, as in the paper's numbers;
            ``"support"``: a hard row outside the margin (the tail must only
            push; its distance to lifting off does not count).
    """

    foot_positions: Leaf
    mass: Leaf
    tail_position: Leaf | None = None
    tail_formulation: str = "row"

    def __post_init__(self):
        if self.tail_formulation not in ("row", "support"):
            raise ValueError(
                f"tail_formulation must be 'row' (a margin row) or 'support' (a hard row); "
                f"got {self.tail_formulation!r}"
            )
        object.__setattr__(self, "foot_positions", as_leaf(self.foot_positions))
        object.__setattr__(self, "mass", as_leaf(self.mass))
        object.__setattr__(self, "tail_position", as_leaf(self.tail_position))

    @property
    def n_feet(self) -> int:
        return int(np.shape(self.foot_positions)[-2])

    @property
    def has_tail(self) -> bool:
        return self.tail_position is not None

    def replace(self, **changes) -> Robot:
        return dataclasses.replace(self, **changes)


def stickybot(**overrides) -> Robot:
    """StickyBot's Table I geometry: 0.45 kg, four feet and a tail.

    Any field of :class:`Robot` can be overridden, e.g. ``stickybot(tail_position=None)``
    for the robot without its tail.
    """
    fields: dict[str, typing.Any] = dict(
        foot_positions=STICKYBOT_FOOT_POSITIONS.copy(),
        mass=STICKYBOT_MASS,
        tail_position=STICKYBOT_TAIL_POSITION.copy(),
        tail_formulation="row",
    )
    unknown = set(overrides) - set(fields)
    if unknown:
        raise TypeError(f"stickybot() got unknown fields {sorted(unknown)}; accepted: {sorted(fields)}")
    fields.update(overrides)
    return Robot(**fields)


def stickybot_angles(front_deg, rear_deg):
    """Foot-angle vector (phi_1..phi_4) in degrees for StickyBot's symmetric pairs.

    A front angle f gives phi_2 = f, phi_1 = -f; a rear angle r gives
    phi_3 = r, phi_4 = -r (docs/model.md). Broadcasts: output shape ``(..., 4)``.
    Works on numpy and JAX arrays: numpy in, numpy out (no compilation);
    a JAX array or tracer in, a JAX array out.
    """
    import jax.numpy as jnp

    xp = jnp if isinstance(front_deg, jax.Array) or isinstance(rear_deg, jax.Array) else np
    f, r = xp.broadcast_arrays(xp.asarray(front_deg), xp.asarray(rear_deg))
    return xp.stack([-f, f, r, -r], axis=-1)


def shift_com(robot: Robot, dx, dy) -> Robot:
    """The robot with its centre of mass moved by ``(dx, dy)`` (m, body frame) over the same contacts.

    The body frame's origin is the COM, so every contact (feet and tail)
    moves by ``(-dx, -dy, 0)``. Broadcasts over arrays of ``dx``/``dy``
    (leading batch axes on the positions).
    """
    import jax.numpy as jnp

    d = jnp.stack(jnp.broadcast_arrays(jnp.asarray(dx), jnp.asarray(dy), jnp.zeros_like(jnp.asarray(dx))), -1)
    fp = jnp.asarray(robot.foot_positions) - d[..., None, :]
    tp = None if robot.tail_position is None else jnp.asarray(robot.tail_position) - d
    return Robot(fp, robot.mass, tp, robot.tail_formulation)


#: Names a degree of freedom of an :class:`AngleMap` may not take: they are grid axes of their own.
RESERVED_AXIS_NAMES = (
    "incline_deg",
    "com_dx",
    "com_dy",
    "mass",
    "mu",
    "alpha_deg",
    "f_max",
    "tail",
    "lateral_internal",
)


@dataclasses.dataclass(frozen=True)
class AngleMap:
    """An angle parameterization: foot angles (deg) from named degrees of freedom.

    Foot ``i`` driven by DOF ``j`` has ``phi_i = offset_i + sign_i * q_j``; an
    undriven foot stays at ``phi_i = offset_i``. A DOF may drive several
    feet (StickyBot's mirrored pairs: ``front`` gives ``phi_2 = f``,
    ``phi_1 = -f``); each foot follows at most one DOF.

    Attributes (static Python values, hashable):
        names: DOF names, e.g. ``("front", "rear")``.
        dof_of_foot: per foot, the index into ``names`` or -1 (fixed).
        signs: per foot, +1 or -1 (ignored for a fixed foot).
        offsets_deg: per foot, degrees.
        defaults_deg: per DOF, the value (deg) used where a grid does not vary it.
    """

    names: tuple
    dof_of_foot: tuple
    signs: tuple
    offsets_deg: tuple
    defaults_deg: tuple

    def __post_init__(self):
        n = len(self.dof_of_foot)
        for k in ("names", "dof_of_foot", "signs", "offsets_deg", "defaults_deg"):
            object.__setattr__(self, k, tuple(getattr(self, k)))
        if not all(isinstance(s, str) and s.isidentifier() for s in self.names):
            raise ValueError(f"names must be identifiers (letters, digits, _); got {list(self.names)}")
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"names must be distinct; got {list(self.names)}")
        clash = sorted(set(self.names) & set(RESERVED_AXIS_NAMES))
        if clash:
            raise ValueError(f"names {clash} are reserved for other grid axes ({', '.join(RESERVED_AXIS_NAMES)})")
        if len(self.signs) != n or len(self.offsets_deg) != n:
            raise ValueError(
                f"signs and offsets_deg need one entry per foot ({n}); got {len(self.signs)} and "
                f"{len(self.offsets_deg)}"
            )
        if len(self.defaults_deg) != len(self.names):
            raise ValueError(f"defaults_deg needs one value per DOF ({len(self.names)}); got {len(self.defaults_deg)}")
        for i, j in enumerate(self.dof_of_foot):
            if not (isinstance(j, (int, np.integer)) and -1 <= j < len(self.names)):
                raise ValueError(
                    f"dof_of_foot[{i}] must be -1 (fixed) or a DOF index in [0, {len(self.names)}); got {j}"
                )
            if j >= 0 and self.signs[i] not in (1, -1):
                raise ValueError(f"signs[{i}] must be +1 or -1; got {self.signs[i]}")
        for k in ("offsets_deg", "defaults_deg"):
            v = np.asarray(getattr(self, k), dtype=float)
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{k} must be finite degrees; got {v.tolist()}")

    @property
    def n_feet(self) -> int:
        return len(self.dof_of_foot)

    @classmethod
    def from_dofs(cls, n_feet: int, dofs: Mapping[str, Sequence], offsets_deg=None, defaults_deg=None) -> AngleMap:
        """From ``{name: [(foot, sign), ...]}`` (0-based feet); feet named by no DOF stay at their offset."""
        owner, signs = [-1] * n_feet, [1] * n_feet
        for j, (name, feet) in enumerate(dofs.items()):
            if len(feet) == 0:
                raise ValueError(f"DOF {name!r} drives no foot")
            for entry in feet:
                foot, sign = int(entry[0]), entry[1]
                if not 0 <= foot < n_feet:
                    raise ValueError(f"DOF {name!r} names foot {foot}; the robot's feet are 0..{n_feet - 1}")
                if owner[foot] >= 0:
                    raise ValueError(f"foot {foot} is driven by two DOFs ({list(dofs)[owner[foot]]!r} and {name!r})")
                owner[foot], signs[foot] = j, sign
        defaults = defaults_deg if defaults_deg is not None else [0.0] * len(dofs)
        if isinstance(defaults, Mapping):
            defaults = [float(defaults.get(k, 0.0)) for k in dofs]
        return cls(
            tuple(dofs),
            tuple(owner),
            tuple(signs),
            tuple(float(o) for o in (offsets_deg if offsets_deg is not None else [0.0] * n_feet)),
            tuple(float(d) for d in defaults),
        )

    @classmethod
    def free(cls, n_feet: int) -> AngleMap:
        """Every foot its own DOF, ``phi_1 .. phi_n`` (1-based, as the paper numbers feet)."""
        return cls.from_dofs(n_feet, {f"phi_{i + 1}": [(i, 1)] for i in range(n_feet)})

    @classmethod
    def stickybot(cls) -> AngleMap:
        """StickyBot's mirrored pairs (docs/model.md): ``phi = (-front, front, rear, -rear)``."""
        return cls.from_dofs(4, {"front": [(1, 1), (0, -1)], "rear": [(2, 1), (3, -1)]})

    def check_robot(self, robot: Robot) -> None:
        if self.n_feet != robot.n_feet:
            raise ValueError(f"angle map covers {self.n_feet} feet but the robot has {robot.n_feet}")

    def angles(self, values: Mapping | None = None):
        """Foot angles ``(..., n_feet)`` in degrees (numpy) from DOF values (deg), broadcast together.

        DOFs missing from ``values`` take their default; an unknown name is an error.
        """
        values = dict(values or {})
        unknown = sorted(set(values) - set(self.names))
        if unknown:
            raise ValueError(f"unknown angle DOFs {unknown}; this map has {list(self.names)}")
        vals = [np.asarray(values.get(k, d), dtype=float) for k, d in zip(self.names, self.defaults_deg, strict=False)]
        shape = np.broadcast_shapes(*[v.shape for v in vals]) if vals else ()
        vals = [np.broadcast_to(v, shape) for v in vals]
        cols = []
        for j, s, off in zip(self.dof_of_foot, self.signs, self.offsets_deg, strict=False):
            if j < 0:
                cols.append(np.full(shape, off))
                continue
            # Negation, not multiplication, and no zero offset added: the
            # result is bit-identical to stickybot_angles (sign of zero included).
            col = vals[j] if s > 0 else -vals[j]
            cols.append(col + off if off != 0.0 else col)
        return np.stack(cols, -1)


def support_polygon(robot: Robot):
    """The classic flat-ground support polygon: the convex hull of the contacts (feet and tail) in x-y.

    Returns ``(vertices (v, 2) m, counter-clockwise; equations (v, 3))`` with
    ``equations @ (x, y, 1) <= 0`` inside (scipy's Qhull).
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(robot.foot_positions, float)[:, :2]
    if robot.tail_position is not None:
        pts = np.vstack([pts, np.asarray(robot.tail_position, float)[:2]])
    hull = ConvexHull(pts)
    return pts[hull.vertices], hull.equations


def inside_polygon(xy, equations, tol: float = 0.0):
    """``(...)`` bool: points ``xy (..., 2)`` (m) inside a :func:`support_polygon` by at least ``tol`` m."""
    xy = np.asarray(xy, float)
    d = xy @ equations[:, :2].T + equations[:, 2]
    return np.all(d <= -tol, axis=-1)
