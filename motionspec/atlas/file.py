"""The files of an atlas folder: each seed's key and box, plan, reach and failure files,
``atlas.json`` (``schemas/atlas.schema.json``: its document, validation and size checks) and
the strict reading of a box's reach file."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np

from motionspec import __version__
from motionspec.atlas.grid import MAX_GRID_TARGETS, MAX_PROBES_PER_GRID_TARGET, TargetRange
from motionspec.atlas.seeding import _State
from motionspec.errors import Origin, SpecError

FORMAT = "motionspec.atlas/1"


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


def _paths(folder: Path, key: str) -> dict[str, Path]:
    return {kind: folder / "boxes" / f"{key}.{kind}.json"
            for kind in ("plan", "box", "reach", "failed")}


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
    from motionspec.spec.schema_errors import rephrase_schema_error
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
