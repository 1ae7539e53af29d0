"""The studies beside the paper: the active tail, head-down climbing, the support region, passive
ankles, the tail study and the preload."""

from __future__ import annotations

import numpy as np

from ._common import _finish_incline_plot, _legend_grid, _save, matplotlib, plt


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
