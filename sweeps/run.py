"""Run one validated experiment and write its outputs; shared by the Hydra entry points."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import time

import numpy as np

from .schema import Config

FIG10_COLUMNS = ["incline_deg", "aligned", "reversed", "aligned_no_tail", "reversed_no_tail"]


def setup_jax(cfg: Config):
    import jax

    # Float64 is a process-wide JAX switch; the entry point owns it, not the library.
    jax.config.update("jax_enable_x64", cfg.solver.dtype == "float64")


def build(cfg: Config):
    robot, adhesion = cfg.robot.robot(), cfg.adhesion.limit()
    kw = dict(settings=cfg.solver.settings(), dtype=cfg.solver.dtype, progress=cfg.solver.progress,
              devices=cfg.solver.devices)
    return robot, adhesion, kw


def _orientation_map(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax import plotting, sweeps

    robot, adh, kw = build(cfg)
    e = cfg.experiment
    res = sweeps.fig8(robot, adh, e.front.astuple(), e.rear.astuple(), e.incline_deg,
                      lateral_internal=e.lateral_internal, **kw)
    f, r, m = res["front_deg"], res["rear_deg"], res["margin"]
    F, R = np.meshgrid(f, r, indexing="ij")
    grid_angles = np.asarray(gj.stickybot_angles(F, R))
    # The exact LP over the whole grid (the solver's exact mode), and HiGHS
    # at the optimum plus random points as the independent check of both.
    exact, err = sweeps.check_against_lp(robot, adh, e.incline_deg, grid_angles, m, lateral_internal=e.lateral_internal)
    rng = np.random.default_rng(cfg.seed)
    i_max = np.unravel_index(np.nanargmax(m), m.shape)
    idx = [i_max] + [(rng.integers(len(f)), rng.integers(len(r))) for _ in range(e.check_points)]
    pick = lambda a: np.array([a[i, j] for i, j in idx])
    highs, err_highs = sweeps.check_against_lp(robot, adh, e.incline_deg, np.stack([grid_angles[i, j] for i, j in idx]),
                                               pick(exact), lateral_internal=e.lateral_internal, method="highs")
    band = m >= np.nanmax(m) - 2e-3
    summary = dict(
        figure=e.name, paper_value_N=e.paper_value, paper_text=sweeps.PAPER.get(e.name, {}).get("text"),
        ours_smoothed_max_N=float(np.nanmax(m)), ours_exact_at_argmax_N=float(highs[0]),
        exact_max_N=float(np.max(exact)),
        argmax_front_deg=float(f[i_max[0]]), argmax_rear_deg=float(r[i_max[1]]),
        band_points_within_2mN=int(band.sum()), grid_points=int(m.size),
        band_front_range_deg=[float(f[band.any(1)].min()), float(f[band.any(1)].max())],
        max_abs_smoothed_minus_exact_N=err, exact_over="every grid point (exact LP mode)",
        max_abs_exact_minus_highs_N=err_highs, checked_points=len(idx), gap_bound_N=res["gap_bound"],
        all_converged=bool(res["converged"].all()), flagged_points=res["n_flagged"], incline_deg=e.incline_deg,
        alpha_deg=cfg.adhesion.alpha_deg, f_max_N=cfg.adhesion.f_max,
    )
    for d in out_dirs:
        np.savez(os.path.join(d, f"{e.name}.npz"), front_deg=f, rear_deg=r, margin=m, converged=res["converged"])
        title = f"{e.name}: margin on a {e.incline_deg:.0f} deg incline (alpha* = {cfg.adhesion.alpha_deg:g})"
        plotting.plot_orientation_map(res, os.path.join(d, f"{e.name}.png"), title=title, paper_value=e.paper_value)
    return summary


def _incline_curves(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax import plotting, sweeps

    robot, adh, kw = build(cfg)
    e = cfg.experiment
    cols = sweeps.fig10(robot, adh, e.inclines.astuple(), e.front_deg, **kw)
    inc = cols["incline_deg"]
    rng = np.random.default_rng(cfg.seed)
    at = lambda name, deg: float(np.interp(deg, inc, cols[name]))
    # Exact LP at every incline (exact mode); HiGHS at each curve's maximum
    # and random inclines as the independent check.
    errs, errs_highs = [], []
    for name, rear, rb in (("aligned", 0.0, robot), ("reversed", 180.0, robot),
                           ("aligned_no_tail", 0.0, robot.replace(tail_position=None)),
                           ("reversed_no_tail", 180.0, robot.replace(tail_position=None))):
        ang = np.asarray(gj.stickybot_angles(np.full(len(inc), e.front_deg), np.full(len(inc), rear)))
        exact, err = sweeps.check_against_lp(rb, adh, inc, ang, cols[name], lateral_internal=False)
        k = np.concatenate([[np.nanargmax(cols[name])], rng.integers(0, len(inc), e.check_points // 4)])
        _, err_h = sweeps.check_against_lp(rb, adh, inc[k], ang[k], exact[k], lateral_internal=False, method="highs")
        errs.append(err)
        errs_highs.append(err_h)
    rev_pos = inc[cols["reversed"] > 0]
    al_pos = inc[cols["aligned"] > 0]
    summary = dict(
        figure=e.name, paper_text=sweeps.PAPER["fig10"]["text"],
        margin_at_deg={str(d): {c: at(c, d) for c in FIG10_COLUMNS[1:]} for d in (0, 45, 90, 110, 135, 180)},
        claims=dict(
            reversed_beats_aligned_at_0=at("reversed", 0) > at("aligned", 0),
            aligned_beats_reversed_at_90=at("aligned", 90) > at("reversed", 90),
            aligned_negative_at_135=at("aligned", 135) < 0,
            reversed_positive_at_110=at("reversed", 110) > 0,
        ),
        aligned_clings_up_to_deg=float(al_pos.max()) if len(al_pos) else None,
        reversed_clings_up_to_deg=float(rev_pos[rev_pos <= 180].max()) if len(rev_pos) else None,
        tail_helps_anywhere=bool(np.any(cols["aligned"] > cols["aligned_no_tail"]) or np.any(cols["reversed"] > cols["reversed_no_tail"])),
        max_abs_smoothed_minus_exact_N=float(max(errs)), exact_over="every incline of the four curves (exact LP mode)",
        max_abs_exact_minus_highs_N=float(max(errs_highs)), checked_points=4 * (1 + e.check_points // 4),
        all_converged=bool(cols["converged"].all()), flagged_points=cols["n_flagged"],
        alpha_deg=cfg.adhesion.alpha_deg, f_max_N=cfg.adhesion.f_max,
    )
    for d in out_dirs:
        with open(os.path.join(d, f"{e.name}.csv"), "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(FIG10_COLUMNS)
            for row in zip(*(cols[c] for c in FIG10_COLUMNS)):
                w.writerow([f"{row[0]:g}"] + [f"{v:.6f}" for v in row[1:]])
        plotting.plot_fig10(cols, os.path.join(d, f"{e.name}.png"),
                            title=f"{e.name}: margin vs incline, fore-aft internal forces (alpha* = {cfg.adhesion.alpha_deg:g})")
    return summary


def run_experiment(cfg: Config, run_dir: str):
    """Run ``cfg.experiment`` and write its files into ``run_dir`` (and ``cfg.out_dir`` if set)."""
    setup_jax(cfg)
    out_dirs = [run_dir] + ([cfg.out_dir] if cfg.out_dir else [])
    for d in out_dirs:
        os.makedirs(d, exist_ok=True)
    t = time.perf_counter()
    kind = cfg.experiment.kind
    if kind == "orientation_map":
        summary = _orientation_map(cfg, out_dirs)
    elif kind == "incline_curves":
        summary = _incline_curves(cfg, out_dirs)
    elif kind == "climbing_step":
        from .gait_run import run_climbing_step

        summary = run_climbing_step(cfg, out_dirs)
    elif kind == "design":
        from .design_run import run_design

        summary = run_design(cfg, out_dirs)
    else:
        from .limit_run import run_limit_surface

        summary = run_limit_surface(cfg, out_dirs)
    summary["seconds"] = round(time.perf_counter() - t, 2)
    import jax

    summary["host_devices"] = len(jax.devices())
    with open(os.path.join(run_dir, "summary.json"), "w") as fh:
        json.dump(summary, fh, indent=2)
    return summary
