"""Experiment kinds 'tail_study' and 'preload': the paper's two physical claims in its own terms."""

from __future__ import annotations

import numpy as np

from .common import grid_points, intervals, summary_of, write_table_figure
from .registry import Experiment
from .schema import Config, gait_step_kwargs

TAIL_STUDY_COLUMNS = [
    "incline_deg",
    "margin_tail_row",
    "margin_tail_support",
    "margin_no_tail",
    "front_adhesion_tail",
    "front_adhesion_no_tail",
]
PRELOAD_COLUMNS = ["preload_N", "alpha_deg", "min_margin_stride", "min_margin_stride_dynamic"]
# The tables' format: every column to 9 significant digits, an infeasible point (NaN) empty.
_CSV_FORMAT = dict(first=".9g", rest=".9g", nan="")


def run_tail_study(cfg: Config, out_dirs):
    """Fig. 10's setting: margin with the tail as a margin row, as a support and without it, and the
    least adhesion the front feet must supply with and without the tail, against incline."""
    import gecko_jax as gj
    from gecko_jax.analyses import demand
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    ts = e.tail_study
    inc = grid_points(ts.inclines_deg)
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    lat = e.lateral_internal
    ang = np.broadcast_to(cfg.angle_map().angles(), (len(inc), robot.n_feet))
    exact = gj.BarrierSettings.exact()
    robots = dict(
        row=robot.replace(tail_formulation="row"),
        support=robot.replace(tail_formulation="support"),
        none=robot.replace(tail_position=None),
    )
    sols = {k: gj.solve_margin(r, adh, inc, ang, lateral_internal=lat, settings=exact) for k, r in robots.items()}
    y = np.asarray(robot.foot_positions, float)[:, 1]
    front = tuple(ts.front_feet) if ts.front_feet is not None else tuple(int(i) for i in np.nonzero(y > 0)[0])
    fa = {
        k: demand.front_adhesion(robots[r], adh, inc, ang, front=front, lateral_internal=lat, settings=exact)
        for k, r in (("tail", "support"), ("no_tail", "none"))
    }
    m = {k: np.asarray(s.margin, float) for k, s in sols.items()}
    cols = dict(incline_deg=inc, margin_tail_row=m["row"], margin_tail_support=m["support"], margin_no_tail=m["none"])
    infeasible_uncertified = 0
    for k, feas_key in (("tail", "support"), ("no_tail", "none")):
        v = np.asarray(fa[k].demand, float)
        # No forces satisfy every limit exactly where the margin of those limits is negative;
        # its upper bound < 0 certifies it. Anything else flagged is a solver failure, reported.
        infeasible = np.asarray(sols[feas_key].upper) < 0
        flagged = ~np.asarray(fa[k].solution.converged)
        infeasible_uncertified += int(np.sum(flagged & ~infeasible))
        cols[f"front_adhesion_{k}"] = np.where(infeasible, np.nan, v)

    # HiGHS (gecko_jax.solve.reference, built apart from the solver) at every incline and column.
    from gecko_jax.model import scene
    from gecko_jax.solve import reference

    worst = 0.0
    n_checked = 0
    for i, th in enumerate(inc):
        for key, r in robots.items():
            ref = reference.lp_solve(r, adh, th, ang[i], lateral_internal=lat, validate=False).margin
            ours = m[key][i]
            if np.isfinite(ref) and np.isfinite(ours):
                worst = max(worst, abs(ref - ours))
                n_checked += 1
        for k, r in (("tail", "support"), ("no_tail", "none")):
            if not np.isfinite(cols[f"front_adhesion_{k}"][i]):
                continue
            sc = demand.demand_scene(scene.from_robot(robots[r], adh, th, ang[i], lateral_internal=lat), front)
            ref = -reference.lp_scene(sc).margin
            worst = max(worst, abs(ref - cols[f"front_adhesion_{k}"][i]))
            n_checked += 1

    tol = 1e-6
    fa_t, fa_n = cols["front_adhesion_tail"], cols["front_adhesion_no_tail"]
    both = np.isfinite(fa_t) & np.isfinite(fa_n)
    reduces = both & (fa_t < fa_n - tol)
    red = np.where(both, fa_n - fa_t, np.nan)
    i90 = int(np.argmin(np.abs(inc - 90.0)))
    row_vs = m["row"] - m["none"]
    sup_vs = m["support"] - m["none"]
    only_tail = np.isfinite(fa_t) & ~np.isfinite(fa_n)
    summary = summary_of(
        cfg,
        front_feet=[f + 1 for f in front],
        tail_reduces_front_adhesion_deg=intervals(inc, reduces),
        max_front_adhesion_reduction_N=float(np.nanmax(red)) if np.any(both) else None,
        max_reduction_at_deg=float(inc[int(np.nanargmax(red))]) if np.any(both) else None,
        front_adhesion_at_90_N=dict(tail=float(fa_t[i90]), no_tail=float(fa_n[i90])),
        front_limbs_press_with_tail_deg=intervals(inc, np.isfinite(fa_t) & (fa_t <= 0)),
        front_limbs_press_without_tail_deg=intervals(inc, np.isfinite(fa_n) & (fa_n <= 0)),
        feasible_only_with_tail_deg=intervals(inc, only_tail),
        margin_row_minus_no_tail_N=dict(
            min=float(np.nanmin(row_vs)), max=float(np.nanmax(row_vs)), at_90=float(row_vs[i90])
        ),
        margin_support_minus_no_tail_N=dict(
            min=float(np.nanmin(sup_vs)), max=float(np.nanmax(sup_vs)), at_90=float(sup_vs[i90])
        ),
        tail_row_lowers_margin_deg=intervals(inc, row_vs < -tol),
        tail_support_raises_margin_deg=intervals(inc, sup_vs > tol),
        support_ge_row_everywhere=bool(np.all(m["support"] >= m["row"] - 1e-7)),
        clings_up_to_deg=dict(
            row=_last(inc, m["row"]), support=_last(inc, m["support"]), no_tail=_last(inc, m["none"])
        ),
        highs_checked=n_checked,
        max_abs_highs_minus_ours_N=worst,
        flagged_not_certified_infeasible=infeasible_uncertified,
        flagged_margins={k: int(np.sum(~np.asarray(s.converged))) for k, s in sols.items()},
    )
    hr = summary["tail_reduces_front_adhesion_deg"]
    summary["statement"] = (
        f"Front-limb adhesion (the paper's terms): with the tail pushing, the least adhesion the front feet must "
        f"supply is lower on {hr} deg, by up to {summary['max_front_adhesion_reduction_N']:.3f} N (at "
        f"{summary['max_reduction_at_deg']:g} deg); on the wall {fa_t[i90]:.3f} N with the tail vs {fa_n[i90]:.3f} N "
        f"without (negative: the front feet can press). Margin: as a margin row the tail changes the margin by "
        f"{summary['margin_row_minus_no_tail_N']['min']:+.3f} to {summary['margin_row_minus_no_tail_N']['max']:+.3f} N "
        f"({row_vs[i90]:+.3f} N at 90 deg); as a support by {summary['margin_support_minus_no_tail_N']['min']:+.3f} to "
        f"{summary['margin_support_minus_no_tail_N']['max']:+.3f} N ({sup_vs[i90]:+.3f} N at 90 deg)."
    )
    title = f"{e.name} ({cfg.robot.name}, alpha* = {cfg.adhesion.alpha_deg:g} deg, feet at 0 deg)"
    write_table_figure(out_dirs, e.name, TAIL_STUDY_COLUMNS, cols, plotting.plot_tail_study, title, _CSV_FORMAT)
    return summary


