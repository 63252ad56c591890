"""Frame orientation equality at a normalised instant (roll, pitch, yaw)."""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca

from motionspec.constraints._schema import quantity
from motionspec.constraints.base import Equality, Targets
from motionspec.errors import SpecError

_ANGLES = ("roll", "pitch", "yaw")


class FrameOrientation(Equality):
    """Roll, pitch and/or yaw (rad) of ``frame`` at ``at``, relative to the support sole.

    The angles are the x-y-z fixed-axis (URDF ``rpy``) angles of the frame's rotation in the
    z-up support sole frame: ``roll: 0, pitch: 0`` lands a sole flat; a slope is a pitch.
    """

    type: ClassVar[str] = "frame_orientation"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "frame": {"type": "string"},
            "at": {"type": "number", "minimum": 0, "maximum": 1},
            "value": {"type": "object",
                      "properties": {a: quantity("angle", target=True) for a in _ANGLES},
                      "additionalProperties": False, "minProperties": 1},
        },
        "required": ["frame", "at", "value"],
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.frame = spec.params["frame"]
        if self.frame not in ctx.dynamics.tree.frames:
            raise SpecError(spec.origin, f"frame: {self.frame!r} is not a link of the robot",
                            "name a URDF link that moves with the planned joints")
        value = spec.params["value"]
        self.axes = tuple(a for a in _ANGLES if a in value)
        self.entries = [value[a] for a in self.axes]
        self.components = tuple(f"{self.frame}.{a}" for a in self.axes)
        self._fun = ctx.dynamics.frame(self.frame)

    def target_entries(self) -> list[float | str]:
        return list(self.entries)

    def residual(self, q: Any, qd: Any, targets: Targets) -> Any:
        r = self._fun(q, qd)[2]
        angles = {
            "roll": ca.atan2(r[2, 1], r[2, 2]),
            "pitch": ca.atan2(-r[2, 0], ca.sqrt(r[0, 0] ** 2 + r[1, 0] ** 2)),
            "yaw": ca.atan2(r[1, 0], r[0, 0]),
        }
        return ca.vertcat(*[angles[a] - targets.value(e)
                            for a, e in zip(self.axes, self.entries, strict=True)])
