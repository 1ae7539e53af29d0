"""What the world is: robots, contact models and limit surfaces, scenes and scene files, statics
(equilibrium and the stacked limit rows), terrain builders, cables (ReachBot), pads (area contacts
of tiles), actuated legs and URDF, validation.

Units are SI (N, m, kg) with angles in degrees at every interface; frames: ``docs/model.md``.
Nothing here solves an optimization problem: :mod:`gecko_jax.solve` does, for the analyses.
The classes a user builds (``Robot``, ``Scene``, the contact models) are also top-level names of
:mod:`gecko_jax`.
"""

from typing import TYPE_CHECKING

from . import cables, contact, legs, pads, robot, scene, statics, structure, terrain, urdf, validation

if TYPE_CHECKING:
    from . import limit_surface

__all__ = [
    "cables",
    "contact",
    "legs",
    "limit_surface",
    "pads",
    "robot",
    "scene",
    "statics",
    "structure",
    "terrain",
    "urdf",
    "validation",
]


def __getattr__(name):
    # The limit-surface toolkit pulls in scipy.optimize and scipy.spatial: loaded on first use.
    if name == "limit_surface":
        import importlib

        return importlib.import_module(f"{__name__}.limit_surface")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
