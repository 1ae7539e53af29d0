"""The simplex's chunk size: why :data:`gecko_jax.solve._simplex.CHUNK_ELEMENTS` is small.

    python benchmarks/simplex.py [--batch 40960] [--robot stickybot|hexapod] [--repeats 5]

``gecko_jax.margin`` with ``BarrierSettings.exact(method="simplex")`` at several
``Schedule.loop_points`` values (points a ``while_loop``), the solver's own choice
(``loop_points=None``: :func:`gecko_jax.solve.chunk_points`) and the exact interior point at
its own choice beside it, on ``throughput.py``'s random configurations; one process pinned to
``--cores`` cores, each row compiled once, then timed in interleaved rounds after a warm-up
pass, best of ``--repeats``. Also the pivots a point takes and a chunk takes (its slowest
point's), and the largest difference from the interior point's margin (its bracket is at
most 1e-7 N wide).
"""

from __future__ import annotations

import argparse
import os
import platform

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("--batch", type=int, default=40_960)
ap.add_argument("--robot", default="stickybot")
ap.add_argument("--chunks", type=int, nargs="*", default=[8, 16, 32, 64, 256])
ap.add_argument("--cores", type=int, default=1, help="pin the process to this many cores")
ap.add_argument("--repeats", type=int, default=5)
ARGS = ap.parse_args()
# Before JAX starts: XLA's thread pool inherits the mask.
os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: ARGS.cores]))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import robots  # noqa: E402
from throughput import ADH, Rounds  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax import solve as solver  # noqa: E402
from gecko_jax.model import scene  # noqa: E402


def main():
    robot = robots.load(ARGS.robot)
    rng = np.random.default_rng(1)
    n = ARGS.batch
    inc = jnp.asarray(rng.uniform(0, 180, n))
    ang = jnp.asarray(rng.uniform(-180, 180, (n, robot.n_feet)))
    structure = scene.from_robot(robot, ADH, 0.0, np.zeros(robot.n_feet)).structure()
    own = gj.BarrierSettings.exact(method="simplex")
    interior = gj.BarrierSettings.exact()
    rows = [(f"simplex, chunks of {k}", own, gj.Schedule(loop_points=k)) for k in ARGS.chunks]
    rows.append((f"simplex, its own chunks ({solver.chunk_points(n, structure, own)})", own, gj.Schedule()))
    rows.append(
        (f"interior point, its own chunks ({solver.chunk_points(n, structure, interior)})", interior, gj.Schedule())
    )
    rounds = Rounds()
    fns = []
    for _, settings, schedule in rows:
        f = jax.jit(lambda i, a, s=settings, h=schedule: gj.solve_margin(robot, ADH, i, a, settings=s, schedule=h))
        fns.append(f)
        rounds.add(lambda f=f: jax.block_until_ready(f(inc, ang)))
    rounds.run(ARGS.repeats)
    ref = fns[-1](inc, ang)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, this process on {ARGS.cores}; "
        f"jax {jax.__version__}; {ARGS.robot} ({structure.n_rows} rows), {n} random configurations, float64 exact; "
        f"best of {ARGS.repeats} interleaved rounds after a warm-up"
    )
    print(f"{'row':<44}{'us a point':>11}{'steps a point':>14}{'a chunk':>9}{'flagged':>9}{'max |d - interior|':>20}")
    for k, ((name, settings, schedule), f) in enumerate(zip(rows, fns, strict=True)):
        sol = f(inc, ang)
        it = np.asarray(sol.iterations)
        chunk = solver.chunk_points(n, structure, settings, schedule=schedule)
        per_chunk = it[: n - n % chunk].reshape(-1, chunk).max(1).mean()
        diff = np.nanmax(np.abs(np.asarray(sol.margin) - np.asarray(ref.margin)))
        print(
            f"{name:<44}{rounds.best[k] / n * 1e6:>11.2f}{it.mean():>14.2f}{per_chunk:>9.2f}"
            f"{1 - np.mean(np.asarray(sol.converged)):>9.3%}{diff:>20.1e}"
        )


if __name__ == "__main__":
    main()
