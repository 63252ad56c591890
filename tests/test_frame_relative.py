"""Frame equalities with ``relative_to``: a frame's pose and velocity seen from another frame.

Checked against pinocchio's forward kinematics of the whole URDF (relative placement
``oMf[ref]^-1 oMf[frame]``) and, for the velocity, a central difference of that relative
position along ``q(t) = q + t qd``; both are independent of motionspec's dynamics code.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import task_copy

from motionspec.constraints.orientation import FrameOrientation
from motionspec.errors import SpecError
from motionspec.sip.problem import compile_task
from motionspec.spec import load_task
from motionspec.spec.model import TermSpec

POSITION = "type: frame_position, frame: L_SOLE, at: 0.5,"
VELOCITY = "type: frame_velocity, frame: L_SOLE, at: 0.5,"


@pytest.fixture(scope="module")
def problem(tmp_path_factory):
    path = task_copy(tmp_path_factory.mktemp("relative"),
                     POSITION, POSITION + " relative_to: CHEST,",
                     VELOCITY, VELOCITY + " relative_to: CHEST,")
    return compile_task(load_task(path))


def _relative(problem, q_planned: np.ndarray) -> pin.SE3:
    robot = problem.robot
    model = robot.model
    data = model.createData()
    q = robot.configuration(dict(zip(problem.joints, q_planned, strict=True)))
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId("CHEST")].inverse() * data.oMf[model.getFrameId("L_SOLE")]


def _kinematics(term, q, qd):
    return [np.asarray(ca.DM(v)) for v in term.kinematics(ca.DM(q), ca.DM(qd))]


def test_relative_position_velocity_and_orientation_match_pinocchio(problem) -> None:
    rng = np.random.default_rng(3)
    position = next(e for e in problem.equalities if e.type == "frame_position"
                    and e._reference is not None)
    velocity = next(e for e in problem.equalities if e.type == "frame_velocity")
    spec = TermSpec("frame_orientation", {"frame": "L_SOLE", "at": 0.5, "relative_to": "CHEST",
                                          "value": {"roll": 0.0, "pitch": 0.0, "yaw": 0.0}},
                    position.spec.origin)
    orientation = FrameOrientation(spec, problem.ctx)
    h = 1e-6
    for _ in range(5):
        q = rng.uniform(-0.4, 0.4, len(problem.joints))
        qd = rng.uniform(-2.0, 2.0, len(problem.joints))
        ref = _relative(problem, q)
        p, _, rot, _ = _kinematics(position, q, qd)
        np.testing.assert_allclose(p.ravel(), ref.translation, atol=1e-12)
        np.testing.assert_allclose(rot, ref.rotation, atol=1e-12)
        _, v, _, _ = _kinematics(velocity, q, qd)
        fd = (_relative(problem, q + h * qd).translation
              - _relative(problem, q - h * qd).translation) / (2 * h)
        np.testing.assert_allclose(v.ravel(), fd, atol=1e-7)
        angles = orientation.quantities(ca.DM(q), ca.DM(qd))
        rpy = pin.rpy.matrixToRpy(ref.rotation)
        got = [float(ca.DM(angles[a])) for a in ("roll", "pitch", "yaw")]
        np.testing.assert_allclose(got, rpy, atol=1e-12)


def test_relative_to_the_support_sole_is_the_default(problem) -> None:
    spec = TermSpec("frame_orientation", {"frame": "L_SOLE", "at": 0.5, "relative_to": "R_SOLE",
                                          "value": {"pitch": 0.0}}, problem.equalities[0].spec
                    .origin)
    relative = FrameOrientation(spec, problem.ctx)
    plain = FrameOrientation(TermSpec("frame_orientation", {
        "frame": "L_SOLE", "at": 0.5, "value": {"pitch": 0.0}}, spec.origin), problem.ctx)
    q = np.linspace(-0.3, 0.3, len(problem.joints))
    qd = np.linspace(1.0, -1.0, len(problem.joints))
    for a, b in zip(_kinematics(relative, q, qd), _kinematics(plain, q, qd), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_unknown_reference_frame_is_a_spec_error(tmp_path) -> None:
    path = task_copy(tmp_path, POSITION, POSITION + " relative_to: NO_SUCH,")
    with pytest.raises(SpecError, match=r"relative_to.*unknown frame 'NO_SUCH'"):
        load_task(path)
