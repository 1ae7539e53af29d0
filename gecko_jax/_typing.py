"""Type aliases shared by the modules (for readers and pyright; nothing here runs)."""

from typing import Any, Protocol, TypeAlias

import jax
import numpy as np

#: A pytree leaf of an input dataclass: a ``jax.Array`` inside ``jit``/``vmap``/``grad``, a numpy
#: array or a Python float where the user builds it. Shapes and units are in each field's docstring.
Leaf: TypeAlias = jax.Array | np.ndarray | float


class LimitSurface(Protocol):
    """A contact limit surface: rows ``A f >= p`` on the contact-frame force ``f = (F_L, F_T, F_N)`` (N).

    Every model of :mod:`gecko_jax.model.contact` is one; so is any object with this method.
    """

    def rows(self) -> tuple[Any, Any]:
        """``A (k, 3)`` and ``p (k,)`` in the contact frame.

        A model may also take ``xp`` (``rows(xp=numpy)``, as the models of
        :mod:`gecko_jax.model.contact` do): concrete inputs then get their rows on the host.
        """
        ...
