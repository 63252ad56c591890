"""The planned HOAP-3 kick, re-checked from its result file alone.

Nothing here uses the planner's own basis, kinematics or NLP code to decide whether the plan
is right: the trajectory is rebuilt with scipy's B-splines from the stored knots and control
points, the kinematics with pinocchio from the stored URDF and locked posture, the dynamics
with :class:`motionspec.motion.Motion` (the code ``export`` uses) and, at a few instants, with
pinocchio's free-flyer RNEA (``tests/test_dynamics.py``'s ``reference``). Limits are compared
with the robot file and the URDF, read here directly.
"""

from __future__ import annotations

import itertools
import math
import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
import yaml
from conftest import KICK, ROBOT_FILE, URDF, joint_state
from test_dynamics import reference

from motionspec.motion import Motion
from motionspec.result import urdf_of

# The kick's equalities as tasks/hoap3_kick.yaml states them (SI units, R_SOLE frame):
# (normalised time, "position" | "velocity", axis) -> target.
TARGETS: dict[tuple[float, str, str], float] = {
    (0.0, "position", "x"): 0.0, (0.0, "position", "y"): 0.11, (0.0, "position", "z"): 0.0,
    (0.5, "position", "x"): 0.01, (0.5, "position", "z"): 0.03,
    (0.5, "velocity", "x"): 0.6, (0.5, "velocity", "y"): 0.0, (0.5, "velocity", "z"): 0.0,
    (1.0, "position", "x"): 0.0, (1.0, "position", "y"): 0.11, (1.0, "position", "z"): 0.0,
    # foot_on_floor at lift-off and touch-down: the sole flat, besides its height 0
    (0.0, "orientation", "roll"): 0.0, (0.0, "orientation", "pitch"): 0.0,
    (1.0, "orientation", "roll"): 0.0, (1.0, "orientation", "pitch"): 0.0,
}
EQ_TOL = 1e-6  # m and m/s


def _slack(bound: np.ndarray) -> np.ndarray:
    """IPOPT relaxes every bound by bound_relax_factor = 1e-8 times max(1, |bound|)."""
    return 1e-8 * np.maximum(1.0, np.abs(bound))


def _robot_file() -> dict[str, Any]:
    return yaml.safe_load(ROBOT_FILE.read_text(encoding="utf-8"))


