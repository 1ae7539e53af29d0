"""Experiment kinds 'corner', 'pole', 'wall_to_ceiling' and 'rough': the robot's feet on terrain.

Each writes ``<name>.png``, merges its cases (prefixed with its name) and its curves into
``terrain.json`` and redraws ``terrain.png`` from that file, in every output folder.
"""

from __future__ import annotations

import os

import numpy as np

from .common import grid_points, json_number, merge_into_json, spread_indices
from .registry import Experiment
from .schema import Config

TERRAIN_FILE = "terrain.json"


def _models(cfg: Config):
    """``[(label, feet limits, tail limit)]``: the configured feet, and the comparison model if set."""
    t = cfg.experiment.terrain
    n = len(cfg.robot.foot_positions)
    key = "experiment.terrain"
    out = [(t.feet.model, t.feet_limits(n, t.feet, key), t.tail.limit(f"{key}.tail"))]
    if t.compare is not None and t.compare.model != t.feet.model:
        out.append((t.compare.model, [t.compare.limit(f"{key}.compare")] * n, t.tail.limit(f"{key}.tail")))
    return out


def _solve(cfg: Config, batch):
    import gecko_jax as gj

    return gj.solve_scene(batch, settings=cfg.solver.settings(), dtype=cfg.solver.dtype)


def _check_highs(batch, sol, idx):
    """Max over ``idx`` of the distance of the smoothed margin from ``[d* - gap, d*]`` (0 when inside), and the
    count."""
    import jax

    from gecko_jax.model import scene
    from gecko_jax.solve import reference

    flat = scene.broadcast_flat(batch, scene.batch_shape(batch))
    worst, n = 0.0, 0
    m = np.asarray(sol.margin).reshape(-1)
    gap = np.asarray(sol.gap_bound).reshape(-1)
    for i in idx:
        ref = reference.lp_scene(jax.tree_util.tree_map(np.asarray, scene.take(flat, int(i)))).margin
        if not (np.isfinite(ref) and np.isfinite(m[i])):
            continue
        worst = max(worst, max(0.0, m[i] - ref - 1e-9, (ref - gap[i]) - m[i] - 1e-9))
        n += 1
    return worst, n


def _cases(prefix, batch, sol, labels):
    import jax

    from gecko_jax.model import scene

    flat = scene.broadcast_flat(batch, scene.batch_shape(batch))
    out = []
    for i, label in labels:
        one = jax.tree_util.tree_map(np.asarray, scene.take(flat, int(i)))
        d = scene.scene_to_dict(one, forces=np.asarray(sol.forces).reshape(-1, one.n_contacts, 3)[i])
        d = dict(
            name=f"{prefix}{label}",
            margin=json_number(np.asarray(sol.margin).reshape(-1)[i]),
            gap_bound=float(np.asarray(sol.gap_bound).reshape(-1)[i]),
            **d,
        )
        out.append(d)
    return out


def _summary(cfg: Config, checked, worst, flagged, **fields):
    """A terrain experiment's summary: its own fields, then the HiGHS check and the flagged count."""
    return dict(
        figure=cfg.experiment.name,
        robot=cfg.robot.name,
        **fields,
        highs_checked=checked,
        max_highs_outside_gap_N=worst,
        flagged_points=flagged,
    )


def _write(cfg: Config, out_dirs, name, cases, curves, summary, plot):
    from gecko_jax.workflows import plotting

    for d in out_dirs:
        data = merge_into_json(
            os.path.join(d, TERRAIN_FILE),
            name,
            cases,
            curves,
            summary["statement"],
            lambda c: c["name"].startswith(name),  # cases are named by their experiment's name
        )
        plot(os.path.join(d, f"{name}.png"))
        plotting.plot_terrain_overview(data["curves"], os.path.join(d, "terrain.png"))


