"""Experiment kinds 'risk', 'contingency' and 'design_risk' (gecko_jax.analyses.risk, .committed, .design).

'risk' writes ``risk.json`` (per incline and spread: the scene with each contact's ``p_std``, the
committed probability and forces, the adaptive probability with its interval, the chance
margins) and ``risk.png``; 'contingency' writes ``contingency.json`` (per robot, incline and
k: every removed subset's margin, the worst named; the step's N-1 through the cycle) and
``contingency.png``; 'design_risk' writes ``design_risk.json`` (StickyBot, the max-margin design and the
design that maximizes the committed P(hold), each checked per incline) and ``design_risk.png``.
"""

from __future__ import annotations

import dataclasses
import json
import os

import numpy as np
from scipy.special import ndtri
from tqdm.auto import tqdm

from .common import default_dofs, grid_points, intervals, json_number, spread_indices, summary_of, to_numpy
from .registry import Experiment
from .schema import Config, design_space, gait_step_kwargs, shipped_robot


def _write(out_dirs, name, doc, plot, title):
    from gecko_jax.workflows import plotting

    for d in out_dirs:
        with open(os.path.join(d, f"{name}.json"), "w") as fh:
            json.dump(doc, fh, indent=1)
        getattr(plotting, plot)(doc, os.path.join(d, f"{name}.png"), title=title)


def _with_strength(scene, mask, mean):
    """``scene`` with the strength rows (``mask``, one bool array per contact) at ``p = -mean`` (N,
    broadcast against the scene's batch)."""
    mean = np.asarray(mean, float)
    return scene.replace(
        contacts=tuple(
            c.replace(p=np.where(m, -mean[..., None], np.asarray(c.p, float)))
            for c, m in zip(scene.contacts, mask, strict=True)
        )
    )


def _critical_strength(scene, mask, floor, f_hi, iterations=50):
    """Per scene of the batch ``(n_inc,)``, the smallest common strength ``F`` (N) at which the exact margin is
    ``>= floor``, by bisection on its certified bracket (the margin grows with ``F``); ``inf`` where even
    ``f_hi`` fails, ``0`` where the strength rows never bind."""
    import gecko_jax as gj

    exact = gj.BarrierSettings.exact()

    def holds(F):
        return np.asarray(gj.solve_scene(_with_strength(scene, mask, F), settings=exact).lower) >= floor

    n = len(np.asarray(scene.mass).reshape(-1))
    lo, hi = np.zeros(n), np.full(n, f_hi)
    ok_hi = holds(hi)
    ok_lo = holds(np.full(n, 1e-9))
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        ok = holds(mid)
        lo, hi = np.where(ok, lo, mid), np.where(ok, mid, hi)
    return np.where(ok_lo, 0.0, np.where(ok_hi, hi, np.inf))


def _needed_safety_factor(scene, mask, f_crit, spread, eps, sf_max, iterations=40):
    """The safety factor ``SF`` on the critical strength at which the committed probability reaches
    ``1 - eps`` when ``F_max ~ N(SF f_crit, spread SF f_crit)`` (bisection; the committed probability
    grows with the mean at a fixed spread ratio). Arrays over the batch ``(B,)``; ``nan`` where even
    ``sf_max`` falls short or ``f_crit`` is not finite and positive."""
    from gecko_jax.analyses import committed, risk

    def p_at(sf):
        mean = sf * f_crit
        s = _with_strength(scene, mask, mean)
        std = risk.strength_std(s, np.repeat((spread * mean)[:, None], s.n_contacts, 1))
        cp = committed.committed_probability(s, std)
        return np.where(np.asarray(cp.converged), np.asarray(cp.log_p), -np.inf)

    target = np.log1p(-np.asarray(eps, float))
    good = np.isfinite(f_crit) & (f_crit > 0)
    f_crit = np.where(good, f_crit, 1.0)
    lo, hi = np.ones_like(f_crit), np.full_like(f_crit, sf_max)
    reach = p_at(hi) >= target
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        ok = p_at(mid) >= target
        lo, hi = np.where(ok, lo, mid), np.where(ok, mid, hi)
    return np.where(good & reach, hi, np.nan)


