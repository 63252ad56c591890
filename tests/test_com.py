"""The centre of mass against pinocchio's, and the two CoM terms planned and certified."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import task_copy
from test_dynamics import LEFT_LEG, RIGHT_LEG, URDF, _posture, _reduce

from motionspec.dynamics import Dynamics
from motionspec.sip.problem import compile_task
from motionspec.spec import load_task


@pytest.mark.parametrize("support,planned", [("R_SOLE", RIGHT_LEG + LEFT_LEG),
                                             ("L_SOLE", LEFT_LEG[:4] + RIGHT_LEG)])
def test_com_and_its_velocity_match_pinocchio(support, planned) -> None:
    rng = np.random.default_rng(11)
    full = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    for _ in range(4):
        posture = _posture(full, rng)
        model = _reduce(full, planned, posture)
        fixed = _reduce(pin.buildModelFromUrdf(str(URDF)), planned, posture)
        dyn = Dynamics.build(fixed, support, planned)
        n = len(planned)
        q, qd = rng.uniform(-1, 1, n), rng.uniform(-3, 3, n)
        c, cd = (np.asarray(v).ravel() for v in dyn.center_of_mass()(q, qd))
        # Reference: the free-flyer model placed so that the sole is the world frame and
        # stays still (base velocity from the sole's Jacobian), pinocchio's own CoM.
        data = model.createData()
        fid = model.getFrameId(support)
        idx = np.array([model.joints[model.getJointId(j)].idx_v for j in planned])
        qf = pin.neutral(model)
        qf[idx + 1] = q
        pin.framesForwardKinematics(model, data, qf)
        qf[:7] = pin.SE3ToXYZQUAT(data.oMf[fid].inverse())
        pin.computeJointJacobians(model, data, qf)
        pin.framesForwardKinematics(model, data, qf)
        jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
        v = np.zeros(model.nv)
        v[idx] = qd
        v[:6] = -np.linalg.solve(jac[:, :6], jac[:, idx] @ qd)
        pin.centerOfMass(model, data, qf, v)
        np.testing.assert_allclose(c, data.com[0], atol=1e-12)
        np.testing.assert_allclose(cd, data.vcom[0], atol=1e-11)


def test_com_terms_plan_and_certify(tmp_path) -> None:
    """A CoM height at the contact instant and a CoM region for all t: the plan meets both,
    and dense samples of the certified motion agree."""
    from motionspec.planning import plan

    task = task_copy(
        tmp_path,
        "  - {type: zmp}",
        "  - {type: zmp}\n  - {type: com_bounds, over_support: true, z: [0.2, 0.4]}",
        "  - {name: kick_start,",
        "  - {type: com_position, at: 0.5, value: {z: 0.31}}\n  - {name: kick_start,",
        "backend: {name: taylor, points: 50, intervals: 100}",
        "backend: {name: taylor, points: 30, intervals: 60}")
    problem = compile_task(load_task(task))
    result = plan(problem.task)
    assert result.certified
    fun = problem.ctx.dynamics.center_of_mass()
    q, qd = _states(problem, result.x, np.linspace(0, 1, 4001))
    com = np.asarray(fun.map(q.shape[1])(q, qd)[0]).T
    foot = problem.task.robot.feet[problem.task.support]
    assert (com[:, 0] >= foot.x[0]).all() and (com[:, 0] <= foot.x[1]).all()
    assert (com[:, 1] >= foot.y[0]).all() and (com[:, 1] <= foot.y[1]).all()
    q, qd = _states(problem, result.x, np.array([0.5]))
    assert abs(float(fun(q, qd)[0][2]) - 0.31) < 1e-7


def _states(problem, x, s):
    duration, p_free = problem.split(x)
    q, qd, _ = problem.basis.evaluate(p_free, duration, s)
    return q, qd
