"""The worker side of the build: one Dask task per seed (:func:`build_seed`), which plans,
certifies, inflates and reaches at the seed target, then covers the grid."""

from __future__ import annotations

import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from motionspec.atlas.cover import _outer, cover
from motionspec.atlas.file import _paths, read_reach
from motionspec.atlas.grid import TargetRange
from motionspec.errors import SolveError, SpecError

#: Re-plannable samples and enclosure sub-boxes of each box's reach (``motionspec reach``
#: defaults are 500 and 2^12: the atlas needs only an index, and reach runs once per box).
REACH_SAMPLES = 200
REACH_SPLITS = 10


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


def _failed(path: Path, reason: str) -> dict[str, Any]:
    from motionspec.result import atomic_write_text

    record = {"status": "failed", "reason": " ".join(reason.split())}
    atomic_write_text(path, json.dumps(record) + "\n", "failed-seed record")
    return record
