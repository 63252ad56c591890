"""Hostile input through the command line: every case ends with exit 2 (130 for SIGINT), one
line on stderr that names the file and the field, no traceback, and nothing written.

The task-file classes (unknown keys, wrong types, unknown names) are generated over every
bundled task in ``tasks/`` and every section each task has, from the parsed file rather than
from hand-written edits, so a new task or section is covered without touching this file.
Result files are tampered field by field from the plan of the kick (``kick_plan``).
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import casadi as ca
import pytest
import yaml
from conftest import KICK, URDF
from typer.testing import CliRunner

from motionspec import cache
from motionspec.cli import app
from motionspec.errors import SolveError
from motionspec.sip import kernels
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



# ------------------------------------------------------------------ result files


def _portable(doc: dict[str, Any]) -> dict[str, Any]:
    """The kick's plan with its paths absolute, so that a copy anywhere still names them."""
    doc = copy.deepcopy(doc)
    doc["robot"]["urdf"] = str(URDF)
    doc["task"]["file"] = str(KICK)
    return doc


def _box(plan: dict[str, Any]) -> dict[str, Any]:
    """A box document around the plan (schema-valid, self-consistent; not a certified box:
    every case below must be refused at reading, before any certificate is replayed)."""
    doc = _portable(plan)
    doc["kind"] = "box"
    traj, dec = doc["trajectory"], doc["decision"]
    n_free, joint = dec["n_free"], traj["joints"][3]
    i = 1 + 3 * n_free + 2  # free coefficient 2 of joint 3: control point 2 + len(start_zero)
    c = 2 + len(dec["start_zero"])
    value = dec["x"][i]
    doc["box"] = {"parameters": [{"joint": joint, "index": c, "lower": value - 0.01,
                                  "upper": value + 0.01, "tie": 0}]}
    doc["inflate"] = {"delta": 0.1, "parameters": [
        {"label": f"{joint}[2]", "x_index": i, "optimal": value, "lower": value - 0.01,
         "upper": value + 0.01}], "certificate": {"status": "certified"}}
    return doc


def _del(*path: Key) -> Callable[[dict], None]:
    return lambda d: _get(d, path[:-1]).pop(path[-1])


def _put(value: Any, *path: Key) -> Callable[[dict], None]:
    return lambda d: _set(d, path, value)


def _first_joint_range(family: str) -> Callable[[dict], None]:
    def tamper(d: dict) -> None:
        table = d["limits"][family]
        table[next(iter(table))] = [1.0, -1.0]
    return tamper


