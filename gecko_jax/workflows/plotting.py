"""Figures: the paper's Figs. 8-10 from sweep results, and a multirun comparison.

The only module that imports matplotlib (with the non-interactive Agg backend).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors  # noqa: E402
import matplotlib.lines  # noqa: E402
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = [
    "plot_orientation_map",
    "plot_fig10",
    "plot_comparison",
    "plot_fig11",
    "plot_tradeoff",
    "plot_grid",
    "plot_active_tail",
    "plot_head_down",
    "plot_support_region",
    "plot_passive_ankle",
    "plot_tail_study",
    "plot_preload",
    "plot_terrain_curves",
    "plot_terrain_pole",
    "plot_terrain_rough",
    "plot_terrain_overview",
    "plot_regions",
    "plot_capacity",
    "plot_design_region",
    "plot_actuation",
    "plot_posture",
    "plot_motor_sizing",
    "plot_risk",
    "plot_contingency",
    "plot_design_risk",
]


def _legend_grid(ax, fontsize=7, **legend):
    """The legend and the light grid that the line plots share."""
    ax.legend(fontsize=fontsize, **legend)
    ax.grid(alpha=0.3)


def _save(fig, path, dpi=150):
    """Write the figure to ``path`` and close it (pyplot holds every figure until it is closed)."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def plot_orientation_map(
    result,
    path,
    *,
    title,
    paper_value=None,
    band=2e-3,
    xlabel=r"rear foot angle $\phi_3 = -\phi_4$ (deg)",
    ylabel=r"front foot angle $\phi_2 = -\phi_1$ (deg)",
):
    """Heat map of margin (N) over front x rear foot angles, optimal band outlined.

    ``result``: dict with ``front_deg (F,)``, ``rear_deg (R,)``, ``margin (F, R)``.
    ``band``: points within this many N of the maximum are outlined as the
    optimal plateau/band.
    """
    f, r, m = result["front_deg"], result["rear_deg"], result["margin"]
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    vmax = float(np.max(m))
    lo = min(float(np.min(m)), -vmax)
    norm = matplotlib.colors.TwoSlopeNorm(vmin=lo, vcenter=0.0, vmax=vmax)
    mesh = ax.pcolormesh(r, f, m, shading="nearest", cmap="RdYlGn", norm=norm)
    cb = fig.colorbar(mesh, ax=ax)
    cb.set_label("stability margin (N)")
    ax.contour(r, f, m, levels=[0.0], colors="k", linewidths=0.8, linestyles="--")
    ax.contour(r, f, m, levels=[vmax - band], colors="navy", linewidths=1.6)
    i = np.unravel_index(np.argmax(m), m.shape)
    ax.plot(
        r[i[1]],
        f[i[0]],
        marker="*",
        color="navy",
        ms=12,
        ls="none",
        label=f"max {vmax:.3f} N at front {f[i[0]]:.0f}, rear {r[i[1]]:.0f} deg",
    )
    ax.plot([], [], color="navy", lw=1.6, label=f"optimal band (within {band * 1e3:.0f} mN)")
    ax.plot([], [], color="k", lw=0.8, ls="--", label="zero margin")
    if paper_value is not None:
        ax.plot([], [], ls="none", label=f"paper: ~{paper_value} N")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
    _save(fig, path)


