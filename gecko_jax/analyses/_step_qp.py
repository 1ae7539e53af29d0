"""The climbing step's settings, its solution, and one sample as a switchable-row QP over
``x = (C, d)`` (the contact unknowns and the margin), batched over samples: the solve behind
:mod:`gecko_jax.analyses.gait`, which validates a step and drives this in chunks.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..model import scene as sc
from ..model import statics
from ..model.contact import PolyhedralLimit
from ..model.pads import Pad
from ..model.robot import Robot
from ..model.scene import Scene
from ..numerics.pytree import pytree_dataclass
from ..solve.barrier_qp import QP, QPSettings, affine_point, solve_qp
from ..solve.barrier_qp import matvec as _mv
from ..solve.solution import Status
from .steps import PRELOAD, RELEASE, STANCE, SWING


@dataclasses.dataclass(frozen=True)
class GaitSettings:
    """Static settings of the step solves (hashable).

    Attributes:
        t_final: barrier parameter of the returned point; the gap bound is
            ``m / t_final`` (N for the margin, N^2 for the effort; ``m`` active rows).
        max_iter: Newton steps per phase (feasibility, max margin, least effort).
        growth: factor of the barrier schedule (t grows by it once centred).
        chunk_samples: samples per compiled solve: every call is cut into (padded)
            chunks of this size, so steps of any length share one compilation.
        phase1_eps: weight (1/N^2 relative to the feasibility margin, N) of
            the small proximal term that keeps the feasibility phase's Newton
            systems regular along forces no row constrains.
    """

    t_final: float = 1.0e6
    max_iter: int = 400
    growth: float = 10.0
    phase1_eps: float = 1e-6
    chunk_samples: int = 64

    def __post_init__(self):
        QPSettings(t_final=self.t_final, max_iter=self.max_iter, growth=self.growth)
        if int(self.chunk_samples) < 1:
            raise ValueError(f"GaitSettings.chunk_samples must be >= 1; got {self.chunk_samples}")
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


def step_structure(robot: Robot, A, p, lateral_internal: bool, foot_pad: Pad | None = None) -> sc.Structure:
    """The structure of every sample's scene (:func:`gecko_jax.model.scene.from_robot`, its feet pads where
    ``foot_pad`` is given): one compilation each."""
    n = robot.n_feet
    limit = PolyhedralLimit(A, p) if np.ndim(A) == 2 else [PolyhedralLimit(A[i], p[i]) for i in range(n)]
    tail = None if robot.tail_position is None else np.zeros(3)
    template = Robot(np.zeros((n, 3)), 1.0, tail)
    scene = sc.from_robot(template, limit, 0.0, np.zeros(n), lateral_internal=lateral_internal, tail="row")
    if foot_pad is not None:
        scene = _with_pad_feet(scene, foot_pad, np.zeros((n, 3)), np.zeros(n), np)
    return scene.structure()


def _placed_pad(pad: Pad, position, phi_rad, name: str, xp=jnp) -> Pad:
    """``pad`` (built in its foot's frame, about the origin) at a foot ``position`` turned by ``phi_rad`` about Z."""
    R = statics.foot_rotation(phi_rad) if xp is jnp else np.asarray(statics.foot_rotation(phi_rad))
    return pad.replace(
        position=xp.asarray(position) + R @ xp.asarray(pad.position),
        rotation=R @ xp.asarray(pad.rotation),
        tile_positions=xp.asarray(position) + xp.asarray(pad.tile_positions) @ R.T,
        tile_rotations=xp.einsum("ij,tjk->tik", R, xp.asarray(pad.tile_rotations)),
        name=name,
    )


def _with_pad_feet(scene: Scene, pad: Pad, positions, phi_rad, xp=jnp) -> Scene:
    """The scene with every foot (the contacts before the tail) replaced by ``pad`` placed at it."""
    n = positions.shape[0]
    feet = tuple(_placed_pad(pad, positions[i], phi_rad[i], f"foot{i + 1}", xp).contacts()[0] for i in range(n))
    return scene.replace(contacts=feet + tuple(scene.contacts[n:]))


def _normal_scale(lay: sc.Structure, foot_pad) -> float:
    """A foot's normal force per unit of its normal unknown: a shared pad's unknown is one tile's force."""
    return float(foot_pad.n_tiles) if foot_pad is not None and foot_pad.load_model == "shared" else 1.0


def _has_tail(st: sc.Structure) -> bool:
    return st.names[-1] == "tail"


def _n_feet(st: sc.Structure) -> int:
    return st.n_contacts - int(_has_tail(st))


def _q(st: sc.Structure) -> int:
    """Unknowns per foot (3, or 2 fore-aft only; a pad foot's: 6 elastic, 3 shared)."""
    return st.contacts[0].q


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
    foot_pad = robot.get("foot_pad")
    if foot_pad is not None:
        scene = _with_pad_feet(scene, foot_pad, sample["foot_positions"], jnp.deg2rad(sample["foot_angles_deg"]))
    A_hat, p_hat = statics.scene_rows(scene)  # (n k [+ 1], nc): feet, then the tail's F_N >= 0
    k = lay.contacts[0].n_rows
    nz = _normal_scale(lay, foot_pad)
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
    # The unknown of a foot's normal force: its body-frame z, or a pad's contact-frame N (the same axis).
    zi = q - 1 if foot_pad is None else 2
    cap_rows = jnp.zeros((n, n * q), dt).at[jnp.arange(n), jnp.arange(n) * q + zi].set(-nz)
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
    held = pre if foot_pad is None else pre / nz  # (point feet: the very program as before pads)
    fix_val = jnp.where(jnp.arange(n * q) % q == zi, jnp.repeat(jnp.where(mode == PRELOAD, held, 0.0), q), 0.0)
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
        .set(jnp.tile(_inplane_weights(lay, robot.get("foot_pad"), dt), _n_feet(lay)))
    )
    sol = solve_qp(QP(zeros, 2.0 * inplane, Gmh, hmh, wmh, r["E"], r["e"], r["act"]), x3, qs)
    solved = jnp.where(sol.converged, Status.SOLVED, Status.NOT_CONVERGED)
    status = jnp.where(
        prior["status"] != Status.SOLVED, prior["status"], jnp.where(~reachable, Status.FLOOR_UNREACHABLE, solved)
    )
    iters = prior["iterations"] + sol.iterations
    return phase_out(sol, jnp.sum(inplane * sol.x * sol.x), iters, status), prior


