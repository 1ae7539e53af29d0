"""Experiment kinds 'actuation', 'posture' and 'motor_sizing' (gecko_jax.model.legs): torque-limited legs.

Each needs a robot with legs (``robot=stickybot_legs``), solves its scenes with the exact margin
(the torque rows of :func:`gecko_jax.model.legs.leg_scene`), checks them against HiGHS with the torque rows
written from the Jacobians (``reference.torque_body_rows``), merges its cases (prefixed with its name)
into ``actuation.json`` and writes ``<name>.png``.
"""

from __future__ import annotations

import os

import numpy as np

from gecko_jax.workflows.sweeps import grid_axis

from .common import json_number, merge_into_json, spread_indices, summary_of, to_numpy
from .registry import Experiment
from .schema import Config, ConfigError

DATA_FILE = "actuation.json"
# Exact solves and HiGHS both hold rows to ~1e-9 N; a margin off HiGHS by more than this is a defect.
_HIGHS_TOL = 1e-7
# A joint limits the margin when raising its torque limit raises the margin by at least this (N per N m).
_LIMITS = 1e-6


def _setup(cfg: Config):
    import gecko_jax as gj

    legged = cfg.robot.legged()
    q = cfg.robot.posture(legged)
    a = cfg.adhesion
    pads = gj.DirectionalAdhesion(a.mu, a.alpha_deg, cfg.experiment.actuation.pad_f_max)
    return legged, q, pads


def _angles(cfg: Config, rear: float):
    return cfg.angle_map().angles({cfg.experiment.rear_dof: rear})


def _flat_tau(legged, batch: int):
    import jax.numpy as jnp

    return [jnp.broadcast_to(jnp.asarray(leg.tau_max, float), (batch, leg.n_joints)) for leg in legged.legs]


def _solve_with_grad(cfg: Config, legged, q, pads, incline, angles):
    """Exact margins of a batch of inclines and each point's d margin / d tau_max (envelope theorem)."""
    import jax
    import jax.numpy as jnp

    import gecko_jax as gj
    from gecko_jax.model import legs
    from gecko_jax.model.validation import check_scene

    inc = jnp.atleast_1d(jnp.asarray(incline, float))
    lat = cfg.experiment.lateral_internal
    # Checked here, concretely: inside the gradient's trace the scene's arrays are tracers.
    scene = legs.leg_scene(legged, q, pads, inc, angles, lateral_internal=lat)
    check_scene(scene)

    def margin(taus):
        sc = legs.leg_scene(legs.with_tau_max(legged, taus), q, pads, inc, angles, lateral_internal=lat)
        sol = gj.solve_scene(sc, settings=gj.BarrierSettings.exact())
        return jnp.sum(jnp.where(sol.converged, sol.margin, 0.0)), sol

    (_, sol), grads = jax.value_and_grad(margin, has_aux=True)(_flat_tau(legged, inc.shape[0]))
    return scene, to_numpy(sol), np.concatenate([np.asarray(g) for g in grads], -1)


def _highs(legged, q, scene_one):
    """HiGHS' margin of one unbatched leg scene with its torque rows rebuilt from the Jacobians."""
    from gecko_jax.model import legs
    from gecko_jax.solve import reference

    taus = [np.asarray(leg.tau_max) for leg in legged.legs]
    return reference.lp_actuated_scene(scene_one, legs.jacobians(legged, q), taus).margin


def _take(scene, i):
    from gecko_jax.model import scene as sc

    flat = sc.broadcast_flat(scene, sc.batch_shape(scene))
    return to_numpy(sc.take(flat, int(i)))


