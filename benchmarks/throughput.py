"""Throughput of the margin solvers, measured in one process on one machine.

    python benchmarks/throughput.py [--batch 100000] [--lp 1000] [--devices N] [--cores K] [--million] [--no-peers]
                                    [--robot stickybot|hexapod]

Every timed row -- the scipy baseline included -- gets a warm-up pass and
then the best of ``--repeats`` timed passes over the same problems, so no
ratio is taken against a cold baseline. The passes are interleaved: each
round times every row once (:class:`Rounds`), so a drift in the machine's
speed reaches every row alike. Rows:

* scipy ``linprog(method="highs")`` loop (the baseline of every ratio);
* HiGHS through ``highspy`` with the model built once and only coefficients
  and bounds changed between solves;
* ``jit(margin)`` and ``jit(grad of sum margin)`` in float64 and float32, the
  smoothed margin (default settings) and the exact LP mode (the interior point,
  and float64 also the simplex: ``BarrierSettings.exact(method="simplex")``), on one host
  device and split over all host devices (one per core); float64 and float32
  smoothed also in a pool of slots (``Schedule(refill=True)``, opt-in:
  it adds compile time), for the pool's ratio over chunks in the same run;
* published peers, where installed (``pip install -e ".[bench]"``): qpax
  (batched differentiable JAX interior point, the LP as a QP with ``Q = 0``)
  and cvxpylayers (exact LP gradients through diffcp: the differentiable anchor).

Problems: random StickyBot configurations (Table I, alpha* = 25 deg, lateral
internal forces): incline in [0, 180], four independent foot angles in
[-180, 180]; ``--robot hexapod`` the same for ``configs/robot/hexapod.yaml``
(six feet and a tail: 25 rows, 14 unknowns, past ``dense.UNROLL_MAX``).
Errors are max |margin - HiGHS| over the first ``--check`` problems.
``--devices`` (default: one per core in use) sets the number of host devices
before JAX starts. ``--cores K`` pins the process, baseline included, to K
cores: one XLA device alone spreads its kernels over every core it may use
(on this project's 2-core machine one unpinned device ran 1.55x faster than
one pinned to a core), so a per-core figure needs ``--cores 1``.
"""

from __future__ import annotations

import argparse
import functools
import os
import platform
import resource
import time

import robots  # benchmarks/robots.py (this script's folder is on sys.path)


def _args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch", type=int, default=100_000, help="problems for each JAX row")
    ap.add_argument("--lp", type=int, default=1000, help="problems for the scipy loop")
    ap.add_argument("--highspy", type=int, default=3000, help="problems for the highspy loop")
    ap.add_argument("--peers", type=int, default=2000, help="problems for qpax, at most --check (cvxpylayers: a tenth)")
    ap.add_argument("--no-peers", action="store_true", help="skip qpax and cvxpylayers")
    ap.add_argument("--check", type=int, default=500, help="problems checked against HiGHS")
    ap.add_argument("--devices", type=int, default=None, help="host devices (default: one per core in use)")
    ap.add_argument(
        "--cores",
        type=int,
        default=None,
        help="pin the whole process (scipy loop included) to this many cores (default: all)",
    )
    ap.add_argument("--million", action="store_true", help="also a 10^6 batch: time and peak memory")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--robot", default="stickybot", choices=robots.NAMES, help="the robot (default: StickyBot)")
    return ap.parse_args()


ARGS = _args() if __name__ == "__main__" else None
if ARGS is not None:
    # Must precede the first JAX import: XLA reads it once.
    from gecko_jax.workflows.devices import use_host_devices

    if ARGS.cores is not None:
        # Threads inherit the mask: XLA's pool and the scipy loop then share these cores only.
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[: ARGS.cores]))
    use_host_devices(ARGS.devices or len(os.sched_getaffinity(0)))

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax import solve as solver  # noqa: E402
from gecko_jax.model import scene, statics  # noqa: E402

ROBOT = robots.load(ARGS.robot if ARGS is not None else "stickybot")
ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)
SIMPLEX = gj.BarrierSettings.exact(method="simplex")


def problems(count, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, 180, count), rng.uniform(-180, 180, (count, ROBOT.n_feet))


class Rounds:
    """Timed rows measured in interleaved rounds: each row's warm-up pass when it is
    added, then ``repeats`` rounds that time every row once, best of the rounds.

    This machine's speed drifts up to 1.5x within minutes; rows timed one after the
    other (each its best of N) then carry the drift into their ratios, rows timed in
    the same rounds do not.
    """

    def __init__(self):
        self.fns, self.best = [], []

    def add(self, fn) -> int:
        fn()
        self.fns.append(fn)
        self.best.append(float("inf"))
        return len(self.fns) - 1

    def run(self, repeats):
        for _ in range(repeats):
            for k, fn in enumerate(self.fns):
                t = time.perf_counter()
                fn()
                self.best[k] = min(self.best[k], time.perf_counter() - t)


