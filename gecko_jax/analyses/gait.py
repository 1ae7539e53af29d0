"""A climbing step: contact forces through a gait cycle, two force strategies, inertial loads.

A step is a sequence of samples in time (:class:`Step`, :mod:`.steps`: each foot's contact mode
at each sample, ``SWING``, ``STANCE``, ``PRELOAD`` or ``RELEASE``, and the builders of a trot).

The tail, if the robot has one, stays in contact (``F_N >= 0``, a margin row).

NOTE: a releasing foot's rows do not enter the margin (the paper's Fig. 11
has no margin along C-D): the foot is being let go on purpose, so its
distance to failure is not the robot's, and the limit surface's apex at the
origin would otherwise pin the margin to 0 at every lift-off. Its force still
obeys its limit surface (``release * P`` lies inside it, the surface being a
cone at the origin capped by F_max).

Per sample, with the body's acceleration ``a`` (body frame), equilibrium is
d'Alembert's: the contacts supply ``m a - F_gravity`` and no moment about
the COM (the body translates; rotational inertia neglected). Two strategies:

* :func:`max_margin`: the margin LP of docs/model.md under the sample's conditions;
* :func:`least_effort`: minimize the actuator effort, the sum over attached
  feet of the squared in-plane force ``F_L^2 + F_T^2`` (N^2), subject to the
  same conditions and ``margin >= floor``.

Both are log-barrier solves (:mod:`gecko_jax.solve.barrier_qp`) batched over samples
with ``vmap`` and differentiable with exact implicit gradients; the gap bound
is ``m / t_final`` (N for the margin, N^2 for the effort). Float64 only.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..model.pads import Pad
from ..model.robot import Robot
from ..model.validation import check_limit, check_robot, is_concrete
from ._step_qp import GaitSettings, StepSolution, effort, solve_samples, step_structure
from .steps import (
    MODE_NAMES,
    PRELOAD,
    RELEASE,
    STANCE,
    SWING,
    Keyframe,
    Step,
    check_step,
    com_motion,
    concatenate,
    schedule,
    trot_keyframes,
    trot_step,
)

__all__ = [
    "MODE_NAMES",
    "SWING",
    "STANCE",
    "PRELOAD",
    "RELEASE",
    "Step",
    "StepSolution",
    "GaitSettings",
    "Keyframe",
    "schedule",
    "trot_keyframes",
    "trot_step",
    "com_motion",
    "concatenate",
    "max_margin",
    "least_effort",
    "tradeoff",
    "effort",
    "check_step",
    "preload_stride_margin",
    "preload_step_margin",
    "touchdown_preloads",
]


# ----------------------------------------------------------------------------
# Validation (concrete inputs, before any solve).


def _limit_rows(limit, n_feet):
    """``(A, p)``: one surface ``(k, 3), (k,)`` or one per foot ``(n, k, 3), (n, k)`` (the same k)."""
    if not isinstance(limit, (list, tuple)):
        check_limit(limit)
        return limit.rows()
    if len(limit) != n_feet:
        raise ValueError(f"limit: give one contact limit, or one per foot ({n_feet}); got {len(limit)}")
    for lim in limit:
        check_limit(lim)
    rows = [lim.rows() for lim in limit]
    ks = sorted({int(np.shape(a)[0]) for a, _ in rows})
    if len(ks) != 1:
        raise ValueError(f"limit: every foot's surface needs the same number of rows; got {ks}")
    return jnp.stack([jnp.asarray(a) for a, _ in rows]), jnp.stack([jnp.asarray(b) for _, b in rows])


def _prepare(robot, limit, step, lateral_internal, floor, least):
    check_robot(robot, lateral_internal)
    foot_pad = limit if isinstance(limit, Pad) else None
    if foot_pad is not None:
        if foot_pad.load_model == "free" or not lateral_internal:
            raise ValueError(
                "limit: a pad foot in the step must be load_model 'elastic' or 'shared' (one contact a foot) with "
                f"lateral_internal=True; got {foot_pad.load_model!r}, lateral_internal={lateral_internal}"
            )
        R0 = np.asarray(foot_pad.rotation, float)
        flat_ = np.abs(np.asarray(foot_pad.tile_positions, float)[:, 2]).max() + abs(
            float(np.asarray(foot_pad.position)[2])
        )
        if np.abs(R0[:, 2] - np.array([0.0, 0.0, 1.0])).max() > 1e-9 or flat_ > 1e-12:
            raise ValueError(
                "limit: a pad foot for the step is built in its foot's frame: its normal rotation[:, 2] must be "
                f"+Z and its tiles on z = 0 (the foot's plane); got normal {R0[:, 2].tolist()}, |z| up to {flat_:.3g} m"
            )
        A, p = jnp.asarray(foot_pad.A)[0], jnp.asarray(foot_pad.p)[0]
    else:
        A, p = _limit_rows(limit, robot.n_feet)
    check_step(robot, step, lateral_internal, floor)
    if not jax.config.read("jax_enable_x64"):
        raise ValueError(
            "gecko_jax.analyses.gait needs float64: enable jax_enable_x64 (jax.config.update('jax_enable_x64', True))"
        )
    dt = jnp.float64
    xp = np if is_concrete(step, floor) else jnp

    def cast(v):
        return xp.asarray(v, dt)

    S = np.shape(step.t)[0]
    samples = dict(
        mode=xp.asarray(step.mode, np.int32),
        preload=cast(step.preload),
        release=cast(step.release),
        foot_positions=cast(step.foot_positions),
        foot_angles_deg=cast(step.foot_angles_deg),
        incline_deg=cast(step.incline_deg),
        com_accel=cast(step.com_accel),
        release_cap=xp.broadcast_to(cast(step.release_cap), (S,)),
        floor=xp.broadcast_to(cast(0.0 if floor is None else floor), (S,)),
        use_floor=xp.full((S,), bool(least)),
    )
    robot_arrays = dict(
        mass=cast(robot.mass), tail_position=None if robot.tail_position is None else cast(robot.tail_position)
    )
    if foot_pad is not None:
        robot_arrays["foot_pad"] = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dt), foot_pad)
    lay = step_structure(robot, A, p, bool(lateral_internal), foot_pad)
    return robot_arrays, cast(A), cast(p), samples, lay


def _run(args, settings: GaitSettings, least: bool) -> StepSolution:
    robot_arrays, A, p, samples, lay = args
    S = samples["mode"].shape[0]
    c = int(settings.chunk_samples)
    n_chunks = -(-S // c)
    pad = n_chunks * c - S
    # Whole chunks (the last padded with copies of the last sample): one compilation per layout.
    xp = np if is_concrete(samples) else jnp  # numpy avoids a dispatch per eager op
    grown = {k: xp.concatenate([v, xp.repeat(v[-1:], pad, 0)]) if pad else v for k, v in samples.items()}
    parts = []
    for i in range(n_chunks):
        chunk = {k: v[i * c : (i + 1) * c] for k, v in grown.items()}
        sol, aux = solve_samples(robot_arrays, A, p, chunk, lay=lay, settings=settings, prior=None)
        if least:
            sol, _ = solve_samples(robot_arrays, A, p, chunk, lay=lay, settings=settings, prior=aux)
        parts.append(sol)
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs)[:S], *parts)


def max_margin(
    robot: Robot, limit, step: Step, *, lateral_internal: bool = True, settings: GaitSettings = GaitSettings()
) -> StepSolution:
    """Max-margin contact forces at every sample of ``step`` (``vmap`` over samples).

    ``robot`` gives the mass and tail; ``step.foot_positions`` replaces its
    foot positions sample by sample. ``limit``: the feet's contact limit
    (``DirectionalAdhesion`` or ``PolyhedralLimit``), or a list of one per
    foot (each with the same number of rows), or a :class:`~gecko_jax.model.pads.Pad` built in a
    foot's own frame about the origin (``elastic`` or ``shared``): every foot that pad, placed at
    the foot and turned by its angle (its preload and release act on the pad's normal force). ``value`` is the
    smoothed margin ``d_t`` (differentiable); ``margin`` the margin the
    returned forces hold, within ``gap_bound`` N of the exact LP margin.
    """
    args = _prepare(robot, limit, step, lateral_internal, None, False)
    return _run(args, settings, least=False)


def least_effort(
    robot: Robot, limit, step: Step, floor, *, lateral_internal: bool = True, settings: GaitSettings = GaitSettings()
) -> StepSolution:
    """Least-effort contact forces with ``margin >= floor`` at every sample.

    ``floor``: scalar or ``(S,)``, N. ``value`` is the effort, N^2, within
    ``gap_bound`` N^2 of the exact least effort; differentiable with respect to
    ``floor``, the step's arrays, the robot and the limit. Samples whose
    max-margin forces do not hold more than ``floor`` get ``status`` 2.
    """
    args = _prepare(robot, limit, step, lateral_internal, floor, True)
    return _run(args, settings, least=True)


def tradeoff(
    robot: Robot, limit, step: Step, floors, *, lateral_internal: bool = True, settings: GaitSettings = GaitSettings()
) -> StepSolution:
    """Least effort over a grid of floors for every sample: arrays ``(S, F)`` in front.

    ``floors``: ``(F,)`` N, shared by all samples, or ``(S, F)``.
    """
    floors = np.asarray(floors, float)
    S = step.n_samples
    fl = np.broadcast_to(floors, (S,) + floors.shape[-1:])
    F = fl.shape[1]
    flat = step.take(np.repeat(np.arange(S), F)).replace(labels=())
    sol = least_effort(robot, limit, flat, fl.reshape(-1), lateral_internal=lateral_internal, settings=settings)
    return jax.tree_util.tree_map(lambda a: a.reshape((S, F) + a.shape[1:]), sol)


def touchdown_preloads(step: Step):
    """``(n_feet,)`` N: each foot's compression at touchdown, the largest over its PRELOAD samples (0 if none)."""
    pre = jnp.asarray(step.preload)
    return jnp.max(jnp.where(jnp.asarray(step.mode) == PRELOAD, pre, 0.0), axis=0)


def preload_step_margin(
    robot: Robot, model, step: Step, *, lateral_internal: bool = True, settings: GaitSettings = GaitSettings()
):
    """Max-margin forces through ``step`` with every foot's surface set by its preload at touchdown.

    ``model``: a :class:`gecko_jax.model.contact.PreloadAdhesion`. Foot i's limit
    for the step is ``model.at(P_i)`` with ``P_i`` its compression in its
    PRELOAD samples (:func:`touchdown_preloads`); a foot never preloaded in
    the step gets the lightest preload of the others. One stride: each foot
    touches down once, so one surface per foot covers its stance.

    Returns ``(value, solution)``: ``value`` the smallest smoothed margin over
    the samples, N, differentiable in the step's preloads (through both the
    push-off at touchdown and the adhesion gained); ``solution`` the
    :class:`StepSolution`.
    """
    P = touchdown_preloads(step)
    if is_concrete(P) and not np.any(np.asarray(P) > 0):
        raise ValueError("step: no foot is preloaded (mode PRELOAD with preload > 0), so no surface follows")
    lightest = jnp.min(jnp.where(P > 0, P, jnp.inf))
    P = jnp.where(P > 0, P, lightest)
    limits = [model.at(P[i]) for i in range(robot.n_feet)]
    sol = max_margin(robot, limits, step, lateral_internal=lateral_internal, settings=settings)
    value = jnp.min(jnp.where(sol.converged, sol.value, jnp.nan))
    return value, sol


def preload_stride_margin(
    robot: Robot,
    model,
    unit_step: Step,
    preload,
    *,
    lateral_internal: bool = True,
    settings: GaitSettings = GaitSettings(),
):
    """:func:`preload_step_margin` of ``unit_step`` (built with 1 N preloads), every preload scaled to ``preload`` N.

    The preload as a design variable: ``jax.grad`` of the returned value with
    respect to ``preload`` is the implicit gradient of the binding sample's margin.
    """
    step = unit_step.replace(preload=unit_step.preload * preload)
    return preload_step_margin(robot, model, step, lateral_internal=lateral_internal, settings=settings)
