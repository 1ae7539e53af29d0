"""Risk: how likely a stance is to hold when contact strength is random, and what it keeps when
contacts are lost (docs/model.md, "Random strength"; docs/risk.md).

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
  named; :func:`step_contingency`, the same at every sample of a climbing step;
* :func:`strength_std`: ``p_std`` for a spread in ``F_max`` (the row that carries a pad's or a
  toe's strength).

The **committed** probability (the forces chosen before the strengths are known) is a concave
program of its own: :mod:`.committed`.
"""

from __future__ import annotations

import itertools
import typing

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri
from jax.typing import ArrayLike, DTypeLike

from ..model import scene as sc
from ..model import statics
from ..model.robot import Robot
from ..model.scene import Scene
from ..model.validation import check_scene, is_concrete
from ..numerics.pytree import pytree_dataclass
from ..solve import BarrierSettings
from ..solve.solution import Certified, SceneSolution
from .margin import solve_scene
from .selection import best_index

if typing.TYPE_CHECKING:
    from .steps import Step

__all__ = [
    "HoldProbability",
    "Contingency",
    "MIN_SAMPLES",
    "STRENGTH_ROWS",
    "check_p_std",
    "strength_std",
    "strength_scene",
    "chance_margin",
    "hold_probability",
    "smoothed_hold_probability",
    "wilson_interval",
    "contingency",
    "step_contingency",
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


#: The contact models whose strength is one row, by model: ``{model: (row index, its A row)}``, the
#: row ``strength - (force along A's axis) >= 0`` with ``p = -strength``: Eq. 1's cap ``F_max - F_T``
#: (directional adhesion), a microspine toe's ``f_max - F_T``, a cable's pull-out ``strength - F_N``
#: (:mod:`gecko_jax.model.cables`).
STRENGTH_ROWS = {
    "directional_adhesion": (3, (0.0, -1.0, 0.0)),
    "microspine": (4, (0.0, -1.0, 0.0)),
    "cable": (2, (0.0, 0.0, -1.0)),
}


def strength_std(scene: Scene, sd: ArrayLike) -> tuple:
    """``p_std`` for a spread ``sd`` in the strength of every contact that has one.

    ``F_max ~ N(mean, sd)``: the strength row of each contact of a model in
    :data:`STRENGTH_ROWS` gets sigma ``sd``; its other rows, and every row of other models
    (a tail, a friction cone), get 0: deterministic. The rows are known by model, so the scene
    may be traced (a design's gradient); a concrete one is checked to have that row there.

    Args:
        scene: unbatched or batched ``(...)``.
        sd: N, ``>= 0``: a scalar, or ``(n_contacts,)`` (``(..., n_contacts)`` batched) one per
            contact (ignored on contacts without a strength row).

    Returns:
        One ``(k,)`` (``(..., k)``) array of sigmas per contact (:func:`check_p_std`).

    Raises:
        ValueError: for a negative or non-finite ``sd``, or a strength model without its row (a
            cable without its optional strength row, say).
    """
    sd = np.asarray(sd, float)
    n = scene.n_contacts
    if sd.ndim and sd.shape[-1] != n:
        raise ValueError(f"sd must be a scalar or one value per contact ({n}); got shape {sd.shape}")
    if not np.all(np.isfinite(sd)) or np.any(sd < 0):
        raise ValueError(f"sd must be finite and >= 0 N (a standard deviation of F_max); got {sd}")
    out = []
    for i, c in enumerate(scene.contacts):
        mask = np.zeros(c.n_rows, bool)
        if c.basis_frame == "wrench" and np.any((sd if not sd.ndim else sd[..., i]) > 0):
            raise ValueError(
                f"contact {c.name or i!r} is a pad ({c.model}): its tiles' strength rows are composed with its load "
                "map, so strength_std cannot find them; give its p_std by hand (one sigma per row, tile by tile), "
                "or build it with load_model='free' (every tile a contact with its own strength)"
            )
        if c.model in STRENGTH_ROWS:
            j, a = STRENGTH_ROWS[c.model]
            known = j < c.n_rows and (
                not is_concrete(c.A) or np.allclose(np.asarray(c.A, float).reshape(-1, c.n_rows, 3)[:, j], a)
            )
            if not known:
                raise ValueError(f"contact {c.name or i!r} ({c.model}) has no strength row {j} with A = {a}")
            mask[j] = True
        s_i = sd[..., i] if sd.ndim else sd
        out.append(np.asarray(s_i)[..., None] * mask)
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
    # At k = 0 (k = n) the lower (upper) end is exactly 0 (1); rounding of centre - half would
    # leave ~1e-19 and put the estimate outside its own interval.
    lo = np.where(k == 0, 0.0, np.clip(centre - half, 0.0, 1.0))
    hi = np.where(k == n, 1.0, np.clip(centre + half, 0.0, 1.0))
    return lo, hi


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
class Contingency(Certified):
    """:func:`contingency`'s answer for a scene of batch shape ``(...)`` and ``J`` subsets.

    Attributes:
        margin, lower, upper: ``(J, ...)`` N, the certified margin with the subset removed:
            ``-inf`` (all three) where the remaining contacts cannot balance the load at all;
            ``margin`` ``nan`` where a solve did not converge (flagged).
        converged: ``(J, ...)`` bool.
        worst: ``(...)`` int, the subset of the smallest margin (index into ``removed``; the
            first of those within :data:`~.selection.TIE_N` of it).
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


def _balances(flat: Scene) -> tuple[np.ndarray, np.ndarray]:
    """``(full_rank, in_range)``, ``(B,)`` bool each, of a concrete flat-batched scene's equilibrium
    on the host, point by point."""
    W, b = (np.asarray(x) for x in jax.vmap(statics.scene_equilibrium)(flat))
    sv = np.linalg.svd(W, compute_uv=False)
    full = sv[:, -1] > sv[:, 0] * max(W.shape[1:]) * 1e-10
    x = np.einsum("bij,bj->bi", np.linalg.pinv(W), b)  # least squares, every point at once
    resid = np.abs(np.einsum("bij,bj->bi", W, x) - b).max(-1)
    return full, resid <= 1e-9 * (1.0 + np.abs(b).max(-1))


def contingency(scene: Scene, k: int = 1, *, settings: BarrierSettings | None = None) -> Contingency:
    """The margin with every set of ``k`` contacts removed (contact loss, N-k).

    The points of subsets of one structure (which contacts remain, by model and rows) are stacked
    and solved as one batch. A point whose remaining contacts cannot balance the load (its
    equilibrium has no solution) gets ``-inf`` margin and bracket: no force holds it, certified
    by the equilibrium's least-squares residual. One whose equilibrium is rank-deficient but
    consistent is not solved (flagged, ``nan``): the solver needs full-rank equilibrium. Each
    point of a batched scene is decided on its own.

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
    size = int(np.prod(batch, dtype=int))
    flat = jax.tree_util.tree_map(np.asarray, sc.broadcast_flat(scene, (size,), np.float64))
    subsets = tuple(itertools.combinations(range(n), k))
    J = len(subsets)
    # (J, size) while filled; reshaped to (J, ...) at the end.
    margin = np.full((J, size), np.nan)
    lower = np.full((J, size), -np.inf)
    upper = np.full((J, size), np.inf)
    conv = np.zeros((J, size), bool)
    groups: dict = {}
    for j, removed in enumerate(subsets):
        sub = flat.replace(contacts=tuple(c for i, c in enumerate(flat.contacts) if i not in removed))
        full, consistent = _balances(sub)
        margin[j, ~consistent] = lower[j, ~consistent] = upper[j, ~consistent] = -np.inf
        conv[j, ~consistent] = True
        points = np.flatnonzero(consistent & full)
        if len(points):
            groups.setdefault(sub.structure(), []).append((j, points, sc.take(sub, points)))
    for members in groups.values():
        stacked = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *(s for _, _, s in members))
        sol = solve_scene(stacked, settings=settings)
        at = np.cumsum([0] + [len(pts) for _, pts, _ in members])
        for (j, pts, _), a, e in zip(members, at[:-1], at[1:], strict=True):
            for out, x in ((margin, sol.margin), (lower, sol.lower), (upper, sol.upper), (conv, sol.converged)):
                out[j, pts] = np.asarray(x)[a:e]
    margin, lower, upper, conv = (x.reshape((J,) + batch) for x in (margin, lower, upper, conv))
    # The first subset within TIE_N of the smallest margin: mirror-image subsets tie, and rounding
    # must not pick between them (a flagged, nan, subset is never the worst).
    worst = np.asarray(best_index(-margin, axis=0))
    worst_margin = np.take_along_axis(margin, worst[None], 0)[0]
    names = tuple(tuple(scene.contacts[i].name or str(i) for i in r) for r in subsets)
    return Contingency(margin, lower, upper, conv, worst, worst_margin, subsets, names)


