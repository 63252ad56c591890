"""Constraint plugins: the interface in :mod:`.base`, one built-in term per module."""

from motionspec.constraints.base import (
    BuildContext,
    Cost,
    Equality,
    Inequality,
    LinearRows,
    State,
    Targets,
    Term,
)

__all__ = ["BuildContext", "Cost", "Equality", "Inequality", "LinearRows", "State", "Targets",
           "Term"]
