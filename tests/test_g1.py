"""The Unitree G1 from the ``example-robot-data`` pip package: robot file, frames, kick.

The G1 tests need the package (``pip install 'motionspec[robots]'``; CI installs it) and skip
with that reason otherwise. The tests of the packaged-URDF and ``frames:`` errors do not: they
use a distribution that does not exist, a simulated missing one, or the HOAP-3.

The kick is planned ONCE per module (:func:`g1_plan`), with the CLI, like the HOAP-3 kick in
``conftest.py``; every result test reads that file.
"""

from __future__ import annotations

import importlib.metadata as metadata
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pinocchio as pin
import pytest
import yaml
from test_dynamics import reference
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.dynamics import Dynamics
from motionspec.errors import RobotError, SpecError
from motionspec.motion import Motion
from motionspec.result import urdf_of
from motionspec.robot import RobotModel, load_robot_model
from motionspec.spec import load_robot
from motionspec.spec.packaged import PackagedFile, sha256_of

ROOT = Path(__file__).resolve().parents[1]
G1_FILE = ROOT / "robots" / "g1" / "g1.yaml"
G1_KICK = ROOT / "tasks" / "g1_kick.yaml"
HOAP3_FILE = ROOT / "robots" / "hoap3" / "hoap3.yaml"
ROBOT_SCHEMA = ROOT / "schemas" / "robot.schema.json"
DISTRIBUTION = "example-robot-data"
URDF_PATH = "robots/g1_description/urdf/g1_29dof_rev_1_0.urdf"
INSTALL = "pip install 'motionspec[robots]'"


def _installed() -> str | None:
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return None


needs_g1 = pytest.mark.skipif(
    _installed() is None,
    reason=f"{DISTRIBUTION} is not installed (the G1 URDF): {INSTALL}",
)
RIGHT_LEG = [f"right_{j}_joint" for j in
             ("hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch", "ankle_roll")]
LEFT_LEG = [j.replace("right_", "left_") for j in RIGHT_LEG]


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, text
    return lines[0]


# --- the robot file ----------------------------------------------------------------------------


def test_robot_file_matches_its_schema() -> None:
    schema = json.loads(ROBOT_SCHEMA.read_text())
    raw = yaml.safe_load(G1_FILE.read_text())
    jsonschema.Draft202012Validator(schema).validate(raw)
    assert raw["urdf"] == {"package": DISTRIBUTION, "path": URDF_PATH, "extra": "robots"}
    assert "limits" not in raw  # the URDF's own effort and velocity limits


@pytest.fixture(scope="module")
def g1() -> RobotModel:
    return load_robot_model(load_robot(G1_FILE))


@needs_g1
def test_urdf_is_found_inside_the_installed_distribution(g1: RobotModel) -> None:
    spec = g1.spec
    assert spec.urdf_package == PackagedFile(DISTRIBUTION, URDF_PATH, "robots")
    dist = metadata.distribution(DISTRIBUTION)
    recorded = [f for f in dist.files or [] if str(f).endswith(URDF_PATH)]
    assert len(recorded) == 1
    assert spec.urdf == Path(dist.locate_file(recorded[0])).resolve() == g1.urdf_path
    assert spec.urdf.is_absolute() and spec.urdf.is_file()


@needs_g1
def test_sole_frames_are_fixed_frames_on_the_ankle_roll_links(g1: RobotModel) -> None:
    model = g1.model
    assert {"right_sole", "left_sole"} <= set(g1.frame_names)
    assert g1.frame_names[-2:] == ("right_sole", "left_sole")
    for side in ("right", "left"):
        frame = model.frames[model.getFrameId(f"{side}_sole")]
        link_id = model.getFrameId(f"{side}_ankle_roll_link")
        link = model.frames[link_id]
        assert frame.type == pin.FrameType.OP_FRAME
        assert frame.parentJoint == model.getJointId(f"{side}_ankle_roll_joint")
        assert frame.parentFrame == link_id
        expected = link.placement * pin.SE3(np.eye(3), np.array([0.035, 0.0, -0.035]))
        assert frame.placement.isApprox(expected, 1e-14)


