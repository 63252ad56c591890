"""The grid of targets over the ranges: grid targets, the centres of its cells, the probes
of the cracks between them, and the ranges' normalised coordinates."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from motionspec.errors import SpecError

#: Default grid targets per range axis, by number of ranges (about a thousand in all).
GRID_POINTS = {1: 101, 2: 31, 3: 10}
#: Probes of the cracks (:func:`probe_targets`) per grid target.
PROBES_PER_GRID_TARGET = 4
#: At most this many grid targets (and this many probes per grid target): the build and
#: every reader hold them in memory.
MAX_GRID_TARGETS = 1_000_000
MAX_PROBES_PER_GRID_TARGET = 16


@dataclass(frozen=True)
class TargetRange:
    """One ``--range NAME=LO..HI``: a target of the task and its closed interval (SI)."""

    name: str
    lower: float
    upper: float


def grid_targets(ranges: Sequence[TargetRange], points: Sequence[int]) -> np.ndarray:
    """The grid of targets over the ranges, ``(n, len(ranges))``, first range slowest."""
    axes = [np.linspace(r.lower, r.upper, n) if r.upper > r.lower else np.array([r.lower])
            for r, n in zip(ranges, points, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def grid_cells(points: Sequence[int]) -> np.ndarray:
    """The grid's cells (first range slowest), each row the grid indices of its corners:
    ``2^d`` of them, ``d`` the ranges with more than one point."""
    shape = [max(n - 1, 1) for n in points]
    base = np.stack(np.meshgrid(*(np.arange(s) for s in shape), indexing="ij"),
                    axis=-1).reshape(-1, len(points))
    offsets = itertools.product(*((0, 1) if n > 1 else (0,) for n in points))
    return np.stack([np.ravel_multi_index((base + np.array(o)).T, tuple(points))
                     for o in offsets], axis=1)


def cell_centres(grid: np.ndarray, points: Sequence[int]) -> np.ndarray:
    """The centre of each cell of ``grid`` (:func:`grid_targets` over ``points``), as
    targets, in :func:`grid_cells`' order."""
    return grid[grid_cells(points)].mean(axis=1)


def probe_targets(ranges: Sequence[TargetRange], count: int) -> np.ndarray:
    """``count`` targets spread over the ranges (rows), the build's last probes of the
    cracks between the boxes' patches: the Halton sequence (unscrambled, so every build and
    every :class:`Atlas` derives the same points; its first point, the ranges' lower
    corner, left out), scaled to the ranges. A low-discrepancy set rather than a finer
    grid: a crack along the grid's lines would be missed by every refinement of it."""
    from scipy.stats import qmc

    unit = qmc.Halton(d=len(ranges), scramble=False).random(count + 1)[1:]
    lo = np.array([r.lower for r in ranges])
    return lo + unit * np.array([r.upper - r.lower for r in ranges])


def default_points(ranges: Sequence[TargetRange]) -> list[int]:
    """Grid targets per axis: about a thousand in all, one on a degenerate range."""
    n = GRID_POINTS.get(len(ranges), max(2, int(1000 ** (1 / max(len(ranges), 1)))))
    return [n if r.upper > r.lower else 1 for r in ranges]


def _squared_distance(columns: np.ndarray, point: np.ndarray) -> np.ndarray:
    """``np.sum((points - point) ** 2, axis=1)`` for points stored by column (``columns``
    is ``points.T``), with the same float operations in the same order (numpy sums a row of
    fewer than 8 terms left to right), several times faster for a few columns."""
    total = np.zeros(columns.shape[1])
    for column, v in zip(columns, point, strict=True):
        total += (column - v) ** 2
    return total


def _normalise(values: np.ndarray, ranges: Sequence[TargetRange]) -> np.ndarray:
    lo = np.array([r.lower for r in ranges])
    span = np.array([r.upper - r.lower for r in ranges])
    return (values - lo) / np.where(span > 0, span, 1.0)


def check_ranges(ranges: Sequence[TargetRange], targets: Mapping[str, float]) -> None:
    """Every range names a target of the task, once, with finite LO <= HI."""
    if not ranges:
        raise SpecError("--range", "no range given", "e.g. --range ball.x=-1cm..1.7cm")
    seen: set[str] = set()
    for r in ranges:
        if r.name not in targets:
            raise SpecError("--range", f"unknown target {r.name!r}",
                            f"valid targets: {', '.join(sorted(targets))}")
        if r.name in seen:
            raise SpecError("--range", f"{r.name} is given twice", "give each range once")
        seen.add(r.name)
        if not (math.isfinite(r.lower) and math.isfinite(r.upper)):
            raise SpecError(f"--range {r.name}", "the bounds must be finite", "e.g. 1cm..2cm")
        if r.lower > r.upper:
            raise SpecError(f"--range {r.name}", f"LO {r.lower:g} is above HI {r.upper:g}",
                            "write LO..HI with LO <= HI")
