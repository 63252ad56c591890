"""Task and robot files -> frozen specs: a valid task in full, robot files, YAML line maps."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import re
import shutil
import warnings
from pathlib import Path
from typing import Any, ClassVar

import pytest
import yaml
from jsonschema import Draft202012Validator

from motionspec import registry
from motionspec.errors import MotionspecError, RobotError, SpecError
from motionspec.spec import (
    BackendSpec,
    BasisSpec,
    DurationSpec,
    SolverSpec,
    TaskSpec,
    load_robot,
    load_task,
    load_yaml_file,
)
from motionspec.spec.schemas import find_schema, load_schema
from motionspec.spec.yaml_io import load_yaml_text

DATA = Path(__file__).parent / "data" / "spec"
REPO = Path(__file__).resolve().parents[1]


def _fakes():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("spec_fake_plugins", DATA / "fake_plugins.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FAKES = _fakes()
KICK = DATA / "tasks" / "kick.yaml"
MINIMAL = """\
name: minimal
robot: ../robot/mini.yaml
support: left
joints: [right_leg]
duration: {initial: 1, min: 0.5, max: 2}
"""


def load(path: Path | str, **kwargs: Any) -> TaskSpec:
    constraints, costs = FAKES.registries()
    kwargs.setdefault("constraint_registry", constraints)
    kwargs.setdefault("cost_registry", costs)
    return load_task(path, **kwargs)


@pytest.fixture
def workspace(tmp_path: Path) -> Path:
    shutil.copytree(DATA / "robot", tmp_path / "robot")
    (tmp_path / "tasks").mkdir()
    return tmp_path


def write_task(root: Path, text: str, name: str = "task.yaml") -> Path:
    path = root / "tasks" / name
    path.write_text(text, encoding="utf-8")
    return path


# --------------------------------------------------------------------------- a valid task


def test_valid_task() -> None:
    task = load(KICK)
    assert task.name == "mini_kick"
    assert task.file == KICK.resolve()
    assert task.sha256 == hashlib.sha256(KICK.read_bytes()).hexdigest()
    assert task.robot.name == "mini"
    assert task.robot.file == (DATA / "robot" / "mini.yaml").resolve()
    assert task.robot.urdf == (DATA / "robot" / "mini.urdf").resolve()
    assert task.support == "right"
    assert task.joints == (
        "R_HIP_joint", "R_KNEE_joint", "L_HIP_joint", "L_KNEE_joint", "WAIST_CHEST_joint",
    )
    assert task.basis == BasisSpec(degree=5, coefficients=5, start_zero=(1, 2), end_zero=(1, 2))
    assert task.duration == DurationSpec(initial=1.0, min=pytest.approx(0.3), max=3.0)
    assert task.targets == {"ball.x": pytest.approx(0.01), "ball.height": 0.03}
    assert task.target_kinds == {"ball.x": "length", "ball.height": "length"}
    assert task.backend == BackendSpec("taylor", 50, 100, {"order": 3})
    assert task.solver == SolverSpec(1000, 1e-8, 0, "auto", {"mu_strategy": "adaptive"})
    expected = yaml.safe_load(KICK.read_text(encoding="utf-8"))
    expected["solver"]["tol"] = 1e-8  # YAML 1.2 reading; PyYAML's 1.1 gives the string "1e-8"
    assert task.raw == expected
    # Checked, and kept as written: motionspec inflate resolves it against the compiled task.
    assert task.raw["inflate"] == {"parameters": [{"joints": ["legs"], "index": 2}],
                                   "weights": "distance"}


def test_valid_task_terms() -> None:
    task = load(KICK)
    (cost,) = task.costs
    assert (cost.type, cost.params, cost.name) == ("torque_squared", {"weight": 1.0}, None)
    assert [t.type for t in task.equalities] == ["frame_position", "frame_position",
                                                 "frame_velocity"]
    first, contact, velocity = task.equalities
    assert first.params == {"frame": "L_SOLE", "at": 0.0, "value": {"x": 0.0, "y": 0.11, "z": 0.0}}
    # A target reference keeps the target's name, so it can be changed without reloading.
    assert contact.params["value"] == {"x": "ball.x", "z": "ball.height"}
    assert contact.name == "ball_contact"
    assert contact.origin.line == 15 and contact.origin.path == "equalities[1]"
    assert str(contact.origin).endswith("kick.yaml:15: equalities[1]")
    assert velocity.params["value"] == {"x": pytest.approx(0.6), "y": 0.0, "z": 0.0}
    assert all(isinstance(v, float) for v in velocity.params["value"].values())
    position, speed, torque, zmp, *ground = task.inequalities
    # ground: (default) adds the floor of the other foot and the support's contact wrench
    assert [(t.type, t.name) for t in ground] == [("floor", "floor_left"),
                                                   ("contact_wrench", "contact_wrench")]
    # the schema defaults are filled in: what `motionspec terms` lists is what a term gets
    assert position.params == {} and zmp.params == {"axes": ["x", "y"], "min_normal_force": 1.0}
    assert speed.params == {"limits": {"R_KNEE_joint": pytest.approx(math.pi)}}  # 180 deg/s
    assert torque.params == {"limits": {"R_HIP_joint": 2.5}}


def test_specs_are_frozen() -> None:
    task = load(KICK)
    with pytest.raises(AttributeError):
        task.name = "other"  # type: ignore[misc]


def test_defaults_when_sections_are_omitted(workspace: Path) -> None:
    task = load(write_task(workspace, MINIMAL))
    assert task.basis == BasisSpec()
    assert task.backend == BackendSpec()
    assert task.solver == SolverSpec()
    assert task.costs == task.equalities == ()
    # The ground's terms (the floor of every other foot, the contact wrench) are the only
    # inequalities of a task that lists none; `ground: none` drops them too.
    assert {t.type for t in task.inequalities} == {"floor", "contact_wrench"}
    assert load(write_task(workspace, MINIMAL + "ground: none\n")).inequalities == ()
    assert task.targets == {} and task.target_kinds == {}
    assert task.joints == ("R_HIP_joint", "R_KNEE_joint")
    assert task.duration == DurationSpec(1.0, 0.5, 2.0)
    assert all(isinstance(v, float) for v in (task.duration.initial, task.duration.max))


def test_plugin_defaults_and_term_joint_groups(workspace: Path) -> None:
    class Weighted:  # a cost whose schema has a default
        kind = "cost"
        params_schema: ClassVar[dict[str, Any]] = {
            "type": "object", "additionalProperties": False,
            "properties": {"weight": {"type": "number", "default": 1.0},
                           "joints": {"type": "array", "items": {"type": "string"}}}}

    constraints, costs = FAKES.registries()
    costs.register("weighted", Weighted)
    text = MINIMAL + (
        "cost:\n  - {type: weighted, joints: [left_leg, WAIST_CHEST_joint]}\n"
        "  - {type: torque_squared, joints: [right_leg]}\n"
        "inequalities:\n  - {type: joint_position, limits: {R_KNEE_joint: [0 deg, 90 deg]}}\n"
        "  - {type: zmp, x: [-2 cm, 3 cm]}\n"
    )
    task = load(write_task(workspace, text), constraint_registry=constraints,
                cost_registry=costs)
    assert task.costs[0].params == {
        "joints": ["L_HIP_joint", "L_KNEE_joint", "WAIST_CHEST_joint"], "weight": 1.0,
    }
    assert task.costs[1].params == {"joints": ["R_HIP_joint", "R_KNEE_joint"], "weight": 1.0}
    knee = task.inequalities[0].params["limits"]["R_KNEE_joint"]
    assert knee == [0.0, pytest.approx(math.pi / 2)]
    assert task.inequalities[1].params == {"x": [pytest.approx(-0.02), pytest.approx(0.03)],
                                           "axes": ["x", "y"], "min_normal_force": 1.0}


def test_term_joint_errors(workspace: Path) -> None:
    text = MINIMAL + "cost:\n  - {type: torque_squared, joints: [left_leg, L_KNEE_joint]}\n"
    with pytest.raises(SpecError, match=r"cost\[0\]\.joints\[1\]: joint 'L_KNEE_joint' appears"):
        load(write_task(workspace, text))


def test_relative_paths_do_not_depend_on_cwd(workspace: Path, monkeypatch: pytest.MonkeyPatch,
                                             tmp_path_factory: pytest.TempPathFactory) -> None:
    path = write_task(workspace, MINIMAL)
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))
    assert load(path).robot.name == "mini"
    monkeypatch.chdir(workspace)
    task = load(Path("tasks") / "task.yaml")
    assert task.robot.urdf == (workspace / "robot" / "mini.urdf").resolve()
    assert task.file == path.resolve()


def test_unused_target_only_warns(workspace: Path) -> None:
    path = write_task(workspace, MINIMAL + "targets: {spare: 2 cm}\n")
    with pytest.warns(UserWarning, match=r"task\.yaml:6: targets\.spare: target 'spare' is never"):
        task = load(path)
    assert task.targets == {"spare": pytest.approx(0.02)}
    assert task.target_kinds == {"spare": "length"}


def test_target_used_as_two_kinds(workspace: Path) -> None:
    text = MINIMAL + (
        "targets: {t: 0.5}\n"
        "equalities:\n"
        "  - {type: frame_position, frame: L_SOLE, at: 0.5, value: {x: t}}\n"
        "  - {type: frame_velocity, frame: L_SOLE, at: 0.5, value: {x: t}}\n"
    )
    with pytest.raises(SpecError) as info:
        load(write_task(workspace, text))
    assert info.value.origin.path == "equalities[1].value.x"
    assert "target 't' is a length, but this field needs a velocity" in str(info.value)


def test_quantities_in_every_unit_spelling(workspace: Path) -> None:
    text = MINIMAL.replace("{initial: 1, min: 0.5, max: 2}",
                           "{initial: 1200 ms, min: .5, max: 2 s}")
    text += ("inequalities:\n"
             "  - {type: joint_torque, limits: {R_HIP_joint: 2 N*m, R_KNEE_joint: 3 Nm}}\n")
    task = load(write_task(workspace, text))
    assert task.duration == DurationSpec(pytest.approx(1.2), 0.5, 2.0)
    assert task.inequalities[0].params["limits"] == {"R_HIP_joint": 2.0, "R_KNEE_joint": 3.0}


# --------------------------------------------------------------------------- registries


def test_registries_are_passed_in_not_global(workspace: Path) -> None:
    constraints, costs = FAKES.registries()
    empty = registry.Registry("motionspec.tests.nothing")
    path = write_task(workspace, MINIMAL + "inequalities:\n  - {type: zmp}\n")
    assert load_task(path, constraint_registry=constraints, cost_registry=costs)
    with pytest.raises(SpecError, match=r"unknown inequality type 'zmp'; valid .* types: none"):
        load_task(path, constraint_registry=empty, cost_registry=costs)
    # the default registries are fresh objects: registering into one does not leak
    registry.constraints().register("leak_probe", constraints.get("zmp"))
    assert "leak_probe" not in registry.constraints()


def test_anyof_and_container_units(workspace: Path) -> None:
    class Clearance:
        kind = "inequality"
        params_schema: ClassVar[dict[str, Any]] = {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                "margin": {"anyOf": [{"enum": ["auto"]}, {"type": "number", "x-unit": "length"}]},
                "box": {"type": "object", "x-unit": "length",
                        "additionalProperties": {"type": "array", "items": {"type": "number"}}},
            },
        }

    constraints, costs = FAKES.registries()
    constraints.register("clearance", Clearance)
    text = MINIMAL + ("inequalities:\n  - {type: clearance, margin: 5 mm, box: {a: [1 cm, 2 cm]}}\n"
                      "  - {type: clearance, margin: auto}\n")
    task = load_task(write_task(workspace, text), constraint_registry=constraints,
                     cost_registry=costs)
    assert task.inequalities[0].params == {"margin": pytest.approx(0.005),
                                           "box": {"a": [pytest.approx(0.01), pytest.approx(0.02)]}}
    assert task.inequalities[1].params == {"margin": "auto"}


def test_broken_plugin_is_not_the_users_fault(workspace: Path) -> None:
    class Broken:
        kind = "inequality"
        params_schema: ClassVar[dict[str, Any]] = {"type": "objekt"}

    class Kindless:
        params_schema: ClassVar[dict[str, Any]] = {"type": "object"}

    constraints, costs = FAKES.registries()
    constraints.register("broken", Broken)
    constraints.register("kindless", Kindless)
    for name in ("broken", "kindless"):
        path = write_task(workspace, MINIMAL + f"inequalities:\n  - {{type: {name}}}\n")
        with pytest.raises(MotionspecError) as info:
            load_task(path, constraint_registry=constraints, cost_registry=costs)
        assert not isinstance(info.value, SpecError)


# --------------------------------------------------------------------------- robot files


ROBOT = (DATA / "robot" / "mini.yaml").read_text(encoding="utf-8")


def test_load_robot() -> None:
    robot = load_robot(DATA / "robot" / "mini.yaml")
    assert robot.name == "mini"
    assert robot.feet["right"].frame == "R_SOLE"
    assert robot.feet["left"].x == (-0.05, 0.05) and robot.feet["left"].y == (-0.03, 0.03)
    assert robot.groups["all"] == (
        "R_HIP_joint", "R_KNEE_joint", "L_HIP_joint", "L_KNEE_joint", "WAIST_CHEST_joint",
    )
    assert robot.posture == {"R_KNEE_joint": 0.3, "L_KNEE_joint": 0.3}
    assert robot.velocity_limits == {"R_HIP_joint": 5.0}
    assert robot.torque_limits == {"R_KNEE_joint": 3.5}
    assert robot.position_limits == {"L_KNEE_joint": (0.0, 2.0)}


@pytest.mark.skipif(not (REPO / "robots" / "hoap3" / "hoap3.yaml").exists(),
                    reason="HOAP-3 robot file not written yet")
def test_load_hoap3() -> None:
    robot = load_robot(REPO / "robots" / "hoap3" / "hoap3.yaml")
    assert robot.name == "hoap3"
    assert set(robot.feet) == {"right", "left"}
    assert len(robot.groups["legs"]) == 12
    assert len(set(robot.groups["all"])) == len(robot.groups["all"])


HOAP3_KICK = """\
name: hoap3_kick
robot: {robot}
support: right
joints: [legs]
basis: {{degree: 5, coefficients: 5, start: [velocity, acceleration],
        end: [velocity, acceleration]}}
