"""The view's sliders: scalar parameters of a scene, each a pure ``apply(scene, value) -> scene``.

Every scene gets the incline (a turn of gravity about the body's X), a turn of every foot about
its own normal, and the COM's offset along the body's X and Y. Scenes with Eq. 1 feet get
alpha*, scenes with a strength row (:data:`~gecko_jax.analyses.risk.STRENGTH_ROWS`) get F_max.
Any other scalar leaf is named as ``mass``, ``gravity_magnitude`` or ``CONTACT.FIELD[i]``
(``CONTACT.FIELD[i,j]`` for a row of ``A``), optionally with its range: ``foot1.p[3]=-6:-1``.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ...analyses.risk import STRENGTH_ROWS
from ...model.contact import DirectionalAdhesion
from ...model.scene import Scene
from ._cases import ViewError


class Parameter(NamedTuple):
    """One slider: ``apply(scene, value)`` gives the scene at ``value`` (in ``unit``), ``initial`` the file's."""

    name: str
    unit: str
    initial: float
    lo: float
    hi: float
    step: float
    apply: Callable


def _np(scene: Scene) -> Scene:
    """The scene with every array on the host (numpy): the sliders edit it there."""
    import jax

    return jax.tree_util.tree_map(lambda x: np.asarray(x, float), scene)


def incline(scene) -> Parameter:
    """The incline theta (deg) of gravity ``(g_x, -r sin theta, -r cos theta)``, ``g_x`` kept."""
    g = np.asarray(scene.gravity, float)
    r = float(np.hypot(g[1], g[2]))
    theta = float(np.rad2deg(np.arctan2(-g[1], -g[2]))) if r > 1e-12 else 0.0

    def apply(s, value):
        t = np.deg2rad(value)
        return s.replace(gravity=np.array([g[0], -r * np.sin(t), -r * np.cos(t)]))

    return Parameter("incline", "deg", round(theta, 6), min(0.0, theta), max(180.0, theta), 1.0, apply)


def _turn_about_normal(R, deg):
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def foot_turn(scene, contact: str | None = None) -> Parameter:
    """Every foot's (or one contact's) frame turned about its own normal N by ``value`` deg (0: the file's)."""
    names = [c.name for c in scene.contacts]
    if contact is not None and contact not in names:
        raise ViewError(f"no contact {contact!r}; the scene's contacts: {names}")
    turned = [c.name == contact if contact else c.name != "tail" for c in scene.contacts]

    def apply(s, value):
        cs = tuple(
            c.replace(rotation=_turn_about_normal(np.asarray(c.rotation, float), value)) if t else c
            for c, t in zip(s.contacts, turned, strict=True)
        )
        return s.replace(contacts=cs)

    label = f"turn {contact}" if contact else "turn feet"
    return Parameter(label, "deg", 0.0, -180.0, 180.0, 5.0, apply)


def com_offset(scene, axis: int) -> Parameter:
    """The COM moved by ``value`` m along the body's X (0) or Y (1): every contact moves by ``-value``."""
    X = np.array([np.asarray(c.position, float) for c in scene.contacts])
    span = float(np.max(np.ptp(X[:, :2], axis=0))) or 0.2
    e = np.eye(3)[axis]

    def apply(s, value):
        return s.replace(
            contacts=tuple(c.replace(position=np.asarray(c.position, float) - value * e) for c in s.contacts)
        )

    half = round(0.6 * span, 3)
    return Parameter(f"COM {'xy'[axis]}", "m", 0.0, -half, half, round(half / 60, 4) or 0.001, apply)


def _adhesion_of(contact) -> DirectionalAdhesion | None:
    """The Eq. 1 model whose rows are this contact's (``None`` if they are not Eq. 1's)."""
    if contact.model != "directional_adhesion":
        return None
    A, p = np.asarray(contact.A, float), np.asarray(contact.p, float)
    if len(A) not in (4, 5) or abs(A[2, 0]) < 1e-12:
        return None
    fn_max = float(-p[4]) if len(A) == 5 else None
    adh = DirectionalAdhesion(1.0 / A[2, 0], float(np.rad2deg(np.arctan(A[1, 1]))), float(-p[3]), fn_max)
    A2, p2 = adh.rows(xp=np)
    return adh if np.allclose(A2, A) and np.allclose(p2, p) else None


def alpha(scene) -> Parameter | None:
    """alpha* (deg, Eq. 1) of every directional-adhesion foot; ``None`` without one."""
    models = [_adhesion_of(c) for c in scene.contacts]
    first = next((m for m in models if m is not None), None)
    if first is None:
        return None

    def apply(s, value):
        cs = []
        for c, m in zip(s.contacts, models, strict=True):
            if m is not None:
                A, p = m.replace(alpha_deg=value).rows(xp=np)
                c = c.replace(A=A, p=p)
            cs.append(c)
        return s.replace(contacts=tuple(cs))

    return Parameter("alpha*", "deg", float(first.alpha_deg), 1.0, 80.0, 1.0, apply)


