"""Where the build seeds its next boxes: what it knows so far (:class:`_State`) and the
greedy choice of each round's seeds from it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class _State:
    """What the build knows: the boxes, the failed seeds and who covers which grid target,
    cell centre and probe."""

    grid: np.ndarray
    centres: np.ndarray  # the centre of each cell of the grid (grid_cells), as targets
    probes: np.ndarray  # probe_targets
    boxes: list[dict[str, Any]] = field(default_factory=list)
    failed: list[dict[str, Any]] = field(default_factory=list)
    # Seeded targets, indices into `targets`.
    tried: set[int] = field(default_factory=set)
    covered_by: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    centre_by: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    probe_by: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    seeds: list[int] = field(default_factory=list)  # grid index nearest each box's seed

    def __post_init__(self) -> None:
        self.covered_by = np.full(len(self.grid), -1, dtype=int)
        self.centre_by = np.full(len(self.centres), -1, dtype=int)
        self.probe_by = np.full(len(self.probes), -1, dtype=int)

    @property
    def targets(self) -> np.ndarray:
        """The targets a seed index names: the grid's, then the cells' centres, then the
        probes."""
        d = self.grid.shape[1]
        return np.vstack([self.grid, self.centres.reshape(-1, d), self.probes.reshape(-1, d)])

    def block(self, name: str) -> tuple[int, np.ndarray]:
        """Where the ``centres`` or ``probes`` start among :attr:`targets`, and which box
        covers each (-1: none)."""
        if name == "centres":
            return len(self.grid), self.centre_by
        return len(self.grid) + len(self.centres), self.probe_by

    def add(self, record: dict[str, Any]) -> None:
        if record["status"] != "box":
            self.failed.append(record)
            return
        self.boxes.append(record)
        seed = np.array(list(record["seed"].values()), dtype=float)
        self.seeds.append(int(np.argmin(np.max(np.abs(self.grid - seed), axis=1))))
        for by, indices in ((self.covered_by, record["covered"]),
                            (self.centre_by, record.get("centres", ())),
                            (self.probe_by, record.get("probes", ()))):
            for i in indices:
                if by[i] < 0:
                    by[i] = len(self.boxes) - 1

    @property
    def share(self) -> float:
        return float(np.mean(self.covered_by >= 0)) if len(self.grid) else 0.0


def _spread(order: Sequence[int], unit: np.ndarray, count: int, spacing: float) -> list[int]:
    """Up to ``count`` of ``order`` (best first), each ``spacing`` away from those taken
    (normalised units); the spacing is halved until enough are found."""
    picked: list[int] = []
    while spacing > 1e-9 and len(picked) < count:
        for i in order:
            if len(picked) >= count:
                break
            if i in picked:
                continue
            if all(np.max(np.abs(unit[i] - unit[j])) >= spacing for j in picked):
                picked.append(i)
        spacing /= 2
    return picked


def next_seeds(state: _State, unit: np.ndarray, first: int,
               count: int) -> list[tuple[int, int | None]]:
    """The next round's seeds as ``(grid index, box to warm-start from or None)``.

    Without any covered target: ``first`` (the grid target nearest the task's own targets)
    and the untried targets farthest from the tried ones. Otherwise, greedily, the untried
    uncovered targets whose box is expected to cover the most uncovered grid targets
    (:func:`_footprint`: what the boxes built so far covered around their own seeds,
    shifted there), ties broken by the distance to a covered target; each pick's expected
    targets count as covered for the next pick of the round. Each is warm-started from the
    box covering its nearest covered neighbour.

    ``unit`` holds the normalised grid targets, then the cells' centres, then the probes
    (:attr:`_State.targets`). Once no untried uncovered grid target is left,
    :func:`_crack_seeds` picks seeds at centres of cells that no box re-plans, then, once
    none is left, at probes no box re-plans.
    """
    n = len(state.grid)
    open_ = [i for i in range(n) if state.covered_by[i] < 0 and i not in state.tried]
    if count <= 0:
        return []
    if not open_:
        return (_crack_seeds(state, unit, count, "centres")
                or _crack_seeds(state, unit, count, "probes"))
    unit = unit[:n]
    covered = np.flatnonzero(state.covered_by >= 0)
    if not len(covered):
        anchors = [*state.tried, first]
        far = {i: min(float(np.max(np.abs(unit[i] - unit[j]))) for j in anchors)
               for i in open_}
        order = sorted(open_, key=lambda i: (i != first, -far[i], i))
        return [(i, None) for i in _spread(order, unit, count, 0.5)]
    dist = np.max(np.abs(unit[open_][:, None, :] - unit[covered][None, :, :]), axis=2)
    nearest = dist.argmin(axis=1)
    near = dist[np.arange(len(open_)), nearest]
    coords = _lattice(unit)
    index = np.full(coords.max(axis=0) + 1, -1, dtype=int)  # lattice point -> grid index
    index[tuple(coords.T)] = np.arange(len(coords))
    offsets, weights = _footprint(state, coords)
    # Each open target's expected targets: its lattice point shifted by every offset.
    at = coords[open_][:, None, :] + offsets[None, :, :]
    inside = np.all((at >= 0) & (at < np.array(index.shape)), axis=2)
    hit = np.where(inside, index[tuple(np.clip(at, 0, np.array(index.shape) - 1).T)].T, -1)
    expected = state.covered_by >= 0  # covered, or expected to be by this round's picks
    picks: list[int] = []  # positions in open_
    for _ in range(min(count, len(open_))):
        gain = np.where((hit >= 0) & ~expected[np.maximum(hit, 0)], weights, 0.0).sum(axis=1)
        # Most expected gain first, then nearest to a covered target, then grid order.
        order = np.lexsort((np.asarray(open_), near, -gain))
        k = int(next(k for k in order if k not in picks))
        picks.append(k)
        expected[hit[k][(hit[k] >= 0) & (weights >= 0.5)]] = True
    return [(open_[k], int(state.covered_by[covered[nearest[k]]])) for k in picks]


def _crack_seeds(state: _State, unit: np.ndarray, count: int,
                 block: str) -> list[tuple[int, int | None]]:
    """Seeds at the untried targets of ``block`` (:meth:`_State.block`: the cells' centres
    or the probes) that no box re-plans, those nearest a covered one first, spread two
    cells apart (closer when too few are); each warm-started from the box covering its
    nearest covered one. Such targets lie in the cracks between the boxes' patches of
    targets: on the kick's atlas, every grid target covered, 8 of the 18 misses of 1,000
    uniform targets checked were 0.1-1.5 % of the range from a target some box re-plans."""
    offset, by = state.block(block)
    open_ = [c for c in range(len(by)) if by[c] < 0 and offset + c not in state.tried]
    done = np.flatnonzero(by >= 0)
    if not open_ or not len(done):
        return []
    n = len(state.grid)
    points = unit[offset:offset + len(by)]
    dist = np.max(np.abs(points[open_][:, None, :] - points[done][None, :, :]), axis=2)
    nearest = dist.argmin(axis=1)
    near = dist[np.arange(len(open_)), nearest]
    order = [open_[k] for k in np.lexsort((np.asarray(open_), near))]
    side = max(1.0 / max(len(np.unique(unit[:n, d])) - 1, 1) for d in range(unit.shape[1]))
    picks = _spread(order, points, count, 2 * side)
    source = {c: int(by[done[nearest[k]]]) for k, c in enumerate(open_)}
    return [(offset + c, source[c]) for c in picks]


def _lattice(unit: np.ndarray) -> np.ndarray:
    """Integer coordinates of each grid target on its lattice (one axis per range)."""
    coords = np.zeros(unit.shape, dtype=int)
    for d in range(unit.shape[1]):
        n = len(np.unique(unit[:, d]))
        coords[:, d] = np.rint(unit[:, d] * (n - 1)).astype(int) if n > 1 else 0
    return coords


def _footprint(state: _State, coords: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lattice offsets from a box's seed to the grid targets it covers (rows), each with
    the share of the boxes built so far that covered it: the shape a new box is expected
    to cover around its own seed."""
    counts: dict[tuple[int, ...], int] = {}
    for box, seed in zip(state.boxes, state.seeds, strict=True):
        for j in box["covered"]:
            offset = tuple((coords[j] - coords[seed]).tolist())
            counts[offset] = counts.get(offset, 0) + 1
    keys = sorted(counts)
    offsets = np.array(keys, dtype=int).reshape(-1, coords.shape[1])
    return offsets, np.array([counts[o] / len(state.boxes) for o in keys])
