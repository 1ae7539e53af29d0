"""The committed hold probability: forces chosen **before** the strengths are known
(docs/risk.md; the random-strength model of :mod:`.risk`).

``max log P_hold(F) = sum_c log Phi(min_j (a_j . f_c - pbar_j) / sigma_j)`` over the forces in
equilibrium, every row with ``sigma_j = 0`` a hard constraint: a concave program (``log Phi`` is
increasing and concave, a minimum of affine maps is concave), written with one score ``t_c``
per contact (``t_c <= (a_j . f - pbar_j) / sigma_j``) and solved by a log-barrier method.
"""

from __future__ import annotations

import math
import typing

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import log_ndtr
from jax.typing import ArrayLike

from ..model import scene as sc
from ..model import statics
from ..model.scene import Scene
from ..model.validation import check_scene, is_concrete
from ..numerics.pytree import pytree_dataclass
from ..solve import BarrierSettings, Certified
from .margin import solve_scene
from .risk import check_p_std

__all__ = ["CommittedProbability", "committed_probability"]

#: The barrier weights: from ``MU_START`` down by ``MU_FACTOR`` a stage to ``MU_FINAL``; the
#: optimum's gap bound is ``m MU_FINAL`` (m rows) at a centred point.
MU_START, MU_FACTOR, MU_FINAL = 1.0, 0.2, 1e-10
#: Damped Newton steps a barrier stage takes at most, and the backtracking halvings a step tries.
NEWTON_STEPS, BACKTRACKS = 30, 40
#: The last stage is centred at this squared Newton decrement. The value's error is of the
#: decrement's square, but the multipliers' (the gradient's) is of the gradient's residual,
#: which the barrier's curvature ``mu / s^2`` on the binding rows hides from the decrement:
#: so close to the rounding floor (~1e-24).
CENTRED = 1e-20
#: An earlier stage is centred at this squared decrement (its point only starts the next).
STAGE_CENTRED = 1e-6
#: ``converged`` wants the final squared decrement at most this.
CONVERGED = 1e-16


@pytree_dataclass
class CommittedProbability(Certified):
    """:func:`committed_probability`'s answer; every array has the scene's batch shape ``(...)`` in front.

    Attributes:
        log_p: ``log P_hold`` of the best forces (natural log); differentiable (envelope theorem).
        p: ``exp(log_p)``.
        log_p_upper: the optimum's bound, ``log_p + m mu_final`` (the barrier's duality gap at a
            centred point, ``m`` the rows); ``log_p <= log P* <= log_p_upper``.
        forces: ``(..., n_contacts, 3)`` the committed forces, each contact's frame, N.
        scores: ``(..., n_contacts)`` each contact's ``min_j (a_j . f - pbar_j) / sigma_j``
            (its hold probability is ``Phi(score)``; ``inf`` for a contact without random rows).
        converged: the final stage centred (squared Newton decrement ``<=`` :data:`CONVERGED`)
            and every number finite; False also where the deterministic rows admit no strictly
            feasible force (``log_p`` then ``-inf``).
    """

    log_p: typing.Any
    p: typing.Any
    log_p_upper: typing.Any
    forces: typing.Any
    scores: typing.Any
    converged: typing.Any


class _Rows(typing.NamedTuple):
    """One scene's rows for the committed program: unit rows ``A (m, nC)``, ``pbar (m,)``, N; their
    sigma ``sig (m,)`` scaled alike (a score ``(a . C - p) / sigma`` does not change); ``rand (m,)``
    the random rows; ``onehot (m, n)`` each row's contact; ``has (n,)`` the contacts with a random
    row; the equilibrium ``W C = b``."""

    A: typing.Any
    p: typing.Any
    sig: typing.Any
    rand: typing.Any
    onehot: typing.Any
    has: typing.Any
    W: typing.Any
    b: typing.Any

    def slacks(self, C, t):
        """``(m,)``: a random row's ``score - t_c`` (in sigmas), a deterministic row's distance (N)."""
        dist = self.A @ C - self.p
        return jnp.where(self.rand, dist / jnp.where(self.rand, self.sig, 1.0) - self.onehot @ t, dist)

    def objective(self, t):
        """``sum_c log Phi(t_c)`` over the contacts with a random row."""
        return jnp.sum(jnp.where(self.has, log_ndtr(t), 0.0))


