"""The centre of mass: where it is at an instant (equality), where it stays (inequality)."""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import interval, xyz
from motionspec.constraints.base import Equality, Inequality, State, Targets
from motionspec.errors import SpecError

_AT = {"type": "number", "minimum": 0, "maximum": 1, "description": "normalised time s = t / T"}
_AXES = ("x", "y", "z")


class ComPosition(Equality):
    """Components of the centre of mass (m) at ``at``, in the support sole frame; each a
    length or a target name, so ``replan`` can move it."""

    type: ClassVar[str] = "com_position"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {"at": _AT, "value": xyz("length")},
        "required": ["at", "value"],
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        value = spec.params["value"]
        self.axes = tuple(a for a in _AXES if a in value)
        self.entries = [value[a] for a in self.axes]
        self.components = tuple(f"com.{a}" for a in self.axes)
        self._fun = ctx.dynamics.center_of_mass()

    def target_entries(self) -> list[float | str]:
        return list(self.entries)

    def residual(self, q: Any, qd: Any, targets: Targets) -> Any:
        c = self._fun(q, qd)[0]
        return ca.vertcat(*[c[_AXES.index(a)] - targets.value(e)
                            for a, e in zip(self.axes, self.entries, strict=True)])


class ComBounds(Inequality):
    """``lo <= com_a(t) <= hi`` (m) for the axes given (``x``, ``y``, ``z``: each ``[lo,
    hi]`` in the support sole frame), every t of the window.

    ``over_support: true`` bounds x and y by the support sole's rectangle, a static balance
    margin that the ZMP does not give: the ZMP may sit in the sole while the CoM does not.
    """

    type: ClassVar[str] = "com_bounds"
    family: ClassVar[str] = "com"
    unit: ClassVar[str] = "m"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {**{a: interval("length") for a in _AXES},
                       "over_support": {"type": "boolean",
                                        "description": "x and y inside the support sole "
                                                       "rectangle (default false)"}},
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        bounds = {a: spec.params[a] for a in _AXES if a in spec.params}
        if spec.params.get("over_support", False):
            foot = ctx.support_foot
            bounds = {"x": foot.x, "y": foot.y, **bounds}
        if not bounds:
            raise SpecError(spec.origin, "com_bounds needs a bound",
                            "give x:, y: or z: as [lower, upper], or over_support: true")
        self.axes = tuple(a for a in _AXES if a in bounds)
        self.lower = np.array([float(bounds[a][0]) for a in self.axes])
        self.upper = np.array([float(bounds[a][1]) for a in self.axes])
        bad = [a for a, lo, hi in zip(self.axes, self.lower, self.upper, strict=True)
               if not lo < hi]
        if bad:
            raise SpecError(spec.origin, f"com_bounds.{bad[0]}: lower is not below upper",
                            "give [lower, upper] with lower < upper (m)")
        self.components = tuple(f"com.{a}" for a in self.axes)

    def state_values(self, state: State) -> ca.SX:
        return ca.vertcat(*[state.com[_AXES.index(a)] for a in self.axes])
