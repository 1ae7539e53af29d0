"""Why two host devices give about 1.3x one: where the cores go (issue 21).

    python benchmarks/scaling.py [--batch 40000] [--repeats 5]

Every row runs ``jit(margin)`` (float64, smoothed, StickyBot's random
configurations as in ``throughput.py``) in fresh subprocesses, each with a
warm-up pass and the best of ``--repeats`` timed passes, and reports the
aggregate rate:

* one process pinned to one core (``os.sched_setaffinity``), one device;
* two processes at once, each pinned to its own core: what two cores give
  with nothing shared but the machine (no JAX threads, no sharding);
* one process on every core, one device (the benchmark's "1 device" row);
* one process on every core, one device per core (``shard_map``: "2 devices").

If the two pinned processes give twice one, the cores scale and memory
bandwidth is not the wall; the "1 device" row then says how much of the second
core one XLA device already takes by itself.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys

CHILD = r"""
import os, sys, json, time
cores, devices, n, repeats = (int(a) for a in sys.argv[1:5])
if cores:
    os.sched_setaffinity(0, {cores - 1})
import gecko_jax
gecko_jax.use_host_devices(devices)
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
import gecko_jax as gj
from jax.sharding import Mesh, PartitionSpec as P
adh, rb = gj.DirectionalAdhesion(1.0, 25.0, 3.0), gj.stickybot()
rng = np.random.default_rng(0)
inc, ang = jax.numpy.asarray(rng.uniform(0, 180, n)), jax.numpy.asarray(rng.uniform(-180, 180, (n, 4)))
f = lambda i, a: gj.margin(rb, adh, i, a)
if devices > 1:
    mesh = Mesh(np.array(jax.devices()[:devices]), ("b",))
    f = jax.shard_map(f, mesh=mesh, in_specs=(P("b"), P("b")), out_specs=P("b"))
f = jax.jit(f)
m = jax.block_until_ready(f(inc, ang))
assert not np.isnan(np.asarray(m)).any()
print("READY", flush=True)
sys.stdin.readline()  # the parent starts every child's timed passes together
best = float("inf")
for _ in range(repeats):
    t = time.perf_counter()
    jax.block_until_ready(f(inc, ang))
    best = min(best, time.perf_counter() - t)
print("RESULT" + json.dumps(n / best))
"""


def _spawn(cores: int, devices: int, args) -> subprocess.Popen:
    # cores: 0 = every core, k >= 1 = pinned to core k - 1.
    cmd = [sys.executable, "-c", CHILD, str(cores), str(devices), str(args.batch), str(args.repeats)]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def _run(*procs: subprocess.Popen) -> list[float]:
    """Wait until every child has compiled and warmed up, then time them together."""
    for p in procs:
        assert p.stdout is not None
        while p.stdout.readline().strip() != "READY":
            if p.poll() is not None:
                raise RuntimeError(f"child failed ({p.returncode})")
    for p in procs:
        assert p.stdin is not None
        p.stdin.write("go\n")
        p.stdin.flush()
    return [_rate(p) for p in procs]


def _rate(proc: subprocess.Popen) -> float:
    out, _ = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"child failed ({proc.returncode})")
    return float(json.loads(next(ln for ln in out.splitlines() if ln.startswith("RESULT"))[6:]))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=40_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    n_cores = len(os.sched_getaffinity(0))
    if n_cores < 2:
        raise SystemExit("scaling.py needs at least 2 cores")
    print(f"machine: {platform.machine()}, {n_cores} cores; batch {args.batch}; warm-up + best of {args.repeats}")
    (one,) = _run(_spawn(1, 1, args))
    two = _run(_spawn(1, 1, args), _spawn(2, 1, args))
    (dev1,) = _run(_spawn(0, 1, args))
    (devn,) = _run(_spawn(0, n_cores, args))
    rows = [
        ("1 process pinned to 1 core, 1 device", one),
        ("2 processes at once, each pinned to its core (sum)", sum(two)),
        ("1 process, every core, 1 device", dev1),
        (f"1 process, every core, {n_cores} devices (shard_map)", devn),
    ]
    print("| row | margins/s | vs one core |\n|---|---:|---:|")
    for name, r in rows:
        print(f"| {name} | {r:,.0f} | {r / one:.2f}x |")


if __name__ == "__main__":
    main()
