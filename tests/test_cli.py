"""The command line: validate, plan, export, bad input and failed solves.

In process through typer's ``CliRunner`` (fast: malformed files are refused before any
solve), plus a few real subprocesses for ``python -m motionspec`` and the ``motionspec``
script. The kick itself is planned once per session by the ``kick_plan`` fixture.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import KICK, ROBOT_FILE, URDF, fifo_watchdog, joint_state, task_copy
from test_dynamics import reference
from typer.testing import CliRunner

from motionspec.cli import app, main
from motionspec.result import write_json
from motionspec.sip.ipopt import STATUS, SUCCESS

ROOT = Path(__file__).resolve().parents[1]
BALL_FRAME = "frame: L_SOLE, at: 0.5,\n     value: {x: ball.x"  # the ball-contact equality


def invoke(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


def one_line(text: str) -> str:
    lines = text.splitlines()
    assert len(lines) == 1, f"expected one line, got {len(lines)}:\n{text}"
    return lines[0]


# ------------------------------------------------------------------------------ validate


def test_validate_the_kick() -> None:
    run = invoke("validate", str(KICK))
    assert run.exit_code == 0, run.stderr
    line = one_line(run.stdout)
    task = yaml.safe_load(KICK.read_text(encoding="utf-8"))
    robot = yaml.safe_load(ROBOT_FILE.read_text(encoding="utf-8"))
    n_joints = len(robot["groups"]["right_leg"]) + len(robot["groups"]["left_leg"])
    n_x = 1 + n_joints * task["basis"]["coefficients"]
    assert line.startswith(f"{KICK}: ok")
    assert f"support {task['support']} ({robot['feet'][task['support']]['frame']})" in line
    assert f"{n_joints} planned joints" in line and f"{n_x} parameters" in line
    assert f"{len(task['equalities'])} equalities" in line
    # the task's own inequalities plus those ground: adds (floor_left, contact_wrench)
    assert f"{len(task['inequalities']) + 2} inequalities" in line
    assert run.stderr == ""


def test_validate_refuses_a_bad_task(tmp_path) -> None:
    path = task_copy(tmp_path, BALL_FRAME, BALL_FRAME.replace("L_SOLE", "L_SOLEX"))
    run = invoke("validate", str(path))
    assert run.exit_code == 2
    line = one_line(run.stderr)
    assert str(path) in line and "equalities[1].frame" in line and "L_SOLEX" in line


# ------------------------------------------------------------------------------ plan


def test_plan_writes_the_file_and_prints_the_summary(kick_plan) -> None:
    path, doc, result = kick_plan
    assert path.is_file()
    out = kick_plan.stdout.splitlines()
    st = doc["solver"]
    T = doc["trajectory"]["duration"]
    # One line each, never broken at the console width.
    assert out[0] == (f"hoap3_kick: {st['status']} ({st['ipopt_status']}) in {st['iterations']} "
                      f"iterations; cost {st['cost']:.6g}, T = {T:.4f} s")
    worst = max(abs(r) for e in doc["equalities"] for r in e["residual"])
    assert f"equalities: worst residual {worst:.2e}" in out
    assert out[-1] == f"certified: {doc['certified']}; wrote {path}"
    text = kick_plan.stdout
    assert f"margins on the {len(doc['backend']['samples'])}-point grid" in text
    assert f"margins on {doc['margins']['dense']['samples']} dense samples" in text
    for family in ("position", "velocity", "torque", "zmp"):
        for where in ("grid", "dense"):
            m = doc["margins"][where][family]
            row = [ln for ln in out if f" {family} " in ln and m["component"] in ln
                   and f"{m['worst_margin']:+.4g}" in ln]
            assert row, f"no {where} row for {family}"
    # Progress goes to stderr, and only there.
    assert "solving with IPOPT..." in kick_plan.stderr
    assert "error" not in kick_plan.stderr
    assert result.stats.iterations == st["iterations"]


@dataclass(frozen=True)
class Case:
    """A malformed task: how to make it, and the field and problem its message must name."""

    make: Callable[[Path], Path]
    field: str | None  # None: the whole file is refused (no field)
    problem: str
    mark: str | None = None  # the reported line is the one holding this text


def edit(*pairs: str) -> Callable[[Path], Path]:
    return lambda folder: task_copy(folder, *pairs)


def prepend(text: str) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = task_copy(folder)
        path.write_text(text + path.read_text(encoding="utf-8"), encoding="utf-8")
        return path
    return make


def raw(data: bytes) -> Callable[[Path], Path]:
    def make(folder: Path) -> Path:
        path = folder / "task.yaml"
        path.write_bytes(data)
        return path
    return make


def directory(folder: Path) -> Path:
    path = folder / "task.yaml"
    path.mkdir()
    return path


def fifo(folder: Path) -> Path:
    path = folder / "task.yaml"
    os.mkfifo(path)
    return path


BOMB = "lol1: &lol1 [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
    f"lol{i}: &lol{i} [{', '.join([f'*lol{i - 1}'] * 9)}]\n" for i in range(2, 10))
ROBOT_LINE = f"robot: {ROBOT_FILE.as_posix()}"

CASES: dict[str, Case] = {
    "bad YAML": Case(edit("name: hoap3_kick", "name: [hoap3_kick"), "name", "invalid YAML"),
    "unknown joint": Case(edit("joints: [legs]", "joints: [legs, NOPE_joint]"), "joints[1]",
                          "unknown joint or group 'NOPE_joint'", "NOPE_joint"),
    "unknown frame": Case(edit(BALL_FRAME, BALL_FRAME.replace("L_SOLE", "L_SOLEX")),
                          "equalities[1].frame", "unknown frame 'L_SOLEX'", "L_SOLEX"),
    "unknown constraint type": Case(edit("{type: zmp}", "{type: zmpp}"), "inequalities[3].type",
                                    "unknown inequality type 'zmpp'", "zmpp"),
    "wrong unit": Case(edit("x: 0.6 m/s", "x: 0.6 kg"), "equalities[2].value.x",
                       "'kg' is a mass unit, but a velocity is expected", "0.6 kg"),
    "angle for a time": Case(edit("initial: 1.0 s", "initial: 1.0 deg"), "duration.initial",
                             "but a time is expected", "1.0 deg"),
    "missing field": Case(edit("support: right\n", ""), "support",
                          "missing required key 'support'"),
    "negative duration": Case(edit("initial: 1.0 s", "initial: -1.0 s"), "duration.initial",
                              "must be > 0 s", "-1.0 s"),
    "basis too few coefficients": Case(edit("coefficients: 5", "coefficients: 1"),
                                       "basis.coefficients", "fewer than the 6",
                                       "coefficients: 1"),
    "wrong type": Case(edit("degree: 5", "degree: five"), "basis.degree",
                       "expected an integer", "degree: five"),
    "unknown key": Case(edit("points: 50", "points: 50, colour: red"), "backend.colour",
                        "unknown key 'colour'", "colour"),
    "NaN": Case(edit("ball.x: 1 cm", "ball.x: .nan"), "targets['ball.x']",
                "'.nan' is not a finite number", ".nan"),
    "duplicate key": Case(edit("support: right\n", "support: right\nsupport: left\n"),
                          "support", "duplicate key 'support'", "support: left"),
    "alias bomb": Case(prepend(BOMB), "lol1", "anchors and aliases", "lol1: &lol1"),
    "explicit tag": Case(edit("name: hoap3_kick", "name: !!python/object:os.system x"), "name",
                         "YAML tag", "!!python"),
    "unknown target": Case(edit("value: {x: ball.x", "value: {x: ball.y"),
                           "equalities[1].value.x", "unknown target 'ball.y'", "ball.y"),
    "inequality under equalities": Case(
        edit("\nequalities:\n", "\nequalities:\n  - {name: misplaced, type: joint_torque}\n"),
        "equalities[0].type", "'joint_torque' is an inequality term", "misplaced"),
    "instant out of range": Case(edit("at: 0.5,\n     value: {x: ball.x",
                                      "at: 1.5,\n     value: {x: ball.x"),
                                 "equalities[1].at", "above the maximum 1", "at: 1.5"),
    "unknown foot": Case(edit("support: right", "support: middle"), "support",
                         "'middle' is not a foot of robot 'hoap3'", "support: middle"),
    "missing robot file": Case(edit(ROBOT_LINE, "robot: no_such_robot.yaml"), "robot",
                               "not found", "no_such_robot"),
    "not UTF-8": Case(raw(KICK.read_text(encoding="utf-8").replace("kicks with the left",
                                                                   "kicks with the l\xe9ft")
                          .encode("latin-1")), None, "not UTF-8 text", "l\xe9ft"),
    "empty file": Case(raw(b""), None, "must be a mapping"),
    "directory path": Case(directory, None, "task file is a directory"),
    "FIFO": Case(fifo, None, "task file is a FIFO"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_malformed_task_is_refused(tmp_path, name) -> None:
    case = CASES[name]
    if name == "FIFO" and not hasattr(os, "mkfifo"):
        pytest.skip("needs os.mkfifo")
    task = case.make(tmp_path)
    out = tmp_path / "out" / "plan.json"
    before = sorted(p.name for p in tmp_path.iterdir())
    start = time.perf_counter()
    with fifo_watchdog(task) if name == "FIFO" else contextlib.nullcontext():
        run = invoke("plan", str(task), "-o", str(out))
    assert time.perf_counter() - start < 5.0, "bad input must be refused before any solve"
    assert run.exit_code == 2, (run.exit_code, run.stderr, run.exception)
    line = one_line(run.stderr)
    assert line.startswith(f"error: {task}"), line
    shown = re.escape(str(task))
    if case.field is not None:
        m = re.match(rf"error: {shown}:(\d+): {re.escape(case.field)}: ", line)
        assert m, f"file:line: {case.field}: expected in {line!r}"
    else:
        m = re.match(rf"error: {shown}(?::(\d+))?: ", line)
        assert m, line
    if case.mark is not None:  # the line named is the one holding the mistake
        text = task.read_bytes().decode("utf-8", errors="replace")
        mark = case.mark if case.mark in text else "\ufffd"
        marked = [i for i, ln in enumerate(text.splitlines(), 1) if mark in ln]
        assert m.group(1) is not None and marked == [int(m.group(1))], (marked, line)
    assert case.problem in line, line
    assert run.stdout == ""
    assert not out.exists() and not out.parent.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_at_least_fifteen_malformed_cases() -> None:
    assert len(CASES) >= 15


def _never_plan(monkeypatch) -> None:
    import motionspec.planning as plan_module

    def refuse(*_args: Any, **_kwargs: Any) -> None:
        raise AssertionError("the output path must be refused before planning")

    monkeypatch.setattr(plan_module, "plan", refuse)


def test_plan_output_naming_a_directory(tmp_path, monkeypatch) -> None:
    _never_plan(monkeypatch)
    run = invoke("plan", str(KICK), "-o", str(tmp_path))
    assert run.exit_code == 2, run.stderr
    line = one_line(run.stderr)
    assert str(tmp_path) in line and "-o names a directory" in line
    assert list(tmp_path.iterdir()) == []


def test_plan_output_inside_a_file(tmp_path, monkeypatch) -> None:
    _never_plan(monkeypatch)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder\n", encoding="utf-8")
    out = blocker / "sub" / "plan.json"
    run = invoke("plan", str(KICK), "-o", str(out))
    assert run.exit_code == 2, (run.stderr, run.exception)
    line = one_line(run.stderr)
    assert str(out) in line and "-o" in line and "not a directory" in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_infeasible_task_exits_1_with_the_solver_reason(tmp_path, monkeypatch) -> None:
    # The ball 2 m ahead of a robot whose legs are about 0.3 m long: no motion reaches it.
    task = task_copy(tmp_path, "ball.x: 1 cm", "ball.x: 2 m", "max_iter: 500", "max_iter: 60")
    import motionspec.sip.ipopt as ipopt

    seen: list[ipopt.SolveStats] = []
    original = ipopt.IpoptSolver.solve

    def spy(self, *args: Any, **kwargs: Any) -> Any:
        out = original(self, *args, **kwargs)
        seen.append(out[2])
        return out

    monkeypatch.setattr(ipopt.IpoptSolver, "solve", spy)
    out = tmp_path / "plan.json"
    run = invoke("plan", str(task), "-o", str(out), "--points", "2")
    assert run.exit_code == 1, (run.stderr, run.exception)
    assert len(seen) == 1
    stats = seen[0]
    assert stats.status not in SUCCESS and stats.ipopt_status in STATUS
    assert stats.iterations <= 60
    if stats.ipopt_status == "Maximum_Iterations_Exceeded":
        assert stats.iterations == 60
    errors = [ln for ln in run.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and run.stderr.splitlines()[-1] == errors[0], run.stderr
    assert errors[0].startswith(f"error: {task}: ")
    assert (f"IPOPT stopped with {stats.ipopt_status} after {stats.iterations} iterations"
            in errors[0])
    # Every other line is progress.
    assert all(ln.endswith("...") for ln in run.stderr.splitlines()[:-1])
    assert run.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["task.yaml"]


# ------------------------------------------------------------------------------ export


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(v) for v in row] for row in rows[1:]])


def _expected_rows(T: float, rate: float) -> int:
    """Instants k / rate within [0, T], counted one by one."""
    k = 0
    while (k + 1) / rate <= T:
        k += 1
    return k + 1


def test_export_csv(kick_plan, tmp_path) -> None:
    path, doc, _ = kick_plan
    rate = 250.0
    out = tmp_path / "traj.csv"
    run = invoke("export", str(path), "--rate", "250", "-o", str(out))
    assert run.exit_code == 0, (run.stderr, run.exception)
    joints = doc["trajectory"]["joints"]
    T = doc["trajectory"]["duration"]
    grid = math.floor(T * rate) + 1
    assert abs(T * rate - round(T * rate)) > 1e-6  # not the rounding edge case (see below)
    n = grid + 1  # the instants k / rate, then t = T itself
    assert one_line(run.stdout).startswith(f"wrote {out}: {n} rows at 250 Hz, 12 joints")
    header, table = _read_csv(out)
    assert header == ["t"] + [f"{kind}[{j}]" for kind in ("q", "qd", "qdd", "tau")
                              for j in joints]
    assert table.shape == (n, 1 + 4 * len(joints))
    t = table[:, 0]
    np.testing.assert_allclose(t[:-1], np.arange(grid) / rate, rtol=1e-9, atol=0)
    assert t[-1] == T
    q, qd, qdd = joint_state(doc, t / T)
    nj = len(joints)
    for k, ref in enumerate((q, qd, qdd)):
        np.testing.assert_allclose(table[:, 1 + k * nj: 1 + (k + 1) * nj], ref.T,
                                   rtol=1e-8, atol=1e-12)
    tau = table[:, 1 + 3 * nj:]
    for i in (0, n // 3, n // 2, n - 1):
        ref, _ = reference(URDF, doc["robot"]["support_frame"], joints, doc["robot"]["locked"],
                           q[:, i], qd[:, i], qdd[:, i])
        np.testing.assert_allclose(tau[i], ref, rtol=1e-8, atol=1e-8)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["traj.csv"]


@pytest.mark.parametrize("duration,rate", [
    (0.29, 100.0),  # 0.29 * 100 = 28.999999999999996, yet 29 / 100 == 0.29: 30 rows
    (0.45 - 5e-14, 1000.0),  # just below 0.45: 450 rows, the last at 0.449
    (0.5, 1000.0),
    (0.3, 7.0),
])
def test_export_rows_stay_within_the_duration(kick_plan, tmp_path, duration, rate) -> None:
    decision = kick_plan.doc["decision"]
    # x[0] is the duration too: a file where they differ is refused as inconsistent.
    doc = dict(kick_plan.doc, robot=dict(kick_plan.doc["robot"], urdf=str(URDF)),
               trajectory=dict(kick_plan.doc["trajectory"], duration=duration),
               decision=dict(decision, x=[duration, *decision["x"][1:]]))
    result = tmp_path / "plan.json"
    write_json(doc, result)
    out = tmp_path / "traj.csv"
    run = invoke("export", str(result), "--rate", repr(rate), "-o", str(out))
    assert run.exit_code == 0, (run.stderr, run.exception)
    _, table = _read_csv(out)
    n = _expected_rows(duration, rate)
    ends_on_grid = (n - 1) / rate == duration
    assert len(table) == n + (not ends_on_grid)  # t = T closes the table exactly
    assert table[-1, 0] == duration
    assert table[-2, 0] <= duration < table[-2, 0] + 1 / rate or ends_on_grid


@pytest.mark.parametrize("what", ["missing", "garbage", "a directory", "a task file"])
def test_export_refuses_bad_input(tmp_path, what) -> None:
    if what == "missing":
        source = tmp_path / "missing.json"
    elif what == "garbage":
        source = tmp_path / "garbage.json"
        source.write_bytes(b"\x00\x01 not json {")
    elif what == "a directory":
        source = tmp_path / "folder"
        source.mkdir()
    else:
        source = KICK
    out = tmp_path / "traj.csv"
    run = invoke("export", str(source), "-o", str(out))
    assert run.exit_code == 2, (run.stderr, run.exception)
    line = one_line(run.stderr)
    assert line.startswith(f"error: {source}")
    assert not out.exists()
    assert run.stdout == ""


def _garbage_urdf(doc: dict[str, Any], folder: Path) -> None:
    bad = folder / "bad.urdf"  # a revolute joint without limits: urdfdom prints 3 errors
    bad.write_text('<robot name="x"><link name="a"/><joint name="j" type="revolute">'
                   '<parent link="a"/><child link="b"/></joint></robot>', encoding="utf-8")
    doc["robot"]["urdf"] = str(bad)


TAMPERED: dict[str, tuple[Callable[[dict[str, Any], Path], None], str]] = {
    "unknown support frame": (lambda d, _: d["robot"].update(support_frame="NOPE"),
                              "robot.support_frame"),
    "decreasing knots": (lambda d, _: d["trajectory"]["knots"].reverse(), "trajectory.knots"),
    "ragged control points": (lambda d, _: d["trajectory"]["control_points"][3].pop(),
                              "trajectory.control_points[3]"),
    "joint listed twice": (lambda d, _: d["trajectory"]["joints"].__setitem__(
        1, d["trajectory"]["joints"][0]), "trajectory.joints"),
    "unknown joint": (lambda d, _: d["trajectory"]["joints"].__setitem__(0, "NOPE"),
                      "trajectory.joints"),
    "unknown locked joint": (lambda d, _: d["robot"]["locked"].update(NOPE=0.0),
                             "robot.locked"),
    "missing URDF": (lambda d, f: d["robot"].update(urdf=str(f / "none.urdf")), "robot.urdf"),
    "not a URDF": (_garbage_urdf, "robot.urdf"),
    "endless duration": (lambda d, _: d["trajectory"].update(duration=1e300),
                         "trajectory.duration"),
}


@pytest.mark.parametrize("name", list(TAMPERED))
def test_export_refuses_a_tampered_result(kick_plan, tmp_path, name) -> None:
    tamper, field = TAMPERED[name]
    doc = json.loads(json.dumps(kick_plan.doc))
    doc["robot"]["urdf"] = str(URDF)
    tamper(doc, tmp_path)
    source = tmp_path / "plan.json"
    source.write_text(json.dumps(doc), encoding="utf-8")
    out = tmp_path / "traj.csv"
    run = invoke("export", str(source), "-o", str(out))
    assert run.exit_code == 2, (run.stderr, run.exception)
    line = one_line(run.stderr)
    assert line.startswith(f"error: {source}: {field}: "), line
    assert not out.exists() and run.stdout == ""


def test_export_output_naming_a_directory(kick_plan, tmp_path) -> None:
    run = invoke("export", str(kick_plan.path), "-o", str(tmp_path))
    assert run.exit_code == 2
    assert "-o names a directory" in one_line(run.stderr)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------ entry points


def test_main_returns_exit_codes(capsys) -> None:
    assert main(["--help"]) == 0
    assert "validate" in capsys.readouterr().out
    assert main(["plan"]) == 2  # missing argument: a usage error, not a crash
    assert "Missing argument" in capsys.readouterr().err
    assert main(["no-such-command"]) == 2


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "FORCE_COLOR")}
    return subprocess.run(args, capture_output=True, text=True, timeout=120, cwd=ROOT,
                          env=env, check=False)


def test_python_m_motionspec_help() -> None:
    run = _run(sys.executable, "-m", "motionspec", "--help")
    assert run.returncode == 0, run.stderr
    for command in ("validate", "plan", "export"):
        assert command in run.stdout
    assert "Usage" in run.stdout


def test_python_m_motionspec_usage_error() -> None:
    run = _run(sys.executable, "-m", "motionspec", "plan")
    assert run.returncode == 2
    assert "Traceback" not in run.stderr and "Missing argument" in run.stderr


def test_script_refuses_a_bad_task_in_one_line(tmp_path) -> None:
    script = Path(sys.executable).with_name("motionspec")
    if not script.exists():
        pytest.skip("the motionspec script is not installed next to this interpreter")
    task = task_copy(tmp_path, "{type: zmp}", "{type: zmpp}")
    out = tmp_path / "plan.json"
    run = _run(str(script), "plan", str(task), "-o", str(out))
    assert run.returncode == 2
    line = one_line(run.stderr)
    assert str(task) in line and "inequalities[3].type" in line
    assert not out.exists()


def test_script_export_of_an_unreadable_urdf_prints_one_line(kick_plan, tmp_path) -> None:
    # urdfdom writes its parse errors straight to file descriptor 2: they must not leak.
    doc = json.loads(json.dumps(kick_plan.doc))
    _garbage_urdf(doc, tmp_path)
    source = tmp_path / "plan.json"
    source.write_text(json.dumps(doc), encoding="utf-8")
    out = tmp_path / "traj.csv"
    run = _run(sys.executable, "-m", "motionspec", "export", str(source), "-o", str(out))
    assert run.returncode == 2
    line = one_line(run.stderr)
    assert line.startswith(f"error: {source}: robot.urdf: pinocchio cannot read"), line
    assert not out.exists()


def test_tables_name_every_component_in_full(kick_plan) -> None:
    """Narrow terminals fold a long joint name over lines; they never cut it off."""
    assert "…" not in kick_plan.stdout
    flat = "".join(kick_plan.stdout.split())
    problem = kick_plan.result.problem
    assert any(f"[{joint}]" in flat.replace("│", "") for joint in problem.joints)
