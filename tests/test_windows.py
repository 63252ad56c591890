"""Inequality keys every term takes (``during``, ``reserve``) and the ``frame_clearance`` plugin.

The kick's motion (planned once per session) is re-used as a fixed X: its left sole starts
and ends on the ground and is 3 cm up at s = 0.5, so a clearance of a few centimetres holds
in a window around s = 0.5 and fails near the ends. Expected outcomes are computed from
pinocchio's forward kinematics of the URDF, not from the code under test.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import ROBOT_FILE, joint_state, task_copy
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from motionspec import registry
from motionspec.backends.spans import partition
from motionspec.backends.taylor import TaylorBackend
from motionspec.certification import certify
from motionspec.cli import app
from motionspec.errors import SpecError
from motionspec.evaluate import margins
from motionspec.sip.nlp import SAFETY, lift_matrix
from motionspec.sip.problem import compile_task
from motionspec.spec import load_task

TORQUE = "  - {type: joint_torque}\n"
ZMP = "  - {type: zmp}                     # inside the right sole rectangle\n"


def _task(folder: Path, *inequalities: str, name: str = "task.yaml") -> Path:
    """The kick with its torque and ZMP limits replaced by ``inequalities`` (YAML lines)."""
    return task_copy(folder, TORQUE, "".join(f"  - {line}\n" for line in inequalities),
                     ZMP, "", name=name)


def _sole_point(doc: dict, s: np.ndarray, point=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A point fixed in L_SOLE, in the R_SOLE frame at normalised instants, by pinocchio FK
    (``(len(s), 3)``)."""
    model = pin.buildModelFromUrdf(str(ROBOT_FILE.parent / "hoap3.urdf"))
    data = model.createData()
    q = pin.neutral(model)
    for name, value in doc["robot"]["locked"].items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    angles, _, _ = joint_state(doc, s)
    out = []
    for k in range(len(s)):
        for name, value in zip(doc["trajectory"]["joints"], angles[:, k], strict=True):
            q[model.joints[model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(model, data, q)
        rel = data.oMf[model.getFrameId("R_SOLE")].inverse() * data.oMf[
            model.getFrameId("L_SOLE")]
        out.append(rel.act(np.asarray(point, dtype=float)))
    return np.array(out)


def _sole_height(doc: dict, s: np.ndarray) -> np.ndarray:
    """Height of L_SOLE's origin above R_SOLE at normalised instants, by pinocchio FK."""
    return _sole_point(doc, s)[:, 2]


def test_every_inequality_plugin_takes_the_common_keys() -> None:
    for name in registry.constraints().names():
        cls = registry.constraints().get(name)
        if cls.kind == "inequality":
            assert {"during", "reserve"} <= set(cls.params_schema["properties"]), name


@pytest.fixture(scope="module")
def window_case(kick_plan, tmp_path_factory):
    """A clearance that holds inside [0.4, 0.6] and not over the whole motion."""
    _, doc, _ = kick_plan
    window = np.linspace(0.4, 0.6, 401)
    low = float(_sole_height(doc, window).min())
    bound = low - 0.002  # 2 mm under the lowest height in the window
    folder = tmp_path_factory.mktemp("window")
    inside = _task(folder, f"{{type: frame_clearance, frame: L_SOLE, min: {bound!r},"
                   " during: [0.4, 0.6]}", name="inside.yaml")
    whole = _task(folder, f"{{type: frame_clearance, frame: L_SOLE, min: {bound!r}}}",
                  name="whole.yaml")
    x = np.asarray(doc["decision"]["x"])
    return compile_task(load_task(inside)), compile_task(load_task(whole)), x, bound


def test_a_window_is_certified_where_the_whole_motion_is_not(window_case) -> None:
    inside, whole, x, _ = window_case
    cert = certify(inside, x, x, TaylorBackend(inside))
    assert cert.certified, cert.by_family()
    cert = certify(whole, x, x, TaylorBackend(whole))
    assert not cert.certified
    # The sole starts on the ground: the violations found lie outside the window.
    assert cert.violations
    assert all(not 0.4 <= s <= 0.6 for s, *_ in cert.violations)


def test_windows_split_the_partition_and_free_the_grid(window_case) -> None:
    inside, _, x, _ = window_case
    ivs = partition(inside, 100)
    assert {0.4, 0.6} <= set(ivs.ravel().tolist())
    assert np.all(ivs[:, 0] < ivs[:, 1])
    s = np.array([0.0, 0.39, 0.4, 0.5, 0.6, 0.61, 1.0])
    active = inside.active_components(s)[:, 0]
    assert active.tolist() == [False, False, True, True, True, False, False]
    m = margins(inside, x, np.linspace(0, 1, 1001))
    assert m.worst["clearance"] > 0 and m.violations["clearance"] == 0
    assert 0.4 <= m.where["clearance"][1] <= 0.6


def test_reserve_pulls_planning_bounds_in(tmp_path) -> None:
    path = _task(tmp_path, "{type: joint_torque, reserve: 0.1}")
    problem = compile_task(load_task(path))
    term = next(t for t in problem.pointwise if t.type == "joint_torque")
    lo, hi = term.planning_bounds(SAFETY)
    span = term.upper - term.lower
    np.testing.assert_allclose(hi, term.upper - (0.1 + SAFETY) * span)
    np.testing.assert_allclose(lo, term.lower + (0.1 + SAFETY) * span)
    # Certificates keep the real limits.
    assert term.upper.tolist() == [problem.robot.torque_limit(j) for j in term.joints]


@pytest.mark.parametrize(("line", "message"), [
    ("{type: frame_clearance, frame: L_SOLE, min: 1 cm, during: [0.6, 0.2]}",
     r"during: \[0\.6, 0\.2\] is not a time window"),
    ("{type: joint_position, during: [0.1, 0.2]}", r"joint_position holds over the whole"),
    ("{type: frame_clearance, frame: L_SOLE, min: 1 cm, reserve: 0.1}",
     r"reserve: needs two-sided bounds"),
    ("{type: frame_clearance, frame: L_SOLE}", r"frame_clearance needs a bound"),
    ("{type: frame_clearance, frame: L_SOLE, min: 3 cm, max: 1 cm}", r"is not below max"),
    ("{type: frame_clearance, frame: L_SOLE, min: 1 deg}", r"angle unit"),
    ("{type: frame_clearance, frame: NO_SUCH_LINK, min: 1 cm}", r"unknown frame"),
    ("{type: zmp, reserve: 0.7}", r"reserve"),
])
def test_bad_keys_are_one_line_errors(tmp_path, line: str, message: str) -> None:
    path = _task(tmp_path, line)
    run = CliRunner().invoke(app, ["validate", str(path)])
    assert run.exit_code == 2, (run.stdout, run.stderr, run.exception)
    text = run.stderr.strip()
    assert "\n" not in text and str(path.name) in text
    assert re.search(message, text), text


def test_linear_terms_refuse_windows_at_build_time(tmp_path) -> None:
    path = _task(tmp_path, "{type: joint_velocity, during: [0, 0.5]}")
    with pytest.raises(SpecError, match="holds over the whole motion"):
        compile_task(load_task(path))


@pytest.fixture(scope="module")
def corners(kick_plan, tmp_path_factory):
    """Four sole corners, two-sided bounds: a graph with a rotation in it."""
    folder = tmp_path_factory.mktemp("corners")
    path = _task(folder, "{type: frame_clearance, frame: L_SOLE, min: -1 cm, max: 10 cm,"
                 " points: [[5.4 cm, 3.65 cm, 0], [-5.4 cm, -3.65 cm, 0], [0, 0, 2 cm]]}")
    # No ground terms: the enclosures under test are the kinematic rows alone (the contact
    # wrench's dynamics would make every example cost seconds).
    path.write_text(path.read_text(encoding="utf-8") + "ground: none\n", encoding="utf-8")
    problem = compile_task(load_task(path))
    return problem, TaylorBackend(problem), np.asarray(kick_plan.doc["decision"]["x"])


@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.0, 0.98), width=st.floats(1e-4, 0.02), seed=st.integers(0, 2**31),
       radius=st.floats(0.0, 0.02))
def test_clearance_enclosures_hold_sampled_values(corners, a, width, seed, radius) -> None:
    """Soundness: the Taylor bounds over (time interval x box) contain every sample."""
    problem, backend, x = corners
    knots = [lo for lo, _ in problem.basis.spans][1:]
    b = min(a + width, 1.0)
    for k in knots:  # stay inside one knot span
        if a < k < b:
            b = k
    rng = np.random.default_rng(seed)
    moving = rng.choice(np.arange(1, len(x)), size=6, replace=False)
    lo, hi = x.copy(), x.copy()
    lo[moving] -= radius
    hi[moving] += radius
    enc = backend.enclose(lo, hi, np.array([[a, b]]))
    s = np.concatenate([[a, b], rng.uniform(a, b, 30)])
    for _ in range(4):
        xs = lo + rng.uniform(size=len(x)) * (hi - lo)
        z = np.column_stack([lift_matrix(problem, si) @ xs for si in s])
        g = np.asarray(problem.certificate_function[0].map(len(s))(z)).T
        assert np.all(g <= enc.upper[0]), (g.max(axis=0), enc.upper[0])
        assert np.all(g >= enc.lower[0]), (g.min(axis=0), enc.lower[0])
