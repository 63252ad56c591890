"""No false certificate: every command that writes or trusts ``certified: true`` re-checks it.

Regression tests of the paths a reliability review found (issue 15): ``inflate`` of an
uncertified plan, ``replan`` from a box file widened by hand, ``verify`` of a result whose
``limits`` were edited; and the classes around them: a plan file whose motion was changed
consistently, a box whose recorded pieces were removed or corrupted, a box of delta 0.
"""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.errors import NotCertifiedError
from motionspec.evaluate import margins
from motionspec.inflation import inflate, inflate_spec
from motionspec.replan import Replanner
from motionspec.result import box_document, read_json, replan_document, write_json

ROOT = Path(__file__).resolve().parents[1]


def invoke(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


def _write_beside(original: Path, name: str, doc: dict) -> Path:
    """A tampered copy in a new folder beside the original's, so that its relative paths still
    resolve and the session's result folders hold only what the tests of writing expect."""
    folder = original.parent.parent / f"tampered-{name.removesuffix('.json')}"
    folder.mkdir(exist_ok=False)
    path = folder / name
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


def _one_line_error(run, *words: str) -> None:
    """One error line, the last one (progress lines may come before it), no traceback."""
    lines = run.stderr.strip().splitlines()
    errors = [line for line in lines if line.startswith("error:")]
    assert len(errors) == 1 and lines[-1] == errors[0], run.stderr
    assert "Traceback" not in run.stderr
    for w in words:
        assert w in errors[0], errors[0]


def _retimed(doc: dict, duration: float) -> dict:
    """The plan with another duration, decision and trajectory kept consistent."""
    doc = copy.deepcopy(doc)
    doc["decision"]["x"][0] = duration
    doc["trajectory"]["duration"] = duration
    return doc


# ----------------------------------------------------------------------------- inflate


def test_inflate_refuses_a_plan_that_is_not_certified(kick_plan, tmp_path: Path) -> None:
    doc = dict(copy.deepcopy(kick_plan.doc), certified=False)
    plan = _write_beside(kick_plan.path, "uncertified.json", doc)
    out = tmp_path / "box.json"
    run = invoke("inflate", str(plan), "-o", str(out))
    assert run.exit_code == 2
    _one_line_error(run, "certified", "verify")
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_inflate_recertifies_x_star_whatever_the_file_says(kick_plan, tmp_path: Path) -> None:
    """A plan file saying certified: true whose motion was changed (consistently: decision and
    trajectory) to one that breaks a limit: inflate proves X* first and refuses it."""
    problem = kick_plan.result.problem
    fast = _retimed(kick_plan.doc, 0.31)
    x = np.asarray(fast["decision"]["x"])
    assert min(margins(problem, x, np.linspace(0, 1, 2001)).worst.values()) < 0
    with pytest.raises(NotCertifiedError, match="not certified"):
        inflate(problem, x, inflate_spec(problem))
    plan = _write_beside(kick_plan.path, "retimed.json", fast)
    run = invoke("inflate", str(plan), "-o", str(tmp_path / "box.json"))
    assert run.exit_code == 2
    _one_line_error(run, "X* is not certified")
    assert not (tmp_path / "box.json").exists()


def test_a_box_of_delta_zero_carries_the_certificate_of_x_star(kick_plan, tmp_path) -> None:
    problem = kick_plan.result.problem
    x = np.asarray(kick_plan.doc["decision"]["x"])
    spec = dataclasses.replace(inflate_spec(problem), seconds=1e-6)  # no time to grow
    box = inflate(problem, x, spec)
    assert box.delta == 0.0 and box.check.status == "certified"
    assert box.check.tree is not None and box.check.tree.bounds
    assert max(box.check.tree.bounds) <= 0
    out = tmp_path / "box0.json"
    doc = box_document(kick_plan.doc, box, problem, out, kick_plan.path)
    assert doc["certified"] is True and "tree" in doc["inflate"]["certificate"]


# ------------------------------------------------------------------------------ replan


def _widened(doc: dict, factor: float) -> dict:
    doc = copy.deepcopy(doc)
    params = doc["inflate"]["parameters"]
    for p in params:
        o = p["optimal"]
        p["lower"], p["upper"] = o - factor * (o - p["lower"]), o + factor * (p["upper"] - o)
    for p in doc["box"]["parameters"]:
        p["lower"], p["upper"] = params[p["tie"]]["lower"], params[p["tie"]]["upper"]
    return doc


def test_replan_refuses_a_box_widened_by_hand(kick_box: Path, tmp_path: Path) -> None:
    doc = _widened(read_json(kick_box), 10.0)
    wide = _write_beside(kick_box, "widened.json", doc)
    out = tmp_path / "replanned.json"
    run = invoke("replan", str(wide), "--set", "ball.x=1.01cm", "-o", str(out))
    assert run.exit_code == 2
    _one_line_error(run, "does not re-certify", "motionspec verify")
    assert not out.exists()
    with pytest.raises(NotCertifiedError):
        Replanner.from_file(wide)
    # verify replays the same pieces over the widened box: not certified.
    run = invoke("verify", str(wide), "--box-motions", "4")
    assert run.exit_code == 1, run.stdout


@pytest.mark.parametrize("tamper", ["no tree", "truncated", "extra code", "bad code",
                                    "not a list"])
def test_replan_refuses_a_box_whose_pieces_were_tampered(kick_box: Path, tmp_path: Path,
                                                         tamper: str) -> None:
    doc = read_json(kick_box)
    tree = doc["inflate"]["certificate"]["tree"]
    if tamper == "no tree":
        del doc["inflate"]["certificate"]["tree"]
    elif tamper == "truncated":
        tree["codes"] = tree["codes"][:-1]
    elif tamper == "extra code":
        tree["codes"] = [*tree["codes"], 0]
    elif tamper == "bad code":
        tree["codes"][0] = 10_000
    else:
        tree["codes"] = "0 0 0"
    bad = _write_beside(kick_box, f"tampered_{tamper.replace(' ', '_')}.json", doc)
    out = tmp_path / "replanned.json"
    run = invoke("replan", str(bad), "--set", "ball.x=1.01cm", "-o", str(out))
    assert run.exit_code == 2, run.stdout
    _one_line_error(run, "inflate.certificate")
    assert not out.exists()


def test_the_recheck_is_cached_by_content(kick_box: Path, monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(tmp_path / "cache"))
    first = Replanner.from_file(kick_box).recheck
    again = Replanner.from_file(kick_box).recheck
    assert first is not None and not first.cached and first.largest_bound <= 0
    assert again is not None and again.cached and again.pieces == first.pieces
    # Any change of the file is another key: replayed again.
    doc = dict(read_json(kick_box), created="2000-01-01T00:00:00+00:00")
    other = Replanner.from_file(_write_beside(kick_box, "recreated.json", doc)).recheck
    assert other is not None and not other.cached


def test_a_replan_document_needs_a_rechecked_box(kick_box: Path, tmp_path: Path) -> None:
    checked = Replanner.from_file(kick_box)
    bare = Replanner(checked.problem, checked.x_star, checked.parameters)
    sol = bare.solve()
    assert sol.ok
    with pytest.raises(ValueError, match="re-checked"):
        replan_document(read_json(kick_box), bare, sol, tmp_path / "r.json", kick_box)


# ------------------------------------------------------------------------------ verify


def test_verify_fails_when_the_files_limits_were_edited(kick_plan) -> None:
    doc = copy.deepcopy(kick_plan.doc)
    for joint, (lo, hi) in doc["limits"]["torque"].items():
        doc["limits"]["torque"][joint] = [10 * lo, 10 * hi]
    edited = _write_beside(kick_plan.path, "limits_x10.json", doc)
    run = invoke("verify", str(edited), "--samples", "2000")
    assert run.exit_code == 1, run.stdout
    assert "limits differ from the task: limits.torque." in run.stdout
    assert "certified: false" in run.stdout


def test_verify_rederives_a_violated_motion_from_the_task(kick_plan) -> None:
    edited = _write_beside(kick_plan.path, "retimed_verify.json", _retimed(kick_plan.doc, 0.31))
    run = invoke("verify", str(edited), "--samples", "2000")
    assert run.exit_code == 1, run.stdout
    assert "certified: false" in run.stdout


def test_verify_uses_the_embedded_task_when_the_file_is_gone(kick_plan) -> None:
    doc = copy.deepcopy(kick_plan.doc)
    doc["task"]["file"] = str(ROOT / "tasks" / "no_longer_here.yaml")
    gone = _write_beside(kick_plan.path, "task_gone.json", doc)
    run = invoke("verify", str(gone), "--samples", "2000")
    assert run.exit_code == 0, run.stdout + run.stderr
    assert "): joint_position" in run.stdout.split("re-checked terms (")[1]
    # The embedded task is the fallback, not an override: its limits are checked as well.
    for term in doc["task"]["spec"]["inequalities"]:
        if term["type"] == "joint_torque":
            term["limits"] = {"R_LFE_R_KN_joint": "0.5 N m"}
    halved = _write_beside(kick_plan.path, "task_gone_tighter.json", doc)
    run = invoke("verify", str(halved), "--samples", "2000")
    assert run.exit_code == 1, run.stdout + run.stderr
    assert "limits.torque.R_LFE_R_KN_joint" in run.stdout


def test_verify_lists_every_term_of_the_step(tmp_path: Path) -> None:
    """The step's clearance terms are re-derived and re-checked by name (not only limits)."""
    pytest.importorskip("motionspec.constraints.clearance")
    from motionspec.planning import plan
    from motionspec.result import plan_document
    from motionspec.spec import load_task

    result = plan(load_task(ROOT / "tasks" / "hoap3_step.yaml"))
    out = tmp_path / "step.json"
    write_json(plan_document(result, out), out)
    run = invoke("verify", str(out), "--samples", "2000")
    assert run.exit_code == 0, run.stdout
    names = [t.spec.name or t.type for t in result.problem.inequalities]
    assert any("clearance" in n for n in names)
    listed = run.stdout.split("re-checked terms (")[1]
    for n in names:
        assert n in listed
