"""Monte Carlo hold probability (``gecko_jax.hold_probability``, issue 43) against a scipy loop.

    python benchmarks/risk.py [--samples 100000] [--peer-samples 200] [--repeats 3]

StickyBot on the wall (90 deg) and at 135 deg, F_max ~ N(3 N, 0.6 N) on every foot's cap row:
``--samples`` certified exact margins in one call (each sample's strengths drawn, its margin LP
solved, its bracket compared with the floor 0), warm (after a warm-up call), best of
``--repeats``; against ``scipy.optimize.linprog(method="highs")`` on the same draws in a Python
loop (``--peer-samples`` of them, cold per LP as scipy is; the loop warm-up + best of N)
and HiGHS re-solved warm through highspy (one model, ``changeCoeff``), both on LPs built before the clock starts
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

import jax

jax.config.update("jax_enable_x64", True)
import contacts  # noqa: E402  (benchmarks/contacts.py: the HiGHS and scipy loops of the LP built from a scene)
import numpy as np  # noqa: E402

import gecko_jax as gj  # noqa: E402
from gecko_jax.analyses import committed, risk  # noqa: E402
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
        adaptive(args, incline)
    committed_row(args)


def adaptive(args, incline):
    """The adaptive P(hold) of StickyBot at ``incline``: ours and the peers, each warm-up + best of N."""
    s = sc.from_robot(gj.stickybot(), ADH, incline, gj.stickybot_angles(10.0, 180.0), lateral_internal=False)
    p_std = risk.strength_std(s, 0.6)  # F_max ~ N(3 N, 0.6 N) on every foot, the tail deterministic
    hp = risk.hold_probability(s, p_std, samples=args.samples)
    best = contacts.best(lambda: risk.hold_probability(s, p_std, samples=args.samples).p, args.repeats)
    ours = 1e6 * best / args.samples
    xi = np.random.default_rng(0).standard_normal((args.samples, s.n_contacts))[: args.peer_samples]
    scenes = risk.strength_scene(s, p_std, xi)
    flat = jax.tree_util.tree_map(np.asarray, sc.broadcast_flat(scenes, (args.peer_samples,), np.float64))
    lps = [contacts.dense_lp(jax.tree_util.tree_map(np.asarray, sc.take(flat, i))) for i in range(args.peer_samples)]
    peers = {}
    for name, loop in (("scipy linprog loop", contacts.scipy_loop), ("highspy warm", contacts.highspy_change)):
        peers[name] = 1e6 * contacts.best(lambda loop=loop: loop(lps), args.repeats) / args.peer_samples
    ref = contacts.highspy_change(lps)
    mine = np.asarray(gj.solve_scene(scenes, settings=gj.BarrierSettings.exact()).lower)
    agree = bool(np.all((mine >= 0) == (ref >= 0)))
    peer_txt = "; ".join(f"{k} {v:.0f} us a sample ({v / ours:.0f}x)" for k, v in peers.items())
    print(
        f"incline {incline:5.1f} deg: {args.samples} samples in {best:.2f} s = {ours:.1f} us a sample; "
        f"{peer_txt}; P(hold) {float(hp.p):.4f} "
        f"[{float(hp.ci_low):.4f}, {float(hp.ci_high):.4f}] (Wilson 95%), undecided {int(hp.undecided)}; "
        f"decisions agree with HiGHS on {args.peer_samples}: {agree}"
    )


def committed_row(args):
    """The committed probability of ``--stances`` stances (inclines 60-150 deg) in one call against
    scipy's SLSQP stance by stance (``reference.slsqp_committed``), each warm-up + best of N."""
    inclines = np.random.default_rng(0).uniform(60.0, 150.0, args.stances)
    s = sc.from_robot(gj.stickybot(), ADH, inclines, gj.stickybot_angles(10.0, 180.0), lateral_internal=False)
    p_std = risk.strength_std(s, 0.6)  # F_max ~ N(3 N, 0.6 N) on every foot, the tail deterministic
    cp = committed.committed_probability(s, p_std)
    best = contacts.best(lambda: committed.committed_probability(s, p_std).log_p, args.repeats)
    flat = sc.broadcast_flat(s, (args.stances,), np.float64)
    one = [jax.tree_util.tree_map(np.asarray, sc.take(flat, i)) for i in range(args.peer_stances)]
    ref = np.array([reference.slsqp_committed(x, p_std) for x in one])
    peer = contacts.best(lambda: [reference.slsqp_committed(x, p_std) for x in one], args.repeats) / len(one)
    err = float(np.max(np.abs(np.asarray(cp.log_p)[: len(one)] - ref)))
    cvx = cvxpy_peer(one, p_std, args.repeats)
    cvx_txt = (
        ""
        if cvx is None
        else f"; cvxpy (ReachBot's log_normcdf, DPP-parameterized, Clarabel) {1e3 * cvx[0]:.1f} ms a stance "
        f"({cvx[0] * args.stances / best:.0f}x), its log P (exact log Phi at its forces) within {cvx[1]:.1e} "
        "of SLSQP's, "
        f"its own objective off by up to {cvx[2]:.1e}"
    )
    print(
        f"committed P(hold), {args.stances} stances in one call: {best:.2f} s = {1e3 * best / args.stances:.2f} ms a "
        f"stance ({int(np.sum(cp.converged))} converged); scipy SLSQP {1e3 * peer:.1f} ms a stance "
        f"({peer * args.stances / best:.0f}x); max |log P - SLSQP's| on {len(one)}: {err:.1e}{cvx_txt}"
    )
    return ref


def cvxpy_peer(scenes, p_std, repeats):
    """cvxpy's per-stance solve as ReachBot plans (``reference.cvxpy_committed_problem``: one problem,
    its load a DPP parameter, re-solved per stance; every stance here shares its equilibrium matrix
    and rows, the load changes with the incline): ``(seconds a stance, max |exact log P at its forces -
    SLSQP's|, max |its objective - exact|)``, warm-up + best of N; None without cvxpy."""
    try:
        import cvxpy as cp
    except ImportError:
        return None
    from gecko_jax.model import statics

    prob, b, C = reference.cvxpy_committed_problem(scenes[0], p_std)
    loads = [np.asarray(statics.scene_equilibrium(x)[1]) for x in scenes]

    def solve_all():
        out = []
        for load in loads:
            b.value = load
            prob.solve(solver=cp.CLARABEL)
            out.append((np.array(C.value), float(prob.value)))
        return out

    res = solve_all()
    secs = contacts.best(solve_all, repeats) / len(scenes)
    # Off the clock: the exact log P of its forces, and SLSQP's optimum.
    exact = np.array([reference.committed_log_p_at(x, p_std, r[0]) for x, r in zip(scenes, res, strict=True)])
    ref = np.array([reference.slsqp_committed(x, p_std) for x in scenes])
    return secs, float(np.max(np.abs(exact - ref))), float(np.max(np.abs(np.array([r[1] for r in res]) - exact)))


if __name__ == "__main__":
    main()
