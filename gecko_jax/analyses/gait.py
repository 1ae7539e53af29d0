"""A climbing step: contact forces through a gait cycle, two force strategies, inertial loads.

A step is a sequence of samples in time (:class:`Step`). At each sample every
foot is in one of four contact modes:

* ``SWING``: in the air; it carries no force and has no rows;
* ``STANCE``: attached; its force obeys its limit surface and its rows set the margin;
* ``PRELOAD``: attached and pressed on with a given compression: its normal
  force is held at ``preload`` N (F_N = +preload); its rows set the margin;
* ``RELEASE``: attached and being let go: its force is confined to
  ``release * P``, where ``P`` is its limit surface capped at
  ``F_N <= release_cap`` and ``release`` in [0, 1] shrinks it to the origin;
  at ``release = 0`` its force is exactly zero and the foot can lift.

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

:func:`trot_step` builds a trot (diagonal pairs alternating, StickyBot's
pattern, A-B-C-D as in Fig. 11) from preload, stride frequency, stride length
and duty factor.

NOTE: docs/model.md's body frame is right-handed with Y up-slope and Z out of the
surface, so X = Y x Z points to the robot's right: Table I's foot 2
(x = -0.08 m) is the front-left foot of Fig. 11 and foot 4 its diagonal
partner. The paper does not state StickyBot's gait; a trot of diagonal pairs
is assumed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import ArrayLike

from .._typing import Leaf
from ..model import scene as sc
from ..model import statics
from ..model.contact import PolyhedralLimit
from ..model.robot import Robot
from ..model.validation import check_limit, check_robot, is_concrete
from ..numerics.pytree import pytree_dataclass
from ..solve.barrier_qp import QP, QPSettings, affine_point, solve_qp
from ..solve.barrier_qp import matvec as _mv
from ..solve.solution import Status

__all__ = [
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

SWING, STANCE, PRELOAD, RELEASE = 0, 1, 2, 3
MODE_NAMES = ("swing", "stance", "preload", "release")


@pytree_dataclass(meta=("labels",))
class Step:
    """A step as ``S`` samples; every array has the sample axis in front.

    Attributes:
        t: ``(S,)`` time, s.
        mode: ``(S, n_feet)`` contact mode of each foot (``SWING``, ``STANCE``,
            ``PRELOAD``, ``RELEASE``).
        preload: ``(S, n_feet)`` compression held by a ``PRELOAD`` foot, N (>= 0).
        release: ``(S, n_feet)`` release factor of a ``RELEASE`` foot, in [0, 1].
        foot_positions: ``(S, n_feet, 3)`` contact points, body frame, m.
        foot_angles_deg: ``(S, n_feet)`` foot angles about Z, degrees.
        incline_deg: ``(S,)`` incline, degrees, in [-180, 180].
        com_accel: ``(S, 3)`` the body's linear acceleration, body frame, m/s^2.
        release_cap: scalar, N (> 0): the compression cap of a releasing
            foot's bound (``F_N <= release * release_cap``).
        labels: ``S`` strings (static): "A", "B", ... at named instants, else "".
    """

    t: Leaf
    mode: Leaf
    preload: Leaf
    release: Leaf
    foot_positions: Leaf
    foot_angles_deg: Leaf
    incline_deg: Leaf
    com_accel: Leaf
    release_cap: Leaf = 1.0
    labels: tuple[str, ...] = ()

    @property
    def n_samples(self) -> int:
        return int(np.shape(self.t)[0])

    @property
    def n_feet(self) -> int:
        return int(np.shape(self.mode)[-1])

    def replace(self, **changes) -> Step:
        return dataclasses.replace(self, **changes)

    def take(self, index) -> Step:
        """The samples at ``index`` (ints, in that order), labels included."""
        idx = np.atleast_1d(np.asarray(index, int))
        arrays = {k: np.asarray(getattr(self, k))[idx] for k in _SAMPLE_FIELDS}
        labels = tuple(self.labels[i] for i in idx) if self.labels else ()
        return self.replace(labels=labels, **arrays)

    def attached(self):
        """``(S, n_feet)`` bool: the foot touches the surface (any mode but ``SWING``)."""
        return np.asarray(self.mode) != SWING


_SAMPLE_FIELDS = ("t", "mode", "preload", "release", "foot_positions", "foot_angles_deg", "incline_deg", "com_accel")


@dataclasses.dataclass(frozen=True)
class GaitSettings:
    """Static settings of the step solves (hashable).

    Attributes:
        t_final: barrier parameter of the returned point; the gap bound is
            ``m / t_final`` (N for the margin, N^2 for the effort; ``m`` active rows).
        max_iter: Newton steps per phase (feasibility, max margin, least effort).
        growth: factor of the barrier schedule (t grows by it once centred).
        chunk_size: samples per compiled solve: every call is cut into (padded)
            chunks of this size, so steps of any length share one compilation.
        phase1_eps: weight (1/N^2 relative to the feasibility margin, N) of
            the small proximal term that keeps the feasibility phase's Newton
            systems regular along forces no row constrains.
    """

    t_final: float = 1.0e6
    max_iter: int = 400
    growth: float = 10.0
    phase1_eps: float = 1e-6
    chunk_size: int = 64

    def __post_init__(self):
        QPSettings(t_final=self.t_final, max_iter=self.max_iter, growth=self.growth)
        if int(self.chunk_size) < 1:
            raise ValueError(f"GaitSettings.chunk_size must be >= 1; got {self.chunk_size}")
        if not self.phase1_eps > 0:
            raise ValueError(f"GaitSettings.phase1_eps must be > 0; got {self.phase1_eps}")

    def qp(self) -> QPSettings:
        return QPSettings(t_final=self.t_final, max_iter=self.max_iter, growth=self.growth)

    def phase1(self) -> QPSettings:
        # Feasibility only: stop at the first centred point strictly inside every release bound.
        return QPSettings(t_final=self.t_final, max_iter=self.max_iter, growth=self.growth, stop_above=0.0)


@pytree_dataclass
class StepSolution:
    """Per-sample solution (every array has the sample axis, or the batch, in front).

    Attributes:
        forces_body: ``(..., n_feet, 3)`` force of the surface on the robot at
            each foot, body frame, N (zero for a swinging foot; ``nan`` where
            ``status`` is not 0).
        forces_foot: ``(..., n_feet, 3)`` the same as (F_L, F_T, F_N), N.
        tail_force: ``(...)`` tail normal force, N (0 without a tail; ``nan``
            where ``status`` is not 0).
        margin: ``(...)`` the margin these forces hold: the smallest normalized
            distance, N, from an attached (stance or preload) foot's force or
            the tail's to its limit rows; ``nan`` where not converged.
        value: ``(...)`` the smooth objective: the barrier margin ``d_t``
            (max margin; ``d* - gap_bound <= value <= margin <= d*``) or the
            effort (least effort), ``nan`` where not converged. Differentiable.
        effort: ``(...)`` sum over feet of ``F_L^2 + F_T^2``, N^2 (``nan``
            where not converged).
        floor: ``(...)`` the margin floor, N (``nan`` for max margin).
        gap_bound: ``(...)`` ``m / t_final``: N (max margin) or N^2 (least effort).
        eq_residual: ``(...)`` max equilibrium (and fixed-force) residual, N.
        iterations: ``(...)`` Newton steps over all phases.
        status: ``(...)`` a :class:`~gecko_jax.solve.Status`: ``SOLVED`` (0); ``INFEASIBLE``
            (1) the release conditions admit no force (feasibility phase failed);
            ``FLOOR_UNREACHABLE`` (2) the floor is at or above what the max-margin forces
            hold; ``NOT_CONVERGED`` (3).
        converged: ``(...)`` ``status == Status.SOLVED``.
    """

    forces_body: jax.Array
    forces_foot: jax.Array
    tail_force: jax.Array
    margin: jax.Array
    value: jax.Array
    effort: jax.Array
    floor: jax.Array
    gap_bound: jax.Array
    eq_residual: jax.Array
    iterations: jax.Array
    status: jax.Array
    converged: jax.Array


# ----------------------------------------------------------------------------
# One sample as a switchable-row QP over x = (C, d).


def _structure(robot: Robot, A, p, lateral_internal: bool) -> sc.Structure:
    """The structure of every sample's scene (:func:`gecko_jax.model.scene.from_robot`): one compilation each."""
    n = robot.n_feet
    limit = PolyhedralLimit(A, p) if np.ndim(A) == 2 else [PolyhedralLimit(A[i], p[i]) for i in range(n)]
    tail = None if robot.tail_position is None else np.zeros(3)
    template = Robot(np.zeros((n, 3)), 1.0, tail)
    return sc.from_robot(template, limit, 0.0, np.zeros(n), lateral_internal=lateral_internal, tail="row").structure()


