"""A step is only another task file: it plans, certifies, inflates and replans on the kick's
pipeline (issue 7).

Everything is checked independently of the planner: pinocchio's forward kinematics of the
URDF, from the result files alone, puts the left sole where the task says (flat at lift-off,
landing where the targets say, pitched on a slope), keeps its corners above the ground while
it lifts off and at least the swing clearance up in the middle of the swing; ``motionspec
verify`` re-certifies the replanned slope landing from its file.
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
CORNERS = np.array([[sx * 0.054, sy * 0.0365, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
# Inside the certified box of the bundled step (see README "Steps and slopes"): a step 4 mm
# shorter, and a landing 1 mm up on a 1 deg slope, 2 mm further.
SHORTER = {"landing.x": "5.6cm"}
SLOPE = {"landing.x": "6.2cm", "landing.z": "1mm", "landing.pitch": "1deg"}


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


@pytest.fixture(scope="module")
def step(tmp_path_factory):
    out = tmp_path_factory.mktemp("step") / "step.json"
    run = invoke("plan", str(STEP), "-o", str(out), "-q")
    assert run.exit_code == 0, run.stderr
    return out, read_json(out)


@pytest.fixture(scope="module")
def step_box(step):
    """The task's own inflate section, as `motionspec inflate` runs it (about 2 minutes)."""
    path, _ = step
    out = path.parent / "box.json"
    run = invoke("inflate", str(path), "-o", str(out), "-q")
    assert run.exit_code == 0, run.stderr
    return out, read_json(out)


def _replan(box: Path, targets: dict[str, str], out: Path):
    args = [a for name, value in targets.items() for a in ("--set", f"{name}={value}")]
    return invoke("replan", str(box), *args, "-o", str(out), "-q")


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


def _corner_heights(doc, path, s: np.ndarray) -> np.ndarray:
    """(len(s), 4) heights of the left sole's corners above the support sole plane."""
    poses = [_sole_pose(doc, path, si) for si in s]
    return np.array([[pose.act(c)[2] for c in CORNERS] for pose in poses])


def test_step_plans_and_certifies(step):
    _, doc = step
    assert doc["solver"]["status"] in ("optimal", "acceptable")
    assert doc["certified"] is True
    assert all(v <= 0 for v in doc["certificate"]["families"].values())


def test_step_plan_verifies_from_its_file(step):
    path, _ = step
    run = invoke("verify", str(path), "--samples", "5000")
    assert run.exit_code == 0, run.stdout + run.stderr
    assert "certified: true" in run.stdout


def test_step_lifts_off_and_lands_flat_where_the_task_says(step):
    path, doc = step
    start = _sole_pose(doc, path, 0.0)
    land = _sole_pose(doc, path, 1.0)
    np.testing.assert_allclose(start.translation, [-0.04, 0.11, 0.0], atol=1e-6)
    np.testing.assert_allclose(land.translation, [0.06, 0.11, 0.0], atol=1e-6)
    # Flat: the sole's rotation relative to the support sole is the identity.
    np.testing.assert_allclose(start.rotation, np.eye(3), atol=1e-6)
    np.testing.assert_allclose(land.rotation, np.eye(3), atol=1e-6)


def test_step_keeps_the_floor_and_the_clearance_its_window_names(step):
    """The default floor: every corner of the swing sole on or above the ground for all t
    (the planner keeps 0, the certificate -0.1 mm); frame_clearance with `during`: at least
    1 cm up from s = 0.3 to 0.7."""
    path, doc = step
    whole = _corner_heights(doc, path, np.linspace(0.0, 1.0, 401))
    swing = _corner_heights(doc, path, np.linspace(0.3, 0.7, 81))
    assert whole.min() >= -1e-6  # 0 up to the solver's tolerance at lift-off and landing
    assert swing.min() >= 0.01
    assert swing.max() <= 0.10
    # The window matters: at lift-off the sole is on the ground, far below 1 cm.
    assert whole[0].max() == pytest.approx(0.0, abs=1e-6)
    assert doc["margins"]["dense"]["clearance"]["worst_margin"] > 0
    assert doc["margins"]["dense"]["floor"]["worst_margin"] > 0
    names = {c["component"] for c in doc["certificate"]["constraints"]}
    assert any(n.startswith("L_SOLE.height") for n in names)  # the floor was certified


def test_step_inflates_to_a_certified_box(step_box):
    _, doc = step_box
    assert doc["certified"] is True
    assert doc["inflate"]["delta"] > 0
    joints = {p["joint"] for p in doc["box"]["parameters"]}
    assert joints == {"WAIST_L_LR_joint", "L_LR_L_LAA_joint", "L_LAA_L_LFE_joint",
                      "L_LFE_L_KN_joint", "L_KN_L_AFE_joint", "L_AFE_L_AAA_joint"}


@pytest.mark.parametrize("targets", [SHORTER, SLOPE], ids=["shorter", "slope"])
def test_step_replans_and_verify_certifies(step_box, targets, tmp_path):
    box, _ = step_box
    out = tmp_path / "replanned.json"
    run = _replan(box, targets, out)
    assert run.exit_code == 0, run.stdout + run.stderr
    doc = read_json(out)
    assert doc["certified"] is True
    land = _sole_pose(doc, out, 1.0)
    want = {"landing.x": 0.06, "landing.z": 0.0, "landing.pitch": 0.0}
    want |= {k: doc["task"]["targets"][k] for k in targets}
    np.testing.assert_allclose(land.translation, [want["landing.x"], 0.11, want["landing.z"]],
                               atol=1e-6)
    pitch = float(pin.rpy.matrixToRpy(land.rotation)[1])
    assert pitch == pytest.approx(want["landing.pitch"], abs=1e-6)
    run = invoke("verify", str(out), "--samples", "2000")
    assert run.exit_code == 0, run.stdout + run.stderr
    assert "certified: true" in run.stdout


def test_step_outside_the_box_exits_3(step_box, tmp_path):
    box, _ = step_box
    run = _replan(box, {"landing.z": "3cm"}, tmp_path / "no.json")
    assert run.exit_code == 3
    assert "closest reachable" in run.stderr
    assert not (tmp_path / "no.json").exists()
