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
import json
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.constraints.base import Inequality
from motionspec.errors import CertificateContradicted, NotCertifiedError
from motionspec.evaluate import margins
from motionspec.inflate import inflate, inflate_spec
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
    from motionspec.plan import plan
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
    """A task planning one joint (the left knee), whose only inequality is ``cls``."""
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
    from motionspec.certify import certify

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
    from motionspec.certify import certify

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
    from motionspec.certify import certify, replay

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
