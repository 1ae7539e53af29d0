"""Runners of the grid studies beside the paper: an active tail, head-down climbing, the robust
support region (a grid of COM offsets) and passive ankles, on the helpers of ``grid_run.py``."""

from __future__ import annotations

import os

import numpy as np

from gecko_jax.workflows.sweeps import best_index, n_flagged

from .common import (
    build,
    default_dofs,
    grid_of,
    intervals,
    solver_keywords,
    summary_of,
    write_csv,
    write_dataset,
    write_table_figure,
)
from .grid_run import check_points_lp, incline_axis, incline_grid
from .registry import Experiment
from .schema import Config, ConfigError

ACTIVE_TAIL_COLUMNS = [
    "incline_deg",
    "aligned_tail",
    "aligned_lifted",
    "aligned_active",
    "aligned_engaged",
    "reversed_tail",
    "reversed_lifted",
    "reversed_active",
    "reversed_engaged",
]


def _active_tail(cfg: Config, out_dirs):
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    if cfg.robot.tail_position is None:
        raise ConfigError(f"experiment=active_tail needs a robot with a tail; robot {cfg.robot.name!r} has none")
    res, cols = incline_grid(cfg)
    inc = cols["incline_deg"]
    out = {"incline_deg": inc}
    summary = summary_of(cfg, gap_bound_N=res.attrs["gap_bound"])
    for mode in ("aligned", "reversed"):
        tail, lifted = cols[mode], cols[mode + "_no_tail"]
        # Engaged only where the tail helps by more than the smoothing bias (a tie lifts it).
        engaged = tail > lifted + res.attrs["gap_bound"]
        out.update(
            {
                f"{mode}_tail": tail,
                f"{mode}_lifted": lifted,
                f"{mode}_active": np.where(engaged, tail, lifted),
                f"{mode}_engaged": engaged.astype(float),
            }
        )

        def pos(v):
            return float(inc[v > 0].max()) if np.any(v > 0) else None

        summary[mode] = dict(
            tail_helps_deg=intervals(inc, engaged),
            tail_hinders_deg=intervals(inc, lifted > tail + res.attrs["gap_bound"]),
            max_gain_N=float(np.max(np.where(engaged, tail - lifted, 0.0))),
            clings_up_to_deg=dict(tail=pos(tail), lifted=pos(lifted), active=pos(out[f"{mode}_active"])),
            margin_at_90_N=dict(tail=float(np.interp(90, inc, tail)), lifted=float(np.interp(90, inc, lifted))),
        )
    checks = check_points_lp(cfg, res, min(e.check_points, 40))
    h = summary["aligned"]["tail_helps_deg"]
    summary.update(
        checks,
        flagged_points=n_flagged(res),
        statement=(
            f"In this model the tail helps (rear aligned) on inclines {h} deg and hinders or does nothing "
            f"elsewhere; an active tail lifted where it hinders keeps the no-tail margin there."
        ),
    )
    title = f"{e.name} ({cfg.robot.name}): tail engaged or lifted per incline"
    write_table_figure(out_dirs, e.name, ACTIVE_TAIL_COLUMNS, out, plotting.plot_active_tail, title)
    return summary


HEAD_DOWN_COLUMNS = ["incline_deg", "aligned", "reversed", "best", "best_rear_deg"]


def _head_down(cfg: Config, out_dirs):
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    inc = e.axis_arrays()["incline_deg"]
    search = np.arange(-180.0, 180.0, e.best_step_deg)
    rear = np.concatenate([[0.0, 180.0], search])
    res = grid_of(cfg, {"incline_deg": inc, e.rear_dof: rear}, stored=True)
    m = np.where(res["converged"].values, res["margin"].values, -np.inf)
    k = np.argmax(m[:, 2:], axis=1)
    out = dict(
        incline_deg=inc,
        aligned=res["margin"].values[:, 0],
        reversed=res["margin"].values[:, 1],
        best=np.maximum(m[np.arange(len(inc)), 2 + k], np.maximum(m[:, 0], m[:, 1])),
    )
    best_rear = search[k]
    # The aligned / reversed poses are on the search grid's best only when they win it.
    best_rear = np.where(m[:, 0] >= out["best"], 0.0, np.where(m[:, 1] >= out["best"], 180.0, best_rear))
    out["best_rear_deg"] = best_rear

    def at(c, deg):
        return float(np.interp(deg, inc, out[c]))

    hd = inc < 0
    checks = check_points_lp(cfg, res, min(e.check_points, 40))
    summary = summary_of(
        cfg,
        best_step_deg=e.best_step_deg,
        margin_at_deg={
            str(dg): {c: at(c, dg) for c in HEAD_DOWN_COLUMNS[1:]} for dg in (-135, -90, -45, 0, 45, 90, 135)
        },
        head_down_reversed_beats_aligned_deg=intervals(inc[hd], (out["reversed"] > out["aligned"])[hd]),
        head_up_aligned_beats_reversed_deg=intervals(inc[~hd], (out["aligned"] > out["reversed"])[~hd]),
        clings_deg=dict(
            aligned=intervals(inc, out["aligned"] > 0),
            reversed=intervals(inc, out["reversed"] > 0),
            best=intervals(inc, out["best"] > 0),
        ),
        **checks,
        gap_bound_N=res.attrs["gap_bound"],
        flagged_points=n_flagged(res),
    )
    title = f"{e.name} ({cfg.robot.name}): rear feet aligned, reversed and best"
    write_table_figure(out_dirs, e.name, HEAD_DOWN_COLUMNS, out, plotting.plot_head_down, title)
    return summary


