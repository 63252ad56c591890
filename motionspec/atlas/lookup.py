"""Re-planning from a built atlas: :class:`Atlas` reads its folder and orders, for any
targets, the boxes to solve them in (:meth:`Atlas.solve`)."""

from __future__ import annotations

import hashlib
import math
import threading
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from motionspec.atlas.cover import SubBoxes
from motionspec.atlas.file import REACH_FIX, _check_sizes, _validate, read_reach
from motionspec.atlas.grid import (
    TargetRange,
    _normalise,
    _squared_distance,
    cell_centres,
    grid_targets,
    probe_targets,
)
from motionspec.atlas.index import NearIndex
from motionspec.errors import AtlasUnreachable, Origin, SpecError


@dataclass
class AtlasSolution:
    """A re-plan from an atlas: the box that reached the targets and its solution."""

    key: str
    box_file: Path
    replanner: Any  # motionspec.replan.Replanner
    solution: Any  # motionspec.replan.Solution
    tried: int  # boxes tried, this one included


class Atlas:
    """An atlas folder (``motionspec atlas``), re-planned from with :meth:`solve`.

    The per-box :class:`~motionspec.replan.Replanner` is built on first use, by
    :meth:`Replanner.from_file` (the box's certificate replayed, cached by content hash),
    and kept. When the other targets are the task's, the boxes come in two groups: first
    those that covered targets (grid targets, cell centres, probes) within half a grid cell
    of the requested ones, most of them first (:meth:`_voted`), then the others nearest
    first. On the kick's 130-box atlas, two sets of 1,000 uniform targets, the first box
    tried re-planned 98-99 % of the targets re-planned at all this way, p99 1.7-1.9 ms
    (ranked by the corners, centre and probes of the target's grid cell each box covered:
    97 %, p99 2.2-3.2 ms). A box is tried only if some sub-box of
    its reach file has a guaranteed outer enclosure (:func:`_outer`) holding the targets (a
    box without a reach file: its outer hull). When other targets change, every box is
    tried, nearest first. "Nearest" is the distance from the targets to the box's covered
    targets and its re-plannable samples (:meth:`solve` says from where each is solved).
    """

    def __init__(self, folder: Path, doc: dict[str, Any], task: Any,
                 equalities: Sequence[str] | None = None) -> None:
        self.folder = folder
        self.doc = doc
        self.task = task
        self.equalities = tuple(equalities) if equalities else None
        self.ranges = [TargetRange(r["name"], r["lower"], r["upper"]) for r in doc["ranges"]]
        self.names = tuple(r.name for r in self.ranges)
        self.default_targets: dict[str, float] = dict(task.targets)
        self._other_defaults = [(n, v) for n, v in self.default_targets.items()
                                if n not in self.names]
        self.points = [int(r["points"]) for r in doc["ranges"]]
        self.grid = grid_targets(self.ranges, self.points)
        self.boxes = doc["boxes"]
        self.hulls = [(np.asarray(b["outer_hull"]["lower"]),
                       np.asarray(b["outer_hull"]["upper"])) for b in self.boxes]
        self._norm_lo = np.array([r.lower for r in self.ranges])
        self._norm_span = np.array([r.upper - r.lower if r.upper > r.lower else 1.0
                                    for r in self.ranges])
        centres = cell_centres(self.grid, self.points)
        probes = probe_targets(self.ranges, int(doc["coverage"]["probes"]))
        mask = np.zeros((len(self.boxes), len(self.grid)), dtype=bool)
        # Per box, the normalised points that order the boxes: the targets it covered (grid
        # targets, cell centres, probes), then its re-plannable samples; and its reach
        # file's sub-boxes.
        points: list[np.ndarray] = []
        covered: list[np.ndarray] = []
        self._subs: list[SubBoxes | None] = []
        for k, b in enumerate(self.boxes):
            idx = np.asarray(b["covered"], dtype=int)
            mid = np.asarray(b["covered_centres"], dtype=int)
            probed = np.asarray(b["covered_probes"], dtype=int)
            for field_, at, n in (("covered", idx, len(self.grid)),
                                  ("covered_centres", mid, len(centres)),
                                  ("covered_probes", probed, len(probes))):
                if at.size and at.max() >= n:  # the schema rules out negative ones
                    raise SpecError(Origin(str(folder / "atlas.json"), None,
                                           f"boxes[{k}].{field_}"), "indexes outside the grid",
                                    "rebuild it with motionspec atlas")
            mask[k, idx] = True
            reach_doc = self._reach_doc(b)
            samples = np.zeros((0, len(self.names)))
            if reach_doc is None:
                self._subs.append(None)
            else:
                samples = np.asarray(reach_doc["replannable"]["samples"],
                                     dtype=float).reshape(-1, len(self.names))
                self._subs.append(SubBoxes.from_reach(reach_doc, self.ranges))
            covered.append(_normalise(np.vstack([self.grid[idx], centres[mid],
                                                 probes[probed]]), self.ranges))
            points.append(np.vstack([covered[-1], _normalise(samples, self.ranges)]))
        self.covered = self.grid[mask.any(axis=0)]
        # Every covered target, normalised, by column, with the box that covered it.
        self._covered_t = (np.vstack(covered).T.copy() if covered
                           else np.zeros((len(self.names), 0)))
        self._covered_box = np.repeat(np.arange(len(covered), dtype=int),
                                      [len(c) for c in covered])
        # Half a grid cell (normalised): the neighbourhood whose covered targets vote.
        self._near = NearIndex.build(
            self._covered_t, 0.5 / max([n - 1 for n in self.points if n > 1], default=1))
        # Every box's points stacked, each box's a contiguous block, so that one
        # np.minimum.reduceat gives each box's distance; a box without points gets one at
        # infinity (reduceat needs non-empty blocks), which makes it last.
        blocks = [pts if len(pts) else np.full((1, len(self.names)), np.inf)
                  for pts in points]
        self._all_points_t = (np.vstack(blocks).T.copy() if blocks
                              else np.zeros((len(self.names), 0)))
        self._point_starts = np.cumsum([0] + [len(b) for b in blocks[:-1]]).astype(int)
        self._replanners: dict[int, Any] = {}
        self._lock = threading.Lock()

    def _voted(self, unit: np.ndarray) -> list[int]:
        """The boxes that covered targets (grid targets, cell centres, probes) within
        half a grid cell of the normalised targets ``unit`` (in every range): most of them
        first, then the one with the nearest such target, then box order."""
        rows = self._near.within(unit)
        counts: dict[int, int] = {}
        nearest: dict[int, float] = {}
        for k, dist in zip(self._covered_box[rows].tolist(),
                           _squared_distance(self._covered_t[:, rows], unit).tolist(),
                           strict=True):
            counts[k] = counts.get(k, 0) + 1
            nearest[k] = min(nearest.get(k, math.inf), dist)
        return sorted(counts, key=lambda k: (-counts[k], nearest[k], k))

    def _holding(self, k: int, values: Sequence[float], unit: np.ndarray) -> int | None:
        """Box ``k``'s sub-box (:meth:`SubBoxes.holding`) whose enclosure holds the targets
        ``values``; -1 when none does; None for a box without a reach file whose outer hull
        holds them."""
        subs = self._subs[k]
        if subs is None:
            point = np.asarray(values)
            inside = np.all(point >= self.hulls[k][0]) and np.all(point <= self.hulls[k][1])
            return None if inside else -1
        return subs.holding(values, unit)

    def _reach_doc(self, box: dict[str, Any]) -> dict[str, Any] | None:
        path = self.folder / box["reach_file"]
        return read_reach(path, len(self.names)) if path.is_file() else None

    def reach_samples(self, box: dict[str, Any]) -> np.ndarray:
        """The re-plannable samples of ``box``'s reach file (none without one)."""
        reach_doc = self._reach_doc(box)
        if reach_doc is None:
            return np.zeros((0, len(self.names)))
        samples = reach_doc["replannable"]["samples"]
        return np.asarray(samples, dtype=float).reshape(-1, len(self.names))

    @classmethod
    def from_dir(cls, folder: str | Path, equalities: Sequence[str] | None = None) -> Atlas:
        """Read ``folder/atlas.json`` (checked against its schema) and the task it names
        (checked against the SHA-256 it recorded); no box is opened yet. Re-planning keeps
        ``equalities`` (default: those the atlas was built with)."""
        from motionspec.result import load_json_file
        from motionspec.spec import load_task

        folder = Path(folder)
        path = folder / "atlas.json"
        if not path.is_file():
            raise SpecError(str(folder), "holds no atlas.json",
                            "build one with motionspec atlas TASK --range ... -o DIR")
        doc = load_json_file(path, "atlas file", "rebuild it with motionspec atlas")
        _validate(doc, str(path))
        _check_sizes(doc, str(path))
        task_file = (folder / doc["task"]["file"]).resolve()
        if not task_file.is_file():
            raise SpecError(Origin(str(path), None, "task.file"), f"{task_file} not found",
                            "keep the task file where the atlas was built")
        if hashlib.sha256(task_file.read_bytes()).hexdigest() != doc["task"]["sha256"]:
            raise SpecError(Origin(str(path), None, "task.file"),
                            f"{task_file} changed since the atlas was built",
                            "rebuild the atlas")
        return cls(folder, doc, load_task(task_file), equalities or doc.get("equalities"))

    def replanner(self, k: int) -> Any:
        """The re-planner of box ``k``, built (certificate replayed) on first use."""
        from motionspec.replan import Replanner

        with self._lock:  # one build at a time: building CasADi graphs is not thread-safe
            if k not in self._replanners:
                # Tied to the atlas's task: a box of another task (other limits, another
                # robot) is refused, however well its own certificate replays.
                replanner = Replanner.from_file(self.folder / self.boxes[k]["box_file"],
                                                equalities=self.equalities, task=self.task)
                subs = self._subs[k]
                if subs is not None and subs.starts.shape[1] != len(replanner.index):
                    raise SpecError(Origin(str(self.folder / self.boxes[k]["reach_file"]),
                                           None, "sub_boxes.parameters_lower"),
                                    f"has {subs.starts.shape[1]} parameters per sub-box, its "
                                    f"box {self.boxes[k]['box_file']} moves "
                                    f"{len(replanner.index)}", REACH_FIX)
                self._replanners[k] = replanner
            return self._replanners[k]

    def full_targets(self, targets: Mapping[str, float]) -> dict[str, float]:
        """``targets`` completed with the task's own values; unknown names and values that
        are not finite are errors (:class:`SpecError`)."""
        for name in targets:
            if name not in self.default_targets:
                raise SpecError("--set", f"unknown target {name!r}",
                                f"valid targets: {', '.join(sorted(self.default_targets))}")
        full = self.default_targets | {k: float(v) for k, v in targets.items()}
        for name, value in full.items():
            if not math.isfinite(value):  # the boxes' index would not know where it is
                raise SpecError("--set", f"{name}: {value!r} is not a finite number",
                                "give a finite value")
        return full

    def order(self, targets: Mapping[str, float]) -> list[int]:
        """Boxes to try for ``targets``, in the order :meth:`solve` tries them."""
        return [k for k, _ in self._candidates(self.full_targets(targets))]

    def _candidates(self, full: Mapping[str, float]) -> Iterator[tuple[int, int | None]]:
        """``(box, sub-box)`` to try for the completed targets ``full``, in order (see the
        class docstring), produced lazily: most re-plans succeed in the first. The sub-box
        (:meth:`_holding`) is None when the box has no reach file or the other targets are
        not the task's (the enclosures are of the task's other targets)."""
        values = [full[n] for n in self.names]
        unit = (np.array(values) - self._norm_lo) / self._norm_span
        if any(full[n] != v for n, v in self._other_defaults):
            yield from ((k, None) for k in self._nearest_first(range(len(self.boxes)), unit))
            return
        first = self._voted(unit)

        def boxes() -> Iterator[int]:  # the others ordered only once the first are tried
            yield from first
            taken = set(first)
            yield from self._nearest_first([k for k in range(len(self.boxes))
                                            if k not in taken], unit)

        for k in boxes():
            sub = self._holding(k, values, unit)
            if sub != -1:
                yield k, sub

    def _nearest_first(self, boxes: Sequence[int], unit: np.ndarray) -> list[int]:
        """``boxes`` by distance from the normalised targets ``unit`` to their covered
        targets (grid targets, cell centres, probes) and their re-plannable samples, then
        box order."""
        boxes = list(boxes)
        if len(boxes) > 1:
            dist = np.minimum.reduceat(_squared_distance(self._all_points_t, unit),
                                       self._point_starts)
            boxes = sorted(boxes, key=lambda k: (dist[k], k))
        return boxes

    def nearest_covered(self, targets: Mapping[str, float]) -> dict[str, float] | None:
        """The covered grid target nearest to ``targets`` (range units normalised)."""
        if not len(self.covered):
            return None
        full = self.full_targets(targets)
        point = _normalise(np.array([[full[n] for n in self.names]]), self.ranges)
        k = int(np.argmin(np.linalg.norm(_normalise(self.covered, self.ranges) - point,
                                         axis=1)))
        return dict(zip(self.names, self.covered[k].tolist(), strict=True))

    def solve(self, targets: Mapping[str, float]) -> AtlasSolution:
        """Re-plan to ``targets`` from the first box (in the class docstring's order)
        that reaches them; :class:`AtlasUnreachable` (exit 3) naming the nearest covered
        target otherwise.

        Each box is solved once, from :meth:`SubBoxes.start` of its sub-box holding the
        targets, as the build's :func:`cover` solved the targets it covered: every covered
        grid target, centre and probe is re-planned (from X* when the box has no reach
        file or the other targets are not the task's)."""
        full = self.full_targets(targets)
        tried = 0
        for k, sub in self._candidates(full):
            tried += 1
            replanner = self.replanner(k)
            subs = self._subs[k]
            x0 = None if sub is None or subs is None else subs.start(replanner, sub, full)
            sol = replanner.solve(full, x0)
            if sol.ok:
                return AtlasSolution(self.boxes[k]["key"], self.folder /
                                     self.boxes[k]["box_file"], replanner, sol, tried)
        asked = ", ".join(f"{n} = {full[n]:.4g}" for n in self.names)
        near = self.nearest_covered(full)
        tail = ("; nearest covered: " + ", ".join(f"{n} = {v:.4g}" for n, v in near.items())
                if near else "; the atlas covers no target")
        raise AtlasUnreachable(f"{self.folder}: {asked} is not reachable: no box of the "
                               f"atlas re-plans it ({tried} of {len(self.boxes)} tried, the "
                               f"others' outer enclosures exclude it){tail} (SI units)", near)