class _Kinematics:
    """L_SOLE in the support sole frame, from the URDF, the locked posture and the B-spline."""

    def __init__(self, doc: dict[str, Any], path) -> None:
        self.doc = doc
        self.model = pin.buildModelFromUrdf(str(urdf_of(doc, path)))
        self.data = self.model.createData()
        self.q0 = pin.neutral(self.model)
        for name, value in doc["robot"]["locked"].items():
            self.q0[self.model.idx_qs[self.model.getJointId(name)]] = value
        joints = doc["trajectory"]["joints"]
        self.iq = [self.model.idx_qs[self.model.getJointId(j)] for j in joints]
        self.iv = [self.model.idx_vs[self.model.getJointId(j)] for j in joints]
        self.support = self.model.getFrameId(doc["robot"]["support_frame"])
        self.foot = self.model.getFrameId("L_SOLE")

    def rpy(self, s: float) -> np.ndarray:
        """Roll, pitch, yaw (rad) of L_SOLE relative to the support frame."""
        q_j, _, _ = joint_state(self.doc, np.array([s]))
        q = self.q0.copy()
        q[self.iq] = q_j[:, 0]
        pin.framesForwardKinematics(self.model, self.data, q)
        rel = self.data.oMf[self.support].rotation.T @ self.data.oMf[self.foot].rotation
        return pin.rpy.matrixToRpy(rel)

    def at(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and velocity (m/s) of L_SOLE relative to, and in, the support frame."""
        q_j, qd_j, _ = joint_state(self.doc, np.array([s]))
        q, v = self.q0.copy(), np.zeros(self.model.nv)
        q[self.iq], v[self.iv] = q_j[:, 0], qd_j[:, 0]
        pin.forwardKinematics(self.model, self.data, q, v)
        pin.updateFramePlacements(self.model, self.data)
        w_m_s, w_m_f = self.data.oMf[self.support], self.data.oMf[self.foot]
        rot = w_m_s.rotation
        offset = w_m_f.translation - w_m_s.translation
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        v_s = pin.getFrameVelocity(self.model, self.data, self.support, frame)
        v_f = pin.getFrameVelocity(self.model, self.data, self.foot, frame)
        # d/dt [R_s^T (p_f - p_s)] with R_s' = [w_s]x R_s
        vel = rot.T @ (v_f.linear - v_s.linear - np.cross(v_s.angular, offset))
        return rot.T @ offset, vel


def test_kick_converges(kick_plan) -> None:
    _, doc, result = kick_plan
    solver = doc["solver"]
    assert solver["status"] in ("optimal", "acceptable")
    assert solver["ipopt_status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert solver["status"] == result.stats.status
    assert 0 < solver["iterations"] == result.stats.iterations <= 500  # the task's max_iter
    T = doc["trajectory"]["duration"]
    assert T == result.duration == doc["decision"]["x"][0]
    assert 0.3 <= T <= 3.0  # duration: {min: 0.3 s, max: 3.0 s}


def test_task_targets_as_written(kick_plan) -> None:
    # The units in the task file ("1 cm", "3 cm") converted to SI.
    assert kick_plan.doc["task"]["targets"] == pytest.approx({"ball.x": 0.01, "ball.height": 0.03},
                                                             abs=1e-15)


def test_equalities_hold_independently(kick_plan) -> None:
    path, doc, _ = kick_plan
    assert doc["robot"]["support_frame"] == "R_SOLE"  # support: right
    kin = _Kinematics(doc, path)
    got: dict[tuple[float, str, str], float] = {}
    for s in (0.0, 0.5, 1.0):
        p, v = kin.at(s)
        for i, axis in enumerate("xyz"):
            got[(s, "position", axis)] = float(p[i])
            got[(s, "velocity", axis)] = float(v[i])
        roll, pitch, _ = kin.rpy(s)
        got[(s, "orientation", "roll")], got[(s, "orientation", "pitch")] = roll, pitch
    for key, target in TARGETS.items():
        assert abs(got[key] - target) <= EQ_TOL, f"{key}: {got[key]:.9f} != {target}"

    # The velocity formula against a central difference of the position (s -> t = s T).
    T, h = doc["trajectory"]["duration"], 1e-5
    fd = (kin.at(0.5 + h)[0] - kin.at(0.5 - h)[0]) / (2 * h * T)
    np.testing.assert_allclose(fd, kin.at(0.5)[1], atol=1e-6)

    # The residuals the result file reports are the ones found here.
    reported = 0
    for eq in doc["equalities"]:
        for name, res in zip(eq["components"], eq["residual"], strict=True):
            frame, kind, axis = name.split(".")
            assert frame == "L_SOLE"
            key = (eq["at"], kind, axis)
            assert abs(res - (got[key] - TARGETS[key])) <= 1e-8, name
            reported += 1
    assert reported == len(TARGETS)


def test_boundary_conditions(kick_plan) -> None:
    # basis: start/end [velocity, acceleration]: both vanish at s = 0 and s = 1.
    _, qd, qdd = joint_state(kick_plan.doc, np.array([0.0, 1.0]))
    np.testing.assert_allclose(qd, 0.0, atol=1e-9)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-9)


def test_limits_come_from_the_robot_file_and_urdf(kick_plan) -> None:
    doc = kick_plan.doc
    robot = _robot_file()
    limits = doc["limits"]
    joints = doc["trajectory"]["joints"]
    legs = robot["groups"]["right_leg"] + robot["groups"]["left_leg"]
    assert joints == legs
    urdf = {j.get("name"): j for j in ET.parse(URDF).getroot().iter("joint")}
    # The task narrows both hip yaws to +-10 deg (its joint_position limits); the other
    # joints keep the URDF's range.
    narrowed = {"WAIST_L_LR_joint", "WAIST_R_LR_joint"}
    for name in joints:
        lim = urdf[name].find("limit")
        expected = ([-math.radians(10), math.radians(10)] if name in narrowed
                    else [float(lim.get("lower")), float(lim.get("upper"))])
        assert limits["position"][name] == pytest.approx(expected, abs=1e-12)
        vmax, tmax = robot["limits"]["velocity"][name], robot["limits"]["torque"][name]
        assert limits["velocity"][name] == pytest.approx([-vmax, vmax], abs=1e-12)
        assert limits["torque"][name] == pytest.approx([-tmax, tmax], abs=1e-12)
    foot = robot["feet"]["right"]
    zmp = limits["zmp"]
    assert zmp["frame"] == foot["frame"] == doc["robot"]["support_frame"]
    assert zmp["x"] == pytest.approx(foot["x"]) and zmp["y"] == pytest.approx(foot["y"])
    # Every other movable joint is locked at the robot file's rest posture.
    movable = [n for n, j in urdf.items() if j.get("type") in ("revolute", "prismatic",
                                                                "continuous")]
    assert set(doc["robot"]["locked"]) == set(movable) - set(joints)
    for name, value in doc["robot"]["locked"].items():
        assert value == pytest.approx(robot["posture"].get(name, 0.0), abs=1e-12)


def _margins(values: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """(components, samples) values and (components, 2) ranges -> margins."""
    return np.minimum(ranges[:, 1:] - values, values - ranges[:, :1])


def _families(doc: dict[str, Any], motion: Motion, s: np.ndarray) -> dict[str, tuple]:
    """Per family: (values, ranges): values (components, len(s)), ranges (components, 2)."""
    limits, joints = doc["limits"], doc["trajectory"]["joints"]
    q, qd, _ = joint_state(doc, s)
    tau, _, zmp = motion.dynamics_at(s)
    out = {}
    for family, values in (("position", q), ("velocity", qd), ("torque", tau)):
        ranges = np.array([limits[family][j] for j in joints])
        out[family] = (values, ranges)
    out["zmp"] = (zmp, np.array([limits["zmp"]["x"], limits["zmp"]["y"]]))
    return out


@pytest.fixture(scope="module")
def motion(kick_plan) -> Motion:
    return Motion.from_file(kick_plan.path)


def test_inequalities_hold_on_the_grid(kick_plan, motion) -> None:
    doc = kick_plan.doc
    s = np.asarray(doc["backend"]["samples"])
    # backend: {points: 50}; a certified plan may add instants where it re-solved.
    # The grid is split at the window edges (the swing clearance's during: [0.2, 0.8]).
    grid = np.union1d(np.linspace(0.0, 1.0, 50), [0.2, 0.8])
    np.testing.assert_array_equal(s[:len(grid)], grid)
    assert np.all((s >= 0.0) & (s <= 1.0))
    np.testing.assert_allclose(s, kick_plan.result.samples, rtol=0, atol=0)
    for family, (values, ranges) in _families(doc, motion, s).items():
        slack = _slack(ranges)
        assert np.all(values >= ranges[:, :1] - slack[:, :1]), family
        assert np.all(values <= ranges[:, 1:] + slack[:, 1:]), family
        # ... and the result reports the same worst margin, found by the planner's own code.
        m = _margins(values, ranges)
        reported = doc["margins"]["grid"][family]
        assert reported["worst_margin"] == pytest.approx(m.min(), abs=1e-7), family
        assert reported["violations"] == int(np.sum(m < 0)) == 0, family


def test_dense_margins_reported_match(kick_plan, motion) -> None:
    doc = kick_plan.doc
    dense = doc["margins"]["dense"]
    s = np.linspace(0.0, 1.0, dense["samples"])
    for family, (values, ranges) in _families(doc, motion, s).items():
        m = _margins(values, ranges)
        assert dense[family]["worst_margin"] == pytest.approx(m.min(), abs=1e-7), family
        assert dense[family]["violations"] == int(np.sum(m < 0)), family


def test_position_and_velocity_hold_between_grid_points(kick_plan) -> None:
    # Guaranteed for every t by the Bernstein hull constraints: 20,000 samples must all pass.
    doc = kick_plan.doc
    s = np.linspace(0.0, 1.0, 20_000)
    q, qd, _ = joint_state(doc, s)
    joints = doc["trajectory"]["joints"]
    for family, values in (("position", q), ("velocity", qd)):
        ranges = np.array([doc["limits"][family][j] for j in joints])
        slack = _slack(ranges)
        low = values < ranges[:, :1] - slack[:, :1]
        high = values > ranges[:, 1:] + slack[:, 1:]
        assert not low.any() and not high.any(), (
            f"{family}: {int(low.sum() + high.sum())} of {values.size} samples violate")


def test_dynamics_match_the_free_flyer_reference(kick_plan, motion) -> None:
    doc = kick_plan.doc
    joints = doc["trajectory"]["joints"]
    worst = doc["margins"]["grid"]["torque"]["s"]
    s = np.array([0.0, worst, 0.3, 0.5, 1.0])
    q, qd, qdd = joint_state(doc, s)
    tau, wrench, zmp = motion.dynamics_at(s)
    urdf = urdf_of(doc, kick_plan.path)
    for k in range(len(s)):
        tau_ref, wrench_ref = reference(urdf, doc["robot"]["support_frame"], joints,
                                        doc["robot"]["locked"], q[:, k], qd[:, k], qdd[:, k])
        np.testing.assert_allclose(tau[:, k], tau_ref, atol=1e-8, rtol=0)
        np.testing.assert_allclose(wrench[:, k], wrench_ref, atol=1e-8, rtol=0)
        np.testing.assert_allclose(zmp[:, k], [-wrench_ref[4] / wrench_ref[2],
                                               wrench_ref[3] / wrench_ref[2]], atol=1e-9)


def test_cost_is_the_integral_of_squared_torques(kick_plan, motion) -> None:
    doc = kick_plan.doc
    T = doc["trajectory"]["duration"]
    knots = np.unique(doc["trajectory"]["knots"])
    nodes, weights = np.polynomial.legendre.leggauss(4)
    gauss = 0.0
    for a, b in itertools.pairwise(knots):
        tau, _, _ = motion.dynamics_at((a + b) / 2 + (b - a) / 2 * nodes)
        gauss += T * (b - a) / 2 * float(weights @ (tau**2).sum(axis=0))
    # The objective is this 4-point Gauss rule per knot span (weight 1.0) ...
    assert doc["solver"]["cost"] == pytest.approx(gauss, rel=1e-8)
    assert kick_plan.result.cost == doc["solver"]["cost"]
    # ... which is close to the integral itself.
    s = np.linspace(0.0, 1.0, 4001)
    tau, _, _ = motion.dynamics_at(s)
    f = (tau**2).sum(axis=0)
    fine = T * float(np.sum((f[1:] + f[:-1]) / 2 * np.diff(s)))
    assert doc["solver"]["cost"] == pytest.approx(fine, rel=1e-2)


def test_task_file_is_the_kick(kick_plan) -> None:
    assert kick_plan.result.problem.task.file.resolve() == KICK.resolve()


def test_a_certified_plan_holds_between_grid_points(kick_plan, motion) -> None:
    doc = kick_plan.doc
    assert doc["certified"] is kick_plan.result.certified
    if not doc["certified"]:
        pytest.skip(f"the kick is planned with backend {doc['backend']['name']!r}, uncertified")
    # Torque and ZMP limits certified for every t: none of 20,000 samples may violate them.
    families = _families(doc, motion, np.linspace(0.0, 1.0, 20_000))
    for family in ("torque", "zmp"):
        values, ranges = families[family]
        slack = _slack(ranges)
        bad = (values < ranges[:, :1] - slack[:, :1]) | (values > ranges[:, 1:] + slack[:, 1:])
        assert not bad.any(), f"{family}: {int(bad.sum())} violating samples"