def best_dofs(cfg: Config, incline_deg: float, step: float, **kw):
    """Best values of every angle DOF at one incline on a ``step`` grid over [-180, 180) (deg), nominal COM."""
    am = cfg.angle_map()
    search = np.arange(-180.0, 180.0, step)
    n_pts = len(search) ** len(am.names)
    if n_pts > 400_000:
        raise ConfigError(
            f"experiment.support_region.best_step_deg = {step} gives {n_pts} angle combinations for "
            f"{len(am.names)} DOFs; use a coarser step or angles=given"
        )
    res = grid_of(cfg, {k: search for k in am.names}, incline_deg=incline_deg, progress=False, **kw)
    m = np.where(res["converged"].values, res["margin"].values, -np.inf)
    i = best_index(m)  # exact ties (mirrored poses) go to the first, not to rounding
    return {k: float(search[j]) for k, j in zip(am.names, i, strict=False)}, float(m[i])


def _support_region(cfg: Config, out_dirs):
    import dataclasses

    from gecko_jax.model.robot import inside_polygon, support_polygon
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    s = e.support_region
    robot = cfg.robot.robot()
    dx, dy = s.com_axes(robot, "experiment.support_region")
    am0 = cfg.angle_map()
    verts, eqs = support_polygon(robot)
    margins, angles, dofs, rows, gap = [], [], [], [], 0.0
    for inc in s.inclines_deg:
        vals = best_dofs(cfg, inc, s.best_step_deg)[0] if s.angles == "best" else default_dofs(am0)
        am = dataclasses.replace(am0, defaults_deg=tuple(vals[k] for k in am0.names))
        res = grid_of(cfg, {"com_dx": dx, "com_dy": dy}, incline_deg=inc, angle_map=am, desc=f"{e.name} {inc:g} deg")
        margins.append(res["margin"].values)
        angles.append(am.angles())
        dofs.append(vals)
        gap = max(gap, res.attrs["gap_bound"])
        X, Y = np.meshgrid(dx, dy, indexing="ij")
        inside = inside_polygon(np.stack([X, Y], -1), eqs)
        cell = float((dx[1] - dx[0]) * (dy[1] - dy[0])) if len(dx) > 1 and len(dy) > 1 else 0.0
        ok = np.isfinite(res["margin"].values)
        rows.append(
            dict(
                incline_deg=float(inc),
                dofs_deg=vals,
                area_margin_ge_0_m2=cell * int(np.sum(res["margin"].values[ok] >= 0)),
                area_margin_ge_floor_m2=cell * int(np.sum(res["margin"].values[ok] >= s.floor)),
                min_margin_inside_polygon_N=float(np.nanmin(np.where(inside, res["margin"].values, np.nan)))
                if inside.any()
                else None,
                fraction_of_polygon_with_margin_ge_0=float(
                    np.mean(res["margin"].values[inside] >= -res.attrs["gap_bound"])
                )
                if inside.any()
                else None,
                area_ge_0_outside_polygon_m2=cell * int(np.sum((res["margin"].values >= 0) & ~inside)),
                margin_at_nominal_com_N=float(res["margin"].values[np.argmin(np.abs(dx)), np.argmin(np.abs(dy))]),
                flagged_points=n_flagged(res),
            )
        )
        # HiGHS at random COM positions of this incline, with this incline's angles.
        rows[-1].update(check_points_lp(cfg, res, min(e.check_points, 15), fixed=dict(vals, incline_deg=float(inc))))
    margin = np.stack(margins)
    data = dict(
        incline_deg=np.asarray(s.inclines_deg, float),
        com_dx=dx,
        com_dy=dy,
        margin=margin,
        foot_positions=np.asarray(robot.foot_positions, float),
        tail_position=np.asarray(robot.tail_position, float) if robot.has_tail else np.full(3, np.nan),
        mass=float(robot.mass),
        foot_angles_deg=np.stack(angles),
        mu=cfg.adhesion.mu,
        alpha_deg=cfg.adhesion.alpha_deg,
        f_max=cfg.adhesion.f_max,
        lateral_internal=e.lateral_internal,
        floor=s.floor,
        support_polygon=verts,
        gap_bound=gap,
    )
    summary = summary_of(
        cfg,
        floor_N=s.floor,
        angles=s.angles,
        gap_bound_N=gap,
        support_polygon_area_m2=float(
            0.5 * abs(np.sum(verts[:, 0] * np.roll(verts[:, 1], -1) - np.roll(verts[:, 0], -1) * verts[:, 1]))
        ),
        inclines=rows,
        flat_ground_law_holds=all(
            r["fraction_of_polygon_with_margin_ge_0"] == 1.0
            for r in rows
            if r["incline_deg"] == 0.0 and r["fraction_of_polygon_with_margin_ge_0"] is not None
        ),
    )
    write_dataset(
        cfg,
        dataset(
            dict(
                margin=(("incline_deg", "com_dx", "com_dy"), margin, "N"),
                foot_angles_deg=(("incline_deg", "foot"), data["foot_angles_deg"], "deg"),
            ),
            dict(incline_deg=data["incline_deg"], com_dx=dx, com_dy=dy),
            cfg,
            dict(floor=s.floor, gap_bound=gap, angles=s.angles),
        ),
    )
    for d in out_dirs:
        np.savez(os.path.join(d, f"{e.name}.npz"), **data)
        plotting.plot_support_region(
            data,
            os.path.join(d, f"{e.name}.png"),
            title=f"{e.name} ({cfg.robot.name}): COM positions with margin >= 0 and >= {s.floor:g} N",
        )
    return summary


