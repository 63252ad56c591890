"""Stand-ins for the built-in plugins, with the params schemas the built-ins declare.

The spec loader only reads ``kind`` and ``params_schema``; tests register these into fresh
registries so they never depend on which plugins are installed.
"""

from __future__ import annotations

from typing import Any, ClassVar

from motionspec.registry import Registry

_JOINTS: dict[str, Any] = {"type": "array", "items": {"type": "string"}, "minItems": 1}


def _xyz(unit: str) -> dict[str, Any]:
    component = {"type": "number", "x-unit": unit, "x-target": True}
    return {
        "type": "object",
        "additionalProperties": False,
        "minProperties": 1,
        "properties": {"x": component, "y": component, "z": component},
    }


def _frame_term(unit: str) -> dict[str, Any]:
    return {
        "type": "object",
        "additionalProperties": False,
        "required": ["frame", "at", "value"],
        "properties": {
            "frame": {"type": "string"},
            "at": {"type": "number", "minimum": 0, "maximum": 1},
            "value": _xyz(unit),
        },
    }


def _limits(unit: str, pair: bool) -> dict[str, Any]:
    leaf: dict[str, Any] = {"type": "number"}
    if pair:
        leaf = {"type": "array", "items": leaf, "minItems": 2, "maxItems": 2}
    return {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "joints": _JOINTS,
            "limits": {"type": "object", "additionalProperties": {**leaf, "x-unit": unit}},
        },
    }


_RANGE = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2,
          "x-unit": "length"}


class TorqueSquared:
    kind = "cost"
    params_schema: ClassVar[dict[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            "weight": {"type": "number", "exclusiveMinimum": 0, "default": 1.0},
            "joints": _JOINTS,
        },
    }


class FramePosition:
    kind = "equality"
    params_schema: ClassVar[dict[str, Any]] = _frame_term("length")


class FrameVelocity:
    kind = "equality"
    params_schema: ClassVar[dict[str, Any]] = _frame_term("velocity")


class JointPosition:
    kind = "inequality"
    params_schema: ClassVar[dict[str, Any]] = _limits("angle", pair=True)


class JointVelocity:
    kind = "inequality"
    params_schema: ClassVar[dict[str, Any]] = _limits("angular_velocity", pair=False)


class JointTorque:
    kind = "inequality"
    params_schema: ClassVar[dict[str, Any]] = _limits("torque", pair=False)


class Zmp:
    kind = "inequality"
    params_schema: ClassVar[dict[str, Any]] = {
        "type": "object",
        "additionalProperties": False,
        "properties": {"x": _RANGE, "y": _RANGE},
    }


def registries() -> tuple[Registry, Registry]:
    """Fresh (constraints, costs) registries holding only the fakes (no entry points)."""
    constraints = Registry("motionspec.tests.constraints")
    for name, plugin in {
        "frame_position": FramePosition,
        "frame_velocity": FrameVelocity,
        "joint_position": JointPosition,
        "joint_velocity": JointVelocity,
        "joint_torque": JointTorque,
        "zmp": Zmp,
    }.items():
        constraints.register(name, plugin)
    costs = Registry("motionspec.tests.costs")
    costs.register("torque_squared", TorqueSquared)
    return constraints, costs
