"""Gradient-based design: foot positions, foot angles per task, alpha* and tail position.

The objective is a smooth worst case over tasks (inclines) of the smoothed
margin, ``softmin_T(d) = -T log sum_k exp(-d_k / T)`` (N; ``T`` the
temperature, N), maximized with optax Adam and a projection onto the feasible
set after every step: feet inside the body envelope, pairwise spacing at least
``min_spacing``, alpha* and the tail's fore-aft position inside their ranges.

With ``mirror=True`` the layout is left-right symmetric: the free variables
are the right-side feet (x > 0); foot pairs are ordered as StickyBot's,
``(right_0, mirror(right_0), mirror(right_1), right_1, ...)``, and mirrored
feet take the negated angle (phi -> -phi), as StickyBot's pairs do.
"""

from __future__ import annotations

import dataclasses
import typing

import jax
import jax.numpy as jnp
import numpy as np

from .._typing import Leaf
from ..model.contact import DirectionalAdhesion
from ..model.robot import Robot
from ..numerics.pytree import pytree_dataclass
from ..solve import LATENCY_BATCH, BarrierSettings, latency_jit
from ..solve.reference import lp_margin
from .margin import margin, solve_margin
from .selection import best_index

__all__ = [
    "DesignSpace",
    "Design",
    "build",
    "objective",
    "optimize",
    "random_search",
    "best_angles",
    "constraint_violation",
    "softmin",
    "committed_log_p",
    "optimize_committed",
]


@dataclasses.dataclass(frozen=True)
class DesignSpace:
    """Static description of what may change and within which bounds (m, deg, N)."""

    inclines_deg: tuple
    n_feet: int = 4
    mirror: bool = True
    envelope: tuple = (0.10, 0.16)  # |x| <= ex, |y| <= ey
    min_spacing: float = 0.05
    alpha_range: tuple = (15.0, 25.0)
    tail_range: tuple | None = (-0.50, -0.20)  # None: tail fixed at tail_fixed
    tail_fixed: tuple | None = (0.0, -0.47, -0.02)
    body_height: float = 0.02
    mass: float = 0.45
    mu: float = 1.0
    f_max: float = 3.0
    lateral_internal: bool = True
    temperature: float = 0.02

    def __post_init__(self):
        if len(self.inclines_deg) == 0:
            raise ValueError("inclines_deg must list at least one task incline")
        lo, hi = self.alpha_range
        if not 0 < lo <= hi < 90:
            raise ValueError(f"alpha_range must satisfy 0 < lo <= hi < 90 degrees; got {self.alpha_range}")
        if self.mirror and self.n_feet % 2:
            raise ValueError(f"mirror=True needs an even n_feet; got {self.n_feet}")
        if self.n_feet < 3:
            raise ValueError(f"n_feet must be >= 3; got {self.n_feet}")
        if not (self.envelope[0] > 0 and self.envelope[1] > 0):
            raise ValueError(f"envelope must be positive half-widths (x, y) in m; got {self.envelope}")
        if self.min_spacing < 0:
            raise ValueError(f"min_spacing must be >= 0 m; got {self.min_spacing}")
        if not self.temperature > 0:
            raise ValueError(f"temperature must be > 0 N; got {self.temperature}")
        if self.tail_range is not None and not self.tail_range[0] <= self.tail_range[1]:
            raise ValueError(f"tail_range must be (lo, hi) with lo <= hi; got {self.tail_range}")
        if _greedy_layout(self) is None:
            raise ValueError(
                f"envelope {self.envelope} m excludes every layout of {self.n_feet} feet with "
                f"min_spacing {self.min_spacing} m{' (mirror symmetric)' if self.mirror else ''}"
            )

    @property
    def n_free(self) -> int:
        return self.n_feet // 2 if self.mirror else self.n_feet

    @property
    def n_tasks(self) -> int:
        return len(self.inclines_deg)


@pytree_dataclass
class Design:
    """Free decision variables. ``xy (n_free, 2)`` m, ``angles (tasks, n_free)`` deg, ``alpha`` deg, ``tail_y`` m."""

    xy: Leaf
    angles: Leaf
    alpha: Leaf
    tail_y: Leaf