def _case(name, legged, q, scene_one, sol, i):
    """One case of actuation.json: the scene's fields, each leg contact with its Jacobian, limits and torques."""
    from gecko_jax.model import legs
    from gecko_jax.model import scene as sc

    forces = np.asarray(sol.forces).reshape((-1,) + np.shape(sol.forces)[-2:])[i]
    fb = np.asarray(sol.forces_body).reshape((-1,) + np.shape(sol.forces_body)[-2:])[i]
    d = sc.scene_to_dict(scene_one, forces=forces)
    Js = legs.jacobians(legged, q)
    taus = legs.joint_torques(legged, q, fb)
    for j, leg in enumerate(legged.legs):
        c = d["contacts"][j]
        c["jacobian"] = np.asarray(Js[j]).tolist()
        c["joint_names"] = list(leg.joint_names)
        c["tau_max"] = np.asarray(leg.tau_max, float).tolist()
        c["joint_torques"] = np.asarray(taus[j]).tolist()
    return dict(
        name=name,
        scene=d,
        margin=json_number(np.ravel(sol.margin)[i]),
        gap_bound=float(np.ravel(sol.upper)[i] - np.ravel(sol.lower)[i]),
    )


def _write(cfg: Config, out_dirs, name, cases, curves, summary, plot):
    for c in cases:
        c["experiment"] = name
    for d in out_dirs:
        merge_into_json(
            os.path.join(d, DATA_FILE), name, cases, curves, summary["statement"], lambda c: c.get("experiment") == name
        )
        plot(os.path.join(d, f"{name}.png"))


def _role(leg, k):
    """A joint's name without its leg's prefix (the common prefix of the leg's joint and foot names)."""
    names = list(leg.joint_names) + [leg.foot]
    pre = os.path.commonprefix(names)
    return leg.joint_names[k][len(pre) :] or f"joint {k}"


def _groups(cfg: Config, legged):
    """``[(label, flat joint indices)]``: one joint role over the feet an angle DOF turns together.

    Mirrored legs share their load at a symmetric optimum, and the exact margin's gradient may put it
    on either of them (the LP's dual is not unique there), so the roles' sums are what is reported.
    """
    am = cfg.angle_map()
    offs = np.concatenate([[0], np.cumsum([leg.n_joints for leg in legged.legs])])
    sets = {}
    for i, j in enumerate(am.dof_of_foot):
        sets.setdefault(am.names[j] if j >= 0 else f"foot {i}", []).append(i)
    out = []
    for label, feet in sets.items():
        n = {legged.legs[i].n_joints for i in feet}
        if len(n) != 1:
            feet_sets = [[i] for i in feet]
        else:
            feet_sets = [feet]
        for fs in feet_sets:
            tag = label if len(fs) == len(feet) else f"foot {fs[0]}"
            for k in range(legged.legs[fs[0]].n_joints):
                out.append((f"{tag} {_role(legged.legs[fs[0]], k)}", [int(offs[i] + k) for i in fs]))
    return out


def _runs(xs, labels):
    """Contiguous runs ``[(label, x_start, x_stop)]`` of a per-point label."""
    out = []
    for x, lab in zip(xs, labels, strict=True):
        if out and out[-1][0] == lab:
            out[-1][2] = x
        else:
            out.append([lab, x, x])
    return [tuple(r) for r in out]


def _negative(xs, m):
    """The inclines where the margin is negative (or flagged), as runs ``"a-b"`` (``"none"``: nowhere)."""
    bad = [("fails" if not (v is not None and v >= 0) else "holds") for v in m]
    runs = [f"{a:g}-{b:g}" for lab, a, b in _runs(list(map(float, xs)), bad) if lab == "fails"]
    return ", ".join(runs) or "none"


# ----------------------------------------------------------------------------
# actuation: Fig. 10 with torque limits in place of F_max.


