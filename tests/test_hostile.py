"""Hostile input through the command line: every case ends with exit 2 (130 for SIGINT), one
line on stderr that names the file and the field, no traceback, and nothing written.

The task-file classes (unknown keys, wrong types, unknown names) are generated over every
bundled task in ``tasks/`` and every section each task has, from the parsed file rather than
from hand-written edits, so a new task or section is covered without touching this file.
Result files are tampered field by field from the plan of the kick (``kick_plan``).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.spec.yaml_io import load_yaml_file

ROOT = Path(__file__).resolve().parents[1]
TASKS = sorted((ROOT / "tasks").glob("*.yaml"))
ROBOTS = sorted((ROOT / "robots").glob("*/*.yaml"))

Key = str | int
Path_ = tuple[Key, ...]


def invoke(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


def listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones too) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def refused(run: Any, file: Path | str, field: str, *, line: bool = False) -> str:
    """The one stderr line of a refused command, checked: exit 2, file and field named."""
    assert run.exit_code == 2, (run.exit_code, run.stderr, run.exception)
    assert "Traceback" not in run.stderr and "Traceback" not in run.stdout
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    text = lines[0]
    assert text.startswith("error: "), text
    where = re.escape(str(file)) + (r":\d+" if line else r"(:\d+)?")
    assert re.match(rf"error: {where}: ", text), (text, file)
    assert field in text, (field, text)
    return text


# ------------------------------------------------------------------ task-file fuzz classes

# Mappings open by design: any key is valid (targets declare names, options pass through).
OPEN_KEYS = {("targets",), ("backend", "options"), ("solver", "options")}
# Values that are free: the task's and each term's own name, and backend options (any
# value) and solver options (any string is handed to IPOPT as it is).
OPEN_VALUES = {("backend", "options"), ("solver", "options")}
TERMS = ("cost", "equalities", "inequalities")


def _free(path: Path_) -> bool:
    return (path == ("name",) or (len(path) == 3 and path[0] in TERMS and path[2] == "name")
            or _within(path[:-1], OPEN_VALUES))


def _within(path: Path_, opens: set[Path_]) -> bool:
    return any(path[:len(o)] == o for o in opens)


def _nodes(value: Any, path: Path_) -> Iterator[tuple[Path_, Any]]:
    """Every node under ``value`` depth-first, with its path."""
    yield path, value
    if isinstance(value, dict):
        for key, item in value.items():
            yield from _nodes(item, (*path, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _nodes(item, (*path, i))


def _get(data: Any, path: Path_) -> Any:
    for key in path:
        data = data[key]
    return data


def _set(data: Any, path: Path_, value: Any) -> None:
    _get(data, path[:-1])[path[-1]] = value


def _field(path: Path_) -> str:
    from motionspec.spec.yaml_io import format_path

    return format_path(path)


def unknown_key(data: dict, section: str) -> Path_:
    """A misspelt key added to the first closed mapping of the section (or next to it)."""
    for path, node in _nodes(data[section], (section,)):
        if isinstance(node, dict) and not _within(path, OPEN_KEYS):
            first = next(iter(node), "key")
            node[f"{first}_typo"] = 1
            return (*path, f"{first}_typo")
    data[f"{section}_typo"] = 1
    return (f"{section}_typo",)


def wrong_type_section(data: dict, section: str) -> Path_:
    """The whole section replaced by a value of another type."""
    value = data[section]
    data[section] = "text" if isinstance(value, list | dict) else [value, value]
    if isinstance(value, str):
        data[section] = {"a": value}
    return (section,)


def wrong_type_leaf(data: dict, section: str) -> Path_:
    """The section's first scalar (outside open mappings) replaced by a mapping."""
    for path, node in _nodes(data[section], (section,)):
        if not isinstance(node, dict | list) and not _within(path[:-1], {("backend", "options")}):
            _set(data, path, {"wrong": ["type"]})
            return path
    pytest.skip(f"{section} has no scalar")


