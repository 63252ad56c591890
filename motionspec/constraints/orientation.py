"""Frame orientation equality at a normalised instant (roll, pitch, yaw)."""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca

from motionspec.constraints._schema import quantity
from motionspec.constraints.frame import RELATIVE_TO, FrameEquality

_ANGLES = ("roll", "pitch", "yaw")


class FrameOrientation(FrameEquality):
    """Roll, pitch and/or yaw (rad) of ``frame`` at ``at``, relative to the support sole
    (or to ``relative_to``).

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
            "relative_to": RELATIVE_TO,
        },
        "required": ["frame", "at", "value"],
        "additionalProperties": False,
    }

    output: ClassVar[int] = 2
    axis_names: ClassVar[tuple[str, ...]] = _ANGLES

    def quantities(self, q: Any, qd: Any) -> dict[str, Any]:
        r = self.kinematics(q, qd)[self.output]
        return {
            "roll": ca.atan2(r[2, 1], r[2, 2]),
            "pitch": ca.atan2(-r[2, 0], ca.sqrt(r[0, 0] ** 2 + r[1, 0] ** 2)),
            "yaw": ca.atan2(r[1, 0], r[0, 0]),
        }
