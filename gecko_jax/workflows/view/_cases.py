"""The cases of the project's data files, as scenes to view.

Any file of ``{"cases": [...]}`` whose cases hold the terrain files' scene fields (at the case's
top level, as ``terrain.json`` writes them, or under ``scene``: ``region.json``,
``capacity.json``, ``actuation.json``, ``risk.json``, ``contingency.json``), and the climbing
step's ``fig11.json`` (``{"samples": [...]}``: each sample's scene rebuilt from its robot, feet
and load, one series per case and strategy, stepped through in time).
"""

from __future__ import annotations

import json
import os
from typing import Any, NamedTuple

import numpy as np

from ...model import scene as sc
from ...model.contact import DirectionalAdhesion


class ViewError(ValueError):
    """A file, case or option the view cannot take; its message names it."""


class ViewCase(NamedTuple):
    """One scene to view, with what its file says of it.

    ``series``: the cases stepped through together (a climbing step's samples, in time order),
    ``t`` the time of this one (s; ``nan`` outside a series). ``forces (n, 3)``: contact-frame
    forces the file holds (N), or ``None``. ``answer``: the file's scalar results (margin,
    gap_bound, value, converged, ...). ``region``: ``(plane (2, 3), inner (P, 2), outer (Q, 2))``.
    ``load``: ``(point (3,), direction (3,), value N)``. ``region_query``: the file's region
    question ``{"plane", "box", "floor"}``, so that the view can refine the region again for a
    changed scene.
    """

    name: str
    scene: Any
    forces: np.ndarray | None = None
    answer: dict | None = None
    region: tuple | None = None
    load: tuple | None = None
    series: str = ""
    t: float = float("nan")
    region_query: dict | None = None


# The scalar fields of a case that the view prints.
_ANSWER = ("margin", "gap_bound", "value", "converged", "status", "floor", "kind", "p_committed", "p_adaptive")


def load_file(path: str) -> dict:
    """A data file's JSON, or a :class:`ViewError` naming the file."""
    if not os.path.isfile(path):
        raise ViewError(f"{path}: no such file")
    try:
        with open(path) as fh:
            data = json.load(fh)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ViewError(f"{path}: not a JSON data file ({err})") from None
    if not isinstance(data, dict):
        raise ViewError(f"{path}: a data file is a JSON object with 'cases' or 'samples'; got {type(data).__name__}")
    return data


def cases_of(data: dict, source: str = "data") -> tuple[ViewCase, ...]:
    """Every case of a data file's JSON that holds a scene, in file order.

    Raises:
        ViewError: for a file without scenes, and for a case whose scene lacks a field or has one of
            the wrong type (naming the case and the field).
    """
    if "samples" in data and isinstance(data["samples"], list):
        return _step_cases(data["samples"], source)
    cases = data.get("cases")
    if not isinstance(cases, list):
        raise ViewError(f"{source}: holds no scenes (no 'cases' list, no climbing-step 'samples'); keys {sorted(data)}")
    out = []
    for i, c in enumerate(cases):
        if not isinstance(c, dict):
            raise ViewError(f"{source}: case {i} is not a mapping")
        name = str(c.get("name", f"case{i}"))
        if isinstance(c.get("points"), list):  # a path of motion.json: one series, stepped along s
            out += _path_cases(c, name, source)
            continue
        fields = c["scene"] if "scene" in c else c if "contacts" in c else None
        if fields is None:
            continue
        try:
            scene = sc.scene_from_dict(fields, where=f"{source}: case {name!r}")
        except ValueError as err:
            raise ViewError(str(err)) from None
        region = _region(c, name, source)
        query = dict(plane=region[0], box=c.get("box"), floor=float(c.get("floor", 0.0))) if region else None
        out.append(
            ViewCase(name, scene, _forces(c, fields, scene), _answer(c), region, _load(c, scene), region_query=query)
        )
    if not out:
        raise ViewError(f"{source}: holds no scenes (no case has 'contacts' or a 'scene')")
    return tuple(out)


def load_cases(path: str) -> tuple[ViewCase, ...]:
    """The cases of a data file (:func:`cases_of` of :func:`load_file`)."""
    return cases_of(load_file(path), path)


def pick(cases, name: str) -> ViewCase:
    """The case called ``name`` (or the first of the series ``name``); a :class:`ViewError` lists the known ones."""
    for c in cases:
        if c.name == name or c.series == name:
            return c
    known = sorted({c.series or c.name for c in cases})
    shown = ", ".join(known[:40]) + (f", ... ({len(known)} in all)" if len(known) > 40 else "")
    raise ViewError(f"no case {name!r}; the known cases: {shown}")


def _answer(c: dict) -> dict:
    return {k: c[k] for k in _ANSWER if isinstance(c.get(k), (int, float, bool, str)) and c.get(k) is not None}


