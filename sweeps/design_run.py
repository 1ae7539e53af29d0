"""Design studies (experiment kind 'design'): optimized layout vs StickyBot vs random search."""

from __future__ import annotations

import dataclasses
import json
import os

import jax.numpy as jnp
import numpy as np

from .registry import Experiment
from .schema import Config, design_space


def baseline(cfg: Config, space):
    """The configured robot as a fixed-geometry design: ``(space, design)`` with the robot's feet.

    In a mirror-symmetric space the robot's feet must already be in the
    space's mirrored order (StickyBot's are); otherwise, and for an odd
    foot count, every foot is free (its angles are searched one by one).
    """
    from gecko_jax.analyses import design as D

    fp = np.asarray(cfg.robot.foot_positions, float)
    tail_y = jnp.asarray(0.0 if cfg.robot.tail_position is None else float(cfg.robot.tail_position[1]))
    # A fixed geometry moves neither alpha* nor the tail, but the projection would clip them into
    # the space's ranges: only a value outside its range narrows the range (a space of its own,
    # compiled anew); otherwise the baseline shares the optimized space's compiled step.
    alpha = float(cfg.adhesion.alpha_deg)
    fixed = {} if space.alpha_range[0] <= alpha <= space.alpha_range[1] else dict(alpha_range=(alpha, alpha))
    if space.tail_range is not None and not space.tail_range[0] <= float(tail_y) <= space.tail_range[1]:
        fixed["tail_range"] = (float(tail_y), float(tail_y))
    if space.mirror:
        free = [2 * k if k % 2 == 0 else 2 * k + 1 for k in range(space.n_free)]
        if np.allclose(np.asarray(D.full_feet(space, jnp.asarray(fp[free, :2]))), fp):
            sp = dataclasses.replace(space, **fixed)
            return sp, D.Design(
                jnp.asarray(fp[free, :2]),
                jnp.zeros((space.n_tasks, space.n_free)),
                jnp.asarray(float(cfg.adhesion.alpha_deg)),
                tail_y,
            )
    sp = dataclasses.replace(space, mirror=False, n_feet=len(fp), **fixed)
    return sp, D.Design(
        jnp.asarray(fp[:, :2]), jnp.zeros((space.n_tasks, len(fp))), jnp.asarray(float(cfg.adhesion.alpha_deg)), tail_y
    )


def run_design(cfg: Config, out_dirs):
    from gecko_jax.analyses import design as D
    from gecko_jax.workflows import plotting

    dc = cfg.experiment.design
    space = design_space(cfg)
    rng = np.random.default_rng(cfg.seed)
    # Gradient optimizer: several random feasible starts, angles initialized on a 15 deg grid.
    evaluations, runs = 0, []
    for s in range(dc.starts):
        start = D.random_design(space, rng)
        if space.mirror and space.n_feet == 4:
            ang, _, n_init = D.grid_angles(space, start, 15.0)
            start = dataclasses.replace(start, angles=jnp.asarray(ang))
        else:
            n_init = 0  # other layouts start from random_design's random angles
        best, log = D.optimize(
            space,
            start,
            steps=dc.steps,
            learning_rate=dc.learning_rate,
            log_every=dc.log_every,
            progress=cfg.solver.progress,
            desc=f"design start {s + 1}/{dc.starts}",
        )
        evaluations += n_init + dc.steps * space.n_tasks
        runs.append((float(np.min(D.exact_margins(space, best))), best, log, s))
    runs.sort(key=lambda r: -r[0])
    exact_best, best, log, start_id = runs[0]
    robot, adh, angles = D.build(space, best)
    opt_lp = D.exact_margins(space, best)
    opt_smooth = np.asarray(D.task_margins(space, best))
    # Baseline 1: the configured robot's geometry (StickyBot's Table I by default) with its best angles per task.
    sb_space, sb = baseline(cfg, space)
    sb_best, sb_info = D.best_angles(
        sb_space,
        sb,
        starts=dc.angle_starts,
        steps=dc.steps // 2,
        learning_rate=dc.learning_rate,
        seed=cfg.seed,
        progress=cfg.solver.progress,
    )
    sb_lp = D.exact_margins(sb_space, sb_best)
    # Baseline 2: random search with the same number of margin evaluations.
    rs_best, rs_info = D.random_search(space, evaluations, seed=cfg.seed + 1)
    rs_lp = D.exact_margins(space, rs_best)
    result = dict(
        name=cfg.experiment.name,
        robot=cfg.robot.name,
        baseline_name=cfg.robot.name,
        foot_positions=np.asarray(robot.foot_positions).tolist(),
        tail_position=None if robot.tail_position is None else np.asarray(robot.tail_position).tolist(),
        mass=float(robot.mass),
        mu=float(adh.mu),
        alpha_deg=float(adh.alpha_deg),
        f_max=float(adh.f_max),
        inclines_deg=list(space.inclines_deg),
        lateral_internal=space.lateral_internal,
        foot_angles_deg=np.asarray(angles).tolist(),
        margin_smoothed=opt_smooth.tolist(),
        margin_lp=opt_lp.tolist(),
        worst_margin_lp=float(opt_lp.min()),
        baseline_margin_lp=sb_lp.tolist(),
        baseline_worst_margin_lp=float(sb_lp.min()),
        baseline_foot_angles_deg=np.asarray(D.full_angles(sb_space, sb_best.angles)).tolist(),
        baseline_angle_search=sb_info,
        random_search_margin_lp=rs_lp.tolist(),
        random_search_worst_margin_lp=float(rs_lp.min()),
        random_search=rs_info,
        gradient_evaluations=evaluations,
        ratio_vs_stickybot=float(opt_lp.min() / sb_lp.min()) if sb_lp.min() > 0 else None,
        constraint_violation=D.constraint_violation(space, best),
        starts=[dict(start=s, exact_worst=e) for e, _, _, s in runs],
        best_start=start_id,
        log=log,
        constraints=dict(
            envelope=list(space.envelope),
            min_spacing=space.min_spacing,
            alpha_range=list(space.alpha_range),
            tail_range=space.tail_range,
            mirror=space.mirror,
        ),
    )
    sb_robot, _, _ = D.build(sb_space, sb_best)
    for d in out_dirs:
        with open(os.path.join(d, f"design_{cfg.experiment.name.removeprefix('design_')}.json"), "w") as fh:
            json.dump(result, fh, indent=2)
        plotting.plot_design(
            result,
            np.asarray(sb_robot.foot_positions),
            None if sb_robot.tail_position is None else np.asarray(sb_robot.tail_position),
            np.asarray(result["baseline_foot_angles_deg"]),
            os.path.join(d, f"design_{cfg.experiment.name.removeprefix('design_')}.png"),
        )
    return dict(
        figure=cfg.experiment.name,
        worst_margin_lp=result["worst_margin_lp"],
        baseline_worst_margin_lp=result["baseline_worst_margin_lp"],
        random_search_worst_margin_lp=result["random_search_worst_margin_lp"],
        ratio_vs_stickybot=result["ratio_vs_stickybot"],
        gradient_evaluations=evaluations,
        constraint_violation=result["constraint_violation"],
    )


EXPERIMENTS = (Experiment("design", run_design, sections=("design",)),)