def best_time(fn, repeats):
    """Warm-up pass, then the best of ``repeats`` timed passes (one row of :class:`Rounds`)."""
    rounds = Rounds()
    k = rounds.add(fn)
    rounds.run(repeats)
    return rounds.best[k]


class DenseLP:
    """The robot's margin LP over ``x = (C (3 n + 1), d)`` as dense arrays, for the peers.

    ``max d`` s.t. ``W C = b_eq(incline)`` and ``G(angles) x <= h``, with the
    rows ``d - (a_i . C - p_i)/|a_i| <= 0`` (feet, then the tail's F_N >= d).
    """

    def __init__(self):
        A_f, p_f = (np.asarray(x) for x in ADH.rows())
        self.norms = np.linalg.norm(A_f, axis=1)
        self.A_f, self.p_f = A_f / self.norms[:, None], p_f / self.norms
        self.n, self.k = ROBOT.n_feet, A_f.shape[0]
        self.nv = 3 * self.n + 2
        W = np.asarray(
            statics.equilibrium_matrix(jnp.asarray(ROBOT.foot_positions), jnp.asarray(ROBOT.tail_position), True)
        )
        self.A_eq = np.zeros((6, self.nv))
        self.A_eq[:, :-1] = W
        self.weight = float(ROBOT.mass) * statics.GRAVITY
        self.h = np.concatenate([np.tile(-self.p_f, self.n), [0.0]])

    def b_eq(self, inc):
        th = np.deg2rad(inc)
        z = np.zeros_like(th)
        return np.stack([z, self.weight * np.sin(th), self.weight * np.cos(th), z, z, z], -1)

    def G(self, ang):
        """``(..., m, nv)`` inequality matrices for angles ``(..., n)`` in degrees."""
        phi = np.deg2rad(ang)
        c, s = np.cos(phi), np.sin(phi)
        R = np.zeros(phi.shape + (3, 3))
        R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
        rows = np.einsum("...nij,kj->...nki", R, self.A_f)  # (..., n, k, 3)
        G = np.zeros(phi.shape[:-1] + (self.n * self.k + 1, self.nv))
        for i in range(self.n):
            G[..., i * self.k : (i + 1) * self.k, 3 * i : 3 * i + 3] = -rows[..., i, :, :]
        G[..., -1, 3 * self.n] = -1.0
        G[..., :, -1] = 1.0
        return G


def scipy_loop(lp, inc, ang):
    """The leanest fair scipy anchor: constant matrices built once, rows vectorized."""
    from scipy.optimize import linprog

    c = np.zeros(lp.nv)
    c[-1] = -1.0
    G, b = lp.G(ang), lp.b_eq(inc)
    bounds = [(None, None)] * lp.nv
    return np.array(
        [
            -linprog(c, A_ub=G[i], b_ub=lp.h, A_eq=lp.A_eq, b_eq=b[i], bounds=bounds, method="highs").fun
            for i in range(len(inc))
        ]
    )


