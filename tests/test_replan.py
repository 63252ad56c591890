"""Re-planning inside the certified box (issue 5): replan, closest targets, reach.

The box is inflated ONCE per session (fixture ``kick_box`` in conftest.py) from the session's kick
plan with a small time budget (a box a little smaller than ``motionspec inflate``'s, still
certified), and every test reads it. What the tests pin down:

- the seed's re-plan (ball.x = 1.5 cm at h = 3 cm) either succeeds inside the box or, when
  the box cannot reach it, fails with the closest reachable target, which ``--closest``
  then reaches (with the kick speed held too, the bundled kick's box cannot; with the
  contact only, as the seed re-plans, it does: see README "Re-planning");
- an unreachable target exits 3 naming the closest reachable one; ``--closest`` works;
- re-planned motions of random reachable targets lie in the box and have no violation on
  dense samples (from the written file); ``motionspec verify`` certifies one from scratch;
- unknown target names exit 2 listing the valid ones;
- ``reach`` finds a non-empty x range at h = 3 cm, and its outer enclosure holds every
  sampled output.
"""

from __future__ import annotations

import json
import re
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.errors import SpecError, UnreachableError
from motionspec.evaluate import margins
from motionspec.motion import Motion
from motionspec.reach import reach
from motionspec.replan import RESIDUAL_TOL, Replanner, TargetUnreachable, sample_reachable
from motionspec.result import read_json, replan_document, write_json
from motionspec.verification import dense_check

SEED_TARGET = {"ball.x": 0.015, "ball.height": 0.03}  # the seed's re-plan (IROS 2009)


def invoke(*args: str) -> Any:
    return CliRunner().invoke(app, list(args))


@pytest.fixture(scope="module")
def replanner(kick_box: Path) -> Replanner:
    return Replanner.from_file(kick_box)


@pytest.fixture(scope="module")
def reachable(replanner: Replanner):
    """Ten targets reachable by construction (box motions projected onto the kick speed)."""
    samples = sample_reachable(replanner, 10, seed=1)
    assert len(samples.targets) == 10
    return samples


# ------------------------------------------------------------------------------ API


def test_the_nlp_keeps_only_equalities_the_box_moves(replanner: Replanner) -> None:
    moving = {replanner.components[r].equality for r in replanner.moving_rows}
    static = {replanner.components[r].equality for r in replanner.static_rows}
    # The middle coefficients shape the motion around s = 0.5 only: the foot on the ground
    # at s = 0 and s = 1 does not depend on them.
    assert moving == {"ball_contact", "kick_speed"}
    assert static == {"kick_start", "kick_end", "lift_off", "touch_down"}
    assert replanner.target_names == ("ball.height", "ball.x")
    assert len(replanner.index) == 6


def test_task_targets_give_back_the_optimum(replanner: Replanner) -> None:
    sol = replanner.solve()
    assert sol.status == "optimal" and sol.in_box
    assert sol.residual <= RESIDUAL_TOL
    np.testing.assert_array_equal(sol.x, replanner.x_star)


def test_reachable_targets_in_box_and_no_rebuild(replanner: Replanner, reachable) -> None:
    solver = replanner._solver
    for x_ref, targets in zip(reachable.x, reachable.targets, strict=True):
        sol = replanner.solve(targets)
        assert sol.ok, (targets, sol.solver_status)
        assert sol.in_box and replanner.in_box(sol.x)
        assert sol.residual <= RESIDUAL_TOL
        assert np.max(np.abs(replanner.residuals(sol.x, targets))) <= RESIDUAL_TOL
        # J' is minimised: never farther from X* than the motion the target came from.
        u_ref = replanner.to_u(x_ref)
        assert sol.cost <= float(u_ref @ u_ref) + 1e-9
    # Built once (speed itself is benchmarks/bench_replan.py's business, not a unit test's).
    assert replanner._solver is solver