def _forces(c: dict, fields: dict, scene) -> np.ndarray | None:
    per_contact = [x.get("force") for x in fields["contacts"]]
    if all(f is not None for f in per_contact):
        return np.asarray(per_contact, float).reshape(scene.n_contacts, 3)
    committed = c.get("forces_committed")
    if committed is not None and np.shape(committed) == (scene.n_contacts, 3):
        return np.asarray(committed, float)
    return None


def _region(c: dict, name: str, source: str):
    if not all(k in c for k in ("plane", "inner", "outer")):
        return None
    try:
        plane = np.asarray(c["plane"], float).reshape(2, 3)
        inner = np.asarray(c["inner"], float).reshape(-1, 2)
        outer = np.asarray(c["outer"], float).reshape(-1, 2)
    except (TypeError, ValueError):
        raise ViewError(f"{source}: case {name!r}: plane (2, 3), inner and outer ((P, 2) polygons) expected") from None
    return plane, inner, outer


def _load(c: dict, scene):
    kind, value = c.get("kind"), c.get("value")
    if kind not in ("force", "payload", "acceleration") or not isinstance(value, (int, float)):
        return None
    g = np.asarray(scene.gravity, float)
    if kind == "force":
        return np.asarray(c["point"], float), np.asarray(c["direction"], float), float(value)
    if kind == "payload":  # value kg at the point: its weight along gravity
        return np.asarray(c["point"], float), g, float(value) * float(scene.gravity_magnitude)
    # Acceleration (m/s^2) along the direction: the contacts supply m a more, drawn at the COM.
    return np.zeros(3), np.asarray(c["direction"], float), float(value) * float(scene.mass)


def _path_cases(c: dict, name: str, source: str) -> list:
    """A motion path's grid points: each point's scene with the wrench its body state asks for
    (``m a``, ``I alpha + omega x I omega``), the point's margin as the file gives it."""
    out = []
    try:
        J, mass = np.asarray(c["inertia"], float).reshape(3, 3), float(c["mass"])
        for k, pt in enumerate(c["points"]):
            scene = sc.scene_from_dict(pt["scene"], where=f"{source}: case {name!r} point {k}")
            w = np.asarray(pt["omega"], float)
            wrench = np.concatenate(
                [mass * np.asarray(pt["a"], float), J @ np.asarray(pt["alpha"], float) + np.cross(w, J @ w)]
            )
            answer = {"s": c["s"][k], "sdot": c["sdot"][k], "margin": pt.get("margin")}
            out.append(
                ViewCase(f"{name}_{k}", scene.replace(inertial=wrench), None, answer, series=name, t=float(c["s"][k]))
            )
    except (KeyError, TypeError, ValueError) as err:
        raise ViewError(f"{source}: case {name!r}: {err}") from None
    return out


def _step_cases(samples: list, source: str) -> tuple[ViewCase, ...]:
    """The climbing step's samples: each the scene of its attached feet and tail, its contacts
    supplying the body's ``m a`` too (the scene's ``inertial`` wrench), with the step's own forces
    and margin."""
    from ...model.robot import Robot

    out = []
    for i, s in enumerate(samples):
        series = f"{s.get('case', 'step')}_{s.get('strategy', '')}".rstrip("_")
        name = f"{series}_{i}"
        try:
            att = np.asarray(s["attached"], bool)
            tail = s.get("tail_position")
            robot = Robot(np.asarray(s["foot_positions"], float), float(s["mass"]), tail)
            adh = DirectionalAdhesion(float(s["mu"]), float(s["alpha_deg"]), float(s["f_max"]))
            full = sc.from_robot(
                robot,
                adh,
                float(s["incline_deg"]),
                np.asarray(s["foot_angles_deg"], float),
                lateral_internal=bool(s["lateral_internal"]),
            )
            ff = np.asarray(s["forces_foot"], float)
            a = np.asarray(s["com_accel"], float)
        except (KeyError, TypeError, ValueError) as err:
            raise ViewError(f"{source}: sample {i} ({series}): {type(err).__name__}: {err}") from None
        keep = list(att) + [True] * (full.n_contacts - len(att))
        forces = [ff[j] for j in range(len(att)) if att[j]]
        if tail is not None:
            forces.append(np.array([0.0, 0.0, float(s.get("tail_force") or 0.0)]))
        scene = full.replace(
            contacts=tuple(c for c, k in zip(full.contacts, keep, strict=True) if k),
            inertial=np.concatenate([float(s["mass"]) * a, np.zeros(3)]),  # the body's m a (body frame)
        )
        answer = {k: s[k] for k in ("margin", "converged", "effort") if s.get(k) is not None}
        answer["t"] = float(s["t"])
        answer["modes"] = " ".join(str(m) for m in s.get("mode", []))
        out.append(ViewCase(name, scene, np.asarray(forces, float), answer, series=series, t=float(s["t"])))
    if not out:
        raise ViewError(f"{source}: holds no scenes (an empty 'samples' list)")
    return tuple(out)
