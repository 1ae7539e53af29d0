"""Risk: how likely a stance is to hold when contact strength is random, and what it keeps when
contacts are lost (docs/model.md, "Random strength"; issue 43, first part).

The model: a contact's limit rows ``A f >= p`` have random right-hand sides
``p_j = pbar_j + sigma_j xi_c``, ``sigma_j >= 0`` N per row (``p_std``), one standard normal
``xi_c`` per contact (a weaker pad, ``xi_c > 0``, is weaker in every row that carries strength),
contacts independent. Every answer here is the one margin LP (:func:`~.margin.solve_scene`) on
scenes built from it:

* :func:`chance_margin`: the largest margin such that every contact holds with probability
  ``>= 1 - eps`` on its own (exact for this model: ``p_j -> pbar_j + sigma_j Phi^-1(1 - eps)``),
  certified and differentiable as the margin is;
* :func:`hold_probability`: the **adaptive** probability ``P(margin(xi) >= floor)`` (the robot
  chooses its forces after the strengths are realized) by Monte Carlo, every sample a certified
  solve, with Wilson's score interval; :func:`smoothed_hold_probability`, its differentiable
  estimate on fixed samples;
* :func:`contingency`: the margin with every set of ``k`` contacts removed (N-k), the worst set
  named.

* :func:`committed_probability`: the **committed** probability (the forces chosen before the
  strengths are known), ``max sum_c log Phi(score_c)``, a concave program solved by a barrier
  method with the exact ``log Phi``, bounded, differentiable (envelope theorem).

Not here yet: the experiments and the ReachBot case of issue 43.
"""

from __future__ import annotations

import itertools
import math
import typing

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri
from jax.typing import ArrayLike, DTypeLike

from ..model import scene as sc
from ..model.scene import Scene
from ..model.validation import check_scene, is_concrete
from ..numerics.pytree import pytree_dataclass
from ..solve import BarrierSettings
from ..solve.solution import SceneSolution
from .margin import solve_scene

__all__ = [
    "HoldProbability",
    "CommittedProbability",
    "Contingency",
    "MIN_SAMPLES",
    "check_p_std",
    "strength_scene",
    "chance_margin",
    "hold_probability",
    "committed_probability",
    "smoothed_hold_probability",
    "wilson_interval",
    "contingency",
]

#: Fewest Monte Carlo samples :func:`hold_probability` takes: below it the binomial interval is
#: too wide to tell a design from a coin.
MIN_SAMPLES = 100


def check_p_std(scene: Scene, p_std: typing.Sequence[ArrayLike]) -> tuple:
    """``p_std`` as a tuple of float arrays, one ``(k,)`` (or ``(..., k)``) per contact of ``scene``.

    Raises:
        ValueError: naming the contact and the accepted range, for a wrong count or shape, a
            value that is not finite or a negative one.
    """
    if isinstance(p_std, (str, bytes)) or not isinstance(p_std, typing.Sequence):
        raise ValueError(
            f"p_std must be a sequence of one array per contact ({scene.n_contacts}); got {type(p_std).__name__}"
        )
    if len(p_std) != scene.n_contacts:
        raise ValueError(f"p_std must have one entry per contact ({scene.n_contacts}); got {len(p_std)}")
    out = []
    for i, (c, s) in enumerate(zip(scene.contacts, p_std, strict=True)):
        who = f"p_std[{i}] (contact {c.name or i!r})"
        s = jnp.asarray(s, jnp.result_type(float))
        if s.ndim == 0 or s.shape[-1] != c.n_rows:
            raise ValueError(f"{who} must have one sigma per row of the contact ({c.n_rows}); got shape {s.shape}")
        if not is_concrete(s):
            out.append(s)
            continue
        v = np.asarray(s)
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{who} must be finite (N); got {v}")
        if np.any(v < 0):
            raise ValueError(f"{who} must be >= 0 N (a standard deviation); got {v}")
        out.append(s)
    return tuple(out)


