"""Convex polygons in the plane (numpy, host side): hulls, areas, half-plane cuts, the outer polygon of
certified supporting lines, and where to look next. The regions' and every projection's geometry
(:mod:`.regions`, :mod:`.motion`)."""

from __future__ import annotations

import numpy as np

__all__ = ["hull", "area", "clip", "outer", "refine_directions", "BOX_ROWS", "box_offsets"]

#: A box ``[y1_min, y1_max, y2_min, y2_max]`` as rows ``E y + e >= 0``: ``y1 >= y1_min``, ``y1 <= y1_max``, ...
BOX_ROWS = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


def box_offsets(box):
    """``e (4,)`` of :data:`BOX_ROWS` for ``box``."""
    return np.array([-box[0], box[1], -box[2], box[3]])


def hull(points):
    """Convex hull, counter-clockwise (Andrew's monotone chain), collinear points dropped."""
    pts = sorted(set(map(tuple, np.round(np.asarray(points, float), 15))))
    if len(pts) < 3:
        return np.asarray(pts, float).reshape(-1, 2)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-18:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-18:
            upper.pop()
        upper.append(p)
    return np.asarray(lower[:-1] + upper[:-1], float)


def area(poly):
    """Area of a convex polygon's vertices ``(n, 2)`` (shoelace), 0 below three."""
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))


def clip(poly, u, h):
    """Convex polygon ``poly`` (ccw) cut by ``u . y <= h`` (Sutherland-Hodgman, one half-plane)."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        fa, fb = u @ a - h, u @ b - h
        if fa <= 0:
            out.append(a)
        if (fa < 0 < fb) or (fb < 0 < fa):
            out.append(a + (b - a) * (fa / (fa - fb)))
    return np.asarray(out, float).reshape(-1, 2)


def outer(box, dirs, upper, interior=None):
    """The box cut by ``u_k . y <= upper_k``: Qhull's half-space intersection about a strictly interior
    point (the inner polygon's centroid), else one half-plane at a time."""
    if interior is not None:
        from scipy.spatial import HalfspaceIntersection

        hs = np.concatenate(
            [np.concatenate([dirs, -upper[:, None]], 1), np.concatenate([BOX_ROWS, -box_offsets(box)[:, None]], 1)]
        )
        hs[-4:, :2] *= -1.0
        if np.all(hs[:, :2] @ interior + hs[:, 2] < -1e-12):
            try:
                return hull(HalfspaceIntersection(hs, interior).intersections)
            except Exception:  # noqa: BLE001 -- a Qhull precision error: fall back to exact clipping
                pass
    poly = np.array([[box[0], box[2]], [box[1], box[2]], [box[1], box[3]], [box[0], box[3]]])
    for u, h in zip(dirs, upper, strict=True):
        poly = clip(poly, u, h)
        if len(poly) == 0:
            break
    return poly


def refine_directions(inner, outer, dirs, k):
    """Up to ``k`` new directions: the outward normals of the inner edges with the most outer area beyond them."""
    if len(inner) < 3:
        ang = np.linspace(0, 2 * np.pi, 2 * len(dirs) + 1)[1::2][:k]
        return np.stack([np.cos(ang), np.sin(ang)], 1)
    a, b = inner, np.roll(inner, -1, 0)
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    n = np.stack([edge[:, 1], -edge[:, 0]], 1) / np.maximum(length, 1e-300)[:, None]
    depth = np.max(outer @ n.T, axis=0) - np.sum(n * a, axis=1)
    score = 0.5 * length * depth
    known = np.arctan2(dirs[:, 1], dirs[:, 0])
    picks = []
    for i in np.argsort(-score):
        if score[i] <= 1e-14 or len(picks) == k:
            break
        ang = np.arctan2(n[i, 1], n[i, 0])
        if np.min(np.abs(np.angle(np.exp(1j * (known - ang))))) < 1e-9:
            continue
        picks.append(n[i])
    return np.asarray(picks, float).reshape(-1, 2)
