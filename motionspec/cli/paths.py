"""The checks of a command's output paths, made before any work: writable, and not an input."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from motionspec.errors import SpecError


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file (links and relative paths resolved)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def _not_an_input(path: Path, flag: str, inputs: tuple[Path, ...]) -> None:
    """An output may not overwrite what the command reads (a file, or a file inside an
    input folder such as an atlas): the input would be gone, or half-replaced, when the
    command fails."""
    for given in inputs:
        if _same_file(path, given) or (given.is_dir() and _inside(path, given)):
            raise SpecError(str(path), f"{flag} names an input of the command ({given})",
                            "write the output to another file")


def _task_inputs(task: Any) -> tuple[Path, ...]:
    """The files a loaded task was read from: the task, its robot file, its URDF."""
    return (task.file, task.robot.file, task.robot.urdf)


def _output_path(path: Path, flag: str = "-o", inputs: tuple[Path, ...] = ()) -> Path:
    """Refuse an output path that cannot be written, or that names an input, before any
    work is done."""
    if path.is_dir():
        raise SpecError(str(path), f"{flag} names a directory", "give a file name")
    _not_an_input(path, flag, inputs)
    _writable_ancestor(path, path.parent, flag, "give a path inside a writable folder")
    return path


def _writable_ancestor(path: Path, folder: Path, flag: str, fix: str) -> None:
    """The nearest existing folder of ``folder`` (missing ones are created when written)
    must be a writable directory."""
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise SpecError(str(path), f"{flag}: {folder} is not a directory",
                        "give a path inside a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SpecError(str(path), f"{flag}: the folder {folder} is not writable", fix)


def _output_folder(path: Path, flag: str = "-o", inputs: tuple[Path, ...] = (),
                   writes: tuple[str, ...] = ()) -> Path:
    """Refuse a folder that cannot be written into (or made), or whose entries the command
    writes (``writes``, names in it) hold one of its ``inputs``, before any work is done."""
    if path.exists() and not path.is_dir():
        raise SpecError(str(path), f"{flag} names a file", "give a folder")
    for given in inputs:
        for name in writes:
            if _same_file(given, path / name) or _inside(given, path / name):
                raise SpecError(str(path), f"{flag}: the command writes {path / name}, "
                                f"which is its input {given}", "write into another folder")
    _writable_ancestor(path, path, flag, "give a writable folder")
    return path
