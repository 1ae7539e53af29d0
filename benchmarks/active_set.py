"""A grid neighbour's active set as the exact LP's answer: how often one KKT solve certifies it.

    python benchmarks/active_set.py [--grids fig8 fig9 incline_map] [--lp 500]

Issue 21 asked whether, on a smooth grid, a point's neighbour's active set is a good guess
for the exact LP, certified by one KKT solve. This measures how often it is, on the grids
of ``warm_start.py`` (StickyBot, Table I's foot). It reads the solver's own LP (private
names of :mod:`gecko_jax.solve`: ``max d s.t. s = B z + c >= 0`` over the nullspace
unknowns ``z``, ``d = z[-1]``), solves it at every point with the exact interior point
(``BarrierSettings.exact()``) and takes a point's **active set** as its rows with slack
below 1e-7 N. Each point then takes its predecessor's active set on the grid's last axis
and makes one KKT solve of it:

* ``z`` from the active rows, ``B_a z = -c_a`` (least squares: at a degenerate vertex more
  rows are active than there are unknowns);
* multipliers ``lam >= 0`` on them with ``B_a^T lam = -e_d`` (non-negative least squares).

It is **certified** when ``z`` is feasible (every slack >= -1e-9 N), ``lam`` solves its
equations (residual <= 1e-9) and the duality gap ``lam . s_a`` is at most 1e-9 N: then
``z[-1]`` is d* within about 1e-9 N, by weak duality (``d = lam . c - lam . s``), and the
script checks it against the bracket the exact solve certifies and against HiGHS (``--lp`` points of
the certified ones, evenly spaced, ``gecko_jax.solve.reference.lp_margin``).

Columns: the exact solve's mean iterations; the share certified by the point's own active
set (what any guess can reach), by its predecessor's, and, for every other point along
the last axis, by either neighbour's (a two-pass layout: solve the even points, guess the
odd ones); the share of steps (last-axis indices) at which every run is certified: the
warm-start layout (``Schedule(warm_start=True)``, a step's runs side by side) saves
its step's interior-point loop only at those steps, since the loop runs until its slowest
point stops. Counts, not timings: no row is timed.
"""

from __future__ import annotations

import argparse
import os
import platform

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import nnls  # noqa: E402
from warm_start import ADH, ROBOT, grids  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax import solve as engine  # noqa: E402
from gecko_jax.analyses import margin  # noqa: E402
from gecko_jax.model import scene as sc  # noqa: E402
from gecko_jax.model.contact import limit_rows  # noqa: E402
from gecko_jax.solve import _form, reference  # noqa: E402

ACTIVE = 1e-7  # N: a row of the exact solution whose slack is below this is active
TOL = 1e-9  # N: feasibility, multiplier residual and duality gap of a certified vertex


def exact_lp(inc, ang, lateral):
    """The grid's LP rows ``B (m, K, n)``, ``c (m, n)`` and its exact solution ``(z, lam, it, lower, upper)``."""
    settings = gj.BarrierSettings.exact()
    A, p = limit_rows(ADH)
    scene = margin._robot_scene(ROBOT, A, p, inc, ang, bool(lateral), jnp.float64)
    batch = sc.batch_shape(scene)
    flat = sc.broadcast_flat(scene, batch, jnp.float64)
    basis, per_point = engine.scene_basis(scene, flat, jnp.float64)
    static = engine.static_of(scene, settings, shared_basis=not per_point)
    B, c, _ = jax.jit(lambda f, b: _form._chunk_rows(f, b, static))(flat, basis)
    mask = np.asarray(static.mask)

    def solve(B, c):
        z, lam, it = engine.interior_point(B, c, settings, mask)
        # The bracket the solve certifies at its iterate (solve_margin's, before its equilibrium check).
        lower, upper = engine.certificate(B, c, z, lam, settings, mask)[:2]
        return z, lam, it, lower, upper

    return tuple(np.asarray(x) for x in (B, c) + jax.jit(solve)(B, c))


def certify(B, c, active):
    """``(certified (n,), d (n,))``: one KKT solve of each point's guessed active rows ``active (m, n)``."""
    m, K, n = B.shape
    e = np.zeros(K)
    e[-1] = 1.0
    ok = np.zeros(n, bool)
    d = np.full(n, np.nan)
    for i in range(n):
        rows = np.flatnonzero(active[:, i])
        if rows.size == 0:
            continue
        Ba, ca = B[rows, :, i], c[rows, i]
        z = np.linalg.lstsq(Ba, -ca, rcond=None)[0]
        s = B[:, :, i] @ z + c[:, i]
        lam, res = nnls(Ba.T, -e)
        ok[i] = s.min() >= -TOL and res <= TOL and lam @ s[rows] <= TOL
        d[i] = z[-1]
    return ok, d


def neighbours(active, k):
    """Each point's neighbour's active rows ``k`` steps back along the last axis of the grid
    ``active (m, *grid)`` (a point at the edge keeps its own), flattened to ``(m, n)``."""
    a = np.roll(active, k, axis=-1)
    edge = slice(0, k) if k > 0 else slice(k, None)
    a[..., edge] = active[..., edge]
    return a.reshape(active.shape[0], -1)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grids", nargs="*", default=["fig8", "fig9", "incline_map"])
    ap.add_argument("--lp", type=int, default=500, help="certified points of each grid checked against HiGHS")
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores; jax {jax.__version__}; float64, "
        f"exact LP; active rows: slack < {ACTIVE:g} N; certified: slacks >= -{TOL:g} N, "
        f"multiplier residual and gap <= {TOL:g}"
    )
    print(
        f"{'grid':<18}{'points':>8}{'it exact':>9}{'own set':>9}{'predecessor':>12}"
        f"{'either (odd)':>13}{'steps all':>10}{'max |d - lower|':>16}{'in bracket':>11}{'max |d - HiGHS|':>16}"
    )
    for name, (inc, ang, lateral) in grids().items():
        if name not in args.grids:
            continue
        B, c, z, lam, it, lower, upper = exact_lp(inc, ang, lateral)
        m, _, n = B.shape
        shape = inc.shape
        active = (np.einsum("mkn,kn->mn", B, z) + c < ACTIVE).reshape((m,) + shape)

        own, _ = certify(B, c, active.reshape(m, n))
        pred, d = certify(B, c, neighbours(active, 1))
        succ, _ = certify(B, c, neighbours(active, -1))
        either = (pred | succ).reshape(shape)[..., 1::2]
        steps = np.all(pred.reshape(-1, shape[-1]), axis=0)
        lo, up = lower.reshape(-1)[pred], upper.reshape(-1)[pred]
        inside = np.all((d[pred] >= lo - TOL) & (d[pred] <= up + TOL))
        pick = np.flatnonzero(pred)[np.linspace(0, pred.sum() - 1, min(args.lp, int(pred.sum()))).astype(int)]
        flat_inc = np.broadcast_to(inc, shape).reshape(-1)[pick]
        flat_ang = ang.reshape(-1, ang.shape[-1])[pick]
        highs = np.asarray(reference.lp_margin(ROBOT, ADH, flat_inc, flat_ang, lateral_internal=lateral))
        print(
            f"{name + ' ' + 'x'.join(map(str, shape)):<18}{n:>8}{it.mean():>9.2f}{own.mean():>9.1%}"
            f"{pred.mean():>12.1%}{either.mean():>13.1%}{steps.mean():>10.1%}"
            f"{np.max(np.abs(d[pred] - lo)):>16.1e}{'yes' if inside else 'NO':>11}"
            f"{np.max(np.abs(d[pick] - highs)):>16.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