def plot_fig10(cols, path, *, title="Fig. 10: margin vs incline (fore-aft internal forces only)", annotate=True):
    """Margin (N) vs incline for aligned/reversed rear feet, with and without the tail."""
    inc = cols["incline_deg"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    ax.plot(inc, cols["aligned"], color="C0", label="rear aligned (tail)")
    ax.plot(inc, cols["reversed"], color="C3", label="rear reversed (tail)")
    ax.plot(inc, cols["aligned_no_tail"], color="C0", ls="--", label="rear aligned (no tail)")
    ax.plot(inc, cols["reversed_no_tail"], color="C3", ls="--", label="rear reversed (no tail)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axvline(90.0, color="0.6", lw=0.8, ls=":")
    ax.axvline(110.0, color="0.6", lw=0.8, ls=":")
    if annotate:
        ax.annotate(
            "paper: clings at 110 deg\nwith rear reversed",
            xy=(110, 0),
            xytext=(115, 0.45),
            fontsize=8,
            arrowprops=dict(arrowstyle="->", lw=0.8),
        )
    ax.set_xlabel(r"incline $\theta$ (deg): 0 floor, 90 wall, 180 ceiling")
    ax.set_ylabel("stability margin (N)")
    ax.set_xlim(inc[0], inc[-1])
    ax.set_title(title)
    _legend_grid(ax, fontsize=8)
    _save(fig, path)


def plot_comparison(runs, path, *, column="aligned", title=None):
    """Overlay one Fig. 10 column from several runs. ``runs``: list of (label, cols)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for label, cols in runs:
        ax.plot(cols["incline_deg"], cols[column], label=label)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(r"incline $\theta$ (deg)")
    ax.set_ylabel("stability margin (N)")
    ax.set_title(title or f"multirun comparison: {column}")
    _legend_grid(ax, fontsize=8)
    _save(fig, path)


def plot_design(result, base_feet, base_tail, base_angles, path):
    """Top view of the optimized and StickyBot layouts (feet, foot T directions, tail) and margin per task."""
    fig, (ax, bx) = plt.subplots(
        1, 2, figsize=(11, 4.8), constrained_layout=True, gridspec_kw=dict(width_ratios=[1.0, 1.4])
    )
    feet = np.asarray(result["foot_positions"])
    angles = np.asarray(result["foot_angles_deg"])
    for label, fp, tp, ang, color in (
        ("optimized", feet, result["tail_position"], angles, "C3"),
        (result.get("baseline_name", "StickyBot"), base_feet, base_tail, base_angles, "C0"),
    ):
        ax.scatter(fp[:, 0], fp[:, 1], color=color, s=40, label=f"{label} feet", zorder=3)
        phi = np.deg2rad(ang[-1])  # arrows for the last (hardest) task
        ax.quiver(
            fp[:, 0],
            fp[:, 1],
            -0.05 * np.sin(phi),
            0.05 * np.cos(phi),
            color=color,
            angles="xy",
            scale_units="xy",
            scale=1.0,
            width=0.008,
            alpha=0.85,
        )
        if tp is not None:
            tp = np.asarray(tp)
            ax.scatter([tp[0]], [tp[1]], color=color, marker="s", s=40, label=f"{label} tail")
    ex, ey = result["constraints"]["envelope"]
    ax.add_patch(matplotlib.patches.Rectangle((-ex, -ey), 2 * ex, 2 * ey, fill=False, ls="--", color="0.5"))
    ax.set_aspect("equal")
    ax.set_xlabel("x, lateral (m)")
    ax.set_ylabel("y, fore-aft (m)")
    ax.set_title(f"top view; arrows: direction T at {result['inclines_deg'][-1]:.0f} deg", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    inc = np.asarray(result["inclines_deg"])
    bx.plot(inc, result["margin_lp"], "o-", color="C3", label=f"optimized (worst {result['worst_margin_lp']:.3f} N)")
    bx.plot(
        inc,
        result["baseline_margin_lp"],
        "s-",
        color="C0",
        label=f"StickyBot, best angles (worst {result['baseline_worst_margin_lp']:.3f} N)",
    )
    bx.plot(
        inc,
        result["random_search_margin_lp"],
        "^:",
        color="0.4",
        label=f"random search (worst {result['random_search_worst_margin_lp']:.3f} N)",
    )
    bx.axhline(0, color="k", lw=0.8)
    bx.set_xlabel("task incline (deg)")
    bx.set_ylabel("exact margin, HiGHS (N)")
    bx.set_title("margin per task")
    _legend_grid(bx)
    _save(fig, path)


def _poly(ax, xy, **kw):
    if len(xy):
        ax.fill(xy[:, 0], xy[:, 1], alpha=0.15, **kw)
        ax.plot(np.r_[xy[:, 0], xy[:1, 0]], np.r_[xy[:, 1], xy[:1, 1]], **kw)
        ax.text(
            xy[:, 0].mean(),
            xy[:, 1].max(),
            "capped for display",
            fontsize=6,
            ha="center",
            va="bottom",
            color=kw.get("color", "k"),
        )


def plot_limit_sections(data, sections, path, *, axis, title):
    """A cross-section (paper Fig. 4: tangential-normal; Fig. 5: lateral-normal) of data and surfaces.

    ``data``: ``(n, 2)`` failure forces near the slice, N; ``sections``: list of
    ``(label, polygon (k, 2), style dict)``.
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
    if len(data):
        ax.scatter(data[:, 0], data[:, 1], s=6, color="0.3", alpha=0.6, label="failure forces (synthetic)")
    for label, poly, style in sections:
        _poly(ax, poly, **style)
        ax.plot([], [], label=label, **style)
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("tangential force $F_T$ (N)" if axis == "L" else "lateral force $F_L$ (N)")
    ax.set_ylabel("normal force $F_N$ (N); < 0 is adhesion")
    ax.set_title(title, fontsize=10)
    _legend_grid(ax)
    _save(fig, path)


def plot_limit_3d(points, verts, path, *, title):
    """Half of the 3-D failure surface (F_L >= 0, as the paper's Fig. 6) over the fitted toe polytope."""
    from scipy.spatial import ConvexHull

    fig = plt.figure(figsize=(6.4, 5.2), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    half = points[points[:, 0] >= 0]
    ax.scatter(half[:, 0], half[:, 1], half[:, 2], s=4, c=half[:, 2], cmap="viridis", label="failure forces")
    hull = ConvexHull(verts)
    tri = [t for t in hull.simplices if np.all(verts[t, 0] >= -1e-9)]
    if tri:
        ax.plot_trisurf(verts[:, 0], verts[:, 1], verts[:, 2], triangles=np.array(tri), alpha=0.25, color="C3")
    xx, yy = np.meshgrid(
        np.linspace(0, max(1e-3, half[:, 0].max()), 2), np.linspace(half[:, 1].min(), half[:, 1].max(), 2)
    )
    ax.plot_surface(xx, yy, 0 * xx, alpha=0.1, color="k")
    ax.set_xlabel("$F_L$ (N)")
    ax.set_ylabel("$F_T$ (N)")
    ax.set_zlabel("$F_N$ (N)")
    ax.set_title(title, fontsize=10)
    _save(fig, path)


def _eq1_tn_section(adhesion, top):
    """Eq. 1's tangential-normal section (F_L = 0) as a polygon over (F_T, F_N), capped at F_N = top."""
    mu, ta, fmax = float(adhesion.mu), float(np.tan(np.deg2rad(float(adhesion.alpha_deg)))), float(adhesion.f_max)
    return np.array([[fmax, top], [fmax, -fmax * ta], [0.0, 0.0], [-mu * top, top]])


def plot_fig11(paths, adhesion, path, *, foot, title):
    """Fig. 11: one foot's (F_T, F_N) path through a step over Eq. 1's section; margin and effort in time.

    ``paths``: list of dicts with ``case`` ("quasi_static" | "dynamic"),
    ``strategy``, ``F_T (S,)``, ``F_N (S,)`` (N), ``labels`` (S strings),
    ``t (S,)`` s, ``margin (S,)`` N and ``effort (S,)`` N^2.
    """
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.8), constrained_layout=True)
    fts = np.concatenate([p["F_T"] for p in paths])
    fns = np.concatenate([p["F_N"] for p in paths])
    top = max(0.6, 1.3 * float(np.max(fns)))
    poly = _eq1_tn_section(adhesion, top)
    ax.fill(poly[:, 0], poly[:, 1], color="0.85", label=f"Eq. 1 section, alpha* = {float(adhesion.alpha_deg):g} deg")
    ax.plot(np.r_[poly[1:, 0]], np.r_[poly[1:, 1]], color="0.4", lw=1)
    ax.plot(poly[:2, 0], poly[:2, 1], color="0.4", lw=1)
    colors = {"max margin": "C0", "least effort": "C3"}
    for p in paths:
        dyn = p["case"] == "dynamic"
        style = dict(color=colors[p["strategy"]], lw=1.6 if dyn else 1.0, ls="-" if dyn else ":")
        ax.plot(p["F_T"], p["F_N"], marker=".", ms=3, label=f"{p['strategy']}, {p['case'].replace('_', '-')}", **style)
        bx.plot(p["t"], p["margin"], **style)
        if dyn:
            for i, lab in enumerate(p["labels"]):
                if lab:
                    ax.annotate(
                        lab,
                        (p["F_T"][i], p["F_N"][i]),
                        xytext=(5, 4),
                        textcoords="offset points",
                        fontsize=10,
                        fontweight="bold",
                        color=style["color"],
                    )
                    ax.plot(p["F_T"][i], p["F_N"][i], "o", color=style["color"], ms=5)
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlim(min(-0.5, float(fts.min()) - 0.2), float(adhesion.f_max) + 0.3)
    ax.set_ylim(min(-0.2, 1.3 * float(fns.min())), top)
    ax.set_xlabel(f"tangential force $F_T$ of foot {foot} (N)")
    ax.set_ylabel("normal force $F_N$ (N); < 0 is adhesion")
    ax.set_title("force path: A preload, B end of single stance, C opposite preload, D lift-off", fontsize=9)
    _legend_grid(ax, loc="upper left")
    cx = bx.twinx()
    for p in paths:
        dyn = p["case"] == "dynamic"
        cx.plot(
            p["t"],
            p["effort"],
            color=colors[p["strategy"]],
            lw=1.2 if dyn else 0.8,
            ls="--" if dyn else (0, (1, 3)),
            alpha=0.8,
        )
    ref = next(p for p in paths if p["case"] == "dynamic")
    for i, lab in enumerate(ref["labels"]):
        if lab:
            bx.axvline(ref["t"][i], color="0.6", lw=0.8, ls=":")
            bx.text(ref["t"][i], 1.0, lab, transform=bx.get_xaxis_transform(), ha="center", va="bottom", fontsize=9)
    bx.axhline(0, color="k", lw=0.6)
    bx.set_xlabel("time in the stride (s)")
    bx.set_ylabel("margin the forces hold (N), solid/dotted")
    cx.set_ylabel("actuator effort $\\sum F_L^2 + F_T^2$ (N$^2$), dashed")
    bx.plot([], [], color="C0", label="max margin")
    bx.plot([], [], color="C3", label="least effort")
    bx.plot([], [], color="k", lw=1.6, label="with inertia")
    bx.plot([], [], color="k", lw=1.0, ls=":", label="quasi-static")
    _legend_grid(bx, loc="lower left")
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


def plot_tradeoff(curves, path, *, title):
    """Least effort (N^2) against the margin floor (N), one curve per sample.

    ``curves``: dict name -> dict with ``floor``, ``effort`` (lists), ``max_margin`` (N)
    and ``max_margin_effort`` (N^2, the effort of the max-margin forces).
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.4), constrained_layout=True)
    for k, (name, c) in enumerate(curves.items()):
        color = f"C{k}"
        ax.plot(c["floor"], c["effort"], "-o", ms=3, color=color, label=f"{name}, t = {c['t']:.2f} s")
        ax.plot([c["max_margin"]], [c["max_margin_effort"]], "*", ms=11, color=color)
    ax.plot([], [], "*", color="k", ms=9, ls="none", label="max-margin forces")
    ax.set_xlabel("margin floor (N)")
    ax.set_ylabel("least actuator effort $\\sum F_L^2 + F_T^2$ (N$^2$)")
    ax.set_title(title, fontsize=10)
    _legend_grid(ax)
    _save(fig, path)


def plot_grid(coords, margin, path, *, labels, title):
    """A general grid: a line (1 axis), a heat map (2 axes), or a heat map of the max over the remaining axes."""
    names = list(coords)
    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    if len(names) == 1:
        x = coords[names[0]]
        ax.plot(x, margin, color="C0")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(labels[0])
        ax.set_ylabel("stability margin (N)")
        ax.grid(alpha=0.3)
    else:
        m = margin if len(names) == 2 else np.nanmax(margin, axis=tuple(range(2, margin.ndim)))
        y, x = coords[names[0]], coords[names[1]]
        vmax = max(float(np.nanmax(m)), 1e-9)
        norm = matplotlib.colors.TwoSlopeNorm(vmin=min(float(np.nanmin(m)), -vmax), vcenter=0.0, vmax=vmax)
        mesh = ax.pcolormesh(x, y, m, shading="nearest", cmap="RdYlGn", norm=norm)
        fig.colorbar(mesh, ax=ax).set_label(
            "stability margin (N)" + (" (max over " + ", ".join(names[2:]) + ")" if len(names) > 2 else "")
        )
        if len(x) > 1 and len(y) > 1 and np.nanmin(m) < 0 < np.nanmax(m):
            ax.contour(x, y, m, levels=[0.0], colors="k", linewidths=0.8, linestyles="--")
        ax.set_xlabel(labels[1])
        ax.set_ylabel(labels[0])
    ax.set_title(title, fontsize=9)
    _save(fig, path)


def plot_active_tail(cols, path, *, title):
    """Margin vs incline with the tail engaged, lifted, and chosen per incline (shaded where engaged)."""
    inc = cols["incline_deg"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for mode, c in (("aligned", "C0"), ("reversed", "C3")):
        ax.plot(inc, cols[f"{mode}_tail"], color=c, lw=0.8, ls=":", label=f"rear {mode}, tail engaged")
        ax.plot(inc, cols[f"{mode}_lifted"], color=c, lw=0.8, ls="--", label=f"rear {mode}, tail lifted")
        ax.plot(inc, cols[f"{mode}_active"], color=c, lw=1.8, label=f"rear {mode}, active tail")
    eng = cols["aligned_engaged"] > 0
    lo, hi = ax.get_ylim()
    ax.fill_between(inc, lo, hi, where=eng, color="C0", alpha=0.08, step="mid", label="tail engaged (aligned)")
    ax.set_ylim(lo, hi)
    _finish_incline_plot(fig, ax, path, title, r"incline $\theta$ (deg): 0 floor, 90 wall, 180 ceiling")


def _finish_incline_plot(fig, ax, path, title, xlabel):
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("stability margin (N)")
    ax.set_title(title, fontsize=9)
    _legend_grid(ax)
    _save(fig, path)


def plot_head_down(cols, path, *, title):
    """Margin vs incline over [-180, 180] for aligned, reversed and best rear feet, with the best rear angle."""
    inc = cols["incline_deg"]
    fig, (ax, bx) = plt.subplots(
        2, 1, figsize=(6.4, 6.0), sharex=True, constrained_layout=True, gridspec_kw=dict(height_ratios=[2, 1])
    )
    ax.plot(inc, cols["aligned"], color="C0", label="rear aligned (0)")
    ax.plot(inc, cols["reversed"], color="C3", label="rear reversed (180)")
    ax.plot(inc, cols["best"], color="k", lw=1.6, ls="--", label="rear at best angle")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axvline(0.0, color="0.6", lw=0.8, ls=":")
    ax.set_ylabel("stability margin (N)")
    _legend_grid(ax, fontsize=8)
    ax.set_title(title, fontsize=9)
    bx.plot(inc, cols["best_rear_deg"], ".", color="k", ms=3)
    bx.set_ylabel("best rear angle (deg)")
    bx.set_xlabel(r"incline $\theta$ (deg): < 0 head-down (gravity towards the head), 90 wall, 180 ceiling")
    bx.set_yticks([-180, -90, 0, 90, 180])
    bx.grid(alpha=0.3)
    _save(fig, path)


def plot_support_region(data, path, *, title):
    """One panel per incline: margin over COM offsets, the 0 and floor contours, feet and the support polygon."""
    incs = data["incline_deg"]
    dx, dy, m = data["com_dx"], data["com_dy"], data["margin"]
    fig, axes = plt.subplots(1, len(incs), figsize=(3.3 * len(incs), 4.2), constrained_layout=True, squeeze=False)
    vmax = max(float(np.nanmax(m)), 1e-9)
    norm = matplotlib.colors.TwoSlopeNorm(vmin=min(float(np.nanmin(m)), -vmax), vcenter=0.0, vmax=vmax)
    feet = data["foot_positions"]
    poly = np.vstack([data["support_polygon"], data["support_polygon"][:1]])
    for ax, inc, mk in zip(axes[0], incs, m, strict=False):
        mesh = ax.pcolormesh(dx, dy, mk.T, shading="nearest", cmap="RdYlGn", norm=norm)
        if np.nanmin(mk) < 0 < np.nanmax(mk):
            ax.contour(dx, dy, mk.T, levels=[0.0], colors="k", linewidths=1.2)
        if np.nanmin(mk) < data["floor"] < np.nanmax(mk):
            ax.contour(dx, dy, mk.T, levels=[float(data["floor"])], colors="navy", linewidths=1.2, linestyles="--")
        ax.plot(poly[:, 0], poly[:, 1], color="m", lw=1.2, ls="-.")
        ax.plot(feet[:, 0], feet[:, 1], "s", color="k", ms=4)
        if np.all(np.isfinite(data["tail_position"])):
            ax.plot(*data["tail_position"][:2], "^", color="k", ms=5)
        ax.set_aspect("equal")
        ax.set_title(f"incline {inc:g} deg", fontsize=9)
        ax.set_xlabel("COM x, lateral (m)")
    axes[0, 0].set_ylabel("COM y, fore-aft (m)")
    handles = [
        matplotlib.lines.Line2D([], [], color="k", lw=1.2, label="margin = 0"),
        matplotlib.lines.Line2D([], [], color="navy", lw=1.2, ls="--", label=f"margin = {float(data['floor']):g} N"),
        matplotlib.lines.Line2D([], [], color="m", lw=1.2, ls="-.", label="support polygon (the flat-ground answer)"),
        matplotlib.lines.Line2D([], [], marker="s", color="k", ms=4, ls="none", label="feet (tail: triangle)"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=7)
    fig.colorbar(mesh, ax=axes[0, -1]).set_label("stability margin (N)")
    fig.suptitle(title, fontsize=9)
    _save(fig, path)


def plot_passive_ankle(cols, rows, path, *, title):
    """Margin vs incline: fixed rear angle, optimal rear angle, and every passive-ankle fixed point found."""
    inc = cols["incline_deg"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    ax.plot(inc, cols["fixed"], color="C0", label="rear fixed (aligned)")
    ax.plot(inc, cols["optimal"], color="k", ls="--", label="rear at optimal angle")
    for lab, stable, kw in (
        ("passive fixed point, stable", True, dict(color="C2", mfc="C2")),
        ("passive fixed point, unstable", False, dict(color="C2", mfc="none")),
    ):
        xs = [r["incline_deg"] for r in rows for p in r["points"] if p["stable"] == stable]
        ys = [p["margin_N"] for r in rows for p in r["points"] if p["stable"] == stable]
        ax.plot(xs, ys, "o", ms=5, ls="none", label=lab, color=kw["color"], mfc=kw["mfc"])
    _finish_incline_plot(fig, ax, path, title, r"incline $\theta$ (deg)")


def plot_tail_study(cols, path, *, title):
    """Top: margin vs incline (tail as a margin row, as a support, no tail). Bottom: front-limb adhesion demand."""
    inc = cols["incline_deg"]
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True, constrained_layout=True)
    ax.plot(inc, cols["margin_tail_row"], color="C0", label="tail F_N >= 0 as a margin row (paper)")
    ax.plot(inc, cols["margin_tail_support"], color="C2", ls="--", label="tail as a support (hard row)")
    ax.plot(inc, cols["margin_no_tail"], color="C3", ls=":", lw=1.6, label="no tail")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("stability margin (N)")
    _legend_grid(ax)
    ax.set_title(title, fontsize=9)
    bx.plot(inc, cols["front_adhesion_tail"], color="C0", label="with tail (F_N >= 0)")
    bx.plot(inc, cols["front_adhesion_no_tail"], color="C3", ls=":", lw=1.6, label="no tail")
    bx.axhline(0.0, color="k", lw=0.8)
    bx.set_ylabel("least front-limb adhesion\nmax_i (-F_N,i) (N)")
    bx.set_xlabel(r"incline $\theta$ (deg): 0 floor, 90 wall, 180 ceiling")
    _legend_grid(bx)
    _save(fig, path)


def plot_preload(cols, path, *, title, best=None):
    """Smallest margin over the stride vs preload (quasi-static, dynamic) and alpha*(preload)."""
    P = cols["preload_N"]
    fig, (ax, bx) = plt.subplots(
        2, 1, figsize=(6.4, 6.0), sharex=True, constrained_layout=True, gridspec_kw=dict(height_ratios=[2, 1])
    )
    ax.plot(P, cols["min_margin_stride"], color="C0", marker=".", ms=3, label="quasi-static")
    if "min_margin_stride_dynamic" in cols:
        ax.plot(P, cols["min_margin_stride_dynamic"], color="C1", marker=".", ms=3, label="with inertia")
    if best is not None:
        ax.axvline(best, color="k", lw=0.8, ls="--", label=f"best preload {best:.3g} N (gradient)")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("smallest margin over the stride (N)")
    _legend_grid(ax)
    ax.set_title(title, fontsize=9)
    bx.plot(P, cols["alpha_deg"], color="k")
    bx.set_ylabel(r"$\alpha^*$ (deg)")
    bx.set_xlabel("preload at touchdown (N)")
    bx.grid(alpha=0.3)
    _save(fig, path)


_TERRAIN_STYLE = {
    "directional_adhesion": ("C0", "-"),
    "microspine": ("C3", "--"),
    "coulomb": ("C2", "-."),
    "unilateral": ("C4", ":"),
}


def _terrain_axes(ax, curves, key="series"):
    x = np.asarray(curves["x"], float)
    for label, v in curves[key].items():
        c, ls = _TERRAIN_STYLE.get(label, ("k", "-"))
        ax.plot(x, np.array(v, float), color=c, ls=ls, marker=".", ms=3, label=f"{label} feet")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(curves["xlabel"], fontsize=8)
    _legend_grid(ax)


def plot_terrain_curves(curves, path, *, title):
    """Margin (N) against one terrain parameter, one line per feet model."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    _terrain_axes(ax, curves)
    ax.set_ylabel("stability margin (N)")
    ax.set_title(title, fontsize=9)
    _save(fig, path)


def plot_terrain_pole(curves, path, *, title):
    """Pole: margin against the radius (left) and against the feet's angular spread (right)."""
    fig, axs = plt.subplots(1, 2, figsize=(9.6, 4.0), constrained_layout=True)
    for ax, key in zip(axs, ("radius", "spread"), strict=False):
        _terrain_axes(ax, curves[key])
    axs[0].set_ylabel("stability margin (N)")
    fig.suptitle(title, fontsize=9)
    _save(fig, path)


def plot_terrain_rough(curves, path, *, title):
    """Rough wall: median and 5th percentile of the margin, and the fraction that holds, against the cone angle."""
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True, constrained_layout=True)
    x = np.asarray(curves["x"], float)
    for label in curves["series"]:
        c, ls = _TERRAIN_STYLE.get(label, ("k", "-"))
        ax.plot(x, np.array(curves["series"][label], float), color=c, ls=ls, marker="o", ms=3, label=f"{label}: median")
        ax.plot(
            x,
            np.array(curves["p5"][label], float),
            color=c,
            ls=ls,
            lw=0.8,
            marker="v",
            ms=3,
            label=f"{label}: 5th percentile",
        )
        bx.plot(x, 100 * np.array(curves["fraction"][label], float), color=c, ls=ls, marker="o", ms=3, label=label)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("stability margin (N)")
    _legend_grid(ax)
    ax.set_title(title, fontsize=9)
    bx.set_ylabel("scenes that hold (%)")
    bx.set_xlabel(curves["xlabel"], fontsize=8)
    bx.grid(alpha=0.3)
    _save(fig, path)


