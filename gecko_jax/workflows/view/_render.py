"""A still picture of a :class:`~._geometry.Drawing` (matplotlib, headless): for the docs and for a
machine without a browser. The same drawing as the live view, seen from a fixed camera."""

from __future__ import annotations

import numpy as np

from ._geometry import Drawing


def render(
    drawing: Drawing,
    path: str,
    *,
    title: str = "",
    elev: float | None = None,
    azim: float | None = None,
    dpi: int = 130,
):
    """Write ``drawing`` to the image ``path`` (PNG by its suffix); gravity points down on the page.

    The camera looks from ``elev``, ``azim`` (deg, matplotlib's); by default from the side the
    contacts' mean surface normal faces, 25 deg above it.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

    W = drawing.world_from_body
    fig = plt.figure(figsize=(7.5, 6.0))
    ax = fig.add_subplot(111, projection="3d")
    pts = []
    for m in drawing.meshes:
        V = m.vertices @ W.T
        pts.append(V)
        ax.add_collection3d(
            Poly3DCollection(
                V[m.faces],
                facecolor=(*m.color, m.opacity),
                edgecolor=(*m.color, min(1.0, m.opacity + 0.2)),
                linewidths=0.2,
            )
        )
    for line in drawing.lines:
        P = line.points @ W.T
        if line.closed:
            P = np.vstack([P, P[:1]])
        pts.append(P)
        ax.add_collection3d(Line3DCollection([P], colors=[line.color], linewidths=1.5))
    for a in drawing.arrows:
        s, e = a.start @ W.T, a.end @ W.T
        pts.append(np.vstack([s, e]))
        d = e - s
        if np.linalg.norm(d) > 1e-9:
            ax.quiver(*s, *d, color=a.color, linewidth=2.0, arrow_length_ratio=0.25)
    for fr in drawing.frames:
        o = fr.position @ W.T
        ax.text(o[0], o[1], o[2], " " + fr.name.split("/")[-1], fontsize=7, color="0.15")
    P = np.vstack(pts)
    lo, hi = P.min(0), P.max(0)
    c, r = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo))
    ax.set(xlim=(c[0] - r, c[0] + r), ylim=(c[1] - r, c[1] + r), zlim=(c[2] - r, c[2] + r))
    ax.set_box_aspect((1, 1, 1))
    if azim is None or elev is None:
        n = np.mean([fr.rotation[:, 2] for fr in drawing.frames], axis=0) @ W.T
        horiz = float(np.hypot(n[0], n[1]))
        azim = float(np.rad2deg(np.arctan2(n[1], n[0]))) - 20.0 if horiz > 0.3 else -60.0 if azim is None else azim
        elev = 25.0 if horiz > 0.3 else 55.0 if elev is None else elev
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("up (m)")
    ax.tick_params(labelsize=7)
    ax.set_title(title, fontsize=10)
    fig.text(0.02, 0.02, "\n".join(drawing.text), fontsize=8, family="monospace", va="bottom")
    fig.text(
        0.98,
        0.02,
        "force arrows: red-yellow-green by each contact's least row distance",
        fontsize=7,
        ha="right",
        va="bottom",
        color="0.3",
    )
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
