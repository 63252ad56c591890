"""Locating the JSON Schemas of spec and result files.

The canonical files live in the repository's top-level ``schemas/`` folder, which is what a
source checkout and an editable install (``pip install -e .``: ``motionspec`` is imported
from the checkout, so ``Path(__file__).parents[2]`` is the checkout) both see. A built wheel
would need them copied as package data into ``motionspec/schemas/``; that location is
searched second, so either layout works without code changes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from motionspec.errors import MotionspecError

__all__ = ["SchemaMissingError", "find_schema", "load_schema", "schema_dirs"]


class SchemaMissingError(MotionspecError):
    """A schema file the package needs is not installed (a packaging problem, not bad input)."""


def schema_dirs() -> tuple[Path, ...]:
    """Where schemas are looked for, in order: the checkout's ``schemas/``, then package data."""
    here = Path(__file__).resolve()
    return (here.parents[2] / "schemas", here.parents[1] / "schemas")


def find_schema(name: str) -> Path | None:
    """The path of schema ``name`` (e.g. ``"task"`` -> ``task.schema.json``), or None."""
    for folder in schema_dirs():
        path = folder / f"{name}.schema.json"
        if path.is_file():
            return path
    return None


def load_schema(name: str) -> dict[str, Any]:
    """Schema ``name`` as a dict; :class:`SchemaMissingError` if no copy is installed."""
    path = find_schema(name)
    if path is None:
        looked = ", ".join(str(d) for d in schema_dirs())
        raise SchemaMissingError(
            f"schema {name}.schema.json not found (looked in {looked}); "
            "reinstall motionspec or run from a source checkout"
        )
    with path.open(encoding="utf-8") as handle:
        schema: dict[str, Any] = json.load(handle)
    return schema
