"""The floor: soles and other points of the robot stay on or above the ground.

The ground is the upper envelope of one or more planes (the task's ``ground: {planes}``;
by default the single plane z = 0 of the support sole). A point is above that ground
exactly when it is above every plane, so the floor is one smooth row per point and plane,
with no minimum or maximum for the certificate to enclose. A slope is a tilted plane; a
stair is the support plane plus a plane through the stair's top, tilted steeply enough in
front of its riser to stay above the stair everywhere (conservative: the thin wedge in
front of the riser is forbidden too).

:class:`Floor` (``floor``) is the inequality, added by default for every foot of the robot
file other than the support; :class:`FootOnFloor` (``foot_on_floor``) the equality that
puts a foot flat on the ground, at rest, at one instant (lift-off, touch-down).
"""

from __future__ import annotations

from typing import Any, ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import quantity
from motionspec.constraints.base import Equality, Inequality, State, Targets
from motionspec.errors import SpecError

#: How far a point may be proven below the ground (m) by default: the floor's contact
#: tolerance. A foot put on the floor by ``foot_on_floor`` sits exactly at height 0 there,
#: up to the equality's solver residual (1e-8 m for a plan, 1e-6 m for a replan), so no
#: certificate can prove ``height >= 0`` at that instant; 0.1 mm is below what a compliant
#: contact sinks under the robot's weight (0.13 mm with MuJoCo's stiff solimp, 1.9 mm with
#: its default) and two orders above those residuals. The planner keeps 0 on its grid.
CONTACT_TOLERANCE = 1e-4

#: One plane of the ground: through the point ``(x, y, z)`` of the support sole frame
#: (default the origin), tilted by ``pitch`` about y then ``roll`` about x (rad; a positive
#: pitch lowers the plane ahead, as a sole pitched toe-down).
PLANE: dict[str, Any] = {
    "type": "object",
    "properties": {"x": quantity("length"), "y": quantity("length"), "z": quantity("length"),
                   "pitch": quantity("angle"), "roll": quantity("angle")},
    "additionalProperties": False,
}

_POINT = {"type": "array", "items": quantity("length"), "minItems": 3, "maxItems": 3}


def plane_normal(plane: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """``(point, unit normal)`` of a plane: the support frame's z axis turned by
    ``Ry(pitch) Rx(roll)``, the same fixed-axis angles as a sole's orientation."""
    pitch, roll = float(plane.get("pitch", 0.0)), float(plane.get("roll", 0.0))
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    normal = ry @ rx @ np.array([0.0, 0.0, 1.0])
    point = np.array([float(plane.get(a, 0.0)) for a in "xyz"])
    return point, normal


def sole_corners(foot: Any) -> np.ndarray:
    """The four corners (4 x 3, m) of a foot's sole rectangle in its sole frame."""
    return np.array([[x, y, 0.0] for x in foot.x for y in foot.y], dtype=float)


def non_support_foot(spec, ctx, name: str, why: str) -> Any:
    """The robot file's foot ``name`` for a term that needs a foot other than the support;
    a one-line SpecError naming the term when it is unknown or the support (``why``: the
    reason the support cannot be named)."""
    feet = ctx.task.robot.feet
    if name not in feet:
        raise SpecError(spec.origin, f"foot: {name!r} is not a foot of the robot",
                        f"use one of: {', '.join(feet)}")
    if name == ctx.task.support:
        raise SpecError(spec.origin, f"foot: {name!r} is the support foot",
                        f"{why}; name another foot")
    return feet[name]


class Floor(Inequality):
    """Heights (m) of points above every plane of the ground, ``>= -tolerance``, every t.

    ``foot: NAME`` takes the four corners of that foot's sole (the default floor of every
    foot but the support); ``frame`` with ``points`` (offsets in that frame) and an optional
    ``radius`` (spheres; two points of a frame and a radius are a capsule, whose lowest
    point over a plane is always at one of its end spheres) guards any other link. The
    planner keeps the heights >= 0 (``plan_margin`` more if given); certificates prove
    ``>= -tolerance`` (default :data:`CONTACT_TOLERANCE`: a foot on the floor is at 0).
    """

    type: ClassVar[str] = "floor"
    family: ClassVar[str] = "floor"
    unit: ClassVar[str] = "m"
    continuously_differentiable: ClassVar[bool] = True
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "foot": {"type": "string", "description": "a foot of the robot file"},
            "frame": {"type": "string"},
            "points": {"type": "array", "items": _POINT, "minItems": 1},
            "radius": {**quantity("length"), "minimum": 0},
            "planes": {"type": "array", "items": PLANE, "minItems": 1, "maxItems": 16},
            "tolerance": {**quantity("length"), "minimum": 0, "maximum": 0.01},
            "plan_margin": {**quantity("length"), "minimum": 0, "maximum": 0.1},
        },
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        params = spec.params
        foot_name = params.get("foot")
        if (foot_name is None) == ("frame" not in params):
            raise SpecError(spec.origin, "floor needs a foot or a frame (one of them)",
                            "give foot: NAME (its sole corners) or frame: LINK with points:")
        if foot_name is not None:
            foot = non_support_foot(spec, ctx, foot_name, "the support sole is the ground's "
                                    "reference")
            if "points" in params or "radius" in params:
                raise SpecError(spec.origin, "floor: a foot's points are its sole corners",
                                "remove points/radius, or use frame: with points:")
            self.frame, points = foot.frame, sole_corners(foot)
        else:
            self.frame = params["frame"]
            points = np.array(params.get("points", [[0.0, 0.0, 0.0]]), dtype=float)
        self.points = points
        self.radius = float(params.get("radius", 0.0))
        self.planes = tuple(plane_normal(p) for p in params.get("planes", [{}]))
        self._fun = ctx.frame(spec, self.frame)
        self.tolerance = float(params.get("tolerance", CONTACT_TOLERANCE))
        self.plan_margin = float(params.get("plan_margin", 0.0))
        multi = len(self.planes) > 1
        self.components = tuple(
            f"{self.frame}.height[{i}]" + (f"@plane{k}" if multi else "")
            for k in range(len(self.planes)) for i in range(len(points)))
        n = len(self.components)
        self.lower, self.upper = np.full(n, -self.tolerance), np.full(n, np.inf)

    @property
    def pinned(self) -> tuple[float, ...]:
        """Instants where the task's ``foot_on_floor`` puts this foot on the floor: there
        every corner is exactly at 0, fixed by that equality."""
        foot = self.spec.params.get("foot")
        return tuple(float(t.params["at"]) for t in self.ctx.task.equalities
                     if t.type == "foot_on_floor" and t.params.get("foot") == foot)

    def active(self, s: np.ndarray) -> np.ndarray:
        """The window, less the instants a ``foot_on_floor`` pins: there the four corner
        rows would repeat the equality's three (height, roll, pitch) as active bounds, a
        rank-deficient set that slows IPOPT down; the certificate, which proves every
        interval of the window including those instants, is unchanged."""
        out = super().active(s)
        s = np.asarray(s, dtype=float)
        for at in self.pinned:
            out &= s != at
        return out

    def planning_bounds(self, safety: float) -> tuple[np.ndarray, np.ndarray]:
        """The planner keeps every height >= ``plan_margin`` (default 0: on or above the
        ground), the tolerance being only the certificate's room at the contact instants."""
        lower, upper = super().planning_bounds(safety)
        return np.maximum(lower, self.plan_margin), upper

    def state_values(self, state: State) -> ca.SX:
        p, _, rot, _ = self._fun(state.q, state.qd)
        out = []
        for origin, normal in self.planes:
            n = ca.DM(normal)
            base = ca.dot(n, p - ca.DM(origin)) - self.radius
            turned = ca.mtimes(n.T, rot)  # n' R: the height of each offset is n' R a
            out += [base + ca.mtimes(turned, ca.DM(point)) for point in self.points]
        return ca.vertcat(*out)


