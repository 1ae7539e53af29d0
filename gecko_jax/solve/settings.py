"""What is computed and how it runs, apart: :class:`BarrierSettings` (the value asked for, its
tolerances and the algorithm that finds it) and :class:`Schedule` (how a batch is cut into loops and
started: the same values certified either way); the exact LP's methods, dtype and precision."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

#: The exact LP's solvers (:attr:`BarrierSettings.method`).
METHODS = ("interior", "simplex")


#: The problem forms (:attr:`BarrierSettings.form`).
FORMS = ("auto", "nullspace", "block")


#: float32's default iteration cap (:meth:`BarrierSettings.for_dtype`); float64's is 40.
FLOAT32_MAX_ITER = 80


@dataclasses.dataclass(frozen=True)
class BarrierSettings:
    """What the margin solve computes, and by which algorithm (hashable; never traced). How a
    batch of solves runs (loops, warm starts, the pool) is a :class:`Schedule`.

    Attributes:
        t_final: barrier parameter of the returned point, 1/N; the smoothing
            bias is at most ``m / t_final`` N (the gap bound). ``math.inf``
            asks for the exact LP margin (:meth:`exact`).
        max_iter: iteration cap; a point not stopped by then is flagged
            (:meth:`for_dtype`: 40 in float64, 80 in float32).
        decrement_tol: smoothed mode: the barrier Newton decrement
            (dimensionless) at the returned point above which it is flagged;
            ``None`` picks by dtype (1e-3 float64; 0.25 float32, whose
            rounding floor it is on heavy robots). The margin's accuracy is
            certified by the bracket; the decrement guards the implicit
            gradient, which assumes the barrier optimum.
        bracket_tol: N. Smoothed mode: largest ``upper - margin`` accepted
            (so ``d* - bracket_tol <= margin <= d*`` is certified); ``None``
            is ``1.125 m / t_final`` in float64 and ``2 m / t_final`` in
            float32 (the exact barrier optimum has ``upper - margin = m /
            t_final``; the rest is headroom for a point centred only to the
            decrement tolerance, or in float32 to its rounding floor) plus a
            rounding allowance. Exact mode: largest ``upper - lower``;
            ``None`` is 1e-7 N plus the allowance. Exact mode needs float64:
            in float32 the LP's own conditioning leaves its last digits to
            rounding.
        method: the exact LP's solver. ``"interior"`` (default): the interior
            point, driven to the LP optimum. ``"simplex"``: a batched primal
            simplex (``gecko_jax.solve._simplex``), exact mode only, for structures
            whose rows are all margin rows (a hard row raises); its vertex is the
            optimum to rounding, faster than the interior point on small
            structures (docs/solver.md, "The simplex"), in its
            own small chunks (:func:`chunk_points`); a point that does not reach
            the optimum within ``K + max_iter`` pivots (``K`` unknowns; a
            degenerate vertex can cycle) is flagged. No pool (:attr:`Schedule.refill`). Its
            forces are the vertex's: one optimal distribution where the optimum
            is a face (the interior point's lie inside that face).
        form: how the interior point stores the LP (the same iterates in exact
            arithmetic, the same certificate). ``"nullspace"``: in coordinates of
            the equilibrium's nullspace, one dense Cholesky of ``K x K`` a point
            and iteration (``K`` about ``3n - 5`` for ``n`` contacts: ``O(n^3)``),
            fastest on few contacts. ``"block"``: the contact forces themselves,
            equilibrium as constraints, the Newton system solved contact by contact
            (``gecko_jax.solve._block``: ``O(n)``), fastest on many. In exact mode the block
            form stops at a barrier point and crosses over to its vertex
            (``gecko_jax.solve._crossover``: solved contact by contact, ``O(n)``), every row
            a margin row; points it does not certify are re-solved by the simplex.
            ``"auto"`` (default): ``"block"`` in smoothed float64 from
            :data:`gecko_jax.solve.BLOCK_CONTACTS` contacts on, else ``"nullspace"`` (float32's
            Newton steps are steadier in the nullspace form). ``"auto"`` keeps the exact LP, the
            load LPs and the pool (:attr:`Schedule.refill`) in the nullspace form: with
            ``form="block"`` the pool is not used.
    """

    t_final: float = 2.0e4
    max_iter: int = 40
    decrement_tol: float | None = None
    bracket_tol: float | None = None
    method: str = "interior"
    form: str = "auto"

    def __post_init__(self):
        if not (self.t_final > 0):
            raise ValueError(f"BarrierSettings.t_final must be > 0 (1/N) or math.inf (exact LP); got {self.t_final}")
        v = self.max_iter
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"BarrierSettings.max_iter must be an integer >= 1; got {v!r}")
        for name in ("decrement_tol", "bracket_tol"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"BarrierSettings.{name} must be > 0 or None; got {v}")
        if self.method not in METHODS:
            raise ValueError(f"BarrierSettings.method must be one of {METHODS}; got {self.method!r}")
        if self.method == "simplex" and not self.is_exact:
            raise ValueError(
                "BarrierSettings.method 'simplex' solves the exact LP: it needs t_final = inf "
                f"(BarrierSettings.exact(method='simplex')); got t_final {self.t_final}"
            )
        if self.form not in FORMS:
            raise ValueError(f"BarrierSettings.form must be one of {FORMS}; got {self.form!r}")
        if self.is_exact and self.form == "block" and self.method == "simplex":
            raise ValueError(
                "BarrierSettings.form 'block' in exact mode is its own method (a barrier point, then a "
                "crossover to its vertex); got method 'simplex'. Accepted: method 'interior' with form "
                "'block', or method 'simplex' with form 'auto' or 'nullspace'"
            )

    @classmethod
    def for_dtype(cls, dtype) -> BarrierSettings:
        """Defaults: float64 smooths at ``t_final = 2e4`` (gap m/2e4 N) in at most
        40 iterations; float32 at ``t_final = 5e3``, where its Newton systems stay
        well conditioned, in at most 80: on heavy robots (forces of 100-300 N
        against slacks of ~1e-3 N) its full Newton steps near the barrier point
        are accurate to only a few ulps of the force scale and cut the decrement
        linearly, not quadratically (docs/solver.md, "Mixed precision")."""
        if jnp.dtype(dtype) == jnp.float64:
            return cls()
        return cls(t_final=5.0e3, max_iter=FLOAT32_MAX_ITER)

    @classmethod
    def fast(cls) -> BarrierSettings:
        """A 5x coarser gap bound (m / 4e3 N): fewer iterations on big grids."""
        return cls(t_final=4.0e3)

    @classmethod
    def exact(cls, **kw) -> BarrierSettings:
        """The exact LP margin d* (``t_final = inf``), certified to ``bracket_tol``."""
        return cls(t_final=math.inf, **kw)

    @property
    def is_exact(self) -> bool:
        return math.isinf(self.t_final)

    @property
    def mu_target(self) -> float:
        return 0.0 if self.is_exact else 1.0 / self.t_final

    def tolerance(self, dtype) -> float:
        """The decrement tolerance used for ``converged`` (smoothed mode)."""
        if self.decrement_tol is not None:
            return float(self.decrement_tol)
        return 1e-3 if jnp.dtype(dtype) == jnp.float64 else 0.25


@dataclasses.dataclass(frozen=True)
class Schedule:
    """How a batch of margin solves runs, never what it computes (hashable; never traced): every
    point is certified by the same test whatever the schedule.

    Attributes:
        loop_points: points solved together (one ``while_loop``); bounds
            memory and keeps each pass over the loop's points in cache. ``None``
            (default) sizes it by the problem (:func:`gecko_jax.solve.chunk_points`): on CPU
            the loop's row matrix within :data:`gecko_jax.solve.CHUNK_ELEMENTS`, the batch
            cut into equal loops.
        warm_start: ``False`` (default): every point starts cold. ``True``:
            the batch is solved along its last axis, each point started
            from its predecessor's barrier point on that axis (continuation;
            the other axes side by side, in loops sized as ``loop_points =
            None`` would size them). It pays where the last axis is a fine
            grid axis (docs/solver.md, "Warm starts"). Smoothed mode only; a
            structure with hard rows, or a batch with no axis, starts every
            point cold. It changes where the iteration starts, not what is
            certified.
        refill: ``False`` (default): a batch of several loops is solved
            loop by loop, each waiting on its slowest point.
            ``True``: in one pool of ``loop_points`` slots, a slot whose point
            has stopped taking the batch's next point (groups
            of at most :data:`gecko_jax.solve.POOL_CHUNKS` loops). Every point takes the same
            steps from the same start either way (the same numbers, bit for
            bit); the pool runs faster but takes longer to compile, so it pays
            where one compilation serves very many points (docs/solver.md, "A
            pool of slots"). A call on the latency path (:data:`gecko_jax.solve.LATENCY_BATCH`)
            keeps its loops. The interior point's only (not the simplex's).
    """

    loop_points: int | None = None
    warm_start: bool = False
    refill: bool = False

    def __post_init__(self):
        v = self.loop_points
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1):
            raise ValueError(f"Schedule.loop_points must be an integer >= 1 or None; got {v!r}")
        for name in ("warm_start", "refill"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ValueError(f"Schedule.{name} must be True or False; got {getattr(self, name)!r}")


def resolve_schedule(schedule: Schedule | None, settings: BarrierSettings) -> Schedule:
    """``schedule`` (``None``: the default :class:`Schedule`), checked against ``settings``
    (:func:`check_schedule`)."""
    schedule = Schedule() if schedule is None else schedule
    check_schedule(schedule, settings)
    return schedule


def check_schedule(schedule: Schedule, settings: BarrierSettings) -> None:
    """Raise for a schedule the settings' algorithm cannot run: ``TypeError`` for another type,
    ``ValueError`` naming both fields."""
    if not isinstance(schedule, Schedule):
        raise TypeError(f"schedule must be a gecko_jax.Schedule; got {type(schedule).__name__}")
    if schedule.warm_start and settings.is_exact:
        raise ValueError(
            "Schedule.warm_start needs smoothed mode (a finite BarrierSettings.t_final): the exact LP's "
            "iterations from a neighbour's point, which lies near a vertex, stop on points the "
            "certificate rejects (docs/solver.md, 'Warm starts'); got t_final inf, warm_start True"
        )
    if schedule.refill and settings.method == "simplex":
        raise ValueError(
            "Schedule.refill serves the interior point; got refill True with BarrierSettings.method 'simplex'"
        )


def resolve_dtype(dtype, *arrays):
    if dtype is not None:
        return jnp.dtype(dtype)
    # numpy's view of host values: jnp.asarray would stage (compile) each one.
    dt = jnp.result_type(*[a if hasattr(a, "dtype") else np.asarray(a) for a in arrays])
    if not jnp.issubdtype(dt, jnp.floating):
        dt = jnp.result_type(float)
    return jnp.dtype(dt)


#: ``precision`` values: ``None`` (one dtype) or ``"mixed"``.
PRECISIONS = (None, "mixed")


def check_precision(precision, dtype, settings) -> None:
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {PRECISIONS}; got {precision!r}")
    if precision is None:
        return
    if not jax.config.read("jax_enable_x64"):
        raise ValueError("precision='mixed' re-solves flagged points in float64: enable jax_enable_x64")
    if dtype is not None and jnp.dtype(dtype) != jnp.float64:
        raise ValueError(
            "precision='mixed' solves in float32 and returns float64; dtype must be None or float64, "
            f"got {jnp.dtype(dtype).name}"
        )
    if settings is not None and settings.is_exact:
        raise ValueError("precision='mixed' needs a finite settings.t_final (exact LP mode runs in float64 only)")


def resolve_settings(settings: BarrierSettings | None, dtype, precision: str | None = None):
    """The ``(dtype of the results, settings)`` a solve runs with, after every check of the three.

    ``settings=None`` gives ``BarrierSettings.for_dtype`` of the first pass: float32's under
    ``precision="mixed"``, so that both passes smooth alike and a refined point means the same
    quantity. Mixed returns float64 (``dtype`` must be None or float64).

    Raises:
        ValueError: naming ``precision``, ``dtype`` or ``settings.t_final``.
    """
    check_precision(precision, dtype, settings)
    first = jnp.dtype(jnp.float32 if precision == "mixed" else dtype)
    settings = BarrierSettings.for_dtype(first) if settings is None else settings
    check_settings(settings, first)
    return (jnp.dtype(jnp.float64) if precision == "mixed" else first), settings


def check_settings(settings: BarrierSettings, dtype) -> None:
    """Raise ``ValueError`` for a settings/dtype pair the solver cannot honour."""
    if not isinstance(settings, BarrierSettings):
        raise TypeError(f"settings must be a gecko_jax.BarrierSettings; got {type(settings).__name__}")
    if settings.is_exact and jnp.dtype(dtype) != jnp.float64:
        raise ValueError(
            "settings.t_final = inf (exact LP mode) needs dtype float64 (enable jax_enable_x64); "
            f"got {jnp.dtype(dtype).name}. "
            f"Accepted in float32: a finite t_final (default 5e3)."
        )
