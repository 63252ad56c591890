"""HOAP-3: acceptance checks of the URDF transcription and of the robot file.

The physical figures (total mass 8.80 kg, legs down at q = 0, hip-to-sole 0.250 m, CoM 0.317 m
above the right sole at q = 0) were measured independently on the facts the URDF was written
from (docs: design notes, section 4); they check the transcription, so they are not tuned here.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pinocchio
import pytest
import yaml

from motionspec.robot import RobotModel, load_robot_model
from motionspec.spec.model import FootSpec, RobotSpec

ROOT = Path(__file__).resolve().parents[1]
ROBOT_FILE = ROOT / "robots" / "hoap3" / "hoap3.yaml"
URDF = ROOT / "robots" / "hoap3" / "hoap3.urdf"
SCHEMA = ROOT / "schemas" / "robot.schema.json"

# Leg joints by function, hip -> ankle; the letters are HOAP-3's: LR leg rotation, LAA leg
# abduction/adduction, LFE leg flexion/extension, KN knee, AFE / AAA ankle pitch / roll.
FUNCTIONS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
LEGS = {
    side: dict(
        zip(
            FUNCTIONS,
            (
                f"WAIST_{side}_LR_joint",
                f"{side}_LR_{side}_LAA_joint",
                f"{side}_LAA_{side}_LFE_joint",
                f"{side}_LFE_{side}_KN_joint",
                f"{side}_KN_{side}_AFE_joint",
                f"{side}_AFE_{side}_AAA_joint",
            ),
            strict=True,
        )
    )
    for side in ("R", "L")
}
# World axis of each function at q = 0 (x forward, y left, z up).
AXIS = {"hip_yaw": 2, "hip_roll": 0, "hip_pitch": 1, "knee": 1, "ankle_pitch": 1, "ankle_roll": 0}
# project_assumptions.leg_torque_limits_Nm in the facts file (OpenRAVE model values).
LEG_TORQUE_NM = {
    "hip_yaw": 3.0,
    "hip_roll": 4.5,
    "hip_pitch": 3.0,
    "knee": 4.5,
    "ankle_pitch": 4.5,
    "ankle_roll": 3.0,
}


def spec_from_yaml(path: Path) -> RobotSpec:
    """A RobotSpec straight from the robot file (stand-in for the spec loader)."""
    raw: dict[str, Any] = yaml.safe_load(path.read_text())
    groups_raw: dict[str, list[str]] = raw.get("groups", {})

    def flatten(name: str) -> list[str]:
        out: list[str] = []
        for item in groups_raw[name]:
            out += flatten(item) if item in groups_raw else [item]
        return out

    limits = raw.get("limits", {})
    return RobotSpec(
        name=raw["name"],
        file=path,
        urdf=Path(raw["urdf"]),
        feet={
            name: FootSpec(name, foot["frame"], tuple(foot["x"]), tuple(foot["y"]))
            for name, foot in raw["feet"].items()
        },
        groups={name: tuple(flatten(name)) for name in groups_raw},
        posture={name: float(value) for name, value in raw.get("posture", {}).items()},
        position_limits={n: tuple(v) for n, v in limits.get("position", {}).items()},
        velocity_limits=dict(limits.get("velocity", {})),
        torque_limits=dict(limits.get("torque", {})),
    )


@pytest.fixture(scope="module")
def spec() -> RobotSpec:
    return spec_from_yaml(ROBOT_FILE)


@pytest.fixture(scope="module")
def robot(spec: RobotSpec) -> RobotModel:
    return load_robot_model(spec)


@pytest.fixture(scope="module")
def free_flyer() -> pinocchio.Model:
    # Total mass and CoM on the free-flyer model: with a fixed base pinocchio moves the
    # base_link + WAIST mass (0.417 kg) onto the universe, which computeTotalMass skips.
    return pinocchio.buildModelFromUrdf(str(URDF), pinocchio.JointModelFreeFlyer())


def placements_at_zero(model: pinocchio.Model) -> pinocchio.Data:
    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, pinocchio.neutral(model))
    return data


def joint_origin(model: pinocchio.Model, data: pinocchio.Data, joint: str) -> np.ndarray:
    return data.oMi[model.getJointId(joint)].translation


def frame(model: pinocchio.Model, data: pinocchio.Data, name: str) -> pinocchio.SE3:
    return data.oMf[model.getFrameId(name)]


# --- the files --------------------------------------------------------------------------------


def test_robot_file_matches_its_schema() -> None:
    schema = json.loads(SCHEMA.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.Draft202012Validator(schema).validate(yaml.safe_load(ROBOT_FILE.read_text()))


def test_schema_rejects_unknown_keys() -> None:
    schema = json.loads(SCHEMA.read_text())
    raw = yaml.safe_load(ROBOT_FILE.read_text())
    validator = jsonschema.Draft202012Validator(schema)
    for bad in (
        {**raw, "extra": 1},
        {**raw, "feet": {"right": {**raw["feet"]["right"], "z": [0, 1]}}},
        {**raw, "limits": {**raw["limits"], "acceleration": {}}},
        {**raw, "limits": {"velocity": {"WAIST_R_LR_joint": -1.0}}},
    ):
        assert not validator.is_valid(bad)


def test_committed_files_name_no_machine_path() -> None:
    for path in (URDF, ROBOT_FILE, SCHEMA):
        text = path.read_text()
        assert not re.search(r"(/work/|/tmp/|/home/|/root/|[A-Z]:\\)", text), path


def test_every_assumed_actuator_limit_is_marked() -> None:
    urdf = URDF.read_text()
    assert urdf.count("<limit ") == 26
    assert len(re.findall(r"<!-- ASSUMED: [^>]*-->\s*<limit ", urdf)) == 26
    section = ROBOT_FILE.read_text().split("\nlimits:", 1)[1]
    entries = [line for line in section.splitlines() if re.match(r"\s+\w+_joint:", line)]
    assert len(entries) == 52
    assert all("# ASSUMED" in line for line in entries)


def test_urdf_and_robot_file_give_the_same_actuator_limits(spec: RobotSpec) -> None:
    urdf_only = pinocchio.buildModelFromUrdf(str(URDF))
    for name in urdf_only.names[1:]:
        idx_v = urdf_only.idx_vs[urdf_only.getJointId(name)]
        assert urdf_only.effortLimit[idx_v] == spec.torque_limits[name], name
        assert urdf_only.velocityLimit[idx_v] == spec.velocity_limits[name], name


# --- physical acceptance checks (design notes, section 4) --------------------------------------


def test_total_mass(robot: RobotModel, free_flyer: pinocchio.Model) -> None:
    assert pinocchio.computeTotalMass(free_flyer) == pytest.approx(8.80, abs=0.01)
    assert sum(inertia.mass for inertia in robot.model.inertias) == pytest.approx(8.80, abs=0.01)
    assert robot.model.inertias[0].mass == pytest.approx(0.417)  # base_link + WAIST


@pytest.mark.parametrize("side", ["R", "L"])
def test_legs_point_down_at_zero(robot: RobotModel, side: str) -> None:
    # Tolerances are 1e-9, not 1e-15: the sources round pi/2 to 1.57079632679.
    model = robot.model
    data = placements_at_zero(model)
    hip = joint_origin(model, data, LEGS[side]["hip_yaw"])
    heights = []
    for joint in LEGS[side].values():
        origin = joint_origin(model, data, joint)
        assert origin[:2] == pytest.approx(hip[:2], abs=1e-9), joint
        heights.append(origin[2])
    knee, ankle = heights[3], heights[4]
    assert heights[:3] == pytest.approx([hip[2]] * 3, abs=1e-9)
    assert hip[2] - knee == pytest.approx(0.105, abs=1e-9)
    assert knee - ankle == pytest.approx(0.105, abs=1e-9)
    assert heights[5] == pytest.approx(ankle, abs=1e-9)


@pytest.mark.parametrize(("side", "outward"), [("R", -1.0), ("L", 1.0)])
def test_hip_to_sole(robot: RobotModel, side: str, outward: float) -> None:
    model = robot.model
    data = placements_at_zero(model)
    hip_to_sole = frame(model, data, f"{side}_SOLE").translation - joint_origin(
        model, data, LEGS[side]["hip_pitch"]
    )
    assert -hip_to_sole[2] == pytest.approx(0.250, abs=1e-9)
    # The sole centre is 14 mm ahead of and 5 mm outward from the ankle (design notes, 5).
    assert hip_to_sole[0] == pytest.approx(0.014, abs=1e-9)
    assert hip_to_sole[1] == pytest.approx(outward * 0.005, abs=1e-9)


def test_com_above_the_right_sole(free_flyer: pinocchio.Model) -> None:
    data = free_flyer.createData()
    q = pinocchio.neutral(free_flyer)
    com = pinocchio.centerOfMass(free_flyer, data, q)
    pinocchio.framesForwardKinematics(free_flyer, data, q)
    sole = frame(free_flyer, data, "R_SOLE").translation
    assert com[2] - sole[2] == pytest.approx(0.317, abs=5e-4)


def test_chest_carries_the_corrected_com_and_the_heavy_load_case(robot: RobotModel) -> None:
    chest = robot.model.inertias[robot.model.getJointId("WAIST_CHEST_joint")]
    assert chest.mass == pytest.approx(3.26)
    # Corrected CoM: 84 mm above the waist pitch axis (the published URDF had it 41 mm below).
    assert chest.lever == pytest.approx([-0.084489, 0.000892912, 0.0841741])


# --- frames and joint functions ---------------------------------------------------------------


@pytest.mark.parametrize("side", ["R", "L"])
def test_sole_frames_are_z_up(robot: RobotModel, spec: RobotSpec, side: str) -> None:
    model = robot.model
    data = placements_at_zero(model)
    base = frame(model, data, "base_link").rotation
    assert base == pytest.approx(np.eye(3), abs=1e-12)
    assert frame(model, data, f"{side}_SOLE").rotation == pytest.approx(base, abs=1e-9)
    # The published sole frames are x up, y right, z forward: the reason R_SOLE/L_SOLE exist.
    foot = frame(model, data, f"{side}_FOOT")
    x_up_y_right_z_forward = np.array([[0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]])
    assert foot.rotation == pytest.approx(x_up_y_right_z_forward, abs=1e-9)
    assert foot.translation == pytest.approx(frame(model, data, f"{side}_SOLE").translation)
    assert {foot_spec.frame for foot_spec in spec.feet.values()} == {"R_SOLE", "L_SOLE"}


@pytest.mark.parametrize("side", ["R", "L"])
def test_leg_joint_names_match_their_function(robot: RobotModel, side: str) -> None:
    model = robot.model
    data = model.createData()
    q = pinocchio.neutral(model)
    pinocchio.computeJointJacobians(model, data, q)
    for function, joint in LEGS[side].items():
        joint_id = model.getJointId(joint)
        jacobian = pinocchio.getJointJacobian(model, data, joint_id, pinocchio.WORLD)
        axis = jacobian[3:, model.idx_vs[joint_id]]
        expected = np.zeros(3)
        expected[AXIS[function]] = 1.0
        assert axis == pytest.approx(expected, abs=1e-9), (function, joint)


@pytest.mark.parametrize(("side", "outward"), [("R", -1.0), ("L", 1.0)])
def test_sole_rectangle_is_the_sl_sole(robot: RobotModel, side: str, outward: float) -> None:
    # SL-hoap3 SL_user.h, around the ankle: heel 0.040 behind, toe 0.068 ahead, 0.0415
    # outward, 0.0315 inward; the ankle is 0.040 above the sole.
    model = robot.model
    data = placements_at_zero(model)
    foot = robot.spec.feet["right" if side == "R" else "left"]
    sole = frame(model, data, foot.frame)
    ankle = joint_origin(model, data, LEGS[side]["ankle_roll"])
    corners = np.array([sole.act(np.array([x, y, 0.0])) - ankle for x in foot.x for y in foot.y])
    assert corners[:, 0].min() == pytest.approx(-0.040, abs=1e-9)
    assert corners[:, 0].max() == pytest.approx(0.068, abs=1e-9)
    outer = corners[:, 1].min() if outward < 0 else corners[:, 1].max()
    inner = corners[:, 1].max() if outward < 0 else corners[:, 1].min()
    assert outer == pytest.approx(outward * 0.0415, abs=1e-9)
    assert inner == pytest.approx(-outward * 0.0315, abs=1e-9)
    assert corners[:, 2] == pytest.approx(np.full(4, -0.040), abs=1e-9)


# --- robot file contents ----------------------------------------------------------------------


def test_groups(robot: RobotModel) -> None:
    groups = robot.spec.groups
    assert groups["right_leg"] == tuple(LEGS["R"].values())
    assert groups["left_leg"] == tuple(LEGS["L"].values())
    assert groups["legs"] == groups["right_leg"] + groups["left_leg"]
    assert sorted(groups["all"]) == sorted(robot.joint_names)
    assert len(groups["all"]) == len(set(groups["all"])) == 26


def test_posture_names_every_joint(robot: RobotModel) -> None:
    posture = robot.neutral_posture()
    assert set(robot.spec.posture) == set(robot.joint_names)
    assert posture["CHEST_R_SFE_joint"] == pytest.approx(np.radians(50))
    assert posture["R_LFE_R_KN_joint"] == pytest.approx(np.radians(20))
    assert posture["WAIST_CHEST_joint"] == 0.0


def test_limits(robot: RobotModel) -> None:
    for side in ("R", "L"):
        for function, joint in LEGS[side].items():
            assert robot.torque_limit(joint) == LEG_TORQUE_NM[function]
            assert robot.velocity_limit(joint) == 6.0
    assert robot.torque_limit("WAIST_CHEST_joint") == 1.5
    assert robot.torque_limit("R_SHR_R_EB_joint") == 3.0
    assert robot.torque_limit("CHEST_H_PAN_joint") == 3.0
    assert robot.position_limits("R_LFE_R_KN_joint") == (0.0872664625997, 2.26892802759)
    assert robot.position_limits("L_SAA_L_SHR_joint") == (-1.58824961931, 1.58824961931)


def test_reduced_to_the_legs(robot: RobotModel) -> None:
    legs = robot.spec.groups["legs"]
    reduced = robot.reduced(legs)
    assert set(reduced.names[1:]) == set(legs)
    assert list(reduced.names[1:]) == [name for name in robot.joint_names if name in legs]
    assert reduced.nq == reduced.nv == 12
    full_mass = sum(inertia.mass for inertia in robot.model.inertias)
    assert sum(inertia.mass for inertia in reduced.inertias) == pytest.approx(full_mass)
    for name in ("R_SOLE", "L_SOLE", "CHEST", "HEAD"):
        assert reduced.existFrame(name)
    joint_id = reduced.getJointId("R_LFE_R_KN_joint")
    assert reduced.effortLimit[reduced.idx_vs[joint_id]] == 4.5


def test_reduced_locks_the_upper_body_at_rest(robot: RobotModel) -> None:
    legs = robot.spec.groups["legs"]
    reduced = robot.reduced(legs)
    angles = {name: 0.1 * (k + 1) for k, name in enumerate(legs)}
    q_reduced = np.array([angles[name] for name in reduced.names[1:]])
    full_data, reduced_data = robot.create_data(), reduced.createData()
    pinocchio.framesForwardKinematics(robot.model, full_data, robot.configuration(angles))
    pinocchio.framesForwardKinematics(reduced, reduced_data, q_reduced)
    for name in ("R_SOLE", "L_SOLE", "HEAD", "R_HAND"):
        full = full_data.oMf[robot.model.getFrameId(name)]
        part = reduced_data.oMf[reduced.getFrameId(name)]
        assert part.homogeneous == pytest.approx(full.homogeneous, abs=1e-12), name
