"""Risk: random strength, contact loss and designs for survival."""

from __future__ import annotations

import numpy as np

from ._common import _save, _vals, plt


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
            axes[1].plot(x, _vals(m), styles[k % 4], color=color, label=f"{inc} deg, eps = {float(e):.0%}")
        e0 = next(iter(v["safety_factor"]))
        axes[2].plot(x, _vals(v["safety_factor"][e0]), color=color, marker="o", ms=3, label=f"{inc} deg, needed")
        if v["deterministic_reserve"] is not None:
            axes[2].axhline(v["deterministic_reserve"], color=color, lw=0.8, ls=":", label=f"{inc} deg, reserve")
    e0 = next(iter(cv["safety_factor_boole"]))
    axes[2].plot(x, _vals(cv["safety_factor_boole"][e0]), "k--", lw=1, label="Boole bound")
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
        ax.plot(x, _vals(c["intact"]), "k-", lw=1.6, label="intact")
        for kk, v in c["k"].items():
            ax.plot(x, _vals(v["worst"]), marker="o", ms=3, label=f"N-{kk}, worst subset")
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
            ax.plot(t, _vals(m), marker=".", ms=3, color=f"C{n}", label=f"{name} lost")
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
