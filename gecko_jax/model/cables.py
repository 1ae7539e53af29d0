"""Cable contacts: a tether from a point of the body to an anchor, that can only pull.

A cable carries one unknown, its tension ``t`` (N), along the unit direction from its body
point to its anchor: a one-column force basis (the contact frame's N axis is that direction).
Its rows, in the contact frame over ``(F_L, F_T, F_N)``::

    F_N           >= 0        a cable cannot push
    t_max - F_N   >= 0        the winch's (or the cable's) largest tension
    strength - F_N >= 0       (optional) the grasp's pull-out strength: the row that carries a
                              random strength (``p_std``) in :mod:`gecko_jax.analyses.risk`

ReachBot (Stanford ASL; Newdick et al., "Motion Planning for a Climbing Robot with Stochastic
Grasps", ICRA 2023; code ``StanfordASL/reachbot_manipulation``) holds on with such cables and
plans its tensions with the probability that every grasp holds: :func:`reachbot_scene` is its
tension-planner case.
"""

from __future__ import annotations

import numpy as np

from .scene import Contact, Scene, frame_from_normal

__all__ = ["CABLE_MODEL", "cable_contact", "reachbot_scene"]

#: The ``model`` name of a cable contact in scene files.
CABLE_MODEL = "cable"


def cable_contact(position, anchor, t_max: float, *, strength: float | None = None, name: str = "cable") -> Contact:
    """A cable from ``position`` (body frame, m, relative to the COM) to ``anchor`` (body frame, m).

    Args:
        t_max: the largest tension, N, > 0 (a hard row).
        strength: the grasp's mean pull-out strength, N, > 0, as a third row (a margin row that
            :func:`gecko_jax.analyses.risk.check_p_std` may make random); None: no such row.

    Raises:
        ValueError: for a cable of zero length, or ``t_max`` / ``strength`` not finite and > 0.
    """
    r = np.asarray(position, float)
    a = np.asarray(anchor, float)
    if r.shape != (3,) or a.shape != (3,):
        raise ValueError(f"cable {name!r}: position and anchor must be 3 numbers (m); got {r.shape}, {a.shape}")
    d = a - r
    length = float(np.linalg.norm(d))
    if not length > 1e-9:
        raise ValueError(f"cable {name!r}: its anchor must differ from its body point (length {length} m)")
    for field, v in (("t_max", t_max), ("strength", strength)):
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ValueError(f"cable {name!r}: {field} must be finite and > 0 N; got {v}")
    A = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]
    p = [0.0, -float(t_max)]
    if strength is not None:
        A.append([0.0, 0.0, -1.0])
        p.append(-float(strength))
    # The contact frame's N along the cable; T (unused: the force has no tangential part) along any
    # axis not parallel to it.
    helper = [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 * length else [0.0, 1.0, 0.0]
    return Contact(
        r,
        np.asarray(frame_from_normal(d, helper), float),
        np.asarray(A),
        np.asarray(p),
        np.array([[0.0], [0.0], [1.0]]),
        (True, False, True)[: len(p)],  # the tension bound is hard; the others count in the margin
        "contact",
        name,
        CABLE_MODEL,
    )


def reachbot_scene(
    *,
    body_side: float = 1.0,
    anchor_side: float = 3.0,
    mass: float = 10.4,
    gravity_magnitude: float = 3.71,
    t_max: float = 30.0,
    strength: float = 30.0,
) -> Scene:
    """ReachBot's tension-planner case (``reachbot_manipulation/optimization/tension_planner.py``):
    a cube body of side ``body_side`` (m) with a cable at each corner, each to the matching corner of a
    cube of side ``anchor_side`` (m) about the same centre, on Mars (3.71 m/s^2 along -Z), 10.4 kg.

    Every cable is radial (it points through the COM), so the cables carry no moment: the scene keeps
    the three force rows of equilibrium only (``wrench_rows = (0, 1, 2)``). The strength row's mean is
    ``strength``; the tension bound ``t_max`` is hard, as in the planner.
    """
    signs = np.array([[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)])
    contacts = tuple(
        cable_contact(0.5 * body_side * s, 0.5 * anchor_side * s, t_max, strength=strength, name=f"cable{i + 1}")
        for i, s in enumerate(signs)
    )
    return Scene(contacts, np.array([0.0, 0.0, -1.0]), float(mass), (0, 1, 2), float(gravity_magnitude))
