"""No false certificate: every command that writes or trusts ``certified: true`` re-checks it.

Regression tests of the paths a reliability review found (issue 15): ``inflate`` of an
uncertified plan, ``replan`` from a box file widened by hand, ``verify`` of a result whose
``limits`` were edited; and the classes around them: a plan file whose motion was changed
consistently, a box whose recorded pieces were removed or corrupted, a box of delta 0.

And the soundness of the certificate forms (issue 22): every CasADi operation is classified
for the taylor backend's derivative-based forms; an ``atan2`` row across its branch cut and
a row that declares itself continuously differentiable but has a kink are not certified
(both were, with the forms used across the jump or the kink); an enclosure made too tight on
purpose is refused by the sample guard of the certify core, in ``certify``, ``replay`` and
``motionspec verify``. The plugin rows live on a one-joint task (fast to compile).
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from conftest import KICK, task_copy
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.constraints.base import Inequality
from motionspec.errors import CertificateContradicted, NotCertifiedError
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


# ------------------------------------------------------- forms across jumps and kinks (22)


def test_every_casadi_operation_is_classified() -> None:
    """Each ``casadi.OP_*`` code is in exactly one table of backends/smooth.py (a code a new
    CasADi adds fails here until someone argues where it belongs), and every operation the
    interval engine implements is SAFE or BRANCH, never silently OTHER."""
    import casadi as ca

    from motionspec.backends import smooth
    from motionspec.interval.tape import supported_operations

    codes = {getattr(ca, n): n for n in dir(ca)
             if n.startswith("OP_") and isinstance(getattr(ca, n), int)}
    tables = (smooth.SAFE, smooth.BRANCH, smooth.OTHER)
    for code, name in codes.items():
        holders = [t for t in tables if code in t]
        assert len(holders) == 1, f"{name} is in {len(holders)} tables of backends/smooth.py"
        assert holders[0][code].strip(), f"{name} has no reason"
    assert set().union(*tables) <= set(codes), "a table names a code CasADi does not have"
    engine = {getattr(ca, n) for n in supported_operations()}
    assert not engine & set(smooth.OTHER), "an implemented operation is left unclassified"


def _one_joint_problem(folder: Path, cls: type, params: str, name: str):
    """A task planning one joint (the left knee), whose only inequality is ``cls`` (no
    ground: the knee's test motion swings the foot through the floor)."""
    from conftest import ROBOT_FILE

    from motionspec.registry import Registry
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task

    text = f"""name: {name}
robot: {ROBOT_FILE.as_posix()}
support: right
joints: [L_LFE_L_KN_joint]
basis: {{degree: 5, coefficients: 5, start: [velocity, acceleration],
        end: [velocity, acceleration]}}
duration: {{initial: 1.0 s, min: 0.3 s, max: 3.0 s}}
cost: [{{type: torque_squared}}]
ground: none
inequalities:
  - {{type: {cls.type}, {params}}}
backend: {{name: taylor, points: 20, intervals: 40}}
"""
    path = folder / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    registry = Registry("motionspec.constraints")
    registry.register(cls.type, cls)
    return compile_task(load_task(path, constraint_registry=registry))


#: The knee's motion of these tests: q from 0 to 2 rad (X = [T, P]).
ONE_JOINT_X = np.array([1.0, 0.0, 0.5, 1.0, 1.5, 2.0])


class _OneRow(Inequality):
    """A test plugin: one state-dependent row ``value <= limit`` (subclasses give value)."""

    params_schema: ClassVar[dict] = {
        "type": "object", "required": ["limit"],
        "properties": {"limit": {"type": "number"}, "gain": {"type": "number"},
                       "centre": {"type": "number"}},
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.components = (self.type,)
        self.lower = np.array([-np.inf])
        self.upper = np.array([float(spec.params["limit"])])


class WrappedAngle(_OneRow):
    """``atan2(sin(k q), cos(k q))``: k q wrapped to (-pi, pi], a jump of 2 pi at k q = pi."""

    type: ClassVar[str] = "wrapped_angle"
    family: ClassVar[str] = "wrapped"

    def state_values(self, state):
        import casadi as ca

        a = float(self.spec.params["gain"]) * state.q[0]
        return ca.atan2(ca.sin(a), ca.cos(a))


class LyingBumps(_OneRow):
    """``2|d| - d - 1000 d^2`` (d = q - centre): two bumps beside a V-shaped kink, declared
    continuously differentiable, which it is not."""

    type: ClassVar[str] = "lying_bumps"
    family: ClassVar[str] = "bumps"
    continuously_differentiable: ClassVar[bool] = True

    def state_values(self, state):
        import casadi as ca

        d = state.q[0] - float(self.spec.params["centre"])
        return 2 * ca.fabs(d) - d - 1000 * d * d


def _dense_max(problem, x, s_lo=0.0, s_hi=1.0, n=200_001) -> float:
    from conftest import certificate_rows

    return float(certificate_rows(problem, x, np.linspace(s_lo, s_hi, n)).max())


def test_an_atan2_row_across_its_branch_cut_is_not_certified(tmp_path: Path) -> None:
    """k q crosses pi once; the limit pi - 0.0016 is passed only just before the jump (the
    issue's case: the forms across the cut gave a bound of -0.073 and a certificate)."""
    from motionspec.backends.taylor import TaylorBackend
    from motionspec.certification import certify

    problem = _one_joint_problem(tmp_path, WrappedAngle, "gain: 2.0, limit: 3.14", "cut")
    backend = TaylorBackend(problem)
    x = ONE_JOINT_X
    assert _dense_max(problem, x) > 0  # truly unsafe
    cert = certify(problem, x, x, backend, intervals=40)
    assert not cert.certified
    # Every interval holding the cut, centred on either side of it, encloses the samples.
    s = np.linspace(0, 1, 200_001)
    from conftest import certificate_rows
    g = certificate_rows(problem, x, s)[:, 0]
    cut = float(s[np.argmax(g)])
    lo, hi = next(span for span in problem.basis.spans if span[0] < cut < span[1])
    for a, b in [(cut - 1e-3, cut + 4e-3), (cut - 4e-3, cut + 1e-3), (cut - 1e-2, cut + 2e-2)]:
        a, b = max(a, lo), min(b, hi)
        upper = backend.enclose(x, x, np.array([[a, b]])).upper[0, 0]
        assert _dense_max(problem, x, a, b, 20_001) <= upper, (a, b, upper)
    # Away from the cut (k q stays below pi) the same row is certified, and truly safe.
    safe = _one_joint_problem(tmp_path, WrappedAngle, "gain: 1.2, limit: 3.0", "nocut")
    assert certify(safe, x, x, TaylorBackend(safe), intervals=40).certified
    assert _dense_max(safe, x) <= 0


def test_a_row_declared_c1_with_a_kink_is_not_falsely_certified(tmp_path: Path) -> None:
    """The left bump passes the limit by 1.25e-3, between pieces centred on the shallow arm:
    trusting the declaration, the forms gave a bound of -1.7e-5 and a certificate."""
    from motionspec.backends.taylor import TaylorBackend
    from motionspec.certification import certify

    problem = _one_joint_problem(tmp_path, LyingBumps, "centre: 0.7, limit: 0.001", "bumps")
    backend = TaylorBackend(problem)
    x = ONE_JOINT_X
    assert backend.rough[0]  # the declaration does not exempt it
    assert _dense_max(problem, x) > 1e-3
    assert not certify(problem, x, x, backend, intervals=40).certified


def _monkeypatched_too_tight(monkeypatch, backend_cls, by: float) -> None:
    """Every upper bound the backend proves, ``by`` too low (a deliberately broken
    enclosure)."""
    from motionspec.backends.base import Enclosure

    original = backend_cls.enclose

    def enclose(self, x_lo, x_hi, intervals):
        enc = original(self, x_lo, x_hi, intervals)
        return Enclosure(enc.intervals, enc.lower, enc.upper - by, enc.verified)

    monkeypatch.setattr(backend_cls, "enclose", enclose)


@pytest.mark.parametrize("backend", ["taylor", "interval"])
def test_a_too_tight_enclosure_is_refused_by_the_sample_guard(tmp_path, monkeypatch,
                                                              backend) -> None:
    from motionspec.backends.interval import IntervalBackend
    from motionspec.backends.taylor import TaylorBackend
    from motionspec.certification import certify, replay

    cls = {"taylor": TaylorBackend, "interval": IntervalBackend}[backend]
    problem = _one_joint_problem(tmp_path, WrappedAngle, "gain: 1.2, limit: 3.0", "tight")
    x = ONE_JOINT_X
    honest = certify(problem, x, x, cls(problem), intervals=40)
    assert honest.certified and honest.tree is not None
    _monkeypatched_too_tight(monkeypatch, cls, by=1.0)
    with pytest.raises(CertificateContradicted, match=r"certificate contradicted by a "
                       r"sample at s = [0-9.e-]+, term 'wrapped_angle <= 3'"):
        certify(problem, x, x, cls(problem), intervals=40)
    box_lo, box_hi = x - 1e-3, x + 1e-3
    with pytest.raises(CertificateContradicted):
        certify(problem, box_lo, box_hi, cls(problem), intervals=40,
                split_box=box_hi - box_lo)
    with pytest.raises(CertificateContradicted):
        replay(problem, x, x, cls(problem), honest.tree)


def test_verify_refuses_a_certificate_a_sample_contradicts(kick_plan, monkeypatch) -> None:
    """``motionspec verify`` of the kick with its taylor backend broken: exit 1, one line."""
    from motionspec.backends.taylor import TaylorBackend

    _monkeypatched_too_tight(monkeypatch, TaylorBackend, by=1e3)
    run = invoke("verify", str(kick_plan.path), "--samples", "2000")
    assert run.exit_code == 1, run.stdout
    _one_line_error(run, "certificate contradicted by a sample at s =")

# ------------------------------------------- verify believes its own samples (issue 22.3)


def test_verify_fails_on_a_dense_sample_past_a_limit(kick_plan, monkeypatch) -> None:
    """A certificate that says proven (an unsound plugin, a poisoned cache: here the
    certificate of the plan's own X*, handed back for a faster motion) is not the last word:
    a dense sample past a limit fails, naming the term, the instant and the excess."""
    import motionspec.verification as verify_module

    problem = kick_plan.result.problem
    fast = _retimed(kick_plan.doc, 0.31)
    worst = margins(problem, np.asarray(fast["decision"]["x"]), np.linspace(0, 1, 2001))
    assert worst.worst["velocity"] < 0  # the motion is unsafe
    real = verify_module.certify
    x_star = np.asarray(kick_plan.doc["decision"]["x"])

    def poisoned(problem, x_lo, x_hi, engine, **kw):
        return real(problem, x_star, x_star, engine, **kw)

    monkeypatch.setattr(verify_module, "certify", poisoned)
    edited = _write_beside(kick_plan.path, "poisoned.json", fast)
    run = invoke("verify", str(edited), "--samples", "2000")
    assert run.exit_code == 1, run.stdout
    line = next(x for x in run.stdout.splitlines() if x.startswith("dense samples past"))
    assert re.search(r"worst \w+\[\w+\] of joint_\w+ \(inequalities\[\d\]\) at t = "
                     r"[\d.]+ s, by [\d.e+-]+ (rad/s|rad|N m)$", line), line
    assert "certified: false" in run.stdout


def _windowed_task(folder: Path, window: str = "[0.4, 0.6]") -> Path:
    """The kick with two windowed terms the kick's motion keeps inside the window and
    breaks outside it (a ZMP band and a knee torque bound)."""
    return task_copy(folder, "  - {type: zmp}", "  - {type: zmp}\n"
                     f"  - {{name: zmp_window, type: zmp, x: [-2 cm, -0.5 cm], during: {window}}}"
                     "\n  - {name: knee_window, type: joint_torque, limits: "
                     f"{{R_LFE_R_KN_joint: 1 N m}}, during: {window}}}",
                     name=f"windowed{window.count('0.0')}.yaml")


def _as_result_of(doc: dict, task_path: Path) -> dict:
    """The plan document re-targeted at another task of the same robot: what a plan of
    that task with the same motion would say (task record, limits with their terms)."""
    from motionspec.contract import limit_terms
    from motionspec.result import limits_of, term_sources
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task

    task = load_task(task_path)
    problem = compile_task(task)
    doc = copy.deepcopy(doc)
    doc["task"].update(file=str(task_path), sha256=task.sha256, spec=task.raw,
                       terms=term_sources(task), name=task.name)
    doc["limits"] = json.loads(json.dumps({**limits_of(problem),
                                           "terms": limit_terms(problem)}))
    return doc


def test_verify_applies_windows_as_the_certificate_does(kick_plan, tmp_path) -> None:
    from motionspec.motion import Motion

    task = _windowed_task(tmp_path)
    doc = _as_result_of(kick_plan.doc, task)
    # The file's tables drop the window: over the whole motion they would be broken.
    assert doc["limits"]["zmp"]["x"] == pytest.approx([-0.02, -0.005], rel=1e-12)
    s = np.linspace(0, 1, 2001)
    motion = Motion.from_document(doc, kick_plan.path)
    _, _, zmp = motion.dynamics_at(s)
    outside = (s < 0.4) | (s > 0.6)
    assert zmp[0][outside].max() > -0.005 and zmp[0][~outside].max() < -0.005
    result = _write_beside(kick_plan.path, "windowed.json", doc)
    run = invoke("verify", str(result), "--samples", "4000")
    assert run.exit_code == 0, run.stdout
    assert "zmp_window, knee_window" in run.stdout and "dense samples past" not in run.stdout
    assert "nan" not in run.stdout  # every family has a row, contact included
    # The same terms checked through --task, and a window that holds where the motion
    # breaks them: refused, by the dense samples too.
    run = invoke("verify", str(kick_plan.path), "--task", str(task), "--samples", "4000")
    assert run.exit_code == 0 and "nan" not in run.stdout, run.stdout
    wide = _windowed_task(tmp_path, "[0.0, 0.6]")
    run = invoke("verify", str(kick_plan.path), "--task", str(wide), "--samples", "4000")
    assert run.exit_code == 1, run.stdout
    assert re.search(r"dense samples past a limit: \d+; worst .* of (zmp|knee)_window at t",
                     run.stdout), run.stdout
    # A file whose window was edited away is not the task's contract.
    doc["limits"]["terms"][4]["during"] = [0.0, 1.0]
    run = invoke("verify", str(_write_beside(kick_plan.path, "window_edited.json", doc)),
                 "--samples", "2000")
    assert run.exit_code == 1
    assert "contract differs from the task: limits.terms[4]" in run.stdout


# --------------------------------------- every contract field is checked (issue 22.4)


def _independent_torque_excess(doc: dict, urdf: Path) -> float:
    """The largest torque past the task's limits of the motion as the file describes it
    (its URDF, its locked joints), by pinocchio's RNEA on the free-flyer model."""
    from conftest import joint_state
    from test_dynamics import reference

    s = np.linspace(0, 1, 101)
    q, qd, qdd = joint_state(doc, s)
    joints = doc["trajectory"]["joints"]
    limits = doc["limits"]["torque"]
    worst = -np.inf
    for k in range(len(s)):
        tau, _ = reference(urdf, doc["robot"]["support_frame"], joints, doc["robot"]["locked"],
                           q[:, k], qd[:, k], qdd[:, k])
        for j, name in enumerate(joints):
            lo, hi = limits[name]
            worst = max(worst, tau[j] - hi, lo - tau[j])
    return float(worst)


def _heavier_urdf(folder: Path) -> Path:
    from conftest import URDF

    text = URDF.read_text(encoding="utf-8")
    heavier = re.sub(r'(<mass\s+value=")([^"]+)(")',
                     lambda m: f"{m[1]}{3 * float(m[2])!r}{m[3]}", text)
    assert heavier != text
    out = folder / "hoap3_x3.urdf"
    out.write_text(heavier, encoding="utf-8")
    return out


def _locked_edit(d: dict, _: Path) -> None:
    d["robot"]["locked"].update(WAIST_CHEST_joint=0.9, CHEST_L_SFE_joint=-1.5,
                                CHEST_R_SFE_joint=-1.5)


def _urdf_edit(d: dict, folder: Path) -> None:
    d["robot"]["urdf"] = str(_heavier_urdf(folder))


CONTRACT_EDITS: dict[str, tuple[Callable[[dict, Path], None], str]] = {
    "locked chest and shoulders": (_locked_edit, "robot.locked."),
    "urdf with every mass x3": (_urdf_edit, "robot.urdf"),
    "urdf sha256": (lambda d, _: d["robot"].update(urdf_sha256="0" * 64),
                    "robot.urdf_sha256"),
    "urdf sha256 dropped": (lambda d, _: d["robot"].pop("urdf_sha256"), "robot.urdf_sha256"),
    "a locked joint dropped": (lambda d, _: d["robot"]["locked"].pop("H_PAN_H_TILT_joint"),
                               "robot.locked.H_PAN_H_TILT_joint"),
    "support frame": (lambda d, _: d["robot"].update(support_frame="L_SOLE"),
                      "robot.support_frame"),
    "extra frame": (lambda d, _: d["robot"].update(extra_frames=[
        {"name": "TOE", "parent": "R_SOLE", "xyz": [0.1, 0, 0], "rpy": [0, 0, 0]}]),
        "robot.extra_frames[0]"),
    "limits.terms dropped": (lambda d, _: d["limits"].pop("terms"), "limits.terms"),
    "a term's bound": (lambda d, _: d["limits"]["terms"][2]["bounds"].update(
        R_LFE_R_KN_joint=[-45.0, 45.0]), "limits.terms[2]"),
}


@pytest.mark.parametrize("name", list(CONTRACT_EDITS))
def test_verify_names_a_contract_field_the_task_does_not_give(kick_plan, tmp_path,
                                                              name) -> None:
    from conftest import URDF

    edit, field_path = CONTRACT_EDITS[name]
    doc = copy.deepcopy(kick_plan.doc)
    edit(doc, tmp_path)
    if name in ("locked chest and shoulders", "urdf with every mass x3"):
        # The attack is real: the motion the file describes breaks the torque limits.
        urdf = Path(doc["robot"]["urdf"]) if Path(doc["robot"]["urdf"]).is_absolute() else URDF
        assert _independent_torque_excess(kick_plan.doc, URDF) < 0
        assert _independent_torque_excess(doc, urdf) > 1.0
    edited = _write_beside(kick_plan.path, f"contract_{name.replace(' ', '_')}.json", doc)
    run = invoke("verify", str(edited), "--samples", "2000")
    assert run.exit_code == 1, run.stdout + run.stderr
    lines = [x for x in run.stdout.splitlines() if x.startswith("contract differs")]
    assert len(lines) == 1 and f"contract differs from the task: {field_path}" in lines[0], \
        run.stdout
    assert "certified: false" in run.stdout


def test_replan_refuses_a_box_whose_robot_was_edited(kick_box: Path, tmp_path: Path) -> None:
    doc = read_json(kick_box)
    _locked_edit(doc, tmp_path)
    bad = _write_beside(kick_box, "box_locked.json", doc)
    out = tmp_path / "replanned.json"
    run = invoke("replan", str(bad), "--set", "ball.x=1.01cm", "-o", str(out))
    assert run.exit_code == 2, run.stdout
    _one_line_error(run, "robot.locked.", "not the task's contract")
    assert not out.exists()


def _with_duration(doc: dict, lower: float) -> dict:
    """The box with its duration moving down to ``lower`` (in inflate.parameters only:
    box.parameters holds control points, never the duration)."""
    doc = copy.deepcopy(doc)
    t_star = doc["decision"]["x"][0]
    doc["inflate"]["parameters"].append({"label": "T", "x_index": 0, "optimal": t_star,
                                         "lower": lower, "upper": t_star})
    return doc


def test_verify_reads_a_box_as_replan_does(kick_box: Path, tmp_path: Path) -> None:
    doc = read_json(kick_box)
    problem = Replanner.from_file(kick_box).problem
    x = np.asarray(doc["decision"]["x"], dtype=float)
    x[0] = 0.30
    assert margins(problem, x, np.linspace(0, 1, 2001)).worst["velocity"] < -0.5
    faster = _write_beside(kick_box, "box_T030.json", _with_duration(doc, 0.30))
    run = invoke("verify", str(faster), "--box-motions", "4")
    assert run.exit_code == 1, run.stdout + run.stderr
    assert "certified: false" in run.stdout
    run = invoke("replan", str(faster), "--set", "ball.x=1.01cm", "-o", str(tmp_path / "r.json"))
    assert run.exit_code == 2 and not (tmp_path / "r.json").exists()
    # Out of the task's duration range: refused on reading, by both, with the same line.
    short = _write_beside(kick_box, "box_T020.json", _with_duration(doc, 0.20))
    for args in (["verify", str(short)], ["replan", str(short), "-o", str(tmp_path / "r.json")]):
        run = invoke(*args)
        assert run.exit_code == 2, run.stdout
        _one_line_error(run, "inflate.parameters[6]", "leaves the task's")
    # Widened in inflate.parameters alone (box.parameters, the contract, as it was).
    wide = copy.deepcopy(doc)
    p = wide["inflate"]["parameters"][0]
    p["upper"] = p["optimal"] + 10 * (p["upper"] - p["optimal"])
    wide_path = _write_beside(kick_box, "box_inflate_only.json", wide)
    for args in (["verify", str(wide_path)],
                 ["replan", str(wide_path), "-o", str(tmp_path / "r.json")]):
        run = invoke(*args)
        assert run.exit_code == 2, run.stdout
        _one_line_error(run, "box.parameters[", "does not match inflate.parameters")
    assert not (tmp_path / "r.json").exists()


def test_verify_prints_what_it_checked_against(kick_plan) -> None:
    run = invoke("verify", str(kick_plan.path), "--samples", "2000")
    assert run.exit_code == 0, run.stdout
    assert (f"checked against: task file {KICK.resolve()} (sha256 "
            f"{kick_plan.doc['task']['sha256']})") in run.stdout
    doc = copy.deepcopy(kick_plan.doc)
    doc["task"]["file"] = str(ROOT / "tasks" / "gone_for_the_print.yaml")
    gone = _write_beside(kick_plan.path, "task_gone_print.json", doc)
    run = invoke("verify", str(gone), "--samples", "2000")
    assert run.exit_code == 0, run.stdout
    line = next(x for x in run.stdout.splitlines() if x.startswith("checked against:"))
    assert line.startswith(f"checked against: the task embedded in {gone} (task.spec;")
    assert re.search(r"sha256 [0-9a-f]{64} of its JSON$", line), line
    assert "/tmp" not in line.replace(str(gone), "")  # no deleted temporary copy


# ------------------------------------------------------- term versions (issue 22.7)


def test_verify_says_when_a_term_comes_from_another_version(kick_plan) -> None:
    doc = copy.deepcopy(kick_plan.doc)
    k = next(i for i, t in enumerate(doc["task"]["terms"]) if t["type"] == "joint_torque")
    doc["task"]["terms"][k]["version"] = "0.0.1"
    old = _write_beside(kick_plan.path, "old_version.json", doc)
    run = invoke("verify", str(old), "--samples", "2000")
    assert run.exit_code == 1, run.stdout
    assert f"another version: task.terms[{k}]: inequalities type 'joint_torque'" in run.stdout
    assert "planned with motionspec 0.0.1" in run.stdout
    run = invoke("verify", str(old), "--samples", "2000", "--accept-versions")
    assert run.exit_code == 0, run.stdout
    assert f"accepted: task.terms[{k}]" in run.stdout


# ------------------------------------------ an atlas re-plans only its own boxes (22.5)


KEY = "0123456789abcdef"  # an atlas box's key: 16 hex digits
BOX, REACH = f"{KEY}.box.json", f"{KEY}.reach.json"


def _atlas(folder: Path, box: Path, reach: dict | None = None) -> Path:
    """A one-box atlas of the kick around ``box`` (written by hand: no Dask build), its
    outer hull wide, so that the box is tried for any target near the kick's."""
    from motionspec.atlas.file import _validate
    from motionspec.result import relative_path

    boxes = folder / "boxes"
    boxes.mkdir(parents=True, exist_ok=True)
    doc = read_json(box)
    # The box's own paths (its task, its URDF), re-anchored on its place in the atlas.
    for section, key in (("task", "file"), ("robot", "urdf")):
        doc[section][key] = relative_path(box.parent / doc[section][key], boxes)
    write_json(doc, boxes / BOX)
    if reach is not None:
        (boxes / REACH).write_text(json.dumps(reach), encoding="utf-8")
    atlas = {
        "format": "motionspec.atlas/1", "kind": "atlas", "created": "2026-12-21T00:00:00+00:00",
        "motionspec_version": "0", "task": {"name": "hoap3_kick",
                                            "file": relative_path(KICK, folder),
                                            "sha256": hashlib.sha256(KICK.read_bytes()
                                                                     ).hexdigest()},
        "ranges": [{"name": "ball.x", "lower": 0.009, "upper": 0.011, "points": 2}],
        "equalities": None,
        "boxes": [{"key": KEY, "seed": {"ball.x": 0.01}, "box_file": f"boxes/{BOX}",
                   "reach_file": f"boxes/{REACH}", "plan_file": f"boxes/{KEY}.plan.json",
                   "delta": 0.1, "covered": [], "covered_centres": [], "covered_probes": [],
                   "outer_hull": {"lower": [-1.0], "upper": [1.0]}, "resumed": False}],
        "failed": [], "coverage": {"share": 0.0, "covered": 0, "grid_targets": 2, "cells": 1,
                                   "centres_covered": 0, "probes": 0, "probes_covered": 0,
                                   "meaning": "by hand"},
        "holes": [], "build": {"box_seconds": 1.0, "max_boxes": 1, "batch": 1, "workers": 1,
                               "rounds": 1, "elapsed": 0.0}}
    _validate(atlas, "atlas.json")
    (folder / "atlas.json").write_text(json.dumps(atlas), encoding="utf-8")
    return folder


@pytest.fixture(scope="module")
def free_yaw_box(tmp_path_factory) -> Path:
    """A certified box (delta 0: X* alone) of the free-yaw kick: same robot, joints,
    basis and targets as the kick, its hip yaws free (the optimum yaws one to 90 deg)."""
    from conftest import FREE_YAW

    from motionspec.planning import plan
    from motionspec.result import plan_document
    from motionspec.spec import load_task

    folder = tmp_path_factory.mktemp("free_yaw")
    result = plan(load_task(FREE_YAW))
    plan_path = folder / "plan.json"
    plan_doc = plan_document(result, plan_path)
    write_json(plan_doc, plan_path)
    problem = result.problem
    spec = dataclasses.replace(inflate_spec(problem, result.x), seconds=1e-6)
    box = inflate(problem, result.x, spec)
    out = folder / "box.json"
    doc = box_document(plan_doc, box, problem, out, plan_path)
    assert doc["certified"]
    write_json(doc, out)
    return out


def test_an_atlas_refuses_a_box_of_another_task(kick_box, free_yaw_box, tmp_path) -> None:
    import math

    out = tmp_path / "replanned.json"
    own = _atlas(tmp_path / "own", kick_box)
    run = invoke("replan", str(own), "--set", "ball.x=1.005cm", "-o", str(out), "-q")
    assert run.exit_code == 0, run.stderr
    out.unlink()
    # The other task's box is certified for its own task, and unsafe for the atlas's: its
    # hip yaw is far past the kick's 10 deg limit.
    other = read_json(free_yaw_box)
    assert Replanner.from_file(free_yaw_box).recheck is not None
    yaw = max(abs(v) for j, row in zip(other["trajectory"]["joints"],
                                       other["trajectory"]["control_points"], strict=True)
              if j.startswith("WAIST_") and j.endswith("_LR_joint") for v in row)
    assert yaw - math.radians(10) > 1.0
    swapped = _atlas(tmp_path / "swapped", free_yaw_box)
    swapped_box = json.loads((swapped / "boxes" / BOX).read_text())
    assert swapped_box["task"]["name"] == "hoap3_kick_free_yaw"
    run = invoke("replan", str(swapped), "--set", "ball.x=1cm", "-o", str(out))
    assert run.exit_code == 2, run.stdout + run.stderr
    _one_line_error(run, BOX, "another task")
    assert not out.exists()


def test_an_atlas_refuses_a_bad_reach_file(kick_box, tmp_path) -> None:
    out = tmp_path / "replanned.json"
    truncated = _atlas(tmp_path / "truncated", kick_box, reach={})
    (truncated / "boxes" / REACH).write_text('{"sub_boxes": {"outputs_lo',
                                                       encoding="utf-8")
    run = invoke("replan", str(truncated), "--set", "ball.x=1cm", "-o", str(out))
    assert run.exit_code == 2, run.stdout + run.stderr
    _one_line_error(run, REACH, "not a valid reach file")
    # A reach file of a box with another number of parameters (5, the box moves 6).
    m = len(read_json(kick_box)["inflate"]["parameters"])
    reach = {"sub_boxes": {"outputs_lower": [[-1.0]], "outputs_upper": [[1.0]],
                           "parameters_lower": [[0.0] * (m - 1)],
                           "parameters_upper": [[0.0] * (m - 1)], "replannable": [True]},
             "replannable": {"samples": []}}
    shaped = _atlas(tmp_path / "shaped", kick_box, reach=reach)
    run = invoke("replan", str(shaped), "--set", "ball.x=1.3cm", "-o", str(out))
    assert run.exit_code == 2, run.stdout + run.stderr
    _one_line_error(run, REACH, "sub_boxes.parameters_lower", f"{m - 1} parameters")
    assert not out.exists()
