"""How the margin's cost grows with the number of contacts (issue 42), against warm HiGHS.

    python benchmarks/contacts.py [--feet 4 6 8 16 32 64 128] [--points 2048] [--repeats 3]

Ring robots of ``n`` feet (an ellipse of 0.12 m x 0.2 m about the COM, StickyBot's 0.37 kg and
Table I's adhesion) plus a tail, at random inclines (0-180 deg) and foot angles: one structure
per ``n``. Per point (microseconds, warm, best of ``--repeats`` after a warm-up call) for

* ``gecko_jax.solve_scene`` smoothed (the default, ``t_final = 2e4``) in each form
  (``BarrierSettings.form``): ``nullspace`` (one dense Cholesky a point and iteration),
  ``block`` (per-contact blocks) and ``auto`` (the default's own choice);
* the exact LP in the nullspace form, interior point and simplex, and in the block form (its
  barrier point, then a crossover to the vertex: ``BarrierSettings.exact(form="block")``, up to
  ``--crossover-max`` feet);
* HiGHS through ``highspy``, re-solved warm from Python: one model whose coefficients and
  bounds change point to point (``changeCoeff``), and a model passed anew each point with the
  previous point's basis (``passModel`` + ``setBasis``);
* ``scipy.optimize.linprog(method="highs")`` in a loop (cold);
* qpax (vmapped, its LP as a QP with zero Hessian), where installed (``pip install qpax``).

Every margin is checked against HiGHS: an exact one within 1e-6 N, a smoothed one inside its
certified gap ``0 <= d* - margin <= m / t_final``. The first call at each size (compilation
included) is reported too. The nullspace form's cost grows like ``n^3``: its rows stop at
``--nullspace-max`` feet (a 64-foot point takes seconds).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.model import scene as sc  # noqa: E402
from gecko_jax.model import statics  # noqa: E402

ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def ring(n: int) -> gj.Robot:
    a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    feet = np.stack([0.12 * np.cos(a), 0.2 * np.sin(a), np.zeros(n)], 1)
    return gj.Robot(feet, 0.37, np.array([0.0, -0.3, 0.0]))


def problems(n: int, points: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    scene = sc.from_robot(ring(n), ADH, rng.uniform(0, 180, points), rng.uniform(-180, 180, (points, n)))
    return sc.broadcast_flat(scene, (points,), np.float64)


def dense_lp(scene: sc.Scene):
    """HiGHS' form of one unbatched scene: ``max d`` s.t. ``A_hat C - d >= p_hat``, ``W C = b``."""
    A, p = (np.asarray(x) for x in statics.scene_rows(scene))
    W, b = (np.asarray(x) for x in statics.scene_equilibrium(scene))
    mask = np.asarray(scene.margin_mask)
    return A, p, W, b, mask


def _model(A, p, W, b, mask):
    import highspy

    m, nC = A.shape
    inf = highspy.kHighsInf
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = nC + 1, m + W.shape[0]
    lp.col_cost_ = np.concatenate([np.zeros(nC), [-1.0]])
    lp.col_lower_, lp.col_upper_ = np.full(nC + 1, -inf), np.full(nC + 1, inf)
    M = np.block([[A, -mask[:, None]], [W, np.zeros((W.shape[0], 1))]])
    lp.row_lower_ = np.concatenate([p, b])
    lp.row_upper_ = np.concatenate([np.full(m, inf), b])
    cols = [np.nonzero(M[:, j])[0] for j in range(nC + 1)]
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = np.concatenate([[0], np.cumsum([len(c) for c in cols])]).astype(np.int32)
    lp.a_matrix_.index_ = np.concatenate(cols).astype(np.int32)
    lp.a_matrix_.value_ = np.concatenate([M[c, j] for j, c in enumerate(cols)])
    return lp, M