def _inplane_weights(lay: sc.Structure, foot_pad, dt):
    """``(q,)`` a foot's effort weights on its unknowns: its in-plane force squared (a pad's F_L, F_T; a
    shared pad's unknown is one tile's force, n of them); moments and the normal weigh nothing."""
    q = _q(lay)
    if foot_pad is None:
        return jnp.asarray([1.0] * (q - 1) + [0.0], dt)
    nz = _normal_scale(lay, foot_pad)
    return jnp.asarray([nz * nz, nz * nz] + [0.0] * (q - 2), dt)


def _unpack(x, phi_deg, lay: sc.Structure, foot_pad=None):
    C = x[..., : lay.n_unknowns]
    R = statics.foot_rotation(jnp.deg2rad(phi_deg))
    if foot_pad is not None:
        n, q = _n_feet(lay), _q(lay)
        # A pad foot's first three unknowns are its force in its frame (L, T, N turned by phi about Z).
        pad_frame = _normal_scale(lay, foot_pad) * C[..., : n * q].reshape(C.shape[:-1] + (n, q))[..., :3]
        # The pad's frame in the foot's is a turn about Z (checked in _prepare): (F_L, F_T, F_N) in the foot's.
        foot = jnp.einsum("ij,...fj->...fi", jnp.asarray(foot_pad.rotation), pad_frame)
        tail = C[..., -1] if _has_tail(lay) else jnp.zeros(C.shape[:-1], C.dtype)
        return jnp.einsum("...fij,...fj->...fi", R, foot), foot, tail
    feet, tail = statics.unpack_forces(C, _n_feet(lay), _has_tail(lay), lay.lateral_internal)
    return feet, jnp.sum(R * feet[..., :, None], axis=-2), tail


def _solve_unchecked(robot_arrays, A, p, samples, lay: sc.Structure, settings: GaitSettings, prior=None):
    def one(sample, pr):
        rob = dict(robot_arrays, foot_positions=sample["foot_positions"])
        return _solve_sample(sample, rob, A, p, lay, settings, pr)

    out, aux = jax.vmap(one)(samples, prior)
    feet, feet_foot, tail = _unpack(out["x"], samples["foot_angles_deg"], lay, robot_arrays.get("foot_pad"))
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
solve_samples = jax.jit(_solve_unchecked, static_argnames=("lay", "settings"))


def effort(forces_body):
    """Actuator effort, N^2: the sum over feet of the squared in-plane force."""
    return jnp.sum(forces_body[..., :2] ** 2, axis=(-1, -2))