def _last(x, v):
    ok = np.isfinite(v) & (v > 0)
    return float(x[ok].max()) if np.any(ok) else None


def run_preload(cfg: Config, out_dirs):
    """The fig11 step with alpha* set by the preload at touchdown: the stride's smallest margin against
    preload, quasi-static and with inertia, and the best preload by the gradient's sign."""
    import jax
    import jax.numpy as jnp

    from gecko_jax.analyses import gait
    from gecko_jax.solve import reference
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    pc, g = e.preload, e.gait
    robot = cfg.robot.robot()
    model = pc.model(cfg.adhesion.mu, cfg.adhesion.f_max)
    lat = e.lateral_internal
    gs = gait.GaitSettings(t_final=g.t_final)
    kw = gait_step_kwargs(cfg, g.stride_hz, inertia=False)
    kw["preload"] = 1.0
    unit = dict(quasi_static=gait.trot_step(robot, **kw))
    if pc.dynamic:
        unit["dynamic"] = gait.trot_step(robot, **dict(kw, inertia=True))
    P = grid_points(pc.preloads)
    curves, flagged = {}, {}
    for key, st in unit.items():
        vals, fl = [], 0
        for x in P:
            v, sol = gait.preload_stride_margin(robot, model, st, float(x), lateral_internal=lat, settings=gs)
            fl += int(np.sum(~np.asarray(sol.converged)))
            # The margin the forces hold (within the gap bound of the exact LP), the stride's smallest.
            vals.append(float(np.min(np.asarray(sol.margin))) if np.all(np.asarray(sol.converged)) else np.nan)
        curves[key], flagged[key] = np.asarray(vals), fl
    cols = dict(preload_N=P, alpha_deg=np.asarray(model.alpha_deg(P), float), min_margin_stride=curves["quasi_static"])
    if "dynamic" in curves:
        cols["min_margin_stride_dynamic"] = curves["dynamic"]

    # The preload as a design variable: the gradient of the smallest (smoothed) margin.
    def value(st):
        return lambda x: gait.preload_stride_margin(robot, model, st, x, lateral_internal=lat, settings=gs)[0]

    best = {}
    for key, st in unit.items():
        f = value(st)
        df = jax.grad(f)
        i = int(np.nanargmax(curves[key]))
        lo, hi = float(P[max(i - 1, 0)]), float(P[min(i + 1, len(P) - 1)])
        # The smallest margin is a min over samples: concave pieces meeting at a kink. Bisection on
        # the derivative's sign finds the maximum whether it is smooth or a kink.
        for _ in range(pc.bisection_steps):
            mid = 0.5 * (lo + hi)
            if float(df(jnp.asarray(mid))) > 0:
                lo = mid
            else:
                hi = mid
        xb = 0.5 * (lo + hi)
        best[key] = dict(
            preload_N=xb,
            alpha_deg=float(model.alpha_deg(xb)),
            min_margin_N=float(f(jnp.asarray(xb))),
            grad_left=float(df(jnp.asarray(xb - 1e-3))),
            grad_right=float(df(jnp.asarray(xb + 1e-3))),
            grid_best_preload_N=float(P[i]),
            grid_best_min_margin_N=float(curves[key][i]),
        )

    # HiGHS re-solves the binding sample at a few preloads (and the best), quasi-static.
    st = unit["quasi_static"]
    picks = sorted(
        set(
            [float(P[j]) for j in np.linspace(0, len(P) - 1, max(pc.reference_checks, 1)).astype(int)]
            + [best["quasi_static"]["preload_N"]]
        )
    )
    worst, gap = 0.0, None
    for x in picks[: pc.reference_checks + 1]:
        _, sol = gait.preload_stride_margin(robot, model, st, x, lateral_internal=lat, settings=gs)
        k = int(np.argmin(np.asarray(sol.margin)))
        step_x = st.replace(preload=st.preload * x)
        limits = [model.at(float(v)) for v in np.asarray(gait.touchdown_preloads(step_x))]
        ref = reference.lp_step_margin(robot, limits, step_x, k, lateral_internal=lat)[0]
        # The returned forces hold sol.margin; the exact LP's optimum is above it by at most the gap bound.
        worst = max(worst, abs(float(ref - np.asarray(sol.margin)[k])))
        gap = float(np.asarray(sol.gap_bound)[k])
    i03 = int(np.argmin(np.abs(P - pc.preload_light)))
    qs = best["quasi_static"]
    summary = summary_of(
        cfg,
        stride_hz=g.stride_hz,
        speed_m_s=g.stride_hz * g.stride_length,
        preload_scale_N=model.preload_scale,
        best=best,
        flagged_samples=flagged,
        min_margin_at_light_preload_N=float(curves["quasi_static"][i03]),
        min_margin_at_max_preload_N=float(curves["quasi_static"][-1]),
        highs_checked=len(picks[: pc.reference_checks + 1]),
        max_abs_highs_minus_ours_N=worst,
        gap_bound_N=gap,
    )
    dyn = best.get("dynamic")
    summary["statement"] = (
        f"Preload trades push-off against adhesion: the stride's smallest margin (quasi-static) peaks at "
        f"{qs['preload_N']:.3f} N preload (alpha* {qs['alpha_deg']:.1f} deg, {qs['min_margin_N']:.3f} N), against "
        f"{summary['min_margin_at_light_preload_N']:.3f} N at {P[i03]:g} N and "
        f"{summary['min_margin_at_max_preload_N']:.3f} N at {P[-1]:g} N"
        + (
            f"; with inertia at {100 * g.stride_hz * g.stride_length:.0f} cm/s it peaks at {dyn['preload_N']:.3f} N "
            f"({dyn['min_margin_N']:.3f} N)."
            if dyn
            else "."
        )
    )
    title = (
        f"{e.name} ({cfg.robot.name}, {g.stride_hz:g} Hz stride): alpha*(P) "
        f"{model.alpha_light_deg:g} deg at {model.preload_light:g} N, "
        f"saturating at {model.alpha_full_deg:g} deg"
    )
    columns = [c for c in PRELOAD_COLUMNS if c in cols]
    write_table_figure(out_dirs, e.name, columns, cols, plotting.plot_preload, title, _CSV_FORMAT, best=qs["preload_N"])
    return summary


EXPERIMENTS = (
    Experiment("tail_study", run_tail_study, sections=("tail_study",), needs_tail=True),
    Experiment("preload", run_preload, sections=("gait", "preload")),
)