@needs_g1
def test_reduced_models_keep_the_added_frames(g1: RobotModel) -> None:
    full, reduced = g1.model, g1.reduced(RIGHT_LEG + LEFT_LEG)
    assert reduced.nq == 12
    q_full = g1.configuration()
    q_red = np.array([q_full[full.idx_qs[full.getJointId(reduced.names[j])]]
                      for j in range(1, reduced.njoints)])
    d_full, d_red = full.createData(), reduced.createData()
    pin.framesForwardKinematics(full, d_full, q_full)
    pin.framesForwardKinematics(reduced, d_red, q_red)
    for name in ("right_sole", "left_sole"):
        assert reduced.existFrame(name)
        a, b = d_full.oMf[full.getFrameId(name)], d_red.oMf[reduced.getFrameId(name)]
        assert a.isApprox(b, 1e-12)


def _sole_spheres(urdf: Path, link: str) -> list[tuple[np.ndarray, float]]:
    """The URDF's collision spheres of ``link``: (centre in the link frame, radius)."""
    root = ET.parse(urdf).getroot()
    element = next(e for e in root.iter("link") if e.get("name") == link)
    out = []
    for collision in element.iter("collision"):
        sphere = collision.find("geometry/sphere")
        if sphere is not None:
            xyz = collision.find("origin").get("xyz")
            out.append((np.array([float(v) for v in xyz.split()]), float(sphere.get("radius"))))
    return out


@needs_g1
def test_sole_rectangle_comes_from_the_contact_spheres(g1: RobotModel) -> None:
    # The sole frame is at the centre of the largest rectangle inside the four contact points,
    # on the plane the spheres touch; the ankle (the ankle roll link's origin) projects into it.
    for side, foot in g1.spec.feet.items():
        added = next(f for f in g1.spec.frames if f.name == foot.frame)
        spheres = _sole_spheres(g1.urdf_path, added.parent)
        assert len(spheres) == 4
        contacts = np.array([c - [0, 0, r] for c, r in spheres]) - np.array(added.xyz)
        np.testing.assert_allclose(contacts[:, 2], 0.0, atol=1e-12, err_msg=side)
        heel, toe = contacts[:, 0].min(), contacts[:, 0].max()
        half_width = np.abs(contacts[:, 1]).min()
        np.testing.assert_allclose(foot.x, (heel, toe), atol=1e-12)
        np.testing.assert_allclose(foot.y, (-half_width, half_width), atol=1e-12)
        ankle = -np.array(added.xyz)
        assert foot.x[0] < ankle[0] < foot.x[1] and foot.y[0] < ankle[1] < foot.y[1]
        assert added.rpy == (0.0, 0.0, 0.0)


@needs_g1
def test_posture_puts_both_soles_flat_level_and_z_up(g1: RobotModel) -> None:
    model = g1.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, g1.configuration())
    right = data.oMf[model.getFrameId("right_sole")]
    left = right.inverse() * data.oMf[model.getFrameId("left_sole")]
    # Flat and at the same height: the left sole is the right one moved 0.237 m to the left.
    np.testing.assert_allclose(left.rotation, np.eye(3), atol=1e-8)
    np.testing.assert_allclose(left.translation, [0.0, 0.237, 0.0], atol=1e-8)
    # z-up, x forward, y left: the pelvis stands upright above the soles, facing +x.
    pelvis = right.inverse() * data.oMi[0]
    assert pelvis.translation[2] > 0.7
    assert pelvis.rotation[2, 2] > np.cos(0.01)  # pelvis z within 0.01 rad of the sole's
    assert pelvis.rotation[0, 0] > 0.99  # pelvis x (the robot's forward) along sole x
    # The toe contact spheres are ahead of the heel ones (+x), the left foot on +y.
    spheres = _sole_spheres(g1.urdf_path, "right_ankle_roll_link")
    assert max(c[0] for c, _ in spheres) > 0 > min(c[0] for c, _ in spheres)


