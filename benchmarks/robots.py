"""The benchmarks' robots: StickyBot (Table I) or one shipped in ``configs/robot/<name>.yaml``.

A YAML robot goes through the sweeps' validated schema (``gecko_sweeps.schema.shipped_robot``),
so a benchmark runs the robot an experiment would.
"""

from __future__ import annotations

#: Robots with a tail that the benchmarks' dense LPs model (``throughput.py``'s scipy loop).
NAMES = ("stickybot", "hexapod")


def load(name: str):
    """The :class:`gecko_jax.Robot` called ``name`` (one of :data:`NAMES`)."""
    import gecko_jax as gj

    if name == "stickybot":
        return gj.stickybot()
    if name not in NAMES:
        raise ValueError(f"robot must be one of {', '.join(NAMES)}; got {name!r}")
    from gecko_sweeps.schema import shipped_robot

    return shipped_robot(name).robot()