duration: {{initial: 1.0, min: 0.3, max: 3.0}}
targets:
  ball.x: 1 cm
  ball.height: 0.03
cost:
  - {{type: torque_squared, weight: 1.0}}
equalities:
  - {{type: frame_position, frame: L_SOLE, at: 0.0, value: {{x: 0.0, y: 0.11, z: 0.0}}}}
  - {{type: frame_position, frame: L_SOLE, at: 0.5, value: {{x: ball.x, z: ball.height}},
     name: ball_contact}}
  - {{type: frame_velocity, frame: L_SOLE, at: 0.5, value: {{x: 0.6 m/s, y: 0, z: 0}}}}
inequalities:
  - {{type: joint_position}}
  - {{type: joint_velocity}}
  - {{type: joint_torque, limits: {{WAIST_R_LR_joint: 2.5 N m}}}}
  - {{type: zmp}}
backend: {{name: taylor, points: 50, intervals: 100}}
solver: {{max_iter: 1000, tol: 1e-8, print_level: 0, compile: auto}}
inflate: {{parameters: [{{joints: [legs], index: 2}}]}}
"""


@pytest.mark.skipif(not (REPO / "robots" / "hoap3" / "hoap3.yaml").exists(),
                    reason="HOAP-3 robot file not written yet")
def test_hoap3_kick_example(tmp_path: Path) -> None:
    robot = REPO / "robots" / "hoap3" / "hoap3.yaml"
    path = tmp_path / "hoap3_kick.yaml"
    path.write_text(HOAP3_KICK.format(robot=robot), encoding="utf-8")
    task = load(path)
    assert len(task.joints) == 12 and task.joints[0] == "WAIST_R_LR_joint"
    assert task.inequalities[2].params == {"limits": {"WAIST_R_LR_joint": 2.5}}
    assert task.robot.feet[task.support].frame == "R_SOLE"


@pytest.mark.parametrize(
    ("old", "new", "path", "problem"),
    [
        ("  body: [WAIST_CHEST_joint]", "  body: [all]", "groups.all[1]",
         "groups form a cycle: body -> all -> body"),
        ("  body: [WAIST_CHEST_joint]", "  body: [body]", "groups.body[0]",
         "groups form a cycle: body -> body"),
        ("  body: [WAIST_CHEST_joint]", "  body: [WAIST_CHEST_joint]\n  R_HIP_joint: [body]",
         "groups.R_HIP_joint", "has the name of a URDF joint"),
        ("  body: [WAIST_CHEST_joint]", "  body: [WAIST_CHST_joint]", "groups.body[0]",
         "unknown joint or group 'WAIST_CHST_joint'"),
        ("  legs: [right_leg, left_leg]", "  legs: [right_leg, left_leg, R_HIP_joint]",
         "groups.legs[2]", "joint 'R_HIP_joint' appears twice in group 'legs'"),
        ("frame: R_SOLE", "frame: R_SOL", "feet.right.frame", "unknown URDF link 'R_SOL'"),
        ("  R_KNEE_joint: 0.3", "  R_KNEEE_joint: 0.3", "posture.R_KNEEE_joint",
         "unknown joint 'R_KNEEE_joint'"),
        ("  R_KNEE_joint: 0.3", "  R_SOLE_joint: 0.3", "posture.R_SOLE_joint",
         "is a fixed joint, not movable"),
        ("[0.0, 2.0]", "[2.0, 0.0]", "limits.position.L_KNEE_joint",
         "lower bound 2 is not below upper bound 0"),
        ("R_SOLE, x: [-0.05, 0.05]", "R_SOLE, x: [0.05, -0.05]",
         "feet.right.x", "is not below upper bound"),
        ("urdf: mini.urdf", "urdf: maxi.urdf", "urdf", "URDF 'maxi.urdf' not found"),
        ("name: mini", "name: mini\ncolor: red", "color", "unknown key 'color'"),
        ("velocity: {R_HIP_joint: 5.0}", "velocity: {R_HIP_joint: -5.0}",
         "limits.velocity.R_HIP_joint", "0"),
    ],
)
def test_robot_errors(tmp_path: Path, old: str, new: str, path: str, problem: str) -> None:
    shutil.copy(DATA / "robot" / "mini.urdf", tmp_path / "mini.urdf")
    assert ROBOT.count(old) == 1
    robot = tmp_path / "mini.yaml"
    robot.write_text(ROBOT.replace(old, new), encoding="utf-8")
    with pytest.raises(RobotError) as info:
        load_robot(robot)
    error = info.value
    assert error.exit_code == 2 and "\n" not in str(error)
    assert str(error).startswith(f"{robot}:")
    assert error.origin.path == path, str(error)
    assert problem in error.problem, str(error)
    assert error.fix


def test_robot_error_through_a_task_names_the_robot_file(workspace: Path) -> None:
    robot = workspace / "robot" / "mini.yaml"
    robot.write_text(ROBOT.replace("frame: L_SOLE", "frame: L_SOL"), encoding="utf-8")
    with pytest.raises(RobotError) as info:
        load(write_task(workspace, MINIMAL))
    # shown as the task's reference resolved lexically: <workspace>/robot/mini.yaml
    assert str(info.value).startswith(f"{robot}:6: feet.left.frame: unknown URDF link 'L_SOL'")


@pytest.mark.parametrize(
    ("urdf", "problem", "line"),
    [
        ("<robot name='x'><link name='a'></robot>", "not well-formed XML", 1),
        ("<?xml version='1.0'?>\n<!DOCTYPE r [<!ENTITY a 'aaaa'>]>\n<robot/>",
         "declares a DTD or entities", None),
        ("<model/>", "root element is <model>", None),
        ("<robot><link name='a'/><link name='a'/></robot>", "link 'a' is defined twice", None),
    ],
)
def test_bad_urdf(tmp_path: Path, urdf: str, problem: str, line: int | None) -> None:
    (tmp_path / "mini.urdf").write_text(urdf, encoding="utf-8")
    (tmp_path / "mini.yaml").write_text(ROBOT, encoding="utf-8")
    with pytest.raises(RobotError) as info:
        load_robot(tmp_path / "mini.yaml")
    message = str(info.value)
    assert problem in message and "\n" not in message
    # The robot file's field is named first, then the URDF (with its line when known).
    urdf_at = str(tmp_path / "mini.urdf") + (f":{line}" if line else "")
    assert re.match(rf"{re.escape(str(tmp_path / 'mini.yaml'))}:\d+: urdf: URDF "
                    rf"{re.escape(urdf_at)}: ", message), message


# --------------------------------------------------------------------------- YAML and schemas


def test_line_map() -> None:
    text = "a: 1\nb:\n  - x\n  - {c: 2,\n     d: 3}\n"
    data, lines = load_yaml_text(text, "t.yaml")
    assert data == {"a": 1, "b": ["x", {"c": 2, "d": 3}]}
    assert lines[("a",)] == 1 and lines[("b",)] == 2 and lines[("b", 0)] == 3
    assert lines[("b", 1, "c")] == 4 and lines[("b", 1, "d")] == 5
    assert lines.line_of(("b", 1, "d", "missing")) == 5
    assert lines.line_of(()) == 1


def test_yaml_12_numbers() -> None:
    data, _ = load_yaml_text("a: 1e-8\nb: 1.0e5\nc: '1e-8'\nd: -2E+3\ne: 0x10\nf: 2024-01-01\n",
                             "t.yaml")
    assert data == {"a": 1e-8, "b": 1e5, "c": "1e-8", "d": -2000.0, "e": 16, "f": "2024-01-01"}


def test_load_yaml_file_reads_json_results(tmp_path: Path) -> None:
    path = tmp_path / "plan.json"
    path.write_text(json.dumps({"status": "ok", "values": [1.5, 2], "nested": {"k": None}}),
                    encoding="utf-8")
    data, lines = load_yaml_file(path, what="result file")
    assert data == {"status": "ok", "values": [1.5, 2], "nested": {"k": None}}
    assert lines[("values", 1)] == 1
    with pytest.raises(SpecError, match="result file not found"):
        load_yaml_file(tmp_path / "nope.json", what="result file")


def test_task_schema_is_valid_and_closed() -> None:
    schema = load_schema("task")
    Draft202012Validator.check_schema(schema)
    # package data: in a checkout a link to the top-level schemas/ folder
    assert find_schema("task").resolve() == (REPO / "schemas" / "task.schema.json").resolve()
    open_by_design = {("properties", "backend", "properties", "options"), ("$defs", "term")}

    def walk(node: Any, where: tuple[str, ...]) -> None:
        if isinstance(node, dict):
            if node.get("type") == "object" and where not in open_by_design:
                assert "additionalProperties" in node, where
                assert node["additionalProperties"] is not True, where
            for key, value in node.items():
                walk(value, (*where, key))
        elif isinstance(node, list):
            for value in node:
                walk(value, where)

    walk(schema, ())


def test_no_warnings_for_a_valid_task() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load(KICK)


def test_basis_check_agrees_with_the_bspline_module(workspace: Path) -> None:
    """The loader refuses exactly the bases the trajectory module cannot build."""
    bspline = pytest.importorskip("motionspec.trajectory.bspline")
    names = ["velocity", "acceleration", "jerk"]
    for degree in (1, 2, 3, 5):
        for coefficients in (1, 2, 3, 6):
            for a in range(4):
                for b in (0, 2):
                    basis = (f"basis: {{degree: {degree}, coefficients: {coefficients}, "
                             f"start: [{', '.join(names[:a])}], end: [{', '.join(names[:b])}]}}\n")
                    path = write_task(workspace, MINIMAL + basis)
                    try:
                        spec = load(path).basis
                    except SpecError as error:
                        assert error.origin.path.startswith("basis."), str(error)
                        with pytest.raises(ValueError):
                            bspline.BSplineBasis(degree, coefficients, tuple(range(1, a + 1)),
                                                 tuple(range(1, b + 1)))
                    else:
                        assert bspline.BSplineBasis.from_spec(spec).n_ctrl == coefficients + a + b