def f_max(scene) -> Parameter | None:
    """The strength F_max (N) of every contact with a strength row; ``None`` without one."""
    rows = [
        STRENGTH_ROWS[c.model][0] if c.model in STRENGTH_ROWS and c.n_rows > STRENGTH_ROWS[c.model][0] else None
        for c in scene.contacts
    ]
    first = next((i for i, r in enumerate(rows) if r is not None), None)
    if first is None:
        return None
    initial = float(-np.asarray(scene.contacts[first].p, float)[rows[first]])

    def apply(s, value):
        cs = []
        for c, r in zip(s.contacts, rows, strict=True):
            if r is not None:
                p = np.array(c.p, float)
                p[r] = -value
                c = c.replace(p=p)
            cs.append(c)
        return s.replace(contacts=tuple(cs))

    return Parameter("F_max", "N", initial, 0.05, max(3.0 * initial, 1.0), 0.05, apply)


_LEAF = re.compile(r"^(?P<contact>[^.\[\]=]+)\.(?P<field>position|p|A)\[(?P<i>\d+)(?:,\s*(?P<j>\d+))?\]$")


def leaf(scene, spec: str) -> Parameter:
    """A scalar leaf named by ``spec``: ``mass``, ``gravity_magnitude`` or ``CONTACT.FIELD[i]`` (``A[i,j]``),
    with an optional range ``=lo:hi`` in the leaf's units.

    Raises:
        ViewError: naming the spec for an unknown contact, field or index, or a bad range.
    """
    scene = _np(scene)
    name, _, rng = spec.partition("=")
    name = name.strip()
    if name in ("mass", "gravity_magnitude"):
        x0 = float(np.asarray(getattr(scene, name), float))
        unit = "kg" if name == "mass" else "m/s^2"
        lo, hi = _range(spec, rng, 0.1 * x0, 3.0 * x0)
        if lo <= 0:
            raise ViewError(f"--param {spec}: {name} must stay > 0; give a range lo:hi with lo > 0")

        def apply_scene(s, value):
            return s.replace(**{name: np.asarray(value, float)})

        return Parameter(name, unit, x0, lo, hi, (hi - lo) / 100, apply_scene)
    m = _LEAF.match(name)
    if m is None:
        raise ViewError(
            f"--param {spec!r}: name 'mass', 'gravity_magnitude' or CONTACT.FIELD[i] with FIELD position, p or A "
            "(A[i,j]), e.g. foot1.p[3]=-6:-1"
        )
    names = [c.name for c in scene.contacts]
    if m["contact"] not in names:
        raise ViewError(f"--param {spec!r}: no contact {m['contact']!r}; the scene's contacts: {names}")
    j = names.index(m["contact"])
    field = m["field"]
    x = np.asarray(getattr(scene.contacts[j], field), float)
    index = (int(m["i"]),) if m["j"] is None else (int(m["i"]), int(m["j"]))
    if len(index) != x.ndim or any(k >= n for k, n in zip(index, x.shape, strict=True)):
        raise ViewError(
            f"--param {spec!r}: {m['contact']}.{field} has shape {x.shape}; index {list(index)} is outside it"
        )
    x0 = float(x[index])
    span = max(abs(x0), 0.05 if field == "position" else 1.0)
    lo, hi = _range(spec, rng, x0 - span, x0 + span)
    unit = "m" if field == "position" else "N" if field == "p" else ""

    def apply(s, value):
        c = s.contacts[j]
        y = np.array(getattr(c, field), float)
        y[index] = value
        cs = list(s.contacts)
        cs[j] = dataclasses.replace(c, **{field: y})
        return s.replace(contacts=tuple(cs))

    return Parameter(name, unit, x0, lo, hi, (hi - lo) / 100, apply)


def _range(spec, rng, lo, hi):
    if not rng:
        return float(min(lo, hi)), float(max(lo, hi))
    try:
        a, b = (float(v) for v in rng.split(":"))
    except ValueError:
        raise ViewError(f"--param {spec!r}: a range is lo:hi (two numbers); got {rng!r}") from None
    if not (np.isfinite(a) and np.isfinite(b) and a < b):
        raise ViewError(f"--param {spec!r}: a range needs finite lo < hi; got {a}:{b}")
    return a, b


def defaults(scene) -> tuple[Parameter, ...]:
    """The sliders every view gets for ``scene`` (those that apply to it)."""
    s = _np(scene)
    out = [incline(s), foot_turn(s), com_offset(s, 0), com_offset(s, 1), alpha(s), f_max(s)]
    return tuple(p for p in out if p is not None)


def apply_all(scene: Scene, params, values) -> Scene:
    """``scene`` with every parameter at its value (in order)."""
    s = _np(scene)
    for par, v in zip(params, values, strict=True):
        s = par.apply(s, float(v))
    return s
