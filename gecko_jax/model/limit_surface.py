"""Limit-surface toolkit: polyhedral patch surfaces, Minkowski sums of toes, Eq. 1 fitting.

Forces are (F_L, F_T, F_N) in N in a contact's own frame (docs/model.md); a
polyhedral surface is :class:`gecko_jax.PolyhedralLimit`, rows ``A f >= p``.

Eq. 1 is unbounded in compression (F_N -> +inf). :func:`minkowski_sum` handles
that with a documented compression cap: every summand is intersected with
``F_N <= cap``, the capped polytopes are summed exactly (vertex sums and
Qhull), and the sum is computed again with the cap doubled. Facets that did
not move are facets of the true (uncapped) sum; facets that moved with the cap
are artifacts of the cap and are removed. The result is unbounded in
compression again, like its summands.
"""

from __future__ import annotations

import csv
import dataclasses
from collections.abc import Sequence

import numpy as np
from scipy.optimize import least_squares, linprog
from scipy.spatial import ConvexHull, HalfspaceIntersection

from .contact import DirectionalAdhesion, PolyhedralLimit

__all__ = [
    "from_eq1",
    "from_points",
    "rotate",
    "vertices",
    "minkowski_sum",
    "support",
    "signed_distance",
    "fit_eq1",
    "Eq1Fit",
    "PatchModel",
    "synthetic_experiment",
    "load_failure_csv",
    "boundary_points",
    "eq1_rows",
    "cross_section",
    "interior_point",
    "sphere_directions",
]


def eq1_rows(mu, alpha_deg, f_max):
    """Eq. 1 rows ``(A (4, 3), p (4,))`` in numpy float64 (the same rows as ``DirectionalAdhesion.rows``)."""
    ta = np.tan(np.deg2rad(alpha_deg))
    A = np.array([[0.0, 1.0, mu], [-1.0 / mu, ta, 1.0], [1.0 / mu, ta, 1.0], [0.0, -1.0, 0.0]])
    return A, np.array([0.0, 0.0, 0.0, -f_max])


def from_eq1(mu, alpha_deg, f_max) -> PolyhedralLimit:
    """Eq. 1 as a polyhedral surface (4 rows)."""
    return PolyhedralLimit(*eq1_rows(float(mu), float(alpha_deg), float(f_max)))


def _normalize_rows(A, p, decimals=9):
    A = np.asarray(A, float)
    p = np.asarray(p, float)
    n = np.linalg.norm(A, axis=1)
    A, p = A / n[:, None], p / n
    key = np.round(np.concatenate([A, p[:, None]], 1), decimals)
    _, idx = np.unique(key, axis=0, return_index=True)
    idx = np.sort(idx)
    return A[idx], p[idx]


def from_points(points) -> PolyhedralLimit:
    """Convex hull of failure forces ``(n, 3)`` as rows ``A f >= p`` (coplanar facets merged)."""
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 4:
        raise ValueError(f"points must have shape (n >= 4, 3) in N; got {pts.shape}")
    hull = ConvexHull(pts)
    # Qhull: n . x + c <= 0 inside  <=>  (-n) . x >= c.
    A, p = _normalize_rows(-hull.equations[:, :3], hull.equations[:, 3], decimals=7)
    return PolyhedralLimit(A, p)


def _rz(angle_deg):
    a = np.deg2rad(angle_deg)
    c, s = np.cos(a), np.sin(a)
    # Columns: the rotated frame's L, T, N in the outer frame (docs/model.md's foot convention).
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate(limit: PolyhedralLimit, angle_deg: float) -> PolyhedralLimit:
    """Express a toe's surface in the foot frame, the toe rotated by ``angle_deg`` about N.

    A toe force ``f_toe`` is ``R^T f_foot``, so rows become ``A R^T``.
    """
    A, p = (np.asarray(x, float) for x in limit.rows())
    return PolyhedralLimit(A @ _rz(angle_deg).T, p)


def _interior_point(A, p):
    # Chebyshev centre: max r s.t. a_i . x - r |a_i| >= p_i.
    norms = np.linalg.norm(A, axis=1)
    res = linprog(
        np.r_[0, 0, 0, -1.0], A_ub=np.c_[-A, norms], b_ub=-p, bounds=[(None, None)] * 3 + [(0, 1e3)], method="highs"
    )
    if res.status != 0 or res.x[3] <= 1e-9:
        raise ValueError("the limit surface has an empty interior")
    return res.x[:3]


