"""A certified motion atlas over task space: many boxes whose re-plannable sets cover a range.

One certified box re-plans a small neighbourhood of one plan. ``motionspec atlas`` covers a
*range* of targets (``ball.x`` in [-1, 1.7] cm, ``ball.height`` in [2.5, 3.5] cm) with many
boxes, built as Dask tasks (:mod:`dask.distributed`), one task per **seed**:

    seed target -> plan (certified) -> inflate (the task's ``inflate:``) -> reach -> cover

and re-plans from the one box that reaches the requested targets.

**Coverage, and what "provably" means.** The range is sampled by a regular grid of targets
(``points_per_axis`` per range). A grid target is *covered* when some box's
:class:`~motionspec.replan.Replanner`, built by :meth:`Replanner.from_file` (which replays
the box's certificate before trusting it), re-plans it successfully: every equality holds
to 1e-6 and the motion lies in the certified box, so it is certified safe for all t. The
coverage is the share of grid targets covered; the holes are the others. The centre of
each cell of the grid is probed the same way (``covered_centres``), and so are
``PROBES_PER_GRID_TARGET`` targets per grid target of a Halton sequence over the ranges
(``covered_probes``, :func:`probe_targets`): with every equality kept the boxes' patches of
targets can leave thin cracks between covered grid targets. The build and
:meth:`Atlas.solve` solve every target of a box from the same start (:class:`SubBoxes`), so
every probed target the atlas calls covered is re-planned by it. Between probed targets
nothing is claimed: ``Atlas.solve`` re-plans every request afresh, from a box re-checked
the same way.

**Seeding** runs in rounds, each round a batch of seeds chosen from the coverage so far:
first the grid target nearest the task's own targets and targets spread over the range;
then, greedily, the uncovered grid targets where a box shaped like those built so far
would cover the most (:func:`next_seeds`), each warm-started from the plan of the box that
covers its nearest covered neighbour; once no untried grid target is uncovered, the cell
centres no box re-plans, then the probes no box re-plans. Rounds depend only on the boxes
already built, never on which worker finished first, so a re-run (resume) or a run that
lost a worker builds the same boxes. The build ends when every grid target, cell centre
and probe is covered, ``max_boxes`` seeds were tried, the time budget is spent, or no
untried uncovered target is left.

**Files** (every one written atomically, as it finishes), in ``DIR/boxes/`` under a key
that hashes the task's SHA-256 and the seed target: ``KEY.plan.json``, ``KEY.box.json``
(usable by every command: ``motionspec replan DIR/boxes/KEY.box.json``), ``KEY.reach.json``
(``motionspec reach``'s document over the range's targets), or ``KEY.failed.json`` for a
seed whose plan or box could not be certified. A seed task whose box file exists skips the
plan and the inflation: re-running the same command resumes. ``DIR/atlas.json``
(``schemas/atlas.schema.json``) is rewritten after every round.

**Kernels** are compiled once, by the client, into the kernel cache folder
(:func:`motionspec.sip.kernels.cache_dir`, ``$MOTIONSPEC_CACHE``) before any task is
submitted; workers load them from there (workers on other machines need the same folder,
and ``DIR`` and the task file at the same paths).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from motionspec import __version__
from motionspec.errors import (
    AtlasUnreachable,
    MotionspecError,
    Origin,
    SolveError,
    SpecError,
)

FORMAT = "motionspec.atlas/1"
#: Default grid targets per range axis, by number of ranges (about a thousand in all).
GRID_POINTS = {1: 101, 2: 31, 3: 10}
#: Re-plannable samples and enclosure sub-boxes of each box's reach (``motionspec reach``
#: defaults are 500 and 2^12: the atlas needs only an index, and reach runs once per box).
REACH_SAMPLES = 200
REACH_SPLITS = 10
#: Probes of the cracks (:func:`probe_targets`) per grid target.
PROBES_PER_GRID_TARGET = 4
#: At most this many grid targets (and this many probes per grid target): the build and
#: every reader hold them in memory.
MAX_GRID_TARGETS = 1_000_000
MAX_PROBES_PER_GRID_TARGET = 16
#: Retries of a seed task whose worker raised (a worker that dies is rescheduled by Dask).
RETRIES = 2

Progress = Callable[[str], None]


@dataclass(frozen=True)
class TargetRange:
    """One ``--range NAME=LO..HI``: a target of the task and its closed interval (SI)."""

    name: str
    lower: float
    upper: float


def seed_key(task_sha256: str, targets: Mapping[str, float],
             equalities: Sequence[str] | None = None,
             parameters: list[dict[str, Any]] | dict[str, Any] | None = None) -> str:
    """The file key of a seed: a hash of the task's SHA-256 and the seed's targets (and of
    the equalities re-planning keeps, when not all: its reach file depends on them; and of
    the box parameters, when they replace the task's: its box depends on them)."""
    what: dict[str, Any] = {"task": task_sha256,
                            "targets": {k: float(v).hex() for k, v in sorted(targets.items())}}
    if equalities:
        what["equalities"] = sorted(equalities)
    if parameters is not None:
        what["parameters"] = parameters
    text = json.dumps(what, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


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


# ------------------------------------------------------------------------ worker side


def _paths(folder: Path, key: str) -> dict[str, Path]:
    return {kind: folder / "boxes" / f"{key}.{kind}.json"
            for kind in ("plan", "box", "reach", "failed")}


def build_seed(job: dict[str, Any]) -> dict[str, Any]:
    """One Dask task: plan, certify, inflate and reach at a seed target, then cover the grid.

    ``job`` (plain data, so it travels to any worker): ``task`` (path), ``folder`` (the
    atlas DIR), ``key``, ``seed`` ({target: SI value}), ``initial`` (X to warm-start IPOPT
    from, or None), ``box_seconds`` (the inflation's budget), ``ranges`` (``[name, lower,
    upper]`` each), ``grid`` (grid targets, rows), ``centres`` (the grid cells' centres,
    rows), ``probes`` (:func:`probe_targets`, rows), ``equalities`` (those re-planning
    keeps; None: all), ``parameters`` (the box's, replacing the task's
    ``inflate.parameters``; None: the task's). A box file already in the folder is reused
    (resume). Returns a plain record: ``status`` ``box`` or ``failed``, the grid targets,
    cell centres and probes the box re-plans (``covered``, ``centres``, ``probes``:
    indices), its X* and its outer hull (:func:`_outer`)."""
    from motionspec.inflation import inflate, inflate_spec
    from motionspec.planning import plan
    from motionspec.reach import reach
    from motionspec.replan import Replanner
    from motionspec.result import atomic_write_text, box_document, plan_document, write_json
    from motionspec.spec import load_task

    folder, key = Path(job["folder"]), job["key"]
    paths = _paths(folder, key)
    record: dict[str, Any] = {"key": key, "seed": dict(job["seed"]), "resumed": False}
    start = time.perf_counter()
    if paths["failed"].is_file():
        return record | json.loads(paths["failed"].read_text()) | {"resumed": True}
    if paths["box"].is_file():
        record["resumed"] = True
    else:
        task = load_task(job["task"])
        task = replace(task, targets={**task.targets, **job["seed"]})
        initial = None if job["initial"] is None else np.asarray(job["initial"], dtype=float)
        try:
            result = plan(task, initial=initial)
            plan_doc = plan_document(result, paths["plan"])
            write_json(plan_doc, paths["plan"])
            spec = replace(inflate_spec(result.problem, result.x, job.get("parameters")),
                           seconds=float(job["box_seconds"]))
            box = inflate(result.problem, result.x, spec)
        except (SolveError, SpecError) as exc:  # an uncertifiable seed: a hole, not a crash
            return record | _failed(paths["failed"], str(exc))
        box_doc = box_document(plan_doc, box, result.problem, paths["box"], paths["plan"])
        if not box_doc["certified"]:
            return record | _failed(paths["failed"], f"the box of {key} is not certified")
        write_json(box_doc, paths["box"])
    # Trusted only through the replay of its certificate, like every other box file.
    replanner = Replanner.from_file(paths["box"], equalities=job.get("equalities"))
    ranges = [TargetRange(*r) for r in job["ranges"]]
    names = tuple(r.name for r in ranges)
    if not paths["reach"].is_file():
        reached = reach(replanner, names, samples=REACH_SAMPLES,
                        replan_samples=REACH_SAMPLES, splits=REACH_SPLITS)
        text = json.dumps(reached.as_dict(paths["box"].name), allow_nan=False) + "\n"
        atomic_write_text(paths["reach"], text, "reach file")
    reach_doc = read_reach(paths["reach"], len(names))
    blocks = [np.asarray(job[k], dtype=float).reshape(-1, len(names))
              for k in ("grid", "centres", "probes")]
    covered = np.asarray(cover(replanner, ranges, np.vstack(blocks), reach_doc), dtype=int)
    starts = np.cumsum([0] + [len(b) for b in blocks])
    found = {k: [int(i - a) for i in covered if a <= i < b]
             for k, a, b in zip(("covered", "centres", "probes"), starts[:-1], starts[1:],
                                strict=True)}
    lo, hi = _outer(reach_doc)
    hull = {"lower": lo.min(axis=0).tolist(), "upper": hi.max(axis=0).tolist()}
    return record | found | {"status": "box", "x": replanner.x_star.tolist(),
                             "delta": float(replanner.doc["inflate"]["delta"]),
                             "outer_hull": hull,
                             "seconds": round(time.perf_counter() - start, 3)}


REACH_FIX = "delete it and re-run the same motionspec atlas command (it resumes and rebuilds it)"


def read_reach(path: Path, outputs: int) -> dict[str, Any]:
    """A box's reach file, parsed strictly and with the arrays the atlas reads shaped as it
    reads them (``outputs`` columns of outputs per sub-box and per sample); a truncated or
    edited file is one :class:`SpecError` naming it and the field."""
    from motionspec.result import load_json_file

    doc = load_json_file(path, "reach file", REACH_FIX)

    def table(where: str, value: Any, columns: int | None) -> np.ndarray:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            arr = np.zeros((0, 0, 0))  # ragged or not numbers: refused below
        if arr.size == 0 and arr.ndim == 1:
            arr = arr.reshape(0, columns or 0)
        if arr.ndim != 2 or (columns is not None and arr.shape[1] != columns) or \
                not np.all(np.isfinite(arr)):
            raise SpecError(Origin(str(path), None, where), "is not a table of finite numbers"
                            + (f" with {columns} columns" if columns is not None else ""),
                            REACH_FIX)
        return arr

    sub = doc.get("sub_boxes") if isinstance(doc, dict) else None
    rep = doc.get("replannable") if isinstance(doc, dict) else None
    if not isinstance(sub, dict) or not isinstance(rep, dict):
        raise SpecError(Origin(str(path), None, "sub_boxes" if not isinstance(sub, dict)
                               else "replannable"), "missing", REACH_FIX)
    lo = table("sub_boxes.outputs_lower", sub.get("outputs_lower"), outputs)
    hi = table("sub_boxes.outputs_upper", sub.get("outputs_upper"), outputs)
    p_lo = table("sub_boxes.parameters_lower", sub.get("parameters_lower"), None)
    p_hi = table("sub_boxes.parameters_upper", sub.get("parameters_upper"), p_lo.shape[1])
    if not len(lo) == len(hi) == len(p_lo) == len(p_hi) or np.any(lo > hi):
        raise SpecError(Origin(str(path), None, "sub_boxes"), "its tables do not describe "
                        "the same sub-boxes (row counts, or a lower above its upper)",
                        REACH_FIX)
    table("replannable.samples", rep.get("samples"), outputs)
    return doc


def _failed(path: Path, reason: str) -> dict[str, Any]:
    from motionspec.result import atomic_write_text

    record = {"status": "failed", "reason": " ".join(reason.split())}
    atomic_write_text(path, json.dumps(record) + "\n", "failed-seed record")
    return record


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


# ------------------------------------------------------------------------ client side


@contextmanager
def _client(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: of the cluster at ``scheduler``, or of a LocalCluster of ``workers``
    single-threaded worker processes (the solvers are not thread-parallel)."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SpecError("--scheduler", f"cannot connect to {scheduler} ({exc})",
                            "start one with `dask scheduler` and `dask worker ADDRESS`, or "
                            "leave --scheduler out for a local cluster") from None
        try:
            yield client
        finally:
            client.close()
        return
    # The scheduler's HTTP server (health, and the dashboard when bokeh is installed) on a
    # free loopback port: its default, 8787, may be taken by another cluster on the machine.
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address="127.0.0.1:0",
                      silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        yield client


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


def build_atlas(task_path: Path, ranges: Sequence[TargetRange], folder: Path, *,
                workers: int, scheduler: str | None = None, max_boxes: int = 20,
                seconds: float | None = None, box_seconds: float = 60.0,
                points: Sequence[int] | None = None, batch: int | None = None,
                equalities: Sequence[str] | None = None,
                parameters: list[dict[str, Any]] | dict[str, Any] | None = None,
                progress: Progress | None = None) -> dict[str, Any]:
    """Build (or resume) the atlas of ``task_path`` over ``ranges`` into ``folder``.

    Seeds are Dask tasks (:func:`build_seed`) on a LocalCluster of ``workers`` processes or
    on the cluster at ``scheduler``; ``batch`` seeds per round (default: ``workers``),
    ``max_boxes`` seeds in all, new rounds only within ``seconds``; re-planning keeps
    ``equalities`` (default: all); each box grows ``parameters`` (the task's
    ``inflate.parameters`` format; default: the task's). Writes and returns the
    ``atlas.json`` document.
    """
    from distributed import as_completed

    from motionspec.inflation import inflate_spec
    from motionspec.sip.kernels import build_kernels
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task

    say = progress or (lambda _m: None)
    start = time.perf_counter()
    task = load_task(task_path)
    check_ranges(ranges, task.targets)
    points = list(points or default_points(ranges))
    if math.prod(points) > MAX_GRID_TARGETS:
        raise SpecError("--grid", f"{math.prod(points)} grid targets in all: at most "
                        f"{MAX_GRID_TARGETS:,}", "give fewer --grid points per range")
    problem = compile_task(task)
    # Bad box parameters are bad input before any cluster starts (auto ones are checked by
    # picking them at the initial guess; each seed picks its own at its X*).
    inflate_spec(problem, problem.initial_guess(), parameters)
    labels = [eq.label for eq in problem.equalities]
    for name in equalities or ():
        if name not in labels:
            raise SpecError("--equalities", f"unknown equality {name!r}",
                            f"name one of {', '.join(labels)}")
    equalities = sorted(equalities) if equalities else None
    say("compiling the task's kernels once, into the kernel cache the workers load from")
    build_kernels(problem.point_function, task.solver.compile)
    grid = grid_targets(ranges, points)
    state = _State(grid, cell_centres(grid, points),
                   probe_targets(ranges, PROBES_PER_GRID_TARGET * len(grid)))
    targets = state.targets
    unit = _normalise(targets, ranges)
    names = [r.name for r in ranges]
    own = np.array([min(max(task.targets[r.name], r.lower), r.upper) for r in ranges])
    first = int(np.argmin(np.max(np.abs(unit[:len(grid)] - _normalise(own[None], ranges)),
                                 axis=1)))
    batch = batch or workers
    rounds = 0
    cluster_name = scheduler or f"LocalCluster({workers} workers)"
    say(f"atlas of {task.name} over {', '.join(names)}: {len(grid)} grid targets, "
        f"on {cluster_name}")
    doc: dict[str, Any] = {}

    def build() -> dict[str, Any]:  # atlas.json's record of how it was built
        return {"box_seconds": box_seconds, "max_boxes": max_boxes, "seconds": seconds,
                "batch": batch, "workers": workers, "scheduler": scheduler,
                "parameters": parameters, "rounds": rounds,
                "elapsed": round(time.perf_counter() - start, 3)}

    with _client(workers, scheduler) as client:
        while len(state.boxes) + len(state.failed) < max_boxes:
            if seconds is not None and time.perf_counter() - start > seconds:
                say("time budget spent: no new round")
                break
            room = max_boxes - len(state.boxes) - len(state.failed)
            seeds = next_seeds(state, unit, first, min(batch, room))
            if not seeds:
                break
            rounds += 1
            jobs = []
            for i, source in seeds:
                state.tried.add(i)
                target = {n: float(v) for n, v in zip(names, targets[i], strict=True)}
                jobs.append({
                    "task": str(Path(task_path).resolve()), "folder": str(folder.resolve()),
                    "key": seed_key(task.sha256, target, equalities, parameters),
                    "seed": target, "equalities": equalities, "parameters": parameters,
                    "initial": None if source is None else state.boxes[source]["x"],
                    "box_seconds": box_seconds, "grid": grid.tolist(),
                    "ranges": [[r.name, r.lower, r.upper] for r in ranges],
                    "centres": state.centres.tolist(), "probes": state.probes.tolist()})
            # key=: one task per seed in the scheduler, even if submitted twice; retries=: a
            # task that raised runs again (one whose worker died is rescheduled anyway).
            futures = {client.submit(build_seed, job, key=f"motionspec-seed-{job['key']}",
                                     retries=RETRIES, pure=False): k
                       for k, job in enumerate(jobs)}
            records: list[dict[str, Any] | None] = [None] * len(jobs)
            seen = set(np.flatnonzero(state.covered_by >= 0).tolist())
            done = len(state.boxes) + len(state.failed)
            for future in as_completed(futures):
                try:
                    record = records[futures[future]] = future.result()
                except MotionspecError:
                    raise
                except Exception as exc:  # retries spent, or a task that killed workers
                    raise SolveError(f"seed {jobs[futures[future]]['key']} of the atlas "
                                     f"failed on the cluster: {type(exc).__name__}: "
                                     f"{' '.join(str(exc).split())}") from None
                done += 1
                seen.update(record.get("covered", ()))
                what = ("resumed" if record["resumed"] else "built") \
                    if record["status"] == "box" else "failed"
                say(f"round {rounds}: seed {record['key']} {what}; {done} seeds done, "
                    f"coverage {len(seen) / len(grid):.1%}")
            for record in records:  # merged in seed order: the same atlas whoever finished
                assert record is not None
                state.add(record)
            doc = atlas_document(task, task_path, ranges, points, state, folder, build(),
                                 equalities)
            write_atlas(doc, folder / "atlas.json")
            say(f"{len(state.boxes)} boxes, {len(state.failed)} failed seeds, coverage "
                f"{state.share:.1%} of {len(grid)} grid targets")
    if not doc:
        doc = atlas_document(task, task_path, ranges, points, state, folder, build(),
                             equalities)
        write_atlas(doc, folder / "atlas.json")
    return doc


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


def atlas_document(task: Any, task_path: Path, ranges: Sequence[TargetRange],
                   points: Sequence[int], state: _State, folder: Path,
                   build: dict[str, Any],
                   equalities: Sequence[str] | None = None) -> dict[str, Any]:
    """The ``atlas.json`` document (``schemas/atlas.schema.json``)."""
    from motionspec.result import relative_path

    def rel(key: str, kind: str) -> str:
        return f"boxes/{key}.{kind}.json"

    holes = state.grid[state.covered_by < 0]
    return {
        "format": FORMAT,
        "kind": "atlas",
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "motionspec_version": __version__,
        "task": {"name": task.name, "file": relative_path(Path(task_path), folder),
                 "sha256": task.sha256},
        "ranges": [{"name": r.name, "lower": r.lower, "upper": r.upper,
                    "points": int(n)} for r, n in zip(ranges, points, strict=True)],
        "equalities": list(equalities) if equalities else None,
        "boxes": [{"key": b["key"], "seed": b["seed"], "box_file": rel(b["key"], "box"),
                   "reach_file": rel(b["key"], "reach"), "plan_file": rel(b["key"], "plan"),
                   "delta": b["delta"], "covered": b["covered"],
                   "covered_centres": b["centres"], "covered_probes": b["probes"],
                   "outer_hull": b["outer_hull"], "resumed": b["resumed"]}
                  for b in state.boxes],
        "failed": [{"key": f["key"], "seed": f["seed"], "reason": f["reason"]}
                   for f in state.failed],
        "coverage": {
            "share": state.share,
            "covered": int(np.sum(state.covered_by >= 0)),
            "grid_targets": len(state.grid),
            "cells": len(state.centres),
            "centres_covered": int(np.sum(state.centre_by >= 0)),
            "probes": len(state.probes),
            "probes_covered": int(np.sum(state.probe_by >= 0)),
            "meaning": "share of the grid targets over the ranges that some box's "
                       "Replanner (its certificate replayed) re-planned successfully: "
                       "every such motion is certified by its box; the centres of the "
                       "grid's cells and the probes (a Halton sequence over the ranges) "
                       "are probed the same way",
        },
        "holes": holes.tolist(),
        "build": build,
    }


def write_atlas(doc: dict[str, Any], path: Path) -> None:
    """Validate against ``schemas/atlas.schema.json``, then write atomically."""
    from motionspec.result import atomic_write_text

    _validate(doc, str(path))
    atomic_write_text(path, json.dumps(doc, indent=1, allow_nan=False) + "\n", "atlas file")


def _validate(doc: Any, where: str) -> None:
    from motionspec.spec.loader import rephrase_schema_error
    from motionspec.spec.schemas import load_schema
    from motionspec.spec.yaml_io import format_path

    error = jsonschema.exceptions.best_match(
        jsonschema.Draft202012Validator(load_schema("atlas")).iter_errors(doc))
    if error is not None:
        path, problem, _ = rephrase_schema_error(error, "atlas")
        raise SpecError(Origin(where, None, format_path(path) or "(top level)"), problem,
                        "rebuild it with motionspec atlas")


def _check_sizes(doc: dict[str, Any], where: str) -> None:
    """The counts of ``coverage`` are those its ranges give, within the size limits: an
    edited count would otherwise make a reader allocate whatever it says."""
    points = [int(r["points"]) for r in doc["ranges"]]
    cov = doc["coverage"]
    grid, cells = math.prod(points), math.prod(max(n - 1, 1) for n in points)
    for name, value, expected in (("grid_targets", cov["grid_targets"], grid),
                                  ("cells", cov["cells"], cells)):
        if value != expected:
            raise SpecError(Origin(where, None, f"coverage.{name}"),
                            f"is {value}, but the ranges' points give {expected}",
                            "rebuild it with motionspec atlas")
    if grid > MAX_GRID_TARGETS:
        raise SpecError(Origin(where, None, "ranges"), f"give {grid} grid targets (at most "
                        f"{MAX_GRID_TARGETS})", "rebuild it with fewer --grid points")
    if cov["probes"] > MAX_PROBES_PER_GRID_TARGET * grid:
        raise SpecError(Origin(where, None, "coverage.probes"),
                        f"{cov['probes']} is more than {MAX_PROBES_PER_GRID_TARGET} per grid "
                        "target", "rebuild it with motionspec atlas")


# ------------------------------------------------------------------------ re-planning


@dataclass(frozen=True)
class NearIndex:
    """Points of [0, 1]^d (normalised targets, by column) bucketed on a lattice of cells a
    little wider than ``radius``, so that the points within ``radius`` of a target (in
    every coordinate) are found among the 3^d cells around it, not among all points: on
    the kick's 152-box atlas (23,881 covered targets) 35-60 us a query against 50-75 us
    for a scan of all."""

    points: np.ndarray  # (d, n)
    radius: float
    width: float
    shape: tuple[int, ...]
    order: np.ndarray  # point indices, by cell
    starts: np.ndarray  # cell c holds order[starts[c]:starts[c + 1]]

    @classmethod
    def build(cls, points: np.ndarray, radius: float) -> NearIndex:
        """The index of ``points`` (d x n, each in [0, 1]) for queries of ``radius``."""
        # Wider than the radius by far more than rounding: a point within the radius is
        # then at most one cell away from the target's, whatever the rounding of the
        # divisions.
        width = radius * (1 + 1e-6)
        shape = tuple([int(1.0 / width) + 1] * points.shape[0])
        keys = cls._keys(points, width, shape)
        order = np.argsort(keys, kind="stable")
        starts = np.searchsorted(keys[order], np.arange(math.prod(shape) + 1))
        return cls(points, radius, width, shape, order, starts)

    @staticmethod
    def _cells(points: np.ndarray, width: float, shape: Sequence[int]) -> np.ndarray:
        cells = np.floor(points / width).astype(np.int64)
        return np.clip(cells, 0, np.array(shape)[:, None] - 1)

    @classmethod
    def _keys(cls, points: np.ndarray, width: float, shape: Sequence[int]) -> np.ndarray:
        return np.ravel_multi_index(cls._cells(points, width, shape), tuple(shape))

    def within(self, unit: Sequence[float]) -> np.ndarray:
        """Indices of the points within :attr:`radius` of ``unit`` in every coordinate."""
        # Plain Python on the few cells (a query is a few dozen microseconds of overhead
        # otherwise). A target outside [0, 1] is clipped to the cells at the border: the
        # points there are still tested exactly below.
        cell = [min(max(math.floor(v / self.width), 0), n - 1)
                for v, n in zip(unit, self.shape, strict=True)]
        *head, last = [range(max(c - 1, 0), min(c + 2, n))
                       for c, n in zip(cell, self.shape, strict=True)]
        slices = []
        for lead in itertools.product(*head):  # the last axis's cells are contiguous
            key = 0
            for c, n in zip(lead, self.shape, strict=False):
                key = key * n + c
            key *= self.shape[-1]
            slices.append(self.order[self.starts[key + last[0]]:self.starts[key + last[-1] + 1]])
        rows = slices[0] if len(slices) == 1 else np.concatenate(slices)
        near = np.ones(len(rows), dtype=bool)
        for column, v in zip(self.points[:, rows], unit, strict=True):
            near &= np.abs(column - v) <= self.radius
        return rows[near]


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

    def _reach_samples(self, box: dict[str, Any]) -> np.ndarray:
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


# ------------------------------------------------------------------------ show


def coverage_figure(atlas: Atlas) -> Any:
    """The coverage map over the first two ranges (the seed's figure 11, whole atlas):
    covered grid targets by box, holes, the cell centres and probes no box re-plans (the
    cracks), seeds and each box's re-plannable samples."""
    import matplotlib.pyplot as plt

    names = atlas.names
    two = len(names) > 1
    scale = [100.0 if atlas.task.target_kinds.get(n, "length") == "length" else
             (180 / math.pi if atlas.task.target_kinds.get(n) == "angle" else 1.0)
             for n in names]
    units = ["cm" if s == 100.0 else ("deg" if s != 1.0 else "SI") for s in scale]

    def xy(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        points = np.asarray(points, dtype=float).reshape(-1, len(names))
        return (scale[0] * points[:, 0],
                scale[1] * points[:, 1] if two else np.zeros(len(points)))

    fig, ax = plt.subplots(figsize=(7, 5))
    holes = np.asarray(atlas.doc["holes"], dtype=float)
    if holes.size:
        ax.scatter(*xy(holes), s=6, marker="x", color="0.6", label=f"holes: {len(holes)}")
    between = []  # the centres and probes no box re-plans
    for points, field_ in ((cell_centres(atlas.grid, atlas.points), "covered_centres"),
                           (probe_targets(atlas.ranges, int(atlas.doc["coverage"]["probes"])),
                            "covered_probes")):
        done = {i for b in atlas.boxes for i in b[field_]}
        between += [p for i, p in enumerate(points) if i not in done]
    if between:
        ax.scatter(*xy(np.array(between)), s=8, marker="+", color="red", lw=0.8,
                   label=f"centres and probes no box re-plans: {len(between)}")
    for k, b in enumerate(atlas.boxes):
        color = f"C{k % 10}"
        ax.scatter(*xy(atlas._reach_samples(b)), s=2, color=color, alpha=0.25)
        if b["covered"]:
            ax.scatter(*xy(atlas.grid[b["covered"]]), s=10, color=color,
                       label="covered grid targets (colour: box)" if k == 0 else None)
        ax.scatter(*xy(np.array([[b["seed"][n] for n in names]])), s=60, marker="*",
                   color=color, ec="k", lw=0.5, label="seeds" if k == 0 else None)
    cov = atlas.doc["coverage"]
    ax.set_title(f"atlas of {atlas.doc['task']['name']}: {len(atlas.boxes)} boxes, coverage "
                 f"{100 * cov['share']:.1f} % of {cov['grid_targets']} grid targets")
    ax.set_xlabel(f"{names[0]} ({units[0]})")
    ax.set_ylabel(f"{names[1]} ({units[1]})" if two else "")
    lo, hi = xy(np.array([[r.lower for r in atlas.ranges], [r.upper for r in atlas.ranges]]))
    ax.add_patch(plt.Rectangle((lo[0], hi[0]), lo[1] - lo[0], (hi[1] - hi[0]) if two else 0,
                               fill=False, ec="k", lw=0.8, label="range"))
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def show_atlas(folder: str | Path, figures: str | Path | None = None,
               html: str | Path | None = None) -> list[Path]:
    """Draw the atlas's coverage map into ``figures`` (coverage.png, .svg) and/or a
    self-contained HTML page; written all or none, like :func:`motionspec.show.show`."""
    import base64

    from motionspec.result import atomic_write_files
    from motionspec.show.figures import close, figure_files, png_bytes

    atlas = Atlas.from_dir(folder)
    figs = {"coverage": coverage_figure(atlas)}
    try:
        files: dict[Path, bytes] = {}
        if figures is not None:
            files |= figure_files(figs, Path(figures))
        if html is not None:
            png = base64.b64encode(png_bytes(figs["coverage"])).decode()
            cov = atlas.doc["coverage"]
            rows = "".join(f"<tr><td>{b['key']}</td><td>{len(b['covered'])}</td>"
                           f"<td>{b['delta']:.4g}</td></tr>" for b in atlas.boxes)
            page = (f"<!doctype html><html><head><meta charset='utf-8'><title>atlas "
                    f"{atlas.doc['task']['name']}</title></head><body><h1>atlas of "
                    f"{atlas.doc['task']['name']}</h1><p>coverage {100 * cov['share']:.1f} % "
                    f"({cov['covered']} of {cov['grid_targets']} grid targets re-planned by "
                    f"a box whose certificate was replayed)</p><img alt='coverage' "
                    f"src='data:image/png;base64,{png}'><table><tr><th>box</th><th>grid "
                    f"targets covered</th><th>delta</th></tr>{rows}</table></body></html>\n")
            files[Path(html)] = page.encode("utf-8")
        atomic_write_files(files, "figures and report")
        return list(files)
    finally:
        close(figs)


__all__ = ["Atlas", "AtlasSolution", "AtlasUnreachable", "TargetRange",
           "build_atlas", "build_seed", "cover", "grid_targets", "seed_key", "show_atlas"]
