"""Torque-limited legs: actuation, posture and motor sizing."""

from __future__ import annotations

import numpy as np

from ._common import _legend_grid, _save, _vals, plt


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
