"""Balance: the zero moment point stays inside the support sole."""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import interval
from motionspec.constraints.base import CertificateRows, Inequality, State
from motionspec.dynamics import GRAVITY


class Zmp(Inequality):
    """ZMP sagittal (x) and frontal (y) inside the support sole rectangle (m), every t.

    Bounds default to the support foot's sole rectangle in the robot file, in the z-up sole
    frame; ``x: [lo, hi]`` / ``y: [lo, hi]`` override them, ``axes`` picks components.
    """

    type: ClassVar[str] = "zmp"
    family: ClassVar[str] = "zmp"
    unit: ClassVar[str] = "m"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "x": {**interval("length"), "description": "sagittal bounds [lo, hi] in the "
                  "support sole frame (default: the robot file's sole rectangle)"},
            "y": {**interval("length"), "description": "frontal bounds [lo, hi] (default: "
                  "the sole rectangle)"},
            "axes": {"type": "array", "items": {"enum": ["x", "y"]}, "minItems": 1,
                     "uniqueItems": True, "default": ["x", "y"],
                     "description": "which ZMP components are bounded"},
            "min_normal_force": {"type": "number", "exclusiveMinimum": 0, "x-unit": "force",
                                 "default": 1.0,
                                 "description": "the sole must press on the ground with at "
                                                "least this force (N)"},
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

    def certificate_rows(self, state: State) -> CertificateRows:
        """Division-free: ``x_lo fz <= -ny <= x_hi fz``, ``y_lo fz <= nx <= y_hi fz`` and
        ``fz >= min_normal_force`` (N).

        Equivalent to the ZMP bounds while the foot presses on the ground, and far tighter
        under interval arithmetic than the ratio, whose enclosure explodes as soon as the
        one of ``fz`` nears 0.
        """
        fz, nx, ny = state.wrench[2], state.wrench[3], state.wrench[4]
        moment = {"x": -ny, "y": nx}
        f_min = float(self.spec.params.get("min_normal_force", 1.0))
        g, labels, comp, scale = [f_min - fz], [f"fz >= {f_min:g} N"], [0], [0.0]
        # An excess in N m is about excess / weight in m: fz stays near the robot's weight.
        weight = 1.0 / (sum(b.mass for b in self.ctx.dynamics.tree.bodies) * GRAVITY)
        for c, axis in enumerate(self.axes):
            g += [moment[axis] - self.upper[c] * fz, self.lower[c] * fz - moment[axis]]
            labels += [f"zmp.{axis} <= {self.upper[c]:.6g} (as moment)",
                       f"zmp.{axis} >= {self.lower[c]:.6g} (as moment)"]
            comp += [c, c]
            scale += [weight, weight]
        families = ("contact",) + ("zmp",) * (len(g) - 1)
        return CertificateRows(ca.vertcat(*g), tuple(labels), tuple(comp), tuple(scale),
                               families, ("N",) + ("N m",) * (len(g) - 1))
