"""One term model: a term registered by hand reaches planning, certificates and sampling.

A plugin linear term with a finite LOWER bound (the built-in hull rows only have upper ones)
pins the soundness bug where certificates read ``upper`` alone; the same term, with no
``state_values``, is sampled as its rows by :func:`motionspec.evaluate.margins`, which no
longer branches on family names.
"""

from __future__ import annotations

import re
from typing import ClassVar

import numpy as np
import pytest
from conftest import FREE_YAW, task_copy

from motionspec.backends.taylor import TaylorBackend
from motionspec.certification import certify
from motionspec.constraints.base import Inequality, LinearRows
from motionspec.evaluate import margins
from motionspec.registry import Registry
from motionspec.sip.problem import compile_task
from motionspec.spec import load_task


class DurationAtLeast(Inequality):
    """``T >= min`` as one linear row with a finite lower bound (a test plugin)."""

    type: ClassVar[str] = "duration_at_least"
    family: ClassVar[str] = "duration"
    unit: ClassVar[str] = "s"
    linear: ClassVar[bool] = True
    params_schema: ClassVar[dict] = {
        "type": "object", "required": ["min"],
        "properties": {"min": {"type": "number", "exclusiveMinimum": 0}},
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.components = ("T",)
        self.lower = np.array([float(spec.params["min"])])
        self.upper = np.array([np.inf])

    def linear_rows(self, shrink: float = 0.0) -> LinearRows:
        row = np.zeros((1, self.ctx.n_x))
        row[0, 0] = 1.0
        return LinearRows(row, self.lower.copy(), self.upper.copy(), (0,), ((0.0, 1.0),))


def _problem(folder, minimum: float):
    registry = Registry("motionspec.constraints")
    registry.register(DurationAtLeast.type, DurationAtLeast)
    task = task_copy(folder, "- {type: zmp} ",
                     f"- {{type: duration_at_least, min: {minimum!r}}}\n  - {{type: zmp}} ",
                     name=f"kick_{minimum}.yaml")
    spec = load_task(task, constraint_registry=registry)
    return compile_task(spec)  # the registry travels with the task: not passed again


@pytest.mark.parametrize("margin", [-0.05, 0.05])
def test_a_hand_registered_lower_bound_is_certified_only_when_it_holds(kick_plan, tmp_path,
                                                                       margin):
    x = np.asarray(kick_plan.doc["decision"]["x"], dtype=float)
    problem = _problem(tmp_path, float(x[0]) + margin)  # min = T* -/+ 50 ms
    assert [t.type for t in problem.inequalities].count("duration_at_least") == 1
    cert = certify(problem, x, x, TaylorBackend(problem))
    holds = margin < 0
    assert cert.linear["duration"] <= 0 if holds else cert.linear["duration"] > 0.04
    assert cert.certified is holds
    # Sampling reads the term's rows (it has no state_values), whatever its family.
    m = margins(problem, x, np.linspace(0, 1, 11))
    assert m.worst["duration"] == pytest.approx(-margin, abs=1e-12)
    assert m.where["duration"][0] == "T (row 0)"
    assert (m.violations["duration"] > 0) is not holds


def _peak_torque(kick_plan) -> tuple[str, float]:
    problem = kick_plan.result.problem
    x = np.asarray(kick_plan.doc["decision"]["x"], dtype=float)
    from motionspec.evaluate import state_values

    tau = next(v for label, v in state_values(problem, x, np.linspace(0, 1, 4001)).items()
               if label.startswith("joint_torque"))
    j = int(np.argmax(np.abs(tau).max(axis=0)))
    return problem.joints[j], float(np.abs(tau[:, j]).max())


def _verify_against(kick_plan, folder, name: str, limit: float):
    from typer.testing import CliRunner

    from motionspec.cli import app

    joint, _ = _peak_torque(kick_plan)
    task = task_copy(folder, "- {type: joint_torque}",
                     f"- {{name: {name}, type: joint_torque, limits: {{{joint}: {limit!r} N m}}}}",
                     name=f"{name}.yaml")
    return CliRunner().invoke(app, ["verify", str(kick_plan.path), "--task", str(task),
                                    "--samples", "2000"])


def test_verify_against_another_task_names_the_violated_term(kick_plan, tmp_path) -> None:
    _, peak = _peak_torque(kick_plan)
    run = _verify_against(kick_plan, tmp_path, "tight_torque", peak - 0.05)
    assert run.exit_code == 1, run.stdout + run.stderr
    assert "not proven: tight_torque" in run.stdout
    assert "tight_torque" in run.stdout.split("re-checked terms (")[1]
    run = _verify_against(kick_plan, tmp_path, "loose_torque", peak + 0.05)
    assert run.exit_code == 0, run.stdout + run.stderr


def test_verify_against_a_task_of_other_joints_is_refused(kick_plan, tmp_path) -> None:
    from typer.testing import CliRunner

    from motionspec.cli import app

    other = task_copy(tmp_path, "  coefficients: 5\n", "  coefficients: 6\n",
                      name="other.yaml")
    run = CliRunner().invoke(app, ["verify", str(kick_plan.path), "--task", str(other),
                                   "--samples", "2000"])
    assert run.exit_code == 2, run.stdout + run.stderr
    assert "basis" in run.stderr and "Traceback" not in run.stderr


POSTURE = ("support: right", "support: right\nposture: {start: {WAIST_L_LR_joint: 10 deg, "
           "WAIST_R_LR_joint: -10 deg}, end: {WAIST_L_LR_joint: 10 deg}}")


def test_the_fixed_start_and_end_posture_holds_in_the_result(tmp_path) -> None:
    import math

    from conftest import splines_of
    from typer.testing import CliRunner

    from motionspec.cli import app
    from motionspec.result import read_json

    # The free-yaw kick: the sagittal kick's hip yaws are narrowed to +-10 deg, so pinning
    # both at that limit at the start leaves its grid NLP no feasible kick.
    task = task_copy(tmp_path, *POSTURE, name="posture.yaml", source=FREE_YAW)
    out = tmp_path / "plan.json"
    run = CliRunner().invoke(app, ["plan", str(task), "-o", str(out), "-q"])
    assert run.exit_code == 0, run.stderr
    doc = read_json(out)
    splines = dict(zip(doc["trajectory"]["joints"], splines_of(doc), strict=True))
    for joint, s, angle in (("WAIST_L_LR_joint", 0.0, 10), ("WAIST_R_LR_joint", 0.0, -10),
                            ("WAIST_L_LR_joint", 1.0, 10)):
        assert abs(float(splines[joint](s)) - math.radians(angle)) <= 1e-9
    assert doc["certified"] is True
    # The right hip yaw is free at the end: the optimiser moves it off its start.
    assert abs(float(splines["WAIST_R_LR_joint"](1.0)) - math.radians(-10)) > 1e-6


@pytest.mark.parametrize("posture,field", [
    ("{start: {NOPE_joint: 10 deg}}", "posture.start.NOPE_joint"),
    ("{start: home}", "posture.start"),
    ("{begin: rest}", "posture"),
    ("{start: {WAIST_L_LR_joint: 10}}", "posture.start.WAIST_L_LR_joint"),
])
def test_a_bad_posture_is_one_line_naming_the_field(tmp_path, posture, field) -> None:
    from typer.testing import CliRunner

    from motionspec.cli import app

    task = task_copy(tmp_path, "support: right", f"support: right\nposture: {posture}",
                     name="bad.yaml")
    run = CliRunner().invoke(app, ["validate", str(task)])
    assert run.exit_code == 2, run.stdout
    line = run.stderr.strip()
    assert "\n" not in line and "Traceback" not in line
    # File, line where the loader knows it (a range checked against the URDF has none).
    at = task.read_text().splitlines().index("posture: " + posture) + 1
    assert re.search(rf"bad\.yaml(:{at})?: {re.escape(field)}", line), line


def test_a_box_cannot_move_a_fixed_posture(tmp_path) -> None:
    from typer.testing import CliRunner

    from motionspec.cli import app

    task = task_copy(tmp_path, "support: right",
                     "support: right\nposture: {end: {L_LFE_L_KN_joint: 20 deg}}",
                     "      index: 2\n", "      index: [2, 4]\n", name="boxfixed.yaml")
    run = CliRunner().invoke(app, ["validate", str(task)])
    assert run.exit_code == 2, run.stdout
    assert "posture.end fixes" in run.stderr


def test_the_public_api_is_exported_lazily() -> None:
    import subprocess
    import sys

    code = ("import sys, motionspec; assert 'casadi' not in sys.modules; "
            "[getattr(motionspec, n) for n in motionspec.__all__]; "
            "from motionspec import compile_task, plan, inflate, Replanner, verify, load_task")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, proc.stderr


class KinkedAngle(Inequality):
    """``max(d, -3 d) <= upper`` with ``d = q_j(t) - c``, written ``2|d| - d``: a row with
    an asymmetric kink where q_j crosses c (a test plugin). A Taylor form centred on the
    shallow arm extrapolates that arm and misses the steep one."""

    type: ClassVar[str] = "kinked_angle"
    family: ClassVar[str] = "kink"
    params_schema: ClassVar[dict] = {
        "type": "object", "required": ["joint", "centre"],
        "properties": {"joint": {"type": "string"}, "centre": {"type": "number"}},
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        self.components = ("kink",)
        self.lower, self.upper = np.array([-np.inf]), np.array([10.0])

    def state_values(self, state):
        import casadi as ca

        j = self.ctx.joints.index(self.spec.params["joint"])
        d = state.q[j] - float(self.spec.params["centre"])
        return 2 * ca.fabs(d) - d


def test_taylor_encloses_a_kinked_row_soundly(kick_plan, tmp_path) -> None:
    """CasADi's second derivative of fabs is 0: a Taylor form over an interval holding the
    kink would cut the V. The backend must fall back to the natural extension there."""
    from motionspec.evaluate import state_values

    x = np.asarray(kick_plan.doc["decision"]["x"], dtype=float)
    problem0 = kick_plan.result.problem
    joint = "L_LFE_L_KN_joint"
    kink = 0.4  # inside the knot span [1/4, 1/2]: intervals around it need no split
    q_mid = float(state_values(problem0, x, np.array([kink]))[
        next(t.label for t in problem0.inequalities if t.type == "joint_position")][
        0, problem0.joints.index(joint)])
    registry = Registry("motionspec.constraints")
    registry.register(KinkedAngle.type, KinkedAngle)
    task = task_copy(tmp_path, "- {type: zmp} ",
                     f"- {{type: kinked_angle, joint: {joint}, centre: {q_mid!r}}}\n"
                     "  - {type: zmp} ", name="kink.yaml")
    problem = compile_task(load_task(task, constraint_registry=registry))
    backend = TaylorBackend(problem)
    _, meta = problem.certificate_function
    row = meta.families.index("kink")
    assert backend.rough[row] and not backend.rough[:row].any()
    widths = np.array([1e-3, 4e-3, 1.6e-2, 6e-2])
    # The far end on the steep arm (3x) and the centre on the shallow one, either way
    # round: a form extrapolating the shallow arm gives 2/3 of the true maximum.
    ivs = np.vstack([np.column_stack([kink - widths, kink + widths / 2]),
                     np.column_stack([kink - widths / 2, kink + widths])])
    upper = backend.enclose(x, x, ivs).upper[:, row]
    for (a, b), bound in zip(ivs, upper, strict=True):
        s = np.linspace(a, b, 401)
        values = state_values(problem, x, s)[next(
            t.label for t in problem.inequalities if t.type == "kinked_angle")][:, 0] - 10.0
        assert values.max() <= bound, (a, b, values.max(), bound)