def plot_terrain_overview(all_curves, path):
    """One panel per terrain experiment found in terrain.json's curves."""
    panels = []
    for name, c in all_curves.items():
        if "radius" in c:
            panels += [(f"{name}: radius", c["radius"]), (f"{name}: spread", c["spread"])]
        else:
            panels.append((name, c))
    n = max(1, len(panels))
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), constrained_layout=True, squeeze=False)
    for ax, (name, c) in zip(axs.ravel(), panels, strict=False):
        _terrain_axes(ax, c)
        ax.set_title(name + (" (median)" if "p5" in c else ""), fontsize=9)
        ax.set_ylabel("margin (N)", fontsize=8)
    for ax in axs.ravel()[len(panels) :]:
        ax.axis("off")
    _save(fig, path, dpi=130)


def _closed(poly):
    poly = np.asarray(poly, float).reshape(-1, 2)
    return np.vstack([poly, poly[:1]]) if len(poly) else poly


def plot_regions(panels, path, *, title):
    """One panel per case: the exact inner and outer polygons over the grid-based margin (where there is one)."""
    n = len(panels)
    cols = min(n, 4)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.4 * cols, 3.6 * rows), constrained_layout=True, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    for ax, p in zip(axes.ravel(), panels, strict=False):
        R, g = p["R"], p["grid"]
        if g is not None:
            m = g["margin"]
            vmax = max(float(np.nanmax(np.abs(m))), 1e-9)
            ax.pcolormesh(g["dx"], g["dy"], m.T, shading="nearest", cmap="RdYlGn", vmin=-vmax, vmax=vmax, alpha=0.8)
            if np.nanmin(m) < p["floor"] < np.nanmax(m):
                ax.contour(g["dx"], g["dy"], m.T, levels=[p["floor"]], colors="navy", linewidths=1.0, linestyles="--")
        outer, inner = _closed(R.outer), _closed(R.inner)
        if len(outer):
            ax.plot(outer[:, 0], outer[:, 1], color="k", lw=1.0, ls=":")
        if len(inner):
            ax.fill(inner[:, 0], inner[:, 1], color="C0", alpha=0.25)
            ax.plot(inner[:, 0], inner[:, 1], color="C0", lw=1.4)
        box = R.box
        ax.plot([box[0], box[1], box[1], box[0], box[0]], [box[2], box[2], box[3], box[3], box[2]], color="0.6", lw=0.6)
        pos = np.array([np.asarray(c.position, float) for c in p["scene"].contacts]) @ np.asarray(R.plane).T
        ax.plot(pos[:, 0], pos[:, 1], "s", color="k", ms=3)
        ax.set_aspect("equal")
        ax.set_title(
            f"{p['name']}: {R.area_inner * 1e4:.1f} cm$^2$" + (" (box-clipped)" if R.any_clipped else ""), fontsize=8
        )
        ax.set_xlabel("COM offset along e1 (m)", fontsize=7)
        ax.set_ylabel("COM offset along e2 (m)", fontsize=7)
        ax.tick_params(labelsize=7)
    handles = [
        matplotlib.patches.Patch(color="C0", alpha=0.4, label="inner polygon (certified: margin >= floor)"),
        matplotlib.lines.Line2D([], [], color="k", ls=":", label="outer polygon (certified: contains the region)"),
        matplotlib.lines.Line2D([], [], color="navy", ls="--", label="grid: smoothed margin = floor"),
        matplotlib.lines.Line2D([], [], color="0.6", label="box"),
        matplotlib.lines.Line2D([], [], marker="s", color="k", ms=3, ls="none", label="contacts"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=7)
    fig.suptitle(title, fontsize=9)
    _save(fig, path)


def plot_capacity(curves, path, *, title):
    """Three panels: the tool force against the swept angle, the payload and the acceleration against incline."""
    groups = [
        ("tool force into the wall (N)", [k for k in curves if k.startswith("tool_force")]),
        ("payload (kg)", [k for k in curves if k == "payload"]),
        ("up-slope acceleration (m/s$^2$)", [k for k in curves if k.startswith("acceleration")]),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(12.0, 3.8), constrained_layout=True)
    for ax, (ylabel, keys) in zip(axes, groups, strict=True):
        for key in keys:
            c = curves[key]
            y = np.array([np.nan if v is None else v for v in c["value"]], float)
            ax.plot(c["x"], y, marker="o", ms=3, label=key.replace("_", " "))
            ax.set_xlabel(c["x_name"])
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if keys:
            ax.legend(fontsize=7)
    fig.suptitle(title + " (a gap: unbounded up to the cap, or flagged)", fontsize=9)
    _save(fig, path)


def plot_design_region(data, path, *, title):
    """The two layouts' regions and feet (left) and the differentiable area through the Adam steps (right)."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.0, 4.2), constrained_layout=True)
    for key, color in (("stickybot", "C3"), ("optimized", "C0")):
        d = data[key]
        inner = _closed(d["inner"])
        if len(inner):
            ax.fill(inner[:, 0], inner[:, 1], color=color, alpha=0.2)
            ax.plot(inner[:, 0], inner[:, 1], color=color, lw=1.4, label=f"{key}: {d['area_inner'] * 1e4:.1f} cm$^2$")
        feet = np.asarray(d["feet"])
        ax.plot(feet[:, 0], feet[:, 1], "s", color=color, ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("COM x, lateral (m)")
    ax.set_ylabel("COM y, fore-aft (m)")
    ax.legend(fontsize=7)
    ax.set_title("regions (filled) and feet (squares)", fontsize=9)
    steps = [r["step"] for r in data["log"]]
    area = [r["area_m2"] * 1e4 for r in data["log"]]
    bx.plot(steps, area, color="C0")
    bx.set_xlabel("Adam step")
    bx.set_ylabel(f"outer area, {data['directions']} directions (cm$^2$)")
    bx.grid(alpha=0.3)
    fig.suptitle(title, fontsize=9)
    _save(fig, path)


def _vals(v):
    return np.array([np.nan if x is None else x for x in v], float)


def plot_actuation(curves, path, *, title):
    """Margin vs incline with torque rows (solid) and the paper's F_max model (dashed); the limiting joint below."""
    inc = np.asarray(curves["incline_deg"], float)
    fig, (ax, bx) = plt.subplots(
        2, 1, figsize=(7.0, 6.6), sharex=True, constrained_layout=True, gridspec_kw=dict(height_ratios=[2, 1.3])
    )
    labels = sorted(
        {j for k in ("aligned", "reversed") for j in curves[k]["limiting_joint"]}, key=lambda s: (s != "pads", s)
    )
    for k, (mode, c) in enumerate((("aligned", "C0"), ("reversed", "C3"))):
        cv = curves[mode]
        ax.plot(inc, _vals(cv["margin"]), color=c, lw=1.8, label=f"rear {mode}: torque-limited legs")
        ax.plot(
            inc,
            _vals(cv["paper_model"]),
            color=c,
            lw=1.0,
            ls="--",
            label=f"rear {mode}: F_max = {curves['f_max_paper']:g} N (paper)",
        )
        y = [labels.index(j) + (0.12 if k else -0.12) for j in cv["limiting_joint"]]
        bx.plot(inc, y, "s", ms=2.5, color=c, label=f"rear {mode}")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("stability margin (N)")
    _legend_grid(ax)
    ax.set_title(title, fontsize=9)
    bx.set_yticks(range(len(labels)), [s.replace("_", " ") for s in labels], fontsize=7)
    bx.set_ylabel("limiting joint\n(largest d margin / d tau_max)", fontsize=8)
    bx.set_xlabel(r"incline $\theta$ (deg): 0 floor, 90 wall, 180 ceiling")
    _legend_grid(bx)
    _save(fig, path)


def plot_posture(curves, path, *, title):
    """Margin vs body height per incline and rear setting; the joint angles of one leg below."""
    h = 1e3 * np.asarray(curves["height_m"], float)
    fig, (ax, bx) = plt.subplots(
        2, 1, figsize=(6.4, 6.0), sharex=True, constrained_layout=True, gridspec_kw=dict(height_ratios=[2, 1])
    )
    styles = {"aligned": "C0", "reversed": "C3"}
    keys = [k for k in curves if k.split("_")[0] in styles]
    incs = sorted({k.split("_", 1)[1] for k in keys}, key=float)
    for k in keys:
        mode, inc = k.split("_", 1)
        ls = ["-", "--", ":", "-."][incs.index(inc) % 4]
        ax.plot(h, _vals(curves[k]), color=styles[mode], ls=ls, label=f"rear {mode}, {inc} deg")
    ax.axvline(1e3 * curves["nominal_height_m"], color="0.5", lw=0.8, ls=":", label="nominal posture")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("stability margin (N)")
    _legend_grid(ax)
    ax.set_title(title, fontsize=9)
    joints = curves["joints"]
    first = list(joints)[:3]
    for name in first:
        bx.plot(h, np.rad2deg(joints[name]), label=name.replace("_", " "))
    bx.set_ylabel("joint angle (deg)")
    bx.set_xlabel("body height above the surface (mm)")
    _legend_grid(bx)
    _save(fig, path)


def plot_motor_sizing(data, path, *, title):
    """Torque limits per joint (URDF, gradient descent, HiGHS optimum) and d margin / d tau_max at the URDF's."""
    names = [n.replace("_", " ") for n in data["joint_names"]]
    x = np.arange(len(names))
    fig, (ax, bx, cx) = plt.subplots(3, 1, figsize=(8.0, 8.4), constrained_layout=True)
    for k, (key, lab) in enumerate(
        (
            ("tau_urdf", "URDF"),
            ("tau_gradient_descent", "gradient descent (certified)"),
            ("tau_highs_optimum", "HiGHS optimum"),
        )
    ):
        ax.bar(x + (k - 1) * 0.27, data[key], width=0.27, label=lab)
    ax.set_xticks(x, names, rotation=60, fontsize=7)
    ax.set_ylabel(r"$\tau_{max}$ (N m)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title, fontsize=9)
    G = np.asarray(data["dmargin_dtau_urdf"], float)
    for i, inc in enumerate(data["inclines_deg"]):
        bx.bar(x + (i - (len(G) - 1) / 2) * 0.8 / len(G), G[i], width=0.8 / len(G), label=f"{inc:g} deg")
    bx.set_xticks(x, names, rotation=60, fontsize=7)
    bx.set_ylabel("d margin / d tau_max\n(N per N m), URDF limits", fontsize=8)
    bx.legend(fontsize=7, ncol=3)
    bx.grid(alpha=0.3, axis="y")
    hist = data["history"]
    cx.plot([h["budget_kg"] * 1e3 for h in hist], label="motor mass (g)")
    cx.axhline(data["budget_highs_kg"] * 1e3, color="k", ls="--", lw=0.8, label="HiGHS optimum (g)")
    cx2 = cx.twinx()
    cx2.plot([h["worst_margin"] for h in hist], color="C3", label="worst smoothed margin (N)")
    cx2.axhline(data["floor"], color="C3", ls=":", lw=0.8)
    cx.set_xlabel("Adam step")
    cx.set_ylabel("motor mass (g)")
    cx2.set_ylabel("worst margin (N)", color="C3")
    _legend_grid(cx, loc="upper right")
    _save(fig, path)


def _nan(v):
    return np.array([np.nan if x is None else x for x in v], float)


def plot_risk(doc, path, *, title):
    """Three panels against the strength spread (sd / mean): P(hold) committed (lines) and adaptive
    (markers, Wilson interval); the chance-constrained margin at each eps; the safety factor on
    F_max for P(hold) >= 1 - eps (committed; Boole's bound dashed) over the stance's own reserve."""
    cv = doc["curves"]
    x = 100 * np.asarray(cv["spreads"], float)
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 4.0), constrained_layout=True)
    styles = ("-", "--", ":", "-.")
    for n, (inc, v) in enumerate(cv["inclines"].items()):
        color = f"C{n}"
        ci = np.asarray(v["ci"], float)
        p = np.asarray(v["p_adaptive"], float)
        axes[0].plot(x, v["p_committed"], color=color, label=f"{inc} deg, committed")
        axes[0].errorbar(
            x, p, yerr=np.maximum([p - ci[:, 0], ci[:, 1] - p], 0.0), fmt="o", ms=3, color=color, capsize=2
        )
        for k, (e, m) in enumerate(v["chance_margin_N"].items()):
            axes[1].plot(x, _nan(m), styles[k % 4], color=color, label=f"{inc} deg, eps = {float(e):.0%}")
        e0 = next(iter(v["safety_factor"]))
        axes[2].plot(x, _nan(v["safety_factor"][e0]), color=color, marker="o", ms=3, label=f"{inc} deg, needed")
        if v["deterministic_reserve"] is not None:
            axes[2].axhline(v["deterministic_reserve"], color=color, lw=0.8, ls=":", label=f"{inc} deg, reserve")
    e0 = next(iter(cv["safety_factor_boole"]))
    axes[2].plot(x, _nan(cv["safety_factor_boole"][e0]), "k--", lw=1, label="Boole bound")
    axes[0].set_ylabel("P(hold) (markers: adaptive, Monte Carlo)")
    axes[1].set_ylabel("chance-constrained margin (N)")
    axes[1].axhline(0.0, color="k", lw=0.8)
    axes[2].set_ylabel(f"safety factor on F_max for P(hold) >= {1 - float(e0):.0%}")
    for ax in axes:
        ax.set_xlabel("spread of F_max, sd / mean (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.suptitle(title, fontsize=9)
    _save(fig, path)


def plot_contingency(doc, path, *, title):
    """Per robot, the intact margin and the worst N-k margin against the incline (a gap: no force
    balances the load); and, if written, the step's margin with each holding foot removed through
    the cycle."""
    robots = list(doc["curves"])
    panels = len(robots) + (doc.get("step") is not None)
    fig, axes = plt.subplots(1, panels, figsize=(4.3 * panels, 3.9), constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, label in zip(axes, robots, strict=False):
        c = doc["curves"][label]
        x = c["inclines"]
        ax.plot(x, _nan(c["intact"]), "k-", lw=1.6, label="intact")
        for kk, v in c["k"].items():
            ax.plot(x, _nan(v["worst"]), marker="o", ms=3, label=f"N-{kk}, worst subset")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("incline (deg)")
        ax.set_ylabel("margin (N)")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    st = doc.get("step")
    if st is not None:
        ax = axes[-1]
        t = np.asarray(st["t"], float)
        for n, (name, m) in enumerate(st["removed_margin"].items()):
            ax.plot(t, _nan(m), marker=".", ms=3, color=f"C{n}", label=f"{name} lost")
            falls = np.array([b is False for b in st["balances"][name]])
            # Where no force balances the rest, the robot falls if this contact fails: crosses at 0.
            ax.plot(t[falls], np.zeros(falls.sum()) - 0.01 * n, "x", ms=3, color=f"C{n}")
        for i, lab in enumerate(st["labels"]):
            if lab:
                ax.axvline(t[i], color="0.7", lw=0.6)
                ax.text(t[i], ax.get_ylim()[1], lab, fontsize=7, va="top")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("time in the stride (s); x: losing it leaves no force that balances the load")
        ax.set_ylabel("N-1 margin (N)")
        ax.set_title(f"climbing step, {st['incline_deg']:g} deg, {st['stride_hz']:g} Hz", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    _save(fig, path)


def plot_design_risk(doc, path, *, title):
    """Left: the designs' feet (and tails); right: their committed (bars) and adaptive (markers, Wilson
    interval) P(hold) per incline, the exact worst margin in the legend."""
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10.5, 4.2), constrained_layout=True)
    designs = doc["designs"]
    inc = doc["inclines_deg"]
    width = 0.8 / len(designs)
    for n, d in enumerate(designs):
        color = f"C{n}"
        feet = np.asarray(d["foot_positions"])
        ms = 10 - 2.5 * n  # larger first: coincident feet stay visible
        ax.plot(feet[:, 0], feet[:, 1], "s", color=color, ms=ms, label=d["name"])
        if d["tail_position"] is not None:
            ax.plot(d["tail_position"][0], d["tail_position"][1], "^", color=color, ms=ms)
        x = np.arange(len(inc)) + (n - (len(designs) - 1) / 2) * width
        label = f"{d['name']} (worst margin {min(d['margin_lp']):.3f} N)"
        bx.bar(x, d["p_committed"], width, color=color, alpha=0.6, label=label)
        p = np.asarray(d["p_adaptive"])
        ci = np.asarray(d["ci"])
        bx.errorbar(x, p, yerr=np.maximum([p - ci[:, 0], ci[:, 1] - p], 0.0), fmt="o", ms=3, color=color, capsize=2)
    ax.set_aspect("equal")
    ax.set_xlim(-0.3, 0.3)
    ax.set_xlabel("x, lateral (m)")
    ax.set_ylabel("y, fore-aft (m)")
    ax.set_title("feet (squares) and tail (triangle)", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    bx.set_xticks(np.arange(len(inc)), [f"{x:g} deg" for x in inc])
    bx.set_ylabel("P(hold): committed (bars), adaptive (markers)")
    bx.set_ylim(0, 1.05)
    bx.legend(fontsize=7)
    bx.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=9)
    _save(fig, path)
