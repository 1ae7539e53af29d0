"""A scene's static structure: what one compilation of a solver covers (hashable, never traced).

:meth:`gecko_jax.model.scene.Scene.structure` builds it; every solver and the step's planner key their
compilations on it (with their settings).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

__all__ = ["ContactStructure", "Structure"]


class ContactStructure(NamedTuple):
    """One contact's part of a :class:`Structure` (hashable, never traced)."""

    n_rows: int
    q: int  # unknowns
    basis_frame: str
    margin_rows: tuple  # one bool per row
    name: str


@dataclasses.dataclass(frozen=True)
class Structure:
    """A scene's static structure: what one compilation of a solver covers (hashable, never traced).

    Every solver and the step's planner key their compilations on it (with
    their settings); :meth:`gecko_jax.model.scene.Scene.structure` gives it.

    Attributes:
        wrench_rows: the equilibrium rows kept (of force x, y, z, moment x, y, z).
        contacts: per contact a :class:`ContactStructure` ``(n_rows, q, basis_frame, margin_rows, name)``:
            its limit rows, force unknowns, basis frame, margin flags (one per
            row) and label (:func:`from_robot` names its tail ``"tail"``).
    """

    wrench_rows: tuple
    contacts: tuple

    @property
    def n_contacts(self) -> int:
        return len(self.contacts)

    @property
    def n_rows(self) -> int:
        return sum(c.n_rows for c in self.contacts)

    @property
    def n_unknowns(self) -> int:
        """Force unknowns over all contacts (the length of ``C``)."""
        return sum(c.q for c in self.contacts)

    @property
    def mask(self) -> tuple:
        """One float per row, contact by contact: 1.0 for a margin row, 0.0 for a hard row."""
        return tuple(float(f) for c in self.contacts for f in c.margin_rows)

    @property
    def has_hard(self) -> bool:
        return not all(self.mask)

    @property
    def lateral_internal(self) -> bool:
        """False when some contact's force is confined by a body-frame (actuation) basis."""
        return not any(c.basis_frame == "body" for c in self.contacts)

    @property
    def names(self) -> tuple:
        return tuple(c.name for c in self.contacts)
