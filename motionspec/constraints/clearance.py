"""Clearance: points of a frame stay above (or below) given heights over the support sole."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import quantity
from motionspec.constraints.base import Inequality, State
from motionspec.errors import SpecError

_POINT = {"type": "array", "items": quantity("length"), "minItems": 3, "maxItems": 3}


class FrameClearance(Inequality):
    """``min <= z_i(t) <= max`` (m) for points ``i`` fixed in ``frame``, every t of the window.

    ``z`` is the height in the z-up support sole frame, i.e. above the ground the robot
    stands on. ``points`` are offsets in ``frame`` (default its origin): the four corners of
    a swing sole keep the whole sole above the ground, not just its centre. With
    ``during: [s0, s1]`` the bound holds only then, e.g. a clearance over the middle of a
    step while the foot still touches the ground at lift-off and landing.
    """

    type: ClassVar[str] = "frame_clearance"
    family: ClassVar[str] = "clearance"
    unit: ClassVar[str] = "m"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "frame": {"type": "string", "description": "a frame of the robot (URDF link or "
                      "robot-file frame)"},
            "points": {"type": "array", "items": _POINT, "minItems": 1,
                       "default": [[0, 0, 0]],
                       "description": "offsets [x, y, z] in the frame (default: its origin)"},
            "min": {**quantity("length"), "description": "lowest height above the support "
                    "sole plane"},
            "max": {**quantity("length"), "description": "highest height"},
        },
        "required": ["frame"],
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.frame = spec.params["frame"]
        self._fun = ctx.frame(spec, self.frame)
        if "min" not in spec.params and "max" not in spec.params:
            raise SpecError(spec.origin, "frame_clearance needs a bound",
                            "give min: (a height such as 1 cm) and/or max:")
        self.points = np.array(spec.params.get("points", [[0.0, 0.0, 0.0]]), dtype=float)
        lower = float(spec.params.get("min", -np.inf))
        upper = float(spec.params.get("max", np.inf))
        if not lower < upper:
            raise SpecError(spec.origin, f"min {lower} is not below max {upper}",
                            "give min < max (m)")
        n = len(self.points)
        self.components = tuple(f"{self.frame}.z[{i}]" for i in range(n))
        self.lower, self.upper = np.full(n, lower), np.full(n, upper)

    def state_values(self, state: State) -> ca.SX:
        p, _, rot, _ = self._fun(state.q, state.qd)
        return ca.vertcat(*[p[2] + ca.mtimes(rot[2, :], ca.DM(point))
                            for point in self.points])
