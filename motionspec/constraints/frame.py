"""Frame position and velocity equalities at a normalised instant."""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca

from motionspec.constraints._schema import xyz
from motionspec.constraints.base import Equality, Targets

_AT = {"type": "number", "minimum": 0, "maximum": 1,
       "description": "normalised time s = t / T"}


class FrameEquality(Equality):
    """Components of a frame quantity, in the support sole frame, equal given values."""

    output: ClassVar[int]
    axis_names: ClassVar[tuple[str, ...]] = ("x", "y", "z")

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.frame = spec.params["frame"]
        self._fun = ctx.frame(spec, self.frame)
        value = spec.params["value"]
        self.axes = tuple(a for a in self.axis_names if a in value)
        self.entries = [value[a] for a in self.axes]
        self.components = tuple(f"{self.frame}.{self.type.split('_')[1]}.{a}"
                                for a in self.axes)

    def target_entries(self) -> list[float | str]:
        return list(self.entries)

    def quantities(self, q: Any, qd: Any) -> dict[str, Any]:
        """Each axis's value (named as in ``axis_names``) from the frame kinematics."""
        out = self._fun(q, qd)[self.output]
        return {a: out[k] for k, a in enumerate(self.axis_names)}

    def residual(self, q: Any, qd: Any, targets: Targets) -> Any:
        values = self.quantities(q, qd)
        return ca.vertcat(*[values[a] - targets.value(e)
                            for a, e in zip(self.axes, self.entries, strict=True)])


class FramePosition(FrameEquality):
    """Position (m) of ``frame`` at ``at``, in the support sole frame."""

    type: ClassVar[str] = "frame_position"
    output: ClassVar[int] = 0
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {"frame": {"type": "string"}, "at": _AT, "value": xyz("length")},
        "required": ["frame", "at", "value"],
        "additionalProperties": False,
    }


class FrameVelocity(FrameEquality):
    """Linear velocity (m/s) of ``frame`` at ``at``, in the support sole frame."""

    type: ClassVar[str] = "frame_velocity"
    output: ClassVar[int] = 1
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {"frame": {"type": "string"}, "at": _AT, "value": xyz("velocity")},
        "required": ["frame", "at", "value"],
        "additionalProperties": False,
    }
