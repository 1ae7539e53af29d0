"""Where a batched solve's time goes, kernel by kernel (XLA:CPU's own trace events).

    python benchmarks/kernels.py [--robot stickybot|hexapod] [--batch 40000] [--dtype float64]
                                 [--exact] [--top 25] [--cores 1]

Compiles ``jit(solve_margin)`` over random configurations (incline in [0, 180], foot angles
in [-180, 180], lateral internal forces) with ``xla_cpu_enable_xprof_traceme``, runs it once
to warm up, then ``--repeats`` times under ``jax.profiler.trace`` and prints each XLA kernel's
time per solve (the sum of its trace events over the repeats, divided by them) and its calls
per solve. Kernels called once per interior-point iteration sit inside the ``while`` loop;
the rest is the straight-line part (rows, basis products, certificate, forces). The profile
adds about 0.6 us an event, so its totals run 10-30% above an untimed solve; the ranking
is what it is for. This is a profile, not a benchmark: ``throughput.py`` gives rates.

A kernel's time includes whatever XLA fused into it: a fused producer is computed again in
each consumer that needs it, so a kernel that looks like a reduction may be spending its time
on the products feeding it (docs/solver.md, "Where an iteration goes").
"""

from __future__ import annotations

import argparse
import collections
import glob
import gzip
import json
import os
import platform
import tempfile

import robots  # benchmarks/robots.py (this script's folder is on sys.path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", choices=robots.NAMES, default="stickybot")
    ap.add_argument("--batch", type=int, default=40000)
    ap.add_argument("--dtype", choices=["float64", "float32"], default="float64")
    ap.add_argument("--exact", action="store_true", help="the exact LP mode (default: smoothed)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--top", type=int, default=25, help="kernels listed")
    ap.add_argument("--cores", type=int, default=None, help="pin the process to this many cores")
    args = ap.parse_args()
    if args.cores:
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: args.cores]))

    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    import gecko_jax as gj

    rng = np.random.default_rng(0)
    robot = robots.load(args.robot)
    dtype = np.dtype(args.dtype)
    inc = rng.uniform(0, 180, args.batch).astype(dtype)
    ang = rng.uniform(-180, 180, (args.batch, robot.n_feet)).astype(dtype)
    adhesion = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
    settings = gj.BarrierSettings.exact() if args.exact else gj.BarrierSettings.for_dtype(dtype)

    def solve(i, a):
        return gj.solve_margin(robot, adhesion, i, a, settings=settings).lower

    f = jax.jit(solve, compiler_options={"xla_cpu_enable_xprof_traceme": True})
    jax.block_until_ready(f(inc, ang))
    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d, create_perfetto_trace=True):
            for _ in range(args.repeats):
                jax.block_until_ready(f(inc, ang))
        (path,) = glob.glob(os.path.join(d, "**", "*.trace.json.gz"), recursive=True)
        with gzip.open(path) as fh:
            trace = json.load(fh)
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    total: collections.Counter = collections.Counter()
    calls: collections.Counter = collections.Counter()
    for e in events:
        if e.get("ph") == "X":
            total[e["name"]] += e.get("dur", 0.0)
            calls[e["name"]] += 1
    # The host's Python frames and the executor's own spans are not kernels.
    kernels = {k for k in total if not k.startswith(("$", "ThunkExecutor"))}
    loops = [k for k in kernels if k.startswith("while")]
    per = args.repeats * 1e3  # microseconds summed over repeats -> ms per solve
    solve_ms = max((total[k] for k in total if k.startswith("ThunkExecutor::Execute (wait")), default=0.0) / per
    # A kernel run more often than the loops themselves runs inside one: once an iteration.
    runs = sum(calls[k] for k in loops) // args.repeats
    in_loop = [k for k in kernels if calls[k] // args.repeats > runs and k not in loops]
    iterations = collections.Counter(calls[k] // args.repeats for k in in_loop).most_common(1)
    iterations = iterations[0][0] if iterations else 0
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, this process on "
        f"{len(os.sched_getaffinity(0))}; jax {jax.__version__}; {args.robot}, {args.batch} points, "
        f"{args.dtype}, {'exact' if args.exact else 'smoothed'}; {args.repeats} profiled solves"
    )
    print(
        f"solve {solve_ms:.1f} ms; while loops {sum(total[k] for k in loops) / per:.1f} ms "
        f"({runs} loops, {iterations} chunk-iterations a solve, {len(in_loop)} kernels each: "
        f"{sum(total[k] for k in in_loop) / per:.1f} ms); straight-line kernels "
        f"{sum(total[k] for k in kernels if k not in loops and k not in in_loop) / per:.1f} ms"
    )
    print(f"{'kernel':40s} {'ms/solve':>9s} {'calls/solve':>12s} {'us/call':>8s}")
    ranked = sorted((k for k in kernels if k not in loops), key=lambda k: -total[k])
    for k in ranked[: args.top]:
        n = calls[k] / args.repeats
        print(f"{k[:40]:40s} {total[k] / per:9.2f} {n:12.0f} {total[k] / args.repeats / n:8.1f}")


if __name__ == "__main__":
    main()
