"""Latency: what a researcher waits for in a fresh process (the compiler, not the solve).

    python benchmarks/latency.py [--repeats 3]

Every cold row runs in a fresh Python subprocess with an empty, private cache
directory (JAX's persistent compilation cache is off unless a program turns
it on; ``XDG_CACHE_HOME`` points at an empty folder besides) and reports the
best of ``--repeats`` subprocesses. Rows, each timed after the previous one in
the same subprocess:

* ``import gecko_jax``;
* the first ``margin`` of StickyBot (smoothed, float64, one point);
* a new robot structure: the hexapod's first margin after StickyBot's;
* the first gradient (``jax.grad`` of StickyBot's margin in its foot positions);
* the first exact margin of the StickyBot-like URDF robot with torque rows
  (``gj.leg_scene``, a structure of its own: 4 contacts of 16 rows and a tail);
* one warm point: StickyBot's margin again, the best of 50 calls after a warm-up;
* the first small grid: ``gecko_jax.workflows.sweeps.grid`` of StickyBot over 37 inclines (0-180 deg,
  5 deg apart: one call of 64 points, compiled for latency, ``RunOptions.for_points``);
* the first climbing step: ``gecko_jax.analyses.gait.max_margin`` over StickyBot's trot (30 samples)
  and ``least_effort`` after it (two programs, the barrier QP's);
* the first gradient as a process's first call (a subprocess of its own: no margin before it).

The first gradient after a margin of the same structure reuses that margin's
compilation for its forward and compiles the adjoint alone (``gecko_jax.solve.jit_by_size``);
as a first call it compiles both.

The issue's targets (issue 21): first margin <= 1.0 s after import, a new
structure <= 1.0 s, the first gradient <= 1.5 s, one warm point <= 1 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile

import robots  # benchmarks/robots.py (this script's folder is on sys.path)

CHILD = r"""
import json, time
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import gecko_jax as gj
out = {"import": time.perf_counter() - t0}
adh = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
ang = gj.stickybot_angles(0.0, 180.0)

def timed(key, f):
    t = time.perf_counter()
    jax.block_until_ready(f())
    out[key] = time.perf_counter() - t

timed("first_margin", lambda: gj.margin(gj.stickybot(), adh, 90.0, ang))
hexa = gj.Robot(np.array(HEXAPOD["feet"]), HEXAPOD["mass"], np.array(HEXAPOD["tail"]))
timed("new_structure", lambda: gj.margin(hexa, adh, 90.0, np.array([0.0, 0.0, 0.0, 0.0, 180.0, -180.0])))

def m_of(fp):
    return gj.margin(gj.stickybot(foot_positions=fp), adh, 90.0, ang)

timed("first_gradient", lambda: jax.grad(m_of)(jax.numpy.asarray(gj.model.robot.STICKYBOT_FOOT_POSITIONS)))
robot = gj.load_urdf(URDF, ["fr_foot", "fl_foot", "rl_foot", "rr_foot"], tail="tail_tip")
q = gj.model.legs.zero_posture(robot)
pads = gj.DirectionalAdhesion(1.0, 25.0, 15.0)
timed("first_legs_exact", lambda: gj.solve_scene(gj.leg_scene(robot, q, pads, 90.0, ang),
                                                 settings=gj.BarrierSettings.exact()).margin)
jax.block_until_ready(gj.margin(gj.stickybot(), adh, 90.0, ang))
best = float("inf")
for _ in range(50):
    t = time.perf_counter()
    jax.block_until_ready(gj.margin(gj.stickybot(), adh, 90.0, ang))
    best = min(best, time.perf_counter() - t)
out["warm_point"] = best
from gecko_jax.analyses import gait
from gecko_jax.workflows import sweeps
spec = sweeps.GridSpec(gj.stickybot(), adh, {"incline_deg": np.arange(0.0, 181.0, 5.0)})
timed("first_small_grid", lambda: sweeps.grid(spec, sweeps.RunOptions(progress=False))["margin"].values)
step = gait.trot_step(gj.stickybot(), stride_hz=1.0, samples_per_phase=4)
adh15 = gj.DirectionalAdhesion(1.0, 15.0, 3.0)
timed("first_step", lambda: (gait.max_margin(gj.stickybot(), adh15, step, lateral_internal=False).value,
                             gait.least_effort(gj.stickybot(), adh15, step, 0.08, lateral_internal=False).value))
print("RESULT" + json.dumps(out))
"""

CHILD_GRADIENT = r"""
import json, time
t0 = time.perf_counter()
import jax
jax.config.update("jax_enable_x64", True)
import gecko_jax as gj
adh = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
ang = gj.stickybot_angles(0.0, 180.0)
fp = jax.numpy.asarray(gj.model.robot.STICKYBOT_FOOT_POSITIONS)
t = time.perf_counter()
jax.block_until_ready(jax.grad(lambda x: gj.margin(gj.stickybot(foot_positions=x), adh, 90.0, ang))(fp))
print("RESULT" + json.dumps({"gradient_first_call": time.perf_counter() - t}))
"""

ROWS = [
    ("import", "import gecko_jax", None),
    ("first_margin", "first margin (StickyBot, smoothed)", 1.0),
    ("new_structure", "new robot structure (hexapod)", 1.0),
    ("first_gradient", "first gradient (d margin / d foot positions)", 1.5),
    ("first_legs_exact", "first exact margin, URDF legs (torque rows)", None),
    ("warm_point", "one warm point (best of 50)", 1e-3),
    ("gradient_first_call", "first gradient as the first call (own process)", None),
    ("first_small_grid", "first small grid (37 inclines, sweeps.grid)", None),
    ("first_step", "first climbing step (trot: max margin, least effort)", None),
]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    urdf = os.path.join(root, "configs", "robot", "stickybot_legs.urdf")
    # The hexapod of configs/robot/hexapod.yaml, read here so that the child imports nothing more.
    hexapod = robots.load("hexapod")
    hexa = {
        "feet": hexapod.foot_positions.tolist(),
        "mass": float(hexapod.mass),
        "tail": hexapod.tail_position.tolist(),  # pyright: ignore[reportOptionalMemberAccess]
    }
    runs = []
    for _ in range(args.repeats):
        run: dict = {}
        for child in (CHILD, CHILD_GRADIENT):
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, XDG_CACHE_HOME=cache, JAX_COMPILATION_CACHE_DIR="")
                res = subprocess.run(
                    [sys.executable, "-c", f"URDF = {urdf!r}\nHEXAPOD = {hexa!r}\n" + child],
                    capture_output=True,
                    text=True,
                    env=env,
                    check=True,
                )
                line = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT")][-1]
                run.update(json.loads(line[len("RESULT") :]))
        runs.append(run)
    import jax

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.python_implementation()} "
        f"{platform.python_version()}, jax {jax.__version__}; fresh subprocesses, empty caches, best of {args.repeats}"
    )
    print(f"{'row':48s} {'best (s)':>10s} {'all runs (s)':>28s} {'target (s)':>11s}")
    for key, label, target in ROWS:
        vals = [r[key] for r in runs]
        shown = ", ".join(f"{v:.4f}" if v < 0.1 else f"{v:.2f}" for v in vals)
        best = min(vals)
        best_s = f"{best:.4f}" if best < 0.1 else f"{best:.2f}"
        print(f"{label:48s} {best_s:>10s} {shown:>28s} {'' if target is None else f'{target:g}':>11s}")


if __name__ == "__main__":
    main()