def _greedy_layout(space: DesignSpace):
    """Some feasible free layout, or None: greedy placement on a fine grid."""
    ex, ey = space.envelope
    xmin = space.min_spacing / 2 if space.mirror else -ex
    if xmin > ex:
        return None
    xs = np.linspace(ex, xmin, 41)
    ys = np.linspace(ey, -ey, 81)
    pts = []
    for y in ys:
        for x in xs:
            p = np.array([x, y])
            if all(np.linalg.norm(p - q) >= space.min_spacing for q in pts):
                pts.append(p)
                if len(pts) == space.n_free:
                    return np.array(pts)
    return None


def full_feet(space: DesignSpace, xy):
    """``(n_feet, 3)`` foot positions in the body frame from the free ``xy``."""
    z = -space.body_height
    if space.mirror:
        rows = []
        for i in range(space.n_free):
            r = xy[i]
            m = r * jnp.array([-1.0, 1.0])
            rows.extend([r, m] if i % 2 == 0 else [m, r])
        xy_all = jnp.stack(rows)
    else:
        xy_all = xy
    return jnp.concatenate([xy_all, jnp.full((space.n_feet, 1), z, xy_all.dtype)], 1)


def full_angles(space: DesignSpace, angles):
    """``(tasks, n_feet)`` foot angles (deg) from the free angles."""
    if not space.mirror:
        return angles
    cols = []
    for i in range(space.n_free):
        a = angles[:, i]
        cols.extend([a, -a] if i % 2 == 0 else [-a, a])
    return jnp.stack(cols, 1)


def build(space: DesignSpace, design: Design):
    """``(robot, adhesion, foot_angles_deg (tasks, n_feet))`` of a design."""
    feet = full_feet(space, design.xy)
    if space.tail_range is None:
        tail = None if space.tail_fixed is None else jnp.asarray(space.tail_fixed, feet.dtype)
    else:
        tail = jnp.stack([jnp.zeros_like(design.tail_y), design.tail_y, jnp.asarray(-space.body_height, feet.dtype)])
    robot = Robot(feet, jnp.asarray(space.mass, feet.dtype), tail)
    adh = DirectionalAdhesion(jnp.asarray(space.mu, feet.dtype), design.alpha, jnp.asarray(space.f_max, feet.dtype))
    return robot, adh, full_angles(space, design.angles)


def softmin(values, temperature):
    """Smooth minimum ``-T log sum exp(-v / T)`` (<= min v; within T log(k) of it)."""
    return -temperature * jax.nn.logsumexp(-values / temperature)


def task_solutions(space: DesignSpace, design: Design, settings: BarrierSettings | None = None):
    """:class:`MarginSolution` of every task, shape ``(tasks,)``."""
    robot, adh, ang = build(space, design)
    inc = jnp.asarray(space.inclines_deg, jnp.asarray(ang).dtype)
    return solve_margin(robot, adh, inc, ang, lateral_internal=space.lateral_internal, settings=settings)


def task_margins(space: DesignSpace, design: Design, settings: BarrierSettings | None = None):
    """Smoothed margin per task, N. A task whose solve is flagged counts with
    its certified lower bound (and no gradient), so one hard point can
    neither poison the optimizer with NaN nor flatter the design."""
    return _counted(task_solutions(space, design, settings))


def _counted(sol):
    return jnp.where(sol.converged, sol.margin, jax.lax.stop_gradient(sol.lower))


def objective(space: DesignSpace, design: Design, settings: BarrierSettings | None = None):
    """Smooth worst-case smoothed margin over the tasks, N."""
    return softmin(task_margins(space, design, settings), space.temperature)


def exact_margins(space: DesignSpace, design: Design) -> np.ndarray:
    """Exact LP margins per task, N: the JAX solver's exact mode (certified to
    1e-7 N), with HiGHS for any task it flags."""
    out = np.asarray(task_solutions(space, design, BarrierSettings.exact()).margin, float)
    return _highs_where_flagged(space, design, out)