def _passive_ankle(cfg: Config, out_dirs):
    import json

    from gecko_jax.workflows import ankles, plotting

    robot, adh = build(cfg)
    e = cfg.experiment
    pa = e.passive_ankle
    am = cfg.angle_map()
    j = am.names.index(e.rear_dof)
    feet = [i for i, dof in enumerate(am.dof_of_foot) if dof == j]
    inc = e.axis_arrays()["incline_deg"]
    aligned = am.angles({e.rear_dof: 0.0})[feet]
    reversed_ = am.angles({e.rear_dof: 180.0})[feet]
    rng = np.random.default_rng(cfg.seed)
    starts = np.concatenate([[aligned, reversed_], rng.uniform(-180, 180, (max(pa.starts - 2, 0), len(feet)))])[
        : pa.starts
    ]
    r = ankles.passive_fixed_point(
        robot,
        adh,
        inc,
        starts,
        feet=feet,
        angle_map=am,
        lateral_internal=e.lateral_internal,
        max_iter=pa.max_iter,
        tol_deg=pa.tol_deg,
        **solver_keywords(cfg),
    )
    search = np.arange(-180.0, 180.0, e.best_step_deg)
    opt = grid_of(cfg, {"incline_deg": inc, e.rear_dof: search}, progress=False)
    om = np.where(opt["converged"].values, opt["margin"].values, -np.inf)
    fixed_m = grid_of(cfg, {"incline_deg": inc}, progress=False)["margin"].values
    rows, csv_cols = [], {k: [] for k in PASSIVE_COLUMNS}
    for i, th in enumerate(inc):
        pts = []  # distinct fixed points of this incline
        for sidx in range(len(starts)):
            if not r.fixed_point[i, sidx]:
                continue
            a = r.angles_deg[i, sidx]
            if not any(np.max(np.abs(ankles.wrap_deg(a - p["angles_deg"]))) < 1e-2 for p in pts):
                pts.append(
                    dict(
                        angles_deg=a,
                        margin_N=float(r.margin[i, sidx]),
                        stable=bool(r.stable[i, sidx]),
                        spectral_radius=float(r.spectral_radius[i, sidx]),
                    )
                )
        stable = [p for p in pts if p["stable"]]
        best_any = max((p["margin_N"] for p in pts), default=np.nan)
        best_stable = max((p["margin_N"] for p in stable), default=np.nan)
        k = int(np.argmax(om[i]))
        vals = dict(
            incline_deg=th,
            fixed=fixed_m[i],
            optimal=om[i, k],
            optimal_rear_deg=search[k],
            passive_stable_best=best_stable,
            passive_any_best=best_any,
            fixed_points=len(pts),
            stable_fixed_points=len(stable),
            starts_converged=int(r.fixed_point[i].sum()),
        )
        for c in PASSIVE_COLUMNS:
            csv_cols[c].append(vals[c])
        rows.append(
            dict(
                vals,
                optimal_rear_deg=float(search[k]),
                fixed=float(fixed_m[i]),
                optimal=float(om[i, k]),
                incline_deg=float(th),
                unique=len(pts) == 1,
                points=[dict(p, angles_deg=[float(x) for x in p["angles_deg"]]) for p in pts],
            )
        )
    csv_cols = {k: np.asarray(v, float) for k, v in csv_cols.items()}
    summary = summary_of(
        cfg,
        ankle_feet=feet,
        starts=len(starts),
        tol_deg=pa.tol_deg,
        exists_at_every_incline=all(rw["fixed_points"] > 0 for rw in rows),
        unique_at_every_incline=all(rw["fixed_points"] == 1 for rw in rows),
        stable_exists_at_inclines_deg=[rw["incline_deg"] for rw in rows if rw["stable_fixed_points"] > 0],
        inclines=rows,
        gap_bound_N=opt.attrs["gap_bound"],
    )
    write_dataset(
        cfg,
        dataset(
            dict(
                ankle_angles_deg=(("incline_deg", "start", "ankle"), r.angles_deg, "deg"),
                margin=(("incline_deg", "start"), r.margin, "N"),
                fixed_point=(("incline_deg", "start"), r.fixed_point, ""),
                stable=(("incline_deg", "start"), r.stable, ""),
                residual_deg=(("incline_deg", "start"), r.residual_deg, "deg"),
                start_angles_deg=(("start", "ankle"), starts, "deg"),
                **{
                    c: (("incline_deg",), csv_cols[c], "N" if c in ("fixed", "optimal") else "")
                    for c in PASSIVE_COLUMNS[1:]
                },
            ),
            dict(incline_deg=inc, ankle=np.asarray(feet)),
            cfg,
            dict(tol_deg=pa.tol_deg, gap_bound=opt.attrs["gap_bound"]),
        ),
    )
    for d in out_dirs:
        write_csv(os.path.join(d, f"{e.name}.csv"), PASSIVE_COLUMNS, csv_cols)
        with open(os.path.join(d, f"{e.name}.json"), "w") as fh:
            json.dump(
                dict(
                    summary,
                    angles_deg=r.angles_deg.tolist(),
                    margin=np.nan_to_num(r.margin, nan=-1e9).tolist(),
                    fixed_point=r.fixed_point.tolist(),
                    stable=r.stable.tolist(),
                    starts_deg=starts.tolist(),
                    incline_deg=inc.tolist(),
                ),
                fh,
                indent=1,
            )
        plotting.plot_passive_ankle(
            csv_cols,
            rows,
            os.path.join(d, f"{e.name}.png"),
            title=f"{e.name} ({cfg.robot.name}): caster rear feet vs fixed and optimal",
        )
    return summary


