"""A foot comes down to the floor (and leaves it) slowly: the landing funnel.

A plan that puts a sole on the floor at rest at one instant says nothing about the
instants just before. An optimum typically brings the sole in pitched, one corner a
fraction of a millimetre above the ground while the sole still sweeps forward at a few
hundred mm/s; on a robot, a compliant contact sinks and a joint controller lags by that
much, so the corner strikes early, drags on the floor and kicks the robot's centre of
pressure away from the plan's ZMP. The funnel bounds every sole corner's speed by its
height: a corner ``h`` above the ground moves, along the ground and toward it, at most
``speed + rate * h``. Near the floor the sole is almost still, however early it touches.

Each row is smooth (a corner's velocity against a linear function of its height: no
norm, no minimum), one per corner, plane and direction (two along the plane, one toward
it), so the certificate encloses it as it does the floor.
"""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import quantity
from motionspec.constraints.base import Inequality, State
from motionspec.constraints.floor import PLANE, non_support_foot, plane_normal, sole_corners

#: Defaults: 10 mm/s at the floor, and 30 mm/s more per millimetre of height (a corner 1 cm
#: up may move at 0.31 m/s). A corner that a controller's lag or the contact's give brings
#: down 0.3 mm early then touches at <= 19 mm/s: under 0.4 mm of drag before it stops.
SPEED = 0.01
RATE = 30.0


def _tangents(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane with this normal (the first in the x-z plane)."""
    t1 = np.cross([0.0, 1.0, 0.0], normal)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(normal, t1)


class FootApproach(Inequality):
    """Each corner of a foot's sole moves at most ``speed + rate * height`` (m/s) along the
    ground (both directions of the plane) and toward it, every t; ``height`` is the
    corner's height above each plane of the ground (``planes``, default the task's
    ``ground: {planes}``)."""

    type: ClassVar[str] = "foot_approach"
    family: ClassVar[str] = "approach"
    unit: ClassVar[str] = "m/s"
    continuously_differentiable: ClassVar[bool] = True
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "foot": {"type": "string", "description": "a foot of the robot file"},
            "speed": {**quantity("velocity"), "minimum": 0, "default": SPEED,
                      "description": "the largest corner speed at the floor"},
            "rate": {"type": "number", "exclusiveMinimum": 0, "default": RATE,
                     "description": "allowed speed per metre of height (1/s)"},
            "planes": {"type": "array", "items": PLANE, "minItems": 1, "maxItems": 16,
                       "description": "the ground (default: the task's ground planes)"},
        },
        "required": ["foot"],
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        params = spec.params
        foot = non_support_foot(spec, ctx, params["foot"], "the support sole does not move")
        self.frame = foot.frame
        self.corners = sole_corners(foot)
        self.speed = float(params.get("speed", SPEED))
        self.rate = float(params.get("rate", RATE))
        ground = ctx.task.ground
        planes = params.get("planes") or (ground.planes if ground is not None else [{}])
        self.planes = tuple(plane_normal(p) for p in planes)
        self._fun = ctx.frame(spec, self.frame)
        multi = len(self.planes) > 1
        self.components = tuple(
            f"{self.frame}.corner[{i}].{d}" + (f"@plane{k}" if multi else "")
            for k in range(len(self.planes)) for i in range(len(self.corners))
            for d in ("along+", "along-", "across+", "across-", "down"))
        n = len(self.components)
        self.lower, self.upper = np.full(n, -np.inf), np.zeros(n)

    def state_values(self, state: State) -> ca.SX:
        p, v, rot, w = self._fun(state.q, state.qd)
        out = []
        for origin, normal in self.planes:
            t1, t2 = _tangents(normal)
            n = ca.DM(normal)
            for corner in self.corners:
                arm = ca.mtimes(rot, ca.DM(corner))
                vc = v + ca.cross(w, arm)
                allowed = self.speed + self.rate * ca.dot(n, p + arm - ca.DM(origin))
                along, across = ca.dot(ca.DM(t1), vc), ca.dot(ca.DM(t2), vc)
                out += [along - allowed, -along - allowed, across - allowed,
                        -across - allowed, -ca.dot(n, vc) - allowed]
        return ca.vertcat(*out)