def run_actuation(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax.model import legs
    from gecko_jax.model import scene as sc
    from gecko_jax.workflows import plotting

    e, act = cfg.experiment, cfg.experiment.actuation
    legged, q, pads = _setup(cfg)
    g = act.inclines
    xs = grid_axis(*g.astuple())
    names = list(legged.joint_names)
    groups = _groups(cfg, legged)
    plain = to_numpy(legs.robot_at(legged, q))
    curves = dict(incline_deg=xs.tolist(), joint_names=names, f_max_pads=act.pad_f_max, f_max_paper=cfg.adhesion.f_max)
    cases, worst, checked, flagged, limiting = [], 0.0, 0, 0, {}
    every = max(1, int(round(act.case_every_deg / g.step)))
    for label, rear in (("aligned", 0.0), ("reversed", 180.0)):
        ang = _angles(cfg, rear)
        scene, sol, grads = _solve_with_grad(cfg, legged, q, pads, xs, ang)
        ok = np.asarray(sol.converged)
        flagged += int(np.sum(~ok))
        m = np.where(ok, sol.lower, np.nan)
        paper = gj.solve_scene(
            sc.from_robot(plain, cfg.adhesion.limit(), xs, ang, lateral_internal=e.lateral_internal),
            settings=gj.BarrierSettings.exact(),
        )
        G = np.stack([grads[:, idx].sum(-1) for _, idx in groups], -1)
        best = np.argmax(G, -1)
        lim = [groups[b][0] if G[i, b] >= _LIMITS else "pads" for i, b in enumerate(best)]
        limiting[label] = _runs(xs.tolist(), lim)
        curves[label] = dict(
            margin=[json_number(v) for v in m],
            paper_model=[
                json_number(v) if c else None
                for v, c in zip(np.asarray(paper.lower), np.asarray(paper.converged), strict=True)
            ],
            limiting_joint=lim,
            dmargin_dtau=np.round(grads, 9).tolist(),
            dmargin_dtau_roles={lab: np.round(G[:, b], 9).tolist() for b, (lab, _) in enumerate(groups)},
        )
        for i in spread_indices(len(xs), act.highs_checks):
            ref = _highs(legged, q, _take(scene, i))
            if np.isfinite(ref) and np.isfinite(m[i]):
                worst, checked = max(worst, abs(ref - m[i])), checked + 1
        for i in range(0, len(xs), every):
            cases.append(_case(f"{e.name}_{label}_{xs[i]:g}", legged, q, _take(scene, i), sol, i))
    if worst > _HIGHS_TOL:
        raise RuntimeError(f"actuation: the exact margins miss HiGHS by {worst:.2e} N (> {_HIGHS_TOL:g})")

    def run_text(label):
        return "; ".join(f"{j} {a:g}-{b:g}" for j, a, b in limiting[label])

    fa, fr = (_negative(xs, curves[k]["margin"]) for k in ("aligned", "reversed"))
    pa, pr = (_negative(xs, curves[k]["paper_model"]) for k in ("aligned", "reversed"))
    statement = (
        f"torque-limited legs ({cfg.robot.name}, pads capped at {act.pad_f_max:g} N): the margin is negative at "
        f"{fa} deg with the rear aligned (F_max = {cfg.adhesion.f_max:g} N model: {pa}) and at {fr} deg reversed "
        f"(model: {pr}); reversed on the floor {curves['reversed']['margin'][0]:.3f} N "
        f"(model {curves['reversed']['paper_model'][0]:.3f}); "
        f"the limiting joint by incline (deg), aligned: {run_text('aligned')}; reversed: {run_text('reversed')}"
    )
    summary = summary_of(
        cfg,
        lateral_internal=e.lateral_internal,
        aligned_negative_deg=fa,
        reversed_negative_deg=fr,
        paper_model_aligned_negative_deg=pa,
        paper_model_reversed_negative_deg=pr,
        limiting=limiting,
        highs_checked=checked,
        max_highs_diff_N=worst,
        flagged_points=flagged,
        statement=statement,
    )
    title = (
        f"{cfg.robot.name}: joint-torque limits (pads {act.pad_f_max:g} N) "
        f"vs the paper's F_max = {cfg.adhesion.f_max:g} N"
    )
    _write(cfg, out_dirs, e.name, cases, curves, summary, lambda p: plotting.plot_actuation(curves, p, title=title))
    return summary


# ----------------------------------------------------------------------------
# posture: the margin against body height, the joints re-solved with the feet fixed.


def run_posture(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax.model import legs
    from gecko_jax.model import scene as sc
    from gecko_jax.workflows import plotting

    e, act = cfg.experiment, cfg.experiment.actuation
    legged, q0, pads = _setup(cfg)
    g = act.heights
    hs = grid_axis(*g.astuple())
    feet0 = np.asarray(legs.foot_positions(legged, q0))
    h0 = float(-np.mean(feet0[:, 2]))
    # Continuation from the nominal height outwards: each IK starts from its neighbour's solution.
    order = np.argsort(np.abs(hs - h0), kind="stable")
    postures, robots = {}, {}
    for i in order:
        near = [j for j in postures if abs(hs[j] - hs[i]) <= g.step * 1.01]
        start = postures[near[0]] if near else q0
        target = feet0.copy()
        target[:, 2] = -hs[i]
        try:
            postures[i] = legs.inverse_kinematics(legged, target, start)
        except ValueError as err:
            raise ConfigError(f"experiment.actuation.heights: {hs[i]:.4f} m is out of reach: {err}") from None
        tp = legged.tail_position
        # NOTE: the tail is taken as compliant: it keeps touching the surface at any body height.
        robots[i] = legged if tp is None else legged.replace(tail_position=np.array([tp[0], tp[1], -hs[i]]))
    flat = np.stack([np.concatenate([np.asarray(p) for p in postures[i]]) for i in range(len(hs))])
    curves = dict(
        height_m=hs.tolist(),
        nominal_height_m=h0,
        joints={name: flat[:, j].tolist() for j, name in enumerate(legged.joint_names)},
    )
    cases, worst, checked, flagged, found = [], 0.0, 0, 0, []
    for inc in act.posture_inclines_deg:
        for label, rear in (("aligned", 0.0), ("reversed", 180.0)):
            ang = _angles(cfg, rear)
            scenes = [
                legs.leg_scene(robots[i], postures[i], pads, float(inc), ang, lateral_internal=e.lateral_internal)
                for i in range(len(hs))
            ]
            batch = sc.stack_scenes([to_numpy(s) for s in scenes])
            sol = to_numpy(gj.solve_scene(batch, settings=gj.BarrierSettings.exact()))
            ok = np.asarray(sol.converged)
            flagged += int(np.sum(~ok))
            m = np.where(ok, sol.lower, np.nan)
            key = f"{label}_{inc:g}"
            curves[key] = [json_number(v) for v in m]
            for i in spread_indices(len(hs), act.highs_checks):
                ref = _highs(robots[i], postures[i], to_numpy(scenes[i]))
                if np.isfinite(ref) and np.isfinite(m[i]):
                    worst, checked = max(worst, abs(ref - m[i])), checked + 1
            k = int(np.nanargmax(m))
            i0 = int(np.argmin(np.abs(hs - h0)))
            found.append(f"{label} at {inc:g} deg: best {m[k]:.3f} N at {hs[k] * 1e3:.0f} mm (nominal {m[i0]:.3f} N)")
            for i in (0, i0, len(hs) - 1):
                cases.append(
                    _case(f"{e.name}_{key}_{hs[i] * 1e3:.0f}mm", robots[i], postures[i], to_numpy(scenes[i]), sol, i)
                )
    if worst > _HIGHS_TOL:
        raise RuntimeError(f"posture: the exact margins miss HiGHS by {worst:.2e} N (> {_HIGHS_TOL:g})")
    statement = f"body height {hs[0] * 1e3:.0f}-{hs[-1] * 1e3:.0f} mm (feet fixed, joints by IK): " + "; ".join(found)
    summary = summary_of(
        cfg,
        highs_checked=checked,
        max_highs_diff_N=worst,
        flagged_points=flagged,
        statement=statement,
    )
    title = f"{cfg.robot.name}: margin vs body height (feet fixed, joints re-solved, torque-limited)"
    _write(cfg, out_dirs, e.name, cases, curves, summary, lambda p: plotting.plot_posture(curves, p, title=title))
    return summary


# ----------------------------------------------------------------------------
# motor_sizing: the least motor mass that keeps the worst-case margin above a floor.


def run_motor_sizing(cfg: Config, out_dirs):
    import jax
    import jax.numpy as jnp
    import optax

    import gecko_jax as gj
    from gecko_jax.model import legs
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference
    from gecko_jax.workflows import plotting

    e, act = cfg.experiment, cfg.experiment.actuation
    legged, q, pads = _setup(cfg)
    names = list(legged.joint_names)
    sizes = [leg.n_joints for leg in legged.legs]
    splits = np.cumsum(sizes)[:-1]
    incs = jnp.asarray(act.sizing_inclines_deg, float)
    ang = _angles(cfg, act.sizing_rear_deg)
    lat = e.lateral_internal
    w = np.full(len(names), act.motor_mass_per_Nm)
    tau0 = np.concatenate([np.asarray(leg.tau_max, float) for leg in legged.legs])
    floor = act.sizing_floor

    def scene_of(tau):
        """The sizing inclines' scenes with the limits ``tau (n_joints,)``, one copy per incline."""
        taus = [jnp.broadcast_to(t, incs.shape + t.shape) for t in jnp.split(tau, splits)]
        return legs.leg_scene(legs.with_tau_max(legged, taus), q, pads, incs, ang, lateral_internal=lat)

    smooth = gj.BarrierSettings()

    def margins(tau, settings):
        return gj.solve_scene(scene_of(tau), settings=settings)

    opt = optax.adam(act.learning_rate)

    @jax.jit
    def step(s, state):
        def loss(s):
            tau = jnp.exp(s)
            sol = margins(tau, smooth)
            short = jnp.maximum(floor + sol.gap_bound - sol.margin, 0.0)
            return jnp.dot(w, tau) + act.penalty * jnp.sum(short**2), sol.margin

        (val, m), gr = jax.value_and_grad(loss, has_aux=True)(s)
        upd, state = opt.update(gr, state)
        return optax.apply_updates(s, upd), state, val, m

    s = jnp.log(jnp.asarray(tau0))
    state = opt.init(s)
    history = []
    from tqdm.auto import tqdm

    for _ in tqdm(range(act.steps), desc=e.name, disable=not cfg.solver.progress):
        s, state, val, m = step(s, state)
        history.append(
            dict(loss=float(val), worst_margin=float(jnp.min(m)), budget_kg=float(w @ np.exp(np.asarray(s))))
        )
    tau_gd = np.exp(np.asarray(s))

    def exact_worst(tau):
        sol = margins(jnp.asarray(tau), gj.BarrierSettings.exact())
        return float(jnp.min(jnp.where(sol.converged, sol.lower, -jnp.inf)))

    # Certify: the exact (lower-bound) worst margin must reach the floor; the penalty leaves points a
    # hair short, so scale the limits up (the margin does not fall as limits rise) by bisection.
    scale = 1.0
    if exact_worst(tau_gd) < floor:
        lo, hi = 1.0, 2.0
        while exact_worst(hi * tau_gd) < floor:
            lo, hi = hi, 2 * hi
            if hi > 1e4:
                raise RuntimeError("motor_sizing: no torque scale reaches the floor: the pads alone cannot hold it")
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if exact_worst(mid * tau_gd) < floor else (lo, mid)
        scale = hi
    tau_cert = scale * tau_gd
    # HiGHS: the global optimum (the margin is concave in the limits: one LP) and the certified limits' margins.
    Js = [np.asarray(J) for J in legs.jacobians(legged, q)]
    point = to_numpy(legs.robot_at(legged, q))
    pad_only = [to_numpy(sc.from_robot(point, pads, x, ang, lateral_internal=lat)) for x in act.sizing_inclines_deg]
    opt_lp = reference.lp_min_torques(pad_only, Js, w, floor)
    if opt_lp.status != 0:
        raise RuntimeError(f"motor_sizing: HiGHS finds no torque limits for floor {floor} N: {opt_lp.message}")
    tau_cert_legs = np.split(tau_cert, splits)
    highs_m = []
    for s_ in pad_only:
        rows = {i: reference.torque_body_rows(Js[i], tau_cert_legs[i]) for i in range(legged.n_feet)}
        highs_m.append(reference.lp_scene(s_, body_rows=rows).margin)
    if not min(highs_m) >= floor - _HIGHS_TOL:
        raise RuntimeError(f"motor_sizing: HiGHS margins {highs_m} at the certified limits fall below {floor} N")

    # Which motor to upgrade first: d margin / d tau_max at the URDF's limits, per incline (exact, envelope).
    def per_point(tau):
        sol = margins(tau, gj.BarrierSettings.exact())
        m = jnp.where(sol.converged, sol.margin, jnp.nan)
        return m, m

    jac, m0 = jax.jacrev(per_point, has_aux=True)(jnp.asarray(tau0))  # (inclines, joints), (inclines,)
    jac, m0 = np.asarray(jac), np.asarray(m0)
    groups = _groups(cfg, legged)
    role_jac = np.stack([jac[:, idx].sum(-1) for _, idx in groups], -1)
    worst_i = int(np.nanargmin(m0))
    upgrade = groups[int(np.argmax(role_jac[worst_i]))][0]
    wall = [i for i, x in enumerate(act.sizing_inclines_deg) if x == 90.0]
    upgrade_wall = groups[int(np.argmax(role_jac[wall[0]]))][0] if wall else None
    budget_gd, budget_lp = float(w @ tau_cert), float(opt_lp.budget)
    data = dict(
        joint_names=names,
        inclines_deg=list(act.sizing_inclines_deg),
        rear_deg=act.sizing_rear_deg,
        floor=floor,
        motor_mass_per_Nm=act.motor_mass_per_Nm,
        tau_urdf=tau0.tolist(),
        tau_gradient_descent=tau_cert.tolist(),
        certify_scale=scale,
        tau_highs_optimum=opt_lp.tau_max.tolist(),
        budget_urdf_kg=float(w @ tau0),
        budget_gradient_descent_kg=budget_gd,
        budget_highs_kg=budget_lp,
        margins_urdf=[json_number(v) for v in m0],
        margins_certified_highs=[float(v) for v in highs_m],
        dmargin_dtau_urdf=np.round(jac, 9).tolist(),
        roles=[lab for lab, _ in groups],
        dmargin_dtau_roles_urdf=np.round(role_jac, 9).tolist(),
        history=history,
    )
    final_scene = scene_of(jnp.asarray(tau_cert))
    final_sol = to_numpy(gj.solve_scene(final_scene, settings=gj.BarrierSettings.exact()))
    sized = legs.with_tau_max(legged, tau_cert_legs)
    cases = [
        _case(f"{e.name}_{x:g}", sized, q, _take(final_scene, i), final_sol, i)
        for i, x in enumerate(act.sizing_inclines_deg)
    ]
    statement = (
        f"worst-case margin >= {floor:g} N over inclines {list(act.sizing_inclines_deg)} "
        f"(rear {act.sizing_rear_deg:g}): "
        f"gradient descent {sum(tau_cert):.3f} N m in all, {budget_gd * 1e3:.1f} g of motor, against HiGHS' optimum "
        f"{sum(opt_lp.tau_max):.3f} N m, {budget_lp * 1e3:.1f} g ({100 * (budget_gd / budget_lp - 1):+.2f}%); "
        f"the URDF's {sum(tau0):.3f} N m keep a worst margin of {np.nanmin(m0):.3f} N "
        f"(at {act.sizing_inclines_deg[worst_i]:g} deg), "
        f"where the first motors to upgrade are the {upgrade} pair ({role_jac[worst_i].max():.3f} N per N m)"
        + (f"; on the wall, the {upgrade_wall} pair ({role_jac[wall[0]].max():.3f} N per N m)" if wall else "")
    )
    summary = summary_of(
        cfg,
        budget_gradient_descent_kg=budget_gd,
        budget_highs_kg=budget_lp,
        budget_gap=budget_gd / budget_lp - 1,
        certify_scale=scale,
        worst_margin_urdf_N=float(np.nanmin(m0)),
        upgrade_first=upgrade,
        upgrade_first_wall=upgrade_wall,
        min_highs_margin_certified_N=float(min(highs_m)),
        statement=statement,
    )
    title = f"{cfg.robot.name}: least motor mass keeping the margin >= {floor:g} N over {len(incs)} inclines"
    _write(cfg, out_dirs, e.name, cases, data, summary, lambda p: plotting.plot_motor_sizing(data, p, title=title))
    return summary


# Each turns experiment.rear_dof (aligned / reversed, or actuation.sizing_rear_deg) on a robot with legs.
EXPERIMENTS = (
    Experiment("actuation", run_actuation, turns_rear=True, sections=("actuation",), needs_legs=True),
    Experiment("posture", run_posture, turns_rear=True, sections=("actuation",), needs_legs=True),
    Experiment("motor_sizing", run_motor_sizing, turns_rear=True, sections=("actuation",), needs_legs=True),
)
