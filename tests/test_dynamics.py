"""The re-rooted SX inverse dynamics against pinocchio's own RNEA on the free-flyer model.

The reference is independent of motionspec's tree code: pinocchio's floating-base model is
placed so that the support sole is the world frame and does not move (base velocity and
acceleration solved from the sole's 6 constraint rows), its RNEA gives the generalised forces,
and the 6 base rows give the contact wrench at the sole.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from motionspec.dynamics import Dynamics

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "hoap3" / "hoap3.urdf"

RIGHT_LEG = ["WAIST_R_LR_joint", "R_LR_R_LAA_joint", "R_LAA_R_LFE_joint", "R_LFE_R_KN_joint",
             "R_KN_R_AFE_joint", "R_AFE_R_AAA_joint"]
LEFT_LEG = ["WAIST_L_LR_joint", "L_LR_L_LAA_joint", "L_LAA_L_LFE_joint", "L_LFE_L_KN_joint",
            "L_KN_L_AFE_joint", "L_AFE_L_AAA_joint"]


def _reduce(model: pin.Model, planned: list[str], posture: dict[str, float]) -> pin.Model:
    lock = [model.getJointId(n) for n in model.names[1:]
            if n not in planned and n != "root_joint"]
    q_ref = pin.neutral(model)
    for name, value in posture.items():
        if model.existJointName(name):
            j = model.getJointId(name)
            q_ref[model.joints[j].idx_q] = value
    return pin.buildReducedModel(model, lock, q_ref)


def _posture(model: pin.Model, rng: np.random.Generator) -> dict[str, float]:
    return {n: float(rng.uniform(-0.5, 0.5)) for n in model.names[1:]}


def reference(urdf: Path, support: str, planned: list[str], posture: dict[str, float],
              q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
              frames: Sequence[tuple[str, str, pin.SE3]] = ()):
    """Torques (planned order) and ground wrench at ``support`` from the free-flyer model.

    ``frames`` are ``(name, parent link, link_M_frame)`` frames to add to the URDF's model
    first (a robot file's sole frames), written here with pinocchio's own API.
    """
    full = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    for name, parent, link_M_frame in frames:
        link_id = full.getFrameId(parent)
        link = full.frames[link_id]
        full.addFrame(pin.Frame(name, link.parentJoint, link_id, link.placement * link_M_frame,
                                pin.FrameType.OP_FRAME))
    model = _reduce(full, planned, posture)
    data = model.createData()
    fid = model.getFrameId(support)
    order = [model.getJointId(n) for n in planned]
    idx = np.array([model.joints[j].idx_v for j in order])

    qf = pin.neutral(model)
    qf[idx + 1] = q  # idx_q = idx_v + 1 past the free-flyer's quaternion
    pin.framesForwardKinematics(model, data, qf)
    base_M_sole = data.oMf[fid].copy()
    qf[:7] = pin.SE3ToXYZQUAT(base_M_sole.inverse())
    pin.computeJointJacobians(model, data, qf)
    pin.framesForwardKinematics(model, data, qf)
    assert np.allclose(data.oMf[fid].homogeneous, np.eye(4), atol=1e-12)

    jac = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
    jb, jj = jac[:, :6], jac[:, idx]
    v = np.zeros(model.nv)
    v[idx] = qd
    v[:6] = -np.linalg.solve(jb, jj @ qd)
    a = np.zeros(model.nv)
    a[idx] = qdd
    pin.forwardKinematics(model, data, qf, v, np.zeros(model.nv))
    drift = pin.getFrameAcceleration(model, data, fid, pin.LOCAL).vector
    a[:6] = -np.linalg.solve(jb, jj @ qdd + drift)
    pin.forwardKinematics(model, data, qf, v, a)
    sole_acc = pin.getFrameAcceleration(model, data, fid, pin.LOCAL).vector
    assert np.allclose(sole_acc, 0.0, atol=1e-9)

    generalised = pin.rnea(model, data, qf, v, a)
    wrench = np.linalg.solve(jb.T, generalised[:6])
    tau = generalised[idx] - jj.T @ wrench
    return tau, wrench


@pytest.mark.parametrize("support,planned", [
    ("R_SOLE", RIGHT_LEG + LEFT_LEG),
    ("L_SOLE", LEFT_LEG + RIGHT_LEG[::-1]),
    ("R_SOLE", RIGHT_LEG[:4] + LEFT_LEG[2:]),
])
def test_inverse_dynamics_matches_pinocchio(support, planned):
    rng = np.random.default_rng(7)
    full = pin.buildModelFromUrdf(str(URDF))
    for _ in range(5):
        posture = _posture(full, rng)
        model = _reduce(full, planned, posture)
        dyn = Dynamics.build(model, support, planned)
        n = len(planned)
        q, qd, qdd = rng.uniform(-1, 1, n), rng.uniform(-3, 3, n), rng.uniform(-20, 20, n)
        tau, wrench, zmp = (np.asarray(x).ravel() for x in dyn.inverse(q, qd, qdd))
        tau_ref, wrench_ref = reference(URDF, support, planned, posture, q, qd, qdd)
        np.testing.assert_allclose(tau, tau_ref, atol=1e-9, rtol=0)
        np.testing.assert_allclose(wrench, wrench_ref, atol=1e-9, rtol=0)
        np.testing.assert_allclose(zmp, [-wrench_ref[4] / wrench_ref[2],
                                         wrench_ref[3] / wrench_ref[2]], atol=1e-9)


def test_static_wrench_is_the_weight():
    full = pin.buildModelFromUrdf(str(URDF))
    mass = sum(full.inertias[i].mass for i in range(full.njoints))
    planned = RIGHT_LEG + LEFT_LEG
    model = _reduce(full, planned, {})
    dyn = Dynamics.build(model, "R_SOLE", planned)
    zeros = np.zeros(len(planned))
    _, wrench, _ = dyn.inverse(zeros, zeros, zeros)
    np.testing.assert_allclose(np.asarray(wrench).ravel()[:3], [0, 0, mass * 9.81], atol=1e-9)


def test_frame_kinematics_matches_pinocchio():
    rng = np.random.default_rng(3)
    full = pin.buildModelFromUrdf(str(URDF))
    planned = RIGHT_LEG + LEFT_LEG
    model = _reduce(full, planned, {})
    dyn = Dynamics.build(model, "R_SOLE", planned)
    data = model.createData()
    fr, fl = model.getFrameId("R_SOLE"), model.getFrameId("L_SOLE")
    for _ in range(5):
        q, qd = rng.uniform(-1, 1, 12), rng.uniform(-3, 3, 12)
        order = [model.joints[model.getJointId(n)].idx_q for n in planned]
        qp, vp = np.zeros(model.nq), np.zeros(model.nv)
        qp[order], vp[order] = q, qd
        pin.forwardKinematics(model, data, qp, vp)
        pin.updateFramePlacements(model, data)
        world_M_r = data.oMf[fr]
        sole_M_l = world_M_r.inverse() * data.oMf[fl]
        # Velocity of L_SOLE relative to the (moving, in this fixed-base model) right sole.
        v_l = pin.getFrameVelocity(model, data, fl, pin.LOCAL_WORLD_ALIGNED)
        v_r = pin.getFrameVelocity(model, data, fr, pin.LOCAL_WORLD_ALIGNED)
        p, v, rot, w = (np.asarray(x) for x in dyn.frame("L_SOLE")(q, qd))
        np.testing.assert_allclose(p.ravel(), sole_M_l.translation, atol=1e-12)
        np.testing.assert_allclose(rot, sole_M_l.rotation, atol=1e-12)
        rr = world_M_r.rotation
        offset = data.oMf[fl].translation - world_M_r.translation
        w_rel = v_l.angular - v_r.angular
        v_rel = v_l.linear - v_r.linear - np.cross(v_r.angular, offset)
        np.testing.assert_allclose(w.ravel(), rr.T @ w_rel, atol=1e-10)
        np.testing.assert_allclose(v.ravel(), rr.T @ v_rel, atol=1e-10)
