"""Running many analyses: labeled N-D grids (:mod:`.specs` what they compute, :mod:`.sweeps`
how they run), resumable chunked stores (:mod:`.store`), host devices (:mod:`.devices`), the
passive-ankle study (:mod:`.ankles`), figures (:mod:`.plotting`) and the 3D view (:mod:`.view`).

Each module loads on first use: xarray, zarr and matplotlib stay out of ``import gecko_jax``.
"""

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from . import ankles, devices, plotting, specs, store, sweeps, view

__all__ = ["ankles", "devices", "plotting", "specs", "store", "sweeps", "view"]


def __getattr__(name):
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
