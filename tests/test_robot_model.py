"""RobotModel on a small made-up robot: limit merging, reduced models, error messages."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio
import pytest

from motionspec.errors import RobotError
from motionspec.robot import RobotModel, load_robot_model
from motionspec.spec.model import FootSpec, RobotSpec

# base (1 kg) -- yaw (z) -- thigh (0.5 kg) -- pitch (y) -- shank (0.25 kg) == sole (frame)
#      \-- arm (x) -- arm (0.1 kg)
TOY_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <link name="base">
    <inertial><origin xyz="0 0 0.1"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="thigh">
    <inertial><origin xyz="0 0 -0.1"/><mass value="0.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
  </link>
  <link name="shank">
    <inertial><origin xyz="0 0 -0.1"/><mass value="0.25"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0005"/></inertial>
  </link>
  <link name="sole"/>
  <link name="arm">
    <inertial><origin xyz="0.05 0 0"/><mass value="0.1"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0001" iyz="0" izz="0.0001"/></inertial>
  </link>
  <joint name="yaw" type="revolute">
    <parent link="base"/><child link="thigh"/>
    <origin xyz="0 0 -0.05"/><axis xyz="0 0 1"/>
    <limit lower="-1.0" upper="1.0" effort="10.0" velocity="2.0"/>
  </joint>
  <joint name="pitch" type="revolute">
    <parent link="thigh"/><child link="shank"/>
    <origin xyz="0 0 -0.2"/><axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" effort="5.0" velocity="3.0"/>
  </joint>
  <joint name="shank_sole" type="fixed">
    <parent link="shank"/><child link="sole"/>
    <origin xyz="0.01 0 -0.2"/>
  </joint>
  <joint name="arm_joint" type="revolute">
    <parent link="base"/><child link="arm"/>
    <origin xyz="0 0.1 0.2"/><axis xyz="1 0 0"/>
    <limit lower="-0.5" upper="0.5" effort="1.0" velocity="4.0"/>
  </joint>
</robot>
"""
TOY_MASS = 1.85
YAW_LIMIT = '<limit lower="-1.0" upper="1.0" effort="10.0" velocity="2.0"/>'


@pytest.fixture
def toy_spec(tmp_path: Path) -> RobotSpec:
    (tmp_path / "toy.urdf").write_text(TOY_URDF)
    return RobotSpec(
        name="toy",
        file=tmp_path / "toy.yaml",
        urdf=Path("toy.urdf"),
        feet={"right": FootSpec("right", "sole", (-0.05, 0.05), (-0.03, 0.03))},
        groups={"leg": ("yaw", "pitch"), "all": ("yaw", "pitch", "arm_joint")},
        posture={"pitch": 0.3, "arm_joint": -0.2},
    )


@pytest.fixture
def toy(toy_spec: RobotSpec) -> RobotModel:
    return load_robot_model(toy_spec)


def load_error(spec: RobotSpec) -> str:
    with pytest.raises(RobotError) as info:
        load_robot_model(spec)
    return str(info.value)


def world_sole(model: pinocchio.Model, q: np.ndarray) -> pinocchio.SE3:
    data = model.createData()
    pinocchio.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId("sole")]


# --- names, posture ---------------------------------------------------------------------------


def test_names_follow_pinocchio(toy: RobotModel) -> None:
    # urdfdom orders a link's child joints by name, so pinocchio's depth-first order starts
    # with arm_joint.
    assert toy.joint_names == tuple(toy.model.names[1:]) == ("arm_joint", "yaw", "pitch")
    assert set(toy.joint_names) == {"yaw", "pitch", "arm_joint"}
    assert set(toy.frame_names) == {"base", "thigh", "shank", "sole", "arm"}


