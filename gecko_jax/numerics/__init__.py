"""Numerical building blocks below the model: small dense linear algebra written for XLA's CPU
backend (:mod:`.dense`) and implicit differentiation from a residual (:mod:`.implicit`).

Nothing here knows about robots or contacts; every layer above may use it.
"""

from . import dense, implicit

__all__ = ["dense", "implicit"]