def strength_scene(scene: Scene, p_std: typing.Sequence[ArrayLike], xi: ArrayLike) -> Scene:
    """``scene`` with every contact's rows at ``p_j = pbar_j + sigma_j xi_c``.

    Args:
        scene: the nominal scene (``pbar``: its rows' ``p``), unbatched or batched ``(...)``.
        p_std: one ``(k,)`` array of sigmas, N, per contact (:func:`check_p_std`).
        xi: ``(..., n_contacts)`` standard scores, one per contact; its leading axes batch the
            result (broadcast against the scene's).
    """
    xi = jnp.asarray(xi)
    contacts = tuple(
        c.replace(p=jnp.asarray(c.p) + jnp.asarray(s) * xi[..., i, None])
        for i, (c, s) in enumerate(zip(scene.contacts, p_std, strict=True))
    )
    return scene.replace(contacts=contacts)


def _check_eps(eps):
    v = np.asarray(eps, float) if is_concrete(eps) else None
    if v is not None and not np.all((v > 0) & (v < 0.5)):
        raise ValueError(f"eps must lie in (0, 0.5) (a probability of failure per contact); got {eps}")


def chance_margin(
    scene: Scene,
    p_std: typing.Sequence[ArrayLike],
    eps: ArrayLike,
    *,
    settings: BarrierSettings | None = None,
    dtype: DTypeLike | None = None,
) -> SceneSolution:
    """The largest margin, N, at which every contact holds with probability ``>= 1 - eps``.

    For one normal per contact the chance constraint is exact: a contact holds at forces ``f``
    with probability ``Phi(min_j (a_j . f - pbar_j) / sigma_j)``, which is ``>= 1 - eps`` iff
    every row holds at ``p_j = pbar_j + sigma_j Phi^-1(1 - eps)``. So this is the margin LP with
    those rows, certified (bracket, flags) and differentiable as :func:`solve_scene` is. A margin
    ``>= 0`` means forces exist with which each contact, on its own, fails with probability at
    most ``eps``; the joint probability over ``n`` contacts is then at least ``1 - n eps``
    (Boole's inequality).

    Args:
        eps: failure probability per contact, in ``(0, 0.5)`` (scalar, or an array that
            broadcasts against the scene's batch).
        settings: as :func:`solve_scene`.
        dtype: as :func:`solve_scene`.
    """
    check_scene(scene)
    p_std = check_p_std(scene, p_std)
    _check_eps(eps)
    z = ndtri(1.0 - jnp.asarray(eps, jnp.result_type(float)))
    xi = jnp.broadcast_to(z[..., None], z.shape + (scene.n_contacts,))
    return solve_scene(strength_scene(scene, p_std, xi), settings=settings, dtype=dtype)