@needs_g1
def test_posture_is_balanced_on_the_right_foot(g1: RobotModel) -> None:
    legs = RIGHT_LEG + LEFT_LEG
    dyn = Dynamics.build(g1.reduced(legs), "right_sole", legs)
    posture = g1.neutral_posture()
    q = np.array([posture[j] for j in legs])
    zeros = np.zeros(len(legs))
    _, wrench, zmp = (np.asarray(v).ravel() for v in dyn.inverse(q, zeros, zeros))
    mass = sum(inertia.mass for inertia in g1.model.inertias)
    np.testing.assert_allclose(wrench[:3], [0.0, 0.0, mass * 9.81], atol=1e-9)
    np.testing.assert_allclose(zmp, 0.0, atol=1e-6)  # the CoM above the sole centre
    assert 33.0 < mass < 34.0


@needs_g1
def test_dynamics_match_pinocchio_rnea(g1: RobotModel) -> None:
    legs = RIGHT_LEG + LEFT_LEG
    dyn = Dynamics.build(g1.reduced(legs), "right_sole", legs)
    frames = [(f.name, f.parent, pin.SE3(pin.rpy.rpyToMatrix(*f.rpy), np.array(f.xyz)))
              for f in g1.spec.frames]
    locked = {j: v for j, v in g1.neutral_posture().items() if j not in legs}
    rng = np.random.default_rng(11)
    for _ in range(3):
        q = np.array([g1.neutral_posture()[j] for j in legs]) + rng.uniform(-0.3, 0.3, 12)
        qd, qdd = rng.uniform(-3, 3, 12), rng.uniform(-20, 20, 12)
        tau, wrench, zmp = (np.asarray(v).ravel() for v in dyn.inverse(q, qd, qdd))
        tau_ref, wrench_ref = reference(g1.urdf_path, "right_sole", legs, locked, q, qd, qdd,
                                        frames)
        np.testing.assert_allclose(tau, tau_ref, atol=1e-8, rtol=0)
        np.testing.assert_allclose(wrench, wrench_ref, atol=1e-8, rtol=0)
        np.testing.assert_allclose(zmp, [-wrench_ref[4] / wrench_ref[2],
                                         wrench_ref[3] / wrench_ref[2]], atol=1e-9)


# --- the kick ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class G1Plan:
    path: Path
    doc: dict[str, Any]
    stdout: str


@pytest.fixture(scope="module")
def g1_plan(tmp_path_factory: pytest.TempPathFactory) -> G1Plan:
    if _installed() is None:
        pytest.skip(f"{DISTRIBUTION} is not installed (the G1 URDF): {INSTALL}")
    out = tmp_path_factory.mktemp("g1") / "plan.json"
    run = invoke("plan", str(G1_KICK), "-o", str(out))
    assert run.exit_code == 0, f"planning the G1 kick failed:\n{run.stderr}\n{run.exception!r}"
    return G1Plan(out, json.loads(out.read_text(encoding="utf-8")), run.stdout)


def test_kick_plans_and_certifies(g1_plan: G1Plan) -> None:
    doc = g1_plan.doc
    assert doc["certified"] is True
    assert doc["solver"]["status"] == "optimal"
    assert "certified: True" in g1_plan.stdout
    assert doc["trajectory"]["joints"] == list(load_robot(G1_FILE).groups["legs"])
    assert doc["robot"]["support_frame"] == "right_sole"
    assert 0.2 < doc["trajectory"]["duration"] < 4.0  # strictly inside the duration bounds
    assert max(abs(r) for e in doc["equalities"] for r in e["residual"]) < 1e-8


