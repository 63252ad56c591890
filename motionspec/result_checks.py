"""Cross-field checks of a result file: what its JSON Schema cannot say.

The schema (``schemas/result.schema.json``) fixes types, required keys and the range of
each number; :func:`check_document` then checks that the fields agree with each other
(lengths, shapes, orders, indices into other fields), so that every command can index and
allocate from a result without a crash: a row per joint, ``len(knots) - degree - 1``
control points per row, ``1 + joints * n_free`` entries in ``decision.x``, box parameters
that name a control point, inflate parameters that name an entry of ``decision.x``.

Each failure is one :class:`SpecError` naming the file and the field. The certificates
(``certificate``, ``inflate.certificate``) are checked by the commands that replay them.
"""

from __future__ import annotations

from itertools import pairwise
from typing import Any

from motionspec.errors import Origin, SpecError

__all__ = ["check_document"]

_FIX = "regenerate the file with motionspec"
# Control points and decision entries written from one float: equal up to the formatting.
_SAME = 1e-12


def _bad(where: str, field: str, problem: str) -> SpecError:
    return SpecError(Origin(where, None, field), problem, _FIX)


def _orders(dec: dict[str, Any], key: str, degree: int, where: str) -> int:
    """How many control points the boundary condition ``key`` repeats (1, ..., a)."""
    orders = sorted(dec.get(key, (1, 2)))
    if orders != list(range(1, len(orders) + 1)):
        raise _bad(where, f"decision.{key}", f"{orders} is not 1, 2, ... (each vanishing "
                   "derivative needs the lower ones)")
    if len(orders) > degree:
        raise _bad(where, f"decision.{key}", f"a degree-{degree} spline cannot make "
                   f"{len(orders)} derivatives vanish")
    return len(orders)


def _trajectory(doc: dict[str, Any], where: str) -> int:
    """Knots and control points agree with the degree and the joints; returns n_ctrl."""
    traj = doc["trajectory"]
    degree, knots = traj["degree"], traj["knots"]
    n_ctrl = len(knots) - degree - 1
    if n_ctrl < degree + 1:
        raise _bad(where, "trajectory.knots", f"{len(knots)} knots give {n_ctrl} control "
                   f"points, fewer than the {degree + 1} a degree-{degree} spline needs")
    if any(b < a for a, b in pairwise(knots)):
        raise _bad(where, "trajectory.knots", "are not non-decreasing")
    if any(k != 0 for k in knots[:degree + 1]) or any(k != 1 for k in knots[-degree - 1:]):
        raise _bad(where, "trajectory.knots", f"are not clamped: the first and last "
                   f"{degree + 1} knots must be 0 and 1")
    rows = traj["control_points"]
    if len(rows) != len(traj["joints"]):
        raise _bad(where, "trajectory.control_points", f"has {len(rows)} rows for "
                   f"{len(traj['joints'])} joints")
    for j, row in enumerate(rows):
        if len(row) != n_ctrl:
            raise _bad(where, f"trajectory.control_points[{j}]", f"has {len(row)} control "
                       f"points, len(knots) - degree - 1 = {n_ctrl} expected")
    return n_ctrl


def _decision(doc: dict[str, Any], n_ctrl: int, where: str) -> None:
    """``decision`` describes the same motion as ``trajectory`` (layout of X = [T, P])."""
    dec, traj = doc["decision"], doc["trajectory"]
    degree, n_free, x = traj["degree"], dec["n_free"], dec["x"]
    a = _orders(dec, "start_zero", degree, where)
    b = _orders(dec, "end_zero", degree, where)
    if n_free + a + b != n_ctrl:
        raise _bad(where, "decision.n_free", f"{n_free} free coefficients with {a} + {b} "
                   f"repeated control points give {n_free + a + b}, the trajectory has "
                   f"{n_ctrl}")
    n_x = 1 + len(traj["joints"]) * n_free
    if len(x) != n_x:
        raise _bad(where, "decision.x", f"has {len(x)} entries, 1 + joints x n_free = {n_x} "
                   "expected")
    if abs(x[0] - traj["duration"]) > _SAME * max(1.0, traj["duration"]):
        raise _bad(where, "decision.x", f"x[0] = {x[0]!r} is not trajectory.duration "
                   f"{traj['duration']!r}")
    for j, row in enumerate(traj["control_points"]):
        for c, value in enumerate(row):
            # Control point c repeats free coefficient clip(c - a, 0, n_free - 1).
            free = min(max(c - a, 0), n_free - 1)
            if abs(value - x[1 + j * n_free + free]) > _SAME * max(1.0, abs(value)):
                raise _bad(where, f"trajectory.control_points[{j}][{c}]",
                           f"{value!r} differs from decision.x[{1 + j * n_free + free}]")


def _ranges(doc: dict[str, Any], where: str) -> None:
    limits = doc["limits"]
    for family in ("position", "velocity", "torque"):
        for joint, (lo, hi) in limits[family].items():
            if lo > hi:
                raise _bad(where, f"limits.{family}.{joint}", f"lower {lo!r} is above upper "
                           f"{hi!r}")
    for axis in ("x", "y"):
        lo, hi = limits["zmp"][axis]
        if not lo < hi:
            raise _bad(where, f"limits.zmp.{axis}", f"[{lo!r}, {hi!r}] is empty")


def _box(doc: dict[str, Any], n_ctrl: int, where: str) -> None:
    joints = doc["trajectory"]["joints"]
    for k, item in enumerate(doc["box"]["parameters"]):
        field = f"box.parameters[{k}]"
        if item["joint"] not in joints:
            raise _bad(where, f"{field}.joint", f"{item['joint']!r} is not one of "
                       "trajectory.joints")
        if item["index"] >= n_ctrl:
            raise _bad(where, f"{field}.index", f"{item['index']} is past the {n_ctrl} "
                       "control points")
        if not item["lower"] <= item["upper"]:
            raise _bad(where, field, f"lower {item['lower']!r} is above upper "
                       f"{item['upper']!r}")


def _inflate(doc: dict[str, Any], where: str) -> None:
    n_x = len(doc["decision"]["x"])
    seen: dict[int, int] = {}
    for k, item in enumerate(doc["inflate"]["parameters"]):
        field = f"inflate.parameters[{k}]"
        i = item["x_index"]
        if i >= n_x:
            raise _bad(where, f"{field}.x_index", f"{i} is outside decision.x "
                       f"(0 .. {n_x - 1})")
        if i in seen:
            raise _bad(where, f"{field}.x_index", f"{i} is already inflate.parameters"
                       f"[{seen[i]}]")
        seen[i] = k
        if not item["lower"] <= item["optimal"] <= item["upper"]:
            raise _bad(where, field, f"optimal {item['optimal']!r} is not inside "
                       f"[{item['lower']!r}, {item['upper']!r}]")


def check_document(doc: dict[str, Any], where: str) -> None:
    """Raise a :class:`SpecError` naming ``where`` and the field when the fields of a
    schema-valid result document disagree; return when they agree."""
    n_ctrl = _trajectory(doc, where)
    if "decision" in doc:
        _decision(doc, n_ctrl, where)
    _ranges(doc, where)
    if "box" in doc:
        _box(doc, n_ctrl, where)
    if "inflate" in doc:
        if "decision" not in doc:
            raise _bad(where, "decision", "missing: inflate.parameters index it")
        _inflate(doc, where)