def test_seed_target(replanner: Replanner) -> None:
    """The seed re-plans to ball.x = 1.5 cm at h = 3 cm. With the kick speed held too, six
    parameters keep five equality components, and that target is out of reach (see README):
    then the closest reachable target must be reported, and re-planning to it must work."""
    sol = replanner.solve(SEED_TARGET)
    if sol.ok:
        assert sol.in_box and sol.residual <= RESIDUAL_TOL
        return
    with pytest.raises(TargetUnreachable) as info:
        replanner.replan(SEED_TARGET)
    near = info.value.closest
    assert near is not None and near.distance > 0
    assert replanner.in_box(near.x)
    closest = replanner.replan(SEED_TARGET, closest=True)
    assert closest.ok and closest.in_box and closest.residual <= RESIDUAL_TOL
    for name, value in near.targets.items():
        assert closest.targets[name] == pytest.approx(value, abs=1e-9)
    # It is the closest: no reachable sample is nearer the requested target.
    t_req = replanner.target_vector(SEED_TARGET)
    for targets in sample_reachable(replanner, 20, seed=3).targets:
        t = np.array([targets[n] for n in replanner.target_names])
        assert np.linalg.norm(t - t_req) >= near.distance - 1e-7


def test_unknown_target_is_a_spec_error(replanner: Replanner) -> None:
    with pytest.raises(SpecError, match=r"unknown target 'ball\.y'.*ball\.height, ball\.x"):
        replanner.solve({"ball.y": 0.01})


def test_shared_between_threads(replanner: Replanner, reachable) -> None:
    """Solves from several threads on one Replanner are serialised and give the same X."""
    expected = [replanner.solve(t).x for t in reachable.targets]
    got: dict[int, np.ndarray] = {}

    def work(k: int) -> None:
        for _ in range(3):
            got[k] = replanner.solve(reachable.targets[k]).x

    threads = [threading.Thread(target=work, args=(k,)) for k in range(len(expected))]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for k, x in enumerate(expected):
        np.testing.assert_array_equal(got[k], x)


def test_not_a_box_is_refused(kick_plan) -> None:
    with pytest.raises(SpecError, match="not a certified box"):
        Replanner.from_file(kick_plan.path)


# ------------------------------------------------------------------------------ motions


def test_replanned_motions_pass_dense_sampling(replanner: Replanner, reachable, kick_box: Path,
                                               tmp_path: Path) -> None:
    box_doc = read_json(kick_box)
    problem = replanner.problem
    for k, targets in enumerate(reachable.targets):
        sol = replanner.solve(targets)
        assert sol.ok and replanner.in_box(sol.x)
        m = margins(problem, sol.x, np.linspace(0.0, 1.0, 5000))
        assert all(v == 0 for v in m.violations.values()), (targets, m.worst)
        if k < 3:  # from the written file, independently of the task (Motion + scipy)
            out = tmp_path / f"replanned_{k}.json"
            write_json(replan_document(box_doc, replanner, sol, out, kick_box), out)
            report = dense_check(Motion.from_file(out), 5000)
            assert all(v == 0 for v in report.violations.values()), report.worst


# ------------------------------------------------------------------------------ CLI


def test_cli_unreachable_exits_3_and_closest_replans(kick_box: Path, tmp_path: Path) -> None:
    out = tmp_path / "replanned.json"
    run = invoke("replan", str(kick_box), "--set", "ball.x=0.1", "-o", str(out))
    assert run.exit_code == UnreachableError.exit_code == 3, run.stderr
    line = run.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "ball.x = 0.1 m is not reachable inside the certified box" in line
    match = re.search(r"closest reachable: ball\.x = (\S+) m, ball\.height = (\S+) m "
                      r"\(use --closest to accept it\)", line)
    assert match, line
    assert not out.exists()

    run = invoke("replan", str(kick_box), "--set", "ball.x=10cm", "--closest", "-o", str(out))
    assert run.exit_code == 0, run.stderr
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["kind"] == "replan" and doc["certified"] is True
    assert doc["certificate"]["by"] == "box"
    assert doc["task"]["targets"]["ball.x"] == pytest.approx(float(match[1]), rel=1e-3)
    assert doc["task"]["targets"]["ball.height"] == pytest.approx(float(match[2]), rel=1e-3)
    assert doc["box"] == read_json(kick_box)["box"]


