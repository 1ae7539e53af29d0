"""Runners of the grid experiments: orientation maps (Figs. 8, 9), incline curves (Fig. 10) and the
general grid, and the grid helpers the studies share (``sweeps/studies_run.py``: an active tail,
head-down climbing, the robust support region, passive ankles)."""

from __future__ import annotations

import os

import numpy as np

from gecko_jax.workflows.sweeps import best_index, n_flagged

from .common import (
    axis_label,
    build,
    grid_coords,
    grid_of,
    store_path,
    stored_grid,
    summary_of,
    write_table_figure,
)
from .registry import Experiment
from .schema import Config, ConfigError

FIG10_COLUMNS = ["incline_deg", "aligned", "reversed", "aligned_no_tail", "reversed_no_tail"]


def _orientation_map(cfg: Config, out_dirs):
    from gecko_jax.workflows import plotting, sweeps

    robot, adh = build(cfg)
    e = cfg.experiment
    res = grid_of(cfg, e.axis_arrays(), stored=True)
    (ny, f), (nx, r) = grid_coords(res).items()
    m = res["margin"].values
    F, R = np.meshgrid(f, r, indexing="ij")
    grid_angles = cfg.angle_map().angles({ny: F, nx: R})
    # The exact LP over the whole grid (the solver's exact mode), and HiGHS
    # at the optimum plus random points as the independent check of both.
    exact, err = sweeps.check_against_lp(robot, adh, e.incline_deg, grid_angles, m, lateral_internal=e.lateral_internal)
    rng = np.random.default_rng(cfg.seed)
    i_max = best_index(m)  # mirrored poses tie: the first in grid order, not rounding, reports
    idx = [i_max] + [(rng.integers(len(f)), rng.integers(len(r))) for _ in range(e.check_points)]

    def pick(a):
        return np.array([a[i, j] for i, j in idx])

    highs, err_highs = sweeps.check_against_lp(
        robot,
        adh,
        e.incline_deg,
        np.stack([grid_angles[i, j] for i, j in idx]),
        pick(exact),
        lateral_internal=e.lateral_internal,
        method="highs",
    )
    band = m >= np.nanmax(m) - 2e-3
    summary = summary_of(
        cfg,
        axes=[ny, nx],
        paper_value_N=e.paper_value,
        paper_text=e.paper_text,
        ours_smoothed_max_N=float(np.nanmax(m)),
        ours_exact_at_argmax_N=float(highs[0]),
        exact_max_N=float(np.max(exact)),
        argmax_front_deg=float(f[i_max[0]]),
        argmax_rear_deg=float(r[i_max[1]]),
        band_points_within_2mN=int(band.sum()),
        grid_points=int(m.size),
        band_front_range_deg=[float(f[band.any(1)].min()), float(f[band.any(1)].max())],
        max_abs_smoothed_minus_exact_N=err,
        exact_over="every grid point (exact LP mode)",
        max_abs_exact_minus_highs_N=err_highs,
        checked_points=len(idx),
        gap_bound_N=res.attrs["gap_bound"],
        all_converged=bool(res["converged"].values.all()),
        flagged_points=n_flagged(res),
        incline_deg=e.incline_deg,
        alpha_deg=cfg.adhesion.alpha_deg,
        f_max_N=cfg.adhesion.f_max,
    )
    plot_in = dict(front_deg=f, rear_deg=r, margin=m)
    for d in out_dirs:

        def key(n):
            return f"{n}_deg" if n in cfg.angle_map().names else n

        np.savez(
            os.path.join(d, f"{e.name}.npz"), **{key(ny): f, key(nx): r}, margin=m, converged=res["converged"].values
        )
        title = f"{e.name}: margin on a {e.incline_deg:.0f} deg incline (alpha* = {cfg.adhesion.alpha_deg:g})"
        if cfg.robot.name != "stickybot":
            title = f"{cfg.robot.name}, " + title
        plotting.plot_orientation_map(
            plot_in,
            os.path.join(d, f"{e.name}.png"),
            title=title,
            paper_value=e.paper_value if cfg.robot.name == "stickybot" else None,
            xlabel=axis_label(cfg, nx),
            ylabel=axis_label(cfg, ny),
        )
    return summary