def wilson_interval(successes, trials, confidence: float = 0.95):
    """Wilson's score interval ``(lo, hi)`` for a binomial proportion (numpy, elementwise)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1); got {confidence}")
    k = np.asarray(successes, float)
    n = np.asarray(trials, float)
    z = float(ndtri(0.5 + confidence / 2.0))
    p = k / n
    denom = 1.0 + z**2 / n
    centre = (p + z**2 / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


@pytree_dataclass
class HoldProbability:
    """:func:`hold_probability`'s answer; every array has the scene's batch shape ``(...)``.

    Attributes:
        p: the share of samples whose certified margin holds the floor (``lower >= floor``).
        ci_low, ci_high: Wilson's score interval at ``confidence``; ``ci_high`` counts the
            undecided samples as holding, so the interval covers them too.
        holds: samples certified to hold; falls: certified to fail (``upper < floor``);
            undecided: the rest (the bracket straddles the floor, or not converged).
        samples: ``S``; seed: the sampler's seed; confidence: the interval's level.
    """

    p: typing.Any
    ci_low: typing.Any
    ci_high: typing.Any
    holds: typing.Any
    falls: typing.Any
    undecided: typing.Any
    samples: int = 0
    seed: int = 0
    confidence: float = 0.95


def hold_probability(
    scene: Scene,
    p_std: typing.Sequence[ArrayLike],
    *,
    floor: float = 0.0,
    samples: int = 100_000,
    seed: int = 0,
    confidence: float = 0.95,
    settings: BarrierSettings | None = None,
) -> HoldProbability:
    """The adaptive probability that the stance holds, ``P(margin(xi) >= floor)``, by Monte Carlo.

    Adaptive: the forces are chosen after the strengths are realized (each sample is its own
    margin LP), so this is at least any probability of forces chosen beforehand. Every sample
    is one point of one batched, certified solve (default: the exact LP, whose bracket decides
    each sample against the floor).

    Args:
        scene: the nominal stance, unbatched or batched ``(...)`` (``samples`` points each).
        p_std: one ``(k,)`` array of sigmas per contact, N (:func:`check_p_std`).
        floor: N; a sample holds when its certified margin is ``>= floor``.
        samples: Monte Carlo samples per stance, ``>= MIN_SAMPLES``.
        seed: of ``numpy.random.default_rng``: the same seed draws the same strengths.
        confidence: the interval's level, in ``(0, 1)``.
        settings: of the solve; default ``BarrierSettings.exact()``.

    Raises:
        ValueError: on a bad ``p_std``, floor, sample count or confidence, before any solve.
    """
    check_scene(scene)
    p_std = check_p_std(scene, p_std)
    if not (isinstance(samples, (int, np.integer)) and samples >= MIN_SAMPLES):
        raise ValueError(f"samples must be an integer >= {MIN_SAMPLES}; got {samples!r}")
    if not np.isfinite(floor):
        raise ValueError(f"floor must be finite (N); got {floor}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1); got {confidence}")
    settings = BarrierSettings.exact() if settings is None else settings
    batch = sc.batch_shape(scene)
    xi = np.random.default_rng(seed).standard_normal((samples,) + batch + (scene.n_contacts,))
    sol = solve_scene(strength_scene(scene, p_std, xi), settings=settings)
    lower, upper, ok = (np.asarray(x) for x in (sol.lower, sol.upper, sol.converged))
    hold = ok & (lower >= floor)
    fall = ok & (upper < floor)
    holds, falls = hold.sum(0), fall.sum(0)
    undecided = samples - holds - falls
    lo, _ = wilson_interval(holds, samples, confidence)
    _, hi = wilson_interval(holds + undecided, samples, confidence)
    return HoldProbability(holds / samples, lo, hi, holds, falls, undecided, samples, seed, confidence)


def smoothed_hold_probability(
    scene: Scene,
    p_std: typing.Sequence[ArrayLike],
    xi: ArrayLike,
    *,
    floor: float = 0.0,
    tau: float = 0.05,
    settings: BarrierSettings | None = None,
):
    """A differentiable estimate of :func:`hold_probability` on fixed samples ``xi (S, ..., n_contacts)``:
    ``mean_s Phi((margin_s - floor) / tau)``, ``tau`` N.

    The indicator ``1[margin >= floor]`` has no useful gradient; ``Phi(./tau)`` replaces it. Its
    bias is ``E[Phi((M - floor)/tau)] - P(M >= floor) = (tau^2 / 2) rho'(floor) + O(tau^4)`` for a
    margin density ``rho`` smooth at the floor (the kernel is symmetric, so the first-order term
    cancels): it shrinks as ``tau^2``, while the estimator's variance grows as ``tau`` falls.
    Differentiable with respect to the scene and ``p_std`` (the samples are common random numbers).
    """
    check_scene(scene)
    p_std = check_p_std(scene, p_std)
    if not tau > 0:
        raise ValueError(f"tau must be > 0 N; got {tau}")
    sol = solve_scene(strength_scene(scene, p_std, xi), settings=settings)
    return jnp.mean(ndtr((sol.margin - floor) / tau), axis=0)


@pytree_dataclass
class Contingency:
    """:func:`contingency`'s answer for a scene of batch shape ``(...)`` and ``J`` subsets.

    Attributes:
        margin, lower, upper: ``(J, ...)`` N, the certified margin with the subset removed:
            ``-inf`` (all three) where the remaining contacts cannot balance the load at all;
            ``margin`` ``nan`` where a solve did not converge (flagged).
        converged: ``(J, ...)`` bool.
        worst: ``(...)`` int, the subset of the smallest margin (index into ``removed``).
        worst_margin: ``(...)`` N, its margin.
        removed: static, per subset the removed contacts' indices.
        names: static, per subset the removed contacts' names.
    """

    margin: typing.Any
    lower: typing.Any
    upper: typing.Any
    converged: typing.Any
    worst: typing.Any
    worst_margin: typing.Any
    removed: tuple = ()
    names: tuple = ()


def _balances(scene: Scene) -> tuple[bool, bool]:
    """``(full_rank, in_range)`` of a concrete scene's equilibrium on the host (every batch point)."""
    from ..model import statics

    flat = sc.broadcast_flat(scene, sc.batch_shape(scene) or (1,), np.float64)
    W, b = (np.asarray(x) for x in jax.vmap(statics.scene_equilibrium)(flat))
    sv = np.linalg.svd(W, compute_uv=False)
    full = bool(np.all(sv[:, -1] > sv[:, :1].T[0] * max(W.shape[1:]) * 1e-10))
    x = np.stack([np.linalg.lstsq(Wi, bi, rcond=None)[0] for Wi, bi in zip(W, b, strict=True)])
    resid = np.abs(np.einsum("bij,bj->bi", W, x) - b).max()
    return full, bool(resid <= 1e-9 * (1.0 + np.abs(b).max()))


