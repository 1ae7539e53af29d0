"""What the 3D view draws, as plain arrays: one :class:`Drawing` per scene, for any backend.

Everything here is numpy on one unbatched scene, in the body frame (m), with forces drawn at
``scale`` m per N from their contact. Surfaces are not part of a scene (a scene holds contacts
only), so they are inferred from the contacts: contacts that share a supporting plane get one
planar patch, three or more whose normals are all perpendicular to one axis and lie on one
cylinder get that cylinder (a pole), any other contact a small facet of its own (rough rock).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.optimize import linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from ...model.scene import Scene

#: RGB (0-1) of what the view draws.
COLORS = dict(
    surface=(0.62, 0.64, 0.68),
    body=(0.25, 0.35, 0.55),
    leg=(0.3, 0.3, 0.3),
    polytope=(0.35, 0.55, 0.85),
    binding_contact=(0.95, 0.55, 0.1),
    binding_row=(0.85, 0.1, 0.1),
    gravity=(0.1, 0.1, 0.1),
    load=(0.55, 0.15, 0.7),
    region_inner=(0.2, 0.7, 0.3),
    region_outer=(0.1, 0.45, 0.15),
)

# A vertex lies on a row's plane within this (N): the polytope's vertices come from Qhull's
# intersection, exact to a few ulps of the clip scale.
_ON_FACE = 1e-7


class Mesh(NamedTuple):
    """Triangles: ``vertices (V, 3)`` body frame, m; ``faces (F, 3)`` vertex indices."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple
    opacity: float = 1.0


class Arrow(NamedTuple):
    """An arrow from ``start`` to ``end`` (body frame, m); ``value`` what it stands for (N)."""

    name: str
    start: np.ndarray
    end: np.ndarray
    color: tuple
    value: float = float("nan")


class Polyline(NamedTuple):
    """Points ``(P, 3)`` body frame, m, joined in order (and back to the first if ``closed``)."""

    name: str
    points: np.ndarray
    color: tuple
    closed: bool = False


class Frame(NamedTuple):
    """A contact's frame: origin ``position (3,)`` and axes ``rotation (3, 3)`` (columns L, T, N), body frame."""

    name: str
    position: np.ndarray
    rotation: np.ndarray


class Polytope(NamedTuple):
    """A contact's admissible forces ``{f : A f >= p}``, clipped to ``|u_i| <= clip`` (N) in its force basis.

    ``vertices (V, 3)``: contact frame, N. ``faces (F, 3)``: triangles (a segment or a polygon
    when the basis has one or two columns: then ``faces`` triangulates the polygon, or is empty).
    ``face_rows (F,)``: the limit row each triangle lies on, ``-1`` for the clip box.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_rows: np.ndarray
    clip: float


class Binding(NamedTuple):
    """The margin row nearest its limit: contact index and name, row index, its distance (N)."""

    contact: int
    name: str
    row: int
    distance: float


class Drawing(NamedTuple):
    """Everything the view shows of one scene.

    ``world_from_body (3, 3)`` turns the body frame so that gravity points down (-Z) on
    screen; ``scale`` is m per N of every force arrow and polytope; ``text`` the lines of the
    answer (margin, bracket, flags, binding row).
    """

    meshes: tuple
    arrows: tuple
    lines: tuple
    frames: tuple
    text: tuple
    world_from_body: np.ndarray
    scale: float
    binding: Binding | None


def row_distances(A, p, force) -> np.ndarray:
    """``(k,)`` each row's distance from its limit, ``(a_i . f - p_i) / ||a_i||`` (N), for a contact-frame force."""
    A = np.asarray(A, float)
    return (A @ np.asarray(force, float) - np.asarray(p, float)) / np.linalg.norm(A, axis=1)


def contact_distances(contact, wrench) -> np.ndarray:
    """``(k,)`` a contact's row distances (N) at its contact-frame force ``(3,)``, or force and moment
    ``(6,)``: a wrench contact's (a pad's) rows are over both, and already in N."""
    w = np.asarray(wrench, float)
    if contact.basis_frame == "wrench":
        if w.shape[-1] != 6:
            raise ValueError(
                f"contact {contact.name!r} is a pad: its rows read its moment too; give its force and moment (6,)"
            )
        return np.asarray(contact.A, float) @ w - np.asarray(contact.p, float)
    return row_distances(contact.A, contact.p, w[:3])


