"""What every figure module shares: the Agg backend (set before pyplot is imported), saving, legends, polygons."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.colors  # noqa: E402
import matplotlib.lines  # noqa: E402
import matplotlib.patches  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _legend_grid(ax, fontsize=7, **legend):
    """The legend and the light grid that the line plots share."""
    ax.legend(fontsize=fontsize, **legend)
    ax.grid(alpha=0.3)


def _save(fig, path, dpi=150):
    """Write the figure to ``path`` and close it (pyplot holds every figure until it is closed)."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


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


def _closed(poly):
    poly = np.asarray(poly, float).reshape(-1, 2)
    return np.vstack([poly, poly[:1]]) if len(poly) else poly


def _vals(v):
    """A list with ``None`` for a missing value (JSON's null) as a float array with ``nan`` there."""
    return np.array([np.nan if x is None else x for x in v], float)


def _finish_incline_plot(fig, ax, path, title, xlabel):
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("stability margin (N)")
    ax.set_title(title, fontsize=9)
    _legend_grid(ax)
    _save(fig, path)
