"""The tests' one helper module (no test module imports another).

* One shared problem definition: random robots, limits and poses. Both the JAX solver and the
  scipy reference consume exactly these objects.
* The sweeps' configs: :data:`CONFIGS` and :func:`compose_config`.
* The solver's fuzz helpers: :func:`solve_cases` and its rounding :func:`allowance`.
"""

from __future__ import annotations

import collections
import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np

import gecko_jax as gj
from gecko_jax.model import statics
from gecko_jax.model.validation import check_robot

CONFIGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")


def compose_config(overrides):
    """The sweeps' validated config composed from :data:`CONFIGS` with ``overrides``."""
    from hydra import compose, initialize_config_dir

    from gecko_sweeps.schema import validate

    with initialize_config_dir(config_dir=CONFIGS, version_base="1.3"):
        return validate(compose(config_name="config", overrides=overrides))


@dataclasses.dataclass(frozen=True)
class Case:
    robot: gj.Robot
    adhesion: gj.DirectionalAdhesion
    incline_deg: float
    angles_deg: np.ndarray
    lateral_internal: bool


def random_robot(rng, n_feet=None, tail=None) -> gj.Robot:
    n = int(rng.integers(4, 7)) if n_feet is None else n_feet
    tail = bool(rng.integers(0, 2)) if tail is None else tail
    h = rng.uniform(0.005, 0.05)
    while True:
        # Feet on a jittered ellipse around the COM: spread in x and y, never collinear.
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        xy = np.stack([rng.uniform(0.05, 0.15) * np.cos(ang), rng.uniform(0.08, 0.2) * np.sin(ang)], 1)
        xy += rng.normal(0, 0.01, xy.shape)
        if np.linalg.svd(xy - xy.mean(0), compute_uv=False)[-1] > 0.05:
            break
    feet = np.concatenate([xy, np.full((n, 1), -h)], 1)
    tail_pos = np.array([rng.normal(0, 0.02), rng.uniform(-0.5, -0.2), -h]) if tail else None
    return gj.Robot(feet, float(rng.uniform(0.1, 2.0)), tail_pos)


def random_adhesion(rng) -> gj.DirectionalAdhesion:
    return gj.DirectionalAdhesion(
        float(rng.uniform(0.3, 1.5)), float(rng.uniform(5.0, 60.0)), float(rng.uniform(1.0, 10.0))
    )


def random_case(rng, lateral_internal=None) -> Case:
    robot = random_robot(rng)
    lat = bool(rng.integers(0, 2)) if lateral_internal is None else lateral_internal
    return Case(
        robot,
        random_adhesion(rng),
        float(rng.uniform(0.0, 180.0)),
        rng.uniform(-180.0, 180.0, robot.n_feet),
        lat,
    )


def random_cases(seed, count, **kw):
    rng = np.random.default_rng(seed)
    return [random_case(rng, **kw) for _ in range(count)]


TABLE_I_25 = gj.DirectionalAdhesion(1.0, 25.0, 3.0)


def fuzz_case(rng) -> Case:
    """A hard case as a new user might pose it: 3-8 feet, with or without a tail,
    masses 0.05-20 kg, mu 0.1-2, alpha* 3-80 deg, F_max 0.5-200 N, either
    actuation mode, any incline in [0, 180] and any foot angles."""
    while True:
        robot = random_robot(rng, n_feet=int(rng.integers(3, 9)))
        robot = robot.replace(mass=float(np.exp(rng.uniform(np.log(0.05), np.log(20.0)))))
        lat = bool(rng.integers(0, 2))
        try:
            check_robot(robot, lat)
        except ValueError:  # a layout singular in this actuation mode: draw again
            continue
        adhesion = gj.DirectionalAdhesion(
            float(np.exp(rng.uniform(np.log(0.1), np.log(2.0)))),
            float(rng.uniform(3.0, 80.0)),
            float(np.exp(rng.uniform(np.log(0.5), np.log(200.0)))),
        )
        return Case(robot, adhesion, float(rng.uniform(0.0, 180.0)), rng.uniform(-180.0, 180.0, robot.n_feet), lat)


def fuzz_cases(seed, count):
    rng = np.random.default_rng(seed)
    return [fuzz_case(rng) for _ in range(count)]


def hard_fuzz_case(rng) -> Case:
    """:func:`fuzz_case` with the robot scaled 0.2x-5x about its COM (feet and tail,
    log-uniform) and any incline in [-180, 180] (head-down included): issue 21's fuzz."""
    c = fuzz_case(rng)
    k = float(np.exp(rng.uniform(np.log(0.2), np.log(5.0))))
    r = c.robot
    robot = r.replace(
        foot_positions=np.asarray(r.foot_positions) * k,
        tail_position=None if r.tail_position is None else np.asarray(r.tail_position) * k,
    )
    return dataclasses.replace(c, robot=robot, incline_deg=float(rng.uniform(-180.0, 180.0)))


def hard_fuzz_cases(seed, count):
    rng = np.random.default_rng(seed)
    return [hard_fuzz_case(rng) for _ in range(count)]