def _scene_dict(scene, p_std) -> dict:
    """The scene file fields of an unbatched scene, each contact with its ``p_std`` (N per row)."""
    from gecko_jax.model import scene as sc

    d = sc.scene_to_dict(scene)
    for c, x in zip(d["contacts"], p_std, strict=True):
        c["p_std"] = np.asarray(x, float).tolist()
    return d


def _case(name, scene, p_std, cp, hp, chance, floor, **extra):
    """One case of ``risk.json`` (the issue's fields): ``scene`` (unbatched, numpy) with each contact's
    ``p_std``, the committed answer ``cp`` (unbatched), the adaptive ``hp`` and ``chance`` (``{eps:
    margin}``)."""
    return dict(
        name=name,
        **extra,
        scene=_scene_dict(scene, p_std),
        floor=floor,
        log_p_committed=json_number(cp.log_p),
        log_p_committed_upper=json_number(cp.log_p_upper),
        p_committed=float(cp.p),
        committed_converged=bool(cp.converged),
        forces_committed=np.asarray(cp.forces, float).tolist(),
        p_adaptive=float(np.asarray(hp.p)),
        ci=[float(np.asarray(hp.ci_low)), float(np.asarray(hp.ci_high))],
        undecided=int(np.asarray(hp.undecided)),
        samples=int(hp.samples),
        seed=int(hp.seed),
        chance=[dict(eps=e, margin=json_number(m)) for e, m in chance.items()],
    )


def _reachbot_case(r, seed):
    """The ReachBot case of ``risk.json``: its scene with ``p_std``, the committed tensions and log P (ours,
    exact), cvxpy's, the adaptive probability and the chance margins."""

    import gecko_jax as gj
    from gecko_jax.analyses import committed, risk
    from gecko_jax.model import cables
    from gecko_jax.solve import reference

    scene = to_numpy(cables.reachbot_scene())
    p_std = risk.strength_std(scene, 6.0)  # strength N(30 N, 6 N) per cable
    cp = to_numpy(committed.committed_probability(scene, p_std))
    hp = risk.hold_probability(scene, p_std, floor=r.floor, samples=r.samples, seed=seed)
    exact = gj.BarrierSettings.exact()
    chance = {e: float(risk.chance_margin(scene, p_std, e, settings=exact).margin) for e in r.eps}
    out = _case("reachbot", scene, p_std, cp, hp, chance, r.floor)
    out["tensions_committed_N"] = np.asarray(cp.forces, float)[:, 2].tolist()  # F_N along each cable
    out["cvxpy"] = None
    try:
        value, C = reference.cvxpy_committed(scene, p_std)
    except ImportError:  # cvxpy is in the test extra, not a dependency
        value = None
    if value is not None:
        out["cvxpy"] = dict(
            log_p_log_normcdf=value,  # cvxpy's own objective value: its approximation of log Phi
            log_p_exact_at_its_tensions=reference.committed_log_p_at(scene, p_std, C),
            tensions_N=C.tolist(),  # one unknown per cable: its tension
        )
    return out