def contingency(scene: Scene, k: int = 1, *, settings: BarrierSettings | None = None) -> Contingency:
    """The margin with every set of ``k`` contacts removed (contact loss, N-k).

    Subsets of one structure (which contacts remain, by model and rows) are stacked and solved
    as one batch. A subset whose remaining contacts cannot balance the load (its equilibrium
    has no solution) gets ``-inf`` margin and bracket: no force holds it, certified by the
    equilibrium's least-squares residual. One whose equilibrium is rank-deficient but
    consistent is not solved (flagged, ``nan``): the solver needs full-rank equilibrium.

    Args:
        scene: concrete, unbatched or batched ``(...)``.
        k: contacts removed at once, ``1 <= k < n_contacts``.
        settings: of the solve; default ``BarrierSettings.exact()``.

    Raises:
        ValueError: for ``k`` out of range, before any solve.
    """
    check_scene(scene)
    n = scene.n_contacts
    if not (isinstance(k, (int, np.integer)) and 1 <= k < n):
        raise ValueError(f"k must be an integer in [1, {n - 1}] (contacts removed of {n}); got {k!r}")
    settings = BarrierSettings.exact() if settings is None else settings
    batch = sc.batch_shape(scene)
    subsets = tuple(itertools.combinations(range(n), k))
    J = len(subsets)
    margin = np.full((J,) + batch, np.nan)
    lower = np.full((J,) + batch, -np.inf)
    upper = np.full((J,) + batch, np.inf)
    conv = np.zeros((J,) + batch, bool)
    groups: dict = {}
    for j, removed in enumerate(subsets):
        sub = scene.replace(contacts=tuple(c for i, c in enumerate(scene.contacts) if i not in removed))
        full, consistent = _balances(sub)
        if not consistent:
            margin[j] = lower[j] = upper[j] = -np.inf
            conv[j] = True
        elif full:
            groups.setdefault(sub.structure(), []).append((j, sub))
    for members in groups.values():
        idx = [j for j, _ in members]
        flat = [sc.broadcast_flat(s, batch or (1,), np.float64) for _, s in members]
        stacked = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *flat)  # (J_g, size, ...)
        sol = solve_scene(stacked, settings=settings)
        shape = (len(idx),) + batch
        for out, x in ((margin, sol.margin), (lower, sol.lower), (upper, sol.upper), (conv, sol.converged)):
            out[idx] = np.asarray(x).reshape(shape)
    key = np.where(np.isnan(margin), np.inf, margin)
    worst = np.argmin(key, axis=0)
    worst_margin = np.take_along_axis(margin, worst[None], 0)[0]
    names = tuple(tuple(scene.contacts[i].name or str(i) for i in r) for r in subsets)
    return Contingency(margin, lower, upper, conv, worst, worst_margin, subsets, names)


