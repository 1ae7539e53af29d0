"""``gecko-reproduce``: the paper's Figs. 8, 9, 10 and 11 into ``figures/``, with a paper-vs-ours table.

gecko-reproduce [--out figures] [--jobs N] [hydra overrides, e.g. solver.dtype=float32 solver.devices=1]

The four figures are independent: with ``--jobs 2`` (the default on a machine of two or more
cores) they run in two processes side by side, Figs. 8-10 in one and Fig. 11 in the other, each
figure computed exactly as alone (its files are the same, bit for bit).
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import multiprocessing
import os
import time

from hydra import compose, initialize_config_module

from gecko_jax.workflows.devices import use_host_devices

# One host device per core, before anything starts JAX (the config schema's
# range checks do, on import); solver.devices picks how many a sweep uses.
use_host_devices(strict=False)

from .common import enable_compile_cache  # noqa: E402
from .run import run_experiment  # noqa: E402
from .schema import validate  # noqa: E402

CONFIG_MODULE = "gecko_sweeps.configs"
EXPERIMENTS = ("fig8", "fig9", "fig10", "fig11")


def table(summaries) -> str:
    s8, s9, s10, s11 = (summaries[k] for k in EXPERIMENTS)
    lines = [
        "| figure | paper | ours, smoothed (barrier) | ours, exact (HiGHS) | where | max abs(smoothed - exact), every point | max abs(exact mode - HiGHS) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in (s8, s9):
        lines.append(
            f"| {s['figure']} | ~{s['paper_value_N']} N | {s['ours_smoothed_max_N']:.4f} N | "
            f"{s['ours_exact_at_argmax_N']:.4f} N | front {s['argmax_front_deg']:.0f}, rear {s['argmax_rear_deg']:.0f} deg "
            f"({s['band_points_within_2mN']} grid points within 2 mN) | {s['max_abs_smoothed_minus_exact_N']:.1e} N "
            f"({s['grid_points']} pts) | {s['max_abs_exact_minus_highs_N']:.1e} N ({s['checked_points']} pts) |"
        )
    m = s10["margin_at_deg"]
    c = s10["claims"]
    lines.append(
        f"| fig10 | reversed > aligned on level ground | reversed {m['0']['reversed']:.3f} vs aligned {m['0']['aligned']:.3f} N | | theta = 0 | "
        f"{s10['max_abs_smoothed_minus_exact_N']:.1e} N (4 curves) | {s10['max_abs_exact_minus_highs_N']:.1e} N ({s10['checked_points']} pts) |"
    )
    lines.append(
        f"| fig10 | aligned > reversed on steep slopes | aligned {m['90']['aligned']:.3f} vs reversed {m['90']['reversed']:.3f} N | | theta = 90 | | |"
    )
    lines.append(f"| fig10 | aligned fails on overhangs | aligned {m['135']['aligned']:.3f} N | | theta = 135 | | |")
    lines.append(
        f"| fig10 | reversed clings at a 20 deg overhang | reversed {m['110']['reversed']:.3f} N; clings up to {s10['reversed_clings_up_to_deg']:.0f} deg | | theta = 110 | | |"
    )
    lines.append(
        f"| fig10 | tail helps on steep slopes, hurts on overhangs (qualitative) | without tail at 90: aligned "
        f"{m['90']['aligned_no_tail']:.3f} N (tail: {m['90']['aligned']:.3f}); the tail helps anywhere: {s10['tail_helps_anywhere']} | | | | |"
    )
    m11 = ", ".join(f"{s11['margin_at_N']['dynamic'][k]:.3f}" for k in "ABCD")
    zero = s11["zero_margin_stride_hz"]
    lines.append(
        f"| fig11 | the released foot detaches with no effort: its force reaches the origin (D) | "
        f"|F| at D = {s11['foot_force_at_D_N']:.1e} N; margin at A, B, C, D = "
        f"{m11} N (6 cm/s) | | foot {s11['foot_plotted']}, 0.5 Hz | "
        f"{s11['max_abs_margin_minus_highs_N']:.1e} N vs HiGHS ({s11['highs_checked']} samples) | |"
    )
    lines.append(
        f"| fig11 | (conclusions) least effort at a margin floor | mean effort {s11['effort_mean_N2']['dynamic']['least_effort']:.2f} "
        f"vs {s11['effort_mean_N2']['dynamic']['max_margin']:.2f} N^2 (max margin) | | floor 0.1 N | "
        f"{s11['max_rel_effort_minus_highs_qp']:.1e} relative vs HiGHS' QP ({s11['highs_qp_checked']} samples) | |"
    )
    lines.append(
        f"| fig11 | inertia at 6 cm/s, 0.5 Hz disturbs the balance | min margin {s11['min_margin_N']['dynamic']:.3f} N "
        f"(quasi-static {s11['min_margin_N']['quasi_static']:.3f}); zero at "
        f"{f'{zero:.2f} Hz' if zero is not None else 'no frequency found'} | | stride 0.12 m | | |"
    )
    ok = all(c.values())
    lines.append("")
    lines.append(f"Fig. 10 claims hold: {ok} ({', '.join(f'{k}={v}' for k, v in c.items())}).")
    return "\n".join(lines)


#: The figures of each process with ``--jobs 2``: Fig. 11 (the climbing step) takes about as long
#: as Figs. 8-10 together (docs/sweeps.md, "The main job").
GROUPS = (("fig8", "fig9", "fig10"), ("fig11",))


def run_figures(names, out, overrides, progress=True) -> dict:
    """Run the figures ``names`` one after the other into ``out``; their summaries by name."""
    summaries = {}
    extra = [] if progress else ["solver.progress=false"]
    with initialize_config_module(config_module=CONFIG_MODULE, version_base="1.3"):
        for k, name in enumerate(names):
            # figures/ is this command's own folder: a store from another config is replaced, not refused.
            over = [f"experiment={name}", "sweep.overwrite=true", *extra, *overrides]
            cfg = validate(compose(config_name="config", overrides=over))
            if k == 0:
                enable_compile_cache(cfg)
            summary_file = f"summary_{name}.json"
            summaries[name] = run_experiment(cfg, out, summary_file=summary_file)
            os.remove(os.path.join(out, summary_file))
            if not progress:
                print(f"{name}: done in {summaries[name]['seconds']:.1f} s", flush=True)
    return summaries


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="figures", help="output folder (default: figures/)")
    ap.add_argument(
        "--jobs",
        type=int,
        default=None,
        help="processes that run the figures side by side: 1 or 2 (default: 2 on two or more cores, else 1)",
    )
    ap.add_argument("overrides", nargs="*", help="Hydra overrides applied to every figure")
    args = ap.parse_args(argv)
    jobs = (2 if (os.cpu_count() or 1) >= 2 else 1) if args.jobs is None else args.jobs
    if jobs not in (1, 2):
        ap.error(f"--jobs must be 1 or 2; got {args.jobs}")
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    if jobs == 1:
        summaries = run_figures(EXPERIMENTS, args.out, args.overrides)
    else:
        print(f"running {' + '.join(', '.join(g) for g in GROUPS)} in {len(GROUPS)} processes", flush=True)
        # spawn: each worker starts JAX of its own (a fork would copy this process's state).
        ctx = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(len(GROUPS), mp_context=ctx) as pool:
            futures = [pool.submit(run_figures, g, args.out, args.overrides, False) for g in GROUPS]
            done = {}
            for f in futures:
                done.update(f.result())
        summaries = {name: done[name] for name in EXPERIMENTS}
    total = time.perf_counter() - t0
    summaries["total_seconds"] = round(total, 1)
    with open(os.path.join(args.out, "summary.json"), "w") as fh:
        json.dump(summaries, fh, indent=2)
    md = table(summaries)
    with open(os.path.join(args.out, "summary.md"), "w") as fh:
        fh.write("# Paper vs ours (generated by `gecko-reproduce`)\n\n" + md + "\n")
    print(md)
    print(
        f"\nwrote {args.out}/: fig8.npz fig8.png fig9.npz fig9.png fig10.csv fig10.png fig11.json fig11.png "
        f"fig8.zarr fig9.zarr fig10.zarr (labeled Datasets) "
        f"fig11_tradeoff.png fig11_speed.csv summary.json summary.md "
        f"in {total:.0f} s"
    )


if __name__ == "__main__":
    main()