def _highs_where_flagged(space: DesignSpace, design: Design, exact) -> np.ndarray:
    out = np.array(exact, float)
    bad = ~np.isfinite(out)
    if bad.any():
        robot, adh, ang = build(space, design)
        robot = Robot(
            np.asarray(robot.foot_positions),
            float(robot.mass),
            None if robot.tail_position is None else np.asarray(robot.tail_position),
        )
        adh = DirectionalAdhesion(float(adh.mu), float(adh.alpha_deg), float(adh.f_max))
        out[bad] = lp_margin(
            robot,
            adh,
            np.asarray(space.inclines_deg)[bad],
            np.asarray(ang)[bad],
            lateral_internal=space.lateral_internal,
        )
    return out


def project(space: DesignSpace, design: Design, sweeps: int = 20) -> Design:
    """Map a design onto the feasible set (box, spacing, ranges); pure and jittable.

    Spacing is restored by pushing violating pairs apart symmetrically along
    their joining line, alternated with the box projection; the result is
    checked by :func:`constraint_violation`.
    """
    ex, ey = space.envelope
    lo_x = space.min_spacing / 2 if space.mirror else -ex

    def box(p):
        return jnp.stack([jnp.clip(p[:, 0], lo_x, ex), jnp.clip(p[:, 1], -ey, ey)], 1)

    xy = box(design.xy)
    n = xy.shape[0]
    s = space.min_spacing
    for _ in range(sweeps):
        for i in range(n):
            for j in range(i + 1, n):
                d = xy[i] - xy[j]
                dist = jnp.sqrt(jnp.sum(d * d) + 1e-18)
                push = jnp.maximum(s * 1.0001 - dist, 0.0) / 2
                # Coincident feet have no joining line: separate them fore-aft.
                u = jnp.where(dist > 1e-8, d / dist, jnp.array([0.0, 1.0], d.dtype))
                xy = xy.at[i].add(push * u).at[j].add(-push * u)
        xy = box(xy)
    alpha = jnp.clip(design.alpha, *space.alpha_range)
    tail_y = design.tail_y if space.tail_range is None else jnp.clip(design.tail_y, *space.tail_range)
    return Design(xy, design.angles, alpha, tail_y)


def constraint_violation(space: DesignSpace, design: Design) -> float:
    """Largest violation (m or deg) of any design constraint; <= 0 means feasible."""
    feet = np.asarray(full_feet(space, jnp.asarray(design.xy)))
    ex, ey = space.envelope
    v = [np.max(np.abs(feet[:, 0])) - ex, np.max(np.abs(feet[:, 1])) - ey]
    for i in range(len(feet)):
        for j in range(i + 1, len(feet)):
            v.append(space.min_spacing - np.linalg.norm(feet[i, :2] - feet[j, :2]) - 1e-9)
    a = float(design.alpha)
    v += [space.alpha_range[0] - a, a - space.alpha_range[1]]
    if space.tail_range is not None:
        t = float(design.tail_y)
        v += [space.tail_range[0] - t, t - space.tail_range[1]]
    return float(max(v))


def random_design(space: DesignSpace, rng) -> Design:
    ex, ey = space.envelope
    lo_x = space.min_spacing / 2 if space.mirror else -ex
    for _ in range(10_000):
        xy = np.stack([rng.uniform(lo_x, ex, space.n_free), rng.uniform(-ey, ey, space.n_free)], 1)
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(space.n_free) * 1e9
        if d.min() >= space.min_spacing:
            break
    else:  # pragma: no cover - the greedy check in DesignSpace found a layout
        xy = _greedy_layout(space)
    angles = rng.uniform(-180.0, 180.0, (space.n_tasks, space.n_free))
    alpha = rng.uniform(*space.alpha_range)
    tail = 0.0 if space.tail_range is None else rng.uniform(*space.tail_range)
    return Design(jnp.asarray(xy), jnp.asarray(angles), jnp.asarray(alpha), jnp.asarray(tail))


def _scale(z: Design) -> Design:
    # Angles (deg) scaled by 100 so that one learning rate moves them and positions (m) alike.
    return Design(jnp.ones_like(z.xy), jnp.full_like(z.angles, 100.0), jnp.asarray(100.0), jnp.asarray(1.0))


