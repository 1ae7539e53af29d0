"""What a slider move of the 3D view costs (``gecko_jax.workflows.view``, issue 46), warm.

    python benchmarks/view.py [--repeats 20]

StickyBot on the wall (Table I feet, a tail): the margin re-solved (``gecko_jax.solve_scene``, the
default smoothed solve) against HiGHS on the same scene (``reference.lp_scene``, scipy's
``linprog``); the drawing's arrays (``draw``: polytopes by Qhull, surfaces, arrows); and one
slider move of a served view end to end on the server (``Viewer.set``: the scene edited, solved,
drawn and sent to the page's scene tree; no browser connected, so the page's own WebGL frame is
not in it). Each warm (a warm-up call first), best of ``--repeats``, in ms.
"""

from __future__ import annotations

import argparse
import os
import platform

import jax

jax.config.update("jax_enable_x64", True)
import contacts  # noqa: E402  (benchmarks/contacts.py: best of N, warm)
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.model import scene as sc  # noqa: E402
from gecko_jax.solve import reference  # noqa: E402
from gecko_jax.workflows import view as v  # noqa: E402


def _ms(fn, repeats):
    return 1e3 * contacts.best(fn, repeats)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    scene = sc.from_robot(gj.stickybot(), gj.DirectionalAdhesion(1.0, 25.0, 3.0), 90.0, [0.0, 0.0, 180.0, 180.0])
    one = jax.tree_util.tree_map(np.asarray, scene)
    sol = gj.solve_scene(scene)
    forces = np.asarray(sol.forces)
    t_solve = _ms(lambda: jax.block_until_ready(gj.solve_scene(scene).margin), args.repeats)
    t_highs = _ms(lambda: reference.lp_scene(one), args.repeats)
    t_draw = _ms(lambda: v.draw(one, forces), args.repeats)
    values = iter(np.tile([95.0, 100.0], 10_000))
    with v.Viewer((v.ViewCase("wall", scene),), port=0) as viewer:
        t_move = _ms(lambda: viewer.set("incline", next(values)), args.repeats)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, float64")
    print(
        f"solve_scene (smoothed, warm): {t_solve:8.3f} ms   HiGHS (scipy linprog): {t_highs:8.3f} ms   "
        f"ratio {t_highs / t_solve:.1f}x"
    )
    print(f"draw (polytopes, surfaces, arrows): {t_draw:8.3f} ms")
    print(f"one slider move (edit, solve, draw, send): {t_move:8.3f} ms")


if __name__ == "__main__":
    main()