PASSIVE_COLUMNS = [
    "incline_deg",
    "fixed",
    "optimal",
    "optimal_rear_deg",
    "passive_stable_best",
    "passive_any_best",
    "fixed_points",
    "stable_fixed_points",
    "starts_converged",
]


def dataset(variables, coords, cfg: Config, attrs):
    """An ``xarray.Dataset`` of an experiment's result, with units and the robot, surface and solver as attributes."""
    import json

    import xarray as xr

    from gecko_jax.workflows import sweeps

    data = {k: (dims, np.asarray(v), dict(units=u)) for k, (dims, v, u) in variables.items()}
    co = {
        k: (k, np.asarray(v), dict(units=sweeps.AXIS_UNITS.get(k, "m" if k.startswith("com") else "")))
        for k, v in coords.items()
    }
    robot = dict(
        name=cfg.robot.name,
        foot_positions=cfg.robot.foot_positions,
        mass=cfg.robot.mass,
        tail_position=cfg.robot.tail_position,
    )
    surface = dict(mu=cfg.adhesion.mu, alpha_deg=cfg.adhesion.alpha_deg, f_max=cfg.adhesion.f_max)
    settings = cfg.solver.settings()
    solver = dict(dtype=cfg.solver.dtype, t_final=settings.t_final, max_iter=settings.max_iter)
    from gecko_jax.workflows.store import version

    return xr.Dataset(
        data,
        coords=co,
        attrs=dict(
            attrs,
            experiment=cfg.experiment.name,
            robot=json.dumps(robot),
            contact_surface=json.dumps(surface),
            solver_settings=json.dumps(solver),
            package_version=version(),
            lateral_internal=int(cfg.experiment.lateral_internal),
        ),
    )


EXPERIMENTS = (
    Experiment("active_tail", _active_tail, grid=True, turns_rear=True, check=incline_axis),
    Experiment("head_down", _head_down, grid=True, turns_rear=True, check=incline_axis),
    Experiment("support_region", _support_region, grid=True, sections=("support_region",)),
    Experiment("passive_ankle", _passive_ankle, grid=True, turns_rear=True, sections=("passive_ankle",)),
)