def test_exit_3_says_what_blocks_and_the_range_that_re_plans(kick_box: Path,
                                                             tmp_path: Path) -> None:
    """The message names the held equalities beyond the target's own, the command that
    drops them, and the range of the moved target with the others held; the range's ends
    re-plan (certified) and a step past either end does not."""
    run = invoke("replan", str(kick_box), "--set", "ball.x=0.1", "-o", str(tmp_path / "no.json"))
    assert run.exit_code == 3
    line = run.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "held besides ball_contact: kick_speed (--equalities ball_contact" in line, line
    match = re.search(r"ball\.x re-plans in \[(\S+) m, (\S+) m\] with the other targets as "
                      r"asked", line)
    assert match, line
    lo, hi = float(match[1]), float(match[2])
    assert lo < hi
    height = read_json(kick_box)["task"]["targets"]["ball.height"]
    replanner = Replanner.from_file(kick_box)
    for x in (lo, hi):
        replanner.replan({"ball.x": x, "ball.height": height})  # raises if unreachable
    for x in (lo - 1e-3, hi + 1e-3):
        with pytest.raises(TargetUnreachable):
            replanner.replan({"ball.x": x, "ball.height": height})


def test_the_printed_closest_target_round_trips(kick_box: Path, tmp_path: Path) -> None:
    """The closest target is printed at full precision: pasted back, it is reachable."""
    run = invoke("replan", str(kick_box), "--set", "ball.x=0.1", "-o",
                 str(tmp_path / "no.json"))
    assert run.exit_code == 3
    match = re.search(r"closest reachable: ball\.x = (\S+) m, ball\.height = (\S+) m",
                      run.stderr)
    assert match, run.stderr
    out = tmp_path / "pasted.json"
    run = invoke("replan", str(kick_box), "--set", f"ball.x={match[1]}", "--set",
                 f"ball.height={match[2]}", "-o", str(out))
    assert run.exit_code == 0, run.stderr
    doc = read_json(out)
    assert doc["task"]["targets"] == {"ball.x": float(match[1]),
                                      "ball.height": float(match[2])}


def test_an_over_constrained_replan_names_the_equalities_to_keep(replanner: Replanner,
                                                                  capfd) -> None:
    few = replanner.parameters[:3]  # 5 moving equality components, 3 parameters
    with pytest.raises(SpecError, match="--equalities ball_contact") as err:
        Replanner(replanner.problem, replanner.x_star, few)
    assert "more equations than unknowns" in str(err.value)
    kept = Replanner(replanner.problem, replanner.x_star, few, equalities=["ball_contact"])
    assert len(kept.moving_rows) <= 3
    assert "equality constraints" not in capfd.readouterr().err  # no raw CasADi warning


def test_cli_replan_then_verify_certifies(kick_box: Path, reachable, tmp_path: Path) -> None:
    out = tmp_path / "replanned.json"
    targets = reachable.targets[0]
    run = invoke("replan", str(kick_box), "--set", f"ball.x={targets['ball.x']!r}",
                 "--set", f"ball.height={targets['ball.height'] * 100!r} cm", "-o", str(out))
    assert run.exit_code == 0, run.stderr
    doc = read_json(out)  # schema-valid
    assert doc["task"]["targets"] == pytest.approx(targets, abs=1e-12)
    x = np.asarray(doc["decision"]["x"])
    lower = {p["x_index"]: p["lower"] for p in doc["replan"]["parameters"]}
    upper = {p["x_index"]: p["upper"] for p in doc["replan"]["parameters"]}
    assert all(lower[i] <= x[i] <= upper[i] for i in lower)
    assert max(abs(r) for e in doc["equalities"] for r in e["residual"]) <= RESIDUAL_TOL
    run = invoke("verify", str(out), "--samples", "2000")
    assert run.exit_code == 0, run.stdout + run.stderr
    assert "certified: true" in run.stdout