def binding_row(scene, forces) -> Binding:
    """The margin row with the least distance over every contact, at contact-frame ``forces (n, 3)`` (N)
    or ``(n, 6)`` (each contact's force and moment, N m: the scene has a pad)."""
    best = None
    for j, c in enumerate(scene.contacts):
        d = contact_distances(c, forces[j])
        for i, (di, counts) in enumerate(zip(d, c.margin_rows, strict=True)):
            if counts and (best is None or di < best.distance):
                best = Binding(j, c.name, i, float(di))
    if best is None:
        raise ValueError("the scene has no margin row")
    return best


def contact_basis(contact) -> np.ndarray:
    """``(3, q)`` the contact's force basis in its own frame (a body-frame basis turned by ``R^T``)."""
    B = np.asarray(contact.basis, float)
    return np.asarray(contact.rotation, float).T @ B if contact.basis_frame == "body" else B


def contact_polytope(A, p, basis=None, clip: float = 5.0) -> Polytope:
    """The admissible forces of rows ``A (k, 3) f >= p (k,)`` with ``f = basis (3, q) u``, ``|u_i| <= clip`` N.

    Raises:
        ValueError: for a non-positive ``clip``, or rows that no force within the clip satisfies.
    """
    A = np.asarray(A, float)
    p = np.asarray(p, float)
    B = np.eye(3) if basis is None else np.asarray(basis, float)
    if not np.isfinite(clip) or clip <= 0:
        raise ValueError(f"clip must be a force scale > 0 N; got {clip}")
    q = B.shape[1]
    Au = A @ B
    # Halfspaces G u <= h: the rows, then the clip box.
    G = np.vstack([-Au, np.eye(q), -np.eye(q)])
    h = np.concatenate([-p, np.full(2 * q, clip)])
    norms = np.linalg.norm(G, axis=1)
    keep = norms > 1e-12  # a row the basis cannot load (0 >= p, checked below) bounds nothing
    if np.any(~keep & (h < -1e-12)):
        raise ValueError("a row that the force basis cannot load is violated by every force")
    G, h, norms, rows = G[keep], h[keep], norms[keep], np.concatenate([np.arange(len(p)), -np.ones(2 * q, int)])[keep]
    # Chebyshev centre: an interior point for Qhull, and the test that the set is not empty.
    res = linprog(
        np.r_[np.zeros(q), -1.0],
        A_ub=np.c_[G, norms],
        b_ub=h,
        bounds=[(None, None)] * q + [(0, None)],
        method="highs",
    )
    if res.status != 0 or res.x[-1] <= 1e-9 * clip:
        raise ValueError(f"no force within |u| <= {clip} N satisfies the rows (or the set is flat)")
    centre = res.x[:q]
    if q == 1:
        lo = max((h[i] / G[i, 0] for i in range(len(h)) if G[i, 0] < 0), default=-clip)
        hi = min((h[i] / G[i, 0] for i in range(len(h)) if G[i, 0] > 0), default=clip)
        U = np.array([[lo], [hi]])
        return Polytope(U @ B.T, np.zeros((0, 3), int), np.zeros(0, int), clip)
    try:
        hs = HalfspaceIntersection(np.c_[G, -h], centre)
    except QhullError as err:  # pragma: no cover - the centre above is strictly inside
        raise ValueError(f"the rows' polytope could not be enumerated: {err}") from None
    U = _unique_rows(hs.intersections, 1e-9 * clip)
    if q == 2:
        hull = ConvexHull(U)
        ring = U[hull.vertices]  # counter-clockwise in u
        faces = np.array([[0, i, i + 1] for i in range(1, len(ring) - 1)], int)
        return Polytope(ring @ B.T, faces, np.full(len(faces), -1), clip)
    hull = ConvexHull(U)
    V = U @ B.T
    faces = _outward(hull.simplices, V, centre @ B.T)
    D = np.abs(U @ G.T - h) <= _ON_FACE * max(1.0, clip)  # (V, halfspaces): the vertex lies on it
    face_rows = np.full(len(faces), -1)
    for k, tri in enumerate(faces):
        real = [int(rows[i]) for i in np.flatnonzero(np.all(D[tri], axis=0)) if rows[i] >= 0]
        face_rows[k] = real[0] if real else -1
    return Polytope(V, faces, face_rows, clip)


