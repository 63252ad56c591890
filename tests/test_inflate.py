"""Feasible-box inflation against boxes whose maximal size is known independently.

One moving parameter makes the exact answer computable without intervals: the joint
position hull rows are linear in X (their limit on delta is a ratio), and the pointwise
limits are found by a 1-D search over delta with dense float sampling. The certified delta
must never exceed the true one (soundness) and must come within the search tolerance of it
(maximality), unless the pointwise enclosures over-estimate, which the test reports.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from motionspec.evaluate import margins
from motionspec.inflation import InflateSpec, inflate, inflate_spec


@pytest.fixture(scope="module")
def kick(kick_plan):
    return kick_plan.result.problem, np.asarray(kick_plan.doc["decision"]["x"])


def _hull_delta(problem, x_star, i, sign):
    """Largest d with every hull row satisfied at X* + sign * d * e_i (exact, linear)."""
    best = np.inf
    for term in problem.linear:
        rows = term.linear_rows()
        slope = sign * rows.A[:, i]
        room = rows.upper - rows.A @ x_star
        pos = slope > 0
        if pos.any():
            best = min(best, float(np.min(room[pos] / slope[pos])))
    return best


def _sampled_delta(problem, x_star, i, sign, hi=0.5, steps=20):
    """Largest d whose motion passes dense sampling of torque, ZMP (and contact)."""
    s = np.linspace(0.0, 1.0, 2001)

    def ok(d):
        x = x_star.copy()
        x[i] += sign * d
        m = margins(problem, x, s)
        return all(v >= 0 for f, v in m.worst.items() if f not in ("position", "velocity"))

    lo = 0.0
    if ok(hi):
        return hi
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return hi


@pytest.mark.parametrize("joint,signs", [
    ("R_LR_R_LAA_joint", (-1.0, 1.0)),  # support hip roll: the ZMP/torque limits bind
    ("WAIST_L_LR_joint", (1.0,)),  # kicking hip yaw, upwards: its narrowed position limit
])
def test_one_parameter_box_is_sound_and_maximal(kick, joint, signs):
    problem, x_star = kick
    i = 1 + problem.joints.index(joint) * problem.basis.n_free + 2
    exact = min(min(_hull_delta(problem, x_star, i, s),
                    _sampled_delta(problem, x_star, i, s, hi=2.0)) for s in signs)
    assert exact > 1e-3  # a box worth the name, not a parameter sitting on a limit
    weights = {"lower": [1.0 if -1.0 in signs else 0.0],
               "upper": [1.0 if 1.0 in signs else 0.0]}
    spec = InflateSpec((i,), (f"{joint}[2]",), weights=weights, tolerance=0.02, seconds=120.0)
    box = inflate(problem, x_star, spec)
    assert box.check.status == "certified"
    # Sound: never past the true boundary (the sampled one is an upper bound of it).
    assert box.delta <= exact * (1 + 1e-9)
    # Maximal: within the search tolerance, and the next box is refuted or unprovable.
    assert box.delta >= 0.95 * exact, (box.delta, exact, box.history)
    assert box.larger["status"] in ("counterexample", "hull", "undecided")


def test_kick_inflate_section_is_the_seeds_six(kick):
    problem, _ = kick
    spec = inflate_spec(problem)
    names = [lab.split("[")[0] for lab in spec.labels]
    assert names == ["R_LAA_R_LFE_joint", "R_LFE_R_KN_joint", "R_KN_R_AFE_joint",
                     "L_LAA_L_LFE_joint", "L_LFE_L_KN_joint", "L_KN_L_AFE_joint"]
    assert all(lab.endswith("[2]") for lab in spec.labels)
    n_free = problem.basis.n_free
    assert all((i - 1) % n_free == 2 for i in spec.indices)


def test_box_document_contract(kick_plan, kick, tmp_path):
    """box.json keeps robot/trajectory/limits and lists each box parameter with its tie."""
    from motionspec.result import box_document, read_json, write_json

    problem, x_star = kick
    i = 1 + problem.joints.index("WAIST_L_LR_joint") * problem.basis.n_free
    spec = InflateSpec((i, i + 2), ("WAIST_L_LR_joint[0]", "WAIST_L_LR_joint[2]"),
                       weights={"values": [0.01, 0.01]}, tolerance=0.2, seconds=60.0)
    box = inflate(problem, x_star, spec)
    out = tmp_path / "box.json"
    write_json(box_document(kick_plan.doc, box, problem, out, kick_plan.path), out)
    doc = read_json(out)
    for key in ("robot", "trajectory", "limits"):
        assert doc[key] == kick_plan.doc[key] or key == "robot"
    params = doc["box"]["parameters"]
    # Free coefficient 0 is repeated 3 times by the zero velocity/acceleration start.
    tied = [p for p in params if p["tie"] == 0]
    assert [p["index"] for p in tied] == [0, 1, 2]
    assert len({(p["lower"], p["upper"]) for p in tied}) == 1
    lo, hi = box.bounds()
    assert tied[0]["lower"] == lo[i] and tied[0]["upper"] == hi[i]
    assert json.loads(out.read_text())["kind"] == "box"


def test_auto_parameters_are_planned_coefficients_that_move_the_targets(kick) -> None:
    import casadi as ca

    from motionspec.inflation import auto_parameters
    from motionspec.replan import residual_graph

    problem, x_star = kick
    indices, labels = auto_parameters(problem, x_star, 6)
    assert len(indices) == len(set(indices)) == 6
    assert all(1 <= i < problem.n_x for i in indices)  # coefficients, not T
    n_free = problem.basis.n_free
    for i, label in zip(indices, labels, strict=True):
        assert label == f"{problem.joints[(i - 1) // n_free]}[{(i - 1) % n_free}]"
    # The targets' outputs move in every direction with the chosen coefficients alone.
    u, p, h, comps = residual_graph(problem, x_star, np.array(indices), np.ones(6))
    rows = [r for r, c in enumerate(comps) if isinstance(c[3], str)]
    jac = np.asarray(ca.Function("j", [u, p], [ca.jacobian(h, u)])(
        np.zeros(6), problem.targets().values))[rows]
    assert np.linalg.matrix_rank(jac) == len(rows) == 2
    # A coefficient on a limit (no room either way) is never worth its place: every pick
    # moves a target.
    assert (np.linalg.norm(jac, axis=0) > 0).all()


@pytest.mark.parametrize("section,message", [
    ("{auto: 100}", "coefficients asked"),
    ("{auto: 0}", "auto"),
    ("{auto: 2, extra: 1}", "extra"),
])
def test_auto_parameters_are_validated(tmp_path, section, message) -> None:
    from conftest import task_copy
    from typer.testing import CliRunner

    from motionspec.cli import app

    task = task_copy(tmp_path, name="auto.yaml")
    text = task.read_text()
    start, end = text.index("  parameters:"), text.index("  weights:")
    task.write_text(f"{text[:start]}  parameters: {section}\n{text[end:]}")
    run = CliRunner().invoke(app, ["validate", str(task)])
    assert run.exit_code == 2, run.stdout
    assert "inflate.parameters" in run.stderr and message in run.stderr, run.stderr


@pytest.mark.parametrize("value,message", [
    ("FOO[2]", "'FOO' is not a planned joint"),
    ("knee", "is not NAME[i], T or auto:K"),
    ("auto:0", "below the minimum"),
    ("L_LFE_L_KN_joint[9]", "index 9 is past"),
    ("L_LFE_L_KN_joint[2],L_LFE_L_KN_joint[2]", "already listed"),
])
def test_inflate_parameters_option_rejects_bad_values(kick_plan, tmp_path, value,
                                                      message) -> None:
    from typer.testing import CliRunner

    from motionspec.cli import app

    out = tmp_path / "box.json"
    run = CliRunner().invoke(app, ["inflate", str(kick_plan.path), "--parameters", value,
                                   "-o", str(out)])
    assert run.exit_code == 2, run.stdout
    line = run.stderr.strip()
    assert "\n" not in line and line.startswith("error: --parameters") and message in line, line
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["0", "-3", "many"])
def test_inflate_max_pieces_option_rejects_bad_values(kick_plan, tmp_path, value) -> None:
    from typer.testing import CliRunner

    from motionspec.cli import app

    out = tmp_path / "box.json"
    run = CliRunner().invoke(app, ["inflate", str(kick_plan.path), "--max-pieces", value,
                                   "-o", str(out)])
    assert run.exit_code == 2 and "--max-pieces" in run.stderr, run.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_inflate_max_pieces_option_bounds_each_check(kick_plan, tmp_path) -> None:
    """``--max-pieces`` replaces the task's budget (4,000): with 100, checks stop undecided
    where the task's budget decides them, and the box is no larger. (The kick on the floor:
    the task budget's largest check of this two-parameter box takes 366 pieces, more than
    3 x 100; the kick before the floor took more than 3 x 150.)"""
    from typer.testing import CliRunner

    from motionspec.cli import app
    from motionspec.result import read_json

    boxes = {}
    for budget in (None, 100):
        out = tmp_path / f"box-{budget}.json"
        extra = [] if budget is None else ["--max-pieces", str(budget)]
        run = CliRunner().invoke(app, ["inflate", str(kick_plan.path), "--parameters",
                                       "L_LAA_L_LFE_joint[2], L_LR_L_LAA_joint[2]", *extra,
                                       "-o", str(out)])
        assert run.exit_code == 0, run.stderr
        boxes[budget] = read_json(out)["inflate"]
    small, task = boxes[100], boxes[None]
    # A check stops after the breadth-first layer that reaches the budget: at most the
    # budget plus that layer (each piece of the one before split in two).
    assert max(h["pieces"] for h in small["history"]) <= 3 * 100
    assert max(h["pieces"] for h in task["history"]) > 3 * 100
    assert any(h["status"] == "undecided" for h in small["history"])
    assert small["delta"] <= task["delta"]
    assert "--max-pieces raises" in run.stdout


def test_inflate_parameters_option_grows_those_parameters(kick_plan, tmp_path) -> None:
    """``--parameters`` replaces the task's six: the box file lists exactly the ones given,
    its certificate replays, and a re-plan from it is certified by it."""
    from typer.testing import CliRunner

    from motionspec.cli import app
    from motionspec.replan import Replanner
    from motionspec.result import read_json

    out = tmp_path / "box.json"
    run = CliRunner().invoke(app, ["inflate", str(kick_plan.path), "--parameters",
                                   "L_LAA_L_LFE_joint[2], L_LR_L_LAA_joint[2]", "-q",
                                   "-o", str(out)])
    assert run.exit_code == 0, run.stderr
    doc = read_json(out)
    assert doc["certified"] is True and doc["inflate"]["delta"] > 0
    labels = [p["label"] for p in doc["inflate"]["parameters"]]
    assert labels == ["L_LAA_L_LFE_joint[2]", "L_LR_L_LAA_joint[2]"], labels
    replanner = Replanner.from_file(out, equalities=["ball_contact"])
    assert replanner.labels == ("L_LAA_L_LFE_joint[2]", "L_LR_L_LAA_joint[2]")
    # A contact point of a motion inside the box: reachable, so re-planned (replan falls
    # back to least squares when the SQP from X* stalls on a bound of the box).
    target = replanner.outputs(replanner.to_x(0.5 * replanner.u_upper))
    sol = replanner.replan(target)
    assert sol.ok and replanner.in_box(sol.x)
    assert sol.targets == pytest.approx(target, abs=1e-12)


def test_progress_names_the_term_that_stops_the_box(kick) -> None:
    """Each refuted box names the term (label with file:line), row, instant and excess."""
    problem, x_star = kick
    i = 1 + problem.joints.index("R_LR_R_LAA_joint") * problem.basis.n_free + 2
    spec = InflateSpec((i,), ("R_LR_R_LAA_joint[2]",), tolerance=0.05, seconds=120.0,
                       weights={"lower": [1.0], "upper": [1.0]})
    lines: list[str] = []
    box = inflate(problem, x_star, spec, progress=lines.append)
    refuted = box.counterexamples + [c for c in [box.larger["counterexample"]] if c]
    assert refuted, box.history
    labels = {t.label for t in problem.inequalities}
    assert all(c["term"] in labels for c in refuted), refuted
    said = [line for line in lines if "counterexample" in line or "hull" in line]
    assert len(said) == len(refuted)
    for c, line in zip(refuted, said, strict=True):
        assert c["term"] in line and c["component"] in line
        if c.get("s") is not None:
            assert " at s = " in line and "past its limit by" in line
    assert box.larger["status"] != "certified"
