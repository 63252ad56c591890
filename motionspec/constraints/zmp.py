"""Balance: the zero moment point stays inside the support sole."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import interval
from motionspec.constraints.base import Inequality, State


class Zmp(Inequality):
    """ZMP sagittal (x) and frontal (y) inside the support sole rectangle (m), every t.

    Bounds default to the support foot's sole rectangle in the robot file, in the z-up sole
    frame; ``x: [lo, hi]`` / ``y: [lo, hi]`` override them, ``axes`` picks components.
    """

    type: ClassVar[str] = "zmp"
    family: ClassVar[str] = "zmp"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "x": interval("length"),
            "y": interval("length"),
            "axes": {"type": "array", "items": {"enum": ["x", "y"]}, "minItems": 1,
                     "uniqueItems": True},
        },
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        foot = ctx.support_foot
        self.axes = tuple(spec.params.get("axes", ("x", "y")))
        bounds = {"x": spec.params.get("x", foot.x), "y": spec.params.get("y", foot.y)}
        self.components = tuple(f"zmp.{a}" for a in self.axes)
        self.lower = np.array([bounds[a][0] for a in self.axes], dtype=float)
        self.upper = np.array([bounds[a][1] for a in self.axes], dtype=float)

    def state_values(self, state: State) -> ca.SX:
        return ca.vertcat(*[state.zmp["xy".index(a)] for a in self.axes])