def _sweep_models(cfg: Config, build, xs, prefix, every=1, checks=None):
    """Solve ``build(feet, tail, x)`` over ``xs`` for each feet model: ``(series, cases, worst, checked, flagged)``."""
    from gecko_jax.model.scene import stack_scenes

    t = cfg.experiment.terrain
    series, cases, worst, checked, flagged = {}, [], 0.0, 0, 0
    for label, feet, tail in _models(cfg):
        batch = stack_scenes([build(feet, tail, float(x)) for x in xs])
        sol = _solve(cfg, batch)
        series[label] = [json_number(v) for v in np.asarray(sol.margin)]
        w, n = _check_highs(batch, sol, spread_indices(len(xs), t.highs_checks if checks is None else checks))
        worst, checked, flagged = max(worst, w), checked + n, flagged + int(np.sum(~np.asarray(sol.converged)))
        cases += _cases(f"{prefix}{label}_", batch, sol, [(i, f"{x:g}") for i, x in enumerate(xs)][::every])
    return series, cases, worst, checked, flagged


def run_corner(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax.model import terrain
    from gecko_jax.workflows import plotting

    e, t = cfg.experiment, cfg.experiment.terrain
    robot = cfg.robot.robot()
    angles = grid_points(t.corner_deg)
    series, cases, worst, checked, flagged = _sweep_models(
        cfg, lambda feet, tail, a: terrain.corner_scene(robot, feet, a, tail_limit=tail), angles, f"{e.name}_"
    )
    curves = dict(x=angles.tolist(), xlabel="corner angle (deg; 180 = flat wall)", series=series)
    base = curves["series"][t.feet.model]
    i90 = int(np.argmin(np.abs(angles - 90)))
    flat = (
        float(gj.margin(robot, _models(cfg)[0][1][0], 90.0, np.zeros(robot.n_feet)))
        if t.feet.model == "directional_adhesion" and not t.contacts
        else None
    )
    summary = _summary(
        cfg,
        checked,
        worst,
        flagged,
        margin_at_90_N=base[i90],
        margin_at_180_N=base[-1],
        flat_wall_margin_N=flat,
        best_corner_deg=float(angles[int(np.nanargmax(np.array(base, float)))]),
        series={
            k: dict(min=float(np.nanmin(np.array(v, float))), max=float(np.nanmax(np.array(v, float))))
            for k, v in curves["series"].items()
        },
    )
    summary["statement"] = (
        f"Inside corner, {t.feet.model} feet: margin {base[i90]:.3f} N in a 90 deg corner against {base[-1]:.3f} N "
        f"on the flat wall (180 deg); the narrowest corner swept ({angles[0]:g} deg) gives {base[0]:.3f} N: walls "
        f"that face each other let the feet squeeze."
        + "".join(
            f" {k}: {v[i90]:.3f} N at 90 deg, {v[-1]:.3f} N flat."
            for k, v in curves["series"].items()
            if k != t.feet.model
        )
    )
    _write(
        cfg,
        out_dirs,
        e.name,
        cases,
        curves,
        summary,
        lambda p: plotting.plot_terrain_curves(curves, p, title=f"{e.name} ({cfg.robot.name}): vertical inside corner"),
    )
    return summary


def run_pole(cfg: Config, out_dirs):
    from gecko_jax.model import terrain
    from gecko_jax.workflows import plotting

    e, t = cfg.experiment, cfg.experiment.terrain
    robot = cfg.robot.robot()
    radii, spreads = grid_points(t.radius_m), grid_points(t.spread_deg)
    c_r = dict(x=radii.tolist(), xlabel=f"pole radius (m), feet spread {t.pole_spread_deg:g} deg", series={})
    c_s = dict(x=spreads.tolist(), xlabel=f"feet spread around the pole (deg), radius {t.pole_radius_m:g} m", series={})
    s_r, cases_r, w_r, n_r, f_r = _sweep_models(
        cfg,
        lambda feet, tail, r: terrain.pole_scene(robot, feet, r, t.pole_spread_deg, tail_limit=tail),
        radii,
        f"{e.name}_r_",
        every=3,
        checks=t.highs_checks // 2,
    )
    s_s, cases_s, w_s, n_s, f_s = _sweep_models(
        cfg,
        lambda feet, tail, sp: terrain.pole_scene(robot, feet, t.pole_radius_m, sp, tail_limit=tail),
        spreads,
        f"{e.name}_spread_",
        every=3,
        checks=t.highs_checks // 2,
    )
    c_r["series"], c_s["series"] = s_r, s_s
    cases, worst, checked, flagged = cases_r + cases_s, max(w_r, w_s), n_r + n_s, f_r + f_s
    curves = dict(radius=c_r, spread=c_s)

    def arr(v):
        return np.array(v, float)

    summ = {}
    for label in c_r["series"]:
        r, s = arr(c_r["series"][label]), arr(c_s["series"][label])
        summ[label] = dict(
            margin_at_min_radius_N=json_number(r[0]),
            margin_at_max_radius_N=json_number(r[-1]),
            best_spread_deg=float(spreads[int(np.nanargmax(s))]) if np.any(np.isfinite(s)) else None,
            best_spread_margin_N=json_number(np.nanmax(s)) if np.any(np.isfinite(s)) else None,
            holds_spread_deg=[
                float(spreads[np.isfinite(s) & (s > 0)].min()),
                float(spreads[np.isfinite(s) & (s > 0)].max()),
            ]
            if np.any(s > 0)
            else None,
        )
    summary = _summary(
        cfg,
        checked,
        worst,
        flagged,
        models=summ,
    )
    summary["statement"] = (
        "Pole: "
        + "; ".join(
            f"{k} feet {v['margin_at_min_radius_N']:.3f} N at r = {radii[0]:g} m and "
            f"{v['margin_at_max_radius_N']:.3f} N "
            f"at {radii[-1]:g} m ({t.pole_spread_deg:g} deg spread), best spread {v['best_spread_deg']:g} deg "
            f"({v['best_spread_margin_N']:.3f} N at r = {t.pole_radius_m:g} m)"
            for k, v in summ.items()
        )
        + "."
    )
    _write(
        cfg,
        out_dirs,
        e.name,
        cases,
        curves,
        summary,
        lambda p: plotting.plot_terrain_pole(curves, p, title=f"{e.name} ({cfg.robot.name}): vertical pole"),
    )
    return summary


def run_wall_to_ceiling(cfg: Config, out_dirs):
    from gecko_jax.model import terrain
    from gecko_jax.workflows import plotting

    e, t = cfg.experiment, cfg.experiment.terrain
    robot = cfg.robot.robot()
    pitch = grid_points(t.pitch_deg)
    curves = dict(
        x=pitch.tolist(), xlabel="body pitch through the edge (deg; 0 on the wall, 90 on the ceiling)", series={}
    )
    curves["series"], cases, worst, checked, flagged = _sweep_models(
        cfg,
        lambda feet, tail, b: terrain.wall_to_ceiling_scene(robot, feet, b, tail_limit=tail),
        pitch,
        f"{e.name}_",
        every=2,
    )
    summ = {}
    for label, v in curves["series"].items():
        v = np.array(v, float)
        holds = np.isfinite(v) & (v > 0)
        summ[label] = dict(
            min_N=json_number(np.nanmin(v)),
            min_at_deg=float(pitch[int(np.nanargmin(v))]),
            holds_through=bool(np.all(holds)),
            fails_deg=[float(pitch[~holds].min()), float(pitch[~holds].max())] if np.any(~holds) else None,
        )
    summary = _summary(
        cfg,
        checked,
        worst,
        flagged,
        models=summ,
    )
    summary["statement"] = (
        "Wall to ceiling (rear feet on the wall, front feet on the ceiling): "
        + "; ".join(
            f"{k} feet: smallest margin {v['min_N']:.3f} N at {v['min_at_deg']:g} deg pitch, "
            + (
                "holds throughout"
                if v["holds_through"]
                else f"fails on {v['fails_deg'][0]:g}-{v['fails_deg'][1]:g} deg"
            )
            for k, v in summ.items()
        )
        + "."
    )
    _write(
        cfg,
        out_dirs,
        e.name,
        cases,
        curves,
        summary,
        lambda p: plotting.plot_terrain_curves(curves, p, title=f"{e.name} ({cfg.robot.name}): wall-to-ceiling edge"),
    )
    return summary


def run_rough(cfg: Config, out_dirs):
    from gecko_jax.model import terrain
    from gecko_jax.workflows import plotting

    e, t = cfg.experiment, cfg.experiment.terrain
    robot = cfg.robot.robot()
    rng = np.random.default_rng(cfg.seed)
    cones = np.asarray(t.cone_deg, float)
    curves = dict(
        x=cones.tolist(),
        xlabel="facet normals within a cone of (deg) about the wall's normal",
        series={},
        p5={},
        fraction={},
    )
    cases, worst, checked, flagged = [], 0.0, 0, 0
    per_cone = max(1, -(-t.cases_written // len(cones))) if t.cases_written else 0
    for label, feet, tail in _models(cfg):
        med, p5, frac = [], [], []
        for c in cones:
            batch = terrain.rough_scenes(robot, feet, float(c), t.samples, rng, tail_limit=tail)
            sol = _solve(cfg, batch)
            m = np.asarray(sol.margin)
            conv = np.asarray(sol.converged)
            flagged += int(np.sum(~conv))
            med.append(json_number(np.nanmedian(m)))
            p5.append(json_number(np.nanpercentile(m, 5)))
            frac.append(float(np.mean(conv & (m >= 0))))
            w, n = _check_highs(batch, sol, rng.choice(t.samples, min(t.highs_checks, t.samples), replace=False))
            worst, checked = max(worst, w), checked + n
            if per_cone:
                cases += _cases(
                    f"{e.name}_{label}_cone{c:g}_",
                    batch,
                    sol,
                    [(int(i), f"s{int(i)}") for i in range(min(per_cone, t.samples))],
                )
        curves["series"][label], curves["p5"][label], curves["fraction"][label] = med, p5, frac
    summary = _summary(
        cfg,
        checked,
        worst,
        flagged,
        samples_per_cone=t.samples,
        models={
            k: dict(median_N=curves["series"][k], p5_N=curves["p5"][k], fraction_holding=curves["fraction"][k])
            for k in curves["series"]
        },
    )
    summary["statement"] = (
        "Rough wall: "
        + "; ".join(
            f"{k} feet: median margin {v[0]:.3f} -> {v[-1]:.3f} N, 5th percentile {curves['p5'][k][0]:.3f} -> "
            f"{curves['p5'][k][-1]:.3f} N, holding {100 * curves['fraction'][k][0]:.1f}% -> "
            f"{100 * curves['fraction'][k][-1]:.1f}% from a {cones[0]:g} to a {cones[-1]:g} deg cone"
            for k, v in curves["series"].items()
        )
        + f" ({t.samples} scenes per cone)."
    )
    _write(
        cfg,
        out_dirs,
        e.name,
        cases,
        curves,
        summary,
        lambda p: plotting.plot_terrain_rough(curves, p, title=f"{e.name} ({cfg.robot.name}): rough wall"),
    )
    return summary


EXPERIMENTS = (
    Experiment("corner", run_corner, sections=("terrain",)),
    Experiment("pole", run_pole, sections=("terrain",)),
    Experiment("wall_to_ceiling", run_wall_to_ceiling, sections=("terrain",)),
    Experiment("rough", run_rough, sections=("terrain",)),
)