def vertices(limit: PolyhedralLimit, cap: float | None = None) -> np.ndarray:
    """Vertices ``(v, 3)``; with ``cap``, of the surface intersected with ``F_N <= cap``."""
    A, p = (np.asarray(x, float) for x in limit.rows())
    if cap is not None:
        A = np.vstack([A, [0.0, 0.0, -1.0]])
        p = np.r_[p, -cap]
    x0 = _interior_point(A, p)
    hs = HalfspaceIntersection(np.c_[-A, p], x0)  # Qhull form: -A x + p <= 0
    v = hs.intersections
    return v[np.isfinite(v).all(1)]


def _capped_sum(parts, cap):
    pts = np.zeros((1, 3))
    for part in parts:
        v = vertices(part, cap)
        pts = (pts[:, None, :] + v[None, :, :]).reshape(-1, 3)
        pts = pts[ConvexHull(pts).vertices]
    return from_points(pts)


def minkowski_sum(
    parts: Sequence[PolyhedralLimit], angles_deg: Sequence[float] | None = None, cap: float = 100.0
) -> PolyhedralLimit:
    """Minkowski sum of polyhedral surfaces, each rotated by its toe angle (deg) about N.

    Exact for polytopes. Summands unbounded in compression are capped at
    ``F_N <= cap`` (N, per summand; far above any failure force of interest),
    and the facets that the cap created are removed by comparing with the sum
    at ``2 cap`` (module docstring). Raises if a facet could not be classified.
    """
    parts = list(parts)
    if angles_deg is not None:
        if len(angles_deg) != len(parts):
            raise ValueError(f"angles_deg needs one angle per part: {len(angles_deg)} != {len(parts)}")
        parts = [rotate(s, a) for s, a in zip(parts, angles_deg, strict=False)]
    bounded = all(_is_bounded(s) for s in parts)
    if bounded:
        return _capped_sum(parts, None)
    A1, p1 = (np.asarray(x) for x in _capped_sum(parts, cap).rows())
    A2, p2 = (np.asarray(x) for x in _capped_sum(parts, 2 * cap).rows())
    keep = []
    for a, b in zip(A1, p1, strict=False):
        d = np.abs(A2 - a).sum(1) + np.abs(p2 - b) / max(1.0, abs(b))
        if d.min() < 1e-6:
            keep.append(True)
        else:
            keep.append(False)
    A, p = A1[np.array(keep)], p1[np.array(keep)]
    # Every kept facet must admit the compression direction (0, 0, 1): a_N >= 0.
    if np.any(A[:, 2] < -1e-9):
        raise ValueError("minkowski_sum: a facet survived the cap test but bounds compression; raise cap")
    return PolyhedralLimit(A, p)


def _is_bounded(limit: PolyhedralLimit) -> bool:
    A, _ = (np.asarray(x, float) for x in limit.rows())
    # Bounded iff no direction r != 0 with A r >= 0: check each axis direction's LP.
    for sgn in (1, -1):
        for k in range(3):
            c = np.zeros(3)
            c[k] = -sgn
            res = linprog(c, A_ub=-A, b_ub=np.zeros(len(A)), bounds=[(-1, 1)] * 3, method="highs")
            if res.status == 0 and -res.fun > 1e-9:
                return False
    return True


def support(limit: PolyhedralLimit, u) -> float:
    """Support function ``h(u) = max u . f`` over the surface's interior (``inf`` if unbounded)."""
    A, p = (np.asarray(x, float) for x in limit.rows())
    res = linprog(-np.asarray(u, float), A_ub=-A, b_ub=-p, bounds=[(None, None)] * 3, method="highs")
    if res.status == 3:
        return np.inf
    if res.status != 0:
        raise ValueError(f"support LP failed: {res.message}")
    return -res.fun


def signed_distance(points, A, p):
    """Smallest normalized row slack ``min_i (a_i . f - p_i)/|a_i|`` (N): > 0 inside, 0 on, < 0 outside."""
    A = np.asarray(A, float)
    n = np.linalg.norm(A, axis=1)
    return np.min((np.asarray(points, float) @ A.T - np.asarray(p, float)) / n, axis=1)


@dataclasses.dataclass(frozen=True)
class Eq1Fit:
    """Least-squares Eq. 1 fit: parameters, mean |signed distance| (N), bootstrap standard errors."""

    mu: float
    alpha_deg: float
    f_max: float
    mean_abs_error: float
    se_mu: float = np.nan
    se_alpha_deg: float = np.nan
    se_f_max: float = np.nan
    se_mean_abs_error: float = np.nan
    points: int = 0

    def adhesion(self) -> DirectionalAdhesion:
        return DirectionalAdhesion(self.mu, self.alpha_deg, self.f_max)

    def as_dict(self):
        return {k: float(v) if isinstance(v, (float, np.floating)) else v for k, v in dataclasses.asdict(self).items()}


