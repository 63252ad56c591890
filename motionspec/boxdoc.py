"""A box document's bounds, read one way for every command that trusts a box.

A box file states its box twice: ``inflate.parameters`` (each moving entry of X, the
duration included, with its range: what ``replan`` re-plans over and what the certificate
was proven for) and ``box.parameters`` (the contract other tools read: bounds of control
points, without the duration). :func:`box_parameters` reads the first, checks it against
X* and the task, and requires the second to say exactly the same; ``replan``, ``reach``,
``atlas``, ``verify`` and ``show`` all take the box's bounds from it, so a range edited in
either place, or a duration range the certificate never saw, cannot reach one of them
unchecked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionspec.errors import Origin, SpecError

__all__ = ["BoxParameter", "bounds_of_parameters", "box_parameters", "control_point_bounds"]

_FIX = "regenerate the box file"


@dataclass(frozen=True)
class BoxParameter:
    """One moving entry of X and its certified range (rad, or s for the duration)."""

    label: str
    x_index: int
    optimal: float
    lower: float
    upper: float


def _bad(where: str, field: str, problem: str) -> SpecError:
    return SpecError(Origin(where, None, field), problem, _FIX)


def _parse(doc: dict[str, Any], n_x: int, where: str) -> list[BoxParameter]:
    params: list[BoxParameter] = []
    seen: set[int] = set()
    for k, item in enumerate((doc.get("inflate") or {}).get("parameters") or []):
        field = f"inflate.parameters[{k}]"
        try:
            i = int(item["x_index"])
            param = BoxParameter(str(item["label"]), i, float(item["optimal"]),
                                 float(item["lower"]), float(item["upper"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise _bad(where, field, f"malformed ({exc!r})") from None
        if not 0 <= i < n_x:
            raise _bad(where, f"{field}.x_index", f"{i} is outside X (0 .. {n_x - 1})")
        if i in seen:
            raise _bad(where, f"{field}.x_index", f"{i} is listed twice")
        if not all(math.isfinite(v) for v in (param.optimal, param.lower, param.upper)):
            raise _bad(where, field, "holds a number that is not finite")
        seen.add(i)
        params.append(param)
    if not params:
        raise _bad(where, "inflate.parameters", "no moving parameter")
    return params


def box_parameters(doc: dict[str, Any], x_star: np.ndarray, joints: Sequence[str],
                   basis: Any, where: str,
                   duration: tuple[float, float] | None = None) -> tuple[BoxParameter, ...]:
    """The moving parameters of the box document ``doc`` (file ``where``) around ``x_star``,
    for a motion of ``joints`` in ``basis``; ``duration`` (the task's min and max, s) bounds
    a moving duration. A :class:`SpecError` (exit 2) naming the field when ``inflate`` and
    ``box`` disagree, X* is not inside its box, or the duration leaves the task's range."""
    x_star = np.asarray(x_star, dtype=float)
    n_free = basis.n_free
    params = _parse(doc, len(x_star), where)
    for k, p in enumerate(params):
        if not (p.lower <= p.optimal <= p.upper) or p.optimal != x_star[p.x_index]:
            raise _bad(where, f"inflate.parameters[{k}]",
                       f"{p.label}: X* = {x_star[p.x_index]!r} is not the optimal "
                       f"{p.optimal!r} inside [{p.lower!r}, {p.upper!r}]")
        if p.x_index == 0 and duration is not None and not (
                duration[0] <= p.lower and p.upper <= duration[1]):
            raise _bad(where, f"inflate.parameters[{k}]",
                       f"the duration range [{p.lower!r}, {p.upper!r}] s leaves the task's "
                       f"[{duration[0]!r}, {duration[1]!r}] s")
    by_index = {p.x_index: p for p in params}
    box = doc.get("box")
    if not isinstance(box, dict):
        raise _bad(where, "box", "missing: a box result states its bounds there")
    stated: set[int] = set()
    for k, item in enumerate(box["parameters"]):
        field = f"box.parameters[{k}]"
        joint, c = item["joint"], int(item["index"])
        if joint not in joints:
            raise _bad(where, f"{field}.joint", f"{joint!r} is not a planned joint")
        if not 0 <= c < basis.expand.shape[0]:
            raise _bad(where, f"{field}.index", f"{c} is past the control points")
        free = int(np.argmax(basis.expand[c]))
        i = 1 + list(joints).index(joint) * n_free + free
        p = by_index.get(i)
        if p is None or p.lower != item["lower"] or p.upper != item["upper"]:
            raise _bad(where, field, "does not match inflate.parameters")
        stated.add(i)
    for k, p in enumerate(params):
        if p.x_index != 0 and p.x_index not in stated:
            raise _bad(where, f"inflate.parameters[{k}]",
                       f"{p.label} moves, but box.parameters does not list it")
    return tuple(params)


def bounds_of_parameters(x_star: np.ndarray,
                         params: Sequence[BoxParameter]) -> tuple[np.ndarray, np.ndarray]:
    """The box as full X bounds: each moving entry's range, X* elsewhere."""
    x_lo, x_hi = np.array(x_star, dtype=float), np.array(x_star, dtype=float)
    for p in params:
        x_lo[p.x_index], x_hi[p.x_index] = p.lower, p.upper
    return x_lo, x_hi


def control_point_bounds(doc: dict[str, Any], x_star: np.ndarray, joints: Sequence[str],
                         basis: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    """The X bounds ``box.parameters`` alone states, the duration fixed: for a document with
    a ``box`` but no ``inflate`` section (nothing to re-plan over, nothing to disagree
    with), which ``replan`` refuses and ``verify`` certifies from scratch."""
    x_star = np.asarray(x_star, dtype=float)
    x_lo, x_hi = x_star.copy(), x_star.copy()
    for k, item in enumerate(doc["box"]["parameters"]):
        field = f"box.parameters[{k}]"
        if item["joint"] not in joints or not 0 <= item["index"] < basis.n_ctrl:
            raise _bad(where, field, "names no control point of trajectory")
        free = int(np.argmax(basis.expand[item["index"]]))
        i = 1 + list(joints).index(item["joint"]) * basis.n_free + free
        lo, hi = float(item["lower"]), float(item["upper"])
        if not lo <= x_star[i] <= hi:
            raise _bad(where, field, "the box does not contain the motion it was built around")
        if x_lo[i] != x_star[i] and (x_lo[i], x_hi[i]) != (lo, hi):
            raise _bad(where, field, "tied control points disagree on their bounds")
        x_lo[i], x_hi[i] = lo, hi
    return x_lo, x_hi
