"""Joint torque limits from the inverse dynamics."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import JOINTS, quantity
from motionspec.constraints.base import Inequality, State


class JointTorque(Inequality):
    """``|tau_j(t)| <= tau_max`` (N m) for the named joints and every t.

    Torques come from the inverse dynamics with the support sole fixed; limits default to
    the robot file, else the URDF's ``effort``.
    """

    type: ClassVar[str] = "joint_torque"
    family: ClassVar[str] = "torque"
    unit: ClassVar[str] = "N m"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "joints": JOINTS,
            # Checked on the SI values: a symmetric limit's magnitude.
            "scale": {"type": "number", "exclusiveMinimum": 0, "maximum": 1,
                      "description": "fraction of each limit the motion may use (default 1): "
                                     "0.6 keeps every torque within 60 % of its limit"},
            "limits": {"type": "object",
                       "additionalProperties": {**quantity("torque"), "exclusiveMinimum": 0},
                       "description": "joint -> limit magnitude (default: the robot file, "
                                      "else the URDF's effort)"},
        },
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.joints = ctx.term_joints(spec)
        overrides = spec.params.get("limits", {})
        tmax = np.array([overrides[j] if j in overrides else ctx.robot.torque_limit(j)
                         for j in self.joints])
        # A fraction of every limit, explicit or not: one number instead of one per joint.
        tmax = tmax * float(spec.params.get("scale", 1.0))
        self.components = tuple(f"tau[{j}]" for j in self.joints)
        self.lower, self.upper = -tmax.astype(float), tmax.astype(float)
        self._index = [ctx.joints.index(j) for j in self.joints]

    def state_values(self, state: State) -> ca.SX:
        return ca.vertcat(*[state.tau[i] for i in self._index])