def step_contingency(
    robot: Robot,
    limit: typing.Any,
    step: Step,
    *,
    k: int = 1,
    lateral_internal: bool = True,
    settings: BarrierSettings | None = None,
) -> tuple:
    """The N-k margin at every sample of a climbing step (which foot must not fail when).

    Each sample's scene holds the feet that hold at that instant (``STANCE`` or ``PRELOAD``) and
    the tail; the contacts also supply the body's ``m a`` (the scene's ``inertial`` wrench, so
    they supply ``m (a - g)``). Samples with the same feet holding are solved as one batch.

    NOTE: unlike :func:`~.gait.max_margin`, a preloading foot is an ordinary stance foot here (its
    compression is not fixed) and a releasing foot is already gone: the question is which of
    the feet that carry the body may fail.

    Args:
        robot: the robot (its nominal foot positions are the step's).
        limit: the feet's contact model (one for every foot).
        step: a :class:`~.gait.Step` (e.g. :func:`~.gait.trot_step`).
        k: contacts removed at once.
        lateral_internal: as in :func:`~gecko_jax.model.scene.from_robot`.
        settings: of the solves; default ``BarrierSettings.exact()``.

    Returns:
        One :class:`Contingency` per sample (``None`` where fewer than ``k + 1`` contacts hold);
        its ``names`` are the original contacts' (``foot1``, ..., ``tail``).
    """
    from . import gait

    mode = np.asarray(step.mode)
    holding = np.isin(mode, (gait.STANCE, gait.PRELOAD))
    groups: dict = {}
    for i in range(step.n_samples):
        groups.setdefault(tuple(holding[i]), []).append(i)
    out: list = [None] * step.n_samples
    for held, idx in groups.items():
        full = sc.stack_scenes(
            [
                sc.from_robot(
                    robot.replace(foot_positions=np.asarray(step.foot_positions)[i]),
                    limit,
                    float(np.asarray(step.incline_deg)[i]),
                    np.asarray(step.foot_angles_deg)[i],
                    lateral_internal=lateral_internal,
                )
                for i in idx
            ]
        )
        keep = list(held) + [True] * (full.n_contacts - step.n_feet)
        # The body's m a (body frame) on top of gravity: the scene's inertial wrench.
        a = np.asarray(step.com_accel, float)[idx]
        inertial = np.concatenate([np.asarray(full.mass, float)[:, None] * a, np.zeros_like(a)], -1)
        scene = full.replace(
            contacts=tuple(c for c, kept in zip(full.contacts, keep, strict=True) if kept), inertial=inertial
        )
        if scene.n_contacts <= k:
            continue
        res = contingency(scene, k, settings=settings)
        for s_, i in enumerate(idx):
            out[i] = Contingency(
                res.margin[:, s_],
                res.lower[:, s_],
                res.upper[:, s_],
                res.converged[:, s_],
                res.worst[s_],
                res.worst_margin[s_],
                res.removed,
                res.names,
            )
    return tuple(out)