def _rows(scene: Scene, p_std) -> _Rows:
    A, p = statics.scene_rows(scene)
    norms = jnp.concatenate([statics.row_norms(c) for c in scene.contacts])
    sig = jnp.concatenate([jnp.asarray(s, A.dtype) for s in p_std]) / norms
    owner = np.concatenate([np.full(c.n_rows, i) for i, c in enumerate(scene.contacts)])
    onehot = jnp.asarray(owner[:, None] == np.arange(scene.n_contacts)[None], A.dtype)
    rand = sig > 0
    has = jnp.any(rand[:, None] & (onehot > 0), axis=0)
    W, b = statics.scene_equilibrium(scene)
    return _Rows(A, p, sig, rand, onehot, has, W, b)


class _State(typing.NamedTuple):
    x: typing.Any  # (nullspace coordinates, scores)
    mu: typing.Any
    dec: typing.Any  # the last step's squared Newton decrement
    steps: typing.Any  # in this stage
    it: typing.Any


class _Backtrack(typing.NamedTuple):
    step: typing.Any  # the step length tried
    halvings: typing.Any


class _Optimum(typing.NamedTuple):
    """:func:`_solve_one`'s answer: the unknowns ``C``, the scores ``t``, the rows' multipliers ``lam``,
    the last squared Newton decrement ``dec``, the objective ``value`` at ``t`` and ``has`` (the
    contacts with a random row)."""

    C: typing.Any
    t: typing.Any
    lam: typing.Any
    dec: typing.Any
    value: typing.Any
    has: typing.Any


def _solve_one(scene: Scene, p_std, C0) -> _Optimum:
    """The barrier solve of one scene from forces ``C0 (nC,)`` that hold every deterministic row
    strictly."""
    rows = _rows(scene, p_std)
    # Equilibrium's nullspace: C = C0 + N y.
    N = jnp.linalg.svd(rows.W)[2][rows.W.shape[0] :].T
    k = N.shape[1]

    def psi(x, mu):
        t = x[k:]
        # A contact without a random row keeps its (unused) score at 0.
        obj = rows.objective(t) - 0.5 * jnp.sum(jnp.where(rows.has, 0.0, t**2))
        return obj + mu * jnp.sum(jnp.log(rows.slacks(C0 + N @ x[:k], t)))

    def feasible(x):
        return jnp.all(rows.slacks(C0 + N @ x[:k], x[k:]) > 0)

    s0 = rows.slacks(C0, jnp.zeros(scene.n_contacts, C0.dtype))
    t0 = jnp.min(jnp.where(rows.rand[:, None] & (rows.onehot > 0), s0[:, None], jnp.inf), axis=0) - 1.0
    x0 = jnp.concatenate([jnp.zeros(k, C0.dtype), jnp.where(rows.has, t0, 0.0)])
    grad, hess = jax.grad(psi), jax.hessian(psi)

    def newton(x, mu):
        g = grad(x, mu)
        dx = -jnp.linalg.solve(hess(x, mu), g)
        dec2 = jnp.dot(g, dx)  # g^T (-H)^{-1} g >= 0: H is negative definite (a concave program)
        f0 = psi(x, mu)

        def ok(a):
            xn = x + a * dx
            val = psi(xn, mu)
            # Armijo's test, but for a step whose predicted gain (dec2 / 2) is below the value's
            # rounding, where only feasibility is tested (the step is Newton's, quadratic).
            return feasible(xn) & jnp.isfinite(val) & ((val >= f0 + 0.25 * a * dec2) | (dec2 <= 1e-12))

        back = jax.lax.while_loop(
            lambda st: ~ok(st.step) & (st.halvings < BACKTRACKS),
            lambda st: _Backtrack(st.step * 0.5, st.halvings + 1),
            _Backtrack(1.0 + 0.0 * dec2, 0),
        )
        a = back.step
        good = ok(a) & jnp.isfinite(dec2)
        return jnp.where(good, x + a * dx, x), jnp.where(good, dec2, jnp.inf)

    # One loop over every Newton step (one step compiled): the weight falls by MU_FACTOR once a
    # stage is centred or has taken NEWTON_STEPS steps.
    cap = NEWTON_STEPS * (math.ceil(math.log(MU_FINAL / MU_START) / math.log(MU_FACTOR)) + 1)

    def body(st: _State) -> _State:
        x, dec = newton(st.x, st.mu)
        last = st.mu <= MU_FINAL
        centred = (dec <= jnp.where(last, CENTRED, STAGE_CENTRED)) | (st.steps + 1 >= NEWTON_STEPS)
        down = centred & ~last
        # A new weight's stage starts uncentred (its own decrement is not known yet).
        return _State(
            x,
            jnp.where(down, jnp.maximum(st.mu * MU_FACTOR, MU_FINAL), st.mu),
            jnp.where(down, jnp.inf, dec),
            jnp.where(down, 0, st.steps + 1),
            st.it + 1,
        )

    def cond(st: _State):
        done = (st.mu <= MU_FINAL) & ((st.dec <= CENTRED) | (st.steps >= NEWTON_STEPS))
        return ~done & (st.it < cap)

    inf = jnp.asarray(jnp.inf, C0.dtype)
    st = jax.lax.while_loop(cond, body, _State(x0, jnp.asarray(MU_START, C0.dtype), inf, 0, 0))
    C, t = C0 + N @ st.x[:k], st.x[k:]
    lam = st.mu / rows.slacks(C, t)
    # NOTE: mu / s is each multiplier to the accuracy of the slack's centring; the score's
    # stationarity, phi'(t_c) = the sum of its contact's random multipliers, is exact: a
    # contact's random multipliers are scaled to it (their shares kept).
    share = rows.onehot.T @ jnp.where(rows.rand, lam, 0.0)
    dphi = jax.grad(lambda tt: jnp.sum(log_ndtr(tt)))(t)
    scale = jnp.where(rows.has & (share > 0), dphi / jnp.where(share > 0, share, 1.0), 1.0)
    lam = jnp.where(rows.rand, lam * (rows.onehot @ scale), lam)
    return _Optimum(C, t, lam, st.dec, rows.objective(t), rows.has)