def _has_tail(st: sc.Structure) -> bool:
    return st.names[-1] == "tail"


def _n_feet(st: sc.Structure) -> int:
    return st.n_contacts - int(_has_tail(st))


def _q(st: sc.Structure) -> int:
    """Force unknowns per foot (3, or 2 fore-aft only)."""
    return st.contacts[0][1]


def _sample_rows(sample, robot, A, p, lay: sc.Structure):
    """Rows of one sample: margin rows, hard (release) rows, equalities.

    Returns a dict of arrays over ``x = (C, d)``: ``Gm, hm, wm`` (margin rows,
    ``a . C - p - d >= 0``), ``Gh, hh, wh`` (release rows, ``a . C - h >= 0``),
    ``E, e, act`` (equilibrium, then one row per foot unknown fixing it, then
    ``d = floor``).
    """
    n, q, nc = _n_feet(lay), _q(lay), lay.n_unknowns
    dt = A.dtype
    mode, pre, rel = sample["mode"], sample["preload"], sample["release"]
    # The sample's scene (every foot's rows and the equilibrium come from gecko_jax.model.statics);
    # one surface for every foot (A (k, 3)) or one per foot (A (n, k, 3)).
    limit = PolyhedralLimit(A, p) if A.ndim == 2 else [PolyhedralLimit(A[i], p[i]) for i in range(n)]
    body = Robot(sample["foot_positions"], robot["mass"], robot["tail_position"])
    scene = sc.from_robot(
        body, limit, sample["incline_deg"], sample["foot_angles_deg"], lateral_internal=lay.lateral_internal, tail="row"
    )
    A_hat, p_hat = statics.scene_rows(scene)  # (n k [+ 1], nc): feet, then the tail's F_N >= 0
    k = A.shape[-2]
    blocks = A_hat[: n * k, : n * q]

    def pad(M, width):
        return jnp.concatenate([M, jnp.zeros((M.shape[0], width), dt)], 1)

    # Margin rows: normalized, with -d; the tail's always holds.
    hm = p_hat
    holding = (mode == STANCE) | (mode == PRELOAD)
    wm = jnp.repeat(holding, k).astype(dt)
    if _has_tail(lay):
        wm = jnp.concatenate([wm, jnp.ones((1,), dt)])
    Gm = jnp.concatenate([A_hat, -jnp.ones((A_hat.shape[0], 1), dt)], 1)

    # Release rows: the foot's force in release * (limit surface, F_N <= cap).
    zi = q - 1  # the body-frame z unknown of a foot
    cap_rows = jnp.zeros((n, n * q), dt).at[jnp.arange(n), jnp.arange(n) * q + zi].set(-1.0)
    Gh = jnp.concatenate([blocks, cap_rows])
    hh = jnp.concatenate([jnp.repeat(rel, k) * p_hat[: n * k], -rel * sample["release_cap"]])
    releasing = (mode == RELEASE) & (rel > 0)
    wh = jnp.concatenate([jnp.repeat(releasing, k), releasing]).astype(dt)
    Gh = jnp.concatenate([pad(Gh, int(_has_tail(lay))), jnp.zeros((Gh.shape[0], 1), dt)], 1)

    # Equalities: d'Alembert equilibrium (the scene balances gravity; the COM's
    # acceleration adds m a to the force rows), fixed foot unknowns, d = floor.
    W, b_grav = statics.scene_equilibrium(scene)
    inertia = jnp.concatenate([robot["mass"] * sample["com_accel"], jnp.zeros(3, dt)])
    b = inertia[np.asarray(scene.wrench_rows)] + b_grav
    zero_all = (mode == SWING) | ((mode == RELEASE) & (rel <= 0))
    fix = jnp.repeat(zero_all, q) | (jnp.repeat(mode == PRELOAD, q) & (jnp.arange(n * q) % q == zi))
    fix_val = jnp.where(jnp.arange(n * q) % q == zi, jnp.repeat(jnp.where(mode == PRELOAD, pre, 0.0), q), 0.0)
    Efix = pad(jnp.eye(n * q, dtype=dt), int(_has_tail(lay)))
    E = jnp.concatenate([W, Efix], 0)
    E = jnp.concatenate([pad(E, 1), jnp.zeros((1, nc + 1), dt).at[0, -1].set(1.0)], 0)
    e = jnp.concatenate([b, fix_val, sample["floor"][None]])
    act = jnp.concatenate([jnp.ones(W.shape[0], dt), fix.astype(dt), sample["use_floor"][None].astype(dt)])
    return dict(Gm=Gm, hm=hm, wm=wm, Gh=Gh, hh=hh, wh=wh, E=E, e=e, act=act)


