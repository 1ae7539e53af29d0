"""Pads: the load per area against pad area, pad feet against point feet, the gripper, tile loss."""

from __future__ import annotations

import numpy as np

from ._common import _save, _vals, plt

_STYLE = {"free": "C0", "elastic": "C1", "shared": "C2", "point": "k"}


def _scaling_panel(cv, ax):
    A = np.asarray(cv["area_cm2"], float)
    for m, ys in cv["stress_kpa"].items():
        y = _vals(ys)
        e = cv["exponent"].get(m)
        ax.loglog(A, y, "o-", color=_STYLE.get(m), ms=3, label=f"{m}" + ("" if e is None else f" A^{e:+.3f}"))
    if cv.get("elastic_band"):
        band = np.asarray(cv["elastic_band"], float)
        ax.fill_between(A[: len(band)], band[:, 0], band[:, 1], color=_STYLE["elastic"], alpha=0.2, lw=0)
    y0 = np.nanmax([_vals(v)[0] for v in cv["stress_kpa"].values()])
    for name, e in cv["hawkes"].items():
        ax.loglog(
            A,
            y0 * (A / A[0]) ** e,
            ":",
            color="0.5" if name == "tendon" else "0.2",
            lw=1,
            label=f"Hawkes 2015 {name} A^{e:g}",
        )
    ax.set_xlabel("pad area (cm$^2$)")
    ax.set_ylabel("largest shear per area (kPa)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6)


def plot_pad_scaling(cv, path, *, title):
    """The largest load per area against pad area, each load model, beside Hawkes et al.'s power laws."""
    fig, ax = plt.subplots(figsize=(6.0, 4.4), constrained_layout=True)
    _scaling_panel(cv, ax)
    ax.set_title(
        f"{title}: {cv['decades']:.1f} decades, tile {cv['tile_mm']:g} mm, stiffness log-sd {cv['stiffness_cv']:g}",
        fontsize=9,
    )
    _save(fig, path)


def _feet_panel(cv, ax, rear):
    inc = np.asarray(cv["inclines_deg"], float)
    for key, ys in cv["normalized"].items():
        model, r = key.rsplit("_", 1)
        if r != rear:
            continue
        ax.plot(inc, _vals(ys), color=_STYLE.get(model), ls="--" if model == "point" else "-", label=model)
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("incline (deg)")
    ax.set_ylabel("margin / element F_max")
    ax.set_title(f"rear {rear}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def plot_pad_feet(cv, path, *, title):
    """StickyBot's margin against incline with point feet and with pad feet (each load model), the margin
    over the element's F_max (a point foot's 3 N, a tile's share)."""
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0), constrained_layout=True, sharey=True)
    for ax, rear in zip(axes, ("aligned", "reversed"), strict=True):
        _feet_panel(cv, ax, rear)
    fig.suptitle(title)
    _save(fig, path)


def _gripper_panel(cv, ax, load="pull_out_N", ylabel="pull-out force (N)"):
    keys = list(cv["table"])
    vals = [cv["table"][k][load] for k in keys]
    x = np.arange(len(keys))
    ax.bar(x, [np.nan if v is None else v for v in vals], color=[_STYLE.get(k.split("_", 1)[1], "0.5") for k in keys])
    for xi, v in zip(x, vals, strict=True):
        if v is None:
            ax.text(xi, 0, "unbounded", rotation=90, ha="center", va="bottom", fontsize=6)
    ax.set_xticks(x, [k.replace("_", "\n") for k in keys], fontsize=6)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")


def plot_gripper(cv, path, *, title):
    """The gripper's largest pull-out force and moments, each tile type and load model."""
    loads = [
        ("pull_out_N", "pull-out (N)"),
        ("moment_x_Nm", "twist, normal axis (N m)"),
        ("moment_y_Nm", "moment, pull axis (N m)"),
        ("moment_z_Nm", "moment, edge axis (N m)"),
    ]
    fig, axes = plt.subplots(1, 4, figsize=(15.0, 3.8), constrained_layout=True)
    for ax, (k, lab) in zip(axes, loads, strict=True):
        _gripper_panel(cv, ax, k, lab)
    fig.suptitle(f"{title}: plate {cv['plate_mm']:g} mm, pads {cv['pad_m'][0] * 100:g} x {cv['pad_m'][1] * 100:g} cm")
    _save(fig, path)


def _bins(series):
    v = np.concatenate([_vals(x) for x in series])
    lo, hi = np.nanmin(v), np.nanmax(v)
    pad = 0.05 * max(hi - lo, 1e-3 * max(abs(hi), 1e-12))
    return np.linspace(lo - pad, hi + pad, 41)


def _loss_panel(cv, ax):
    bins = _bins(cv["kept"].values())
    for m, v in cv["kept"].items():
        ax.hist(_vals(v), bins=bins, alpha=0.6, color=_STYLE.get(m), label=m)
    ax.axvline(1.0 - cv["lost"] / cv["n_tiles"], color="k", ls=":", lw=1, label="tiles kept")
    ax.set_xlabel("capacity kept (of the intact pad's)")
    ax.set_ylabel("draws")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)


def plot_tile_loss(cv, path, *, title):
    """The capacity kept and the margin at a fixed load over random tile losses, elastic against shared."""
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0), constrained_layout=True)
    _loss_panel(cv, axes[0])
    bins = _bins(list(cv["margin"].values()) + [[i["margin_N"] for i in cv["intact"].values()]])
    for m, v in cv["margin"].items():
        axes[1].hist(_vals(v), bins=bins, alpha=0.6, color=_STYLE.get(m), label=m)
        axes[1].axvline(cv["intact"][m]["margin_N"], color=_STYLE.get(m), ls="--", lw=1)
    axes[1].set_xlabel("margin at the fixed load (N); dashed: intact")
    axes[1].legend(fontsize=7)
    axes[1].grid(alpha=0.3)
    fig.suptitle(f"{title}: {cv['lost']} of {cv['n_tiles']} tiles lost, {cv['draws']} draws")
    _save(fig, path)


def plot_pads_overview(curves, path):
    """``pads.png``: whatever of the four pad experiments the file holds, one panel each."""
    panels = [k for k in ("pad_scaling", "pads", "gripper", "tile_loss") if k in curves]
    fig, axes = plt.subplots(
        1, max(len(panels), 1), figsize=(4.6 * max(len(panels), 1), 4.0), constrained_layout=True, squeeze=False
    )
    for ax, k in zip(axes[0], panels, strict=False):
        if k == "pad_scaling":
            _scaling_panel(curves[k], ax)
        elif k == "pads":
            _feet_panel(curves[k], ax, "aligned")
        elif k == "gripper":
            _gripper_panel(curves[k], ax, "moment_x_Nm", "twist about the faces' normal (N m)")
        else:
            _loss_panel(curves[k], ax)
        ax.set_title(k + (": " + ax.get_title() if ax.get_title() else ""), fontsize=9)
    _save(fig, path)