@jax.jit
def _solve_batch(flat: Scene, sig, C0):
    """:func:`_solve_one` over a flat batch (one compilation per structure)."""
    return jax.vmap(_solve_one)(flat, sig, C0)


def _unknowns(scene: Scene, wrenches_body):
    """The stacked unknowns ``C (nC,)`` of body-frame contact forces and moments ``(n, 6)`` (the moment a
    pad's, about its point; each basis has full column rank)."""
    out = []
    for c, w in zip(scene.contacts, wrenches_body, strict=True):
        Bb, _ = statics.contact_unknowns(c)
        f = w if c.basis_frame == "wrench" else w[:3]
        out.append(jnp.linalg.solve(Bb.T @ Bb, Bb.T @ f))
    return jnp.concatenate(out)


def _wrenches(flat: Scene, sol):
    """``(B, n, 6)`` each contact's body-frame force and moment (about its point) of a flat batch's solution."""
    R = jnp.stack([jnp.broadcast_to(c.rotation, sol.moments.shape[:1] + (3, 3)) for c in flat.contacts], 1)
    return jnp.concatenate([sol.forces_body, jnp.einsum("bnij,bnj->bni", R, sol.moments)], -1)


def _lagrangian(scene: Scene, p_std, C, t, lam):
    """The Lagrangian at the optimum with its point and multipliers held: its gradient in the
    scene and ``p_std`` is the optimum's (envelope theorem)."""
    rows = _rows(scene, p_std)
    # The equality multipliers: stationarity in C, lam^T ds/dC + nu^T W = 0, by least squares.
    gC = jax.grad(lambda CC: jnp.sum(lam * rows.slacks(CC, t)))(jax.lax.stop_gradient(C))
    nu = jax.lax.stop_gradient(-jnp.linalg.lstsq(rows.W.T, gC)[0])
    return rows.objective(t) + jnp.sum(lam * rows.slacks(C, t)) + jnp.dot(nu, rows.W @ C - rows.b)


