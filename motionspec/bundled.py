"""The files shipped inside the package: schemas, bundled robots and bundled tasks.

They are package data under ``motionspec/data/`` (``schemas/``, ``robots/``, ``tasks/``),
read through :mod:`importlib.resources`, so a wheel installed anywhere finds them. In a
source checkout those three are links to the repository's top-level folders, which stay
where the README's commands and the tests expect them (``motionspec plan
tasks/hoap3_kick.yaml``); building a wheel copies the files behind the links. A bundled
task's ``robot: ../robots/...`` resolves inside the same ``data/`` folder either way.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

__all__ = ["bundled_tasks", "data_dir", "resolve_task"]


def data_dir() -> Path:
    """The package's ``data/`` folder (a real folder: motionspec is never run zipped)."""
    return Path(str(resources.files("motionspec") / "data"))


def bundled_tasks() -> dict[str, Path]:
    """The bundled tasks by name (the file name without ``.yaml``), sorted by name."""
    folder = data_dir() / "tasks"
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.yaml"))}


def resolve_task(path: str | os.PathLike[str]) -> str | os.PathLike[str]:
    """``path`` itself when it names a file (or anything but a bare name), else the bundled
    task of that name (``hoap3_kick`` or ``hoap3_kick.yaml``), else ``path`` unchanged (for
    the loader to report as missing). A file in the current folder always wins."""
    text = os.fspath(path)
    if os.path.lexists(text) or os.sep in text or (os.altsep and os.altsep in text):
        return path
    name = text.removesuffix(".yaml")
    return bundled_tasks().get(name, path)
