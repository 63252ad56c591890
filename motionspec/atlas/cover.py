"""Which targets a box re-plans: its reach file's sub-boxes (:class:`SubBoxes`), the start
of every re-planning solve, shared by the build's :func:`cover` and :meth:`Atlas.solve`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from motionspec.atlas.grid import TargetRange, _normalise, _squared_distance


def _outer(reach_doc: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Per sub-box of the box, a guaranteed outer enclosure of the targets its re-planner
    accepts: the outputs' enclosure widened by the re-planner's residual tolerance.

    Reach's re-plannable mask is not used: it drops a sub-box whose other equalities
    provably do not vanish *exactly*, while the re-planner accepts residuals up to
    RESIDUAL_TOL (a box of delta 0 has no exact re-plannable motion, yet re-plans its seed).
    """
    from motionspec.replan import RESIDUAL_TOL

    sub = reach_doc["sub_boxes"]
    return (np.asarray(sub["outputs_lower"], dtype=float) - RESIDUAL_TOL,
            np.asarray(sub["outputs_upper"], dtype=float) + RESIDUAL_TOL)


def _candidates(points: np.ndarray, reach_doc: dict[str, Any]) -> np.ndarray:
    """Grid targets inside the outer enclosure of some sub-box (:func:`_outer`): the box
    re-plans no target outside all of them, so only these are worth a solve."""
    lo, hi = _outer(reach_doc)
    out = np.zeros(len(points), dtype=bool)
    for k in range(0, len(lo), 256):  # chunks bound the (points x sub-boxes) temporaries
        inside = np.all((points[:, None, :] >= lo[None, k:k + 256]) &
                        (points[:, None, :] <= hi[None, k:k + 256]), axis=2)
        out |= inside.any(axis=1)
    return out


@dataclass(frozen=True)
class SubBoxes:
    """A reach file's sub-boxes, as the build's :func:`cover` and :meth:`Atlas.solve` both
    use them: one picker of the start of every re-planning solve, so that a target the
    build covered is solved again from the same start (and re-planned) by the atlas.

    ``lower``/``upper``: each sub-box's guaranteed outer enclosure (:func:`_outer`) and
    ``middle``: its centre normalised over the ranges, all by column (one row per range:
    tests combine whole columns, and numpy reduces a (rows, 2) array along its short axis
    slowly); ``starts``: each sub-box's centre in the box's parameters."""

    lower: np.ndarray
    upper: np.ndarray
    middle: np.ndarray
    starts: np.ndarray

    @classmethod
    def from_reach(cls, reach_doc: dict[str, Any], ranges: Sequence[TargetRange]) -> SubBoxes:
        """The sub-boxes of a reach file over ``ranges``' targets."""
        lo, hi = _outer(reach_doc)
        sub = reach_doc["sub_boxes"]
        starts = 0.5 * (np.asarray(sub["parameters_lower"], dtype=float)
                        + np.asarray(sub["parameters_upper"], dtype=float))
        middle = _normalise(0.5 * (lo + hi), ranges)
        return cls(lo.T.copy(), hi.T.copy(), middle.T.copy(), starts)

    def holding(self, values: Sequence[float], unit: np.ndarray) -> int:
        """The sub-box whose enclosure holds the targets ``values`` (``unit``: normalised,
        :func:`_normalise`), nearest its centre (of equally near ones, the first); -1 when
        no enclosure holds them (the box re-plans none of them)."""
        holds = np.ones(self.lower.shape[1], dtype=bool)
        for v, lo_v, hi_v in zip(values, self.lower, self.upper, strict=True):
            holds &= (lo_v <= v) & (v <= hi_v)
        rows = np.flatnonzero(holds)
        if not rows.size:
            return -1
        return int(rows[np.argmin(_squared_distance(self.middle[:, rows], unit))])

    def start(self, replanner: Any, row: int, targets: Mapping[str, float]) -> np.ndarray:
        """Where to solve ``targets`` from: X* if it meets them already (the box's own
        seed: with fewer parameters than equality components, only X* may), else X* with
        the box's parameters at the centre of sub-box ``row``, nearer to the targets it
        holds than X*, which sits on a bound along the box's one-sided axes (there the SQP
        can stall in its first step although a motion of the box reaches the target). On
        the kick's 102-box atlas, both starts' solves of 1,000 uniform targets recorded in
        every box, then replayed in each order: from sub-box centres in every box, 986
        re-planned, p99 2.5 ms; from X* in every box, 957; from the centre then X* in the
        first box only (the rule before), 983 and 3.7 ms."""
        x0 = np.array(replanner.x_star, dtype=float)
        if not replanner.x_star_meets(targets):
            x0[replanner.index] = self.starts[row]
        return x0


def cover(replanner: Any, ranges: Sequence[TargetRange], points: np.ndarray,
          reach_doc: dict[str, Any]) -> list[int]:
    """Indices of the ``points`` (targets over ``ranges``, rows; the other targets at the
    task's values) that the box's re-planner re-plans successfully: each such motion is
    certified by the box. Each is solved once, from :meth:`SubBoxes.start` of the sub-box
    :meth:`SubBoxes.holding` picks, as :meth:`Atlas.solve` solves it."""
    names = [r.name for r in ranges]
    subs = SubBoxes.from_reach(reach_doc, ranges)
    unit = _normalise(points, ranges)
    covered = []
    for i in np.flatnonzero(_candidates(points, reach_doc)):
        row = subs.holding(points[i].tolist(), unit[i])
        targets = dict(zip(names, points[i].tolist(), strict=True))
        if row >= 0 and replanner.solve(targets, subs.start(replanner, row, targets)).ok:
            covered.append(int(i))
    return covered
