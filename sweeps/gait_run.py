"""Experiment kind 'climbing_step' (Fig. 11): one trot stride, max margin vs least effort, inertia."""

from __future__ import annotations

import json
import os

import numpy as np

from .common import grid_points, write_csv
from .registry import Experiment
from .schema import Config, gait_step_kwargs

SPEED_COLUMNS = ["stride_hz", "min_margin_quasistatic", "min_margin_dynamic"]


def _zero_crossing(freq, margin):
    """First frequency (Hz) at which ``margin`` falls to 0, linearly interpolated; None if it never does."""
    below = np.nonzero(margin <= 0)[0]
    if not below.size:
        return None
    k = int(below[0])
    if k == 0:
        return float(freq[0])
    f0, f1, m0, m1 = freq[k - 1], freq[k], margin[k - 1], margin[k]
    return float(f0 + (f1 - f0) * m0 / (m0 - m1))


def _records(case, strategy, step, sol, robot, adh, lat, floor, max_margin):
    import jax

    from gecko_jax.analyses import gait

    sol = jax.tree_util.tree_map(np.asarray, sol)  # one transfer, not one per element
    out = []
    tail = None if robot.tail_position is None else np.asarray(robot.tail_position, float).tolist()
    att = step.attached()
    for i in range(step.n_samples):
        ff = np.where(att[i][:, None], np.asarray(sol.forces_foot[i]), 0.0)
        out.append(
            dict(
                case=case,
                strategy=strategy,
                t=float(step.t[i]),
                label=step.labels[i],
                incline_deg=float(step.incline_deg[i]),
                mass=float(robot.mass),
                com_accel=np.asarray(step.com_accel[i], float).tolist(),
                attached=att[i].tolist(),
                mode=[gait.MODE_NAMES[m] for m in np.asarray(step.mode[i])],
                release=np.asarray(step.release[i], float).tolist(),
                foot_positions=np.asarray(step.foot_positions[i], float).tolist(),
                tail_position=tail,
                foot_angles_deg=np.asarray(step.foot_angles_deg[i], float).tolist(),
                lateral_internal=bool(lat),
                mu=float(adh.mu),
                alpha_deg=float(adh.alpha_deg),
                f_max=float(adh.f_max),
                forces_foot=ff.tolist(),
                tail_force=float(sol.tail_force[i]),
                margin=float(sol.margin[i]),
                max_margin=float(max_margin[i]),
                effort=float(sol.effort[i]),
                floor=None if floor is None else float(floor[i]),
                converged=bool(sol.converged[i]),
            )
        )
    return out


def _effort_check(reference: str, errors: list, failed: int) -> dict:
    """Least effort against the QP ``reference``, as a summary's fields: the largest relative effort
    error and the samples compared (where ours converged), and the samples the reference failed."""
    return {
        f"max_rel_effort_minus_{reference}": max(errors) if errors else None,
        f"{reference}_checked": len(errors),
        f"{reference}_failed": failed,
    }


