"""Experiment kinds 'accel', 'transition' and 'yaw_turn' (gecko_jax.analyses.motion): a moving StickyBot.

Each merges its cases (named by the experiment), curves and statement into ``motion.json``
(``{"cases", "curves", "summaries"}``, the format of docs/motion.md), draws ``<name>.png``, and
redraws ``motion.png`` from the merged file, in every output folder.

* 'accel': the largest up-slope, lateral and yaw acceleration against incline, a 2-D slice
  (up-slope with yaw) and the largest ball of linear accelerations at the slice inclines.
* 'transition': the floor-to-wall and the wall-to-ceiling transitions: the body pitches 90 deg
  about the edge while its COM moves on an arc of ``radius`` about it (stated below), on three
  stances; the fastest safe traversal (TOPP-RA) at the floor, against the quasi-static margins
  along the path and against crossing at the climbing step's 6 cm/s.
* 'yaw_turn': a turn in place on the wall, the stance fixed: the fastest yaw-rate profile.
"""

from __future__ import annotations

import os

import numpy as np

from .common import grid_points, json_number, merge_into_json, summary_of, to_numpy
from .registry import Experiment
from .schema import Config

MOTION_FILE = "motion.json"


def _exact():
    import gecko_jax as gj

    return gj.BarrierSettings.exact()


def _inertia(cfg: Config):
    """The body's inertia about its COM: the URDF's links (at the zero posture) where the robot has a
    URDF, else the assumed box ``experiment.motion.inertia_box`` of the robot's mass."""
    from gecko_jax.analyses import motion
    from gecko_jax.model.urdf import urdf_inertia

    if cfg.robot.urdf is not None:
        return urdf_inertia(cfg.robot.urdf_path())[2]
    return motion.box_inertia(float(cfg.robot.mass), cfg.experiment.motion.inertia_box)


def _write(cfg: Config, out_dirs, cases, curves, statement, plot_one):
    from gecko_jax.workflows import plotting

    name = cfg.experiment.name
    for d in out_dirs:
        data = merge_into_json(
            os.path.join(d, MOTION_FILE), name, cases, curves, statement, lambda c: c["name"].startswith(name + "_")
        )
        plot_one(curves, os.path.join(d, f"{name}.png"), title=f"{name} ({cfg.robot.name})")
        plotting.plot_motion_overview(data["curves"], os.path.join(d, "motion.png"))


# ----------------------------------------------------------------------------
# 'accel'.