@pytest.mark.parametrize(("setting", "message"), [
    ("ball.y=1cm", r"unknown target 'ball\.y'; valid targets: ball\.height, ball\.x"),
    ("ball.x", r"'ball\.x' is not NAME=VALUE"),
    ("ball.x=3 deg", r"'deg' is an angle unit, but a length is expected"),
    ("ball.x=nan", r"not a finite number|not a quantity"),
])
def test_cli_bad_set_exits_2(kick_box: Path, tmp_path: Path, setting: str, message: str) -> None:
    run = invoke("replan", str(kick_box), "--set", setting, "-o", str(tmp_path / "r.json"))
    assert run.exit_code == 2, run.stderr
    assert re.search(message, run.stderr), run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------------------ reach


def test_reach_range_at_3cm_and_enclosure_holds_samples(replanner: Replanner) -> None:
    r = reach(replanner, ("ball.x", "ball.height"), 0.03, samples=500, replan_samples=40,
              splits=8)
    rng = r.replan_range
    assert rng is not None and rng.nlp is not None
    lo, hi = rng.nlp
    assert lo <= replanner.default_targets["ball.x"] + 1e-6
    assert hi >= replanner.default_targets["ball.x"] - 1e-6
    assert rng.outer is not None and rng.outer[0] <= lo and hi <= rng.outer[1]
    img = r.image_range
    assert img.nlp is not None and img.outer[0] <= img.nlp[0] <= img.nlp[1] <= img.outer[1]
    enc = r.enclosure
    # Every sampled output lies in the enclosure of a sub-box holding its motion.
    assert enc.contains(r.image_samples, r.image_x).all()
    assert enc.contains(r.replan_samples, r.replan_x).all()
    # Re-plannable motions are never in a sub-box the enclosure proved empty of them.
    for x in r.replan_x:
        holds = np.all((x >= enc.box_lower) & (x <= enc.box_upper), axis=1)
        assert enc.replannable[holds].any()
    # What the re-plannable set holds is labelled by equality and axis, each once.
    labels = {eq.label for eq in replanner.problem.equalities}
    assert r.held and len(set(r.held)) == len(r.held)
    assert all(h.rsplit(".", 1)[0] in labels for h in r.held), r.held
    # Each end of the NLP range is a real re-plan.
    for x_end in (lo, hi):
        assert replanner.solve({"ball.x": x_end, "ball.height": 0.03}).ok or \
            replanner.replan({"ball.x": x_end, "ball.height": 0.03}).ok


def test_cli_reach_writes_json(kick_box: Path, tmp_path: Path) -> None:
    out = tmp_path / "reach.json"
    run = invoke("reach", str(kick_box), "--outputs", "ball.x,ball.height", "--height", "3cm",
                 "-o", str(out), "--samples", "200", "--replan-samples", "20", "--splits", "6")
    assert run.exit_code == 0, run.stderr
    assert "guaranteed outer" in run.stdout
    doc = json.loads(out.read_text(encoding="utf-8"))
    assert doc["outputs"] == ["ball.x", "ball.height"]
    assert doc["replannable"]["range_at_level"]["nlp"] is not None
    assert doc["sub_boxes"]["count"] == 64
    run = invoke("reach", str(kick_box), "--outputs", "ball.z", "-o", str(out))
    assert run.exit_code == 2 and "valid targets: ball.height, ball.x" in run.stderr


def test_seed_replan_on_the_bundled_kick(kick_box: Path, kick_plan) -> None:
    """The seed's re-plan (ball at 1.5 cm, 3 cm high), with its formulation (eq. 14: only
    the contact equality kept), from the six-parameter box of the bundled sagittal kick."""
    replanner = Replanner.from_file(kick_box, equalities=["ball_contact"])
    sol = replanner.solve(SEED_TARGET)
    assert sol.ok and sol.in_box and sol.residual <= RESIDUAL_TOL
    m = margins(kick_plan.result.problem, sol.x, np.linspace(0.0, 1.0, 5001))
    assert all(v > 0 for v in m.worst.values()), m.worst