class FootOnFloor(Equality):
    """A foot flat on the ground, at rest, at the normalised instant ``at``.

    Expands to the sole's height ``z`` (default 0), ``roll`` and ``pitch`` (default 0) in the
    support sole frame, each a value or a task target (a landing on a slope: ``z:
    landing.z, pitch: landing.pitch``), and, where the basis does not already make every
    velocity vanish at that end, the sole's linear and angular velocity. Where the sole
    stands in the plane (x, y, yaw) is the task's ``frame_position`` / ``frame_orientation``.
    """

    type: ClassVar[str] = "foot_on_floor"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "foot": {"type": "string", "description": "a foot of the robot file"},
            "at": {"type": "number", "minimum": 0, "maximum": 1},
            "z": quantity("length", target=True),
            "roll": quantity("angle", target=True),
            "pitch": quantity("angle", target=True),
        },
        "required": ["foot", "at"],
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.frame = non_support_foot(spec, ctx, spec.params["foot"],
                                      "the support sole is fixed on the floor already").frame
        self._fun = ctx.frame(spec, self.frame)
        self.entries: list[float | str] = [spec.params.get(k, 0.0) for k in ("z", "roll", "pitch")]
        basis = ctx.task.basis
        zero = basis.start_zero if self.at == 0.0 else basis.end_zero if self.at == 1.0 else ()
        # A clamped basis with zero velocity at this end makes the velocity rows identically
        # 0: IPOPT would see zero rows of the Jacobian (rank deficient), so they are left out.
        self.velocity = 1 not in zero
        names = [f"{self.frame}.position.z", f"{self.frame}.orientation.roll",
                 f"{self.frame}.orientation.pitch"]
        if self.velocity:
            names += [f"{self.frame}.{k}.{a}" for k in ("velocity", "angular_velocity")
                      for a in "xyz"]
            self.entries += [0.0] * 6
        self.components = tuple(names)

    def target_entries(self) -> list[float | str]:
        return list(self.entries)

    def residual(self, q: Any, qd: Any, targets: Targets) -> Any:
        p, v, r, w = self._fun(q, qd)
        values = [p[2], ca.atan2(r[2, 1], r[2, 2]),
                  ca.atan2(-r[2, 0], ca.sqrt(r[0, 0] ** 2 + r[1, 0] ** 2))]
        if self.velocity:
            values += [v[k] for k in range(3)] + [w[k] for k in range(3)]
        return ca.vertcat(*[value - targets.value(entry)
                            for value, entry in zip(values, self.entries, strict=True)])