def test_result_lists_the_added_frames(g1_plan: G1Plan) -> None:
    robot = g1_plan.doc["robot"]
    assert robot["extra_frames"] == [
        {"name": "right_sole", "parent": "right_ankle_roll_link",
         "xyz": [0.035, 0.0, -0.035], "rpy": [0.0, 0.0, 0.0]},
        {"name": "left_sole", "parent": "left_ankle_roll_link",
         "xyz": [0.035, 0.0, -0.035], "rpy": [0.0, 0.0, 0.0]},
    ]
    urdf = Path(robot["urdf"])
    assert urdf.is_absolute() and urdf == load_robot(G1_FILE).urdf
    assert robot["urdf_package"] == {"distribution": DISTRIBUTION, "version": _installed(),
                                     "path": URDF_PATH, "sha256": sha256_of(urdf)}


def test_the_result_alone_rebuilds_the_model_from_the_urdf(g1_plan: G1Plan) -> None:
    # What another tool does: the URDF, plus each extra frame on its link, and nothing else.
    robot = g1_plan.doc["robot"]
    model = pin.buildModelFromUrdf(robot["urdf"])
    for f in robot["extra_frames"]:
        link_id = model.getFrameId(f["parent"])
        link = model.frames[link_id]
        placement = pin.SE3(pin.rpy.rpyToMatrix(*f["rpy"]), np.array(f["xyz"]))
        model.addFrame(pin.Frame(f["name"], link.parentJoint, link_id,
                                 link.placement * placement, pin.FrameType.OP_FRAME))
    assert model.existFrame(robot["support_frame"])
    motion = Motion.from_file(g1_plan.path)
    left = motion.dynamics.frame("left_sole")
    q, qd, _ = motion.state(np.array([0.5]))
    p = np.asarray(left(q[:, 0], qd[:, 0])[0]).ravel()
    np.testing.assert_allclose(p, [0.05, 0.237, 0.08], atol=1e-8)  # the ball


def test_verify_certifies_the_kick(g1_plan: G1Plan) -> None:
    run = invoke("verify", str(g1_plan.path))
    assert run.exit_code == 0, (run.stdout, run.stderr, run.exception)
    assert "certified: true" in run.stdout


def test_packaged_urdf_is_found_again_when_its_path_is_gone(g1_plan: G1Plan,
                                                              tmp_path: Path) -> None:
    doc = json.loads(json.dumps(g1_plan.doc))
    doc["robot"]["urdf"] = str(tmp_path / "old-venv" / "g1.urdf")
    assert urdf_of(doc, tmp_path / "plan.json") == load_robot(G1_FILE).urdf
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(doc), encoding="utf-8")
    assert Motion.from_file(moved).dynamics.support_frame == "right_sole"


def test_a_changed_packaged_urdf_is_refused(g1_plan: G1Plan, tmp_path: Path) -> None:
    doc = json.loads(json.dumps(g1_plan.doc))
    doc["robot"]["urdf_package"]["sha256"] = "0" * 64
    with pytest.raises(SpecError, match=r"robot\.urdf_package: .* differs from the URDF"):
        urdf_of(doc, tmp_path / "plan.json")


def test_hoap3_results_have_no_extra_frames(kick_plan) -> None:
    assert kick_plan.doc["robot"]["extra_frames"] == []
    assert "urdf_package" not in kick_plan.doc["robot"]


# --- errors (no G1 needed) ---------------------------------------------------------------------


def _copy_robot(folder: Path, source: Path, old: str, new: str) -> Path:
    text = source.read_text(encoding="utf-8")
    assert text.count(old) == 1
    path = folder / source.name
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def test_missing_distribution_is_one_line_naming_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The bundled G1 kick on a machine without example-robot-data, simulated.
    real = metadata.distribution

    def distribution(name: str):
        if name == DISTRIBUTION:
            raise metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(metadata, "distribution", distribution)
    run = invoke("validate", str(G1_KICK))
    assert run.exit_code == 2, (run.stdout, run.stderr, run.exception)
    line = one_line(run.stderr)
    assert line.startswith(f"error: {G1_FILE}:")
    assert ": urdf: " in line
    assert f"'{DISTRIBUTION}'" in line and "is not installed" in line
    assert line.endswith(f"; {INSTALL}")