# ----------------------------------------------------------------------------
# The committed probability: forces chosen before the strengths are known.


#: The committed solve's barrier weights: from ``MU_START`` down by ``MU_FACTOR`` a stage to
#: ``MU_FINAL``; the optimum's gap bound is ``m MU_FINAL`` (m rows) at a centred point.
MU_START, MU_FACTOR, MU_FINAL = 1.0, 0.2, 1e-10
#: Damped Newton steps a barrier stage takes at most, and the backtracking halvings a step tries.
NEWTON_STEPS, BACKTRACKS = 30, 40
#: A stage is centred at this squared Newton decrement. The value's error is of the decrement's
#: square, but the multipliers' (the gradient's) is of the gradient's residual, which the
#: barrier's curvature ``mu / s^2 ~ 1e10`` on the binding rows hides from the decrement: at
#: 1e-12 a multiplier was 1.8e-4 off; at 1e-20 (near the rounding floor, ~1e-24) 1e-7.
CENTRED = 1e-20
#: ``converged`` wants the final squared decrement at most this.
CONVERGED = 1e-16
#: An earlier stage is centred at this squared decrement (its point only starts the next).
STAGE_CENTRED = 1e-6


@pytree_dataclass
class CommittedProbability:
    """:func:`committed_probability`'s answer; every array has the scene's batch shape ``(...)`` in front.

    Attributes:
        log_p: ``log P_hold`` of the best forces (natural log); differentiable (envelope theorem).
        p: ``exp(log_p)``.
        log_p_upper: the optimum's bound, ``log_p + m mu_final`` (the barrier's duality gap at a
            centred point, ``m`` the rows); ``log_p <= log P* <= log_p_upper``.
        forces: ``(..., n_contacts, 3)`` the committed forces, each contact's frame, N.
        scores: ``(..., n_contacts)`` each contact's ``min_j (a_j . f - pbar_j) / sigma_j``
            (its hold probability is ``Phi(score)``; ``inf`` for a contact without random rows).
        converged: the final stage centred (squared Newton decrement ``<=`` :data:`CONVERGED`) and every number finite;
            False also where the deterministic rows admit no strictly feasible force (``log_p``
            then ``-inf``).
    """

    log_p: typing.Any
    p: typing.Any
    log_p_upper: typing.Any
    forces: typing.Any
    scores: typing.Any
    converged: typing.Any


def _committed_data(scene: Scene, p_std):
    """One scene's ``(A (m, nC), pbar (m,), sig (m,), owner (m,), W, b)``: unit rows, their sigma
    scaled alike (the score ``(a . C - p) / sigma`` does not change), the contact of each row."""
    from ..model import statics

    A, p = statics.scene_rows(scene)
    norms = jnp.concatenate([jnp.linalg.norm(jnp.asarray(c.A), axis=-1) for c in scene.contacts])
    sig = jnp.concatenate([jnp.asarray(s, A.dtype) for s in p_std]) / norms
    owner = np.concatenate([np.full(c.n_rows, i) for i, c in enumerate(scene.contacts)])
    W, b = statics.scene_equilibrium(scene)
    return A, p, sig, owner, W, b


