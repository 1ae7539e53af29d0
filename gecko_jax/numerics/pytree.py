"""One way to declare an immutable pytree: a frozen dataclass whose fields are JAX leaves.

Every input and solution type of the package is one (robots, contact models, scenes, solutions),
so ``jit``, ``vmap`` and ``grad`` see through them. Fields named in ``meta`` are static
metadata (hashable: part of a compiled program's key, e.g. a contact model's facet count);
every other field is a data leaf (an array or a nested pytree), flattened in field order.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, dataclass_transform, overload

import jax
import numpy as np

__all__ = ["pytree_dataclass", "as_leaf"]

T = TypeVar("T", bound=type)


@overload
def pytree_dataclass(cls: T, /) -> T: ...


@overload
def pytree_dataclass(*, meta: Sequence[str] = ()) -> Callable[[T], T]: ...


@dataclass_transform(frozen_default=True)
def pytree_dataclass(cls: Any = None, /, *, meta: Sequence[str] = ()) -> Any:
    """Decorate a class as a frozen dataclass registered as a JAX pytree.

    ``@pytree_dataclass`` or ``@pytree_dataclass(meta=("facets",))``: ``meta`` names the static
    fields; an unknown name is an error (a typo would silently make a leaf static).
    """

    def wrap(c: T) -> T:
        dc = dataclasses.dataclass(frozen=True)(c)
        names = [f.name for f in dataclasses.fields(dc)]
        unknown = sorted(set(meta) - set(names))
        if unknown:
            raise TypeError(f"{c.__name__}: meta fields {unknown} are not fields of the dataclass ({names})")
        jax.tree_util.register_dataclass(dc, data_fields=[n for n in names if n not in meta], meta_fields=list(meta))
        return dc

    return wrap if cls is None else wrap(cls)


def as_leaf(x):
    """A field value as a leaf: lists, tuples and Python numbers become float numpy arrays; arrays
    and tracers pass through untouched, so that pytree unflattening (``vmap``, ``grad``) is not
    disturbed."""
    if isinstance(x, (list, tuple, int, float)):
        return np.asarray(x, dtype=float)
    return x