def run_risk(cfg: Config, out_dirs):
    import jax

    import gecko_jax as gj
    from gecko_jax.analyses import committed, risk
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference

    r = cfg.experiment.risk
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    am = cfg.angle_map()
    f_max = float(cfg.adhesion.f_max)
    inclines = np.asarray(r.inclines_deg, float)
    spreads = np.asarray(r.spreads, float)
    n_inc, n_sp = len(inclines), len(spreads)
    nominal = to_numpy(
        sc.from_robot(robot, adh, inclines, am.angles(), lateral_internal=cfg.experiment.lateral_internal)
    )
    mask = [np.asarray(x) > 0 for x in risk.strength_std(sc.take(sc.broadcast_flat(nominal, (n_inc,)), 0), 1.0)]
    n_random = int(sum(np.any(m) for m in mask))

    # Every (incline, spread) case as one batch ``(n_inc * n_sp,)``: the incline varies slowest.
    flat = to_numpy(sc.broadcast_flat(nominal, (n_inc,)))
    cases_scene = jax.tree_util.tree_map(lambda x: np.repeat(x, n_sp, axis=0), flat)
    sd = np.tile(spreads, n_inc) * f_max
    p_std = risk.strength_std(cases_scene, np.repeat(sd[:, None], flat.n_contacts, 1))
    cp = to_numpy(committed.committed_probability(cases_scene, p_std))
    exact = gj.BarrierSettings.exact()
    chance = {e: to_numpy(risk.chance_margin(cases_scene, p_std, e, settings=exact)) for e in r.eps}
    adaptive = []
    for b in tqdm(range(n_inc * n_sp), desc="risk: Monte Carlo", unit="case", disable=not cfg.solver.progress):
        one = to_numpy(sc.take(cases_scene, b))
        adaptive.append(
            risk.hold_probability(one, [x[b] for x in p_std], floor=r.floor, samples=r.samples, seed=cfg.seed)
        )

    # The deterministic design's reserve and the safety factor the random strength needs.
    f_crit = _critical_strength(flat, mask, r.floor, 1e3 * f_max)
    sf_needed = {}
    for e in r.eps:
        sf = _needed_safety_factor(
            cases_scene, mask, np.repeat(f_crit, n_sp), np.tile(spreads, n_inc), e, r.max_safety_factor
        )
        sf_needed[e] = sf.reshape(n_inc, n_sp)
    # Boole: each of the n random contacts at its 1 - eps / n quantile holds them all with >= 1 - eps.
    sf_boole = {e: 1.0 / (1.0 - spreads * float(ndtri(1.0 - e / max(n_random, 1)))) for e in r.eps}

    cases, worst_chance, worst_mc, checked = [], 0.0, 0, 0
    check_idx = set(spread_indices(n_inc * n_sp, r.highs_checks).tolist()) if r.highs_checks else set()
    for b in range(n_inc * n_sp):
        i, j = divmod(b, n_sp)
        one = to_numpy(sc.take(cases_scene, b))
        cases.append(
            _case(
                f"{cfg.robot.name}_{inclines[i]:g}_spread{spreads[j]:g}",
                one,
                [x[b] for x in p_std],
                jax.tree_util.tree_map(lambda x, b=b: x[b], cp),
                adaptive[b],
                {e: float(chance[e].margin[b]) for e in r.eps},
                r.floor,
                incline_deg=float(inclines[i]),
                spread=float(spreads[j]),
            )
        )
        if b in check_idx:
            # HiGHS on the shifted rows (the chance LP) and on the Monte Carlo's own draws.
            for e in r.eps:
                shifted = risk.strength_scene(one, [x[b] for x in p_std], np.full(one.n_contacts, ndtri(1.0 - e)))
                ref = reference.lp_scene(to_numpy(shifted)).margin
                if np.isfinite(ref):
                    worst_chance = max(worst_chance, abs(ref - float(chance[e].margin[b])))
            xi = np.random.default_rng(cfg.seed).standard_normal((r.samples, one.n_contacts))[: r.highs_samples]
            draws = risk.strength_scene(one, [x[b] for x in p_std], xi)
            draws = to_numpy(sc.broadcast_flat(draws, (r.highs_samples,), np.float64))
            mine = to_numpy(gj.solve_scene(draws, settings=gj.BarrierSettings.exact()))
            for t in range(r.highs_samples):
                ref = reference.lp_scene(to_numpy(sc.take(draws, t))).margin
                worst_mc += int((ref >= r.floor) != (mine.lower[t] >= r.floor))
            checked += 1

    reachbot = _reachbot_case(r, cfg.seed) if r.reachbot else None
    if reachbot is not None:
        cases.append(reachbot)

    by_incline = {}
    for i, inc in enumerate(inclines):
        rows = cases[i * n_sp : (i + 1) * n_sp]  # the incline cases come first
        sf_avail = f_max / f_crit[i] if f_crit[i] > 0 else float("inf")
        by_incline[f"{inc:g}"] = dict(
            critical_f_max_N=json_number(f_crit[i]),
            deterministic_reserve=json_number(sf_avail),
            p_committed=[c["p_committed"] for c in rows],
            p_adaptive=[c["p_adaptive"] for c in rows],
            ci=[c["ci"] for c in rows],
            chance_margin_N={f"{e:g}": [c["chance"][k]["margin"] for c in rows] for k, e in enumerate(r.eps)},
            safety_factor={f"{e:g}": [json_number(v) for v in sf_needed[e][i]] for e in r.eps},
        )
    doc = dict(
        cases=cases,
        curves=dict(
            spreads=spreads.tolist(),
            eps=list(r.eps),
            f_max_N=f_max,
            random_contacts=n_random,
            safety_factor_boole={f"{e:g}": [json_number(v) for v in sf_boole[e]] for e in r.eps},
            inclines=by_incline,
        ),
    )
    adaptive_ge = all(c["ci"][1] >= c["p_committed"] - 1e-9 for c in cases)
    if reachbot is not None:
        rb = reachbot
        statement_rb = (
            f" ReachBot (8 cables, N(30 N, 6 N), Mars): committed log P {rb['log_p_committed']:.6f} "
            f"(P {rb['p_committed']:.4f}), adaptive {rb['p_adaptive']:.4f}"
            + (
                ""
                if rb["cvxpy"] is None
                else f"; cvxpy's log_normcdf reports {rb['cvxpy']['log_p_log_normcdf']:.6f} at the same tensions "
                f"(exact there: {rb['cvxpy']['log_p_exact_at_its_tensions']:.6f})"
            )
            + "."
        )
    else:
        statement_rb = ""
    j20 = int(np.argmin(np.abs(spreads - 0.2)))
    statement = "; ".join(
        f"{k} deg: P(hold) at a {spreads[j20]:.0%} spread {v['p_committed'][j20]:.3f} committed, "
        f"{v['p_adaptive'][j20]:.3f} adaptive; deterministic reserve on F_max "
        + ("none needed" if v["deterministic_reserve"] is None else f"{v['deterministic_reserve']:.2f}")
        for k, v in by_incline.items()
    )
    summary = summary_of(
        cfg,
        f_max_N=f_max,
        spreads=spreads.tolist(),
        samples=r.samples,
        inclines=by_incline,
        safety_factor_boole=doc["curves"]["safety_factor_boole"],
        # A case whose deterministic rows cannot all hold (the nominal stance fails with no spread) has
        # log P = -inf, flagged; any other flag is a solver failure.
        committed_flagged=int(np.sum(~cp.converged & np.isfinite(cp.log_p_upper))),
        committed_impossible=int(np.sum(~np.isfinite(cp.log_p_upper))),
        adaptive_undecided=int(sum(c["undecided"] for c in cases)),
        adaptive_at_least_committed=adaptive_ge,
        highs_checked_cases=checked,
        max_chance_minus_highs_N=worst_chance,
        monte_carlo_decisions_unlike_highs=worst_mc,
        reachbot=None
        if reachbot is None
        else dict(
            log_p_committed=reachbot["log_p_committed"],
            tensions_committed_N=reachbot["tensions_committed_N"],
            p_adaptive=reachbot["p_adaptive"],
            cvxpy=reachbot["cvxpy"],
        ),
        statement=statement + "." + statement_rb,
    )
    title = f"{cfg.robot.name}: F_max ~ N({f_max:g} N, spread x {f_max:g} N) on every foot"
    _write(out_dirs, "risk", doc, "plot_risk", title)
    return summary


