"""A step is only another task file: it plans and certifies on the kick's pipeline.

The landing is checked independently: pinocchio's forward kinematics of the URDF, from the
result file alone, puts the left sole where the task says, flat, at s = 0 and s = 1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import joint_state
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.result import read_json, urdf_of

ROOT = Path(__file__).resolve().parents[1]
STEP = ROOT / "tasks" / "hoap3_step.yaml"


@pytest.fixture(scope="module")
def step(tmp_path_factory):
    out = tmp_path_factory.mktemp("step") / "step.json"
    run = CliRunner().invoke(app, ["plan", str(STEP), "-o", str(out), "-q"])
    assert run.exit_code == 0, run.stderr
    return out, read_json(out)


def _sole_pose(doc, path, s):
    """L_SOLE in the R_SOLE frame at normalised time s, by pinocchio."""
    model = pin.buildModelFromUrdf(str(urdf_of(doc, path)))
    data = model.createData()
    q = pin.neutral(model)
    for name, value in doc["robot"]["locked"].items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    angles, _, _ = joint_state(doc, np.array([s]))
    for name, value in zip(doc["trajectory"]["joints"], angles[:, 0], strict=True):
        q[model.joints[model.getJointId(name)].idx_q] = value
    pin.framesForwardKinematics(model, data, q)
    right = data.oMf[model.getFrameId("R_SOLE")]
    left = data.oMf[model.getFrameId("L_SOLE")]
    return right.inverse() * left


def test_step_plans_and_certifies(step):
    _, doc = step
    assert doc["solver"]["status"] in ("optimal", "acceptable")
    assert doc["certified"] is True
    assert all(v <= 0 for v in doc["certificate"]["families"].values())


def test_step_lifts_off_and_lands_flat_where_the_task_says(step):
    path, doc = step
    start = _sole_pose(doc, path, 0.0)
    land = _sole_pose(doc, path, 1.0)
    np.testing.assert_allclose(start.translation, [-0.04, 0.11, 0.0], atol=1e-6)
    np.testing.assert_allclose(land.translation, [0.06, 0.11, 0.0], atol=1e-6)
    # Flat: the sole's rotation relative to the support sole is the identity.
    np.testing.assert_allclose(start.rotation, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(land.rotation, np.eye(3), atol=1e-6)
    mid = _sole_pose(doc, path, 0.5)
    assert mid.translation[2] == pytest.approx(0.02, abs=1e-6)
