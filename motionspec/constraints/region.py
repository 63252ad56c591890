"""Where points of a frame may be: inside an axis-aligned box, or outside a box or a sphere.

Both are in the support sole frame, in a window (``during``) like every inequality. They
bound *points* fixed in the frame (default its origin), not the link's solid: to keep a sole
out of an obstacle, list its corners (and points along its edges when the obstacle is
narrower than the sole).
"""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import interval, quantity
from motionspec.constraints.base import CertificateRows, Inequality, State
from motionspec.errors import SpecError

_AXES = ("x", "y", "z")
_POINT = {"type": "array", "items": quantity("length"), "minItems": 3, "maxItems": 3}
_FRAME = {"type": "string", "description": "a frame of the robot (URDF link or robot-file "
                                           "frame)"}
_POINTS = {"type": "array", "items": _POINT, "minItems": 1, "default": [[0, 0, 0]],
           "description": "offsets [x, y, z] in the frame (default: its origin)"}
_BOX = {"type": "object", "minProperties": 1, "additionalProperties": False,
        "properties": {a: interval("length") for a in _AXES},
        "description": "axis-aligned box of the support sole frame, [lo, hi] per axis; an "
                       "axis left out is unbounded"}


def _box(spec, key: str) -> dict[str, tuple[float, float]]:
    box = {a: (float(v[0]), float(v[1])) for a, v in spec.params[key].items()}
    for a, (lo, hi) in box.items():
        if not lo < hi:
            raise SpecError(spec.origin, f"{key}.{a}: {lo:.6g} is not below {hi:.6g}",
                            "give [lower, upper] with lower < upper (m)")
    return box


class _FramePoints(Inequality):
    unit: ClassVar[str] = "m"

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.frame = spec.params["frame"]
        self._fun = ctx.frame(spec, self.frame)
        self.points = np.array(spec.params.get("points", [[0.0, 0.0, 0.0]]), dtype=float)

    def positions(self, state: State) -> list[ca.SX]:
        """Each point's position (m) in the support sole frame."""
        p, _, rot, _ = self._fun(state.q, state.qd)
        return [p + ca.mtimes(rot, ca.DM(point)) for point in self.points]


class FrameInside(_FramePoints):
    """``lo_a <= p_a(t) <= hi_a`` (m) for points of ``frame`` and the box's axes, every t of
    the window: a workspace the points may not leave (e.g. never behind the start)."""

    type: ClassVar[str] = "frame_inside"
    family: ClassVar[str] = "region"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {"frame": _FRAME, "points": _POINTS, "box": _BOX},
        "required": ["frame", "box"],
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        box = _box(spec, "box")
        self.axes = tuple(a for a in _AXES if a in box)
        n = len(self.points)
        self.components = tuple(f"{self.frame}.{a}[{i}]" for i in range(n) for a in self.axes)
        self.lower = np.array([box[a][0] for _ in range(n) for a in self.axes])
        self.upper = np.array([box[a][1] for _ in range(n) for a in self.axes])

    def state_values(self, state: State) -> ca.SX:
        return ca.vertcat(*[p[_AXES.index(a)] for p in self.positions(state)
                            for a in self.axes])


class FrameOutside(_FramePoints):
    """Points of ``frame`` stay at least ``margin`` (m) outside a ``box`` or a ``sphere``
    of the support sole frame, every t of the window: an obstacle to step over or around.

    The value of a point is its clearance: for a sphere the distance to its surface; for a
    box the largest of its signed distances to the faces' planes (positive outside), which is
    at least ``margin`` exactly when the point is outside the box grown by ``margin`` along
    the axes. The box's value is a maximum, which the verified backends enclose by the
    natural extension only (no derivative form across its kinks): sound, and bisection
    makes it tight.
    """

    type: ClassVar[str] = "frame_outside"
    family: ClassVar[str] = "region"
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "frame": _FRAME, "points": _POINTS, "box": _BOX,
            "sphere": {"type": "object", "required": ["center", "radius"],
                       "additionalProperties": False,
                       "properties": {"center": _POINT,
                                      "radius": {**quantity("length"), "exclusiveMinimum": 0}},
                       "description": "a ball of the support sole frame: centre and radius"},
            "margin": {**quantity("length"), "minimum": 0, "default": 0.0,
                       "description": "the smallest clearance allowed (m)"},
        },
        "required": ["frame"],
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        if ("box" in spec.params) == ("sphere" in spec.params):
            raise SpecError(spec.origin, "frame_outside needs one obstacle",
                            "give either box: {x: [lo, hi], ...} or sphere: {center, radius}")
        self.box = _box(spec, "box") if "box" in spec.params else None
        sphere = spec.params.get("sphere")
        self.sphere = None if sphere is None else (
            np.array(sphere["center"], dtype=float), float(sphere["radius"]))
        n = len(self.points)
        self.components = tuple(f"{self.frame}.clearance[{i}]" for i in range(n))
        self.lower = np.full(n, float(spec.params.get("margin", 0.0)))
        self.upper = np.full(n, np.inf)

    def state_values(self, state: State) -> ca.SX:
        out = []
        for p in self.positions(state):
            if self.sphere is not None:
                centre, radius = self.sphere
                out.append(ca.norm_2(p - ca.DM(centre)) - radius)
                continue
            faces = []
            for a, (lo, hi) in self.box.items():
                k = _AXES.index(a)
                faces += [p[k] - hi, lo - p[k]]
            value = faces[0]
            for face in faces[1:]:
                value = ca.fmax(value, face)
            out.append(value)
        return ca.vertcat(*out)

    def certificate_rows(self, state: State) -> CertificateRows:
        """For a sphere, ``(r + margin)^2 - |p - c|^2 <= 0``: the same set without the square
        root, smooth everywhere (the distance is not at the centre); a box keeps the
        default ``margin - value <= 0``."""
        if self.sphere is None:
            return super().certificate_rows(state)
        centre, radius = self.sphere
        reach = radius + float(self.lower[0])
        g = [reach**2 - ca.sumsqr(p - ca.DM(centre)) for p in self.positions(state)]
        labels = tuple(f"{c} >= {self.lower[0]:.6g}" for c in self.components)
        n = len(g)
        return CertificateRows(ca.vertcat(*g), labels, tuple(range(n)),
                               tuple([1.0 / (2.0 * reach)] * n))