# name -> (tamper, the field the message must name)
PLAN_TAMPERS: dict[str, tuple[Callable[[dict], None], str]] = {
    "n_free huge": (_put(10**12, "decision", "n_free"), "decision.n_free"),
    "n_free off by one": (lambda d: d["decision"].update(n_free=d["decision"]["n_free"] + 1),
                          "decision.n_free"),
    "n_free a string": (_put("5", "decision", "n_free"), "decision.n_free"),
    "x missing": (_del("decision", "x"), "decision.x"),
    "x short": (lambda d: d["decision"]["x"].pop(), "decision.x"),
    "x a string entry": (lambda d: d["decision"]["x"].__setitem__(3, "a"), "decision.x[3]"),
    "x[0] not T": (lambda d: d["decision"]["x"].__setitem__(0, 0.5), "decision.x"),
    "start_zero not 1..a": (_put([2], "decision", "start_zero"), "decision.start_zero"),
    "duration 1e300": (_put(1e300, "trajectory", "duration"), "trajectory.duration"),
    "duration negative": (_put(-1.0, "trajectory", "duration"), "trajectory.duration"),
    "degree 0": (_put(0, "trajectory", "degree"), "trajectory.degree"),
    "knots reversed": (lambda d: d["trajectory"]["knots"].reverse(), "trajectory.knots"),
    "knots not clamped": (lambda d: d["trajectory"]["knots"].__setitem__(0, 0.01),
                          "trajectory.knots"),
    "ragged control points": (lambda d: d["trajectory"]["control_points"][0].pop(),
                              "trajectory.control_points[0]"),
    "a row too many": (lambda d: d["trajectory"]["control_points"].append(
        d["trajectory"]["control_points"][0]), "trajectory.control_points"),
    "control point off the decision": (
        lambda d: d["trajectory"]["control_points"][1].__setitem__(4, 0.25),
        "trajectory.control_points[1][4]"),
    "joints twice": (lambda d: d["trajectory"]["joints"].__setitem__(
        1, d["trajectory"]["joints"][0]), "trajectory.joints"),
    "position range upside down": (_first_joint_range("position"), "limits.position"),
    "torque limits missing": (_del("limits", "torque"), "limits.torque"),
    "zmp range empty": (_put([0.1, -0.1], "limits", "zmp", "x"), "limits.zmp.x"),
    "locked a string": (lambda d: d["robot"]["locked"].__setitem__(
        next(iter(d["robot"]["locked"])), "x"), "robot.locked"),
    "box kind without box": (_put("box", "kind"), "box"),
    "margin instant a string": (_put("x", "margins", "grid", "zmp", "s"),
                                "margins.grid.zmp.s"),
    "unknown format": (_put("motionspec.result/0", "format"), "format"),
    "task sha256 garbage": (_put("xyz", "task", "sha256"), "task.sha256"),
}
BOX_TAMPERS: dict[str, tuple[Callable[[dict], None], str]] = {
    "box missing": (_del("box"), "box"),
    "box index past the control points": (_put(99, "box", "parameters", 0, "index"),
                                          "box.parameters[0].index"),
    "box joint unknown": (_put("NOPE", "box", "parameters", 0, "joint"),
                          "box.parameters[0].joint"),
    "box bounds upside down": (lambda d: d["box"]["parameters"][0].update(lower=1.0,
                                                                          upper=-1.0),
                               "box.parameters[0]"),
    "box parameters empty": (_put([], "box", "parameters"), "box.parameters"),
    "box parameter unknown key": (_put(1, "box", "parameters", 0, "bogus"),
                                  "box.parameters[0]"),
    "delta negative": (_put(-1.0, "inflate", "delta"), "inflate.delta"),
    "delta a string": (_put("big", "inflate", "delta"), "inflate.delta"),
    "delta missing": (_del("inflate", "delta"), "inflate.delta"),
    "x_index outside X": (_put(999, "inflate", "parameters", 0, "x_index"),
                          "inflate.parameters[0].x_index"),
    "label missing": (_del("inflate", "parameters", 0, "label"),
                      "inflate.parameters[0].label"),
    "optimal outside its bounds": (_put(5.0, "inflate", "parameters", 0, "optimal"),
                                   "inflate.parameters[0]"),
    "parameter listed twice": (lambda d: d["inflate"]["parameters"].append(
        dict(d["inflate"]["parameters"][0])), "inflate.parameters[1].x_index"),
    "inflate parameters empty": (_put([], "inflate", "parameters"), "inflate.parameters"),
    "inflate a list": (_put([], "inflate"), "inflate"),
}
# What the show command reads of the certificate and the task terms (open in the schema).
SHOW_TAMPERS: dict[str, tuple[Callable[[dict], None], str]] = {
    "families a list": (_put([], "certificate", "families"), "certificate.families"),
    "family bound a string": (lambda d: d["certificate"]["families"].__setitem__("zmp", "x"),
                              "certificate.families.zmp"),
    "constraint bound missing": (_del("certificate", "constraints", 0, "max_upper_bound"),
                                 "certificate.constraints[0]"),
    "partition a number": (_put(3, "certificate", "partition"), "certificate.partition"),
    "contact instant a string": (_put("half", "task", "spec", "equalities", 1, "at"),
                                 "task.spec.equalities[1].at"),
    "equality value a list": (_put({"x": [1]}, "task", "spec", "equalities", 1, "value"),
                              "task.spec.equalities[1].value.x"),
}


