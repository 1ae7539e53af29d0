"""Warm starts along a grid axis (``Schedule(warm_start=True)``), measured in one process.

    python benchmarks/warm_start.py [--repeats 5] [--lp 1000] [--cores K]

Each problem is a grid of StickyBot (Table I, alpha* = 25 deg, F_max = 3 N)
solved whole by ``jit(solve_margin)`` in float64 with the default smoothed
settings, started cold and warm (every point from its predecessor on the
grid's last axis; the other axes side by side). Rows per grid: the rate
(points/s) of each, the ratio against a warm scipy ``linprog`` (HiGHS) loop
over ``--lp`` points of the same grid, evenly spaced, and the ratio warm /
cold; mean iterations, and the mean over steps of the slowest point of each
step (what a step costs); the flags of each; max |warm - cold| and max
|warm - HiGHS| (N; the smoothing bias is at most m / t_final = 8.5e-4 N).
Every row, the scipy loop included, gets a warm-up pass and the best of
``--repeats`` passes, cold and warm interleaved.

Grids:

* ``fig8``: the vertical wall's orientation map (Fig. 8), front 0..90 x rear 0..180 at 1 deg;
* ``fig9``: the ceiling's (Fig. 9), front x rear over -180..180 at 2 deg;
* ``incline_map``: rear angle 0..180 at 2 deg x incline 0..180 at 1 deg (the last axis),
  fore-aft internal forces only (Fig. 10's setting, over every rear angle);
* ``fig10``: Fig. 10's two curves, rear 0 and 180 x incline 0..180 at 1 deg (two lanes);
* ``random``: 2,000 random configurations (``throughput.py``'s problems) as one axis: no neighbour is near.
"""

from __future__ import annotations

import argparse
import os
import platform
import time


def _args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--lp", type=int, default=1000, help="points of each grid in the scipy loop")
    ap.add_argument("--cores", type=int, default=None, help="pin the process (scipy loop included) to K cores")
    ap.add_argument("--grids", nargs="*", default=None, help="a subset of the grids")
    return ap.parse_args()


ARGS = _args() if __name__ == "__main__" else None
if ARGS is not None and ARGS.cores is not None:
    # Before JAX starts: XLA's thread pool inherits the mask.
    os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: ARGS.cores]))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from throughput import ADH, ROBOT, DenseLP, problems, scipy_loop  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.solve import reference  # noqa: E402

COLD = gj.Schedule()
WARM = gj.Schedule(warm_start=True)


def grids():
    """``{name: (incline (...), angles (..., 4), lateral_internal)}``, the last axis the warm one."""
    a = np.arange
    out = {}
    out["fig8"] = (np.full((91, 181), 90.0), gj.stickybot_angles(a(0, 91.0)[:, None], a(0, 181.0)[None, :]), True)
    f9 = a(-180, 181.0, 2)
    out["fig9"] = (np.full((181, 181), 180.0), gj.stickybot_angles(f9[:, None], f9[None, :]), True)
    rear, inc = a(0, 181.0, 2), a(0, 181.0)
    out["incline_map"] = (
        np.broadcast_to(inc, (rear.size, inc.size)),
        gj.stickybot_angles(np.zeros((rear.size, 1)), rear[:, None] + 0 * inc),
        False,
    )
    rear2 = np.array([0.0, 180.0])
    out["fig10"] = (
        np.broadcast_to(inc, (2, inc.size)),
        gj.stickybot_angles(np.zeros((2, 1)), rear2[:, None] + 0 * inc),
        False,
    )
    ri, ra = problems(2000)
    out["random"] = (ri, ra, True)
    return out


def main():
    args = ARGS
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, this process on "
        f"{len(os.sched_getaffinity(0))}; jax {jax.__version__}; float64, smoothed (t_final 2e4); "
        f"warm-up + best of {args.repeats}, cold and warm interleaved"
    )
    lp = DenseLP()
    rows = []
    for name, (inc, ang, lateral) in grids().items():
        if args.grids and name not in args.grids:
            continue
        inc_j, ang_j = jnp.asarray(inc), jnp.asarray(ang)
        size = inc.size

        def solver(schedule, lateral=lateral):
            return jax.jit(lambda i, a: gj.solve_margin(ROBOT, ADH, i, a, lateral_internal=lateral, schedule=schedule))

        fns = {"cold": solver(COLD), "warm": solver(WARM)}
        sols = {k: jax.block_until_ready(f(inc_j, ang_j)) for k, f in fns.items()}  # warm-up (compiles)
        best = dict.fromkeys(fns, np.inf)
        for _ in range(args.repeats):
            for k, f in fns.items():
                t = time.perf_counter()
                jax.block_until_ready(f(inc_j, ang_j).margin)
                best[k] = min(best[k], time.perf_counter() - t)
        pick = np.linspace(0, size - 1, min(args.lp, size)).astype(int)
        fi, fa = inc.reshape(-1)[pick], ang.reshape(-1, 4)[pick]
        if lateral:
            scipy_loop(lp, fi[:20], fa[:20])  # warm-up
            t_lp = np.inf
            for _ in range(max(1, args.repeats // 2)):
                t = time.perf_counter()
                ref = scipy_loop(lp, fi, fa)
                t_lp = min(t_lp, time.perf_counter() - t)
            lp_rate = pick.size / t_lp
        else:
            # The dense LP of throughput.py has lateral internal forces; this grid's reference is
            # gecko_jax.solve.reference (HiGHS, fore-aft only), not timed.
            ref = np.asarray(reference.lp_margin(ROBOT, ADH, fi, fa, lateral_internal=False))
            lp_rate = np.nan
        w, c = sols["warm"], sols["cold"]
        it_w = np.asarray(w.iterations).reshape(-1, inc.shape[-1])
        rows.append(
            dict(
                grid=f"{name} {'x'.join(map(str, inc.shape))}",
                cold=size / best["cold"],
                warm=size / best["warm"],
                lp=lp_rate,
                it_cold=float(np.mean(c.iterations)),
                it_warm=float(np.mean(w.iterations)),
                step_warm=float(np.mean(it_w.max(0))) if it_w.shape[0] > 1 else float(np.mean(it_w)),
                flag_cold=int(np.sum(~np.asarray(c.converged))),
                flag_warm=int(np.sum(~np.asarray(w.converged))),
                dwc=float(np.nanmax(np.abs(np.asarray(w.margin) - np.asarray(c.margin)))),
                dref=float(np.nanmax(np.abs(np.asarray(w.margin).reshape(-1)[pick] - ref))),
            )
        )
        print(f"  {rows[-1]}", flush=True)
    print(
        f"{'grid':<22}{'cold pts/s':>11}{'warm pts/s':>11}{'warm/cold':>10}{'cold/LP':>9}{'warm/LP':>9}"
        f"{'it cold':>8}{'it warm':>8}{'step max':>9}{'flags c/w':>10}{'|w-c| N':>9}{'|w-HiGHS|':>10}"
    )
    for r in rows:
        print(
            f"{r['grid']:<22}{r['cold']:>11,.0f}{r['warm']:>11,.0f}{r['warm'] / r['cold']:>9.2f}x"
            f"{r['cold'] / r['lp']:>8.1f}x{r['warm'] / r['lp']:>8.1f}x{r['it_cold']:>8.2f}{r['it_warm']:>8.2f}"
            f"{r['step_warm']:>9.2f}{r['flag_cold']:>5}/{r['flag_warm']:<4}{r['dwc']:>9.1e}{r['dref']:>10.1e}"
        )


if __name__ == "__main__":
    main()
