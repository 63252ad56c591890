"""Joint velocity limits, exact for all t through the convex hull of dq/ds."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import JOINTS, quantity
from motionspec.constraints.base import Inequality, LinearRows, State
from motionspec.constraints.hull import hull_rows, joint_entries


class JointVelocity(Inequality):
    """``|qd_j(t)| <= v_max`` (rad/s) for every planned joint and every t.

    With ``t = s T``, ``qd = (dq/ds) / T``, so the hull rows ``-v_max T <= c <= v_max T`` on
    the Bernstein coefficients ``c`` of ``dq/ds`` are linear in ``X = [T, P]``.
    """

    type: ClassVar[str] = "joint_velocity"
    family: ClassVar[str] = "velocity"
    unit: ClassVar[str] = "rad/s"
    linear: ClassVar[bool] = True
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "joints": JOINTS,
            # Checked on the SI values: a symmetric limit's magnitude.
            "scale": {"type": "number", "exclusiveMinimum": 0, "maximum": 1,
                      "description": "fraction of each limit the motion may use (default 1): "
                                     "0.6 keeps every velocity within 60 % of its limit"},
            "limits": {"type": "object", "additionalProperties": {
                **quantity("angular_velocity"), "exclusiveMinimum": 0},
                "description": "joint -> limit magnitude (default: the robot file, else the "
                               "URDF's velocity)"},
            "subdivisions": {"type": "integer", "minimum": 1, "maximum": 64,
                             "description": "split each knot span into this many pieces "
                                            "for tighter hull rows (default 1)"},
        },
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.joints = ctx.term_joints(spec)
        overrides = spec.params.get("limits", {})
        vmax = np.array([overrides[j] if j in overrides else ctx.robot.velocity_limit(j)
                         for j in self.joints])
        # A fraction of every limit, explicit or not: one number instead of one per joint.
        vmax = vmax * float(spec.params.get("scale", 1.0))
        self.components = tuple(f"qd[{j}]" for j in self.joints)
        self.lower, self.upper = -vmax.astype(float), vmax.astype(float)

    def state_values(self, state: State) -> ca.SX:
        """Joint velocities (rad/s), for sampling and reports (the hull rows are enforced)."""
        return joint_entries(self, state.qd)

    def linear_rows(self, shrink: float = 0.0) -> LinearRows:
        return hull_rows(self, deriv=1, scale_by_duration=True, shrink=shrink)
