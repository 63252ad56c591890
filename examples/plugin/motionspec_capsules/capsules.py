"""``capsule_distance``: capsules attached to robot frames keep a minimum distance, every t.

A capsule is the set of points within ``radius`` of a segment (its axis) fixed in a frame.
For each listed pair, the value is the distance between the two axes minus both radii (the
gap between the surfaces), bounded below by ``min_distance``::

    - type: capsule_distance
      capsules:
        swing_foot: {frame: L_SOLE, from: [-5 cm, 0, 2 cm], to: [5 cm, 0, 2 cm], radius: 2 cm}
        support_shin: {frame: R_KN, from: [0, 0, 0], to: [-10.5 cm, 0, 0], radius: 2 cm}
      pairs: [[swing_foot, support_shin]]
      min_distance: 5 mm

How it is certified (no special case in motionspec): the backends enclose the
certificate rows ``(r1 + r2 + min_distance)^2 - c <= 0`` of each pair, one per candidate
``c`` of :func:`distance_candidates` (the squared axis distance is their minimum; the
interior one multiplied out, division-free, by :func:`interior_row`), written
with the operations motionspec's interval engine encloses (+, -, *, /, comparisons), no
square root and no branch. Each candidate is continuously differentiable in the robot state
(for non-parallel axes); the taylor backend uses its mean-value and second-order forms on a
row wherever its comparisons are decided over the piece (motionspec.backends.smooth).
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import quantity
from motionspec.constraints.base import BuildContext, CertificateRows, Inequality, State
from motionspec.errors import Origin, SpecError
from motionspec.spec.model import TermSpec

_LENGTH_NONNEGATIVE = {**quantity("length"), "minimum": 0}
_POINT = {"type": "array", "items": quantity("length"), "minItems": 3, "maxItems": 3,
          "description": "[x, y, z] in the capsule's frame"}
_CAPSULE = {
    "type": "object",
    "properties": {
        "frame": {"type": "string", "description": "a link or a frame of the robot file"},
        "from": _POINT,
        "to": _POINT,
        "radius": _LENGTH_NONNEGATIVE,
    },
    "required": ["frame", "from", "to", "radius"],
    "additionalProperties": False,
}

#: Below this fraction of ``|u|^2 |v|^2`` the Gram determinant of two axes is treated as 0
#: in the *float* values (parallel axes); the certificate rows take no such shortcut.
_PARALLEL = 1e-12


def _negative_part(x: ca.SX) -> ca.SX:
    """``min(x, 0)`` as ``x * (x < 0)``.

    Not ``casadi.fmin``: CasADi differentiates ``fmin(a, b)`` as ``(a <= b) / ((a <= b) +
    (b <= a))``, whose enclosure divides by an interval holding 0 wherever the comparison is
    undecided, which would lose every derivative-based enclosure of the row (all of taylor's
    forms). Here the derivative is ``x' * (x < 0)``: the hull of both sides' derivatives
    where the sign is undecided, and the value is exact wherever it is decided.
    """
    return x * (x < 0)


def _positive_part(x: ca.SX) -> ca.SX:
    """``max(x, 0)`` as ``x * (x > 0)`` (see :func:`_negative_part`)."""
    return x * (x > 0)


def _min(a: ca.SX, b: ca.SX) -> ca.SX:
    """``min(a, b)`` (see :func:`_negative_part`)."""
    return b + _negative_part(a - b)


def _clamp(x: ca.SX) -> ca.SX:
    """``min(max(x, 0), 1)`` (see :func:`_negative_part`)."""
    return x - _positive_part(x - 1.0) - _negative_part(x)


def _outside_squared(x: ca.SX) -> ca.SX:
    """``(x - clamp(x, 0, 1))^2``: zero on [0, 1], continuously differentiable."""
    return _positive_part(x - 1.0) ** 2 + _negative_part(x) ** 2


def distance_candidates(a1: ca.SX, u: ca.SX, a2: ca.SX, v: ca.SX, uu: float, vv: float,
                        parallel_guard: bool = False) -> tuple[list[tuple[str, ca.SX]],
                                                               ca.SX | None]:
    """Candidates for the squared distance between the segments ``a1 + s u`` and
    ``a2 + t v`` (s, t in [0, 1]): each never below it, the smallest equal to it.

    Returns ``[(name, candidate), ...]`` and, for two segments, a factor that is 0 where the
    float form (``parallel_guard``) leaves the interior candidate out (else None).

    ``uu = |u|^2`` and ``vv = |v|^2`` are given as numbers: an axis is rigid in its frame,
    so they are constants, which keeps them out of the interval dependency problem.

    With ``w = a1 - a2`` the squared distance is the quadratic
    ``f(s, t) = uu s^2 - 2 b s t + vv t^2 + 2 d s - 2 e t + |w|^2`` (``b = u.v``, ``d = w.u``,
    ``e = w.v``) minimised over the unit square. Its minimum is the smallest of five
    candidates, each continuously differentiable and never below the minimum:

    - the four edges (s = 0, s = 1, t = 0, t = 1): the minimum of a convex parabola over
      [0, 1], at its clamped vertex (an envelope, hence C1);
    - the interior: the unconstrained minimum, the two lines' squared distance
      ``(w.n)^2 / det`` (``n = u x v``, ``det = |n|^2 = uu vv - b^2``), plus
      ``(uu + vv) * (outside(s*)^2 + outside(t*)^2)``, where
      ``(s*, t*)`` is the unconstrained minimiser: the penalty vanishes when it lies in the
      square (the candidate is then the minimum) and otherwise bounds from above how much
      ``f`` grows from the vertex to the clamped point (``uu + vv`` bounds the Hessian's
      largest eigenvalue), so the candidate stays >= the minimum.

    The interior candidate is C1 wherever the axes are not parallel; it divides by ``det``,
    which vanishes where they are (the certificate therefore uses :func:`interior_row`, its
    division-free multiple). ``parallel_guard`` (float values only) floors ``det``;
    the returned factor then leaves the interior out where ``det <= _PARALLEL uu vv``: the
    nearest edge is there within ``4 det / (uu + vv)`` of the minimum (moving from an
    interior minimiser along the Hessian's flat direction reaches an edge within a distance
    sqrt(2) in (s, t), its eigenvalue at most ``2 det / (uu + vv)``).
    """
    w = a1 - a2
    ww = ca.dot(w, w)
    if uu == 0.0 and vv == 0.0:
        return [("points", ww)], None
    if uu == 0.0:  # a sphere against a segment
        return [("sphere", _edge(ww, ca.dot(w, v), vv))], None
    if vv == 0.0:
        return [("sphere", _edge(ww, -ca.dot(w, u), uu))], None
    b, d, e = ca.dot(u, v), ca.dot(w, u), ca.dot(w, v)
    candidates = [
        ("edge s=0", _edge(ww, e, vv)),
        ("edge s=1", _edge(ww + 2 * d + uu, e + b, vv)),  # w + u
        ("edge t=0", _edge(ww, -d, uu)),
        ("edge t=1", _edge(ww - 2 * e + vv, b - d, uu)),  # w - v
    ]
    # Cross-product forms (Lagrange's identity: |u x v|^2 = uu vv - b^2): sums of squares
    # instead of differences of near-equal terms, so their enclosures stay tight, and det's
    # stays away from 0 unless the axes really are near parallel.
    n = ca.cross(u, v)
    det = ca.dot(n, n)
    floor = _PARALLEL * uu * vv
    keep = None
    if parallel_guard:  # no division by a vanishing det; the edges decide below the floor
        det = floor + _positive_part(det - floor)
        keep = det > floor
    s_star = -ca.dot(ca.cross(w, v), n) / det
    t_star = -ca.dot(ca.cross(w, u), n) / det
    unconstrained = ca.dot(w, n) ** 2 / det  # the squared distance of the two lines
    interior = unconstrained + (uu + vv) * (_outside_squared(s_star) + _outside_squared(t_star))
    return [*candidates, ("interior", interior)], keep


def segment_distance_squared(a1: ca.SX, u: ca.SX, a2: ca.SX, v: ca.SX, uu: float,
                             vv: float, parallel_guard: bool = False) -> ca.SX:
    """Squared distance between the segments ``a1 + s u`` and ``a2 + t v``, s, t in [0, 1]:
    the smallest of :func:`distance_candidates` (a C1 function of the segments where they
    are not parallel). With ``parallel_guard``, defined for parallel axes too."""
    candidates, keep = distance_candidates(a1, u, a2, v, uu, vv, parallel_guard)
    *edges, last = (c for _, c in candidates)
    if not edges:
        return last
    nearest_edge = edges[0]
    for edge in edges[1:]:
        nearest_edge = _min(nearest_edge, edge)
    closer = _negative_part(last - nearest_edge)  # min(interior, nearest edge) - edge
    if keep is not None:
        closer = closer * keep
    return nearest_edge + closer


def interior_row(a1: ca.SX, u: ca.SX, a2: ca.SX, v: ca.SX, uu: float, vv: float,
                 reach_squared: float) -> ca.SX:
    """``det^2 (reach^2 - interior) <= 0``, division-free: the interior candidate's row.

    For ``det > 0`` it is equivalent to ``interior >= reach^2`` (``det^2 > 0``), with
    ``s* = N / det``, ``t* = M / det`` and ``outside(N / det) = outside'(N, det) / det``
    multiplied out: ``det (w.n)^2 + (uu + vv) (max(N - det, 0)^2 + min(N, 0)^2 + same for
    M)``. Unlike the quotient form, it stays bounded and C1 where the axes pass through
    parallel (``det = 0``), where it is ``<= 0`` by itself: the interior candidate then
    never is the minimum (the minimum of two parallel segments lies on an edge), and the
    edge rows decide. So a motion whose feet turn through parallel is still provable.
    """
    w = a1 - a2
    n = ca.cross(u, v)
    det = ca.dot(n, n)
    s_num = -ca.dot(ca.cross(w, v), n)
    t_num = -ca.dot(ca.cross(w, u), n)
    outside = (_positive_part(s_num - det) ** 2 + _negative_part(s_num) ** 2
               + _positive_part(t_num - det) ** 2 + _negative_part(t_num) ** 2)
    return reach_squared * det * det - det * ca.dot(w, n) ** 2 - (uu + vv) * outside


def _edge(ww: ca.SX, e: ca.SX, vv: float) -> ca.SX:
    """``min over t in [0, 1] of |w - t v|^2`` given ``|w|^2``, ``w.v`` and ``|v|^2 > 0``."""
    t = _clamp(e / vv)
    return ww - 2 * t * e + vv * t * t


@dataclass(frozen=True)
class Capsule:
    """A segment ``from -> to`` fixed in ``frame`` (m, in that frame) and a radius (m)."""

    name: str
    frame: str
    start: np.ndarray
    end: np.ndarray
    radius: float

    @property
    def axis_squared(self) -> float:
        """``|to - from|^2`` (m^2): constant, the capsule is rigid in its frame."""
        axis = self.end - self.start
        return float(axis @ axis)


def _at(spec: TermSpec, *keys: str | int) -> Origin:
    """The term's origin with a key path inside it (the line is the term's)."""
    inner = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in keys)
    return Origin(spec.origin.file, spec.origin.line, f"{spec.origin.path}{inner}")


class CapsuleDistance(Inequality):
    """``gap(A, B) >= min_distance`` (m) for each pair of capsules, every t of the window.

    ``gap`` is the distance between the two capsules' axes minus their radii: their surfaces'
    distance when apart, negative when they overlap.
    """

    type: ClassVar[str] = "capsule_distance"
    family: ClassVar[str] = "collision"
    unit: ClassVar[str] = "m"
    # Every row is C1 (edges: a convex parabola's clamped minimum; interior: a C1 penalty),
    # though written with comparisons (informative: certificates do not rely on it).
    continuously_differentiable: ClassVar[bool] = True
    params_schema: ClassVar[dict[str, Any]] = {
        "type": "object",
        "properties": {
            "capsules": {"type": "object", "additionalProperties": _CAPSULE,
                         "minProperties": 2, "description": "name: {frame, from, to, radius}"},
            "pairs": {"type": "array", "minItems": 1,
                      "items": {"type": "array", "items": {"type": "string"},
                                "minItems": 2, "maxItems": 2},
                      "description": "[[capsule, capsule], ...] to keep apart"},
            "min_distance": _LENGTH_NONNEGATIVE,
            "plan_margin": {**_LENGTH_NONNEGATIVE,
                            "description": "the planner keeps every gap this much above "
                                           "min_distance (default 0); certificates and boxes "
                                           "use min_distance"},
        },
        "required": ["capsules", "pairs", "min_distance"],
        "additionalProperties": False,
    }

    def __init__(self, spec: TermSpec, ctx: BuildContext) -> None:
        super().__init__(spec, ctx)
        self.capsules = {name: self._capsule(name, raw)
                         for name, raw in spec.params["capsules"].items()}
        self.min_distance = float(spec.params["min_distance"])
        self.plan_margin = float(spec.params.get("plan_margin", 0.0))
        self.pairs = tuple(self._pair(k, pair) for k, pair in enumerate(spec.params["pairs"]))
        self._frames = {c.frame: ctx.frame(spec, c.frame) for c in self.capsules.values()}
        self.components = tuple(f"{a.name}|{b.name}" for a, b in self.pairs)
        self.lower = np.full(len(self.pairs), self.min_distance)
        self.upper = np.full(len(self.pairs), np.inf)

    def _capsule(self, name: str, raw: dict[str, Any]) -> Capsule:
        frames = self.ctx.dynamics.tree.frames
        if raw["frame"] not in frames:
            close = difflib.get_close_matches(raw["frame"], list(frames), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise SpecError(_at(self.spec, "capsules", name, "frame"),
                            f"frame {raw['frame']!r} does not move with the planned joints",
                            f"{hint}attach the capsule to a link of the planned chain")
        return Capsule(name, raw["frame"], np.array(raw["from"], dtype=float),
                       np.array(raw["to"], dtype=float), float(raw["radius"]))

    def _pair(self, k: int, pair: list[str]) -> tuple[Capsule, Capsule]:
        for i, name in enumerate(pair):
            if name not in self.capsules:
                close = difflib.get_close_matches(name, list(self.capsules), n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise SpecError(_at(self.spec, "pairs", k, i), f"unknown capsule {name!r}",
                                f"{hint}capsules: {', '.join(self.capsules)}")
        a, b = (self.capsules[name] for name in pair)
        if a.frame == b.frame:
            raise SpecError(_at(self.spec, "pairs", k),
                            f"{a.name!r} and {b.name!r} are both on frame {a.frame!r}",
                            "pair capsules of different frames: their distance never changes")
        if a.radius + b.radius + self.min_distance <= 0.0:
            raise SpecError(_at(self.spec, "pairs", k),
                            f"radii and min_distance of {a.name!r}, {b.name!r} are all 0",
                            "give a radius or a min_distance > 0")
        return a, b

    def planning_bounds(self, safety: float) -> tuple[np.ndarray, np.ndarray]:
        """The planner's bounds: ``min_distance + plan_margin``. A plan held off the bound
        leaves ``inflate`` room to grow a box (``reserve``, a fraction of a span, has no
        meaning for this one-sided bound)."""
        lower, upper = super().planning_bounds(safety)
        return lower + self.plan_margin, upper

    def _axis(self, capsule: Capsule, state: State) -> tuple[ca.SX, ca.SX]:
        """The axis's start point and direction vector in the support sole frame."""
        p, _, rot, _ = self._frames[capsule.frame](state.q, state.qd)
        start = p + ca.mtimes(rot, ca.DM(capsule.start))
        return start, ca.mtimes(rot, ca.DM(capsule.end - capsule.start))

    def _segments(self, state: State):
        """Each pair's two capsules and their axes ``(a1, u, a2, v)``."""
        for a, b in self.pairs:
            yield a, b, (*self._axis(a, state), *self._axis(b, state))

    def state_values(self, state: State) -> ca.SX:
        """The gap (m) of each pair: axis distance minus both radii."""
        # The floor keeps the square root's derivative finite where axes cross; it changes
        # no distance above 1 nm.
        return ca.vertcat(*[
            ca.sqrt(ca.fmax(segment_distance_squared(*axes, a.axis_squared, b.axis_squared,
                                                     True), 1e-18)) - a.radius - b.radius
            for a, b, axes in self._segments(state)])

    def certificate_rows(self, state: State) -> CertificateRows:
        """``(r_a + r_b + min_distance)^2 - c <= 0`` for each candidate ``c`` of each pair's
        squared axis distance (:func:`distance_candidates`), the interior one multiplied
        by ``det^2`` (:func:`interior_row`).

        Together equivalent to the bound (``min_k c_k >= r^2`` is ``c_k >= r^2`` for every
        k), and free of the square root, whose enclosure (and derivative) degrade as the
        distance nears 0. One row per candidate rather than their minimum: each row is
        continuously differentiable wherever the axes are not parallel, with no kink where
        the nearest candidate changes, so taylor's forms stay tight; and a candidate that is
        far from the minimum (the interior of two near-parallel axes, whose derivatives grow
        like 1 / det) no longer spoils the enclosure of the one that binds. The interior
        row's division-free form is what lets axes pass through parallel.
        """
        g, labels, comp, scale = [], [], [], []
        for c, (a, b, axes) in enumerate(self._segments(state)):
            reach = a.radius + b.radius + self.min_distance
            candidates, _ = distance_candidates(*axes, a.axis_squared, b.axis_squared)
            # d(reach^2 - d^2) = -2 d dd: an excess in m^2 is about excess / (2 reach) m.
            rows = [(name, reach * reach - d2, 1.0 / (2.0 * reach))
                    for name, d2 in candidates if name != "interior"]
            if len(candidates) > len(rows):
                # Its excess is det^2 times the above; det is at most uu vv (axes square).
                det = a.axis_squared * b.axis_squared
                rows.append(("interior, times det^2",
                             interior_row(*axes, a.axis_squared, b.axis_squared,
                                          reach * reach), 1.0 / (2.0 * reach * det * det)))
            for name, row, factor in rows:
                g.append(row)
                labels.append(f"{a.name}|{b.name} gap >= {self.min_distance:.6g} "
                              f"(squared, {name})")
                comp.append(c)
                scale.append(factor)
        return CertificateRows(ca.vertcat(*g), tuple(labels), tuple(comp), tuple(scale))
