"""Experiment kinds 'corner', 'pole', 'wall_to_ceiling' and 'rough': the robot's feet on terrain.

Each writes ``<name>.png``, merges its cases (prefixed with its name) and its curves into
``terrain.json`` and redraws ``terrain.png`` from that file, in every output folder.
"""

from __future__ import annotations

import functools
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

    return gj.solve_scene(batch, settings=cfg.solver.settings(), schedule=cfg.solver.schedule(), dtype=cfg.solver.dtype)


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


def _terrain_experiment(plot: str, what: str):
    """A terrain runner ``(cfg, out_dirs) -> summary`` from ``body(cfg, robot, t)`` (``t``: the terrain
    section), which returns ``(cases, curves, (checked, worst, flagged), statement, fields)``.

    The summary: the body's ``fields``, then its HiGHS check and flagged count, then ``statement``. Every
    output folder gets what every terrain experiment writes: its cases, curves and statement merged into
    ``terrain.json``, ``<name>.png`` drawn by ``plotting.<plot>`` (``what``: its subject, in the title)
    and ``terrain.png`` redrawn from the merged file.
    """

    def wrap(body):
        @functools.wraps(body)
        def run(cfg: Config, out_dirs):
            from gecko_jax.workflows import plotting

            name = cfg.experiment.name
            cases, curves, (checked, worst, flagged), statement, fields = body(
                cfg, cfg.robot.robot(), cfg.experiment.terrain
            )
            summary = dict(
                figure=name,
                robot=cfg.robot.name,
                **fields,
                highs_checked=checked,
                max_highs_outside_gap_N=worst,
                flagged_points=flagged,
                statement=statement,
            )
            for d in out_dirs:
                data = merge_into_json(
                    os.path.join(d, TERRAIN_FILE),
                    name,
                    cases,
                    curves,
                    statement,
                    lambda c: c["name"].startswith(name),  # cases are named by their experiment's name
                )
                getattr(plotting, plot)(
                    curves, os.path.join(d, f"{name}.png"), title=f"{name} ({cfg.robot.name}): {what}"
                )
                plotting.plot_terrain_overview(data["curves"], os.path.join(d, "terrain.png"))
            return summary

        return run

    return wrap


def _per_model(head, models, clause, tail="."):
    """A statement over the feet models: ``head``, then ``clause(model, its summary)`` for each of ``models``
    (``; ``-separated), then ``tail``."""
    return head + "; ".join(clause(k, v) for k, v in models.items()) + tail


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


@_terrain_experiment("plot_terrain_curves", "vertical inside corner")
def run_corner(cfg: Config, robot, t):
    """The margin against the angle of a vertical inside corner, its feet on both walls."""
    import gecko_jax as gj
    from gecko_jax.model import terrain

    angles = grid_points(t.corner_deg)
    series, cases, worst, checked, flagged = _sweep_models(
        cfg,
        lambda feet, tail, a: terrain.corner_scene(robot, feet, a, tail_limit=tail),
        angles,
        f"{cfg.experiment.name}_",
    )
    curves = dict(x=angles.tolist(), xlabel="corner angle (deg; 180 = flat wall)", series=series)
    base = curves["series"][t.feet.model]
    i90 = int(np.argmin(np.abs(angles - 90)))
    flat = (
        float(gj.margin(robot, _models(cfg)[0][1][0], 90.0, np.zeros(robot.n_feet)))
        if t.feet.model == "directional_adhesion" and not t.contacts
        else None
    )
    fields = dict(
        margin_at_90_N=base[i90],
        margin_at_180_N=base[-1],
        flat_wall_margin_N=flat,
        best_corner_deg=float(angles[int(np.nanargmax(np.array(base, float)))]),
        series={
            k: dict(min=float(np.nanmin(np.array(v, float))), max=float(np.nanmax(np.array(v, float))))
            for k, v in curves["series"].items()
        },
    )
    statement = (
        f"Inside corner, {t.feet.model} feet: margin {base[i90]:.3f} N in a 90 deg corner against {base[-1]:.3f} N "
        f"on the flat wall (180 deg); the narrowest corner swept ({angles[0]:g} deg) gives {base[0]:.3f} N: walls "
        f"that face each other let the feet squeeze."
        + "".join(
            f" {k}: {v[i90]:.3f} N at 90 deg, {v[-1]:.3f} N flat."
            for k, v in curves["series"].items()
            if k != t.feet.model
        )
    )
    return cases, curves, (checked, worst, flagged), statement, fields