def _commands(file: Path, out: Path, kind: str) -> list[list[str]]:
    """Every command that reads a result of ``kind``, writing (if at all) under ``out``."""
    runs = [["export", str(file), "-o", str(out / "traj.csv")],
            ["verify", str(file)],
            ["show", str(file), "-o", str(out / "figs"), "--html", str(out / "r.html")]]
    if kind == "plan":
        runs.append(["inflate", str(file), "-o", str(out / "box.json")])
    else:
        runs += [["replan", str(file), "--set", "ball.x=1cm", "-o", str(out / "re.json")],
                 ["reach", str(file), "-o", str(out / "reach.json"), "--samples", "2"]]
    return runs


def _refused_result(run: Any, file: Path, field: str) -> None:
    # verify announces its work before reading the file: that line is progress, not error.
    stderr = "\n".join(x for x in run.stderr.splitlines() if not x.endswith("..."))
    run = type("Run", (), {"exit_code": run.exit_code, "stderr": stderr + "\n",
                           "stdout": run.stdout, "exception": run.exception})()
    refused(run, file, field)


def _check_tamper(doc: dict, tamper: Callable[[dict], None], field: str, kind: str,
                  tmp_path: Path, commands: list[str] | None = None) -> None:
    tamper(doc)
    file = tmp_path / f"{kind}.json"
    file.write_text(json.dumps(doc), encoding="utf-8")
    out = tmp_path / "out"
    before = listing(tmp_path)
    for args in _commands(file, out, kind):
        if commands is not None and args[0] not in commands:
            continue
        _refused_result(invoke(*args), file, field)
        assert listing(tmp_path) == before, args


@pytest.mark.parametrize("name", list(PLAN_TAMPERS))
def test_tampered_plan_is_refused_by_every_command(kick_plan, tmp_path, name) -> None:
    tamper, field = PLAN_TAMPERS[name]
    _check_tamper(_portable(kick_plan.doc), tamper, field, "plan", tmp_path)


@pytest.mark.parametrize("name", list(BOX_TAMPERS))
def test_tampered_box_is_refused_by_every_command(kick_plan, tmp_path, name) -> None:
    tamper, field = BOX_TAMPERS[name]
    _check_tamper(_box(kick_plan.doc), tamper, field, "box", tmp_path)


@pytest.mark.parametrize("name", list(SHOW_TAMPERS))
def test_tampered_fields_show_reads_are_refused(kick_plan, tmp_path, name) -> None:
    tamper, field = SHOW_TAMPERS[name]
    _check_tamper(_portable(kick_plan.doc), tamper, field, "plan", tmp_path, ["show"])


def test_a_box_target_the_task_lacks_is_refused_by_replanning(kick_plan, tmp_path) -> None:
    """Re-planning starts from the targets the box's plan was solved for: one the task does
    not define is refused in one line, before any solve."""
    _check_tamper(_box(kick_plan.doc), _put(0.01, "task", "targets", "ball.z"),
                  "task.targets.ball.z", "box", tmp_path, ["replan", "reach"])


def test_the_untampered_documents_are_accepted(kick_plan) -> None:
    """The tampers above are what makes each file bad: the originals pass every check."""
    from motionspec.result import validate_document
    from motionspec.result_checks import check_document
    from motionspec.show.checks import check_result

    for doc in (_portable(kick_plan.doc), _box(kick_plan.doc)):
        validate_document(doc, "doc")
        check_document(doc, "doc")
        check_result(doc, Path("doc"))