def highspy_loop(lp, inc, ang):
    """HiGHS' C++ API with the LP built once; per problem only coefficients and bounds change."""
    import highspy

    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    inf = highspy.kHighsInf
    nv = lp.nv
    h.addVars(nv, np.full(nv, -inf), np.full(nv, inf))
    cost = np.zeros(nv)
    cost[-1] = -1.0
    h.changeColsCost(nv, np.arange(nv, dtype=np.int32), cost)
    for r in range(6):
        idx = np.nonzero(lp.A_eq[r])[0].astype(np.int32)
        h.addRow(0.0, 0.0, len(idx), idx, lp.A_eq[r, idx])
    G0 = lp.G(np.zeros(lp.n))
    for r in range(G0.shape[0]):
        cols = [3 * lp.n] if r == lp.n * lp.k else [3 * (r // lp.k) + q for q in range(3)]
        idx = np.array(cols + [nv - 1], dtype=np.int32)
        h.addRow(-inf, lp.h[r], len(idx), idx, G0[r, idx])
    G, b = lp.G(ang), lp.b_eq(inc)
    out = np.empty(len(inc))
    for i in range(len(inc)):
        h.changeRowBounds(1, b[i, 1], b[i, 1])
        h.changeRowBounds(2, b[i, 2], b[i, 2])
        for r in range(lp.n * lp.k):
            foot = r // lp.k
            for q in range(3):
                h.changeCoeff(6 + r, 3 * foot + q, G[i, r, 3 * foot + q])
        h.run()
        out[i] = -h.getInfo().objective_function_value
    return out


def jax_fns(dtype, settings, devices, schedule=None):
    kw = dict(settings=settings, schedule=schedule, dtype=dtype)

    def f(i, a):
        return gj.margin(ROBOT, ADH, i, a, **kw)

    g = jax.grad(lambda i, a: jnp.nansum(gj.margin(ROBOT, ADH, i, a, **kw)), argnums=(0, 1))
    if devices > 1:
        from jax.sharding import Mesh
        from jax.sharding import PartitionSpec as P

        mesh = Mesh(np.array(jax.devices()[:devices]), ("b",))
        f = jax.shard_map(f, mesh=mesh, in_specs=(P("b"), P("b")), out_specs=P("b"))
        g = jax.shard_map(g, mesh=mesh, in_specs=(P("b"), P("b")), out_specs=(P("b"), P("b")))
    return jax.jit(f), jax.jit(g)


def qpax_fns(lp, dtype):
    import qpax

    Q = jnp.zeros((lp.nv, lp.nv), dtype)
    q = jnp.zeros(lp.nv, dtype).at[-1].set(-1.0)
    A, h = jnp.asarray(lp.A_eq, dtype), jnp.asarray(lp.h, dtype)

    def one(G, b):
        return qpax.solve_qp_primal(Q, q, A, b, G, h)[-1]

    f = jax.jit(jax.vmap(one))
    g = jax.jit(jax.grad(lambda G, b: jnp.sum(jax.vmap(one)(G, b)), argnums=(0, 1)))
    return f, g


def cvxpylayers_fn(lp):
    import cvxpy as cp
    from cvxpylayers.jax import CvxpyLayer

    x = cp.Variable(lp.nv)
    Gp = cp.Parameter((lp.n * lp.k + 1, lp.nv))
    bp = cp.Parameter(6)
    prob = cp.Problem(cp.Maximize(x[-1]), [Gp @ x <= lp.h, lp.A_eq @ x == bp])
    layer = CvxpyLayer(prob, parameters=[Gp, bp], variables=[x])

    def val(G, b):
        return layer(G, b)[0][..., -1]

    return val, jax.grad(lambda G, b: jnp.sum(val(G, b)), argnums=(0, 1))


def main():
    args = ARGS
    n_dev = len(jax.devices())
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores, this process on "
        f"{len(os.sched_getaffinity(0))}; jax {jax.__version__} on "
        f"{jax.devices()[0].platform}, {n_dev} host device(s); robot {args.robot}; "
        f"repeats: warm-up + best of {args.repeats} interleaved rounds"
    )
    lp = DenseLP()
    inc, ang = problems(max(args.lp, args.highspy, args.check))
    ref = np.array([gj.lp_solve(ROBOT, ADH, inc[i], ang[i]).margin for i in range(args.check)])
    assert np.allclose(ref, scipy_loop(lp, inc[: args.check], ang[: args.check]), atol=1e-7), "scipy loop != lp_solve"

    rounds = Rounds()
    rows = []  # (name, unit, count, timed row, max error N, note)
    base_row = rounds.add(lambda: scipy_loop(lp, inc[: args.lp], ang[: args.lp]))
    rows.append(("scipy linprog(highs) loop", "margins/s", args.lp, base_row, 0.0, f"{args.lp} LPs"))
    try:
        hs = highspy_loop(lp, inc[: args.check], ang[: args.check])
        err = float(np.max(np.abs(hs - ref)))
        k = rounds.add(lambda: highspy_loop(lp, inc[: args.highspy], ang[: args.highspy]))
        rows.append(("highspy, model built once", "margins/s", args.highspy, k, err, f"{args.highspy} LPs"))
    except ImportError:
        print("highspy not installed (pip install -e '.[bench]'): row skipped")

    binc, bang = problems(args.batch, seed=1)
    binc[: args.check], bang[: args.check] = inc[: args.check], ang[: args.check]

    # "pool": Schedule.refill on, a stopped point's slot taking the batch's next point,
    # for the pool's ratio over the default's chunks in the same run.
    def smoothed(dtype, refill=False):
        return gj.BarrierSettings.for_dtype(dtype), gj.Schedule(refill=refill)

    def exact(settings):
        return lambda dtype: (settings, gj.Schedule()) if dtype == jnp.float64 else None

    modes = [  # (row name, the (settings, schedule) of a dtype; None: no row, the exact mode is float64 only)
        ("smoothed", smoothed),
        ("smoothed pool", functools.partial(smoothed, refill=True)),
        ("exact LP", exact(gj.BarrierSettings.exact())),
        ("exact LP simplex", exact(SIMPLEX)),
    ]
    device_counts = sorted({1, n_dev})
    pairs = []  # (forward row, gradient row): the note's grad/fwd
    for dtype in (jnp.float64, jnp.float32):
        name = jnp.dtype(dtype).name
        i, a = jnp.asarray(binc, dtype), jnp.asarray(bang, dtype)
        for mode, settings_of in modes:
            st = settings_of(dtype)
            if st is None:
                continue
            for dev in device_counts:
                f, g = jax_fns(dtype, st[0], dev, schedule=st[1])
                out = np.asarray(f(i, a), float)
                err = float(np.nanmax(np.abs(out[: args.check] - ref)))
                flagged = float(np.mean(np.isnan(out)))
                kf = rounds.add(lambda f=f, i=i, a=a: f(i, a).block_until_ready())
                kg = rounds.add(lambda g=g, i=i, a=a: jax.block_until_ready(g(i, a)))
                pairs.append((kf, kg))
                where = f"{dev} device" + ("s" if dev > 1 else "")
                note = f"batch {args.batch}, {where}, flagged {flagged:.3%}"
                rows.append((f"gecko_jax margin {name} {mode}, {where}", "margins/s", args.batch, kf, err, note))
                rows.append((f"gecko_jax grad {name} {mode}, {where}", "grads/s", args.batch, kg, err, ""))

    if not args.no_peers:
        n_peer = min(args.peers, args.check)
        Gs, bs = lp.G(ang[:n_peer]), lp.b_eq(inc[:n_peer])
        try:
            for dtype in (jnp.float64, jnp.float32):
                f, g = qpax_fns(lp, dtype)
                G_, b_ = jnp.asarray(Gs, dtype), jnp.asarray(bs, dtype)
                out = np.asarray(f(G_, b_), float)
                nan = float(np.mean(~np.isfinite(out)))
                err = float(np.nanmax(np.abs(out - ref[:n_peer])))
                kf = rounds.add(lambda f=f, G_=G_, b_=b_: f(G_, b_).block_until_ready())
                kg = rounds.add(lambda g=g, G_=G_, b_=b_: jax.block_until_ready(g(G_, b_)))
                name = jnp.dtype(dtype).name
                note = f"{n_peer} LPs, NaN {nan:.2%}"
                rows.append((f"qpax solve_qp_primal {name} (vmap, jit)", "margins/s", n_peer, kf, err, note))
                rows.append((f"qpax grad {name}", "grads/s", n_peer, kg, err, ""))
        except ImportError:
            print("qpax not installed (pip install -e '.[bench]'): rows skipped")
        try:
            n_cv = max(n_peer // 10, 20)
            val, grad = cvxpylayers_fn(lp)
            G_, b_ = jnp.asarray(Gs[:n_cv]), jnp.asarray(bs[:n_cv])
            out = np.asarray(val(G_, b_), float)
            err = float(np.max(np.abs(out - ref[:n_cv])))
            kf = rounds.add(lambda: jax.block_until_ready(val(G_, b_)))
            kg = rounds.add(lambda: jax.block_until_ready(grad(G_, b_)))
            rows.append(("cvxpylayers (diffcp) float64", "margins/s", n_cv, kf, err, f"{n_cv} LPs, batched call"))
            rows.append(("cvxpylayers grad float64", "grads/s", n_cv, kg, err, "exact LP gradient"))
        except ImportError:
            print("cvxpylayers not installed (pip install -e '.[bench]'): rows skipped")

    rounds.run(args.repeats)
    best = rounds.best
    ratio = {kf: f", grad/fwd {best[kg] / best[kf]:.2f}" for kf, kg in pairs}
    base = args.lp / best[base_row]
    print()
    print("| solver | rate | vs warm scipy loop | max error vs HiGHS (N) | notes |")
    print("|---|---:|---:|---:|---|")
    for name, unit, count, k, err, note in rows:
        rate = count / best[k]
        print(f"| {name} | {rate:,.0f} {unit} | {rate / base:.1f}x | {err:.1e} | {note}{ratio.get(k, '')} |")

    if args.million:
        n = 1_000_000
        i, a = problems(n, seed=2)
        f, _ = jax_fns(jnp.float64, gj.BarrierSettings(), n_dev)
        structure = scene.from_robot(ROBOT, ADH, 0.0, np.zeros(ROBOT.n_feet)).structure()
        chunk = solver.chunk_points(n // n_dev, structure, gj.BarrierSettings())
        t = time.perf_counter()
        out = np.asarray(f(jnp.asarray(i), jnp.asarray(a)))
        el = time.perf_counter() - t
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(
            f"\n10^6 batch (float64, {n_dev} device(s), chunks of {chunk} points, solver.chunk_points): "
            f"{el:.1f} s incl. compile, flagged {np.mean(np.isnan(out)):.3%}, peak RSS of this process {peak:.0f} MiB"
        )


if __name__ == "__main__":
    main()
