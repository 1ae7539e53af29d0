"""The exact block form's crossover (``BarrierSettings.exact(form="block")``): how many points its
vertex certifies, by the barrier parameter it starts from.

    python benchmarks/crossover.py [--feet 16 32 64] [--points 64] [--t 1e5 1e6 1e7 3e7]

Ring robots of ``n`` feet plus a tail (``contacts.py``'s problems, seed 9), the exact LP in
the block form with ``gecko_jax.solve._crossover.CROSSOVER_T_FINAL`` set to each ``--t`` and the
simplex re-solve of the flagged points switched off, so the share is the crossover's alone; the
barrier solve's iterations and pivots (mean and largest), and the time a point (each ``t`` its
own compilation: a warm-up call, then the best of ``--repeats``). Every certified margin is
checked against HiGHS (1e-9 N).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.solve import _crossover, _schedule, reference  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from contacts import problems  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description="The exact block form's crossover: the share it certifies, by t.")
    ap.add_argument("--feet", type=int, nargs="*", default=[16, 32, 64])
    ap.add_argument("--points", type=int, default=64)
    ap.add_argument("--t", type=float, nargs="*", default=[1e5, 1e6, 1e7, 3e7])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores; jax {jax.__version__}; float64; "
        f"{args.points} points a size; the crossover alone (no simplex re-solve); warm-up + best of {args.repeats}"
    )
    _schedule._resolve_flagged = lambda sol, *a: sol
    settings = gj.BarrierSettings.exact(form="block")
    for n in args.feet:
        scene = problems(n, args.points, seed=9)
        ref = np.asarray(reference.lp_scene_margin(jax.tree_util.tree_map(np.asarray, scene)))
        for t in args.t:
            _crossover.CROSSOVER_T_FINAL = t
            solve = jax.jit(lambda s: _schedule.solve_scene_unchecked(s, settings, jnp.float64))
            sol = jax.block_until_ready(solve(scene))  # warm-up (compiles)
            el = np.inf
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                jax.block_until_ready(solve(scene).margin)
                el = min(el, time.perf_counter() - t0)
            conv = np.asarray(sol.converged)
            err = np.max(np.abs(np.asarray(sol.margin)[conv] - ref[conv]), initial=0.0)
            it = np.asarray(sol.iterations)
            print(
                f"  {n:3d} feet, t {t:8.0e}: certified {conv.mean():6.1%}, max |d - HiGHS| {err:.1e} N, "
                f"steps + pivots {it.mean():5.1f} (max {it.max()}), {1e6 * el / args.points:8.0f} us a point"
            )


if __name__ == "__main__":
    main()
