"""StickyBot with pad feet (``gecko_jax.model.pads``, issue 44): what a pad costs per solve.

    python benchmarks/pads.py [--points 64] [--repeats 3]

StickyBot (Table I, full 3-D forces, the tail a hard support row) at ``--points`` random
inclines, each foot a pad of four toes over 90 deg, 16 tiles (the 'pads' experiment's feet), for
each load model: ``free`` (every tile a point contact: 64 contacts + the tail), ``elastic`` (one
6-unknown wrench contact a foot, 16 tiles' rows each), ``shared`` (one 3-unknown contact a foot),
against the point feet. Ours batched in one call (the default smoothed margin and the exact LP),
warm (after a warm-up call), best of ``--repeats``; against HiGHS re-solved warm through highspy
(one model, ``changeCoeff``; ``benchmarks/contacts.py``) on the same LPs built before the clock
starts. Prints microseconds a point, HiGHS' time over our exact LP's (above 1: ours is faster), and
the largest difference of the exact margins. NOTE: the exact LP of a ``free`` pad's 65 contacts runs
in the nullspace form (a dense Cholesky in ~190 unknowns an iteration: the block form takes the
smoothed margin alone, issue 42), so it is the slow row here.
"""

from __future__ import annotations

import argparse
import os
import platform

import jax

jax.config.update("jax_enable_x64", True)
import contacts  # noqa: E402  (benchmarks/contacts.py: HiGHS warm on the LP built from a scene)
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.model import pads  # noqa: E402
from gecko_jax.model import scene as sc  # noqa: E402

ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
TILE = gj.DirectionalAdhesion(1.0, 25.0, 3.0 / 16)  # a foot's F_max over its 16 tiles


def scenes(model: str, inclines):
    point = sc.from_robot(gj.stickybot(), ADH, 90.0, gj.stickybot_angles(10.0, 0.0), tail="support")
    g = sc.gravity_from_incline(np.deg2rad(inclines))
    if model == "point":
        return point.replace(gravity=g)
    feet = [c for c in point.contacts if c.name.startswith("foot")]
    cs = ()
    for c in feet:
        cs += pads.toe_pad(
            TILE, position=np.asarray(c.position), rotation=np.asarray(c.rotation), load_model=model, name=c.name
        ).contacts()
    tail = tuple(c for c in point.contacts if c.name == "tail")
    return sc.Scene(cs + tail, g, point.mass)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores; jax {jax.__version__} on "
        f"{jax.devices()[0].platform}; float64; warm-up + best of {args.repeats}; {args.points} points"
    )
    inclines = np.random.default_rng(0).uniform(0.0, 180.0, args.points)
    exact = gj.BarrierSettings.exact()
    print(
        f"{'feet':>8} {'contacts':>8} {'rows':>6} {'smoothed us':>12} {'exact us':>10} {'highspy us':>11} "
        f"{'highspy/exact':>14} {'max |d - d_highs| N':>20}"
    )
    for model in ("point", "shared", "elastic", "free"):
        s = scenes(model, inclines)
        t_s = contacts.best(lambda s=s: gj.solve_scene(s).margin, args.repeats)
        t_e = contacts.best(lambda s=s: gj.solve_scene(s, settings=exact).lower, args.repeats)
        flat = sc.broadcast_flat(s, (args.points,), np.float64)
        lps = [contacts.dense_lp(sc.take(flat, i)) for i in range(args.points)]
        t_h = contacts.best(lambda lps=lps: contacts.highspy_change(lps), args.repeats)
        d = np.asarray(gj.solve_scene(s, settings=exact).lower)
        h = contacts.highspy_change(lps)
        us = 1e6 / args.points
        print(
            f"{model:>8} {s.n_contacts:>8} {s.n_rows:>6} {t_s * us:>12.1f} {t_e * us:>10.1f} {t_h * us:>11.1f} "
            f"{t_h / t_e:>13.2f}x {np.nanmax(np.abs(d - h)):>20.2e}"
        )


if __name__ == "__main__":
    main()