def highspy_change(lps):
    """One model; each point changes the limit rows' coefficients and bounds and the load, then re-solves warm."""
    import highspy

    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    out = np.empty(len(lps))
    first = True
    p_prev = None
    for i, (A, p, W, b, mask) in enumerate(lps):
        if first:
            h.passModel(_model(A, p, W, b, mask)[0])
            first = False
        else:
            rr, cc = np.nonzero(A)
            for r, c in zip(rr, cc, strict=True):
                h.changeCoeff(int(r), int(c), float(A[r, c]))
            m = A.shape[0]
            # The limit rows' bounds where they changed (random strengths: benchmarks/risk.py).
            for r in np.flatnonzero(p != p_prev):
                h.changeRowBounds(int(r), float(p[r]), highspy.kHighsInf)
            for r in range(W.shape[0]):
                h.changeRowBounds(m + r, float(b[r]), float(b[r]))
        p_prev = p
        h.run()
        ok = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
        out[i] = h.getInfo().objective_function_value * -1.0 if ok else np.nan
    return out


def highspy_basis(lps):
    """Each point's model passed anew, started from the previous point's basis."""
    import highspy

    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    out = np.empty(len(lps))
    basis = None
    for i, lp in enumerate(lps):
        h.passModel(_model(*lp)[0])
        if basis is not None:
            h.setBasis(basis)
        h.run()
        ok = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
        out[i] = -h.getInfo().objective_function_value if ok else np.nan
        basis = h.getBasis()
    return out


def scipy_loop(lps):
    from scipy.optimize import linprog

    out = np.empty(len(lps))
    for i, (A, p, W, b, mask) in enumerate(lps):
        nC = A.shape[1]
        cost = np.zeros(nC + 1)
        cost[-1] = -1.0
        A_ub = -np.concatenate([A, -mask[:, None]], 1)
        A_eq = np.concatenate([W, np.zeros((W.shape[0], 1))], 1)
        res = linprog(cost, A_ub=A_ub, b_ub=-p, A_eq=A_eq, b_eq=b, bounds=[(None, None)] * (nC + 1), method="highs")
        out[i] = -res.fun if res.status == 0 else np.nan
    return out


def qpax_fn(lps):
    import qpax

    A, p, W, b, mask = lps[0]
    nv = A.shape[1] + 1
    Q = jnp.zeros((nv, nv))
    q = jnp.zeros(nv).at[-1].set(-1.0)
    G = jnp.asarray(np.stack([-np.concatenate([lp[0], -lp[4][:, None]], 1) for lp in lps]))
    h = jnp.asarray(np.stack([-lp[1] for lp in lps]))
    Aeq = jnp.asarray(np.stack([np.concatenate([lp[2], np.zeros((lp[2].shape[0], 1))], 1) for lp in lps]))
    beq = jnp.asarray(np.stack([lp[3] for lp in lps]))
    f = jax.jit(jax.vmap(lambda G1, h1, A1, b1: qpax.solve_qp_primal(Q, q, A1, b1, G1, h1)[-1]))
    return lambda: f(G, h, Aeq, beq)