def _to_z(d: Design) -> Design:
    return jax.tree_util.tree_map(lambda a, s: a / s, d, _scale(d))


def _from_z(z: Design) -> Design:
    return jax.tree_util.tree_map(lambda a, s: a * s, z, _scale(z))


def _adam_step_fn(z, state, learning_rate, free, *, space: DesignSpace, settings):
    """One projected Adam step of :func:`optimize`: one compilation per design space and
    settings, for latency (:func:`gecko_jax.solve.latency_jit`: the tasks are a few points).
    The learning rate and ``free`` (1: every variable moves, 0: the angles alone, a fixed
    geometry) are traced, so an optimized design and its fixed-geometry baseline share it."""
    import optax

    opt = optax.adam(learning_rate)
    mask = Design(free, 1.0, free, free)
    val, g = jax.value_and_grad(lambda zz: -objective(space, _from_z(zz), settings))(z)
    g = jax.tree_util.tree_map(lambda a, m: a * m, g, mask)
    upd, state = opt.update(g, state, z)
    z = typing.cast(Design, optax.apply_updates(z, upd))
    z = _to_z(project(space, _from_z(z)))
    return z, state, -val


_adam_step = latency_jit(_adam_step_fn, static_argnames=("space", "settings"))


def _log_point_fn(z, *, space: DesignSpace, settings):
    """What :func:`optimize` logs of the design ``z``, in one compilation (eagerly,
    building and scoring the design compiled some 70 small operations one by one)."""
    d = _from_z(z)
    sol = task_solutions(space, d, settings)
    soft = softmin(_counted(sol), space.temperature)
    return d, soft, sol.converged, task_solutions(space, d, BarrierSettings.exact()).margin


_log_point = latency_jit(_log_point_fn, static_argnames=("space", "settings"))
_start_point = latency_jit(lambda d, *, space: _to_z(project(space, d)), static_argnames=("space",))


def optimize(
    space: DesignSpace,
    start: Design,
    *,
    steps=300,
    learning_rate=0.01,
    log_every=1,
    settings: BarrierSettings | None = None,
    fixed_geometry=False,
    progress=False,
    desc="design",
):
    """Adam ascent of :func:`objective` with projection after each step.

    Angles are scaled by 100 inside the optimizer so that one learning rate
    moves positions (m) and angles (deg) comparably. ``fixed_geometry``
    optimizes the angles only (the baseline's best angles per task).
    ``progress`` shows a tqdm bar over the steps with the current soft-min
    objective and the latest exact worst case (N).

    Returns ``(best_design, log)``; ``log`` has per logged step the
    objective (N), the exact worst-case margin (N) and the margin evaluations so far.
    Every start in one design space with the same settings runs the same compiled
    step, ``fixed_geometry`` or not.
    """
    import optax

    # Strong dtypes throughout: the step's outputs are strong, and a weakly typed
    # input (a Python float in the start) would compile the step a second time.
    z = jax.tree_util.tree_map(lambda a: jnp.asarray(a, jnp.result_type(a)), _start_point(start, space=space))
    state = optax.adam(learning_rate).init(z)
    lr = jnp.asarray(learning_rate, jnp.asarray(z.xy).dtype)
    free = jnp.asarray(0.0 if fixed_geometry else 1.0, lr.dtype)

    def step(z, state):
        return _adam_step(z, state, lr, free, space=space, settings=settings)

    log = []
    best, best_exact = _from_z(z), -np.inf
    from tqdm.auto import tqdm

    bar = tqdm(total=steps, desc=desc, unit="step", disable=not progress)
    soft = float("nan")
    for k in range(steps + 1):
        if k % log_every == 0 or k == steps:
            d, obj, converged, exact = _log_point(z, space=space, settings=settings)
            exact = _highs_where_flagged(space, d, exact)
            obj = float(obj)
            flagged = int(np.sum(~np.asarray(converged)))
            log.append(
                dict(
                    step=k,
                    objective=obj,
                    exact_worst=float(np.min(exact)),
                    evaluations=k * space.n_tasks,
                    flagged_tasks=flagged,
                )
            )
            if np.min(exact) > best_exact:
                best, best_exact = d, float(np.min(exact))
            bar.set_postfix(softmin=f"{obj:.4f} N", exact_worst=f"{float(np.min(exact)):.4f} N", refresh=False)
        if k < steps:
            z, state, soft = step(z, state)
            bar.update(1)
            if k % log_every:
                bar.set_postfix(
                    softmin=f"{float(soft):.4f} N", exact_worst=f"{log[-1]['exact_worst']:.4f} N", refresh=False
                )
    bar.close()
    return best, log