def _committed_one(scene: Scene, p_std, C0):
    """The barrier solve of one scene from forces ``C0 (nC,)`` that hold every deterministic row strictly."""
    A, p, sig, owner, W, b = _committed_data(scene, p_std)
    n = scene.n_contacts
    rand = sig > 0
    sig_safe = jnp.where(rand, sig, 1.0)
    onehot = jnp.asarray(owner[:, None] == np.arange(n)[None], A.dtype)  # (m, n)
    has = jnp.any(rand[:, None] & (onehot > 0), axis=0)  # (n,) a contact with a random row
    # Equilibrium's nullspace: C = C0 + N y.
    _, sv, vt = jnp.linalg.svd(W)
    r = W.shape[0]
    N = vt[r:].T
    m = A.shape[0]

    def slacks(y, t):
        C = C0 + N @ y
        dist = A @ C - p
        return jnp.where(rand, dist / sig_safe - onehot @ t, dist)

    def psi(x, mu):
        y, t = x[: N.shape[1]], x[N.shape[1] :]
        s = slacks(y, t)
        obj = jnp.sum(jnp.where(has, jax.scipy.special.log_ndtr(t), -0.5 * t**2))
        return obj + mu * jnp.sum(jnp.log(s))

    dist0 = A @ C0 - p
    t0 = jnp.min(jnp.where(rand[:, None] & (onehot > 0), (dist0 / sig_safe)[:, None], jnp.inf), axis=0) - 1.0
    t0 = jnp.where(has, t0, 0.0)
    x0 = jnp.concatenate([jnp.zeros(N.shape[1], A.dtype), t0])
    grad = jax.grad(psi)
    hess = jax.hessian(psi)

    def newton(x, mu):
        g = grad(x, mu)
        H = hess(x, mu)
        dx = -jnp.linalg.solve(H - 1e-14 * jnp.eye(H.shape[0], dtype=H.dtype), g)
        dec2 = jnp.dot(g, dx)  # g^T (-H)^{-1} g >= 0: H is negative definite (a concave program)
        f0 = psi(x, mu)

        def bt(state):
            a, _ = state
            return a * 0.5, None

        def ok(a):
            xn = x + a * dx
            s = slacks(xn[: N.shape[1]], xn[N.shape[1] :])
            val = psi(xn, mu)
            # Armijo's test, but for a step whose predicted gain (dec2 / 2) is below the value's
            # rounding, where only feasibility is tested (the step is Newton's, quadratic).
            return jnp.all(s > 0) & jnp.isfinite(val) & ((val >= f0 + 0.25 * a * dec2) | (dec2 <= 1e-12))

        def cond(state):
            a, k = state
            return (~ok(a)) & (k < BACKTRACKS)

        a, _ = jax.lax.while_loop(cond, lambda st: (st[0] * 0.5, st[1] + 1), (jnp.asarray(1.0, A.dtype), 0))
        good = ok(a) & jnp.isfinite(dec2)
        return jnp.where(good, x + a * dx, x), jnp.where(good, dec2, jnp.inf)

    # One loop over every Newton step (one step compiled): the weight falls by MU_FACTOR once
    # a stage is centred (decrement^2 <= CENTRED) or has taken NEWTON_STEPS steps.
    cap = NEWTON_STEPS * (int(math.ceil(math.log(MU_FINAL / MU_START) / math.log(MU_FACTOR))) + 1)

    class _State(typing.NamedTuple):
        x: typing.Any
        mu: typing.Any
        dec: typing.Any
        steps: typing.Any  # in this stage
        it: typing.Any

    def body(st: _State) -> _State:
        x, dec = newton(st.x, st.mu)
        last = st.mu <= MU_FINAL
        # Only the last stage's multipliers are used: the earlier stages centre loosely.
        centred = (dec <= jnp.where(last, CENTRED, STAGE_CENTRED)) | (st.steps + 1 >= NEWTON_STEPS)
        mu = jnp.where(centred & ~last, jnp.maximum(st.mu * MU_FACTOR, MU_FINAL), st.mu)
        step_down = centred & ~last
        # A new weight's stage starts uncentred (its own decrement is not known yet).
        dec = jnp.where(step_down, jnp.inf, dec)
        return _State(x, mu, dec, jnp.where(step_down, 0, st.steps + 1), st.it + 1)

    def cond(st: _State):
        done = (st.mu <= MU_FINAL) & ((st.dec <= CENTRED) | (st.steps >= NEWTON_STEPS))
        return ~done & (st.it < cap)

    one = jnp.asarray(1.0, A.dtype)
    st = jax.lax.while_loop(cond, body, _State(x0, MU_START * one, jnp.inf * one, 0, 0))
    x, dec = st.x, st.dec
    y, t = x[: N.shape[1]], x[N.shape[1] :]
    C = C0 + N @ y
    s = slacks(y, t)
    lam = st.mu / s
    # NOTE: mu / s is each multiplier to the accuracy of the slack's centring, which the
    # barrier's curvature (mu / s^2 ~ 1e10 on binding rows) hides from the decrement; the
    # score's stationarity, phi'(t_c) = sum of its contact's random multipliers, is exact:
    # a contact's random multipliers are scaled to it (their shares kept).
    share = onehot.T @ jnp.where(rand, lam, 0.0)  # (n,)
    dphi = jax.grad(lambda tt: jnp.sum(jax.scipy.special.log_ndtr(tt)))(t)
    scale = jnp.where(has & (share > 0), dphi / jnp.where(share > 0, share, 1.0), 1.0)
    lam = jnp.where(rand, lam * (onehot @ scale), lam)
    return C, t, lam, dec, jnp.asarray(m), None


