"""Locating the JSON Schemas of spec and result files.

They are package data (``motionspec/data/schemas/``, :mod:`motionspec.bundled`): in a
source checkout a link to the repository's top-level ``schemas/``, in a wheel a copy, so
an editable install, a checkout and an installed wheel read the same files.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from motionspec.errors import SchemaMissingError

__all__ = ["SchemaMissingError", "find_schema", "load_schema", "schema_dirs"]


def schema_dirs() -> tuple[Path, ...]:
    """Where schemas are looked for: the package data's ``schemas/``."""
    from motionspec.bundled import data_dir

    return (data_dir() / "schemas",)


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