def _unique_rows(X, tol):
    out: list = []
    for x in X:
        if all(np.max(np.abs(x - y)) > tol for y in out):
            out.append(x)
    return np.asarray(out)


def _outward(simplices, V, inside):
    """Triangles ordered so that their normals point away from ``inside``."""
    f = np.array(simplices, int)
    a, b, c = V[f[:, 0]], V[f[:, 1]], V[f[:, 2]]
    n = np.cross(b - a, c - a)
    flip = np.sum(n * (a - inside), axis=1) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return f


def world_from_body(gravity) -> np.ndarray:
    """``(3, 3)`` the rotation that takes the body-frame gravity direction to world -Z (the least turn)."""
    g = np.asarray(gravity, float)
    g = g / np.linalg.norm(g)
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(g, down)
    s, c = np.linalg.norm(axis), float(g @ down)
    if s < 1e-12:
        # Already down, or straight up (a ceiling): half a turn about the body's X.
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


# ----------------------------------------------------------------------------
# Surfaces from the contacts.


def _rect(name, centre, u, v, half_u, half_v, color, opacity=0.55):
    corners = np.array([centre + su * half_u * u + sv * half_v * v for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    return Mesh(name, corners, np.array([[0, 1, 2], [0, 2, 3]]), color, opacity)


def _tangent_axes(n):
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def _plane_groups(points, normals, angle_tol=1e-3, offset_tol=1e-3):
    groups: list = []
    for i, (x, n) in enumerate(zip(points, normals, strict=True)):
        for g in groups:
            n0, d0 = g["n"], g["d"]
            if n0 @ n > 1 - angle_tol and abs(n0 @ x - d0) < offset_tol:
                g["members"].append(i)
                break
        else:
            groups.append(dict(n=n, d=float(n @ x), members=[i]))
    return groups


def fit_cylinder(points, normals, tol=2e-3):
    """``(centre (3,), axis (3,), radius)`` of the cylinder that carries every point with its outward
    normal (``x_i = c + r n_i + t_i a``), or ``None`` where no cylinder fits within ``tol`` m."""
    P, N = np.asarray(points, float), np.asarray(normals, float)
    if len(P) < 3:
        return None
    _, sv, vt = np.linalg.svd(N)
    axis = vt[-1]
    if sv[-1] > 1e-3 * np.sqrt(len(N)) or sv[1] < 1e-2:  # normals not all perpendicular to one axis, or all parallel
        return None
    u, v = _tangent_axes(axis)
    # In the plane perpendicular to the axis: x_i = c + r n_i, linear in (c_u, c_v, r).
    M = np.zeros((2 * len(P), 3))
    rhs = np.zeros(2 * len(P))
    for i, (x, n) in enumerate(zip(P, N, strict=True)):
        M[2 * i] = [1, 0, n @ u]
        M[2 * i + 1] = [0, 1, n @ v]
        rhs[2 * i], rhs[2 * i + 1] = x @ u, x @ v
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if sol[2] <= 0 or np.max(np.abs(M @ sol - rhs)) > tol:
        return None
    centre = sol[0] * u + sol[1] * v
    return centre, axis, float(sol[2])


def _cylinder_mesh(name, centre, axis, radius, t0, t1, color, segments=40):
    u, v = _tangent_axes(axis)
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = radius * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)
    V = np.vstack([centre + t0 * axis + ring, centre + t1 * axis + ring])
    F = []
    for i in range(segments):
        j = (i + 1) % segments
        F += [[i, j, segments + j], [i, segments + j, segments + i]]
    return Mesh(name, V, np.array(F), color, 0.55)


def surfaces(scene, margin: float = 0.05) -> tuple:
    """The surfaces the contacts stand on (meshes, body frame): planes, a cylinder, or facets."""
    X = np.array([np.asarray(c.position, float) for c in scene.contacts])
    N = np.array([np.asarray(c.rotation, float)[:, 2] for c in scene.contacts])
    out = []
    # A pole first: every contact on one cylinder, or every one but the tail.
    on_cyl: list = []
    for members in (list(range(len(X))), [i for i, c in enumerate(scene.contacts) if c.name != "tail"]):
        if len(members) >= 3 and (cyl := fit_cylinder(X[members], N[members])) is not None:
            c, a, r = cyl
            t = (X[members] - c) @ a
            out.append(
                _cylinder_mesh("surface/cylinder", c, a, r, t.min() - margin, t.max() + margin, COLORS["surface"])
            )
            on_cyl = members
            break
    rest = [i for i in range(len(X)) if i not in on_cyl]
    groups = _plane_groups(X[rest], N[rest])
    for g in groups:
        g["members"] = [rest[i] for i in g["members"]]
    for k, g in enumerate(groups):
        n = g["n"]
        u, v = _tangent_axes(n)
        pts = X[g["members"]]
        cu, cv = pts @ u, pts @ v
        centre = g["d"] * n + 0.5 * (cu.min() + cu.max()) * u + 0.5 * (cv.min() + cv.max()) * v
        half_u = 0.5 * (cu.max() - cu.min()) + margin
        half_v = 0.5 * (cv.max() - cv.min()) + margin
        size = "plane" if len(g["members"]) > 1 else "facet"
        out.append(_rect(f"surface/{size}{k}", centre, u, v, half_u, half_v, COLORS["surface"]))
    return tuple(out)


# ----------------------------------------------------------------------------
# The whole drawing.


def _color_of(distance, best):
    """Red at the binding distance, through yellow, to green at ``best`` (N)."""
    import matplotlib

    t = 0.0 if best <= 0 else float(np.clip(distance / best, 0.0, 1.0))
    return tuple(float(x) for x in matplotlib.colormaps["RdYlGn"](0.1 + 0.8 * t)[:3])


def _box(name, lo, hi, color, opacity=0.9):
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    V = np.array([[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)])
    F = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4]]
    F += [[1, 5, 7], [1, 7, 3]]
    return Mesh(name, V, np.array(F), color, opacity)


