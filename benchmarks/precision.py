"""float32, mixed precision and float64 on issue 21's harder fuzz, measured in one process.

    python benchmarks/precision.py [--cases 4000] [--repeats 3] [--seed 21]

The fuzz (``tests/helpers.py::hard_fuzz_case``): 3-8 feet with or without a
tail, masses 0.05-20 kg, mu 0.1-2, alpha* 3-80 deg, F_max 0.5-200 N, either
actuation mode, robots scaled 0.2x-5x, any incline in [-180, 180] (head-down
included) and any foot angles. Cases are grouped by structure; each group is
one batch of scenes solved by ``solve_scene`` with the default smoothed
settings of float32 (``BarrierSettings.for_dtype(float32)``: ``t_final = 5e3``,
at most 80 iterations) in every row, so the rows differ only in precision.
Rows: flagged % (``converged`` False), refined % (mixed only), max |margin -
HiGHS| over the converged points (the smoothing bias is at most ``m /
t_final``), and the rate (cases/s, warm-up pass then the best of
``--repeats``). The HiGHS loop (scipy ``linprog``) is timed the same way for
the ratio.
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

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
from helpers import grouped_scenes, hard_fuzz_cases  # noqa: E402
from throughput import best_time  # noqa: E402  (warm-up pass, then the best of N)

import gecko_jax as gj  # noqa: E402

SETTINGS = gj.BarrierSettings.for_dtype(jnp.float32)


def solve_all(groups, n, **kw):
    """Every group solved; fields ``margin``, ``converged``, ``refined`` as numpy arrays of ``n``."""
    out = {k: np.zeros(n, float if k == "margin" else bool) for k in ("margin", "converged", "refined")}
    for idx, scene in groups:
        sol = gj.solve_scene(scene, settings=SETTINGS, **kw)
        for k in out:
            out[k][idx] = np.asarray(getattr(sol, k))
    return out


def reference(cases):
    return np.array(
        [
            gj.lp_margin(c.robot, c.adhesion, c.incline_deg, c.angles_deg, lateral_internal=c.lateral_internal)
            for c in cases
        ]
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=4000)
    ap.add_argument("--lp", type=int, default=300, help="cases in the timed HiGHS loop")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=21)
    args = ap.parse_args()
    cases = hard_fuzz_cases(args.seed, args.cases)
    groups = grouped_scenes(cases)
    t = time.perf_counter()
    ref = reference(cases)
    print(f"HiGHS reference for {len(cases)} cases: {time.perf_counter() - t:.1f} s")
    lp_cases = cases[: args.lp]
    t_lp = best_time(lambda: reference(lp_cases), args.repeats) / len(lp_cases)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}; "
        f"{len(groups)} structures; gap bound m/t_final with t_final = {SETTINGS.t_final:g}, "
        f"max_iter = {SETTINGS.max_iter}"
    )
    print(f"{'row':<10} {'flagged %':>10} {'refined %':>10} {'max |err| N':>12} {'cases/s':>10} {'x HiGHS':>8}")
    print(f"{'HiGHS':<10} {'':>10} {'':>10} {'':>12} {1 / t_lp:>10.0f} {1.0:>8.1f}")
    rows = (
        ("float32", dict(dtype=jnp.float32)),
        ("mixed", dict(precision="mixed")),
        ("float64", dict(dtype=jnp.float64)),
    )
    for name, kw in rows:
        sol = solve_all(groups, len(cases), **kw)
        secs = best_time(lambda kw=kw: solve_all(groups, len(cases), **kw), args.repeats)
        conv = sol["converged"]
        err = np.abs(sol["margin"][conv] - ref[conv]).max() if conv.any() else np.nan
        rate = len(cases) / secs
        print(
            f"{name:<10} {100 * (1 - conv.mean()):>10.2f} {100 * sol['refined'].mean():>10.2f} "
            f"{err:>12.2e} {rate:>10.0f} {rate * t_lp:>8.1f}"
        )


if __name__ == "__main__":
    main()