def _solve_sample(sample, robot, A, p, lay: sc.Structure, settings: GaitSettings, prior=None):
    """Phases I-II (max margin) when ``prior`` is None, else phase III (least
    effort) from ``prior``, the max-margin phases' output for the same sample."""
    r = _sample_rows(sample, robot, A, p, lay)
    nc = lay.n_unknowns
    dt = A.dtype
    qs = settings.qp()
    ed = jnp.zeros(nc + 1, dt).at[-1].set(1.0)
    zeros = jnp.zeros(nc + 1, dt)
    eq_no_floor = r["act"].at[-1].set(0.0)
    Gmh = jnp.concatenate([r["Gm"], r["Gh"]])
    hmh = jnp.concatenate([r["hm"], r["hh"]])
    wmh = jnp.concatenate([r["wm"], r["wh"]])

    def held_of(x):
        return jnp.min(jnp.where(r["wm"] > 0, _mv(r["Gm"], x.at[-1].set(0.0)) - r["hm"], jnp.inf))

    gap = jnp.sum(wmh) / settings.t_final

    def phase_out(sol, value, iters, status):
        # A phase's output: its forces, objective, held margin, residual, iterations, status, gap.
        return dict(
            x=sol.x, value=value, margin=held_of(sol.x), eq=sol.eq_residual, iterations=iters, status=status, gap=gap
        )

    if prior is None:
        x_eq = affine_point(r["E"], r["e"], eq_no_floor, zeros)
        # Phase I: a force distribution strictly inside every release bound
        # (max sigma with each release row >= sigma, and sigma <= 1 so it is bounded).
        G1 = jnp.concatenate([r["Gh"] - ed[None], -ed[None]])
        h1 = jnp.concatenate([r["hh"], -jnp.ones((1,), dt)])
        w1 = jnp.concatenate([r["wh"], jnp.ones((1,), dt)])
        hard0 = jnp.min(jnp.where(r["wh"] > 0, _mv(r["Gh"], x_eq) - r["hh"], jnp.inf))
        x1 = x_eq.at[-1].set(jnp.minimum(hard0, 1.0) - 1.0)
        q1 = jnp.full(nc + 1, 2.0 * settings.phase1_eps, dt).at[-1].set(0.0)
        sol1 = solve_qp(QP(-ed, q1, G1, h1, w1, r["E"], r["e"], eq_no_floor), x1, settings.phase1())
        feasible = sol1.converged & (sol1.x[-1] > 0)
        # Phase II: max margin.
        C1 = jax.lax.stop_gradient(sol1.x)
        x2 = C1.at[-1].set(held_of(C1) - 1.0)
        sol = solve_qp(QP(-ed, zeros, Gmh, hmh, wmh, r["E"], r["e"], eq_no_floor), x2, qs)
        iters = sol1.iterations + sol.iterations
        status = jnp.where(~feasible, Status.INFEASIBLE, jnp.where(sol.converged, Status.SOLVED, Status.NOT_CONVERGED))
        aux = dict(x=jax.lax.stop_gradient(sol.x), status=status, iterations=iters)
        return phase_out(sol, sol.x[-1], iters, status), aux
    # Phase III: least effort at the floor, from the max-margin forces.
    C2 = prior["x"]
    reachable = held_of(C2) > sample["floor"]
    x3 = C2.at[-1].set(sample["floor"])
    inplane = (
        jnp.zeros(nc + 1, dt)
        .at[: _n_feet(lay) * _q(lay)]
        .set(jnp.tile(jnp.asarray([1.0] * (_q(lay) - 1) + [0.0], dt), _n_feet(lay)))
    )
    sol = solve_qp(QP(zeros, 2.0 * inplane, Gmh, hmh, wmh, r["E"], r["e"], r["act"]), x3, qs)
    solved = jnp.where(sol.converged, Status.SOLVED, Status.NOT_CONVERGED)
    status = jnp.where(
        prior["status"] != Status.SOLVED, prior["status"], jnp.where(~reachable, Status.FLOOR_UNREACHABLE, solved)
    )
    iters = prior["iterations"] + sol.iterations
    return phase_out(sol, jnp.sum(inplane * sol.x * sol.x), iters, status), prior