def _robot_scene(c: Config, incline: float, angles: str, step: float):
    from gecko_jax.model import scene as sc

    from .studies_run import best_dofs

    am0 = c.angle_map()
    vals = best_dofs(c, incline, step)[0] if angles == "best" else default_dofs(am0)
    am = dataclasses.replace(am0, defaults_deg=tuple(vals[k] for k in am0.names))
    scene = sc.from_robot(
        c.robot.robot(), c.adhesion.limit(), incline, am.angles(), lateral_internal=c.experiment.lateral_internal
    )
    return to_numpy(scene), vals


def run_contingency(cfg: Config, out_dirs):
    import gecko_jax as gj
    from gecko_jax.analyses import gait, risk
    from gecko_jax.model import scene as sc
    from gecko_jax.solve import reference

    k = cfg.experiment.contingency
    inclines = grid_points(k.inclines)
    cases, curves, worst, checked = [], {}, 0.0, 0
    robots = [(cfg.robot.name, cfg)] + [
        (n, dataclasses.replace(cfg, robot=shipped_robot(n, key="experiment.contingency.other_robots")))
        for n in k.other_robots
    ]
    check_at = set(spread_indices(len(inclines), k.highs_checks).tolist()) if k.highs_checks else set()
    for label, c in robots:
        # Each incline's best angles differ, the structure does not: one batch (n_inc,) per robot.
        bar = tqdm(inclines, desc=f"contingency: {label} angles", unit="incline", disable=not cfg.solver.progress)
        built = [_robot_scene(c, float(inc), k.angles, k.best_step_deg) for inc in bar]
        batch = sc.stack_scenes([one for one, _ in built])
        intact = [json_number(m) for m in np.asarray(gj.solve_scene(batch, settings=gj.BarrierSettings.exact()).margin)]
        per_k = {}
        for kk in k.k:
            if kk >= batch.n_contacts:
                continue
            res = risk.contingency(batch, kk)  # (J, n_inc)
            worst_m = [json_number(m) for m in res.worst_margin]
            per_k[kk] = dict(worst=worst_m, worst_removed=[list(res.names[int(w)]) for w in res.worst])
            for ii, inc in enumerate(inclines):
                scene = to_numpy(sc.take(batch, ii))
                subsets = [
                    dict(
                        removed=list(names),
                        margin=json_number(res.margin[j, ii]),
                        balances=bool(res.margin[j, ii] != -np.inf),
                        converged=bool(res.converged[j, ii]),
                    )
                    for j, names in enumerate(res.names)
                ]
                cases.append(
                    dict(
                        name=f"{label}_{inc:g}_n-{kk}",
                        robot=label,
                        incline_deg=float(inc),
                        angles_deg=built[ii][1],
                        scene=sc.scene_to_dict(scene),
                        k=kk,
                        intact_margin=intact[ii],
                        subsets=subsets,
                        worst=dict(
                            removed=per_k[kk]["worst_removed"][ii],
                            margin=worst_m[ii],
                            balances=bool(res.worst_margin[ii] != -np.inf),
                        ),
                    )
                )
                if ii not in check_at:
                    continue
                for j, removed in enumerate(res.removed):
                    sub = scene.replace(contacts=tuple(x for q, x in enumerate(scene.contacts) if q not in removed))
                    ref = reference.lp_scene(sub).margin
                    mine = float(res.margin[j, ii])
                    if np.isfinite(ref) and np.isfinite(mine):
                        worst = max(worst, abs(ref - mine))
                    elif not (np.isinf(mine) and not np.isfinite(ref)):
                        worst = float("inf")  # one says infeasible, the other does not
                    checked += 1
        curves[label] = dict(inclines=inclines.tolist(), intact=intact, k={str(kk): v for kk, v in per_k.items()})

    step_doc = None
    if k.step:
        robot = cfg.robot.robot()
        g = cfg.experiment.gait
        step = gait.trot_step(robot, **gait_step_kwargs(cfg, g.stride_hz, inertia=True))
        res = risk.step_contingency(
            robot, cfg.adhesion.limit(), step, k=1, lateral_internal=cfg.experiment.lateral_internal
        )
        mode = np.asarray(step.mode)
        names = [f"foot{i + 1}" for i in range(step.n_feet)] + (["tail"] if robot.tail_position is not None else [])
        per = {n: [] for n in names}
        balances = {n: [] for n in names}
        worst_step = []
        for rr in res:
            got = {} if rr is None else {nm[0]: float(rr.margin[j]) for j, nm in enumerate(rr.names)}
            for n in names:
                # None: the contact does not hold at this sample (nothing to lose).
                per[n].append(json_number(got[n]) if n in got else None)
                balances[n].append(bool(got[n] != -np.inf) if n in got else None)
            worst_step.append(None if rr is None else json_number(rr.worst_margin))
        step_doc = dict(
            incline_deg=cfg.experiment.incline_deg,
            stride_hz=g.stride_hz,
            t=np.asarray(step.t).tolist(),
            labels=list(step.labels),
            mode=mode.tolist(),
            removed_margin=per,
            balances=balances,
            worst=worst_step,
        )
    doc = dict(cases=cases, curves=curves, step=step_doc)

    def survives(label, kk):
        v = curves[label]["k"][str(kk)]["worst"]
        return intervals(inclines, [m is not None and m >= 0 for m in v])

    fields = {
        label: {
            f"n-{kk}": dict(
                survives_any_loss_deg=survives(label, kk),
                worst_at={
                    f"{x:g}": dict(
                        margin=curves[label]["k"][str(kk)]["worst"][int(np.argmin(np.abs(inclines - x)))],
                        removed=curves[label]["k"][str(kk)]["worst_removed"][int(np.argmin(np.abs(inclines - x)))],
                    )
                    for x in (0.0, 90.0, 135.0, 180.0)
                    if inclines[0] <= x <= inclines[-1]
                    and str(kk) in curves[label]["k"]
                    and curves[label]["k"][str(kk)]["worst"]
                },
            )
            for kk in k.k
        }
        for label in curves
    }
    step_summary = None
    if step_doc is not None:
        w = [m for m in step_doc["worst"] if m is not None]
        step_summary = dict(
            samples=len(step_doc["worst"]),
            samples_surviving_any_foot_loss=int(sum(m is not None and m >= 0 for m in step_doc["worst"])),
            # Samples where losing some foot leaves no force that balances the load are not in it.
            worst_finite_N=min(w) if w else None,
        )
    summary = summary_of(
        cfg,
        robots=fields,
        step=step_summary,
        highs_checked_subsets=checked,
        max_highs_difference_N=worst,
    )
    title = "Contact loss: the margin with k contacts removed (worst subset)"
    _write(out_dirs, "contingency", doc, "plot_contingency", title)
    return summary