def test_unknown_distribution_in_a_robot_file(tmp_path: Path) -> None:
    robot = _copy_robot(tmp_path, G1_FILE, f"package: {DISTRIBUTION}",
                        "package: motionspec-no-such-robot-data")
    with pytest.raises(RobotError) as info:
        load_robot(robot)
    text = str(info.value)
    line = G1_FILE.read_text(encoding="utf-8").splitlines().index("urdf:") + 1
    assert text.startswith(f"{robot}:{line}: urdf: URDF '{URDF_PATH}': the Python distribution "
                           "'motionspec-no-such-robot-data' that holds it is not installed")
    assert text.endswith(f"; {INSTALL}")
    task = tmp_path / "task.yaml"
    task.write_text(G1_KICK.read_text(encoding="utf-8").replace(
        "robot: ../robots/g1/g1.yaml", f"robot: {robot}"), encoding="utf-8")
    run = invoke("plan", str(task), "-o", str(tmp_path / "plan.json"))
    assert run.exit_code == 2
    assert one_line(run.stderr) == f"error: {text}"
    assert not (tmp_path / "plan.json").exists()


@needs_g1
def test_unknown_file_in_the_distribution(tmp_path: Path) -> None:
    robot = _copy_robot(tmp_path, G1_FILE, f"path: {URDF_PATH}",
                        "path: robots/g1_description/urdf/g1.urdf")
    with pytest.raises(RobotError, match=r"urdf: URDF .*: example-robot-data \S+ has no file "
                       r"'robots/g1_description/urdf/g1\.urdf'; fix the path; closest: .+ "
                       r"\(of \d+ \.urdf files\)"):
        load_robot(robot)


FRAME = "frames:\n  - {name: R_TOE, parent: R_FOOT, xyz: [0.05, 0, 0]}\n"


@pytest.mark.parametrize(("frame", "message"), [
    ("{name: R_TOE, parent: R_FOTO, xyz: [0.05, 0, 0]}",
     "frames[0].parent: unknown URDF link 'R_FOTO'; did you mean 'R_FOOT'? use a link of the "
     "URDF: "),
    ("{name: R_SOLE, parent: R_FOOT, xyz: [0.05, 0, 0]}",
     "frames[0].name: frame 'R_SOLE' has the name of a URDF link; rename the frame"),
    ("{name: R_KN_R_AFE_joint, parent: R_FOOT, xyz: [0.05, 0, 0]}",
     "frames[0].name: frame 'R_KN_R_AFE_joint' has the name of a URDF joint"),
])
def test_bad_frame_is_one_line(tmp_path: Path, frame: str, message: str) -> None:
    (tmp_path / "hoap3.urdf").write_bytes((HOAP3_FILE.parent / "hoap3.urdf").read_bytes())
    robot = _copy_robot(tmp_path, HOAP3_FILE, "\nfeet:\n", f"\nframes:\n  - {frame}\nfeet:\n")
    with pytest.raises(RobotError) as info:
        load_robot(robot)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"{robot}:")
    assert message in text
    if "parent" in message:
        assert "base_link, CHEST" in text.split("use a link of the URDF: ")[1]  # valid links listed


def test_added_frames_work_on_any_robot(tmp_path: Path) -> None:
    # A toe frame on the HOAP-3 foot: in the model, in the task loader's frame checks.
    (tmp_path / "hoap3.urdf").write_bytes((HOAP3_FILE.parent / "hoap3.urdf").read_bytes())
    robot = _copy_robot(tmp_path, HOAP3_FILE, "\nfeet:\n", f"\n{FRAME}feet:\n")
    robot_model = load_robot_model(load_robot(robot))
    model = robot_model.model
    toe, foot = model.getFrameId("R_TOE"), model.getFrameId("R_FOOT")
    assert model.frames[toe].parentJoint == model.frames[foot].parentJoint
    np.testing.assert_allclose(
        (model.frames[foot].placement.inverse() * model.frames[toe].placement).translation,
        [0.05, 0.0, 0.0])
