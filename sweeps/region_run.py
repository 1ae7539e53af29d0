"""Experiment kinds 'region', 'capacity' and 'design_region' (gecko_jax.analyses.regions).

'region' writes ``region.json`` (every case's scene, plane, box, floor, inner and outer polygons),
``region.png`` (the polygons over today's grid-based support region, which they are checked against);
'capacity' writes ``capacity.json`` and ``capacity.png``; 'design_region' writes
``design_region.json`` and ``design_region.png``.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np

from gecko_jax.workflows.sweeps import grid_axis, n_flagged

from .common import default_dofs, grid_of, summary_of, to_numpy
from .registry import Experiment
from .schema import Config, shipped_robot

# A grid point counts as inside a polygon within this distance (m): HiGHS and the exact solve hold
# rows to ~1e-9, so a point on the boundary may land either side by that much.
_EDGE_TOL = 1e-9


def _best_angles(cfg: Config, incline: float, step: float):
    from .studies_run import best_dofs

    return best_dofs(cfg, incline, step)[0]


def _inside(poly, pts, tol):
    """``pts (n, 2)`` inside the ccw convex polygon ``poly`` (within ``tol`` m)."""
    a, b = poly, np.roll(poly, -1, 0)
    e = b - a
    n = np.stack([e[:, 1], -e[:, 0]], 1) / np.linalg.norm(e, axis=1)[:, None]
    return np.all(pts @ n.T - np.sum(n * a, axis=1) <= tol, axis=1)


def _grid_check(cfg: Config, R, incline, am, floor):
    """Today's grid-based support region at the same angles, and the agreement the issue asks for.

    Every converged cell with smoothed margin >= floor must lie inside the outer polygon (smoothed <=
    d*, so d* >= floor there); every cell inside the inner polygon must hold smoothed >= floor - gap
    (d* >= floor there, and smoothed >= d* - gap, the barrier's bound) less the exact solve's 1e-7 N.
    """
    step = cfg.experiment.region.grid_step_m
    # Cells on a lattice through the nominal COM, inside the box (the polygons are the region within it).
    dx = np.arange(np.ceil(R.box[0] / step - 1e-9) * step, R.box[1] + 1e-12, step)
    dy = np.arange(np.ceil(R.box[2] / step - 1e-9) * step, R.box[3] + 1e-12, step)
    res = grid_of(cfg, {"com_dx": dx, "com_dy": dy}, incline_deg=incline, angle_map=am, progress=False)
    X, Y = np.meshgrid(dx, dy, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel()], 1)
    m = np.asarray(res["margin"].values).ravel()
    ok = np.isfinite(m)
    held = ok & (m >= floor)
    if len(R.outer) >= 3:
        outside_outer = held & ~_inside(R.outer, pts, _EDGE_TOL)
    else:
        outside_outer = held
    in_inner = _inside(R.inner, pts, -_EDGE_TOL) if len(R.inner) >= 3 else np.zeros(len(pts), bool)
    short = in_inner & ok & (m < floor - res.attrs["gap_bound"] - 1e-7)
    return (
        dict(dx=dx, dy=dy, margin=np.asarray(res["margin"].values), gap=float(res.attrs["gap_bound"])),
        dict(
            grid_cells=int(len(pts)),
            grid_cells_ge_floor=int(held.sum()),
            grid_cells_ge_floor_outside_outer=int(outside_outer.sum()),
            grid_cells_inside_inner=int(in_inner.sum()),
            grid_cells_inside_inner_below_floor=int(short.sum()),
            grid_area_ge_floor_m2=float(held.sum() * step * step),
            grid_flagged=int(n_flagged(res)),
            grid_agrees=bool(outside_outer.sum() == 0 and short.sum() == 0),
        ),
    )


def _highs_check(scene, R, n):
    """Max distance (m) by which the polygons miss HiGHS' support function in ``n`` directions."""
    from gecko_jax.solve import reference

    worst = 0.0
    if n == 0 or len(R.inner) < 3:
        return worst, 0
    a = 2 * np.pi * (np.arange(n) + 0.37) / n
    for u in np.stack([np.cos(a), np.sin(a)], 1):
        h = reference.lp_support(scene, u, R.plane, R.box, R.floor).value
        worst = max(worst, float(np.max(R.inner @ u)) - h, h - float(np.max(R.outer @ u)))
    return worst, n


def _write(out_dirs, name, doc, plotted, plot, title):
    """Into each output folder: ``<name>.json``, the file ``doc``, and ``<name>.png``, drawn by
    ``plot(plotted, path, title=title)``."""
    for d in out_dirs:
        with open(os.path.join(d, f"{name}.json"), "w") as fh:
            json.dump(doc, fh, indent=1)
        plot(plotted, os.path.join(d, f"{name}.png"), title=title)


def _case(name, scene, R, **extra):
    from gecko_jax.model import scene as sc

    return dict(
        name=name,
        scene=sc.scene_to_dict(scene),
        plane=np.asarray(R.plane).tolist(),
        box=np.asarray(R.box).tolist(),
        floor=R.floor,
        inner=np.asarray(R.inner).tolist(),
        outer=np.asarray(R.outer).tolist(),
        area_inner=R.area_inner,
        area_outer=R.area_outer,
        clipped_by_box=R.any_clipped,
        status=R.status,
        directions_solved=int(len(R.directions)),
        flagged_directions=int(np.sum(~R.converged)),
        **extra,
    )


def run_region(cfg: Config, out_dirs):
    from gecko_jax.analyses import regions
    from gecko_jax.model import scene as sc
    from gecko_jax.model import terrain
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    r = e.region
    cases, panels, rows = [], [], []

    def add(scene, name, title, grid_of_region=None, **fields):
        """Solve one case's region, check it (HiGHS; the grid where there is one) and record it."""
        box = regions.default_box(scene, margin_m=r.margin_m)
        R = regions.region(scene, box=box, floor=r.floor, tol=r.tol)
        grid, agree = grid_of_region(R) if grid_of_region is not None else (None, {})
        worst, n = _highs_check(scene, R, r.highs_directions)
        cases.append(_case(name, scene, R, **fields))
        panels.append(dict(name=title, R=R, grid=grid, scene=scene, floor=r.floor))
        rows.append(
            dict(
                name=name,
                **fields,
                area_inner_m2=R.area_inner,
                area_outer_m2=R.area_outer,
                clipped_by_box=R.any_clipped,
                status=R.status,
                max_highs_miss_m=worst,
                highs_directions=n,
                **agree,
            )
        )

    def robot_case(c: Config, label: str, incline: float):
        am0 = c.angle_map()
        if r.angles == "best":
            vals = _best_angles(c, incline, r.best_step_deg)
        else:
            vals = default_dofs(am0)
        am = dataclasses.replace(am0, defaults_deg=tuple(vals[k] for k in am0.names))
        robot, adh = c.robot.robot(), c.adhesion.limit()
        scene = to_numpy(sc.from_robot(robot, adh, incline, am.angles(), lateral_internal=e.lateral_internal))
        add(
            scene,
            f"{label}_{incline:g}",
            f"{label}, {incline:g} deg",
            lambda R: _grid_check(c, R, incline, am, r.floor),
            incline_deg=incline,
            angles_deg=vals,
        )

    for inc in r.inclines_deg:
        robot_case(cfg, cfg.robot.name, float(inc))
    for name in r.other_robots:
        robot_case(
            dataclasses.replace(cfg, robot=shipped_robot(name, key="experiment.region.other_robots")),
            name,
            float(r.other_incline_deg),
        )
    if r.corner_deg is not None:
        # A non-coplanar scene: the feet on the two walls of a vertical inside corner.
        am = cfg.angle_map()
        robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
        scene = to_numpy(terrain.corner_scene(robot, adh, float(r.corner_deg), foot_angles_deg=am.angles()))
        add(
            scene,
            f"corner_{r.corner_deg:g}",
            f"{cfg.robot.name}, corner {r.corner_deg:g} deg",
            corner_deg=float(r.corner_deg),
            angles_deg=default_dofs(am),
        )
    summary = summary_of(
        cfg,
        floor_N=r.floor,
        tol=r.tol,
        cases=rows,
        all_ok=all(row["status"] == "ok" for row in rows),
        grid_agrees=all(row.get("grid_agrees", True) for row in rows),
        max_highs_miss_m=max(row["max_highs_miss_m"] for row in rows),
    )
    title = f"Robust support regions (margin >= {r.floor:g} N): exact polygons over the grid"
    _write(out_dirs, "region", {"cases": cases}, panels, plotting.plot_regions, title)
    return summary


def run_capacity(cfg: Config, out_dirs):
    from gecko_jax.analyses import capacity
    from gecko_jax.model import robot as rb
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    k = e.capacity
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    am = cfg.angle_map()
    curves, cases, worst, checked, flagged = {}, [], 0.0, 0, 0

    def solve(label, scene, kind, x, x_name, **kw):
        nonlocal worst, checked, flagged
        c = to_numpy(capacity.capacity(scene, kind, floor=k.floor, **kw))
        flat = to_numpy(sc.broadcast_flat(scene, (len(x),)))
        vals = [None if not c.converged[i] else (None if c.unbounded[i] else float(c.value[i])) for i in range(len(x))]
        curves[label] = dict(x_name=x_name, x=[float(v) for v in x], value=vals, unit=capacity.CAPACITY_KINDS[kind])
        flagged += int(np.sum(~c.converged))
        idx = np.unique(np.linspace(0, len(x) - 1, min(k.highs_checks, len(x))).astype(int)) if k.highs_checks else []
        for i in idx:
            one = to_numpy(sc.take(flat, int(i)))
            ref = reference.lp_capacity(one, kind, floor=k.floor, cap=capacity.default_cap(one, kind), **kw)
            if c.converged[i] and not c.unbounded[i] and np.isfinite(ref.value):
                worst = max(worst, abs(float(c.value[i]) - ref.value))
                checked += 1
        for i in range(len(x)):
            one = to_numpy(sc.take(flat, i))
            ci = int(c.limiting_contact[i])
            cases.append(
                dict(
                    name=f"{label}_{x[i]:g}",
                    scene=sc.scene_to_dict(one, forces=c.forces[i]),
                    kind=kind,
                    direction=(
                        np.asarray(one.gravity).tolist() if kind == "payload" else np.asarray(kw["direction"]).tolist()
                    ),
                    point=None if kind == "acceleration" else np.asarray(kw["point"]).tolist(),
                    floor=k.floor,
                    value=vals[i],
                    converged=bool(c.converged[i]),
                    limiting=None
                    if ci < 0
                    else dict(contact=ci, contact_name=one.contacts[ci].name, row=int(c.limiting_row[i])),
                )
            )
        return vals

    # Tool force into a vertical wall, 10 cm ahead of the COM, against the tool DOF; with and without the tail.
    angles = grid_axis(*k.tool_angles.astuple())
    phis = am.angles({k.tool_dof: angles})
    tool = dict(direction=np.array([0.0, 0.0, -1.0]), point=np.asarray(k.tool_point, float))
    robots = [("tool_force_tail", robot)] if robot.tail_position is not None else []
    robots.append(("tool_force_no_tail", rb.Robot(robot.foot_positions, robot.mass, None)))
    for label, rob in robots:
        s = to_numpy(sc.from_robot(rob, adh, k.tool_incline_deg, phis, lateral_internal=e.lateral_internal))
        solve(label, s, "force", angles, f"{k.tool_dof} angle (deg)", **tool)
    # Payload at a point, and the largest up-slope acceleration, against the incline (the DOF defaults).
    inc = grid_axis(*k.inclines.astuple())
    s = to_numpy(sc.from_robot(robot, adh, inc, am.angles(), lateral_internal=e.lateral_internal))
    solve("payload", s, "payload", inc, "incline (deg)", point=np.asarray(k.payload_point, float))
    solve("acceleration_upslope", s, "acceleration", inc, "incline (deg)", direction=np.array([0.0, 1.0, 0.0]))

    def at(label, x):
        c = curves[label]
        i = int(np.argmin(np.abs(np.asarray(c["x"]) - x)))
        return c["value"][i]

    tool_curves = {kk: v for kk, v in curves.items() if kk.startswith("tool_force")}
    best_tool = {
        kk: (
            None
            if all(x is None for x in v["value"])
            else max((x, a) for x, a in zip(v["value"], v["x"], strict=True) if x is not None)
        )
        for kk, v in tool_curves.items()
    }
    summary = summary_of(
        cfg,
        floor_N=k.floor,
        tool_point_m=list(k.tool_point),
        best_tool_force_N={kk: None if v is None else dict(value=v[0], angle_deg=v[1]) for kk, v in best_tool.items()},
        payload_kg_at={
            f"{x:g}": at("payload", x) for x in (0.0, 90.0, 135.0, 180.0) if k.inclines.start <= x <= k.inclines.stop
        },
        upslope_acceleration_m_s2_at={
            f"{x:g}": at("acceleration_upslope", x)
            for x in (0.0, 90.0, 135.0, 180.0)
            if k.inclines.start <= x <= k.inclines.stop
        },
        highs_checked=checked,
        max_highs_difference=worst,
        flagged_points=flagged,
    )
    title = f"Load capacities at margin >= {k.floor:g} N ({cfg.robot.name})"
    _write(out_dirs, "capacity", {"cases": cases, "curves": curves}, curves, plotting.plot_capacity, title)
    return summary


def _layout(scene, feet, R, **extra):
    """One foot layout in ``design_region.json``: its scene, its feet and its region's polygons."""
    from gecko_jax.model import scene as sc

    return dict(
        scene=sc.scene_to_dict(scene),
        feet=feet.tolist(),
        area_inner=R.area_inner,
        area_outer=R.area_outer,
        inner=R.inner.tolist(),
        outer=R.outer.tolist(),
        **extra,
    )


def run_design_region(cfg: Config, out_dirs):
    import jax.numpy as jnp

    from gecko_jax.analyses import design as D
    from gecko_jax.analyses import design_region as DR
    from gecko_jax.analyses import regions
    from gecko_jax.workflows import plotting

    from .design_run import baseline
    from .schema import design_space

    e = cfg.experiment
    dr = e.design_region
    space = dataclasses.replace(
        design_space(cfg),
        inclines_deg=(float(dr.incline_deg),),
        tail_range=None,
        alpha_range=(cfg.adhesion.alpha_deg,) * 2,
    )
    vals = _best_angles(cfg, float(dr.incline_deg), dr.best_step_deg)
    am = cfg.angle_map()
    phi = np.asarray(am.angles(vals), float)
    sb_space, sb = baseline(cfg, space)
    if sb_space.mirror != space.mirror:
        space = dataclasses.replace(space, mirror=sb_space.mirror, n_feet=sb_space.n_feet)
    free = (
        np.arange(space.n_feet)
        if not space.mirror
        else np.array([2 * i if i % 2 == 0 else 2 * i + 1 for i in range(space.n_free)])
    )
    start = dataclasses.replace(sb, angles=jnp.asarray(phi[free][None, :]))
    s0 = to_numpy(DR.region_scene(space, start))
    box = regions.default_box(s0, margin_m=0.15)
    best, log = DR.optimize_region(
        space,
        start,
        floor=dr.floor,
        box=box,
        directions=dr.directions,
        steps=dr.steps,
        learning_rate=dr.learning_rate,
        progress=cfg.solver.progress,
    )
    R0 = regions.region(s0, box=box, floor=dr.floor)
    s1 = to_numpy(DR.region_scene(space, best))
    R1 = regions.region(s1, box=box, floor=dr.floor)
    worst0, n0 = _highs_check(s0, R0, 24)
    worst1, n1 = _highs_check(s1, R1, 24)
    feet0 = np.asarray(D.full_feet(space, start.xy))
    feet1 = np.asarray(D.full_feet(space, best.xy))
    out = dict(
        incline_deg=dr.incline_deg,
        floor=dr.floor,
        angles_deg=vals,
        # Each layout's scene, plane and box: enough to re-solve both regions from this file alone.
        plane=np.asarray(R0.plane).tolist(),
        box=np.asarray(box).tolist(),
        stickybot=_layout(s0, feet0, R0),
        optimized=_layout(s1, feet1, R1, constraint_violation_m=D.constraint_violation(space, best)),
        log=[dict(step=k, area_m2=a) for k, a in log],
        directions=dr.directions,
    )
    summary = summary_of(
        cfg,
        incline_deg=dr.incline_deg,
        floor_N=dr.floor,
        stickybot_area_m2=[R0.area_inner, R0.area_outer],
        optimized_area_m2=[R1.area_inner, R1.area_outer],
        gain=R1.area_inner / R0.area_inner if R0.area_inner > 0 else None,
        steps_logged=len(log),
        max_highs_miss_m=max(worst0, worst1),
        highs_directions=n0 + n1,
        feasible=D.constraint_violation(space, best) <= 0,
    )
    title = f"Foot layout for the largest robust region at {dr.incline_deg:g} deg"
    _write(out_dirs, "design_region", out, out, plotting.plot_design_region, title)
    return summary


EXPERIMENTS = (
    Experiment("region", run_region, sections=("region",)),
    Experiment("capacity", run_capacity, sections=("capacity",)),
    Experiment("design_region", run_design_region, sections=("design_region", "design")),
)
