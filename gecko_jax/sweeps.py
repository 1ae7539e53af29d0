"""Grid sweeps of the margin: chunked, with a progress bar, sharded over all JAX devices.

Library code only (no Hydra, no plotting): the entry points in ``sweeps/``
call these functions. Angles in degrees, margins in N.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from .reference import lp_margin
from .robot import stickybot_angles
from .solver import BarrierSettings, check_settings, solve_batch_unchecked
from .validation import check_limit, check_problem, check_robot, flatten_problem

__all__ = ["SweepResult", "evaluate", "fig8", "fig9", "fig10", "check_against_lp", "PAPER"]

#: The paper's reported values (model.md, "What the paper reports").
PAPER = {
    "fig8": {"value_N": 0.51, "text": "plateau of maximum margin ~0.51 N (vertical wall)"},
    "fig9": {"value_N": 0.1, "text": "optimum ~0.1 N on an inverted surface, feet in opposition"},
    "fig10": {"value_N": None, "text": "reversed wins on level ground, aligned on steep slopes, aligned fails "
              "on overhangs; reversed clings at theta = 110 (20 deg overhang)"},
}


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """Margins over a grid; every array has the grid's shape.

    ``margin`` is ``nan`` where ``converged`` is False; ``lower``/``upper``
    are the certified bracket on the exact margin at every point.
    """

    margin: np.ndarray
    converged: np.ndarray
    gap_bound: float
    lower: np.ndarray
    upper: np.ndarray

    @property
    def n_flagged(self) -> int:
        """Points whose solve did not converge (their margin is ``nan``)."""
        return int(np.sum(~self.converged))


@functools.lru_cache(maxsize=None)
def _compiled(lateral_internal, settings, dtype, n_devices):
    # jax.jit retraces by itself for a new robot structure (tail or not, feet count).
    def local(robot, A, p, inc, ang):
        sol = solve_batch_unchecked(robot, A, p, inc, ang, lateral_internal, settings, dtype)
        return sol.margin, sol.converged, sol.gap_bound, sol.lower, sol.upper

    if n_devices > 1:
        from jax.sharding import Mesh, PartitionSpec as P

        mesh = Mesh(np.array(jax.devices()[:n_devices]), ("batch",))
        local = jax.shard_map(
            local, mesh=mesh,
            in_specs=(P(), P(), P(), P("batch"), P("batch")), out_specs=(P("batch"),) * 5,
        )
    return jax.jit(local)


def evaluate(
    robot,
    adhesion,
    incline_deg,
    foot_angles_deg,
    *,
    lateral_internal: bool = True,
    settings: Optional[BarrierSettings] = None,
    dtype=jnp.float64,
    chunk_size: Optional[int] = None,
    progress: bool = True,
    devices: Optional[int] = None,
    desc: str = "margin",
) -> SweepResult:
    """Evaluate the smoothed margin over a broadcast grid, chunk by chunk.

    Every chunk has the same padded shape (one compilation), is split evenly
    over ``devices`` JAX devices (default: all of ``jax.devices()``), and
    advances a tqdm progress bar. Returns numpy arrays of the batch shape.
    """
    check_robot(robot, lateral_internal)
    check_limit(adhesion)
    check_problem(incline_deg, foot_angles_deg, robot.n_feet)
    dtype = jnp.dtype(dtype)
    settings = BarrierSettings.for_dtype(dtype) if settings is None else settings
    check_settings(settings, dtype)
    chunk = int(chunk_size or settings.chunk_size)
    n_dev = len(jax.devices()) if devices is None else int(devices)
    if not 1 <= n_dev <= len(jax.devices()):
        raise ValueError(f"devices must be in [1, {len(jax.devices())}]; got {devices}")
    chunk = -(-chunk // n_dev) * n_dev
    inc, ang, batch = flatten_problem(incline_deg, foot_angles_deg)
    total = inc.shape[0]
    fn = _compiled(bool(lateral_internal), settings, dtype, n_dev)
    A, p = adhesion.rows()
    out_m, out_lo, out_up = np.empty(total), np.empty(total), np.empty(total)
    out_c = np.empty(total, dtype=bool)
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        tqdm = None
    bar = tqdm(total=total, desc=desc, unit="pt", disable=not progress) if tqdm else None
    for start in range(0, total, chunk):
        stop = min(start + chunk, total)
        pad = chunk - (stop - start)
        ci = np.concatenate([inc[start:stop], np.repeat(inc[stop - 1 : stop], pad)])
        ca = np.concatenate([ang[start:stop], np.repeat(ang[stop - 1 : stop], pad, 0)])
        m, c, gap, lo, up = fn(robot, A, p, jnp.asarray(ci, dtype), jnp.asarray(ca, dtype))
        k = stop - start
        out_m[start:stop], out_c[start:stop] = np.asarray(m)[:k], np.asarray(c)[:k]
        out_lo[start:stop], out_up[start:stop] = np.asarray(lo)[:k], np.asarray(up)[:k]
        if bar is not None:
            bar.update(k)
            bar.set_postfix(flagged=int(np.sum(~out_c[:stop])), refresh=False)
    if bar is not None:
        bar.close()
    return SweepResult(out_m.reshape(batch), out_c.reshape(batch), float(np.asarray(gap)[0]),
                       out_lo.reshape(batch), out_up.reshape(batch))


def _grid(start, stop, step):
    count = int(round((stop - start) / step)) + 1
    return np.linspace(start, stop, count)


def fig8(robot, adhesion, front=(0.0, 90.0, 1.0), rear=(0.0, 180.0, 1.0), incline_deg=90.0, **kw):
    """Fig. 8: margin over front x rear foot angles on a wall. Returns dict of arrays."""
    f, r = _grid(*front), _grid(*rear)
    F, R = np.meshgrid(f, r, indexing="ij")
    res = evaluate(robot, adhesion, incline_deg, np.asarray(stickybot_angles(F, R)), desc="fig8", **kw)
    return dict(front_deg=f, rear_deg=r, margin=res.margin, converged=res.converged,
                gap_bound=res.gap_bound, incline_deg=incline_deg, n_flagged=res.n_flagged)


def fig9(robot, adhesion, front=(-180.0, 180.0, 2.0), rear=(-180.0, 180.0, 2.0), incline_deg=180.0, **kw):
    """Fig. 9: the same grid on an inverted surface."""
    return fig8(robot, adhesion, front, rear, incline_deg, **kw)


def fig10(robot, adhesion, inclines=(0.0, 180.0, 1.0), front_deg=0.0, **kw):
    """Fig. 10: margin vs incline, rear feet aligned (0) / reversed (180), fore-aft only; with and without tail."""
    inc = _grid(*inclines)
    kw = dict(kw, lateral_internal=False)
    cols = {"incline_deg": inc}
    conv = []
    no_tail = robot.replace(tail_position=None)
    for name, rb in (("", robot), ("_no_tail", no_tail)):
        for mode, rear in (("aligned", 0.0), ("reversed", 180.0)):
            ang = np.asarray(stickybot_angles(np.full_like(inc, front_deg), np.full_like(inc, rear)))
            res = evaluate(rb, adhesion, inc, ang, desc=f"fig10 {mode}{name}", **kw)
            cols[mode + name] = res.margin
            conv.append(res.converged)
    cols["converged"] = np.all(conv, axis=0)
    cols["n_flagged"] = int(np.sum(~np.stack(conv)))
    return cols


def check_against_lp(robot, adhesion, incline_deg, angles_deg, smoothed, *, lateral_internal=True, method="jax"):
    """Exact margins at given points and the max |smoothed - exact| there (over finite points).

    ``method="jax"``: the solver's exact LP mode (certified to 1e-7 N), with
    HiGHS for any point it flags; ``"highs"``: scipy's HiGHS at every point.
    """
    if method == "highs":
        exact = lp_margin(robot, adhesion, incline_deg, angles_deg, lateral_internal=lateral_internal)
    elif method == "jax":
        exact = np.asarray(evaluate(robot, adhesion, incline_deg, angles_deg, lateral_internal=lateral_internal,
                                    settings=BarrierSettings.exact(), progress=False).margin)
        bad = ~np.isfinite(exact)
        if bad.any():
            inc, ang, _ = flatten_problem(incline_deg, angles_deg)
            flat = exact.reshape(-1)
            flat[bad.reshape(-1)] = lp_margin(robot, adhesion, inc[bad.reshape(-1)], ang[bad.reshape(-1)],
                                              lateral_internal=lateral_internal)
            exact = flat.reshape(exact.shape)
    else:
        raise ValueError(f"method must be 'jax' or 'highs'; got {method!r}")
    return exact, float(np.nanmax(np.abs(np.asarray(smoothed) - exact)))