def unknown_name(data: dict, section: str) -> Path_:
    """The section's first name, unit or reference (a string that is not free text)
    misspelt."""
    for path, node in _nodes(data[section], (section,)):
        if isinstance(node, str) and not _free(path):
            _set(data, path, f"{node}_typo")
            return path
    pytest.skip(f"{section} has no names")


MUTATIONS: dict[str, Callable[[dict, str], Path_]] = {
    "unknown_key": unknown_key, "wrong_type_section": wrong_type_section,
    "wrong_type_leaf": wrong_type_leaf, "unknown_name": unknown_name,
}


def _sections(task: Path) -> list[str]:
    data, _ = load_yaml_file(task)
    return list(data)


CASES = [(task, section, kind) for task in TASKS for section in _sections(task)
         for kind in MUTATIONS]


def _absolute_robot(data: dict, task: Path) -> None:
    robot = data.get("robot")
    if isinstance(robot, str):
        data["robot"] = str((task.parent / robot).resolve())


@pytest.mark.parametrize(("task", "section", "kind"), CASES,
                         ids=[f"{t.stem}-{s}-{k}" for t, s, k in CASES])
def test_task_fuzz_is_refused_in_one_line(task: Path, section: str, kind: str,
                                          tmp_path: Path) -> None:
    data, _ = load_yaml_file(task)
    _absolute_robot(data, task)
    path = MUTATIONS[kind](data, section)
    if section != "robot":
        _absolute_robot(data, task)
    bad = tmp_path / "task.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    before = listing(tmp_path)
    run = invoke("validate", str(bad))
    # The field named is the mutated one or the mapping that holds it.
    text = refused(run, bad, _field(path[:1]), line=True)
    assert listing(tmp_path) == before
    assert _field(path[:2]) in text or _field(path[:1]) in text


def test_every_section_and_class_is_generated() -> None:
    sections = {s for _, s, _ in CASES}
    assert {"inflate", "backend", "solver", "equalities", "inequalities", "cost",
            "basis", "duration", "targets", "joints", "support", "robot"} <= sections
    assert len(TASKS) >= 4 and len(CASES) >= len(TASKS) * 10 * len(MUTATIONS)


# ------------------------------------------------------------------ robot-file fuzz classes


def _robot_sections(robot: Path) -> list[str]:
    data, _ = load_yaml_file(robot, "robot file")
    return list(data)


ROBOT_CASES = [(robot, section, kind) for robot in ROBOTS for section in _robot_sections(robot)
               for kind in MUTATIONS]


def _absolute_urdf(data: dict, robot: Path) -> None:
    if isinstance(data.get("urdf"), str):
        data["urdf"] = str((robot.parent / data["urdf"]).resolve())


@pytest.mark.parametrize("robot", ROBOTS, ids=[r.stem for r in ROBOTS])
def test_validate_recognises_a_robot_file(robot: Path) -> None:
    run = invoke("validate", str(robot))
    assert run.exit_code == 0, run.stderr
    assert run.stdout.startswith(f"{robot}: ok — robot "), run.stdout


@pytest.mark.parametrize(("robot", "section", "kind"), ROBOT_CASES,
                         ids=[f"{r.stem}-{s}-{k}" for r, s, k in ROBOT_CASES])
def test_robot_fuzz_is_refused_in_one_line(robot: Path, section: str, kind: str,
                                           tmp_path: Path) -> None:
    data, _ = load_yaml_file(robot, "robot file")
    if section != "urdf":
        _absolute_urdf(data, robot)
    path = MUTATIONS[kind](data, section)
    bad = tmp_path / "robot.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    before = listing(tmp_path)
    run = invoke("validate", str(bad))
    # Names checked against the URDF by pinocchio carry the field but not the line.
    text = refused(run, bad, _field(path[:1]))
    assert listing(tmp_path) == before
    assert _field(path[:2]) in text or _field(path[:1]) in text