def test_a_bad_reach_file_is_refused_before_drawing(kick_plan, tmp_path) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(_portable(kick_plan.doc)), encoding="utf-8")
    reach = tmp_path / "reach.json"
    doc = {"format": "motionspec.reach/1", "outputs": ["ball.x", "ball.height"],
           "image": {"samples": [[0.01, 0.03], [0.01]], "enclosure_hull": None}}
    for bad, field in ((doc, "image.samples[1]"),
                       ({**doc, "outputs": ["ball.x"]}, "outputs"),
                       ({**doc, "image": {"enclosure_hull": {"lower": [0]}}},
                        "image.enclosure_hull")):
        reach.write_text(json.dumps(bad), encoding="utf-8")
        before = listing(tmp_path)
        run = invoke("show", str(plan), "-o", str(tmp_path / "figs"), "--reach", str(reach))
        refused(run, reach, field)
        assert listing(tmp_path) == before
    reach.write_text('{"format": "motionspec.reach/1", "outputs": ["a", "b"], "x": NaN}',
                     encoding="utf-8")
    refused(invoke("show", str(plan), "-o", str(tmp_path / "figs"), "--reach", str(reach)),
            reach, "not a valid reach file")


# ------------------------------------------------------------------ show writes


def test_show_refuses_an_output_folder_inside_a_file(kick_plan, tmp_path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    before = listing(tmp_path)
    for out in (blocker, blocker / "figs"):
        refused(invoke("show", str(kick_plan.path), "-o", str(out)), out, "-o")
        assert listing(tmp_path) == before


def test_show_writes_all_figures_or_none(kick_plan, tmp_path) -> None:
    """A target that cannot be replaced (a folder named like a figure) fails the command
    before any figure lands: no temporary file, no partial set, no new folder."""
    figs = tmp_path / "figs"
    (figs / "zmp.svg").mkdir(parents=True)
    before = listing(tmp_path)
    run = invoke("show", str(kick_plan.path), "-o", str(figs), "--html",
                 str(tmp_path / "new" / "report.html"))
    refused(run, figs / "zmp.svg", "not a regular file")
    assert listing(tmp_path) == before
    assert sorted(p.name for p in figs.iterdir()) == ["zmp.svg"]
    assert not (tmp_path / "new").exists()


def test_atomic_write_files_leaves_nothing_on_failure(tmp_path, monkeypatch) -> None:
    """A write that fails halfway (disk full on the third file) leaves the folder as it was:
    the first files are not renamed into place, their temporary files are removed."""
    from motionspec import result

    (tmp_path / "a.png").write_bytes(b"old")
    before = listing(tmp_path)
    real = os.fsync
    calls = []

    def full_disk(fd: int) -> None:
        calls.append(fd)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        real(fd)

    monkeypatch.setattr(result.os, "fsync", full_disk)
    files = {tmp_path / name: b"new" for name in ("a.png", "b.png", "c.png", "d.png")}
    with pytest.raises(result.SpecError, match="No space left"):
        result.atomic_write_files(files, "figure")
    assert len(calls) == 3
    assert listing(tmp_path) == before


# ------------------------------------------------------------------ kernel cache


def _tiny() -> ca.Function:
    z = ca.SX.sym("z", 4)
    return ca.Function("f", [z], [ca.vertcat(ca.sin(z[0]) * z[1], z[2] ** 2), z[3] ** 2 + z[0]])


def _cache(monkeypatch, folder: Path) -> None:
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(folder))


needs_cc = pytest.mark.skipif(cache.compiler() is None, reason="no C compiler")


def _library(folder: Path) -> Path:
    (lib,) = folder.glob("kernels_*.so")
    return lib


def _works(k: kernels.Kernels) -> None:
    z = [0.3, 2.0, 1.5, -1.0]
    values, cost = k.value(z)
    assert float(values[0]) == pytest.approx(math.sin(0.3) * 2.0)
    assert float(cost) == pytest.approx(1.3)
    assert float(k.grad(z)[3]) == pytest.approx(-2.0)
    assert float(k.jac(z)[1, 2]) == pytest.approx(3.0)


_BUILD = """
from motionspec.sip.kernels import build_kernels
import casadi as ca
z = ca.SX.sym("z", 4)
f = ca.Function("f", [z], [ca.vertcat(ca.sin(z[0]) * z[1], z[2] ** 2), z[3] ** 2 + z[0]])
k = build_kernels(f)
print(k.compiled, k.cached, float(k.value([0.3, 2.0, 1.5, -1.0])[0][0]))
"""