def _unpack(x, phi_deg, lay: sc.Structure):
    C = x[..., : lay.n_unknowns]
    feet, tail = statics.unpack_forces(C, _n_feet(lay), _has_tail(lay), lay.lateral_internal)
    R = statics.foot_rotation(jnp.deg2rad(phi_deg))
    return feet, jnp.sum(R * feet[..., :, None], axis=-2), tail


def _solve_unchecked(robot_arrays, A, p, samples, lay: sc.Structure, settings: GaitSettings, prior=None):
    def one(sample, pr):
        rob = dict(robot_arrays, foot_positions=sample["foot_positions"])
        return _solve_sample(sample, rob, A, p, lay, settings, pr)

    out, aux = jax.vmap(one)(samples, prior)
    feet, feet_foot, tail = _unpack(out["x"], samples["foot_angles_deg"], lay)
    ok = out["status"] == Status.SOLVED

    def nan(v):
        return jnp.where(ok, v, jnp.nan)

    eff = effort(feet)
    # A failed sample's iterate is no force distribution (it reached 1e142 N): NaN, as its margin.
    return StepSolution(
        forces_body=jnp.where(ok[..., None, None], feet, jnp.nan),
        forces_foot=jnp.where(ok[..., None, None], feet_foot, jnp.nan),
        tail_force=nan(tail),
        margin=nan(out["margin"]),
        value=nan(out["value"]),
        effort=nan(eff),
        floor=jnp.where(samples["use_floor"], samples["floor"], jnp.nan),
        gap_bound=out["gap"],
        eq_residual=out["eq"],
        iterations=out["iterations"],
        status=out["status"],
        converged=ok,
    ), aux


# Two compilations per layout: max margin (phases I-II), and least effort's
# phase III, which starts from the max-margin call's output.
_solve_jit = jax.jit(_solve_unchecked, static_argnames=("lay", "settings"))


# ----------------------------------------------------------------------------
# Validation (concrete inputs, before any solve).