def committed_log_p(space: DesignSpace, design: Design, spread: float):
    """``(tasks,)`` the committed ``log P(hold)`` of every task (:mod:`.committed`) with every foot's
    ``F_max ~ N(f_max, spread f_max)`` (Eq. 1's cap row; the tail deterministic); ``-inf`` where the
    deterministic rows cannot all hold."""
    from ..model import scene as sc
    from .committed import committed_probability
    from .risk import strength_std

    robot, adh, ang = build(space, design)
    scene = sc.from_robot(robot, adh, jnp.asarray(space.inclines_deg), ang, lateral_internal=space.lateral_internal)
    return committed_probability(scene, strength_std(scene, spread * space.f_max)).log_p


def optimize_committed(
    space: DesignSpace, start: Design, spread: float, *, steps=40, learning_rate=0.01, progress=False
):
    """Adam ascent of ``sum_tasks log P(hold)`` (the committed probability that the design holds at
    every task, the tasks independent: :func:`committed_log_p`) with projection after each step, from
    ``start`` (a design that holds at every task: elsewhere ``log P = -inf`` and there is no gradient).

    Eager (the committed solve's phase one runs on the host). Returns ``(best design, log)``: the
    best iterate by its ``sum log P``; ``log`` per step its ``sum log P``.
    """
    import optax
    from tqdm.auto import tqdm

    opt = optax.adam(learning_rate)
    z = _to_z(project(space, start))
    state = opt.init(typing.cast(typing.Any, z))

    def value(zz):
        return jnp.sum(committed_log_p(space, _from_z(zz), spread))

    best, best_val, log = _from_z(z), -np.inf, []
    for k in tqdm(range(steps + 1), desc="design for P(hold)", unit="step", disable=not progress):
        val, g = jax.value_and_grad(value)(z)
        val = float(val)
        log.append(dict(step=k, sum_log_p=val if np.isfinite(val) else None))
        if np.isfinite(val) and val > best_val:
            best, best_val = _from_z(z), val
        if k == steps or not np.isfinite(val) or not all(np.all(np.isfinite(x)) for x in jax.tree_util.tree_leaves(g)):
            break  # a step left the feasible stances (or the last step): keep the best iterate
        upd, state = opt.update(jax.tree_util.tree_map(lambda a: -a, g), state, z)
        z = _to_z(project(space, _from_z(typing.cast(Design, optax.apply_updates(z, upd)))))
    return best, log


def grid_angles(space: DesignSpace, design: Design, grid_step=15.0):
    """Best mirrored (front, rear) angle pair per task on a grid, for a fixed geometry.

    Needs ``space.mirror`` with 4 feet. Returns ``(angles (tasks, 2), margins (tasks,), evaluations)``.
    """
    if not (space.mirror and space.n_feet == 4):
        raise ValueError("grid_angles needs a mirror-symmetric 4-foot design space")
    robot, adh, _ = build(space, design)
    grid = np.arange(-180.0, 180.0, grid_step)
    F, R = np.meshgrid(grid, grid, indexing="ij")
    pair = np.stack([F.ravel(), R.ravel()], 1)
    full = np.asarray(full_angles(space, jnp.asarray(pair)))
    inc = np.repeat(np.asarray(space.inclines_deg, float), len(pair))
    ang = np.tile(full, (space.n_tasks, 1))
    # In padded calls of LATENCY_BATCH points: every grid step shares one latency compilation,
    # where one call per grid size would compile the throughput path anew.
    size = LATENCY_BATCH
    pad = -len(inc) % size
    inc, ang = np.concatenate([inc, np.repeat(inc[-1:], pad)]), np.concatenate([ang, np.repeat(ang[-1:], pad, 0)])
    m = [
        np.asarray(margin(robot, adh, inc[i : i + size], ang[i : i + size], lateral_internal=space.lateral_internal))
        for i in range(0, len(inc), size)
    ]
    m = np.concatenate(m)[: space.n_tasks * len(pair)].reshape(space.n_tasks, len(pair))
    m = np.where(np.isnan(m), -np.inf, m)  # a flagged grid point never wins
    k = best_index(m, axis=1)  # ties (to 1e-9 N) go to the first pair, not to rounding
    return pair[k], m[np.arange(space.n_tasks), k], m.size


