"""Malformed task files: each is refused with ONE SpecError naming file, field and a fix.

Every case starts from the valid ``tests/data/spec/tasks/kick.yaml`` (copied to tmp_path with
its robot) and breaks one thing, or points the loader at something that is not a task file
at all (a directory, a FIFO, a device). Hostile inputs must also be refused fast.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from conftest import fifo_watchdog

from motionspec.errors import SpecError
from motionspec.spec import load_task
from motionspec.spec.yaml_io import format_path

DATA = Path(__file__).parent / "data" / "spec"


def _fakes():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location("spec_fake_plugins", DATA / "fake_plugins.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


FAKES = _fakes()
VALID = (DATA / "tasks" / "kick.yaml").read_text(encoding="utf-8")


@pytest.fixture
def workspace(tmp_path: Path) -> Path:
    """tmp_path/robot (the test robot) and tmp_path/tasks/ (empty)."""
    shutil.copytree(DATA / "robot", tmp_path / "robot")
    (tmp_path / "tasks").mkdir()
    return tmp_path


Make = Callable[[Path], Path]


def edit(*pairs: str) -> Make:
    """Replace each ``old`` by ``new`` (pairs), each ``old`` occurring exactly once."""

    def make(root: Path) -> Path:
        text = VALID
        for old, new in zip(pairs[::2], pairs[1::2], strict=True):
            assert text.count(old) == 1, f"test bug: {old!r} occurs {text.count(old)} times"
            text = text.replace(old, new)
        path = root / "tasks" / "task.yaml"
        path.write_text(text, encoding="utf-8")
        return path

    return make


def whole(text: str) -> Make:
    def make(root: Path) -> Path:
        path = root / "tasks" / "task.yaml"
        path.write_text(text, encoding="utf-8")
        return path

    return make


def raw_bytes(data: bytes) -> Make:
    def make(root: Path) -> Path:
        path = root / "tasks" / "task.yaml"
        path.write_bytes(data)
        return path

    return make


def billion_laughs() -> str:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for prev, name in zip("abcdefgh", "bcdefghi", strict=True):
        lines.append(f"{name}: &{name} [{', '.join([f'*{prev}'] * 9)}]")
    return "\n".join(lines) + "\n"


def directory(root: Path) -> Path:
    return root / "tasks"


def too_large(root: Path) -> Path:
    path = root / "tasks" / "task.yaml"
    path.write_text(VALID + "#" * (1 << 20) + "\n", encoding="utf-8")
    return path


@dataclass(frozen=True)
class Case:
    id: str
    make: Make
    path: str  # the field path the message must name ("" for file-level problems)
    problem: str  # a fragment of the problem
    fix: str  # a fragment of the fix
    line: int | None = None  # the line the message must name, when it is worth pinning
    exact: bool = True  # False: ``path`` is a prefix (a very deep path is elided)


CASES = [
    Case("yaml_syntax", edit("support: right", "support: [right"),
         "support", "invalid YAML", "check the indentation"),
    Case("yaml_syntax_mapping", edit("name: mini_kick", "name: mini: kick"),
         "", "invalid YAML: mapping values are not allowed", "column", line=2),
    Case("unknown_top_level_key", edit("support: right", "support: right\ncolour: red"),
         "colour", "unknown key 'colour'", "allowed keys: name, robot", line=5),
    Case("misspelt_top_level_key", edit("inequalities:", "inequalites:"),
         "inequalites", "unknown key 'inequalites'", "did you mean 'inequalities'?"),
    Case("misspelt_nested_key", edit("coefficients: 5", "coeficients: 5"),
         "basis.coeficients", "unknown key 'coeficients'", "did you mean 'coefficients'?",
         line=6),
    Case("misspelt_plugin_key", edit("weight: 1.0", "wieght: 1.0"),
         "cost[0].wieght", "unknown key 'wieght'", "did you mean 'weight'?", line=12),
    Case("unknown_joint", edit("[legs, WAIST_CHEST_joint]", "[legs, WAIST_CHEST_jiont]"),
         "joints[1]", "unknown joint or group 'WAIST_CHEST_jiont'",
         "did you mean 'WAIST_CHEST_joint'?"),
    Case("unknown_group", edit("[legs, WAIST_CHEST_joint]", "[legz, WAIST_CHEST_joint]"),
         "joints[0]", "unknown joint or group 'legz'", "did you mean 'legs'?"),
    Case("fixed_joint_planned", edit("[legs, WAIST_CHEST_joint]", "[legs, R_SOLE_joint]"),
         "joints[1]", "is a fixed joint, not movable", "revolute"),
    Case("duplicate_joint_after_groups", edit("[legs, WAIST_CHEST_joint]", "[legs, R_KNEE_joint]"),
         "joints[1]", "joint 'R_KNEE_joint' appears twice (via group 'legs'",
         "list each joint once"),
    Case("unknown_frame", edit("frame: L_SOLE, at: 0.0", "frame: L_SOLEE, at: 0.0"),
         "equalities[0].frame", "unknown frame 'L_SOLEE'", "did you mean 'L_SOLE'?", line=14),
    Case("unknown_limit_joint", edit("{R_HIP_joint: 2.5 N m}", "{R_HIPP_joint: 2.5 N m}"),
         "inequalities[2].limits.R_HIPP_joint", "unknown joint 'R_HIPP_joint'",
         "did you mean 'R_HIP_joint'?"),
    Case("unknown_support_foot", edit("support: right", "support: rigth"),
         "support", "'rigth' is not a foot of robot 'mini'", "did you mean 'right'?"),
    Case("unknown_constraint_type", edit("{type: zmp}", "{type: zmpp}"),
         "inequalities[3].type", "unknown inequality type 'zmpp'", "did you mean 'zmp'?"),
    Case("unknown_cost_type", edit("type: torque_squared", "type: torque_sqared"),
         "cost[0].type", "unknown cost type 'torque_sqared'", "valid cost types: torque_squared"),
    Case("inequality_listed_as_equality",
         edit("\nequalities:\n", "\nequalities:\n  - {type: joint_velocity}\n"),
         "equalities[0].type", "'joint_velocity' is an inequality term, not an equality",
         "move it to 'inequalities'"),
    Case("cost_listed_as_inequality",
         edit("inequalities:\n", "inequalities:\n  - {type: torque_squared}\n"),
         "inequalities[0].type", "'torque_squared' is a cost term", "move it to 'cost'"),
    Case("wrong_unit_kind", edit("y: 0.11", "y: 3 kg"),
         "equalities[0].value.y", "'kg' is a mass unit, but a length is expected",
         "use one of: m, cm, mm"),
    Case("degrees_for_a_length", edit("y: 0.11", "y: 30 deg"),
         "equalities[0].value.y", "'deg' is an angle unit", "use one of: m, cm, mm"),
    Case("degrees_misspelt", edit("180 deg/s", "180 degrees/s"),
         "inequalities[1].limits.R_KNEE_joint", "unknown unit 'degrees/s'", "rad/s, deg/s"),
    Case("unit_string_without_unit", edit("y: 0.11", "y: '0.11'"),
         "equalities[0].value.y", "has no unit", "unquoted"),
    Case("missing_required_term_field", edit("frame: L_SOLE, at: 0.0", "at: 0.0"),
         "equalities[0].frame", "missing required key 'frame'", "add 'frame: ...'", line=14),
    Case("missing_required_top_level", edit("support: right\n", ""),
         "support", "missing required key 'support'", "add 'support: ...'", line=2),
    Case("negative_duration", edit("min: 300 ms", "min: -300 ms"),
         "duration.min", "must be > 0", "positive time"),
    Case("min_greater_than_max", edit("max: 3 s", "max: 0.2 s"),
         "duration.min", "min 0.3 s is greater than max 0.2 s", "make min <= max"),
    Case("initial_outside_bounds", edit("initial: 1.0", "initial: 5 s"),
         "duration.initial", "outside [min, max]", "between min and max"),
    Case("duration_wrong_unit", edit("max: 3 s", "max: 3 m"),
         "duration.max", "'m' is a length unit, but a time is expected", "s, ms"),
    Case("nan_number", edit("y: 0.11", "y: .nan"),
         "equalities[0].value.y", "'.nan' is not a finite number", "finite"),
    Case("nan_string", edit("y: 0.11", "y: nan"),
         "equalities[0].value.y", "not a finite number", "finite"),
    Case("nan_target", edit("ball.height: 0.03", "ball.height: .NaN"),
         "targets['ball.height']", "not a finite number", "finite"),
    Case("inf_number", edit("initial: 1.0", "initial: .inf"),
         "duration.initial", "'.inf' is not a finite number", "finite"),
    Case("inf_string", edit("max: 3 s", "max: -inf s"),
         "duration.max", "not a finite number", "finite"),
    Case("unknown_target", edit("x: ball.x", "x: bal.x"),
         "equalities[1].value.x", "unknown target 'bal.x'",
         "did you mean 'ball.x'? valid targets: ball.x, ball.height", line=15),
    Case("target_of_wrong_kind", edit("ball.x: 1 cm", "ball.x: 1 m/s"),
         "equalities[1].value.x", "target 'ball.x' is a velocity, but this field needs a length",
         "m, cm, mm"),
    Case("invalid_target_name", edit("ball.x: 1 cm", "ball x: 1 cm"),
         "targets['ball x']", "invalid key 'ball x'", "dotted identifiers"),
    Case("duplicate_key", edit("  ball.height: 0.03\n", "  ball.height: 0.03\n  ball.x: 2 cm\n"),
         "targets['ball.x']", "duplicate key 'ball.x'", "remove one", line=11),
    Case("duplicate_term_name",
         edit("value: {x: 0.6 m/s, y: 0, z: 0}}", "value: {x: 0.6 m/s, y: 0, z: 0}, "
              "name: ball_contact}"),
         "equalities[2].name", "'ball_contact' is already used at equalities[1]", "unique"),
    Case("alias_bomb", whole(billion_laughs()),
         "a", "anchors and aliases", "write the value out in full", line=1),
    Case("alias_in_task", edit("cost:\n", "cost: &c\n"),
         "cost", "anchors and aliases", "in full"),
    Case("deep_nesting", edit("inflate: {", "inflate: {deep: " + "[" * 10_000 + "]" * 10_000
                              + ", "),
         "inflate.deep", "nesting deeper than 64 levels", "flatten", exact=False),
    Case("python_tag", edit("name: mini_kick", "name: !!python/object/apply:os.system [ls]"),
         "name", "YAML tag '!!python/object/apply:os.system' is not allowed", "remove the tag"),
    Case("non_string_key", edit("support: right", "support: right\n1: one"),
         "", "key '1' is read as an integer", "quote it"),
    Case("second_document", edit("inflate:", "---\ninflate:"),
         "", "second YAML document", "one document"),
    Case("empty_file", whole("# nothing here\n"),
         "", "a task file must be a mapping (the file is empty)", "name: ..."),
    Case("not_a_mapping", whole("- a\n- b\n"),
         "", "a task file must be a mapping (not a list)", "name: ..."),
    Case("wrong_type", edit("points: 50", "points: many"),
         "backend.points", "expected an integer, got a string", "write an integer"),
    Case("bool_is_not_a_number", edit("at: 0.0", "at: yes"),
         "equalities[0].at", "expected a number, got a boolean", "write a number"),
    Case("enum", edit("compile: auto", "compile: sometimes"),
         "solver.compile", "'sometimes' is not allowed", "use one of: auto, always, never"),
    Case("plugin_bound", edit("at: 0.5, value: {x: ball.x", "at: 1.5, value: {x: ball.x"),
         "equalities[1].at", "1.5 is above the maximum 1", "use a value <= 1"),
    Case("plugin_empty_value", edit("value: {x: 0.0, y: 0.11, z: 0.0}", "value: {}"),
         "equalities[0].value", "needs at least 1 of: x, y, z", "give at least 1"),
    Case("few_coefficients", edit("coefficients: 5", "coefficients: 1"),
         "basis.coefficients", "fewer than the 6 a degree-5 B-spline needs",
         "use at least 2 coefficients"),
    Case("few_coefficients_unclamped",
         edit("coefficients: 5, start: [velocity, acceleration], end: [velocity, acceleration]",
              "coefficients: 5, start: [], end: []"),
         "basis.coefficients", "coefficients = 5 gives 5 control points",
         "use at least 6 coefficients"),
    Case("acceleration_without_velocity", edit("start: [velocity, acceleration]",
                                               "start: [acceleration]"),
         "basis.start", "acceleration can only vanish together with velocity",
         "add velocity to basis.start"),
    Case("derivative_above_degree",
         edit("degree: 5, coefficients: 5, start: [velocity, acceleration]",
              "degree: 2, coefficients: 5, start: [velocity, acceleration, jerk]"),
         "basis.start", "a degree-2 basis cannot make jerk vanish", "raise basis.degree to 3"),
    Case("robot_file_missing", edit("robot: ../robot/mini.yaml", "robot: ../robot/maxi.yaml"),
         "robot", "robot file '../robot/maxi.yaml' not found", "relative to the task file"),
    Case("octal_number", edit("points: 50", "points: 050"),
         "backend.points", "YAML 1.1 octal", "plain decimal number"),
    Case("control_character", edit("name: mini_kick", "name: mini\x01kick"),
         "", "U+0001 is not allowed", "remove control characters", line=2),
    Case("non_utf8", raw_bytes(VALID.replace("mini_kick", "mini_\xe9").encode("latin-1")),
         "", "not UTF-8 text (byte 0xe9)", "save the file as UTF-8", line=2),
    Case("too_large", too_large, "", "bytes, over the 1 MiB limit", "check the path"),
    Case("directory", directory, "", "task file is a directory", "a file inside it"),
    Case("missing_file", lambda root: root / "tasks" / "nope.yaml",
         "", "task file not found", "check the path"),
]


def check(error: SpecError, path: Path, case: Case) -> None:
    message = str(error)
    assert isinstance(error, SpecError)
    assert error.exit_code == 2
    assert "\n" not in message, message
    assert message.startswith(str(path)), message
    origin = error.origin
    field = origin.path if hasattr(origin, "path") else ""
    if case.exact:
        assert field == case.path, message
    else:
        assert field.startswith(case.path), message
    if case.path:
        assert f": {field}: " in message, message
    if case.line is not None:
        assert message.startswith(f"{path}:{case.line}: "), message
    assert case.problem in error.problem, message
    assert error.fix and case.fix in error.fix, message
    assert message.endswith(f"; {error.fix}"), message
    assert len(message) < 400, message


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_malformed_task(workspace: Path, case: Case) -> None:
    path = case.make(workspace)
    constraints, costs = FAKES.registries()
    start = time.perf_counter()
    with pytest.raises(SpecError) as info:
        load_task(path, constraint_registry=constraints, cost_registry=costs)
    elapsed = time.perf_counter() - start
    check(info.value, path, case)
    assert elapsed < 1.0, f"{case.id} took {elapsed:.2f} s"


def test_cases_are_many_and_distinct() -> None:
    assert len(CASES) >= 20
    assert len({c.id for c in CASES}) == len(CASES)


def test_the_base_task_is_valid(workspace: Path) -> None:
    constraints, costs = FAKES.registries()
    task = load_task(edit()(workspace), constraint_registry=constraints, cost_registry=costs)
    assert task.name == "mini_kick"


def test_schema_error_keeps_every_error(workspace: Path) -> None:
    path = edit("coefficients: 5", "coeficients: 5", "compile: auto", "compile: sometimes",
                "points: 50", "points: many")(workspace)
    with pytest.raises(SpecError) as info:
        load_task(path, constraint_registry=FAKES.registries()[0],
                  cost_registry=FAKES.registries()[1])
    errors = info.value.errors  # type: ignore[attr-defined]
    assert errors[0] is info.value
    paths = {e.origin.path for e in errors}
    assert {"basis.coeficients", "solver.compile", "backend.points"} <= paths
    assert all("\n" not in str(e) for e in errors)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs os.mkfifo")
def test_fifo_is_refused_without_blocking(workspace: Path) -> None:
    fifo = workspace / "tasks" / "task.yaml"
    os.mkfifo(fifo)
    start = time.perf_counter()
    with fifo_watchdog(fifo), pytest.raises(SpecError) as info:
        load_task(fifo)
    assert time.perf_counter() - start < 1.0
    check(info.value, fifo, Case("fifo", directory, "", "task file is a FIFO",
                                 "give a regular file"))


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="needs /dev/zero")
def test_device_is_refused() -> None:
    start = time.perf_counter()
    with pytest.raises(SpecError) as info:
        load_task("/dev/zero")
    assert time.perf_counter() - start < 1.0
    check(info.value, Path("/dev/zero"), Case("device", directory, "",
                                              "task file is a device", "give a regular file"))


def test_deep_nesting_in_process_does_not_crash(workspace: Path) -> None:
    # In-process on purpose: the pure-Python composer must refuse before recursing, and the
    # interpreter must survive (the C loader would segfault here).
    path = whole("inflate: " + "[" * 10_000 + "]" * 10_000 + "\n")(workspace)
    limit = sys.getrecursionlimit()
    with pytest.raises(SpecError, match="nesting deeper than 64 levels"):
        load_task(path)
    assert sys.getrecursionlimit() == limit
    deep = format_path(("inflate", *([0] * 64)))
    assert "..." in deep


def test_block_style_deep_nesting(workspace: Path) -> None:
    path = whole("inflate:\n" + "".join(" " * (i + 1) + "a:\n" for i in range(200)))(workspace)
    with pytest.raises(SpecError, match="nesting deeper than 64 levels") as info:
        load_task(path)
    assert f"{path}:65: " in str(info.value)
