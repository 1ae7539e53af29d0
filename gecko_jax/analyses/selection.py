"""Choosing the best of many solved poses without letting rounding decide ties."""

from __future__ import annotations

import numpy as np

__all__ = ["TIE_N", "best_index"]

#: Margins within this of a maximum tie (N): far below any margin difference that means
#: something (the smoothing bias is about 1e-3 N) and far above rounding, which moves a margin
#: by up to 1e-12 N between compilations of the same solve.
TIE_N = 1e-9


def best_index(values, axis: int | None = None, tie: float = TIE_N):
    """Index of the first value within ``tie`` of the maximum (NaN never wins).

    Poses that tie exactly (StickyBot's (f, r) and (-f, -r) at the nominal COM, to 4e-16 N) are
    then not told apart by rounding. ``axis=None``: the index tuple into ``values``; else the
    indices along ``axis``.
    """
    v = np.where(np.isnan(values), -np.inf, np.asarray(values, float))
    near = v >= np.max(v, axis=axis, keepdims=axis is not None) - tie
    if axis is None:
        return np.unravel_index(int(np.argmax(near)), v.shape)
    return np.argmax(near, axis=axis)
