"""Result files: the schema, the contract fields, paths, the task hash, atomic writes, and
``read_json`` refusing anything that is not a result file written by motionspec."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import os
import re
import stat
import time
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from conftest import KICK, RESULT_SCHEMA, URDF, fifo_watchdog, splines_of

from motionspec.errors import SpecError
from motionspec.result import read_json, urdf_of, write_json


@pytest.fixture(scope="module")
def schema() -> dict[str, Any]:
    return json.loads(RESULT_SCHEMA.read_text(encoding="utf-8"))


def _portable(doc: dict[str, Any]) -> dict[str, Any]:
    """A deep copy whose URDF path is absolute, so it can be written to any folder."""
    doc = copy.deepcopy(doc)
    doc["robot"]["urdf"] = str(URDF)
    return doc


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def test_validates_against_the_schema(kick_plan, schema) -> None:
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.Draft202012Validator(schema).validate(kick_plan.doc)
    assert kick_plan.doc["format"] == "motionspec.result/2"
    assert kick_plan.doc["kind"] == "plan"


def test_contract_fields(kick_plan) -> None:
    doc = kick_plan.doc
    robot, traj, limits = doc["robot"], doc["trajectory"], doc["limits"]
    assert {"urdf", "support_frame", "locked"} <= set(robot)
    assert set(traj) == {"joints", "degree", "knots", "control_points", "duration"}
    assert set(limits) == {"position", "velocity", "torque", "zmp", "terms"}
    assert {"x", "y", "frame", "rpy"} <= set(limits["zmp"])
    # Format 2: each limits term with its window, and the URDF's SHA-256.
    assert [t["family"] for t in limits["terms"]] == ["position", "velocity", "torque", "zmp"]
    assert all(t["during"] == [0.0, 1.0] for t in limits["terms"])
    assert limits["terms"][2]["bounds"] == limits["torque"]
    assert len(robot["urdf_sha256"]) == 64
    joints = traj["joints"]
    assert len(joints) == 12 and len(set(joints)) == 12  # joints: [legs]
    for family in ("position", "velocity", "torque"):
        assert set(limits[family]) == set(joints), family
        assert all(len(r) == 2 and r[0] < r[1] for r in limits[family].values()), family
    assert len(limits["zmp"]["x"]) == len(limits["zmp"]["y"]) == 2
    assert limits["zmp"]["rpy"] == [0.0, 0.0, 0.0]
    assert isinstance(robot["support_frame"], str)
    assert all(isinstance(v, float) for v in robot["locked"].values())
    assert not set(robot["locked"]) & set(joints)


def test_trajectory_shape_and_decision_vector(kick_plan) -> None:
    doc = kick_plan.doc
    traj, dec = doc["trajectory"], doc["decision"]
    p = traj["degree"]
    assert p == 5  # basis: {degree: 5, coefficients: 5}
    knots = np.asarray(traj["knots"])
    # Clamped on [0, 1] with uniform interior knots 1/4, 1/2, 3/4.
    np.testing.assert_array_equal(knots, [0.0] * (p + 1) + [0.25, 0.5, 0.75] + [1.0] * (p + 1))
    ctrl = np.asarray(traj["control_points"])
    assert ctrl.shape == (len(traj["joints"]), len(knots) - p - 1)
    # Decision vector [T, P], P[j * n_free + i]; the boundary conditions repeat the first and
    # last free coefficient (two zero derivatives at each end: 2 extra control points each).
    x, n_free = np.asarray(dec["x"]), dec["n_free"]
    assert n_free == 5 and len(x) == 1 + n_free * len(traj["joints"]) == 61
    assert x[0] == traj["duration"]
    a, b = len(dec["start_zero"]), len(dec["end_zero"])
    assert a == b == 2
    for j, row in enumerate(ctrl):
        free = x[1 + j * n_free: 1 + (j + 1) * n_free]
        np.testing.assert_array_equal(row[a:len(row) - b], free)
        np.testing.assert_array_equal(row[: a + 1], free[0])
        np.testing.assert_array_equal(row[len(row) - b - 1:], free[-1])
    # And the stored spline is the planner's: same q as the PlanResult's basis on the grid.
    problem = kick_plan.result.problem
    s = np.linspace(0.0, 1.0, 101)
    T, p_free = problem.split(kick_plan.result.x)
    q_plan, _, _ = problem.basis.evaluate(p_free, T, s)
    q_file = np.array([spl(s) for spl in splines_of(doc)])
    np.testing.assert_allclose(q_file, q_plan, atol=1e-12)


def test_paths_are_relative_and_resolve(kick_plan) -> None:
    path, doc, _ = kick_plan
    urdf = Path(doc["robot"]["urdf"])
    assert not urdf.is_absolute()
    assert (path.parent / urdf).resolve() == URDF.resolve()
    assert urdf_of(doc, path).is_file() and urdf_of(doc, path).samefile(URDF)
    task = Path(doc["task"]["file"])
    assert not task.is_absolute()
    assert (path.parent / task).resolve() == KICK.resolve()


def test_task_sha256_is_the_task_files(kick_plan) -> None:
    # The bytes read just before planning (the file may be edited while the tests run).
    digest = hashlib.sha256(kick_plan.task_bytes).hexdigest()
    assert kick_plan.doc["task"]["sha256"] == digest
    assert kick_plan.doc["task"]["name"] == "hoap3_kick"


def test_read_json_round_trip(kick_plan) -> None:
    assert read_json(kick_plan.path) == kick_plan.doc


@pytest.mark.skipif(os.name != "posix", reason="POSIX permissions")
def test_write_leaves_only_the_file(kick_plan) -> None:
    # No temporary file left next to the result, which is readable like any new file.
    assert _listing(kick_plan.path.parent) == ["plan.json"]
    umask = os.umask(0)
    os.umask(umask)
    mode = stat.S_IMODE(kick_plan.path.stat().st_mode)
    assert mode == 0o666 & ~umask, oct(mode)


def test_write_json_creates_folders_and_round_trips(kick_plan, tmp_path) -> None:
    doc = _portable(kick_plan.doc)
    out = tmp_path / "a" / "b" / "plan.json"
    write_json(doc, out)
    assert read_json(out) == doc
    assert _listing(out.parent) == ["plan.json"]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_number_writes_nothing(kick_plan, tmp_path, bad) -> None:
    doc = _portable(kick_plan.doc)
    doc["margins"]["grid"]["torque"]["worst_margin"] = bad
    out = tmp_path / "plan.json"
    with pytest.raises(ValueError, match="non-finite"):
        write_json(doc, out)
    assert _listing(tmp_path) == []


def test_failed_write_keeps_the_old_file(kick_plan, tmp_path) -> None:
    out = tmp_path / "plan.json"
    write_json(_portable(kick_plan.doc), out)
    before = out.read_bytes()
    # Valid for the schema, but json cannot encode it.
    doc = _portable(kick_plan.doc)
    doc["solver"]["extra"] = {"not": object()}
    with pytest.raises(TypeError):
        write_json(doc, out)
    assert out.read_bytes() == before
    assert _listing(tmp_path) == ["plan.json"]
    # Schema violations are refused before anything is written.
    doc = _portable(kick_plan.doc)
    del doc["trajectory"]["knots"]
    with pytest.raises(SpecError) as info:
        write_json(doc, tmp_path / "other.json")
    assert info.value.exit_code == 2 and "trajectory" in str(info.value)
    assert _listing(tmp_path) == ["plan.json"]


def _write(folder: Path, text: str) -> Path:
    path = folder / "result.json"
    path.write_text(text, encoding="utf-8")
    return path


def _valid_text(kick_plan) -> str:
    return json.dumps(_portable(kick_plan.doc), indent=1)


def _duration(literal: str):
    """The trajectory's duration (the first numeric "duration") replaced by ``literal``."""
    return lambda t: re.sub(r'"duration": [-+0-9.eE]+', f'"duration": {literal}', t, count=1)