def test_urdf_is_resolved_against_the_robot_file(
    toy_spec: RobotSpec, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    robot = load_robot_model(toy_spec)
    assert robot.urdf_path == tmp_path / "toy.urdf"


def test_neutral_posture_defaults_to_zero(toy: RobotModel) -> None:
    assert toy.neutral_posture() == {"yaw": 0.0, "pitch": 0.3, "arm_joint": -0.2}
    assert list(toy.neutral_posture()) == list(toy.joint_names)


def test_configuration_overrides_posture(toy: RobotModel) -> None:
    q = toy.configuration({"yaw": 0.5})
    for name, value in {"yaw": 0.5, "pitch": 0.3, "arm_joint": -0.2}.items():
        assert q[toy.model.idx_qs[toy.model.getJointId(name)]] == value


def test_model_is_frozen(toy: RobotModel) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        toy.joint_names = ()  # type: ignore[misc]


# --- limits -----------------------------------------------------------------------------------


def test_limits_come_from_the_urdf(toy: RobotModel) -> None:
    assert toy.position_limits("yaw") == (-1.0, 1.0)
    assert toy.velocity_limit("pitch") == 3.0
    assert toy.torque_limit("arm_joint") == 1.0


def test_spec_limits_override_the_urdf_joint_by_joint(toy_spec: RobotSpec) -> None:
    spec = dataclasses.replace(
        toy_spec,
        position_limits={"yaw": (-0.5, 0.25)},
        velocity_limits={"pitch": 1.5},
        torque_limits={"yaw": 7.0},
    )
    robot = load_robot_model(spec)
    assert robot.position_limits("yaw") == (-0.5, 0.25)
    assert robot.position_limits("pitch") == (-2.0, 2.0)
    assert robot.velocity_limit("pitch") == 1.5
    assert robot.velocity_limit("yaw") == 2.0
    assert robot.torque_limit("yaw") == 7.0
    assert robot.torque_limit("pitch") == 5.0


def test_unknown_joint_in_a_query_lists_valid_names(toy: RobotModel) -> None:
    with pytest.raises(RobotError, match="unknown joint 'yaww'") as info:
        toy.torque_limit("yaww")
    assert "did you mean 'yaw'?" in str(info.value)
    assert "valid joints: arm_joint, yaw, pitch" in str(info.value)


# --- reduced models ---------------------------------------------------------------------------


def test_reduced_has_exactly_the_planned_joints_in_pinocchio_order(toy: RobotModel) -> None:
    reduced = toy.reduced(["pitch", "yaw"])  # asked out of order on purpose
    assert list(reduced.names[1:]) == [n for n in toy.joint_names if n in {"yaw", "pitch"}]
    assert reduced.nq == 2


def test_reduced_keeps_the_total_mass(toy: RobotModel) -> None:
    # The universe (index 0) holds the root link and every body locked onto it.
    full = sum(inertia.mass for inertia in toy.model.inertias)
    for planned in (["yaw", "pitch"], ["pitch"], [], list(toy.joint_names)):
        reduced = toy.reduced(planned)
        assert sum(inertia.mass for inertia in reduced.inertias) == pytest.approx(full)
    assert full == pytest.approx(TOY_MASS)


def test_reduced_locks_at_the_posture(toy: RobotModel) -> None:
    reduced = toy.reduced(["yaw"])
    q_reduced = np.array([0.4])
    expected = world_sole(toy.model, toy.configuration({"yaw": 0.4}))
    got = world_sole(reduced, q_reduced)
    assert np.allclose(got.homogeneous, expected.homogeneous, atol=1e-12)
    # ... and the posture matters: the locked pitch (0.3 rad) is not at 0.
    straight = world_sole(toy.model, toy.configuration({"yaw": 0.4, "pitch": 0.0}))
    assert not np.allclose(got.homogeneous, straight.homogeneous, atol=1e-6)


def test_reduced_carries_the_merged_limits(toy_spec: RobotSpec) -> None:
    robot = load_robot_model(dataclasses.replace(toy_spec, torque_limits={"pitch": 0.5}))
    reduced = robot.reduced(["yaw", "pitch"])
    assert reduced.effortLimit[reduced.idx_vs[reduced.getJointId("pitch")]] == 0.5
    assert reduced.effortLimit[reduced.idx_vs[reduced.getJointId("yaw")]] == 10.0


def test_reduced_rejects_unknown_and_repeated_joints(toy: RobotModel) -> None:
    with pytest.raises(RobotError, match="planned joint 'knee' is not a movable joint"):
        toy.reduced(["yaw", "knee"])
    with pytest.raises(RobotError, match="named more than once: yaw"):
        toy.reduced(["yaw", "yaw"])


# --- robot file errors ------------------------------------------------------------------------


def test_missing_urdf(toy_spec: RobotSpec) -> None:
    text = load_error(dataclasses.replace(toy_spec, urdf=Path("nope.urdf")))
    assert "toy.yaml: urdf: URDF file not found: nope.urdf" in text
    assert "relative to the robot file" in text


def test_unreadable_urdf_quotes_the_parser_and_prints_nothing(
    toy_spec: RobotSpec, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    assert YAW_LIMIT in TOY_URDF
    (tmp_path / "toy.urdf").write_text(TOY_URDF.replace(YAW_LIMIT, ""))
    text = load_error(toy_spec)
    assert "toy.yaml: urdf: pinocchio cannot read the URDF toy.urdf" in text
    assert "does not specify limits" in text  # urdfdom's own words
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_not_xml(toy_spec: RobotSpec, tmp_path: Path) -> None:
    (tmp_path / "toy.urdf").write_text("not a robot")
    assert "pinocchio cannot read the URDF" in load_error(toy_spec)


def test_loading_prints_nothing(toy_spec: RobotSpec, capfd: pytest.CaptureFixture[str]) -> None:
    load_robot_model(toy_spec)
    out, err = capfd.readouterr()
    assert out == "" and err == ""


def test_joint_with_two_configuration_variables(toy_spec: RobotSpec, tmp_path: Path) -> None:
    urdf = TOY_URDF.replace(
        'name="arm_joint" type="revolute"', 'name="arm_joint" type="continuous"'
    )
    (tmp_path / "toy.urdf").write_text(urdf)
    text = load_error(toy_spec)
    assert "joint 'arm_joint' of toy.urdf is a JointModelRUBX" in text
    assert "use revolute or prismatic joints" in text


def test_unknown_foot_frame(toy_spec: RobotSpec) -> None:
    spec = dataclasses.replace(
        toy_spec, feet={"right": FootSpec("right", "sole_", (-1, 1), (-1, 1))}
    )
    text = load_error(spec)
    assert "toy.yaml: feet.right.frame: sole frame 'sole_' is not a link of toy.urdf" in text
    assert "did you mean 'sole'?" in text
    assert "valid links:" in text


def test_unknown_joint_in_a_group(toy_spec: RobotSpec) -> None:
    text = load_error(dataclasses.replace(toy_spec, groups={"leg": ("yaw", "pich")}))
    assert "toy.yaml: groups.leg: joint 'pich' is not a movable joint of toy.urdf" in text
    assert "did you mean 'pitch'? valid joints: arm_joint, yaw, pitch" in text


def test_fixed_joint_is_not_movable(toy_spec: RobotSpec) -> None:
    text = load_error(dataclasses.replace(toy_spec, posture={"shank_sole": 0.0}))
    assert "posture.shank_sole: joint 'shank_sole' is not a movable joint" in text


@pytest.mark.parametrize(
    ("field", "value", "path"),
    [
        ("position_limits", {"knee": (0.0, 1.0)}, "limits.position.knee"),
        ("velocity_limits", {"knee": 1.0}, "limits.velocity.knee"),
        ("torque_limits", {"knee": 1.0}, "limits.torque.knee"),
    ],
)
def test_unknown_joint_in_limits(toy_spec: RobotSpec, field: str, value: dict, path: str) -> None:
    text = load_error(dataclasses.replace(toy_spec, **{field: value}))
    assert f"toy.yaml: {path}: joint 'knee' is not a movable joint of toy.urdf" in text
    assert "valid joints:" in text


def test_every_problem_is_reported_at_once(toy_spec: RobotSpec) -> None:
    spec = dataclasses.replace(
        toy_spec, posture={"knee": 0.0}, torque_limits={"hip": 1.0}, groups={"g": ("yaw",)}
    )
    text = load_error(spec)
    assert "toy.yaml: 2 problems:" in text
    assert "posture.knee: joint 'knee'" in text
    assert "limits.torque.hip: joint 'hip'" in text


def test_rest_angle_outside_the_limits(toy_spec: RobotSpec) -> None:
    text = load_error(dataclasses.replace(toy_spec, posture={"yaw": 1.5}))
    assert "posture.yaw: rest angle 1.5 is outside the position limits [-1.0, 1.0]" in text
    # The check uses the merged limits: widening them in the robot file fixes it.
    spec = dataclasses.replace(toy_spec, posture={"yaw": 1.5}, position_limits={"yaw": (-2, 2)})
    assert load_robot_model(spec).neutral_posture()["yaw"] == 1.5


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"position_limits": {"yaw": (0.5, -0.5)}}, "limits.position.yaw: position limits"),
        ({"velocity_limits": {"yaw": 0.0}}, "limits.velocity.yaw: velocity limit 0.0 is not"),
        ({"torque_limits": {"yaw": -1.0}}, "limits.torque.yaw: torque limit -1.0 is not positive"),
        (
            {"feet": {"right": FootSpec("right", "sole", (0.05, -0.05), (-0.03, 0.03))}},
            "feet.right.x: sole bounds [0.05, -0.05] are empty",
        ),
    ],
)
def test_values_out_of_range(toy_spec: RobotSpec, changes: dict, fragment: str) -> None:
    assert fragment in load_error(dataclasses.replace(toy_spec, **changes))
