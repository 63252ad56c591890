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