def _start(flat: Scene, sig, settings: BarrierSettings):
    """Phase one: the margin LP's forces with the random rows moved out of the way (8 sigma;
    where that leaves no positive margin, far), and whether the deterministic rows hold strictly."""

    def relax(shift):
        return flat.replace(
            contacts=tuple(
                c.replace(p=jnp.asarray(c.p) - jnp.where(s > 0, shift(s), 0.0))
                for c, s in zip(flat.contacts, sig, strict=True)
            )
        )

    near = solve_scene(relax(lambda s: 8.0 * s), settings=settings)
    use_near = near.converged & (near.lower > 0)
    if is_concrete(use_near) and bool(np.all(np.asarray(use_near))):
        return _wrenches(flat, near), use_near
    weight = jnp.max(flat.mass * flat.gravity_magnitude)
    load = jnp.max(jnp.abs(jnp.concatenate([jnp.ravel(c.p) for c in flat.contacts]))) + weight
    far = solve_scene(relax(lambda s: 1e3 * (1.0 + load)), settings=settings)
    forces = jnp.where(use_near[:, None, None], _wrenches(flat, near), _wrenches(flat, far))
    return forces, use_near | (far.converged & (far.lower > 0))


def committed_probability(
    scene: Scene, p_std: typing.Sequence[ArrayLike], *, settings: BarrierSettings | None = None
) -> CommittedProbability:
    """The largest probability that the stance holds with forces chosen **before** the strengths
    are known (the module's program).

    Solved by a log-barrier method in the equilibrium's nullspace (damped Newton, backtracking,
    weights :data:`MU_START` to :data:`MU_FINAL`) with the exact ``log Phi``
    (``jax.scipy.special.log_ndtr``), started from the margin LP's forces with the random rows
    set aside (:func:`solve_scene`; the deterministic rows must hold strictly). The bound:
    ``log_p <= log P* <= log_p + m mu_final`` at a centred point.

    NOTE: the Newton system is dense in the nullspace (``O(n^3)``): this first version serves
    tens of contacts, not the block form's hundreds.

    Differentiable in the scene and ``p_std`` (the envelope theorem on the barrier problem's
    Lagrangian). Batched over the scene's batch by ``vmap``.

    Args:
        scene: unbatched or batched ``(...)``.
        p_std: one ``(k,)`` array of sigmas per contact, N (:func:`~.risk.check_p_std`).
        settings: of the phase-one margin LP; default ``BarrierSettings.exact()``.

    Raises:
        ValueError: on a bad ``p_std``, before any solve.
    """
    check_scene(scene)
    p_std = check_p_std(scene, p_std)
    settings = BarrierSettings.exact() if settings is None else settings
    batch = sc.batch_shape(scene)
    size = math.prod(batch)
    dtype = jnp.result_type(float)
    flat = sc.broadcast_flat(scene, batch or (1,), dtype)
    sig = tuple(
        jnp.broadcast_to(jnp.asarray(s, dtype), batch + (c.n_rows,)).reshape(size, c.n_rows)
        for c, s in zip(scene.contacts, p_std, strict=True)
    )
    held = jax.lax.stop_gradient
    forces0, feasible = _start(held(flat), held(sig), settings)
    C0 = jax.vmap(_unknowns)(held(flat), forces0)
    opt = jax.tree_util.tree_map(held, _solve_batch(held(flat), held(sig), C0))
    L = jax.vmap(_lagrangian)(flat, sig, opt.C, opt.t, opt.lam)
    log_p = jnp.where(feasible, opt.value + (L - held(L)), -jnp.inf)
    out = CommittedProbability(
        log_p,
        jnp.exp(log_p),
        log_p + scene.n_rows * MU_FINAL,
        jax.vmap(lambda s, CC: statics.scene_forces(s, CC)[0])(held(flat), opt.C),
        jnp.where(opt.has, opt.t, jnp.inf),
        feasible & (opt.dec <= CONVERGED) & jnp.isfinite(opt.value),
    )
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)
