"""Throughput of the margin solvers, measured in one run on one machine.

    python benchmarks/throughput.py [--batch 100000] [--lp 500] [--devices 2] [--million]

Prints margins per second for: a scipy ``linprog(method="highs")`` loop;
HiGHS through ``highspy`` with the model built once and only coefficients and
bounds changed between solves; ``jit(margin)`` on random StickyBot
configurations in float64 and float32 (after compilation); ``jit(grad)`` of
the batch sum. Ratios are against the scipy loop timed in the same run.
``--devices N`` splits the batch over N host CPU devices (XLA's
``--xla_force_host_platform_device_count``), one per core. ``--million``
also evaluates a 10^6 batch in chunks and reports the peak resident memory.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time


def _args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=100_000)
    ap.add_argument("--lp", type=int, default=500, help="problems for the scipy loop")
    ap.add_argument("--highspy", type=int, default=2000, help="problems for the highspy loop")
    ap.add_argument("--devices", type=int, default=1)
    ap.add_argument("--million", action="store_true")
    ap.add_argument("--repeats", type=int, default=3)
    return ap.parse_args()


ARGS = _args() if __name__ == "__main__" else None
if ARGS is not None and ARGS.devices > 1:
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={ARGS.devices}"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax import statics  # noqa: E402

ROBOT = gj.stickybot()
ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def problems(count, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 180, count), rng.uniform(-180, 180, (count, 4))


def best_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def _lp_setup():
    """StickyBot's constant LP data: positions, Eq. 1 rows and sizes (unknowns: 12 forces, tail, d)."""
    A_f, p_f = (np.asarray(x) for x in ADH.rows())
    n, k = 4, A_f.shape[0]
    return (np.asarray(ROBOT.foot_positions), np.asarray(ROBOT.tail_position), A_f, p_f,
            np.linalg.norm(A_f, axis=1), n, k, 3 * n + 2)


def scipy_loop(inc, ang):
    """The leanest fair scipy anchor: constant matrices built once, rows vectorized per problem."""
    from scipy.optimize import linprog

    feet, tail, A_f, p_f, norms, n, k, nv = _lp_setup()
    A_eq = np.zeros((6, nv))
    A_eq[:, :-1] = np.asarray(statics.equilibrium_matrix(jnp.asarray(feet), jnp.asarray(tail), True))
    c = np.zeros(nv)
    c[-1] = -1.0
    A_ub = np.zeros((n * k + 1, nv))
    A_ub[:, -1] = 1.0
    A_ub[-1, 3 * n] = -1.0
    b_ub = np.concatenate([np.tile(-p_f / norms, n), [0.0]])
    bounds = [(None, None)] * nv
    w = float(ROBOT.mass) * 9.81
    out = []
    for b in range(len(inc)):
        th = np.deg2rad(inc[b])
        b_eq = np.array([0.0, w * np.sin(th), w * np.cos(th), 0.0, 0.0, 0.0])
        phi = np.deg2rad(ang[b])
        cs, sn = np.cos(phi), np.sin(phi)
        R = np.zeros((n, 3, 3))
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = cs, -sn, sn, cs, 1.0
        rows = np.einsum("nij,kj->nki", R, A_f / norms[:, None])
        for i in range(n):
            A_ub[i * k : (i + 1) * k, 3 * i : 3 * i + 3] = -rows[i]
        res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
        out.append(-res.fun)
    return out


def highspy_loop(inc, ang):
    """HiGHS' C++ API with the LP built once; per problem only coefficients and bounds change."""
    import highspy

    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    feet, tail, A_f, p_f, norms, n, k, nv = _lp_setup()
    inf = highspy.kHighsInf
    h.addVars(nv, np.full(nv, -inf), np.full(nv, inf))
    cost = np.zeros(nv)
    cost[-1] = -1.0
    h.changeColsCost(nv, np.arange(nv, dtype=np.int32), cost)
    W = np.asarray(statics.equilibrium_matrix(jnp.asarray(feet), jnp.asarray(tail), True))
    for r in range(6):
        idx = np.nonzero(W[r])[0].astype(np.int32)
        h.addRow(0.0, 0.0, len(idx), idx, W[r, idx])
    for i in range(n):
        for j in range(k):
            idx = np.array([3 * i, 3 * i + 1, 3 * i + 2, nv - 1], dtype=np.int32)
            h.addRow(-inf, 0.0, 4, idx, np.array([1.0, 1.0, 1.0, 1.0]))
    h.addRow(-inf, 0.0, 2, np.array([3 * n, nv - 1], dtype=np.int32), np.array([-1.0, 1.0]))
    out = []
    for b in range(len(inc)):
        th = np.deg2rad(inc[b])
        w = float(ROBOT.mass) * 9.81
        h.changeRowBounds(1, w * np.sin(th), w * np.sin(th))
        h.changeRowBounds(2, w * np.cos(th), w * np.cos(th))
        for i in range(n):
            c, s = np.cos(np.deg2rad(ang[b, i])), np.sin(np.deg2rad(ang[b, i]))
            R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            for j in range(k):
                a = R @ A_f[j] / norms[j]
                row = 6 + i * k + j
                for q in range(3):
                    h.changeCoeff(row, 3 * i + q, -a[q])
                h.changeRowBounds(row, -inf, -p_f[j] / norms[j])
        h.run()
        out.append(h.getInfo().objective_function_value * -1.0)
    return out