def incline_grid(cfg: Config, tails=(1, 0)):
    """The incline curves as one grid: ``incline_deg x rear {0 (aligned), 180 (reversed)} x tail``.

    Returns ``(grid result, columns dict)``; a robot without a tail gets its
    one curve per rear pose in both the tail and the no-tail columns.
    """
    e = cfg.experiment
    inc = e.axis_arrays()["incline_deg"]
    has_tail = cfg.robot.tail_position is not None
    tails = tails if has_tail else (0,)
    res = grid_of(cfg, {"incline_deg": inc, e.rear_dof: [0.0, 180.0], "tail": list(tails)}, stored=True)
    cols = {"incline_deg": inc}
    for ti, tail in enumerate(tails):
        for ri, mode in enumerate(("aligned", "reversed")):
            names = (mode + ("" if tail else "_no_tail"),) if has_tail else (mode, mode + "_no_tail")
            for name in names:
                cols[name] = res["margin"].values[:, ri, ti]
    cols["converged"] = res["converged"].values.all(axis=(1, 2))
    cols["n_flagged"] = n_flagged(res)
    return res, cols


def check_curves(cfg: Config, cols, names):
    """Exact LP (exact mode) at every incline of each curve, HiGHS at its maximum and random inclines."""
    from gecko_jax.workflows import sweeps

    robot, adh = build(cfg)
    e = cfg.experiment
    inc = cols["incline_deg"]
    am = cfg.angle_map()
    rng = np.random.default_rng(cfg.seed)
    errs, errs_highs = [], []
    for name in names:
        rear = 180.0 if name.startswith("reversed") else 0.0
        rb = robot.replace(tail_position=None) if name.endswith("_no_tail") else robot
        ang = am.angles({e.rear_dof: np.full(len(inc), rear)})
        exact, err = sweeps.check_against_lp(rb, adh, inc, ang, cols[name], lateral_internal=e.lateral_internal)
        k = np.concatenate([[np.nanargmax(cols[name])], rng.integers(0, len(inc), e.check_points // 4)])
        _, err_h = sweeps.check_against_lp(
            rb, adh, inc[k], ang[k], exact[k], lateral_internal=e.lateral_internal, method="highs"
        )
        errs.append(err)
        errs_highs.append(err_h)
    return float(max(errs)), float(max(errs_highs)), len(names) * (1 + e.check_points // 4)


def _incline_curves(cfg: Config, out_dirs):
    from gecko_jax.workflows import plotting

    e = cfg.experiment
    _, cols = incline_grid(cfg)
    inc = cols["incline_deg"]

    def at(name, deg):
        return float(np.interp(deg, inc, cols[name]))

    # Exact LP at every incline (exact mode); HiGHS at each curve's maximum
    # and random inclines as the independent check.
    err, err_highs, n_checked = check_curves(cfg, cols, FIG10_COLUMNS[1:])
    rev_pos = inc[cols["reversed"] > 0]
    al_pos = inc[cols["aligned"] > 0]
    summary = summary_of(
        cfg,
        paper_text=e.paper_text,
        margin_at_deg={str(d): {c: at(c, d) for c in FIG10_COLUMNS[1:]} for d in (0, 45, 90, 110, 135, 180)},
        claims=dict(
            reversed_beats_aligned_at_0=at("reversed", 0) > at("aligned", 0),
            aligned_beats_reversed_at_90=at("aligned", 90) > at("reversed", 90),
            aligned_negative_at_135=at("aligned", 135) < 0,
            reversed_positive_at_110=at("reversed", 110) > 0,
        ),
        aligned_clings_up_to_deg=float(al_pos.max()) if len(al_pos) else None,
        reversed_clings_up_to_deg=float(rev_pos[rev_pos <= 180].max()) if len(rev_pos) else None,
        tail_helps_anywhere=bool(
            np.any(cols["aligned"] > cols["aligned_no_tail"]) or np.any(cols["reversed"] > cols["reversed_no_tail"])
        ),
        max_abs_smoothed_minus_exact_N=err,
        exact_over="every incline of the four curves (exact LP mode)",
        max_abs_exact_minus_highs_N=err_highs,
        checked_points=n_checked,
        all_converged=bool(cols["converged"].all()),
        flagged_points=cols["n_flagged"],
        alpha_deg=cfg.adhesion.alpha_deg,
        f_max_N=cfg.adhesion.f_max,
    )
    title = f"{e.name}: margin vs incline, fore-aft internal forces (alpha* = {cfg.adhesion.alpha_deg:g})"
    if cfg.robot.name != "stickybot":
        title = f"{cfg.robot.name}, {title}"
    annotate = cfg.robot.name == "stickybot"
    write_table_figure(out_dirs, e.name, FIG10_COLUMNS, cols, plotting.plot_fig10, title, annotate=annotate)
    return summary


def lp_at(cfg: Config, values: dict) -> float:
    """HiGHS's exact margin (N) at one grid point, built independently of the grid's batching."""
    import gecko_jax as gj
    from gecko_jax.model.robot import shift_com

    e = cfg.experiment
    robot, adh = cfg.robot.robot(), cfg.adhesion.limit()
    if not values.get("tail", 1):
        robot = robot.replace(tail_position=None)
    moved = shift_com(robot, values.get("com_dx", 0.0), values.get("com_dy", 0.0))
    robot = gj.Robot(
        np.asarray(moved.foot_positions, float),
        float(values.get("mass", robot.mass)),
        None if robot.tail_position is None else np.asarray(moved.tail_position, float),
        robot.tail_formulation,
    )
    adh = adh.replace(**{k: float(values[k]) for k in ("mu", "alpha_deg", "f_max") if k in values})
    am = cfg.angle_map()
    ang = am.angles({k: v for k, v in values.items() if k in am.names})
    lat = bool(values.get("lateral_internal", e.lateral_internal))
    return float(gj.lp_margin(robot, adh, float(values.get("incline_deg", e.incline_deg)), ang, lateral_internal=lat))


def highs_at_points(cfg: Config, coords: dict, margin_at, arg, n: int, fixed=None) -> dict:
    """HiGHS at ``arg`` and ``n`` random grid points, as a summary's fields: ``max``, ``min`` of
    ``exact - smoothed`` (N) and the count checked.

    ``margin_at(index)`` reads the smoothed margin (``nan`` where flagged; those are skipped);
    it must satisfy ``0 <= exact - smoothed <= gap_bound``.
    """
    rng = np.random.default_rng(cfg.seed)
    idx = [tuple(arg)] + [tuple(int(rng.integers(0, len(v))) for v in coords.values()) for _ in range(n)]
    diffs = []
    for ix in idx:
        m = float(margin_at(ix))
        if not np.isfinite(m):
            continue
        values = dict(fixed or {}, **{k: float(v[i]) for (k, v), i in zip(coords.items(), ix, strict=False)})
        diffs.append(lp_at(cfg, values) - m)
    return dict(
        max_exact_minus_smoothed_N=float(max(diffs)),
        min_exact_minus_smoothed_N=float(min(diffs)),
        highs_checked=len(diffs),
    )


def check_points_lp(cfg: Config, res, n: int, fixed=None):
    """:func:`highs_at_points` for an in-memory grid result, from its argmax."""
    m = np.where(np.isfinite(res["margin"].values), res["margin"].values, -np.inf)
    arg = np.unravel_index(np.argmax(m), m.shape)
    return highs_at_points(cfg, grid_coords(res), lambda ix: res["margin"].values[ix], arg, n, fixed)


def _slabs(ds, var, rows):
    """``ds[var]`` in slabs of ``rows`` along the first axis: memory stays bounded for any grid."""
    n0 = ds.sizes[ds[var].dims[0]]
    for i in range(0, n0, rows):
        yield i, np.asarray(ds[var][i : i + rows].values)


def _general_grid(cfg: Config, out_dirs):
    from gecko_jax.workflows import plotting, store

    e = cfg.experiment
    axes = e.axis_arrays()
    # A store is read lazily, slab by slab below: the grid may not fit in memory.
    ds = store.open_dataset(stored_grid(cfg, axes)) if cfg.sweep.store else grid_of(cfg, axes)
    dims = list(ds["margin"].dims)
    shape = tuple(ds.sizes[d] for d in dims)
    rows = max(1, int(4_000_000 // max(1, int(np.prod(shape[1:])))))
    # Summary statistics and the plotted 2-D projection, slab by slab.
    best, arg, low, flagged = -np.inf, None, np.inf, 0
    proj = np.full(shape[:2] if len(shape) >= 2 else shape, -np.inf)
    for i, m in _slabs(ds, "margin", rows):
        mm = np.where(np.isfinite(m), m, -np.inf)
        if mm.max() > best:
            best, j = float(mm.max()), np.unravel_index(np.argmax(mm), mm.shape)
            arg = (i + j[0],) + tuple(j[1:])
        low = min(low, float(np.nanmin(m)) if np.isfinite(m).any() else low)
        flagged += int(np.sum(~np.isfinite(m)))
        proj[i : i + m.shape[0]] = mm if m.ndim <= 2 else mm.max(axis=tuple(range(2, m.ndim)))
    gap = float(ds.attrs["gap_bound"])
    coords = {d: np.asarray(ds[d].values) for d in dims}
    checks = highs_at_points(cfg, coords, lambda ix: ds["margin"][ix].values, arg, min(e.check_points, 50))
    summary = summary_of(
        cfg,
        axes=dims,
        shape=list(shape),
        points=int(np.prod(shape)),
        units={d: ds[d].attrs.get("units", "") for d in dims},
        max_margin_N=best,
        argmax={d: float(coords[d][k]) for d, k in zip(dims, arg, strict=False)},
        min_margin_N=low,
        gap_bound_N=gap,
        **checks,
        flagged_points=flagged,
        all_converged=flagged == 0,
        store=store_path(cfg) if cfg.sweep.store else None,
    )
    proj = np.where(np.isfinite(proj), proj, np.nan)
    for d in out_dirs:
        if np.prod(shape) <= 4_000_000:  # the whole grid as arrays too, where it is small enough
            np.savez(
                os.path.join(d, f"{e.name}.npz"),
                **coords,
                margin=ds["margin"].values,
                converged=ds["converged"].values,
                lower=ds["lower"].values,
                upper=ds["upper"].values,
                gap_bound=gap,
                axes=np.array(dims),
            )
        plotting.plot_grid(
            {k: coords[k] for k in dims[:2]} if len(dims) > 2 else coords,
            proj,
            os.path.join(d, f"{e.name}.png"),
            labels=[axis_label(cfg, k) for k in dims],
            title=f"{e.name} ({cfg.robot.name}): margin over {' x '.join(dims)}"
            + (f" (max over {', '.join(dims[2:])})" if len(dims) > 2 else ""),
        )
    return summary


def _some_axis(cfg: Config):
    if not cfg.experiment.axes:
        raise ConfigError("experiment.axes: a grid needs at least one axis")


def _two_axes(cfg: Config):
    e = cfg.experiment
    if len(e.axes) != 2:
        raise ConfigError(f"experiment.axes: an orientation map needs exactly 2 axes; got {list(e.axes)}")


def incline_axis(cfg: Config):
    e = cfg.experiment
    if list(e.axes) != ["incline_deg"]:
        raise ConfigError(f"experiment.axes: kind {e.kind!r} takes the one axis incline_deg; got {list(e.axes)}")


EXPERIMENTS = (
    Experiment("grid", _general_grid, grid=True, check=_some_axis),
    Experiment("orientation_map", _orientation_map, grid=True, check=_two_axes),
    Experiment("incline_curves", _incline_curves, grid=True, turns_rear=True, check=incline_axis),
)
