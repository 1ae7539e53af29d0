"""A moving body: feasible accelerations, transitions and turns (``motion.json``'s curves)."""

from __future__ import annotations

import numpy as np

from ._common import _save, _vals, plt


def _accel_panels(cv, ax_curve, ax_slice):
    x = np.asarray(cv["incline_deg"], float)
    ax_curve.plot(x, _vals(cv["up_slope"]), label="up-slope (m/s^2)")
    ax_curve.plot(x, _vals(cv["lateral"]), label="lateral (m/s^2)")
    ax_curve.plot(x, _vals(cv["yaw"]) / 10.0, label="yaw / 10 (rad/s^2)")
    ax_curve.axhline(0.0, color="k", lw=0.8)
    ax_curve.set_xlabel("incline (deg)")
    ax_curve.set_ylabel("largest acceleration at the floor")
    ax_curve.legend(fontsize=7)
    for n, sl in enumerate(cv["slices"]):
        for key, ls in (("inner", "-"), ("outer", ":")):
            P = np.asarray(sl[key], float)
            if len(P) >= 3:
                P = np.vstack([P, P[:1]])
                ax_slice.plot(
                    P[:, 0], P[:, 1], ls, color=f"C{n}", label=f"{sl['incline_deg']:g} deg" if key == "inner" else None
                )
    ax_slice.set_xlabel("up-slope acceleration (m/s^2)")
    ax_slice.set_ylabel("yaw acceleration (rad/s^2)")
    ax_slice.set_title("feasible (a_y, alpha_z): inner (solid), outer (dotted)", fontsize=8)
    ax_slice.legend(fontsize=7)


def _path_panel(ax, curve, label):
    s = np.asarray(curve["s"], float)
    ax.plot(
        s, _vals(curve["com_speed"]) if "com_speed" in curve else _vals(curve["sdot"]), label=f"{label}: fastest safe"
    )
    ax.set_xlabel("path parameter s")


def plot_accel(cv, path, *, title):
    """Largest up-slope, lateral and yaw accelerations against incline; the (a_y, alpha_z) slices."""
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0), constrained_layout=True)
    _accel_panels(cv, axes[0], axes[1])
    fig.suptitle(title)
    _save(fig, path)


def plot_transition(cv, path, *, title):
    """Each transition: the fastest safe COM speed along the path, and the margins it leaves, quasi-static
    and at the climbing step's 6 cm/s."""
    labels = [k for k in cv if k != "path"]
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0), constrained_layout=True)
    for n, k in enumerate(labels):
        c = cv[k]
        s = np.asarray(c["s"], float)
        axes[0].plot(
            s, _vals(c["com_speed"]), color=f"C{n}", label=f"{k} ({c['duration']:.2f} s)" if c["duration"] else k
        )
        axes[1].plot(s, _vals(c["margin"]), color=f"C{n}", label=f"{k}: fastest")
        axes[1].plot(s, _vals(c["quasi_static_margin"]), ":", color=f"C{n}", label=f"{k}: quasi-static")
        axes[1].plot(s, _vals(c["step_speed_margin"]), "--", color=f"C{n}", lw=0.8, label=f"{k}: 6 cm/s")
    axes[0].set_ylabel("COM speed (m/s)")
    axes[1].set_ylabel("margin (N)")
    for ax in axes:
        ax.set_xlabel("path parameter s (pitch 90 s deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    _save(fig, path)


def plot_yaw_turn(cv, path, *, title):
    """The turn's yaw-rate profile and the margin it leaves."""
    c = cv["wall"]
    s = np.asarray(c["s"], float) * float(c["turn_deg"])
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 4.0), constrained_layout=True)
    axes[0].plot(s, _vals(c["yaw_rate"]))
    axes[0].set_ylabel("yaw rate (rad/s)")
    axes[1].plot(s, _vals(c["margin"]), label="fastest")
    axes[1].plot(s, _vals(c["quasi_static_margin"]), ":", label="quasi-static")
    axes[1].set_ylabel("margin (N)")
    for ax in axes:
        ax.set_xlabel("yaw (deg)")
        ax.grid(alpha=0.3)
    axes[1].legend(fontsize=7)
    fig.suptitle(f"{title}: {c['duration']:.3f} s" if c["duration"] is not None else f"{title}: no safe profile")
    _save(fig, path)


def plot_motion_overview(curves, path):
    """``motion.png``: whatever of 'accel', 'transition' and 'yaw_turn' the file holds, one row."""
    panels = [k for k in ("accel", "transition", "yaw_turn") if k in curves]
    n = 2 * ("accel" in panels) + ("transition" in panels) + ("yaw_turn" in panels)
    fig, axes = plt.subplots(1, max(n, 1), figsize=(4.2 * max(n, 1), 3.8), constrained_layout=True, squeeze=False)
    axes = list(axes[0])
    if "accel" in curves:
        _accel_panels(curves["accel"], axes.pop(0), axes.pop(0))
    if "transition" in curves:
        ax = axes.pop(0)
        for n_, (k, c) in enumerate((k, c) for k, c in curves["transition"].items() if k != "path"):
            ax.plot(np.asarray(c["s"], float), _vals(c["com_speed"]), color=f"C{n_}", label=f"{k}")
        ax.set_xlabel("s (pitch 90 s deg)")
        ax.set_ylabel("fastest safe COM speed (m/s)")
        ax.legend(fontsize=7)
    if "yaw_turn" in curves:
        ax = axes.pop(0)
        c = curves["yaw_turn"]["wall"]
        ax.plot(np.asarray(c["s"], float) * float(c["turn_deg"]), _vals(c["yaw_rate"]))
        ax.set_xlabel("yaw (deg)")
        ax.set_ylabel("fastest safe yaw rate (rad/s)")
    for ax in fig.axes:
        ax.grid(alpha=0.3)
    _save(fig, path)