def _fit_once(pts, x0):
    def resid(x):
        return signed_distance(pts, *eq1_rows(x[0], x[1], x[2]))

    res = least_squares(resid, x0, bounds=([1e-3, 0.5, 1e-3], [20.0, 89.5, 1e3]), method="trf")
    return res.x, float(np.mean(np.abs(resid(res.x))))


def fit_eq1(points, *, groups=None, bootstrap: int = 100, seed: int = 0, x0=(1.0, 20.0, None)) -> Eq1Fit:
    """Fit (mu, alpha*, F_max) of Eq. 1 to failure forces ``(n, 3)`` by least squares of signed distance.

    ``groups``: ``(n,)`` labels of exit paths (repeats of one path share a
    label); the bootstrap resamples paths with replacement, keeping each
    path's repeats together. Without labels it resamples points.
    """
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3) as (F_L, F_T, F_N) in N; got {pts.shape}")
    if len(pts) < 4:
        raise ValueError(f"fitting Eq. 1 (3 parameters) needs at least 4 points; got {len(pts)}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    start = np.array([x0[0], x0[1], x0[2] if x0[2] is not None else max(np.max(pts[:, 1]), 1e-2)])
    x, err = _fit_once(pts, start)
    se = [np.nan] * 4
    if bootstrap:
        rng = np.random.default_rng(seed)
        labels = np.arange(len(pts)) if groups is None else np.asarray(groups)
        uniq = np.unique(labels)
        members = {u: np.nonzero(labels == u)[0] for u in uniq}
        draws = []
        for _ in range(bootstrap):
            pick = rng.choice(uniq, len(uniq), replace=True)
            idx = np.concatenate([members[u] for u in pick])
            xb, eb = _fit_once(pts[idx], x)
            draws.append(np.r_[xb, eb])
        se = np.std(np.array(draws), axis=0, ddof=1)
    return Eq1Fit(float(x[0]), float(x[1]), float(x[2]), err, *map(float, se), points=len(pts))


@dataclasses.dataclass(frozen=True)
class PatchModel:
    """A smooth nonlinear adhesive patch (frictional adhesion), the synthetic stand-in for Sec. II.

    Admissible forces (N) satisfy three smooth convex conditions:

    - Coulomb-like friction against reverse shear: ``F_T + mu F_N >= 0``;
    - adhesion rising with tangential load at angle alpha*, saturating and
      diminishing: ``F_N + a(F_T) - l(F_L) / mu >= 0`` with the concave
      ``a(F_T) = tan(alpha*) (F_T - F_T^2 / (2 F_c))`` (its peak at
      ``F_c = saturation * F_max``) and ``l(F_L) = sqrt(F_L^2 + delta^2) - delta``
      (lateral force reduces adhesion symmetrically, smoothly);
    - stalk sliding near F_max, with a little more shear in compression:
      ``F_max + beta F_N - F_T >= 0``.
    """

    mu: float = 0.75
    alpha_deg: float = 25.0
    f_max: float = 7.0
    saturation: float = 2.0
    delta: float = 0.3
    beta: float = 0.1

    def slack(self, f):
        f = np.atleast_2d(f)
        FL, FT, FN = f[:, 0], f[:, 1], f[:, 2]
        fc = self.saturation * self.f_max
        a = np.tan(np.deg2rad(self.alpha_deg)) * (FT - FT**2 / (2 * fc))
        lat = np.sqrt(FL**2 + self.delta**2) - self.delta
        return np.minimum.reduce([FT + self.mu * FN, FN + a - lat / self.mu, self.f_max + self.beta * FN - FT])


def boundary_points(inside, center, directions, s_max=60.0, iters=60):
    """Where rays ``center + s u`` leave ``{inside(f) >= 0}``; rays still inside at ``s_max`` are dropped.

    ``inside``: vectorized slack function; ``directions``: ``(k, 3)``. Returns ``(points, kept_index)``.
    """
    c = np.asarray(center, float)
    u = np.asarray(directions, float)
    far = inside(c + s_max * u) < 0
    lo, hi = np.zeros(len(u)), np.full(len(u), s_max)
    for _ in range(iters):
        mid = (lo + hi) / 2
        ok = inside(c + mid[:, None] * u) >= 0
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    pts = c + lo[:, None] * u
    return pts[far], np.nonzero(far)[0]


def _sphere(k):
    i = np.arange(k) + 0.5
    z = 1 - 2 * i / k
    r = np.sqrt(1 - z**2)
    th = np.pi * (1 + 5**0.5) * i
    return np.stack([r * np.cos(th), r * np.sin(th), z], 1)


def synthetic_experiment(model: PatchModel = PatchModel(), *, paths=300, repeats=3, noise=0.04, seed=0):
    """Failure forces of ``paths`` exit directions x ``repeats``, Gaussian noise (N) on each force.

    Exit directions spread over the sphere around an interior loading point;
    directions that never fail (deep compression) are skipped until ``paths``
    have failed. Returns ``(points (paths*repeats, 3), path_id, trial)``.
    """
    rng = np.random.default_rng(seed)
    center = np.array([0.0, 0.4 * model.f_max, 0.1 * model.f_max])
    if model.slack(center)[0] <= 0:
        raise ValueError("PatchModel: the loading point is not inside the surface")
    k = paths
    while True:
        pts, _ = boundary_points(model.slack, center, sphere_directions(k))
        if len(pts) >= paths:
            break
        k = int(k * 1.3) + 1
    pts = pts[:paths]
    out = np.concatenate([pts + rng.normal(0.0, noise, pts.shape) for _ in range(repeats)])
    path_id = np.tile(np.arange(paths), repeats)
    trial = np.repeat(np.arange(repeats), paths)
    return out, path_id, trial


def load_failure_csv(path):
    """Read measured failure forces: columns ``F_L,F_T,F_N`` (N), optional ``trial`` (and ``path``).

    Returns ``(points (n, 3), trial or None, path or None)``.
    """
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        cols = reader.fieldnames or []
        missing = [c for c in ("F_L", "F_T", "F_N") if c not in cols]
        if missing:
            raise ValueError(
                f"{path}: missing column(s) {missing}; need F_L,F_T,F_N in N (optional trial, path); found {cols}"
            )
        rows = list(reader)
    pts, trial, pid = [], [], []
    for i, r in enumerate(rows, start=2):
        try:
            pts.append([float(r["F_L"]), float(r["F_T"]), float(r["F_N"])])
            if "trial" in cols:
                trial.append(int(float(r["trial"])))
            if "path" in cols:
                pid.append(int(float(r["path"])))
        except (TypeError, ValueError):
            raise ValueError(f"{path}, line {i}: non-numeric value in {r}") from None
    pts = np.asarray(pts, float).reshape(-1, 3)
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{path}: forces must be finite")
    if len(pts) < 4:
        raise ValueError(f"{path}: {len(pts)} points; fitting Eq. 1 needs at least 4")
    return pts, (np.asarray(trial) if trial else None), (np.asarray(pid) if pid else None)


def cross_section(limit: PolyhedralLimit, axis: str, value: float = 0.0, cap: float = 30.0):
    """Polygon of the surface's slice at ``F_axis = value`` (axis 'L' or 'T'), compression capped at ``cap`` N.

    Returns ``(k, 2)`` vertices in order: (F_T, F_N) for axis 'L', (F_L, F_N) for axis 'T'.
    Empty ``(0, 2)`` if the slice is empty.
    """
    A, p = (np.asarray(x, float) for x in limit.rows())
    k = {"L": 0, "T": 1}[axis]
    keep = [i for i in range(3) if i != k]
    A2 = np.vstack([A[:, keep], [0.0, -1.0]])
    p2 = np.r_[p - A[:, k] * value, -cap]
    norms = np.linalg.norm(A2, axis=1)
    ok = norms > 1e-12
    A2, p2, norms = A2[ok], p2[ok], norms[ok]
    res = linprog(
        np.r_[0, 0, -1.0], A_ub=np.c_[-A2, norms], b_ub=-p2, bounds=[(None, None)] * 2 + [(0, 1e3)], method="highs"
    )
    if res.status != 0 or res.x[2] <= 1e-9:
        return np.zeros((0, 2))
    hs = HalfspaceIntersection(np.c_[-A2, p2], res.x[:2])
    v = hs.intersections
    c = v.mean(0)
    return v[np.argsort(np.arctan2(v[:, 1] - c[1], v[:, 0] - c[0]))]


def interior_point(limit: PolyhedralLimit, cap: float | None = None):
    """A point deep inside the surface (Chebyshev centre, compression capped at ``cap``)."""
    A, p = (np.asarray(x, float) for x in limit.rows())
    if cap is not None:
        A, p = np.vstack([A, [0.0, 0.0, -1.0]]), np.r_[p, -cap]
    return _interior_point(A, p)


def sphere_directions(k: int) -> np.ndarray:
    """``(k, 3)`` nearly uniform unit vectors (Fibonacci sphere)."""
    return _sphere(k)