@jax.jit
def _committed_batch(flat: Scene, sig, C0):
    """:func:`_committed_one` over a flat batch (one compilation per structure)."""
    C, t, lam, dec, m, _ = jax.vmap(_committed_one)(flat, sig, C0)
    return C, t, lam, dec, m


def _unknowns(scene: Scene, forces_body):
    """The stacked unknowns ``C (nC,)`` of body-frame contact forces ``(n, 3)`` (each basis has full column rank)."""
    from ..model import statics

    out = []
    for c, f in zip(scene.contacts, forces_body, strict=True):
        Bb, _ = statics.contact_unknowns(c)
        out.append(jnp.linalg.solve(Bb.T @ Bb, Bb.T @ f))
    return jnp.concatenate(out)


def _has(scene: Scene, p_std):
    """``(n,)`` bool: the contacts with a random row."""
    return jnp.stack([jnp.any(jnp.asarray(s) > 0) for s in p_std])


def _envelope(scene: Scene, p_std, C, t, lam):
    """The Lagrangian at the optimum with its point and multipliers held: its gradient in the
    scene and ``p_std`` is the optimum's (envelope theorem); its value is the optimum's to ``m mu``."""
    A, p, sig, owner, W, b = _committed_data(scene, p_std)
    n = scene.n_contacts
    rand = sig > 0
    onehot = jnp.asarray(owner[:, None] == np.arange(n)[None], A.dtype)
    has = jnp.any(rand[:, None] & (onehot > 0), axis=0)
    dist = A @ C - p
    s = jnp.where(rand, dist / jnp.where(rand, sig, 1.0) - onehot @ t, dist)
    # The equality multipliers: stationarity in C, lam^T ds/dC + nu^T W = 0, by least squares.
    gC = jax.grad(lambda CC: jnp.sum(lam * jnp.where(rand, (A @ CC - p) / jnp.where(rand, sig, 1.0), A @ CC - p)))(
        jax.lax.stop_gradient(C)
    )
    nu = jax.lax.stop_gradient(-jnp.linalg.lstsq(W.T, gC)[0])
    obj = jnp.sum(jnp.where(has, jax.scipy.special.log_ndtr(t), 0.0))
    return obj + jnp.sum(lam * s) + jnp.dot(nu, W @ C - b)