def best_angles(
    space: DesignSpace,
    design: Design,
    *,
    starts=6,
    steps=150,
    learning_rate=0.02,
    grid_step=5.0,
    seed=0,
    progress=False,
):
    """Best angles per task for a fixed geometry: gradient from several starts, checked on a grid.

    Returns ``(design with best angles, info)``; ``info`` holds per task the
    gradient optimum and the ``grid_step`` grid optimum (smoothed margins, N).
    """
    rng = np.random.default_rng(seed)
    g_ang, g_m = [], []
    for _ in range(starts):
        d0 = dataclasses.replace(design, angles=jnp.asarray(rng.uniform(-180, 180, np.shape(design.angles))))
        d, _ = optimize(
            space,
            d0,
            steps=steps,
            learning_rate=learning_rate,
            log_every=steps,
            fixed_geometry=True,
            progress=progress,
            desc=f"baseline angles {_ + 1}/{starts}",
        )
        g_ang.append(np.asarray(d.angles))
        g_m.append(np.asarray(task_margins(space, d)))
    g_ang, g_m = np.stack(g_ang), np.stack(g_m)  # (starts, tasks, 2), (starts, tasks)
    # The grid check needs the mirrored (front, rear) pair; other spaces rely on the gradient starts.
    if space.mirror and space.n_feet == 4:
        grid_ang, grid_m, _ = grid_angles(space, design, grid_step)
    else:
        grid_ang, grid_m = np.zeros((space.n_tasks, np.shape(design.angles)[1])), np.full(space.n_tasks, -np.inf)
    best = np.zeros(np.shape(design.angles))
    info = []
    for t, inc in enumerate(space.inclines_deg):
        s = int(np.argmax(g_m[:, t]))
        use_grad = g_m[s, t] >= grid_m[t]
        best[t] = g_ang[s, t] if use_grad else grid_ang[t]
        info.append(
            dict(
                incline_deg=float(inc),
                gradient_best=float(g_m[s, t]),
                grid_best=float(grid_m[t]) if np.isfinite(grid_m[t]) else None,
                grid_step_deg=grid_step if np.isfinite(grid_m[t]) else None,
                chosen="gradient" if use_grad else "grid",
            )
        )
    return dataclasses.replace(design, angles=jnp.asarray(best)), info


# A random search runs once per study over a few thousand points: its compile time outweighs
# the loop emitters' slower large batches (solver.latency_jit).
_objectives = latency_jit(
    lambda designs, *, space, settings: jax.vmap(lambda d: objective(space, d, settings))(designs),
    static_argnames=("space", "settings"),
)


def random_search(space: DesignSpace, evaluations: int, *, seed=0, batch=256, settings: BarrierSettings | None = None):
    """Best of random feasible designs using ``evaluations`` margin evaluations (one per task per design)."""
    rng = np.random.default_rng(seed)
    n_designs = max(1, evaluations // space.n_tasks)
    designs = [random_design(space, rng) for _ in range(n_designs)]
    # Every chunk padded to ``batch`` designs (copies of the last): one compilation for the search.
    padded = designs + designs[-1:] * (-n_designs % batch)
    stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *padded)
    vals = []
    for i in range(0, len(padded), batch):
        chunk = jax.tree_util.tree_map(lambda a, i=i: a[i : i + batch], stacked)
        vals.append(np.asarray(_objectives(chunk, space=space, settings=settings)))
    vals = np.concatenate(vals)[:n_designs]
    best = designs[int(np.argmax(vals))]
    return best, dict(designs=n_designs, evaluations=n_designs * space.n_tasks, best_objective=float(vals.max()))