def run_design_risk(cfg: Config, out_dirs):
    """The max-margin design (design.optimize, from StickyBot's geometry with its best 15 deg angles)
    against the design that maximizes the committed P(hold) (design.optimize_committed, from the
    max-margin one), with StickyBot itself: each checked by the committed probability, the adaptive
    one (Monte Carlo) and the exact margin, per incline."""
    import jax.numpy as jnp

    from gecko_jax.analyses import design as D
    from gecko_jax.analyses import risk
    from gecko_jax.model import scene as sc

    from .design_run import baseline

    r = cfg.experiment.design_risk
    space = dataclasses.replace(design_space(cfg), inclines_deg=tuple(float(x) for x in r.inclines_deg))
    sb_space, sb = baseline(cfg, space)
    ang, _, _ = D.grid_angles(sb_space, sb, 15.0)
    sb = dataclasses.replace(sb, angles=jnp.asarray(ang))
    mm, mm_log = D.optimize(
        space, sb, steps=r.margin_steps, learning_rate=cfg.experiment.design.learning_rate, log_every=r.margin_steps
    )
    pd, pd_log = D.optimize_committed(
        space, mm, r.spread, steps=r.steps, learning_rate=r.learning_rate, progress=cfg.solver.progress
    )

    def check(sp, design, name):
        robot, adh, angles = D.build(sp, design)
        inc = np.asarray(sp.inclines_deg)
        scene = to_numpy(sc.from_robot(robot, adh, inc, angles, lateral_internal=sp.lateral_internal))
        flat = sc.broadcast_flat(scene, (len(inc),))
        hp, scenes = [], []
        for i in range(len(inc)):
            one = to_numpy(sc.take(flat, i))
            p_std = risk.strength_std(one, r.spread * sp.f_max)
            hp.append(risk.hold_probability(one, p_std, samples=r.samples, seed=cfg.seed))
            scenes.append(_scene_dict(one, p_std))  # what every number of the design below is computed from
        log_p = np.asarray(D.committed_log_p(sp, design, r.spread))
        return dict(
            name=name,
            foot_positions=np.asarray(robot.foot_positions).tolist(),
            tail_position=None if robot.tail_position is None else np.asarray(robot.tail_position).tolist(),
            alpha_deg=float(adh.alpha_deg),
            foot_angles_deg=np.asarray(angles).tolist(),
            margin_lp=np.asarray(D.exact_margins(sp, design)).tolist(),
            log_p_committed=[json_number(x) for x in log_p],
            p_committed=np.exp(log_p).tolist(),
            p_adaptive=[float(np.asarray(h.p)) for h in hp],
            ci=[[float(np.asarray(h.ci_low)), float(np.asarray(h.ci_high))] for h in hp],
            constraint_violation=D.constraint_violation(sp, design),
            scenes=scenes,
        )

    designs = [check(sb_space, sb, cfg.robot.name), check(space, mm, "max_margin"), check(space, pd, "max_p_hold")]
    doc = dict(
        inclines_deg=list(space.inclines_deg),
        spread=r.spread,
        f_max_N=space.f_max,
        mass_kg=space.mass,
        mu=space.mu,
        lateral_internal=space.lateral_internal,
        samples=r.samples,
        seed=cfg.seed,
        designs=designs,
        log=dict(max_margin=mm_log, max_p_hold=pd_log),
    )

    def joint(d):
        return float(np.prod(d["p_committed"]))

    summary = summary_of(
        cfg,
        inclines_deg=list(space.inclines_deg),
        spread=r.spread,
        designs={
            d["name"]: dict(
                worst_margin_lp=float(min(d["margin_lp"])),
                p_committed=d["p_committed"],
                p_adaptive=d["p_adaptive"],
                p_committed_every_incline=joint(d),
            )
            for d in designs
        },
        statement=(
            f"Maximizing P(hold) ({r.spread:.0%} spread in F_max) instead of the margin: committed P(hold) at "
            f"every incline {joint(designs[2]):.3f} against {joint(designs[1]):.3f} (max margin) and "
            f"{joint(designs[0]):.3f} ({cfg.robot.name}); worst exact margin {min(designs[2]['margin_lp']):.3f} "
            f"against {min(designs[1]['margin_lp']):.3f} and {min(designs[0]['margin_lp']):.3f} N."
        ),
    )
    title = f"Designs for P(hold), F_max ~ N({space.f_max:g} N, {r.spread:.0%}) on every foot"
    _write(out_dirs, "design_risk", doc, "plot_design_risk", title)
    return summary


EXPERIMENTS = (
    Experiment("risk", run_risk, sections=("risk",)),
    Experiment("contingency", run_contingency, sections=("contingency", "gait")),
    Experiment("design_risk", run_design_risk, sections=("design_risk", "design")),
)
