"""JSON Schema fragments shared by the built-in terms' ``params_schema``."""

from __future__ import annotations

from typing import Any

JOINTS: dict[str, Any] = {
    "type": "array",
    "items": {"type": "string"},
    "minItems": 1,
    "uniqueItems": True,
    "description": "URDF joint names (default: every planned joint)",
}


def quantity(unit: str, target: bool = False) -> dict[str, Any]:
    """A number in SI units or a string such as ``"3 cm"``; optionally a target name."""
    schema: dict[str, Any] = {"type": ["number", "string"], "x-unit": unit}
    if target:
        schema["x-target"] = True
    return schema


def interval(unit: str) -> dict[str, Any]:
    """``[lower, upper]`` quantities."""
    return {"type": "array", "items": quantity(unit), "minItems": 2, "maxItems": 2}


def xyz(unit: str) -> dict[str, Any]:
    """``{x?, y?, z?}`` components, at least one, each a quantity or a target name."""
    return {
        "type": "object",
        "properties": {axis: quantity(unit, target=True) for axis in "xyz"},
        "additionalProperties": False,
        "minProperties": 1,
    }


#: Keys every inequality takes besides its own; :class:`~motionspec.constraints.base.Inequality`
#: adds them to each plugin's ``params_schema``.
INEQUALITY_KEYS: dict[str, Any] = {
    "during": {
        "type": "array",
        "items": {"type": "number", "minimum": 0, "maximum": 1},
        "minItems": 2,
        "maxItems": 2,
        "description": "normalised time window [s0, s1], s0 < s1, in which the bound must "
                       "hold (default: the whole motion, [0, 1])",
    },
    "reserve": {
        "type": "number",
        "minimum": 0,
        "exclusiveMaximum": 0.5,
        "description": "plan with both bounds pulled inwards by this fraction of their span "
                       "(default 0); "
                       "certificates use the real bounds, so a box inflated around the plan "
                       "has room on every side",
    },
    "plan_margin": {
        "type": ["number", "string"],
        "description": "plan with every finite bound pulled inwards by this amount, in the "
                       "term's unit (default 0); for one-sided bounds too, where a reserve "
                       "has no span to take a fraction of; certificates use the real bounds",
    },
}


def plan_margin_schema(unit: str | None) -> dict[str, Any]:
    """``plan_margin`` for a term whose values are in ``unit`` (``"m"``, ``"N m"``, ...): a
    quantity of that unit's kind when the unit is one of the spec files' SI units, else a
    number in the term's unit."""
    from motionspec.spec.units import UNITS

    kinds = {next(iter(spellings)): kind for kind, spellings in UNITS.items() if spellings}
    base = INEQUALITY_KEYS["plan_margin"]
    if unit in kinds:
        return {**base, **quantity(kinds[unit]), "minimum": 0}
    return {**base, "type": "number", "minimum": 0}