def draw(
    scene: Scene,
    forces: npt.ArrayLike | None = None,
    *,
    answer: dict | None = None,
    scale: float | None = None,
    clip: float | None = None,
    region: tuple | None = None,
    load: tuple | None = None,
) -> Drawing:
    """The drawing of one unbatched scene and, optionally, its solution.

    Args:
        scene: :class:`~gecko_jax.model.scene.Scene`, unbatched.
        forces: ``(n_contacts, 3)`` contact-frame forces (N) of a solution, or ``(n_contacts, 6)``
            with each contact's moment (N m; :func:`solve` gives them for a scene with pads), or ``None``.
        answer: optional mapping of what to print: ``margin``, ``lower``, ``upper``,
            ``gap_bound``, ``converged`` (and any other ``name: value``).
        scale: m per N of arrows and polytopes; default a quarter of the least contact spacing
            per ``clip``.
        clip: N, the force scale that clips each contact's polytope; default 1.5 times the
            largest force or row offset (at least 1 N).
        region: optional ``(plane (2, 3), inner (P, 2), outer (Q, 2))`` a support region's
            polygons (m, in the plane's coordinates through the COM).
        load: optional ``(point (3,), direction (3,), value)``: a capacity's load (N) at a
            body-frame point.
    """
    contacts = scene.contacts
    X = np.array([np.asarray(c.position, float) for c in contacts])
    w = None if forces is None else np.asarray(forces, float).reshape(len(contacts), -1)
    f = None if w is None else w[:, :3]
    if clip is None:
        largest = max([float(np.max(np.abs(np.asarray(c.p, float)))) for c in contacts] + [1.0])
        if f is not None and np.all(np.isfinite(f)):
            largest = max(largest, float(np.max(np.abs(f))))
        clip = 1.5 * largest
    if scale is None:
        # Arrows and polytopes a third of the typical spacing of neighbouring contacts.
        D = np.linalg.norm(X[:, None] - X[None], axis=-1) + np.diag(np.full(len(X), np.inf))
        nearest = D.min(1)
        spacing = float(np.median(nearest[np.isfinite(nearest) & (nearest > 1e-6)])) if len(X) > 1 else 0.2
        scale = 0.35 * spacing / clip
    finite = f is not None and np.all(np.isfinite(f))
    bind = binding_row(scene, w) if finite else None
    meshes = list(surfaces(scene))
    arrows, lines, frames = [], [], []
    feet = [i for i, c in enumerate(contacts) if c.name != "tail"] or list(range(len(contacts)))
    lo, hi = X[feet].min(0), X[feet].max(0)
    half = 0.3 * (hi - lo)
    meshes.append(_box("body", (-half[0], -half[1], -0.01), (half[0], half[1], 0.01), COLORS["body"]))
    dists = [contact_distances(c, w[j]) for j, c in enumerate(contacts)] if finite and w is not None else None
    best = max(float(np.max(d)) for d in dists) if dists else 1.0
    for j, c in enumerate(contacts):
        R = np.asarray(c.rotation, float)
        lines.append(Polyline(f"legs/{c.name}", np.array([[0.0, 0.0, 0.0], X[j]]), COLORS["leg"]))
        frames.append(Frame(f"frames/{c.name}", X[j], R))
        try:
            # A pad's force set depends on its moment: it has no polytope of its own to draw.
            poly = None if c.basis_frame == "wrench" else contact_polytope(c.A, c.p, contact_basis(c), clip)
        except ValueError:
            poly = None
        is_bound = bind is not None and bind.contact == j
        color = COLORS["binding_contact"] if is_bound else COLORS["polytope"]
        if poly is not None:
            V = X[j] + scale * poly.vertices @ R.T
            if len(poly.faces):
                meshes.append(Mesh(f"limits/{c.name}", V, poly.faces, color, 0.3))
                if is_bound and bind is not None:
                    on = poly.face_rows == bind.row
                    if np.any(on):
                        meshes.append(
                            Mesh(f"limits/{c.name}/binding_row", V, poly.faces[on], COLORS["binding_row"], 0.8)
                        )
            else:
                lines.append(Polyline(f"limits/{c.name}", V, color))
        if finite and f is not None and dists is not None:
            dmin = float(np.min(np.where(np.asarray(c.margin_rows), dists[j], np.inf)))
            dmin = float(np.min(dists[j])) if not np.isfinite(dmin) else dmin
            fb = R @ f[j]
            arrows.append(
                Arrow(f"forces/{c.name}", X[j], X[j] + scale * fb, _color_of(dmin, best), float(np.linalg.norm(fb)))
            )
    g = np.asarray(scene.gravity, float)
    weight = float(scene.mass) * float(scene.gravity_magnitude)
    arrows.append(Arrow("gravity", np.zeros(3), scale * weight * g, COLORS["gravity"], weight))
    if region is not None:
        plane, inner, outer = (np.asarray(x, float) for x in region)
        if len(inner) >= 3:
            P3 = inner @ plane
            fan = np.array([[0, i, i + 1] for i in range(1, len(P3) - 1)])
            meshes.append(Mesh("region/inner", P3, fan, COLORS["region_inner"], 0.6))
        if len(outer) >= 2:
            lines.append(Polyline("region/outer", outer @ plane, COLORS["region_outer"], closed=True))
    if load is not None:
        point, direction, value = load
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        pt = np.asarray(point, float)
        arrows.append(Arrow("load", pt, pt + scale * float(value) * d, COLORS["load"], float(value)))
    text = _text(answer, bind) + (f"drawn at {scale * 1000:.3g} mm per N; limit polytopes clipped at {clip:.3g} N",)
    return Drawing(tuple(meshes), tuple(arrows), tuple(lines), tuple(frames), text, world_from_body(g), scale, bind)


def _fmt(v):
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "NO"
    if isinstance(v, (int, float, np.floating)):
        return f"{float(v):.4g}"
    return str(v)


def _text(answer, bind) -> tuple:
    out = []
    a = dict(answer or {})
    if "margin" in a:
        out.append(f"margin: {float(a.pop('margin')):.6f} N")
    if "lower" in a and "upper" in a:
        out.append(f"certified: {float(a.pop('lower')):.6f} <= d* <= {float(a.pop('upper')):.6f} N")
    out += [f"{k}: {_fmt(v)}" for k, v in a.items()]
    if bind is not None:
        out.append(f"binding: {bind.name} row {bind.row} ({bind.distance:.4f} N)")
    return tuple(out)
