"""Frame position and velocity equalities at a normalised instant."""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca

from motionspec.constraints._schema import xyz
from motionspec.constraints.base import Equality, Targets

_AT = {"type": "number", "minimum": 0, "maximum": 1,
       "description": "normalised time s = t / T"}


#: ``relative_to``: express the quantity relative to another frame instead of the support sole.
RELATIVE_TO = {"type": "string",
               "description": "a frame: the quantity relative to it, in its axes (default: "
                              "the support sole frame)"}


class FrameEquality(Equality):
    """Components of a frame quantity equal given values: in the support sole frame, or
    relative to the frame ``relative_to`` (at the same instant) and in its axes."""

    output: ClassVar[int]
    axis_names: ClassVar[tuple[str, ...]] = ("x", "y", "z")

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.frame = spec.params["frame"]
        self._fun = ctx.frame(spec, self.frame)
        reference = spec.params.get("relative_to")
        self._reference = None if reference is None else ctx.frame(spec, reference)
        value = spec.params["value"]
        self.axes = tuple(a for a in self.axis_names if a in value)
        self.entries = [value[a] for a in self.axes]
        self.components = tuple(f"{self.frame}.{self.type.split('_')[1]}.{a}"
                                for a in self.axes)

    def target_entries(self) -> list[float | str]:
        return list(self.entries)

    def kinematics(self, q: Any, qd: Any) -> tuple[Any, Any, Any, Any]:
        """``(p, v, R, w)`` of the frame, relative to ``relative_to`` when given.

        Relative to a frame B (position ``p_b``, rotation ``R_b``, velocities ``v_b``,
        ``w_b``): ``R_b' (p - p_b)``, the velocity seen from B ``R_b' (v - v_b - w_b x
        (p - p_b))``, ``R_b' R`` and ``R_b' (w - w_b)``.
        """
        p, v, rot, w = self._fun(q, qd)
        if self._reference is None:
            return p, v, rot, w
        p_b, v_b, rot_b, w_b = self._reference(q, qd)
        d = p - p_b
        back = rot_b.T
        return (ca.mtimes(back, d), ca.mtimes(back, v - v_b - ca.cross(w_b, d)),
                ca.mtimes(back, rot), ca.mtimes(back, w - w_b))

    def quantities(self, q: Any, qd: Any) -> dict[str, Any]:
        """Each axis's value (named as in ``axis_names``) from the frame kinematics."""
        out = self.kinematics(q, qd)[self.output]
        return {a: out[k] for k, a in enumerate(self.axis_names)}

    def residual(self, q: Any, qd: Any, targets: Targets) -> Any:
        values = self.quantities(q, qd)
        return ca.vertcat(*[values[a] - targets.value(e)
                            for a, e in zip(self.axes, self.entries, strict=True)])


class FramePosition(FrameEquality):
    """Position (m) of ``frame`` at ``at``, in the support sole frame (or ``relative_to``)."""

    type: ClassVar[str] = "frame_position"
    output: ClassVar[int] = 0
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {"frame": {"type": "string"}, "at": _AT, "value": xyz("length"),
                       "relative_to": RELATIVE_TO},
        "required": ["frame", "at", "value"],
        "additionalProperties": False,
    }


class FrameVelocity(FrameEquality):
    """Linear velocity (m/s) of ``frame`` at ``at``, in the support sole frame (or seen from
    ``relative_to``)."""

    type: ClassVar[str] = "frame_velocity"
    output: ClassVar[int] = 1
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {"frame": {"type": "string"}, "at": _AT, "value": xyz("velocity"),
                       "relative_to": RELATIVE_TO},
        "required": ["frame", "at", "value"],
        "additionalProperties": False,
    }