def _build_elsewhere(cache: Path) -> tuple[bool, bool]:
    """(compiled, cached) of a build in a fresh process: a process that has a library
    loaded keeps its mapping (and dlopen would hand the same one back), so damage done to
    the file must meet a process that has not loaded it yet, as a later run would."""
    run = subprocess.run([sys.executable, "-c", _BUILD], capture_output=True, text=True,
                         env=dict(os.environ, MOTIONSPEC_CACHE=str(cache)), timeout=300,
                         check=False)
    assert run.returncode == 0, run.stderr  # a SIGBUS would be -7 here
    compiled, cached, value = run.stdout.split()
    assert float(value) == pytest.approx(math.sin(0.3) * 2.0)
    return compiled == "True", cached == "True"


@needs_cc
@pytest.mark.parametrize("damage", ["truncated", "empty", "digest missing",
                                    "digest of another file"])
def test_a_damaged_library_is_rebuilt_not_loaded(tmp_path, damage) -> None:
    assert _build_elsewhere(tmp_path) == (True, False)
    lib = _library(tmp_path)
    digest = cache.signature_file(lib)
    assert digest.read_text().split()[0] == str(lib.stat().st_size)
    good = lib.read_bytes()
    if damage == "truncated":
        lib.write_bytes(good[:len(good) // 3])  # dlopen of this SIGBUSes on the first call
    elif damage == "empty":
        lib.write_bytes(b"")
    elif damage == "digest missing":
        digest.unlink()
    else:
        digest.write_text(f"{len(good)} {'0' * 64}\n")
    assert _build_elsewhere(tmp_path) == (True, False)
    assert cache.intact(lib)
    assert _build_elsewhere(tmp_path) == (True, True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [lib.name, digest.name]


@needs_cc
@pytest.mark.parametrize("where", ["a file", "inside a file", "library is a folder"])
def test_an_unusable_cache_warns_once_and_runs_interpreted(monkeypatch, tmp_path,
                                                           where) -> None:
    blocker = tmp_path / "cache"
    if where == "library is a folder":
        _cache(monkeypatch, blocker)
        kernels.build_kernels(_tiny())
        lib = _library(blocker)
        lib.unlink()
        lib.mkdir()
    else:
        blocker.write_text("not a folder", encoding="utf-8")
        _cache(monkeypatch, blocker if where == "a file" else blocker / "sub")
    before = listing(tmp_path)
    start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        k = kernels.build_kernels(_tiny())
    assert not k.compiled
    _works(k)
    assert [w.category for w in caught] == [cache.CacheWarning]
    assert "\n" not in str(caught[0].message) and "MOTIONSPEC_CACHE" in str(caught[0].message)
    assert listing(tmp_path) == before
    assert time.perf_counter() - start < 30  # no compilation was attempted
    if where == "a file":
        with pytest.raises(SolveError, match="cannot be written"):
            kernels.build_kernels(_tiny(), "always")


@needs_cc
def test_concurrent_first_runs_share_the_cache_safely(tmp_path) -> None:
    env = dict(os.environ, MOTIONSPEC_CACHE=str(tmp_path))
    procs = [subprocess.Popen([sys.executable, "-c", _BUILD], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(4)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err
        compiled, _, value = out.split()
        assert compiled == "True" and float(value) == pytest.approx(math.sin(0.3) * 2.0)
    lib = _library(tmp_path)
    assert cache.intact(lib)
    assert sorted(p.name for p in tmp_path.iterdir()) == [lib.name,
                                                          cache.signature_file(lib).name]


def test_plan_with_an_unwritable_cache_warns_in_one_line(tmp_path) -> None:
    blocker = tmp_path / "cache"
    blocker.write_text("not a folder", encoding="utf-8")
    out = tmp_path / "plan.json"
    env = dict(os.environ, MOTIONSPEC_CACHE=str(blocker))
    run = subprocess.run([sys.executable, "-m", "motionspec", "plan", str(KICK), "-o",
                          str(out), "-q"], env=env, capture_output=True, text=True,
                         timeout=600, check=False)
    assert run.returncode == 0, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: kernel cache "), run.stderr
    assert json.loads(out.read_text(encoding="utf-8"))["solver"]["compiled"] is False


# ------------------------------------------------------------------ SIGINT


def test_sigint_during_ipopt_exits_130_and_writes_nothing(tmp_path) -> None:
    out = tmp_path / "plan.json"
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "FORCE_COLOR")}
    # A shell without job control starts background jobs with SIGINT ignored, and the child
    # would inherit that: give it the disposition of a program run from a terminal.
    proc = subprocess.Popen([sys.executable, "-m", "motionspec", "plan", str(KICK), "-o",
                             str(out)], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.stderr is not None
    seen = []
    for line in proc.stderr:  # progress lines; the solve starts after "solving with IPOPT"
        seen.append(line)
        if line.startswith("solving with IPOPT"):
            break
    else:
        proc.wait(timeout=60)
        pytest.fail(f"the plan never reached IPOPT: {''.join(seen)}")
    time.sleep(0.3)  # inside the solve: the kick's takes seconds
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=120)
    assert proc.returncode == 130, "".join(seen) + rest
    assert "Traceback" not in rest and "stopped with" not in rest
    assert listing(tmp_path) == {}


def test_plan_refuses_an_unknown_backend_option(tmp_path) -> None:
    out = tmp_path / "plan.json"
    refused(invoke("plan", str(KICK), "--backend", "taylr", "-o", str(out)), "--backend",
            "unknown backend 'taylr'")
    assert listing(tmp_path) == {}


# ------------------------------------------------------------------ inflate: and limits


def _first_item(d: dict) -> dict:
    return d["inflate"]["parameters"][0]


def _planned_joint_item(d: dict) -> dict:
    """The first parameters item that names joints (not {duration: true})."""
    return next(p for p in d["inflate"]["parameters"] if "joints" in p)


def _n_free(d: dict) -> int:
    return d.get("basis", {}).get("coefficients", 5)


INFLATE_CASES: dict[str, tuple[Callable[[dict], None], str, str]] = {
    "misspelt item key": (lambda d: _first_item(d).__setitem__("indexx", 2),
                          "inflate.parameters[0].indexx", "unknown key"),
    "unknown joint": (lambda d: _planned_joint_item(d)["joints"].append("NO_SUCH_joint"),
                      "inflate.parameters", "'NO_SUCH_joint' is not a planned joint"),
    "index past the coefficients": (
        lambda d: _planned_joint_item(d).__setitem__("index", _n_free(d)),
        "inflate.parameters", "past the"),
    "index a string": (lambda d: _planned_joint_item(d).__setitem__("index", "2"),
                       "inflate.parameters", "expected"),
    "joints missing": (lambda d: _planned_joint_item(d).pop("joints"),
                       "inflate.parameters", "missing required key 'joints'"),
    "parameter listed twice": (lambda d: d["inflate"]["parameters"].append(
        copy.deepcopy(_planned_joint_item(d))), "inflate.parameters[", "already listed"),
    "weights misspelt": (_put("distanse", "inflate", "weights"), "inflate.weights",
                         "did you mean 'distance'"),
    "explicit weights of the wrong length": (_put({"values": [1.0]}, "inflate", "weights"),
                                             "inflate.weights.values", "values for"),
    "unknown backend": (_put("taylr", "inflate", "backend"), "inflate.backend",
                        "did you mean 'taylor'"),
    "a backend that cannot certify": (_put("grid", "inflate", "backend"), "inflate.backend",
                                      "cannot certify"),
    "tolerance a string": (_put("small", "inflate", "tolerance"), "inflate.tolerance",
                           "expected a number"),
    "max_pieces zero": (_put(0, "inflate", "max_pieces"), "inflate.max_pieces", "minimum"),
    "unknown backend.name": (_put("taylr", "backend", "name"), "backend.name",
                             "did you mean 'taylor'"),
}
INFLATE_TASKS = [t for t in TASKS if "inflate" in _sections(t)]


@pytest.mark.parametrize("task", INFLATE_TASKS, ids=[t.stem for t in INFLATE_TASKS])
@pytest.mark.parametrize("name", list(INFLATE_CASES))
def test_validate_checks_the_inflate_section(task, name, tmp_path) -> None:
    tamper, field, problem = INFLATE_CASES[name]
    data, _ = load_yaml_file(task)
    _absolute_robot(data, task)
    tamper(data)
    bad = tmp_path / "task.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    before = listing(tmp_path)
    for command in (["validate", str(bad)], ["plan", str(bad), "-o", str(tmp_path / "p.json")]):
        text = refused(invoke(*command), bad, field, line=True)
        assert problem in text, text
        assert listing(tmp_path) == before


@pytest.mark.parametrize("task", TASKS, ids=[t.stem for t in TASKS])
@pytest.mark.parametrize(("term", "value"), [("joint_torque", "-2 N m"),
                                             ("joint_velocity", 0)])
def test_a_limit_magnitude_must_be_positive(task, term, value, tmp_path) -> None:
    from motionspec.spec import load_task

    joint = load_task(task).joints[0]
    data, _ = load_yaml_file(task)
    _absolute_robot(data, task)
    data["inequalities"].append({"type": term, "limits": {joint: value}})
    bad = tmp_path / "task.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    k = len(data["inequalities"]) - 1
    text = refused(invoke("validate", str(bad)), bad, f"inequalities[{k}].limits.{joint}",
                   line=True)
    assert "is not above 0" in text


# ------------------------------------------------------------------ issue 22.7


def _robot_copy(folder: Path) -> tuple[Path, Path]:
    """The HOAP-3 robot file and URDF copied into ``folder``, and a kick task using them."""
    import shutil

    from conftest import ROBOT_FILE, task_copy

    robot = folder / "hoap3.yaml"
    shutil.copy(ROBOT_FILE, robot)
    shutil.copy(URDF, folder / URDF.name)
    task = task_copy(folder, f"robot: {ROBOT_FILE.as_posix()}", f"robot: {robot.as_posix()}")
    return task, robot


def test_an_output_may_not_name_an_input(kick_plan, kick_box, tmp_path) -> None:
    import shutil

    task, robot = _robot_copy(tmp_path)
    plan = tmp_path / "plan.json"
    shutil.copy(kick_plan.path, plan)
    box = tmp_path / "box.json"
    shutil.copy(kick_box, box)
    atlas = tmp_path / "atlas"
    (atlas / "boxes").mkdir(parents=True)
    (atlas / "boxes" / "x.box.json").write_text("{}", encoding="utf-8")
    atlas_task = atlas / "boxes" / "task.yaml"  # where the atlas writes its boxes
    atlas_task.write_bytes(task.read_bytes())
    cases = [(["plan", str(task), "-o", str(task)], task),
             (["plan", str(task), "-o", str(robot)], robot),
             (["plan", str(task), "-o", str(tmp_path / URDF.name)], tmp_path / URDF.name),
             (["inflate", str(plan), "-o", str(plan)], plan),
             (["export", str(plan), "-o", str(plan)], plan),
             (["replan", str(box), "--set", "ball.x=1cm", "-o", str(box)], box),
             (["reach", str(box), "-o", str(box)], box),
             (["replan", str(atlas), "-o", str(atlas / "boxes" / "x.box.json")],
              atlas / "boxes" / "x.box.json"),
             (["show", str(plan), "--html", str(plan)], plan),
             (["atlas", str(atlas_task), "--range", "ball.x=1cm..2cm", "-o", str(atlas)],
              atlas)]
    before = listing(tmp_path)
    for args, named in cases:
        run = invoke(*args)
        text = refused(run, named, "-o" if "--html" not in args else "--html")
        assert "input" in text, text
        assert listing(tmp_path) == before, args


def test_no_casadi_warning_reaches_the_terminal(kick_box, tmp_path) -> None:
    out = tmp_path / "re.json"
    run = invoke("replan", str(kick_box), "--set", "ball.x=1e308", "-o", str(out))
    assert run.exit_code == 3, run.stderr
    assert "CasADi" not in run.stderr + run.stdout and "WARNING" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1 and not out.exists()


def test_the_casadi_filter_keeps_every_other_line() -> None:
    import io

    from motionspec.cli.terminal import _WithoutCasadi

    sink = io.StringIO()
    stream = _WithoutCasadi(sink)
    stream.write("warning: kept\nCasADi - 2026-12-21 WARNING(\"f: NaN detected\") [x]\n")
    stream.write("Cas")  # a line that only starts like CasADi's
    stream.write("e closed\nerror: la")
    stream.write("st\n")
    stream.finish()
    assert sink.getvalue() == "warning: kept\nCase closed\nerror: last\n"


def _interrupt_in(monkeypatch, module: Any, name: str) -> None:
    """``module.name`` receives a SIGINT while it runs, and swallows the KeyboardInterrupt
    as a CasADi solver does with one raised in its callbacks: the command must still exit
    130 and write nothing."""
    original = getattr(module, name)

    def interrupted(*args: Any, **kwargs: Any) -> Any:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here
        except KeyboardInterrupt:
            pass
        return original(*args, **kwargs)

    monkeypatch.setattr(module, name, interrupted)


def test_sigint_during_replan_closest_exits_130(kick_box, tmp_path, monkeypatch) -> None:
    from motionspec.replan import Replanner

    _interrupt_in(monkeypatch, Replanner, "closest")
    out = tmp_path / "re.json"
    run = invoke("replan", str(kick_box), "--set", "ball.x=1.2cm", "--closest", "-o", str(out))
    assert run.exit_code == 130, (run.stdout, run.stderr)
    assert "Traceback" not in run.stderr and listing(tmp_path) == {}


def test_sigint_during_reach_exits_130(kick_box, tmp_path, monkeypatch) -> None:
    import motionspec.reach as reach_module

    _interrupt_in(monkeypatch, reach_module, "reach")
    out = tmp_path / "reach.json"
    run = invoke("reach", str(kick_box), "-o", str(out), "--samples", "20",
                 "--replan-samples", "2", "--splits", "2")
    assert run.exit_code == 130, (run.stdout, run.stderr)
    assert "Traceback" not in run.stderr and listing(tmp_path) == {}


HUGE = {
    "frame xyz": lambda d: d.setdefault("frames", []).append(
        {"name": "TOE", "parent": "R_SOLE", "xyz": [1e30, 0.0, 0.0]}),
    "frame rpy": lambda d: d.setdefault("frames", []).append(
        {"name": "TOE", "parent": "R_SOLE", "xyz": [0.0, 0.0, 0.0], "rpy": [0.0, -1e30, 0.0]}),
    "sole": lambda d: d["feet"]["right"].update(x=[-0.05, 1e30]),
    "posture": lambda d: d["posture"].update(WAIST_CHEST_joint=1e30),
    "torque limit": lambda d: d.setdefault("limits", {}).setdefault("torque", {}).update(
        WAIST_CHEST_joint=1e30),
    "position limit": lambda d: d.setdefault("limits", {}).setdefault("position", {}).update(
        WAIST_CHEST_joint=[-1e30, 1.0]),
}


@pytest.mark.parametrize("name", list(HUGE))
def test_a_robot_file_magnitude_out_of_range_is_refused(name, tmp_path) -> None:
    from conftest import ROBOT_FILE

    data, _ = load_yaml_file(ROBOT_FILE, "robot file")
    _absolute_urdf(data, ROBOT_FILE)
    HUGE[name](data)
    bad = tmp_path / "robot.yaml"
    bad.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    before = listing(tmp_path)
    text = refused(invoke("validate", str(bad)), bad, "", line=True)
    assert re.search(r"\w+(\.\w+|\[\d\])+: -?1e\+30 is (above|below) the (maximum|minimum) "
                     r"-?1000", text), text
    assert listing(tmp_path) == before
