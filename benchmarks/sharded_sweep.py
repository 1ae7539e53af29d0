"""One grid in one process vs the same grid split over shards by Hydra's submitit_local launcher.

    python benchmarks/sharded_sweep.py [--shards 2] [--repeats 3] [--incline-step 1.8]

Both rows: one warm-up run (fills the compile cache), then the best of ``--repeats``
wall times, each on a fresh store. Prints the machine's cores and the ratio.
Needs the ``slurm`` (or ``test``) extra for the submitit launcher.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

EXE = os.path.join(os.path.dirname(sys.executable), "gecko-sweep")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shards", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--incline-step", type=float, default=1.8, help="1.8 deg: 101 x 100 x 100 = 1.01 M points")
    args = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="gecko-shards-")
    grid = [
        "experiment=grid",
        "~experiment.axes.mu",
        "+experiment.axes.front={start:0,stop:99,step:1}",
        "+experiment.axes.rear={start:0,stop:99,step:1}",
        f"experiment.axes.incline_deg.step={args.incline_step}",
        "solver.progress=false",
        "experiment.check_points=0",
    ]
    shards = ",".join(str(i) for i in range(args.shards))
    rows = {
        "one process": lambda d: [EXE, *grid, f"hydra.run.dir={d}/run", f"sweep.store_dir={d}/store"],
        f"{args.shards} shards (submitit_local)": lambda d: [
            EXE,
            "-m",
            "hydra/launcher=submitit_local",
            *grid,
            f"sweep.num_shards={args.shards}",
            f"sweep.shard={shards}",
            f"sweep.store_dir={d}/store",
            f"hydra.sweep.dir={d}/multirun",
        ],
    }
    best = {}
    for name, cmd in rows.items():
        times = []
        for k in range(args.repeats + 1):  # k = 0: warm-up
            d = os.path.join(tmp, f"{len(best)}-{k}")
            t = time.perf_counter()
            subprocess.run(cmd(d), check=True, capture_output=True)
            if k:
                times.append(time.perf_counter() - t)
            shutil.rmtree(d, ignore_errors=True)
        best[name] = min(times)
    base = best["one process"]
    print(
        f"machine: {os.cpu_count()} cores; grid: incline step {args.incline_step} deg x 100 x 100; "
        f"best of {args.repeats} after a warm-up"
    )
    for name, t in best.items():
        print(f"{name:32s} {t:7.2f} s wall   {base / t:5.2f}x one process")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
