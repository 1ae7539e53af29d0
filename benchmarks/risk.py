"""Monte Carlo hold probability (``gecko_jax.hold_probability``, issue 43) against a scipy loop.

    python benchmarks/risk.py [--samples 100000] [--peer-samples 200] [--repeats 3]

StickyBot on the wall (90 deg) and at 135 deg, F_max ~ N(3 N, 0.6 N) on every foot's cap row:
``--samples`` certified exact margins in one call (each sample's strengths drawn, its margin LP
solved, its bracket compared with the floor 0), warm (after a warm-up call), best of
``--repeats``; against ``scipy.optimize.linprog(method="highs")`` on the same draws in a Python
loop (``--peer-samples`` of them, cold per LP as scipy is) and HiGHS re-solved warm through
highspy (one model, ``changeCoeff``), both on LPs built before the clock starts
(``benchmarks/contacts.py``). Prints microseconds a sample, the
ratio, and the probability with its 95% Wilson interval. Both decide every sample alike
(checked on the peer's samples). Then the committed probability (forces chosen before the
strengths are known) of ``--stances`` stances at random inclines in one call, against scipy's
SLSQP with the exact ``log_ndtr`` stance by stance (``--peer-stances`` of them).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax

jax.config.update("jax_enable_x64", True)
import contacts  # noqa: E402  (benchmarks/contacts.py: the HiGHS and scipy loops of the LP built from a scene)
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.analyses import risk  # noqa: E402
from gecko_jax.model import scene as sc  # noqa: E402
from gecko_jax.solve import reference  # noqa: E402

ADH = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--peer-samples", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stances", type=int, default=1000, help="stances of the committed probability's call")
    ap.add_argument("--peer-stances", type=int, default=20, help="stances SLSQP solves")
    args = ap.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPU cores; jax {jax.__version__} on "
        f"{jax.devices()[0].platform}; float64; warm-up + best of {args.repeats}"
    )
    for incline in (90.0, 135.0):
        s = sc.from_robot(gj.stickybot(), ADH, incline, gj.stickybot_angles(10.0, 180.0), lateral_internal=False)
        p_std = [
            np.where(np.arange(c.n_rows) == c.n_rows - 1, 0.0 if c.name == "tail" else 0.6, 0.0) for c in s.contacts
        ]
        hp = risk.hold_probability(s, p_std, samples=args.samples)  # warm-up (compiles)
        best = np.inf
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            hp = risk.hold_probability(s, p_std, samples=args.samples)
            best = min(best, time.perf_counter() - t0)
        ours = 1e6 * best / args.samples
        xi = np.random.default_rng(0).standard_normal((args.samples, s.n_contacts))[: args.peer_samples]
        scenes = risk.strength_scene(s, p_std, xi)
        flat = jax.tree_util.tree_map(np.asarray, sc.broadcast_flat(scenes, (args.peer_samples,), np.float64))
        lps = [
            contacts.dense_lp(jax.tree_util.tree_map(np.asarray, sc.take(flat, i))) for i in range(args.peer_samples)
        ]
        peers = {}
        for name, loop in (("scipy linprog loop", contacts.scipy_loop), ("highspy warm", contacts.highspy_change)):
            loop(lps[:5])
            t0 = time.perf_counter()
            ref = loop(lps)
            peers[name] = 1e6 * (time.perf_counter() - t0) / args.peer_samples
        mine = np.asarray(gj.solve_scene(scenes, settings=gj.BarrierSettings.exact()).lower)
        agree = bool(np.all((mine >= 0) == (ref >= 0)))
        peer_txt = "; ".join(f"{k} {v:.0f} us a sample ({v / ours:.0f}x)" for k, v in peers.items())
        print(
            f"incline {incline:5.1f} deg: {args.samples} samples in {best:.2f} s = {ours:.1f} us a sample; "
            f"{peer_txt}; P(hold) {float(hp.p):.4f} "
            f"[{float(hp.ci_low):.4f}, {float(hp.ci_high):.4f}] (Wilson 95%), undecided {int(hp.undecided)}; "
            f"decisions agree with HiGHS on {args.peer_samples}: {agree}"
        )
    committed(args)


def committed(args):
    """The committed probability of ``--stances`` stances (inclines 60-150 deg) in one call, warm,
    best of ``--repeats``, against scipy's SLSQP stance by stance (``reference.slsqp_committed``)."""
    rng = np.random.default_rng(0)
    inclines = rng.uniform(60.0, 150.0, args.stances)
    s = sc.from_robot(gj.stickybot(), ADH, inclines, gj.stickybot_angles(10.0, 180.0), lateral_internal=False)
    p_std = [np.where(np.arange(c.n_rows) == c.n_rows - 1, 0.0 if c.name == "tail" else 0.6, 0.0) for c in s.contacts]
    cp = risk.committed_probability(s, p_std)  # warm-up (compiles)
    best = np.inf
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        cp = jax.block_until_ready(risk.committed_probability(s, p_std))
        best = min(best, time.perf_counter() - t0)
    flat = sc.broadcast_flat(s, (args.stances,), np.float64)
    k = args.peer_stances
    t0 = time.perf_counter()
    ref = np.array(
        [reference.slsqp_committed(jax.tree_util.tree_map(np.asarray, sc.take(flat, i)), p_std) for i in range(k)]
    )
    peer = (time.perf_counter() - t0) / k
    err = float(np.max(np.abs(np.asarray(cp.log_p)[:k] - ref)))
    print(
        f"committed P(hold), {args.stances} stances in one call: {best:.2f} s = {1e3 * best / args.stances:.2f} ms a "
        f"stance ({int(np.sum(cp.converged))} converged); scipy SLSQP {1e3 * peer:.1f} ms a stance "
        f"({peer * args.stances / best:.0f}x); "
        f"max |log P - SLSQP's| on {k}: {err:.1e}"
    )


if __name__ == "__main__":
    main()