def check_step(robot: Robot, step: Step, lateral_internal: bool = True, floor=None) -> None:
    """Raise ``ValueError`` (naming the field) for a step the solves cannot take; concrete inputs only."""

    if not isinstance(step, Step):
        raise TypeError(f"step must be a gecko_jax.analyses.gait.Step; got {type(step).__name__}")
    if not is_concrete(step, floor):
        return
    t = np.asarray(step.t, float)
    S = t.shape[0] if t.ndim == 1 else -1
    n = robot.n_feet
    shapes = dict(
        t=(S,),
        mode=(S, n),
        preload=(S, n),
        release=(S, n),
        foot_positions=(S, n, 3),
        foot_angles_deg=(S, n),
        incline_deg=(S,),
        com_accel=(S, 3),
    )
    if S < 1:
        raise ValueError(f"Step.t must have shape (samples >= 1,) in s; got shape {t.shape}")
    for name, shape in shapes.items():
        v = np.asarray(getattr(step, name))
        if v.shape != shape:
            raise ValueError(f"Step.{name} must have shape {shape} (samples {S}, feet {n}); got {v.shape}")
        if name != "mode" and not np.all(np.isfinite(v.astype(float))):
            raise ValueError(f"Step.{name} must be finite (no NaN or inf)")
    mode = np.asarray(step.mode)
    if not np.issubdtype(mode.dtype, np.integer) or mode.min() < 0 or mode.max() > 3:
        raise ValueError("Step.mode must hold integers 0 (SWING), 1 (STANCE), 2 (PRELOAD) or 3 (RELEASE)")
    rel = np.asarray(step.release, float)
    if rel.min() < 0 or rel.max() > 1:
        raise ValueError(f"Step.release must lie in [0, 1]; got values in [{rel.min():g}, {rel.max():g}]")
    pre = np.asarray(step.preload, float)
    if np.any(pre[mode == PRELOAD] < 0):
        raise ValueError("Step.preload must be >= 0 N (a compression) where mode is PRELOAD")
    cap = np.asarray(step.release_cap, float)
    if cap.shape != () or not cap > 0 or not np.isfinite(cap):
        raise ValueError(f"Step.release_cap must be a finite scalar > 0 N; got {cap}")
    inc = np.asarray(step.incline_deg, float)
    if inc.min() < -180 or inc.max() > 180:
        raise ValueError(
            f"Step.incline_deg must lie in [-180, 180] degrees; got values in [{inc.min():g}, {inc.max():g}]"
        )
    acc = np.asarray(step.com_accel, float)
    if not lateral_internal and np.any(acc[:, 0] != 0):
        i = int(np.nonzero(acc[:, 0] != 0)[0][0])
        raise ValueError(
            f"Step.com_accel[{i}, 0] = {acc[i, 0]:g} m/s^2: with fore-aft-only actuation no contact can push "
            f"laterally, so the lateral (x) acceleration must be 0"
        )
    if floor is not None:
        f = np.asarray(floor, float)
        if not np.all(np.isfinite(f)):
            raise ValueError("floor must be finite (N)")
    holding = (mode == STANCE) | (mode == PRELOAD)
    if robot.tail_position is None and not np.all(holding.any(1)):
        i = int(np.nonzero(~holding.any(1))[0][0])
        raise ValueError(
            f"Step sample {i} (t = {t[i]:g} s) has no holding contact (a STANCE or PRELOAD foot, or a tail): "
            f"its margin is undefined"
        )
    # The contacts that carry force must balance any load: the equilibrium
    # matrix restricted to them has full row rank (then the active equalities
    # of the solve are independent).
    q = 3 if lateral_internal else 2
    fp = np.asarray(step.foot_positions, float)
    cols = []
    for j in range(n):
        r = fp[:, j]
        skew = np.zeros((S, 3, 3))
        skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
        skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
        block = np.concatenate([np.broadcast_to(np.eye(3), (S, 3, 3)), skew], 1)[:, :, 3 - q :]
        zero = (mode[:, j] == SWING) | ((mode[:, j] == RELEASE) & (rel[:, j] <= 0))
        cols.append(block * ~zero[:, None, None])
    if robot.tail_position is not None:
        tp = np.asarray(robot.tail_position, float)
        cols.append(np.broadcast_to(np.array([0, 0, 1, tp[1], -tp[0], 0.0])[:, None], (S, 6, 1)))
    W = np.concatenate(cols, 2)
    W = W if lateral_internal else W[:, 1:]
    sv = np.linalg.svd(W, compute_uv=False)
    rank = np.sum(sv > sv[:, :1] * max(W.shape[1:]) * 1e-10, axis=1)
    bad = np.nonzero(rank < W.shape[1])[0]
    if bad.size:
        i = int(bad[0])
        names = [f"foot {j + 1}: {MODE_NAMES[mode[i, j]]}" for j in range(n)]
        raise ValueError(
            f"Step sample {i} (t = {t[i]:g} s): the contacts that can carry force ({', '.join(names)}"
            f"{', tail' if robot.tail_position is not None else ''}) give a singular layout: the equilibrium "
            f"matrix restricted to them has rank {int(rank[i])} < {W.shape[1]}, so some load cannot be balanced. "
            f"Accepted: contacts carrying force that are not all on one line (fore-aft mode: enough of them "
            f"for the five balance equations)"
        )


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
    lay = _structure(robot, A, p, bool(lateral_internal))
    return robot_arrays, cast(A), cast(p), samples, lay


