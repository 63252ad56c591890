"""What ``show`` reads beyond the result schema, checked before any figure is drawn.

The result schema leaves the certificates open (their keys belong to the commands that
write and replay them) and does not describe the task's raw terms, yet the figures and the
report read a few of their fields; a reach file has no schema of its own. Both are checked
here against the small schemas below, so a malformed file is one :class:`SpecError` naming
the file and the field instead of a traceback halfway through a figure set.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jsonschema

from motionspec.errors import Origin, SpecError
from motionspec.spec.schema_errors import rephrase_schema_error
from motionspec.spec.yaml_io import format_path

__all__ = ["check_reach", "check_result"]

_NUMBERS = {"type": "array", "items": {"type": "number"}}

#: The result fields the figures and the report read that the result schema leaves open.
RESULT_READS: dict[str, Any] = {
    "type": "object",
    "properties": {
        "certificate": {
            "type": "object",
            "properties": {
                "families": {"type": "object", "additionalProperties": {"type": "number"}},
                "constraints": {"type": "array", "items": {
                    "type": "object", "required": ["component", "family", "max_upper_bound"],
                    "properties": {"component": {"type": "string"},
                                   "family": {"type": "string"},
                                   "max_upper_bound": {"type": "number"}}}},
                "partition": {"type": "array"},
            },
        },
        "task": {"properties": {"spec": {"properties": {"equalities": {
            "type": "array",
            "items": {"type": "object", "properties": {
                "frame": {"type": "string"},
                "at": {"type": "number", "minimum": 0, "maximum": 1},
                # A target's name or a value, per coordinate.
                "value": {"additionalProperties": {"type": ["string", "number"]}}}}}}}}},
    },
}

#: A reach file (``motionspec reach``), as far as the reach figure reads it.
REACH: dict[str, Any] = {
    "type": "object",
    "required": ["format", "outputs"],
    "properties": {
        "format": {"const": "motionspec.reach/1"},
        "outputs": {"type": "array", "minItems": 2, "items": {"type": "string"}},
        "image": {"$ref": "#/$defs/part"},
        "replannable": {"$ref": "#/$defs/part"},
    },
    "$defs": {
        "part": {"type": ["object", "null"], "properties": {
            "samples": {"type": "array", "items": _NUMBERS},
            "enclosure_hull": {"type": ["object", "null"], "required": ["lower", "upper"],
                               "properties": {"lower": {**_NUMBERS, "minItems": 2},
                                              "upper": {**_NUMBERS, "minItems": 2}}}}},
    },
}


def _validate(doc: Any, schema: dict[str, Any], path: Path, fix: str) -> None:
    error = jsonschema.exceptions.best_match(
        jsonschema.Draft202012Validator(schema).iter_errors(doc))
    if error is not None:
        where, problem, _ = rephrase_schema_error(error, "")
        raise SpecError(Origin(str(path), None, format_path(where) or "(top level)"), problem,
                        fix)


def check_result(doc: dict[str, Any], path: Path) -> None:
    """The open fields of a (schema-valid) result that the figures and report read."""
    _validate(doc, RESULT_READS, path, "regenerate the file with motionspec")


def check_reach(doc: Any, path: Path) -> None:
    """A reach document: its schema above, then one value per output in every sample."""
    fix = "pass a file written by motionspec reach"
    _validate(doc, REACH, path, fix)
    n = len(doc["outputs"])
    for part in ("image", "replannable"):
        for k, row in enumerate((doc.get(part) or {}).get("samples") or []):
            if len(row) != n:
                raise SpecError(Origin(str(path), None, f"{part}.samples[{k}]"),
                                f"has {len(row)} values for {n} outputs", fix)
