"""Joint position limits, exact for all t through the B-spline convex hull."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import JOINTS, interval
from motionspec.constraints.base import Inequality, LinearRows, State
from motionspec.constraints.hull import hull_rows, joint_entries


class JointPosition(Inequality):
    """``q_min <= q_j(t) <= q_max`` (rad) for every planned joint ``j`` and every t.

    Limits default to the robot file, else the URDF; ``limits: {joint: [lo, hi]}`` overrides.
    """

    type: ClassVar[str] = "joint_position"
    family: ClassVar[str] = "position"
    unit: ClassVar[str] = "rad"
    linear: ClassVar[bool] = True
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "joints": JOINTS,
            "limits": {"type": "object", "additionalProperties": interval("angle")},
            "subdivisions": {"type": "integer", "minimum": 1, "maximum": 64},
        },
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.joints = ctx.term_joints(spec)
        overrides = spec.params.get("limits", {})
        bounds = [tuple(overrides[j]) if j in overrides else ctx.robot.position_limits(j)
                  for j in self.joints]
        self.components = tuple(f"q[{j}]" for j in self.joints)
        self.lower = np.array([b[0] for b in bounds], dtype=float)
        self.upper = np.array([b[1] for b in bounds], dtype=float)

    def state_values(self, state: State) -> ca.SX:
        """Joint angles (rad), for sampling and reports (the hull rows are enforced)."""
        return joint_entries(self, state.q)

    def linear_rows(self, shrink: float = 0.0) -> LinearRows:
        return hull_rows(self, deriv=0, scale_by_duration=False, shrink=shrink)