READ_CASES = {
    "duplicate key": (lambda t: t.replace('"kind": "plan",', '"kind": "plan", "kind": "box",', 1),
                      "duplicate key 'kind'"),
    "NaN": (_duration("NaN"), "NaN"),
    "Infinity": (_duration("-Infinity"), "Infinity"),
    "overflowing number": (_duration("1e999"), "1e999"),
    "not JSON": (lambda t: "robot: {urdf: x}\n", "not a valid result file"),
    "truncated": (lambda t: t[: len(t) // 2], "not a valid result file"),
    "a list": (lambda t: f"[{t}]", "JSON object"),
    "schema violation": (lambda t: t.replace('"knots"', '"knotz"', 1), "trajectory"),
    "empty": (lambda t: "", "not a valid result file"),
}


@pytest.mark.parametrize("case", list(READ_CASES))
def test_read_json_refuses(kick_plan, tmp_path, case) -> None:
    make, words = READ_CASES[case]
    text = make(_valid_text(kick_plan))
    path = _write(tmp_path, text)
    with pytest.raises(SpecError) as info:
        read_json(path)
    message = str(info.value)
    assert info.value.exit_code == 2
    assert str(path) in message and words in message, message
    assert "\n" not in message


def test_read_json_refuses_a_directory(tmp_path) -> None:
    with pytest.raises(SpecError, match="is a directory") as info:
        read_json(tmp_path)
    assert info.value.exit_code == 2 and str(tmp_path) in str(info.value)


def test_read_json_refuses_a_missing_file(tmp_path) -> None:
    with pytest.raises(SpecError, match="not found") as info:
        read_json(tmp_path / "missing.json")
    assert info.value.exit_code == 2


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs os.mkfifo")
def test_read_json_refuses_a_fifo_fast(tmp_path) -> None:
    fifo = tmp_path / "result.json"
    os.mkfifo(fifo)
    start = time.perf_counter()
    with fifo_watchdog(fifo), pytest.raises(SpecError, match="FIFO") as info:
        read_json(fifo)
    assert time.perf_counter() - start < 1.0
    assert info.value.exit_code == 2 and str(fifo) in str(info.value)
