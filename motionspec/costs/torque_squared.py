"""Integral of the sum of squared joint torques."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca

from motionspec.constraints._schema import JOINTS
from motionspec.constraints.base import Cost, State


class TorqueSquared(Cost):
    """``weight * integral_0^T sum_j tau_j(t)^2 dt`` (N^2 m^2 s), the seed's energy proxy."""

    type: ClassVar[str] = "torque_squared"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "weight": {"type": "number", "exclusiveMinimum": 0, "default": 1.0,
                       "description": "factor on the integral"},
            "joints": JOINTS},
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self._index = [ctx.joints.index(j) for j in ctx.term_joints(spec)]

    def integrand(self, state: State) -> ca.SX:
        return ca.sumsqr(ca.vertcat(*[state.tau[i] for i in self._index]))
