"""The paper's figures: Figs. 8-11 (orientation maps, margin against incline, the step), the
limit-surface sections, a general grid, a multirun comparison and the design study's layout."""

from __future__ import annotations

import numpy as np

from ._common import _legend_grid, _poly, _save, matplotlib, plt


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