def _run(args, settings: GaitSettings, least: bool) -> StepSolution:
    robot_arrays, A, p, samples, lay = args
    S = samples["mode"].shape[0]
    c = int(settings.chunk_size)
    n_chunks = -(-S // c)
    pad = n_chunks * c - S
    # Whole chunks (the last padded with copies of the last sample): one compilation per layout.
    xp = np if is_concrete(samples) else jnp  # numpy avoids a dispatch per eager op
    grown = {k: xp.concatenate([v, xp.repeat(v[-1:], pad, 0)]) if pad else v for k, v in samples.items()}
    parts = []
    for i in range(n_chunks):
        chunk = {k: v[i * c : (i + 1) * c] for k, v in grown.items()}
        sol, aux = _solve_jit(robot_arrays, A, p, chunk, lay=lay, settings=settings, prior=None)
        if least:
            sol, _ = _solve_jit(robot_arrays, A, p, chunk, lay=lay, settings=settings, prior=aux)
        parts.append(sol)
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs)[:S], *parts)


def max_margin(
    robot: Robot, limit, step: Step, *, lateral_internal: bool = True, settings: GaitSettings = GaitSettings()
) -> StepSolution:
    """Max-margin contact forces at every sample of ``step`` (``vmap`` over samples).

    ``robot`` gives the mass and tail; ``step.foot_positions`` replaces its
    foot positions sample by sample. ``limit``: the feet's contact limit
    (``DirectionalAdhesion`` or ``PolyhedralLimit``), or a list of one per
    foot (each with the same number of rows). ``value`` is the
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


def effort(forces_body):
    """Actuator effort, N^2: the sum over feet of the squared in-plane force."""
    return jnp.sum(forces_body[..., :2] ** 2, axis=(-1, -2))


# ----------------------------------------------------------------------------
# Building steps: keyframes and a trot.


def concatenate(steps: Sequence[Step]) -> Step:
    """One step holding the samples of ``steps`` in order (they share ``release_cap``)."""
    cat = {k: np.concatenate([np.asarray(getattr(s, k)) for s in steps]) for k in _SAMPLE_FIELDS}
    labels = sum((tuple(s.labels) if s.labels else ("",) * s.n_samples for s in steps), ())
    return Step(**cat, release_cap=steps[0].release_cap, labels=labels)


@dataclasses.dataclass(frozen=True)
class Keyframe:
    """Contact state at one instant.

    Between two keyframes with the same modes, ``preload`` and ``release``
    interpolate linearly; a change of mode is an event: two keyframes at the
    same time (the state just before, then just after).

    Attributes:
        t: s. mode: ``(n_feet,)`` ints. preload: ``(n_feet,)`` N.
        release: ``(n_feet,)`` in [0, 1]. label: a name ("A", ...) or "".
    """

    t: float
    mode: tuple[int, ...]
    preload: tuple[float, ...]
    release: tuple[float, ...]
    label: str = ""


def schedule(keyframes: Sequence[Keyframe], samples_per_phase: int = 8):
    """Sample a keyframe sequence: every keyframe once, plus interior points.

    Returns ``(t (S,), mode (S, n), preload (S, n), release (S, n), labels)``;
    each phase between keyframes at different times gets ``samples_per_phase``
    intervals.
    """
    if len(keyframes) < 1:
        raise ValueError("keyframes must hold at least one Keyframe")
    if samples_per_phase < 1:
        raise ValueError(f"samples_per_phase must be >= 1; got {samples_per_phase}")
    ts, modes, pres, rels, labels = [], [], [], [], []
    for j, k in enumerate(keyframes):
        if j:
            prev = keyframes[j - 1]
            if k.t < prev.t:
                raise ValueError(f"keyframes must be in time order: keyframe {j} at {k.t} s precedes {prev.t} s")
            if tuple(k.mode) != tuple(prev.mode) and k.t != prev.t:
                raise ValueError(
                    f"keyframes {j - 1} and {j} change contact modes over {k.t - prev.t:g} s; a mode change is an "
                    f"event: give two keyframes at the same time (before, after)"
                )
            if k.t > prev.t:
                for u in np.arange(1, samples_per_phase) / samples_per_phase:
                    ts.append(prev.t + u * (k.t - prev.t))
                    modes.append(prev.mode)
                    pres.append(np.asarray(prev.preload) + u * (np.asarray(k.preload) - np.asarray(prev.preload)))
                    rels.append(np.asarray(prev.release) + u * (np.asarray(k.release) - np.asarray(prev.release)))
                    labels.append("")
        ts.append(k.t)
        modes.append(k.mode)
        pres.append(np.asarray(k.preload, float))
        rels.append(np.asarray(k.release, float))
        labels.append(k.label)
    return (
        np.asarray(ts, float),
        np.asarray(modes, np.int32),
        np.asarray(pres, float),
        np.asarray(rels, float),
        tuple(labels),
    )


def trot_keyframes(
    n_feet: int = 4,
    pairs=((1, 3), (0, 2)),
    *,
    stride_period: float = 2.0,
    duty_factor: float = 0.6,
    preload: float = 0.3,
    preload_fraction: float = 0.05,
):
    """One stride of a trot, from the touchdown of ``pairs[0]`` (0-based foot indices; default
    StickyBot's front-left foot 2 and its diagonal, foot 4).

    Pair 1 (the stepping pair) and pair 2 alternate, half a stride apart, each
    in stance for ``duty_factor`` of the stride (> 1/2, so both pairs overlap
    twice). A touching-down pair is preloaded for ``preload_fraction`` of the
    stride (F_N = ``preload`` N), and a pair lifting off is released over the
    rest of the overlap (release 1 -> 0). Labels, Fig. 11: A pair 1 touches
    down; B end of pair 1's single stance (pair 2 about to touch down); C end
    of pair 2's preload; D pair 1's force reaches zero (lift-off).
    """
    T, beta, tp = float(stride_period), float(duty_factor), float(preload_fraction) * float(stride_period)
    if not T > 0:
        raise ValueError(f"stride_period must be > 0 s; got {stride_period}")
    if not 0.5 < beta < 1.0:
        raise ValueError(f"duty_factor must lie in (0.5, 1): both pairs must overlap; got {duty_factor}")
    overlap = (beta - 0.5) * T
    if not 0 < tp < overlap:
        raise ValueError(
            f"preload_fraction must lie in (0, duty_factor - 0.5) = (0, {beta - 0.5:g}) so that a preload ends "
            f"before the other pair lifts off; got {preload_fraction}"
        )
    if not preload >= 0:
        raise ValueError(f"preload must be >= 0 N (a compression); got {preload}")
    p1, p2 = (np.asarray(pr, int) for pr in pairs)
    used = np.concatenate([p1, p2])
    if len(set(used.tolist())) != len(used) or used.min() < 0 or used.max() >= n_feet:
        raise ValueError(f"pairs must name distinct feet in 0..{n_feet - 1}; got {pairs}")

    def frame(t, m1, m2, rel1=1.0, rel2=1.0, label=""):
        mode = np.full(n_feet, STANCE, int)
        pre = np.zeros(n_feet)
        rel = np.ones(n_feet)
        mode[p1], mode[p2] = m1, m2
        pre[p1] = preload if m1 == PRELOAD else 0.0
        pre[p2] = preload if m2 == PRELOAD else 0.0
        rel[p1], rel[p2] = rel1, rel2
        return Keyframe(float(t), tuple(int(v) for v in mode), tuple(pre), tuple(rel), label)

    return [
        frame(0.0, PRELOAD, STANCE, label="A"),
        frame(tp, PRELOAD, STANCE),
        frame(tp, STANCE, RELEASE, rel2=1.0),
        frame(overlap, STANCE, RELEASE, rel2=0.0),
        frame(overlap, STANCE, SWING),
        frame(T / 2, STANCE, SWING, label="B"),
        frame(T / 2, STANCE, PRELOAD),
        frame(T / 2 + tp, STANCE, PRELOAD, label="C"),
        frame(T / 2 + tp, RELEASE, STANCE, rel1=1.0),
        frame(beta * T, RELEASE, STANCE, rel1=0.0, label="D"),
        frame(beta * T, SWING, STANCE),
        frame(T, SWING, STANCE),
    ]


def com_motion(t, stride_hz: float, stride_length: float, velocity_ripple: float = 0.5, ripple_phase: float = 0.25):
    """The body's up-slope motion in a trot: position (m), velocity (m/s), acceleration (m/s^2).

    ``v(t) = v_mean (1 - ripple cos(4 pi f (t - t_slow)))`` with ``v_mean =
    stride_length f``: two steps per stride, the body slowest at ``t_slow =
    ripple_phase / (2 f)`` after each touchdown (``ripple_phase`` is a fraction
    of a step, in [0, 1)). ``ripple`` in [0, 1] (0: constant speed, no inertia).

    NOTE: the paper gives no velocity profile. The default phase 0.25 puts the
    strongest braking at each touchdown, where Fig. 11's measured path shows the
    inertial disturbances (B-C, as the opposite foot comes into contact); phase 0
    puts the slowest instant at touchdown instead, where the acceleration is zero.
    """
    t = np.asarray(t, float)
    w = 4.0 * np.pi * stride_hz
    v = stride_length * stride_hz
    r = velocity_ripple
    u = w * (t - ripple_phase / (2.0 * stride_hz))
    return v * (t - r * np.sin(u) / w), v * (1.0 - r * np.cos(u)), v * r * w * np.sin(u)


def trot_step(
    robot: Robot,
    *,
    pairs=((1, 3), (0, 2)),
    stride_hz: float = 0.5,
    stride_length: float = 0.12,
    duty_factor: float = 0.6,
    preload: float = 0.3,
    preload_fraction: float = 0.05,
    velocity_ripple: float = 0.5,
    ripple_phase: float = 0.25,
    incline_deg: float = 90.0,
    foot_angles_deg: ArrayLike | None = None,
    inertia: bool = True,
    samples_per_phase: int = 8,
    release_cap: float = 1.0,
) -> Step:
    """A trot stride as a :class:`Step` (StickyBot's by default: feet 2 and 4, then 1 and 3).

    Args:
        robot: its ``foot_positions`` are the nominal (mid-stance) positions, m.
        stride_hz: stride frequency, Hz; speed ``stride_length * stride_hz`` m/s.
        stride_length: m per stride (StickyBot: 6 cm/s at 0.5 Hz, 0.12 m).
        duty_factor: see :func:`trot_keyframes`.
        preload: N, see :func:`trot_keyframes`.
        preload_fraction: see :func:`trot_keyframes`.
        velocity_ripple: see :func:`com_motion`.
        ripple_phase: see :func:`com_motion`.
        incline_deg: degrees.
        foot_angles_deg: ``(n_feet,)`` degrees (default 0).
        inertia: include the body's acceleration (False: quasi-static, same positions).
        samples_per_phase: samples per phase between keyframes.
        release_cap: N, see :class:`Step`.

    A stance foot is fixed on the surface, so in the body frame it moves down
    by the body's travel, centred on its nominal position at mid-stance; a
    swinging foot moves back up linearly (it carries no force).
    """
    if not stride_hz > 0:
        raise ValueError(f"stride_hz must be > 0 Hz; got {stride_hz}")
    if not stride_length >= 0:
        raise ValueError(f"stride_length must be >= 0 m; got {stride_length}")
    if not release_cap > 0:
        raise ValueError(f"release_cap must be > 0 N; got {release_cap}")
    if not 0 <= velocity_ripple <= 1:
        raise ValueError(f"velocity_ripple must lie in [0, 1]; got {velocity_ripple}")
    if not 0 <= ripple_phase < 1:
        raise ValueError(f"ripple_phase must lie in [0, 1) (a fraction of a step); got {ripple_phase}")
    n = robot.n_feet
    T = 1.0 / stride_hz
    keys = trot_keyframes(
        n, pairs, stride_period=T, duty_factor=duty_factor, preload=preload, preload_fraction=preload_fraction
    )
    t, mode, pre, rel, labels = schedule(keys, samples_per_phase)
    y_c, _, a_y = com_motion(t, stride_hz, stride_length, velocity_ripple, ripple_phase)
    nominal = np.asarray(robot.foot_positions, float)
    pos = np.repeat(nominal[None], len(t), 0)
    beta = duty_factor
    for j in range(n):
        # Foot j's touchdown phase: pair 1 at 0, pair 2 at T/2 (other feet stay planted).
        td = 0.0 if j in pairs[0] else (T / 2 if j in pairs[1] else None)
        if td is None:
            pos[:, j, 1] = nominal[j, 1]
            continue
        tau = np.mod(t - td, T)
        # A swinging foot belongs to the stance before it (at t = T, tau wraps to 0).
        tau = np.where((mode[:, j] == SWING) & (tau <= beta * T), tau + T, tau)
        t_mid = t - tau + beta * T / 2
        stance_y = nominal[j, 1] + com_motion(t_mid, stride_hz, stride_length, velocity_ripple, ripple_phase)[0] - y_c
        lift_y = nominal[j, 1] + (
            com_motion(t_mid, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
            - com_motion(t_mid + beta * T / 2, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
        )
        land_y = nominal[j, 1] + (
            com_motion(t_mid + T, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
            - com_motion(t_mid + T - beta * T / 2, stride_hz, stride_length, velocity_ripple, ripple_phase)[0]
        )
        u = np.clip((tau - beta * T) / ((1 - beta) * T), 0.0, 1.0)
        in_stance = mode[:, j] != SWING
        pos[:, j, 1] = np.where(in_stance, stance_y, lift_y + u * (land_y - lift_y))
    ang = np.zeros(n) if foot_angles_deg is None else np.asarray(foot_angles_deg, float)
    if ang.shape != (n,):
        raise ValueError(f"foot_angles_deg must have shape (n_feet,) = ({n},) in degrees; got {ang.shape}")
    acc = np.zeros((len(t), 3))
    if inertia:
        acc[:, 1] = a_y
    return Step(
        t=t,
        mode=mode,
        preload=pre,
        release=rel,
        foot_positions=pos,
        foot_angles_deg=np.repeat(ang[None], len(t), 0),
        incline_deg=np.full(len(t), float(incline_deg)),
        com_accel=acc,
        release_cap=np.asarray(float(release_cap)),
        labels=labels,
    )