@_terrain_experiment("plot_terrain_pole", "vertical pole")
def run_pole(cfg: Config, robot, t):
    """The margin on a vertical pole against its radius (the feet's spread fixed) and against the feet's
    spread around it (the radius fixed)."""
    from gecko_jax.model import terrain

    name = cfg.experiment.name
    radii, spreads = grid_points(t.radius_m), grid_points(t.spread_deg)
    c_r = dict(x=radii.tolist(), xlabel=f"pole radius (m), feet spread {t.pole_spread_deg:g} deg", series={})
    c_s = dict(x=spreads.tolist(), xlabel=f"feet spread around the pole (deg), radius {t.pole_radius_m:g} m", series={})
    s_r, cases_r, w_r, n_r, f_r = _sweep_models(
        cfg,
        lambda feet, tail, r: terrain.pole_scene(robot, feet, r, t.pole_spread_deg, tail_limit=tail),
        radii,
        f"{name}_r_",
        every=3,
        checks=t.highs_checks // 2,
    )
    s_s, cases_s, w_s, n_s, f_s = _sweep_models(
        cfg,
        lambda feet, tail, sp: terrain.pole_scene(robot, feet, t.pole_radius_m, sp, tail_limit=tail),
        spreads,
        f"{name}_spread_",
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

    def clause(k, v):
        return (
            f"{k} feet {v['margin_at_min_radius_N']:.3f} N at r = {radii[0]:g} m and "
            f"{v['margin_at_max_radius_N']:.3f} N "
            f"at {radii[-1]:g} m ({t.pole_spread_deg:g} deg spread), best spread {v['best_spread_deg']:g} deg "
            f"({v['best_spread_margin_N']:.3f} N at r = {t.pole_radius_m:g} m)"
        )

    return cases, curves, (checked, worst, flagged), _per_model("Pole: ", summ, clause), dict(models=summ)


@_terrain_experiment("plot_terrain_curves", "wall-to-ceiling edge")
def run_wall_to_ceiling(cfg: Config, robot, t):
    """The margin as the body pitches through a wall-to-ceiling edge: rear feet on the wall, front feet on
    the ceiling."""
    from gecko_jax.model import terrain

    pitch = grid_points(t.pitch_deg)
    curves = dict(
        x=pitch.tolist(), xlabel="body pitch through the edge (deg; 0 on the wall, 90 on the ceiling)", series={}
    )
    curves["series"], cases, worst, checked, flagged = _sweep_models(
        cfg,
        lambda feet, tail, b: terrain.wall_to_ceiling_scene(robot, feet, b, tail_limit=tail),
        pitch,
        f"{cfg.experiment.name}_",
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

    def clause(k, v):
        fails = (
            "holds throughout" if v["holds_through"] else f"fails on {v['fails_deg'][0]:g}-{v['fails_deg'][1]:g} deg"
        )
        return f"{k} feet: smallest margin {v['min_N']:.3f} N at {v['min_at_deg']:g} deg pitch, " + fails

    head = "Wall to ceiling (rear feet on the wall, front feet on the ceiling): "
    return cases, curves, (checked, worst, flagged), _per_model(head, summ, clause), dict(models=summ)


@_terrain_experiment("plot_terrain_rough", "rough wall")
def run_rough(cfg: Config, robot, t):
    """The margin's median, 5th percentile and the fraction of scenes that hold on a rough wall, its facets'
    normals random within a cone, against the cone's angle."""
    from gecko_jax.model import terrain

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
                    f"{cfg.experiment.name}_{label}_cone{c:g}_",
                    batch,
                    sol,
                    [(int(i), f"s{int(i)}") for i in range(min(per_cone, t.samples))],
                )
        curves["series"][label], curves["p5"][label], curves["fraction"][label] = med, p5, frac
    models = {
        k: dict(median_N=curves["series"][k], p5_N=curves["p5"][k], fraction_holding=curves["fraction"][k])
        for k in curves["series"]
    }

    def clause(k, v):
        return (
            f"{k} feet: median margin {v['median_N'][0]:.3f} -> {v['median_N'][-1]:.3f} N, 5th percentile "
            f"{v['p5_N'][0]:.3f} -> {v['p5_N'][-1]:.3f} N, holding {100 * v['fraction_holding'][0]:.1f}% -> "
            f"{100 * v['fraction_holding'][-1]:.1f}% from a {cones[0]:g} to a {cones[-1]:g} deg cone"
        )

    statement = _per_model("Rough wall: ", models, clause, f" ({t.samples} scenes per cone).")
    return cases, curves, (checked, worst, flagged), statement, dict(samples_per_cone=t.samples, models=models)


EXPERIMENTS = (
    Experiment("corner", run_corner, sections=("terrain",)),
    Experiment("pole", run_pole, sections=("terrain",)),
    Experiment("wall_to_ceiling", run_wall_to_ceiling, sections=("terrain",)),
    Experiment("rough", run_rough, sections=("terrain",)),
)
