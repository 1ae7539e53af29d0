"""Terrain (corner, pole, wall-to-ceiling, rough), exact support regions, capacities and the region design."""

from __future__ import annotations

import numpy as np

from ._common import _closed, _legend_grid, _save, matplotlib, plt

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