def grouped_scenes(cases):
    """``[(indices, scene)]``: the cases' scenes stacked into one batch per structure."""
    from gecko_jax.model import scene as sc

    groups = {}
    for i, c in enumerate(cases):
        groups.setdefault(structure(c), []).append(i)
    out = []
    for (_, _, lat), idx in sorted(groups.items()):
        cs = [cases[i] for i in idx]
        scenes = [sc.from_robot(c.robot, c.adhesion, c.incline_deg, c.angles_deg, lateral_internal=lat) for c in cs]
        out.append((np.asarray(idx), sc.stack_scenes(scenes)))
    return out


def structure(case: Case):
    """Cases of one structure share one compiled solve (and can be vmapped over)."""
    return (case.robot.n_feet, case.robot.has_tail, case.lateral_internal)


def stack_cases(cases):
    """Stack cases of one structure into batched ``Robot``, ``DirectionalAdhesion``, inclines and angles."""
    rb = gj.Robot(
        np.stack([c.robot.foot_positions for c in cases]),
        np.array([float(c.robot.mass) for c in cases]),
        None if not cases[0].robot.has_tail else np.stack([c.robot.tail_position for c in cases]),
    )
    ad = gj.DirectionalAdhesion(
        *(np.array([float(getattr(c.adhesion, k)) for c in cases]) for k in ("mu", "alpha_deg", "f_max"))
    )
    return rb, ad, np.array([c.incline_deg for c in cases]), np.stack([c.angles_deg for c in cases])


def random_step(rng, robot, samples: int, lateral_internal: bool = True):
    """Random contact conditions for ``robot`` (a :class:`gecko_jax.analyses.gait.Step`).

    Every foot draws a mode (stance, preload, release or swing), a release
    factor (0 sometimes: the force is pinned to zero) and a preload; poses,
    inclines (-180..180 deg) and body accelerations (|a| <= 3 m/s^2; no lateral
    component in fore-aft mode) are random. Samples whose contacts cannot
    balance every load are redrawn, so the set passes ``gait.check_step``.
    """
    from gecko_jax.analyses import gait

    n = robot.n_feet
    rows = []
    while len(rows) < samples:
        mode = rng.choice([gait.STANCE, gait.PRELOAD, gait.RELEASE, gait.SWING], size=n, p=[0.5, 0.15, 0.2, 0.15])
        rel = np.where(rng.random(n) < 0.15, 0.0, rng.uniform(0.2, 1.0, n))
        acc = rng.normal(0, 1.5, 3).clip(-3, 3)
        if not lateral_internal:
            acc[0] = 0.0
        fp = np.asarray(robot.foot_positions) + np.concatenate([rng.normal(0, 0.01, (n, 2)), np.zeros((n, 1))], 1)
        row = dict(
            t=np.array(float(len(rows))),
            mode=mode,
            preload=rng.uniform(0, 0.5, n),
            release=rel,
            foot_positions=fp,
            foot_angles_deg=rng.uniform(-180, 180, n),
            incline_deg=np.array(rng.uniform(-180, 180)),
            com_accel=acc,
        )
        one = gait.Step(**{k: np.asarray(v)[None] for k, v in row.items()}, release_cap=np.asarray(1.0))
        try:
            gait.check_step(robot, one, lateral_internal)
        except ValueError:
            continue
        rows.append(row)
    return gait.Step(**{k: np.stack([r[k] for r in rows]) for k in rows[0]}, release_cap=np.asarray(1.0))


def solve_cases(cases, dtype, settings=None):
    """Solve cases grouped by structure, each group one ``vmap`` over robots; fields as numpy arrays."""
    groups = collections.defaultdict(list)
    for i, c in enumerate(cases):
        groups[structure(c)].append(i)
    out = {}
    for (_, _, lat), idx in groups.items():
        rb, ad, inc, ang = stack_cases([cases[i] for i in idx])
        solve = jax.vmap(
            lambda r, a, i, g: gj.solve_margin(r, a, i, g, lateral_internal=lat, dtype=dtype, settings=settings)  # noqa: B023
        )
        sol = solve(rb, ad, jnp.asarray(inc, dtype), jnp.asarray(ang, dtype))
        for k in ("margin", "lower", "upper", "gap_bound", "converged", "iterations"):
            out.setdefault(k, np.zeros(len(cases), bool if k == "converged" else float))[idx] = np.asarray(
                getattr(sol, k)
            )
    return out


def allowance(cases, dtype):
    """256 ulps of the force scale, times cond(W): the problem data (rows and
    loads in the nullspace basis) come from an SVD of W in the working
    precision, accurate to eps cond(W) relative (backward stability)."""
    scale = np.array([1.0 + float(c.robot.mass) * 9.81 + float(c.adhesion.f_max) for c in cases])
    cond = np.array(
        [
            np.linalg.cond(
                np.asarray(
                    statics.equilibrium_matrix(
                        jnp.asarray(c.robot.foot_positions),
                        None if c.robot.tail_position is None else jnp.asarray(c.robot.tail_position),
                        c.lateral_internal,
                    )
                )
            )
            for c in cases
        ]
    )
    return 256 * float(jnp.finfo(dtype).eps) * scale * cond