def run_climbing_step(cfg: Config, out_dirs):
    from gecko_jax.analyses import gait
    from gecko_jax.solve import reference as ref
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    g = e.gait
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    lat = e.lateral_internal
    settings = gait.GaitSettings(t_final=g.t_final)
    solve = dict(lateral_internal=lat, settings=settings)
    foot = int(g.pairs[0][0])

    # The stride at the configured speed, quasi-static and with the body's inertia.
    cases, records = {}, []
    for case, inertia in (("quasi_static", False), ("dynamic", True)):
        step = gait.trot_step(robot, **gait_step_kwargs(cfg, g.stride_hz, inertia))
        mm = gait.max_margin(robot, adh, step, **solve)
        held = np.asarray(mm.margin)
        # A constant floor where the sample can hold it, else a fraction of what it can hold.
        floor = np.where(np.isfinite(held), np.minimum(g.floor, g.floor_cap_fraction * held), g.floor)
        le = gait.least_effort(robot, adh, step, floor, **solve)
        cases[case] = dict(step=step, mm=mm, le=le, floor=floor)
        records += _records(case, "max_margin", step, mm, robot, adh, lat, None, held)
        records += _records(case, "least_effort", step, le, robot, adh, lat, floor, held)

    # Independent checks: HiGHS' LP (max margin) and QP (least effort) at every sample;
    # trust-constr, a second QP reference, at ``reference_checks`` random samples per case.
    rng = np.random.default_rng(cfg.seed)
    err_mm, err_qp, qp_failed, err_le, le_failed = [], [], 0, [], 0
    for c in cases.values():
        step, mm, le = c["step"], c["mm"], c["le"]
        exact = np.array(
            [ref.lp_step_margin(robot, adh, step, i, lateral_internal=lat)[0] for i in range(step.n_samples)]
        )
        c["exact"] = exact
        err_mm.append(float(np.max(np.abs(np.asarray(mm.margin) - exact))))
        for i in range(step.n_samples):
            eff, _, _ = ref.highs_qp_step_effort(robot, adh, step, i, float(c["floor"][i]), lateral_internal=lat)
            if not np.isfinite(eff):
                qp_failed += 1
            elif np.isfinite(le.effort[i]):  # a flagged sample of ours is counted in flagged_points
                err_qp.append(abs(float(le.effort[i]) - eff) / max(eff, 1e-12))
        for i in sorted(set(rng.integers(0, step.n_samples, g.reference_checks).tolist())):
            eff, _, _ = ref.qp_step_effort(robot, adh, step, i, float(c["floor"][i]), lateral_internal=lat)
            # A trust-constr result that violates a constraint is no reference: counted, not compared.
            if not np.isfinite(eff):
                le_failed += 1
            elif np.isfinite(le.effort[i]):
                err_le.append(abs(float(le.effort[i]) - eff) / max(eff, 1e-12))

    # The smallest margin over the stride against stride frequency. Quasi-static,
    # the poses at a phase of the stride do not depend on the frequency (the body's
    # travel scales with the period), so one stride gives every row.
    freqs = grid_points(g.speed_hz)

    def min_margin(f, inertia):
        return float(
            np.min(
                np.asarray(
                    gait.max_margin(
                        robot, adh, gait.trot_step(robot, **gait_step_kwargs(cfg, f, inertia)), **solve
                    ).margin
                )
            )
        )

    qs = min_margin(float(freqs[0]), False)
    dyn_steps = [gait.trot_step(robot, **gait_step_kwargs(cfg, f, True)) for f in freqs]
    dyn_sol = gait.max_margin(robot, adh, gait.concatenate(dyn_steps), **solve)
    speed = dict(
        quasi_static=np.full(len(freqs), qs), dynamic=np.min(np.asarray(dyn_sol.margin).reshape(len(freqs), -1), axis=1)
    )
    speed_flagged = int(np.sum(~np.asarray(dyn_sol.converged)))
    f_zero = _zero_crossing(freqs, speed["dynamic"])
    zero_where = "on the grid (linear interpolation)"
    if f_zero is None and np.all(np.isfinite(speed["dynamic"])):
        # Beyond the grid: double the frequency until the margin is negative, then bisect.
        lo, hi = float(freqs[-1]), 2.0 * float(freqs[-1])
        while min_margin(hi, True) > 0 and hi < 64 * float(freqs[-1]):
            lo, hi = hi, 2.0 * hi
        if min_margin(hi, True) <= 0:
            for _ in range(12):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if min_margin(mid, True) > 0 else (lo, mid)
            f_zero = 0.5 * (lo + hi)
            zero_where = f"beyond the grid, by bisection to {hi - lo:.1e} Hz"

    # The trade-off: least effort against the floor, at the named samples and mid load transfer.
    dyn = cases["dynamic"]
    st = dyn["step"]
    lab = {lab: i for i, lab in enumerate(st.labels) if lab}
    mid = int(
        np.argmin(
            np.abs(np.asarray(st.release)[:, int(g.pairs[1][0])] - 0.5)
            + 10 * (np.asarray(st.mode)[:, int(g.pairs[1][0])] != gait.RELEASE)
        )
    )
    trade_idx = {"A (preload)": lab["A"], "A-B (load transfer)": mid, "C (opposite preload)": lab["C"]}
    trade = {}
    for name, i in trade_idx.items():
        top = float(dyn["mm"].margin[i])
        floors = np.linspace(0.0, 0.995 * top, g.tradeoff_points)
        sol = gait.tradeoff(robot, adh, st.take([i]), floors, **solve)
        trade[name] = dict(
            sample=i,
            t=float(st.t[i]),
            floor=floors.tolist(),
            effort=np.asarray(sol.effort[0]).tolist(),
            max_margin=top,
            max_margin_effort=float(dyn["mm"].effort[i]),
        )

    # What the acceptance asks, measured.
    D = lab["D"]
    A = lab["A"]
    all_sols = [(c["step"], c[s]) for c in cases.values() for s in ("mm", "le")]
    eq_max = max(float(np.max(sol.eq_residual)) for _, sol in all_sols)
    le_vs_mm = max(float(np.max(np.asarray(c["le"].effort) - np.asarray(c["mm"].effort))) for c in cases.values())
    le_floor = min(float(np.min(np.asarray(c["le"].margin) - c["floor"])) for c in cases.values())
    gap = max(float(np.max(c["mm"].gap_bound)) for c in cases.values())
    gap_le = max(float(np.max(c["le"].gap_bound)) for c in cases.values())
    flagged = sum(int(np.sum(~np.asarray(sol.converged))) for _, sol in all_sols)
    summary = dict(
        figure=e.name,
        paper_text=(
            "Fig. 11: the front-left foot's force through one step on a vertical wall: preload (A), shear "
            "and adhesion rise (A-B), the opposite foot's preload raises the adhesion needed (C), the force "
            "returns to the origin and the foot detaches (D); at 6 cm/s and 0.5 Hz inertia disturbs B and D."
        ),
        foot_plotted=foot + 1,
        stride_hz=g.stride_hz,
        speed_m_s=g.stride_hz * g.stride_length,
        samples_per_case=int(st.n_samples),
        min_margin_N=dict(
            quasi_static=float(np.nanmin(cases["quasi_static"]["mm"].margin)),
            dynamic=float(np.nanmin(dyn["mm"].margin)),
        ),
        margin_at_N={case: {k: float(c["mm"].margin[lab[k]]) for k in "ABCD"} for case, c in cases.items()},
        effort_mean_N2={
            case: dict(max_margin=float(np.mean(c["mm"].effort)), least_effort=float(np.mean(c["le"].effort)))
            for case, c in cases.items()
        },
        foot_force_at_D_N=max(
            float(np.linalg.norm(c[s].forces_foot[D, foot])) for c in cases.values() for s in ("mm", "le")
        ),
        preload_error_at_A_N=max(
            float(abs(c[s].forces_foot[A, foot, 2] - g.preload)) for c in cases.values() for s in ("mm", "le")
        ),
        max_eq_residual_N=eq_max,
        max_abs_margin_minus_highs_N=max(err_mm),
        gap_bound_N=gap,
        highs_checked=2 * int(st.n_samples),
        **_effort_check("highs_qp", err_qp, qp_failed),
        **_effort_check("trust_constr", err_le, le_failed),
        gap_bound_effort_N2=gap_le,
        max_least_minus_max_margin_effort_N2=le_vs_mm,
        min_least_effort_margin_minus_floor_N=le_floor,
        zero_margin_stride_hz=f_zero,
        zero_margin_speed_m_s=None if f_zero is None else f_zero * g.stride_length,
        zero_margin_found=zero_where if f_zero is not None else "not below 64x the grid's top frequency",
        speed_flagged=speed_flagged,
        flagged_points=flagged,
        all_converged=flagged == 0,
        alpha_deg=cfg.adhesion.alpha_deg,
        f_max_N=cfg.adhesion.f_max,
        incline_deg=e.incline_deg,
    )
    doc = dict(
        robot=dict(
            foot_positions=np.asarray(robot.foot_positions).tolist(),
            mass=float(robot.mass),
            tail_position=None if robot.tail_position is None else np.asarray(robot.tail_position).tolist(),
        ),
        settings=dict(
            gait=dict(
                pairs=[list(p) for p in g.pairs],
                stride_hz=g.stride_hz,
                **g.stride(),
                release_cap=g.release_cap,
                floor=g.floor,
                floor_cap_fraction=g.floor_cap_fraction,
            ),
            solver=dict(t_final=settings.t_final, max_iter=settings.max_iter),
            lateral_internal=bool(lat),
            adhesion=dict(mu=cfg.adhesion.mu, alpha_deg=cfg.adhesion.alpha_deg, f_max=cfg.adhesion.f_max),
        ),
        samples=records,
        tradeoff=trade,
        speed=dict(
            stride_hz=freqs.tolist(),
            min_margin_quasistatic=speed["quasi_static"].tolist(),
            min_margin_dynamic=speed["dynamic"].tolist(),
            zero_margin_stride_hz=f_zero,
        ),
        summary=summary,
    )
    who = " (front left)" if robot.n_feet == 4 and foot == 1 else ""
    paths = []
    for case, c in cases.items():
        for s, name in (("mm", "max margin"), ("le", "least effort")):
            ff = np.asarray(c[s].forces_foot)[:, foot]
            paths.append(
                dict(
                    case=case,
                    strategy=name,
                    F_T=ff[:, 1],
                    F_N=ff[:, 2],
                    labels=c["step"].labels,
                    t=np.asarray(c["step"].t),
                    margin=np.asarray(c[s].margin),
                    effort=np.asarray(c[s].effort),
                )
            )
    speed_cols = dict(zip(SPEED_COLUMNS, (freqs, speed["quasi_static"], speed["dynamic"]), strict=True))
    for d in out_dirs:
        with open(os.path.join(d, f"{e.name}.json"), "w") as fh:
            json.dump(doc, fh, indent=1)
        write_csv(os.path.join(d, f"{e.name}_speed.csv"), SPEED_COLUMNS, speed_cols, first=".4g")
        plotting.plot_fig11(
            paths,
            adh,
            os.path.join(d, f"{e.name}.png"),
            foot=foot + 1,
            title=f"{e.name}: foot {foot + 1}{who} through one stride, {g.stride_hz:g} Hz, "
            f"{100 * g.stride_hz * g.stride_length:.0f} cm/s, alpha* = {cfg.adhesion.alpha_deg:g}",
        )
        plotting.plot_tradeoff(
            trade,
            os.path.join(d, f"{e.name}_tradeoff.png"),
            title=f"{e.name}: least actuator effort vs margin floor ({g.stride_hz:g} Hz, with inertia)",
        )
    return summary


EXPERIMENTS = (Experiment("climbing_step", run_climbing_step, sections=("gait",)),)
