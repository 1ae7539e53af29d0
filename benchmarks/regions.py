"""Exact support regions per second: gecko_jax.analyses.regions against pypoman's projection, one process, one machine.

    python benchmarks/regions.py [--repeats 5]

Every timed row -- pypoman's included -- gets a warm-up pass and then the best of ``--repeats``
timed passes over the same problems (no ratio against a cold run). Problems:

* StickyBot (Table I, alpha* = 25 deg) on a 135 deg overhang with its best angles there
  (front 0, rear 90), margin floor 0.1 N: directional-adhesion feet, the tail a margin row;
* a non-coplanar stance: four Coulomb feet (mu 0.6, 4 facets, F_N <= 500 N) at different heights
  on surfaces tilted up to 25 deg, level ground, floor 0 (the static-equilibrium polygon).

First a batch: StickyBot on ``--batch`` overhangs (100-135 deg) in one ``region`` call (every round
one solve over every scene's new directions) against a loop of pypoman projections over the same
scenes. Then one region at a time. Rows: ``region(tol)`` (certified inner and outer polygons until
the area gap is below ``tol`` of the outer area) and pypoman's Bretl-Lall projection
(``method="bretl"``, cvxopt's LPs) as shipped (its
fixed stopping rule: an edge is final when the cross product falls below 1e-4 in output units, and
vertices within 1e-2 are merged), then with its output in units of 1e-4 m (both thresholds 1e4 times
finer). Columns: time per region, regions per second, ratio to pypoman as shipped, the polygon's
area and its miss against HiGHS' support function in 36 directions (max over directions of how far
the polygon's support lies inside HiGHS', m).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.analyses import polygons, regions  # noqa: E402
from gecko_jax.model import scene as sc  # noqa: E402
from gecko_jax.solve import reference  # noqa: E402


def _np(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def problems():
    foot = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
    sb = _np(sc.from_robot(gj.stickybot(), foot, 135.0, gj.stickybot_angles(0.0, 90.0)))
    mu = gj.Coulomb(mu=0.6, fn_max=500.0)
    pos = [(0.12, 0.1, -0.10), (-0.12, 0.1, -0.06), (-0.1, -0.12, -0.12), (0.1, -0.1, -0.08)]
    tilt = [(10.0, 0.0), (0.0, 25.0), (-15.0, 5.0), (5.0, -20.0)]
    cs = []
    for p, (rx, ry) in zip(pos, tilt, strict=True):
        ax, ay = np.deg2rad(rx), np.deg2rad(ry)
        n = np.array([np.sin(ay), -np.sin(ax) * np.cos(ay), np.cos(ax) * np.cos(ay)])
        cs.append(sc.contact(mu, np.asarray(p), sc.frame_from_normal(n, np.array([0.0, 1.0, 0.0]))))
    stance = _np(sc.Scene(tuple(cs), np.array([0.0, 0.0, -1.0]), 2.0))
    return [
        ("stickybot_135deg_floor0.1", sb, 0.1, regions.default_box(sb)),
        ("coulomb_noncoplanar_floor0", stance, 0.0, np.array([-0.6, 0.6, -0.6, 0.6])),
    ]


def pypoman_region(scene, floor, unit):
    import pypoman

    A, b, C, d = reference.load_polytope(scene, reference.com_wrench(scene, regions.DEFAULT_PLANE), floor)
    n = A.shape[1] - 2
    E = np.zeros((2, A.shape[1]))
    E[0, n], E[1, n + 1] = 1.0 / unit, 1.0 / unit
    v = pypoman.project_polytope((E, np.zeros(2)), (A, b), (C, d), method="bretl", max_iter=5000)
    return unit * np.asarray(v)


def best_of(fn, repeats):
    fn()  # warm-up (compilation, caches)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def miss(scene, poly, box, floor):
    a = 2 * np.pi * (np.arange(36) + 0.37) / 36
    worst = 0.0
    for u in np.stack([np.cos(a), np.sin(a)], 1):
        h = reference.lp_support(scene, u, regions.DEFAULT_PLANE, box, floor).value
        worst = max(worst, abs(h - float(np.max(poly @ u))))
    return worst


def batched(args):
    """StickyBot on ``--batch`` overhangs (100 to 135 deg, rear 90, floor 0.1): one batched call against
    a loop of pypoman projections over the same scenes (every region bounded and non-empty)."""
    foot = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
    inc = np.linspace(100.0, 135.0, args.batch)
    batch = _np(sc.from_robot(gj.stickybot(), foot, inc, gj.stickybot_angles(0.0, 90.0)))
    ones = [_np(sc.take(sc.broadcast_flat(batch, (len(inc),)), i)) for i in range(len(inc))]
    box = regions.default_box(ones[0])
    print(f"\nstickybot, {len(inc)} overhangs 100-135 deg, floor 0.1 (one batch)")
    head = f"{'method':42s} {'s/region':>10s} {'regions/s':>10s} {'vs pypoman':>10s}"
    print(f"{head} {'max gap':>9s} {'vs pypoman area':>16s}")
    t_ref, verts = best_of(lambda: [pypoman_region(o, 0.1, 1e-4) for o in ones], args.repeats)
    for tol in (1e-2, 1e-3):
        t, Rs = best_of(lambda tl=tol: regions.region(batch, box=box, floor=0.1, tol=tl, max_rounds=30), args.repeats)
        # relative area difference of the inner polygons from pypoman's (output in 1e-4 m), where the box
        # does not clip ours (pypoman has no box: it stops at 10 m)
        diff = max(
            (
                abs(R.area_inner - polygons.area(polygons.hull(v))) / R.area_outer
                for R, v in zip(Rs, verts, strict=True)
                if not R.any_clipped
            ),
            default=float("nan"),
        )
        n_clipped = sum(R.any_clipped for R in Rs)
        gap = max(R.gap / R.area_outer for R in Rs)
        label = f"gecko_jax region (batch), tol {tol:g}"
        print(
            f"{label:42s} {t / len(inc):10.5f} {len(inc) / t:10.1f} {t_ref / t:10.2f} {gap:9.1e} {diff:16.1e}"
            f"  ({n_clipped} box-clipped, left out of the area comparison)"
        )
    label = "pypoman bretl, output in 1e-4 m (loop)"
    print(f"{label:42s} {t_ref / len(inc):10.5f} {len(inc) / t_ref:10.1f} {1.0:10.2f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--batch", type=int, default=64, help="scenes of the batched row")
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores; jax {jax.__version__}, float64, best of "
        f"{args.repeats} after a warm-up"
    )
    batched(args)
    for name, scene, floor, box in problems():
        print(f"\n{name}")
        print(
            f"{'method':42s} {'s/region':>10s} {'regions/s':>10s} {'vs pypoman':>10s} {'area m^2':>12s} {'miss m':>9s}"
        )
        t_ref, _ = best_of(lambda s=scene, f=floor: pypoman_region(s, f, 1.0), args.repeats)
        rows = []
        for tol in (1e-2, 1e-3, 1e-4):
            t, R = best_of(
                lambda s=scene, f=floor, b=box, tl=tol: regions.region(s, box=b, floor=f, tol=tl, max_rounds=30),
                args.repeats,
            )
            rows.append((f"gecko_jax region, tol {tol:g} (inner polygon)", t, R.area_inner, R.inner))
        for unit, label in ((1.0, "pypoman bretl, as shipped"), (1e-4, "pypoman bretl, output in 1e-4 m")):
            t, v = best_of(lambda s=scene, f=floor, u=unit: pypoman_region(s, f, u), args.repeats)
            hull = polygons.hull(v)
            rows.append((label, t, polygons.area(hull), hull))
        for label, t, area, poly in rows:
            print(
                f"{label:42s} {t:10.4f} {1 / t:10.1f} {t_ref / t:10.2f} {area:12.6e} "
                f"{miss(scene, poly, box, floor):9.1e}"
            )


if __name__ == "__main__":
    main()
