"""The landing funnel (``foot_approach``): its rows against pinocchio, its certificate
against dense samples, and its bad input.

The reference corner velocities are central differences in time of the corner positions
that pinocchio's forward kinematics give along the trajectory (no velocity of motionspec's
dynamics is used), on a flat floor and on a slope.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from motionspec import registry
from motionspec.certification import certify
from motionspec.constraints.approach import RATE, SPEED, FootApproach
from motionspec.constraints.base import State
from motionspec.constraints.floor import plane_normal
from motionspec.errors import SpecError
from motionspec.sip.problem import compile_task
from motionspec.spec.loader import load_task

ROOT = Path(__file__).resolve().parents[1]
KICK = ROOT / "tasks" / "hoap3_kick.yaml"
ROBOT = ROOT / "robots" / "hoap3" / "hoap3.yaml"
OLD_KICK_X = ROOT / "tests" / "data" / "old_kick_x.json"  # a kick that dips into the floor


def _task(tmp_path: Path, term: str, extra: str = "") -> Path:
    text = KICK.read_text(encoding="utf-8").replace(
        "robot: ../robots/hoap3/hoap3.yaml", f"robot: {ROBOT.as_posix()}")
    text = text.replace("  - {type: joint_velocity}\n",
                        f"  - {{type: joint_velocity}}\n  - {term}\n")
    path = tmp_path / "task.yaml"
    path.write_text(text + extra, encoding="utf-8")
    return path


def _approach(problem) -> FootApproach:
    return next(t for t in problem.inequalities if isinstance(t, FootApproach))


def _corners_world(problem, q: np.ndarray, foot) -> np.ndarray:
    """Corner positions (4 x 3) in the support sole frame, from pinocchio alone."""
    robot = problem.robot
    model, data = robot.model, robot.model.createData()
    angles = dict(zip(problem.joints, q, strict=True))
    pin.framesForwardKinematics(model, data, robot.configuration(angles))
    ground = data.oMf[model.getFrameId("R_SOLE")]
    sole = ground.actInv(data.oMf[model.getFrameId(foot.frame)])
    return np.array([sole.act(np.array([x, y, 0.0])) for x in foot.x for y in foot.y])


@pytest.mark.parametrize("planes", ["", ", planes: [{z: 0}, {x: 5 cm, pitch: -10 deg}]"])
def test_rows_are_corner_velocities_against_their_height(tmp_path, planes) -> None:
    term_text = f"{{type: foot_approach, foot: left, speed: 4 mm/s, rate: 20{planes}}}"
    problem = compile_task(load_task(_task(tmp_path, term_text)))
    term = _approach(problem)
    assert (term.speed, term.rate) == (pytest.approx(0.004), 20.0)
    state = State.symbols(problem.dynamics)
    values = ca.Function("v", [state.q, state.qd, state.qdd], [term.state_values(state)])
    x = np.array(json.loads(OLD_KICK_X.read_text(encoding="utf-8"))["x"])
    duration, p_free = problem.split(x)
    foot = problem.task.robot.feet["left"]
    h = 1e-6
    for s in (0.05, 0.3, 0.62, 0.9):
        q, qd, _ = problem.basis.evaluate(p_free, duration, np.array([s - h, s, s + h]))
        corners = _corners_world(problem, q[:, 1], foot)
        velocity = (_corners_world(problem, q[:, 2], foot) -
                    _corners_world(problem, q[:, 0], foot)) / (2 * h * duration)
        expected = []
        for origin, normal in term.planes:
            t1 = np.cross([0.0, 1.0, 0.0], normal)
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(normal, t1)
            for p, v in zip(corners, velocity, strict=True):
                allowed = 0.004 + 20.0 * normal @ (p - origin)
                expected += [t1 @ v - allowed, -t1 @ v - allowed, t2 @ v - allowed,
                             -t2 @ v - allowed, -normal @ v - allowed]
        got = np.asarray(values(q[:, 1], qd[:, 1], np.zeros(len(q)))).ravel()
        np.testing.assert_allclose(got, expected, atol=2e-6)
    assert len(term.components) == 20 * len(term.planes)
    if planes:
        np.testing.assert_allclose(term.planes[1][1], plane_normal({"pitch": -np.radians(10)})[1])


def test_defaults_and_the_certificate_encloses_dense_samples(tmp_path) -> None:
    problem = compile_task(load_task(_task(tmp_path, "{type: foot_approach, foot: left}")))
    term = _approach(problem)
    assert (term.speed, term.rate) == (SPEED, RATE)
    x = np.array(json.loads(OLD_KICK_X.read_text(encoding="utf-8"))["x"])
    backend = registry.backends().get("taylor")(problem)
    cert = certify(problem, x, x, backend, intervals=100)
    state = State.symbols(problem.dynamics)
    values = ca.Function("v", [state.q, state.qd, state.qdd], [term.state_values(state)])
    duration, p_free = problem.split(x)
    s = np.linspace(0.0, 1.0, 2001)
    q, qd, qdd = problem.basis.evaluate(p_free, duration, s)
    sampled = np.asarray(values.map(len(s))(q, qd, qdd)).max(axis=1)
    rows = {name: k for k, name in enumerate(cert.components)}
    for name, value in zip(term.components, sampled, strict=True):
        assert cert.excess[rows[f"{name} <= 0"]] >= value
    assert sampled.max() > 0  # this kick sweeps its sole along the floor: the funnel refuses it
    assert not cert.certified


@pytest.mark.parametrize("term,words", [
    ("{type: foot_approach, foot: right}", "support foot"),
    ("{type: foot_approach, foot: middle}", "not a foot"),
    ("{type: foot_approach, foot: left, rate: 0}", "rate"),
    ("{type: foot_approach, foot: left, speed: 1 kg}", "kg"),
    ("{type: foot_approach}", "foot"),
])
def test_bad_approach_terms_are_one_line(tmp_path, term, words) -> None:
    with pytest.raises(SpecError) as info:
        compile_task(load_task(_task(tmp_path, term)))
    assert words in str(info.value) and "\n" not in str(info.value)


def test_the_ground_planes_are_the_default(tmp_path) -> None:
    ground = "ground: {planes: [{z: 0}, {x: 20 cm, pitch: -5 deg}]}\n"
    problem = compile_task(load_task(_task(tmp_path, "{type: foot_approach, foot: left}",
                                           ground)))
    term = _approach(problem)
    assert len(term.planes) == 2 and len(term.components) == 40
    assert term.planes[1][1][0] == pytest.approx(-np.sin(np.radians(5)))
