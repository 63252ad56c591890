"""Stand-ins for the built-in plugins: their ``kind`` and the very ``params_schema`` the
built-ins declare (read from their classes, so the two cannot drift apart), nothing else.

The spec loader only reads ``kind`` and ``params_schema``; tests register these into fresh
registries so they never depend on which plugins the entry points provide.
"""

from __future__ import annotations

from typing import Any

from motionspec.constraints.frame import FramePosition as _FramePosition
from motionspec.constraints.frame import FrameVelocity as _FrameVelocity
from motionspec.constraints.joint_position import JointPosition as _JointPosition
from motionspec.constraints.joint_torque import JointTorque as _JointTorque
from motionspec.constraints.joint_velocity import JointVelocity as _JointVelocity
from motionspec.constraints.zmp import Zmp as _Zmp
from motionspec.costs.torque_squared import TorqueSquared as _TorqueSquared
from motionspec.registry import Registry


def _stand_in(real: type) -> type:
    """A class with only ``real``'s kind and params schema."""
    attrs: dict[str, Any] = {"kind": real.kind, "params_schema": real.params_schema}
    return type(real.__name__, (), attrs)


def registries() -> tuple[Registry, Registry]:
    """Fresh (constraints, costs) registries holding only the stand-ins (no entry points)."""
    constraints = Registry("motionspec.tests.constraints")
    for name, real in {
        "frame_position": _FramePosition,
        "frame_velocity": _FrameVelocity,
        "joint_position": _JointPosition,
        "joint_velocity": _JointVelocity,
        "joint_torque": _JointTorque,
        "zmp": _Zmp,
    }.items():
        constraints.register(name, _stand_in(real))
    costs = Registry("motionspec.tests.costs")
    costs.register("torque_squared", _stand_in(_TorqueSquared))
    return constraints, costs