_AXES = {"up_slope": (0.0, 1.0, 0.0, 0.0, 0.0, 0.0), "lateral": (1.0, 0.0, 0.0, 0.0, 0.0, 0.0)}
_YAW = (0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def run_accel(cfg: Config, out_dirs):
    from gecko_jax.analyses import motion
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference

    m = cfg.experiment.motion
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    J = _inertia(cfg)
    inclines = grid_points(m.inclines)
    angles = cfg.angle_map().angles()
    scenes = to_numpy(sc.from_robot(robot, adh, inclines, angles, lateral_internal=True))
    dirs = {**_AXES, "yaw": _YAW}
    values = {}
    for key, d in dirs.items():
        sol = to_numpy(motion.accel_capacity(scenes, J, np.broadcast_to(d, (len(inclines), 6)), floor=m.floor))
        values[key] = np.where(sol.unbounded, np.inf, sol.value)
    flat = sc.broadcast_flat(scenes, (len(inclines),))
    cases, checked, worst = [], 0, 0.0
    for i, inc in enumerate(inclines):
        one = to_numpy(sc.take(flat, i))
        for key, d in dirs.items():
            case = dict(
                name=f"{cfg.experiment.name}_{key}_{inc:g}",
                scene=sc.scene_to_dict(one),
                floor=m.floor,
                value=json_number(values[key][i]),
                inertia=J.tolist(),
            )
            case["angular_direction" if key == "yaw" else "direction"] = list(d[3:] if key == "yaw" else d[:3])
            cases.append(case)
    # HiGHS on the load LP with the wrench (m d_a, I d_alpha) written here.
    for i in np.linspace(0, len(inclines) - 1, min(m.highs_checks, len(inclines))).astype(int):
        one = to_numpy(sc.take(flat, int(i)))
        for key, d in dirs.items():
            w = np.concatenate([float(robot.mass) * np.asarray(d[:3]), J @ np.asarray(d[3:])])
            ref = reference.lp_load(one, [w], [1.0], [(None, 1e3 * sc.GRAVITY)], m.floor).value
            v = values[key][i]
            if np.isfinite(v) and np.isfinite(ref):
                worst = max(worst, abs(v - ref))
                checked += 1
    slices, balls = [], []
    axes = np.array([_AXES["up_slope"], _YAW])
    box = [-60.0, 60.0, -400.0, 400.0]
    for inc in m.slice_inclines_deg:
        one = to_numpy(sc.from_robot(robot, adh, float(inc), angles, lateral_internal=True))
        sl = motion.accel_slice(one, J, axes, box, floor=m.floor)
        ball = motion.accel_ball(one, J, floor=m.floor)
        slices.append(
            dict(
                incline_deg=float(inc),
                axes=axes.tolist(),
                units=["m/s^2", "rad/s^2"],
                box=box,
                inner=sl.inner.tolist(),
                outer=sl.outer.tolist(),
                status=sl.status,
            )
        )
        balls.append(
            dict(
                incline_deg=float(inc),
                lower=ball.lower,
                upper=ball.upper,
                direction=ball.direction.tolist(),
                status=ball.status,
            )
        )
    curves = dict(
        incline_deg=inclines.tolist(),
        **{k: [json_number(x) for x in v] for k, v in values.items()},
        slices=slices,
        balls=balls,
        units=dict(up_slope="m/s^2", lateral="m/s^2", yaw="rad/s^2"),
    )
    at = {float(x): i for i, x in enumerate(inclines)}
    parts = []
    for inc in m.slice_inclines_deg:
        i = at.get(float(inc))
        if i is not None:
            v = {k: "none holds" if not np.isfinite(values[k][i]) else f"{values[k][i]:.2f}" for k in values}
            parts.append(
                f"at {inc:g} deg up-slope {v['up_slope']} m/s^2, lateral {v['lateral']} m/s^2, yaw {v['yaw']} rad/s^2"
            )
    b = balls[0]
    statement = (
        f"StickyBot (inertia assumed: a {m.inertia_box} m box) keeps {m.floor} N with "
        + "; ".join(parts)
        + f"; any linear acceleration up to {b['lower']:.3f}-{b['upper']:.3f} m/s^2 at {b['incline_deg']:g} deg."
    )
    from gecko_jax.workflows import plotting

    _write(cfg, out_dirs, cases, curves, statement, plotting.plot_accel)
    return summary_of(cfg, statement=statement, highs_checked=checked, max_abs_minus_highs=worst, cases=len(cases))


# ----------------------------------------------------------------------------
# Paths: the transitions and the turn.


def _rx(t):
    import jax.numpy as jnp

    c, s = jnp.cos(t), jnp.sin(t)
    return jnp.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _edge_stances(cfg: Config, gravity, pose):
    """The transition's three stances in the corner frame (floor z = 0 facing +z, wall y = 0 facing -y):
    every foot on the floor; the front feet on the wall and the rear on the floor; every foot on the
    wall. Each foot stands where it is at the stance's middle pitch, projected onto its surface;
    the tail stays on the floor (with the COM ``radius`` from the edge it cannot reach the wall)."""
    from gecko_jax.model import scene as sc
    from gecko_jax.model import terrain
    from gecko_jax.model.contact import Unilateral
    from gecko_jax.model.scene import Scene

    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    fp = np.asarray(robot.foot_positions, float)
    phi = np.asarray(cfg.angle_map().angles(), float)
    floor_n, floor_up = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    wall_n, wall_up = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    out = []
    for end, mid, front_on_wall, rear_on_wall in (
        (1 / 3, 1 / 6, False, False),
        (2 / 3, 0.5, True, False),
        (1.0, 5 / 6, True, True),
    ):
        p, R = (np.asarray(x) for x in pose(mid))
        contacts = []
        for i, b in enumerate(fp):
            on_wall = front_on_wall if b[1] > 0 else rear_on_wall
            x = p + R @ b
            x[1 if on_wall else 2] = 0.0
            n, up = (wall_n, wall_up) if on_wall else (floor_n, floor_up)
            contacts.append(sc.contact(adh, x, terrain.foot_frame(n, up, phi[i]), name=f"foot{i + 1}"))
        if robot.tail_position is not None:
            x = p + R @ np.asarray(robot.tail_position, float)
            x[2] = 0.0
            u = Unilateral()
            contacts.append(
                sc.contact(
                    u,
                    x,
                    terrain.foot_frame(floor_n, floor_up),
                    margin_rows=robot.tail_formulation == "row",
                    name="tail",
                )
            )
        out.append((end, Scene(tuple(contacts), np.asarray(gravity, float), float(robot.mass))))
    return out


def _solve_path(cfg: Config, name, pose, stances, length_m):
    """The path's polygons, TOPP-RA on them, the re-solved points and the comparisons (one case)."""
    import gecko_jax as gj
    from gecko_jax.analyses import motion
    from gecko_jax.model import scene as sc
    from gecko_jax.workflows.view import binding_row

    m = cfg.experiment.motion
    J = _inertia(cfg)
    mass = float(cfg.robot.mass)
    s = np.linspace(0.0, 1.0, m.grid_points)
    path = motion.body_path(pose, stances, s, mass, J)
    polys = motion.path_polygons(path, floor=m.floor, u_max=m.u_max, x_max=m.x_max)
    prof = to_numpy(motion.topp([p.inner for p in polys], s))
    outer = to_numpy(motion.topp([p.outer for p in polys], s))
    wu, wx = np.asarray(path.w_u), np.asarray(path.w_x)
    u = np.concatenate([prof.u, [0.0]]) if bool(prof.feasible) else np.full(len(s), np.nan)
    x = prof.x if bool(prof.feasible) else np.full(len(s), np.nan)

    groups: dict = {}
    for i, one in enumerate(path.scenes):
        groups.setdefault(one.structure(), []).append(i)

    def margins(uu, xx):
        """The exact margin (certified lower end) and binding row at every grid point with the wrench of
        ``(sddot, sdot^2) = (uu, xx)``: one batched solve per stance structure."""
        out, bind = np.full(len(s), np.nan), [None] * len(s)
        for idx in groups.values():
            batch = sc.stack_scenes([path.scenes[i] for i in idx])
            w = uu[idx, None] * wu[idx] + xx[idx, None] * wx[idx]
            sol = to_numpy(gj.solve_scene(batch.replace(inertial=w), settings=_exact()))
            for k, i in enumerate(idx):
                out[i] = float(sol.lower[k])
                if np.all(np.isfinite(sol.forces[k])):
                    bind[i] = binding_row(path.scenes[i], sol.forces[k])
        return out, bind

    held, bind = margins(np.nan_to_num(u), np.nan_to_num(x))
    quasi, _ = margins(np.zeros(len(s)), np.zeros(len(s)))
    # Crossing at the climbing step's speed: sdot = v / |p'| (|p'| is constant on an arc), sddot = 0.
    speed = np.linalg.norm(wu[:, :3], axis=1) / mass  # |p'|, m per unit s
    sd_step = np.where(speed > 1e-12, m.step_speed / np.maximum(speed, 1e-12), 0.0)
    step_m, _ = margins(np.zeros(len(s)), sd_step**2)
    points = []
    for i, one in enumerate(path.scenes):
        a = (u[i] * wu[i, :3] + x[i] * wx[i, :3]) / mass
        omega = np.linalg.solve(J, wu[i, 3:]) * np.sqrt(max(x[i], 0.0))
        alpha = np.linalg.solve(J, u[i] * wu[i, 3:] + x[i] * wx[i, 3:] - np.cross(omega, J @ omega))
        points.append(
            dict(
                scene=sc.scene_to_dict(one),
                a=a.tolist(),
                omega=omega.tolist(),
                alpha=alpha.tolist(),
                margin=json_number(held[i]),
                binding=None if bind[i] is None else dict(contact=bind[i].name, row=bind[i].row),
            )
        )
    where = int(np.nanargmin(held)) if np.any(np.isfinite(held)) else 0
    case = dict(
        name=name,
        s=s.tolist(),
        sdot=[json_number(v) for v in (prof.sdot if bool(prof.feasible) else np.full(len(s), np.nan))],
        sddot=[json_number(v) for v in u],
        duration=json_number(prof.duration),
        duration_lower=json_number(outer.duration),
        floor=m.floor,
        inertia=J.tolist(),
        mass=mass,
        points=points,
    )
    ok = bool(prof.feasible)
    sdot = prof.sdot if ok else np.full(len(s), np.nan)
    curve = dict(
        s=s.tolist(),
        feasible=ok,
        sdot=[json_number(v) for v in sdot],
        com_speed=[json_number(v) for v in sdot * speed],
        margin=[json_number(v) for v in held],
        quasi_static_margin=[json_number(v) for v in quasi],
        step_speed_margin=[json_number(v) for v in step_m],
        duration=json_number(prof.duration),
        duration_lower=json_number(outer.duration),
        step_speed_duration=json_number(length_m / m.step_speed) if length_m > 0 else None,
        binds_at_s=float(s[where]),
        binds=points[where]["binding"],
    )
    return case, curve, polys


def run_transition(cfg: Config, out_dirs):
    import jax.numpy as jnp

    m = cfg.experiment.motion
    robot = cfg.robot.robot()
    h = float(-np.min(np.asarray(robot.foot_positions, float)[:, 2]))  # the COM's height over its plane
    rho = m.radius

    def pose(s):
        t = jnp.pi / 2 * s
        p = jnp.stack([0.0 * t, -(rho * jnp.cos(t) + h * jnp.sin(t)), rho * jnp.sin(t) + h * jnp.cos(t)])
        return p, _rx(t)

    length = np.pi / 2 * np.hypot(rho, h)
    cases, curves = [], {}
    # Floor to wall: gravity -z in the corner frame. Wall to ceiling: the corner frame turned 90 deg
    # about X (its floor a wall, its wall a ceiling): gravity -y there.
    for label, g in (("floor_to_wall", (0.0, 0.0, -1.0)), ("wall_to_ceiling", (0.0, -1.0, 0.0))):
        stances = _edge_stances(cfg, g, lambda s: tuple(np.asarray(x) for x in pose(s)))
        case, curve, _ = _solve_path(cfg, f"{cfg.experiment.name}_{label}", pose, stances, length)
        cases.append(case)
        curves[label] = curve
    curves["path"] = dict(
        radius_m=rho, com_height_m=h, length_m=length, stances=["floor", "front wall, rear floor", "wall"]
    )
    parts = []
    for label in ("floor_to_wall", "wall_to_ceiling"):
        c = curves[label]
        q = np.array([np.nan if v is None else v for v in c["quasi_static_margin"]], float)
        if c["duration"] is None:
            below = np.flatnonzero(~(q >= m.floor))
            parts.append(
                f"{label}: no speed holds {m.floor} N: even at rest the margin falls to {np.nanmin(q):.3f} N "
                f"from s = {c['s'][below[0]]:.2f} on"
            )
            continue
        st = np.array([np.nan if v is None else v for v in c["step_speed_margin"]], float)
        where = f"s = {c['binds_at_s']:.2f}, {c['binds']['contact'] if c['binds'] else '?'}"
        parts.append(
            f"{label}: {c['duration_lower']:.3f}-{c['duration']:.3f} s at {m.floor} N (least margin at {where}), "
            f"quasi-static min margin {np.nanmin(q):.3f} N; at 6 cm/s {c['step_speed_duration']:.2f} s, "
            f"min margin {np.nanmin(st):.3f} N"
        )
    statement = "; ".join(parts) + "."
    from gecko_jax.workflows import plotting

    _write(cfg, out_dirs, cases, curves, statement, plotting.plot_transition)
    return summary_of(
        cfg, statement=statement, durations={k: curves[k]["duration"] for k in ("floor_to_wall", "wall_to_ceiling")}
    )


def run_yaw_turn(cfg: Config, out_dirs):
    import jax.numpy as jnp

    from gecko_jax.model import scene as sc

    m = cfg.experiment.motion
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    wall = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # world from body on the wall
    body = sc.from_robot(robot, adh, 90.0, cfg.angle_map().angles(), lateral_internal=True)
    world = to_numpy(sc.rotate_scene(body, wall))
    turn = np.deg2rad(m.turn_deg)

    def pose(s):
        c, t = jnp.cos(turn * s), jnp.sin(turn * s)
        Rz = jnp.array([[c, -t, 0.0], [t, c, 0.0], [0.0, 0.0, 1.0]])
        return jnp.zeros(3) + 0.0 * s, jnp.asarray(wall) @ Rz

    case, curve, _ = _solve_path(cfg, f"{cfg.experiment.name}_wall", pose, [(1.0, world)], 0.0)
    curve["yaw_rate"] = [json_number(v) for v in np.asarray(curve["sdot"], float) * turn]
    curve["turn_deg"] = m.turn_deg
    if curve["duration"] is None:
        q = np.array([np.nan if v is None else v for v in curve["quasi_static_margin"]], float)
        statement = (
            f"no {m.turn_deg:g} deg turn in place on the wall holds {m.floor} N: at rest the margin falls to "
            f"{np.nanmin(q):.3f} N on the way"
        )
    else:
        statement = (
            f"a {m.turn_deg:g} deg turn in place on the wall at {m.floor} N takes {curve['duration_lower']:.3f}-"
            f"{curve['duration']:.3f} s, peak yaw rate {np.nanmax(np.asarray(curve['yaw_rate'], float)):.2f} rad/s"
        )
    from gecko_jax.workflows import plotting

    _write(cfg, out_dirs, [case], {"wall": curve}, statement, plotting.plot_yaw_turn)
    return summary_of(cfg, statement=statement, duration=curve["duration"])


EXPERIMENTS = (
    Experiment("accel", run_accel, sections=("motion",)),
    Experiment("transition", run_transition, sections=("motion",), needs_tail=False),
    Experiment("yaw_turn", run_yaw_turn, sections=("motion",)),
)