def best(fn, repeats: int) -> float:
    fn()  # warm
    t = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        t = min(t, time.perf_counter() - t0)
    return t


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--feet", type=int, nargs="*", default=[4, 6, 8, 16, 32, 64, 128])
    ap.add_argument("--points", type=int, default=2048, help="points a timed call of the block and auto forms")
    ap.add_argument(
        "--slow-points", type=int, default=128, help="points a call of the nullspace form and the exact LP (n > 8)"
    )
    ap.add_argument("--peer-points", type=int, default=200, help="LPs a peer loop solves")
    ap.add_argument("--nullspace-max", type=int, default=32, help="largest n the nullspace-form rows run at")
    ap.add_argument("--crossover-max", type=int, default=64, help="largest n the exact block form's row runs at")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores (this process on "
        f"{len(os.sched_getaffinity(0))}); jax {jax.__version__} on {jax.devices()[0].platform}; float64; "
        f"warm-up + best of {args.repeats}; microseconds a point"
    )
    rows = {}
    for n in args.feet:
        big = problems(n, args.points)
        lps = [dense_lp(jax.tree_util.tree_map(np.asarray, sc.take(big, i))) for i in range(args.peer_points)]
        ref = highspy_change(lps)
        assert np.all(np.isfinite(ref)), "HiGHS failed on a ring problem"
        m = big.n_rows
        r = {}

        def ours(name, settings, points, n=n, big=big, ref=ref, m=m, r=r):
            scene = jax.tree_util.tree_map(lambda x: x[:points], big)
            solve = jax.jit(lambda s: gj.solve_scene(s, settings=settings))
            t0 = time.perf_counter()
            sol = jax.block_until_ready(solve(scene))
            first = time.perf_counter() - t0
            k = min(points, len(ref))
            margin = np.asarray(sol.margin)[:k]
            conv = np.asarray(sol.converged)
            err = ref[:k] - margin
            gap = 0.0 if settings.is_exact else m / settings.t_final
            ok = bool(conv.all()) and np.all(err >= -1e-6) and np.all(err <= gap + 1e-6)
            t = best(lambda: solve(scene).margin, args.repeats)
            r[name] = (1e6 * t / points, first, ok, float(np.max(np.abs(err))))

        smooth = gj.BarrierSettings()
        ours("smoothed, auto", smooth, args.points)
        ours("smoothed, block", gj.BarrierSettings(form="block"), args.points)
        if n <= args.crossover_max:
            # The exact LP in the block form: its barrier point, then a crossover to the vertex
            # (solved contact by contact, O(n)), the points it leaves re-solved by the simplex.
            ours(
                "exact, block + crossover",
                gj.BarrierSettings.exact(form="block"),
                args.slow_points if n > 8 else args.points,
            )
        if n <= args.nullspace_max:
            # Few contacts: the same points as the block form's rows (the crossover is measured).
            slow = args.points if n <= 8 else args.slow_points
            ours("smoothed, nullspace", gj.BarrierSettings(form="nullspace"), slow)
            ours("exact, interior", gj.BarrierSettings.exact(), slow)
            ours("exact, simplex", gj.BarrierSettings.exact(method="simplex"), slow)
        for name, loop in (
            ("highspy warm, changeCoeff", highspy_change),
            ("highspy warm, passModel+setBasis", highspy_basis),
        ):
            t = best(lambda loop=loop, lps=lps: loop(lps), args.repeats)
            err = float(np.max(np.abs(loop(lps) - ref)))
            r[name] = (1e6 * t / len(lps), float("nan"), err <= 1e-6, err)
        k = max(1, len(lps) // 4)
        t = best(lambda lps=lps, k=k: scipy_loop(lps[:k]), args.repeats)
        err = float(np.max(np.abs(scipy_loop(lps[:k]) - ref[:k])))
        r["scipy linprog loop"] = (1e6 * t / k, float("nan"), err <= 1e-6, err)
        try:
            fn = qpax_fn(lps)
            t = best(fn, args.repeats)
            q = np.asarray(fn())
            err = float(np.max(np.abs(q - ref)))
            r["qpax, vmapped"] = (1e6 * t / len(lps), float("nan"), err <= 1e-6, err)
        except ImportError:
            pass
        rows[n] = r
        base = r["highspy warm, changeCoeff"][0]
        print(f"\n{n} feet + tail: {m} rows, {3 * n + 1} force unknowns")
        for name, (us, first, ok, err) in r.items():
            fc = "" if np.isnan(first) else f"  first call {first:6.2f} s"
            flag = "ok" if ok else "FAILED"
            print(f"  {name:34s} {us:12.1f} us  {base / us:8.2f}x highspy  max |d*-x| {err:.1e}  {flag}{fc}")
    if len(rows) > 1:
        lo, hi = min(rows), max(rows)
        print(f"\ngrowth from {lo} to {hi} feet (cost ratio):")
        for name in rows[lo]:
            if name in rows[hi]:
                print(f"  {name:34s} {rows[hi][name][0] / rows[lo][name][0]:8.1f}x")


if __name__ == "__main__":
    main()