def jax_fn(dtype, devices):
    settings = gj.BarrierSettings.for_dtype(dtype)
    f = lambda i, a: gj.margin(ROBOT, ADH, i, a, settings=settings, dtype=dtype)
    g = jax.grad(lambda i, a: gj.margin(ROBOT, ADH, i, a, settings=settings, dtype=dtype).sum(), argnums=(0, 1))
    if devices > 1:
        from jax.sharding import Mesh, PartitionSpec as P

        mesh = Mesh(np.array(jax.devices()[:devices]), ("b",))
        f = jax.shard_map(f, mesh=mesh, in_specs=(P("b"), P("b")), out_specs=P("b"))
        g = jax.shard_map(g, mesh=mesh, in_specs=(P("b"), P("b")), out_specs=(P("b"), P("b")))
    return jax.jit(f), jax.jit(g)


def main():
    args = ARGS
    print(f"machine: {os.cpu_count()} CPU cores, jax {jax.__version__} on {jax.devices()[0].platform} x{len(jax.devices())} device(s) used: {args.devices}")
    inc, ang = problems(max(args.lp, args.highspy))
    t_scipy = best_time(lambda: scipy_loop(inc[: args.lp], ang[: args.lp]), 1)
    rate_scipy = args.lp / t_scipy
    rows = [("scipy linprog loop", rate_scipy)]
    try:
        ref = np.array([gj.lp_solve(ROBOT, ADH, inc[i], ang[i]).margin for i in range(50)])
        assert np.allclose(ref, scipy_loop(inc[:50], ang[:50]), atol=1e-7), "lean scipy loop disagrees with lp_solve"
        hs = np.array(highspy_loop(inc[:50], ang[:50]))
        assert np.allclose(ref, hs, atol=1e-7), "highspy loop disagrees with scipy"
        t_h = best_time(lambda: highspy_loop(inc[: args.highspy], ang[: args.highspy]), 1)
        rows.append(("highspy, model built once", args.highspy / t_h))
    except ImportError:
        print("highspy not installed (pip install -e '.[bench]'): skipped")

    binc, bang = problems(args.batch, seed=1)
    check = gj.lp_margin(ROBOT, ADH, binc[:200], bang[:200])
    for dtype in (jnp.float64, jnp.float32):
        i, a = jnp.asarray(binc, dtype), jnp.asarray(bang, dtype)
        f, g = jax_fn(dtype, args.devices)
        out = f(i, a).block_until_ready()
        err = np.max(np.abs(np.asarray(out[:200], float) - check))
        tf = best_time(lambda: f(i, a).block_until_ready(), args.repeats)
        jax.block_until_ready(g(i, a))
        tg = best_time(lambda: jax.block_until_ready(g(i, a)), args.repeats)
        name = jnp.dtype(dtype).name
        rows.append((f"jax jit(margin) {name}, batch {args.batch}", args.batch / tf))
        rows.append((f"jax jit(grad of sum) {name}", args.batch / tg))
        print(f"{name}: max |margin - lp| on 200 checked = {err:.2e} N; grad/forward time = {tg / tf:.2f}")

    print()
    print(f"| solver | margins/s | vs scipy loop |")
    print(f"|---|---:|---:|")
    for name, rate in rows:
        print(f"| {name} | {rate:,.0f} | {rate / rate_scipy:.1f}x |")

    if args.million:
        n = 1_000_000
        i, a = problems(n, seed=2)
        f, _ = jax_fn(jnp.float64, args.devices)
        t = time.perf_counter()
        out = np.asarray(f(jnp.asarray(i), jnp.asarray(a)))
        el = time.perf_counter() - t
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"\n10^6 batch (float64, chunks of {gj.BarrierSettings().chunk_size}): {el:.1f} s incl. compile, "
              f"finite {np.isfinite(out).mean():.3%}, peak RSS of this process {peak:.0f} MiB")


if __name__ == "__main__":
    main()
