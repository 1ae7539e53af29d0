"""The fastest safe motion along a path (``gecko_jax.analyses.motion``, issue 45) against toppra.

    python benchmarks/motion.py [--points 200] [--repeats 5]

StickyBot turning 90 deg in place on the wall (its stance fixed), ``--points`` grid points. Both
TOPP-RA implementations get the same constraints: each grid point's certified inner polygon of
``(sddot, sdot^2)`` in H-form (from ``path_polygons``, timed once here as what only ours does:
every grid point's polygon from batched exact load LPs). Timed warm (a warm-up call), best of
``--repeats``:

* ours: ``motion.topp`` (the backward controllable sets and the forward pass, one compiled
  program; each step's 2-variable LP by its vertices);
* toppra 0.6: ``TOPPRA(...).compute_parameterization(0, 0)`` with the seidel solver wrapper, after
  building its constraint object (``compute_constraint_params`` per call, in Python, as toppra
  does for its own constraints; included: it is part of each toppra solve).

Prints ms, the ratio, and the two profiles' largest difference in sdot and duration.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import contacts  # noqa: E402  (benchmarks/contacts.py: best of N, warm)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import toppra  # noqa: E402
import toppra.algorithm  # noqa: E402
import toppra.constraint as tc  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.analyses import motion  # noqa: E402
from gecko_jax.model import scene as sc  # noqa: E402

WALL = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


class Polygons(tc.LinearConstraint):
    """toppra's canonical linear constraint ``F_i (u, x) <= g_i`` (a = (1, 0), b = (0, 1), c = 0)."""

    def __init__(self, G, h):
        super().__init__()
        self.G, self.h = G, h
        self.identical = False
        self.discretization_type = tc.DiscretizationType.Collocation

    def compute_constraint_params(self, path, gridpoints, *args, **kwargs):
        n = len(gridpoints)
        return np.tile([1.0, 0.0], (n, 1)), np.tile([0.0, 1.0], (n, 1)), np.zeros((n, 2)), self.G, self.h, None, None


def _ms(fn, repeats):
    return 1e3 * contacts.best(fn, repeats)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    body = sc.from_robot(gj.stickybot(), gj.DirectionalAdhesion(1.0, 25.0, 3.0), 90.0, [0.0, 0.0, 180.0, 180.0])
    world = sc.rotate_scene(body, WALL)

    def pose(s):
        c, t = jnp.cos(jnp.pi / 2 * s), jnp.sin(jnp.pi / 2 * s)
        return jnp.zeros(3) + 0.0 * s, jnp.asarray(WALL) @ jnp.array([[c, -t, 0.0], [t, c, 0.0], [0.0, 0.0, 1.0]])

    s = np.linspace(0.0, 1.0, args.points)
    path = motion.body_path(pose, [(1.0, world)], s, 0.45, motion.STICKYBOT_INERTIA)
    t = time.perf_counter()
    polys = motion.path_polygons(path, floor=0.1, u_max=400.0, x_max=400.0)
    t_poly_cold = time.perf_counter() - t
    t_poly = _ms(lambda: motion.path_polygons(path, floor=0.1, u_max=400.0, x_max=400.0), args.repeats)
    inner = [p.inner for p in polys]
    k = max(len(p) for p in inner)
    Gh = [motion.h_form(p, k) for p in inner]
    G, h = np.stack([g for g, _ in Gh]), np.stack([x for _, x in Gh])
    ta_path = toppra.SplineInterpolator(s, np.zeros((len(s), 1)))

    def ours():
        return jax.block_until_ready(motion.topp(inner, s).sdot)

    core = jax.jit(motion.topp_unchecked)

    def ours_core():  # the recursion alone, on H-forms already built
        return jax.block_until_ready(core(G, h, s).sdot)

    def theirs():
        inst = toppra.algorithm.TOPPRA([Polygons(G, h)], ta_path, gridpoints=s, solver_wrapper="seidel")
        return inst.compute_parameterization(0.0, 0.0)[1]

    t_ours, t_theirs, t_core = _ms(ours, args.repeats), _ms(theirs, args.repeats), _ms(ours_core, args.repeats)
    sd_o, sd_t = np.asarray(ours()), np.asarray(theirs())
    dur_o = float(np.sum(2 * np.diff(s) / (sd_o[:-1] + sd_o[1:])))
    dur_t = float(np.sum(2 * np.diff(s) / (sd_t[:-1] + sd_t[1:])))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, jax {jax.__version__}, toppra 0.6, float64")
    print(f"path: {args.points} grid points, polygons of up to {k} edges (90 deg yaw turn on the wall, floor 0.1 N)")
    print(
        f"polygons (ours only; {args.points} grid points' certified projections): {t_poly:.0f} ms warm, "
        f"{1e3 * t_poly_cold:.0f} ms cold"
    )
    print(
        f"TOPP-RA on the same polygons: ours {t_ours:.3f} ms (the recursion alone {t_core:.3f} ms), "
        f"toppra {t_theirs:.3f} ms; toppra / ours {t_theirs / t_ours:.2f}x ({t_theirs / t_core:.2f}x the recursion)"
    )
    print(
        f"max |sdot ours - toppra| = {np.max(np.abs(sd_o - sd_t)):.2e} 1/s; durations {dur_o:.6f} s and {dur_t:.6f} s"
    )


if __name__ == "__main__":
    main()
