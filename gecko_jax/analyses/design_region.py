"""A layout that grows the robust support region (:mod:`.regions`): Adam on the region's area over
the feet positions, projected onto the design space after each step (docs/regions.md)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .design import Design, DesignSpace, build, project

__all__ = ["region_scene", "optimize_region"]


def region_scene(space: DesignSpace, design: Design, task: int = 0, tail: str | None = None):
    """The design's scene at task ``task`` (its incline and angles): what :mod:`gecko_jax.analyses.regions` takes."""
    from ..model.scene import from_robot

    robot, adh, angles = build(space, design)
    phi = jnp.asarray(angles)[task]
    return from_robot(robot, adh, space.inclines_deg[task], phi, lateral_internal=space.lateral_internal, tail=tail)


def optimize_region(
    space: DesignSpace,
    start: Design,
    *,
    floor: float,
    box,
    directions: int = 32,
    steps: int = 60,
    learning_rate: float = 0.004,
    progress: bool = False,
):
    """Foot positions (the design's ``xy``) that maximize the robust region's area at ``space``'s one task.

    The area is the outer polygon of the region's support values in
    ``directions`` fixed directions (:func:`gecko_jax.analyses.regions.region_area`,
    differentiable by the envelope theorem); Adam steps on ``xy`` (m),
    :func:`project` after each. Angles, alpha* and the tail stay as in
    ``start``. One compilation serves every step.

    Returns ``(best design, log)``; ``log`` lists ``(step, area m^2)`` for every step whose area is finite.
    """
    import optax
    from tqdm.auto import tqdm

    from . import regions

    if space.n_tasks != 1:
        raise ValueError(f"optimize_region takes a design space with one task; got {space.n_tasks}")
    a = 2 * np.pi * (np.arange(directions) + 0.29) / directions  # off the axes (see regions.region_area)
    dirs = jnp.asarray(np.stack([np.cos(a), np.sin(a)], 1))
    box = jnp.asarray(regions.check_box(box))
    plane = jnp.asarray(regions.DEFAULT_PLANE)
    floor = regions.check_floor(floor)

    def area(xy):
        s = region_scene(space, dataclasses.replace(start, xy=xy))
        h = regions.support_unchecked(s, dirs, plane, box, floor, jnp.float64).value
        return regions.polygon_area(dirs, h)

    value_and_grad = jax.jit(jax.value_and_grad(area))
    opt = optax.adam(learning_rate)
    xy = jnp.asarray(start.xy)
    state = opt.init(xy)
    best, best_area, log = start, -np.inf, []
    for k in tqdm(range(steps + 1), desc="design_region", disable=not progress):
        val, g = value_and_grad(xy)
        if not np.isfinite(float(val)) or not np.all(np.isfinite(np.asarray(g))):
            break
        log.append((k, float(val)))
        if float(val) > best_area:
            best, best_area = dataclasses.replace(start, xy=xy), float(val)
        if k == steps:
            break
        upd, state = opt.update(-g, state)
        xy = project(space, dataclasses.replace(start, xy=optax.apply_updates(xy, upd))).xy
    return best, log