def committed_probability(
    scene: Scene, p_std: typing.Sequence[ArrayLike], *, settings: BarrierSettings | None = None
) -> CommittedProbability:
    """The largest probability that the stance holds with forces chosen **before** the strengths
    are known: ``max log P_hold(F) = sum_c log Phi(min_j (a_j . f_c - pbar_j) / sigma_j)`` over
    the forces in equilibrium, every row with ``sigma_j = 0`` a hard constraint.

    A concave program (``log Phi`` is increasing and concave, a minimum of affine maps is
    concave), written with one score ``t_c`` per contact (``t_c <= (a_j . f - pbar_j) /
    sigma_j``), solved by a log-barrier method (damped Newton, backtracking, weights
    :data:`MU_START` to :data:`MU_FINAL`) in the equilibrium's nullspace, with the exact ``log
    Phi`` (``jax.scipy.special.log_ndtr``). Started from the margin LP's forces with the random
    rows set aside (:func:`solve_scene`; the deterministic rows must hold strictly). The bound:
    ``log_p <= log P* <= log_p + m mu_final`` at a centred point.

    NOTE: the Newton system is dense in the nullspace (``O(n^3)``): this first version serves
    tens of contacts, not the block form's hundreds.

    Differentiable in the scene and ``p_std`` (the envelope theorem on the barrier problem's
    Lagrangian). Batched over the scene's batch by ``vmap``.

    Raises:
        ValueError: on a bad ``p_std`` (:func:`check_p_std`), before any solve.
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
    # Phase one: the margin LP with the random rows moved out of the way, its forces the start:
    # first by 8 sigma (scores start near -8), where that leaves no positive margin by far.
    held = jax.lax.stop_gradient
    base = held(flat)
    force = 1.0 + jnp.max(jnp.abs(jnp.concatenate([jnp.ravel(c.p) for c in base.contacts]))) + jnp.max(base.mass) * 9.81

    def relax(shift):
        return base.replace(
            contacts=tuple(
                c.replace(p=jnp.asarray(c.p) - jnp.where(s > 0, shift(s), 0.0))
                for c, s in zip(base.contacts, held(sig), strict=True)
            )
        )

    near = solve_scene(relax(lambda s: 8.0 * s), settings=settings)
    far = solve_scene(relax(lambda s: 1e3 * force), settings=settings)
    use_near = near.converged & (near.lower > 0)
    start = jax.tree_util.tree_map(
        lambda a, b: jnp.where(use_near.reshape(use_near.shape + (1,) * (a.ndim - 1)), a, b), near, far
    )
    feasible = held(start.lower > 0) & held(start.converged)
    from ..model import statics

    C0 = jax.vmap(_unknowns)(held(flat), held(start.forces_body))

    C, t, lam, dec, m = _committed_batch(held(flat), held(sig), held(C0))
    C, t, lam = held(C), held(t), held(lam)
    L = jax.vmap(_envelope)(flat, sig, C, t, lam)
    value = jax.vmap(lambda s, sg, t: jnp.sum(jnp.where(_has(s, sg), jax.scipy.special.log_ndtr(t), 0.0)))(
        held(flat), held(sig), t
    )
    log_p = value + (L - held(L))
    ok = feasible & (dec <= CONVERGED) & jnp.isfinite(value)
    log_p = jnp.where(feasible, log_p, -jnp.inf)
    forces = jax.vmap(lambda s, CC: statics.scene_forces(s, CC)[0])(held(flat), C)
    scores = jnp.where(jax.vmap(_has)(held(flat), held(sig)), t, jnp.inf)
    out = CommittedProbability(log_p, jnp.exp(log_p), log_p + m[0] * MU_FINAL, forces, scores, ok)
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), out)
