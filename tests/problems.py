"""One shared problem definition for the tests: random robots, limits and poses.

Both the JAX solver and the scipy reference consume exactly these objects.
"""

from __future__ import annotations

import dataclasses

import numpy as np

import gecko_jax as gj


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
