"""The task file -> :class:`TaskSpec`: :func:`load_task` and the task's own sections
(``joints``, ``basis``, ``duration``, ``targets``, ``posture``, ``backend``, ``solver``).

Order of checks: safe YAML (:mod:`.yaml_io`), the task JSON Schema (which checks the
envelope of each term only), the robot file (:mod:`.robot_file`), then each term against
its plugin's ``params_schema`` (:mod:`.terms`), the ``ground:`` terms (:mod:`.ground`), the
``inflate:`` section (:mod:`.inflate_section`) and every name the schemas cannot know
(joints, groups, frames, feet, targets).
"""

from __future__ import annotations

import copy
import hashlib
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from motionspec import registry as _registry
from motionspec.spec.ground import ground_spec, ground_terms
from motionspec.spec.inflate_section import check_backend_name, resolve_inflate
from motionspec.spec.messages import FileContext, did_you_mean, type_name
from motionspec.spec.model import (
    BackendSpec,
    BasisSpec,
    DurationSpec,
    PostureSpec,
    RobotSpec,
    SolverSpec,
    TaskSpec,
    TermSpec,
)
from motionspec.spec.quantities import Targets, UnitConverter
from motionspec.spec.robot_file import load_robot_and_urdf, relative_path
from motionspec.spec.schema_errors import validate
from motionspec.spec.schemas import load_schema
from motionspec.spec.terms import SECTIONS, TermBuilder
from motionspec.spec.units import parse_quantity, parse_quantity_any
from motionspec.spec.urdf_names import expand_joints
from motionspec.spec.yaml_io import decode_utf8, load_yaml_text, read_regular_file

__all__ = ["DERIVATIVES", "load_task"]

#: Derivative names accepted in ``basis.start`` / ``basis.end`` and their orders.
DERIVATIVES: dict[str, int] = {"velocity": 1, "acceleration": 2, "jerk": 3, "snap": 4}


def _basis(raw: Mapping[str, Any], ctx: FileContext) -> BasisSpec:
    default = BasisSpec()
    degree = raw.get("degree", default.degree)
    coefficients = raw.get("coefficients", default.coefficients)
    zeros: dict[str, tuple[int, ...]] = {}
    for end in ("start", "end"):
        if end not in raw:
            zeros[end] = default.start_zero if end == "start" else default.end_zero
            continue
        orders = sorted(DERIVATIVES[name] for name in raw[end])
        names = {order: name for name, order in DERIVATIVES.items()}
        for expected, order in enumerate(orders, start=1):
            if order != expected:
                # Vanishing derivatives come from repeated control points, which zero every
                # lower derivative too: "acceleration" alone cannot be enforced that way.
                raise ctx.fail(
                    ("basis", end),
                    f"{names[order]} can only vanish together with {names[expected]}",
                    f"add {names[expected]} to basis.{end}",
                )
        # Same rule as motionspec.trajectory.bspline: at most `degree` orders can vanish.
        if orders and orders[-1] > degree:
            raise ctx.fail(
                ("basis", end),
                f"a degree-{degree} basis cannot make {names[orders[-1]]} vanish",
                f"raise basis.degree to {orders[-1]} or drop {names[orders[-1]]}",
            )
        zeros[end] = tuple(orders)
    # Each vanishing derivative repeats one control point, so the spline has
    # coefficients + clamped control points, and a clamped B-spline of degree p needs at
    # least p + 1 of them (n_ctrl - degree - 1 >= 0 interior knots).
    n_ctrl = coefficients + len(zeros["start"]) + len(zeros["end"])
    if n_ctrl - degree - 1 < 0:
        need = degree + 1 - len(zeros["start"]) - len(zeros["end"])
        raise ctx.fail(
            ("basis", "coefficients"),
            f"coefficients = {coefficients} gives {n_ctrl} control points, fewer than the "
            f"{degree + 1} a degree-{degree} B-spline needs",
            f"use at least {need} coefficients (or lower basis.degree)",
        )
    return BasisSpec(degree, coefficients, zeros["start"], zeros["end"])


def _duration(raw: Mapping[str, float], ctx: FileContext) -> DurationSpec:
    for key in ("min", "initial", "max"):
        if not raw[key] > 0:
            raise ctx.fail(("duration", key), f"must be > 0 s, got {raw[key]:g} s",
                           "give a positive time, e.g. '0.5 s'")
    if raw["min"] > raw["max"]:
        raise ctx.fail(("duration", "min"),
                       f"min {raw['min']:g} s is greater than max {raw['max']:g} s",
                       "make min <= max")
    if not raw["min"] <= raw["initial"] <= raw["max"]:
        raise ctx.fail(("duration", "initial"),
                       f"initial {raw['initial']:g} s is outside [min, max] = "
                       f"[{raw['min']:g}, {raw['max']:g}] s",
                       "set initial between min and max")
    return DurationSpec(raw["initial"], raw["min"], raw["max"])


def load_task(
    path: str | os.PathLike[str],
    *,
    constraint_registry: _registry.Registry | None = None,
    cost_registry: _registry.Registry | None = None,
) -> TaskSpec:
    """Load, validate and resolve a task file; every problem is one :class:`SpecError`.

    The registries default to the installed plugins (entry points); pass your own to test
    or to add plugins without installing them. The robot file is resolved relative to the
    task file. A bare name that is no file (``hoap3_kick``) is the bundled task of that
    name (:func:`motionspec.bundled.resolve_task`).
    """
    from motionspec.bundled import resolve_task

    path = resolve_task(path)
    constraints = _registry.constraints() if constraint_registry is None else constraint_registry
    costs = _registry.costs() if cost_registry is None else cost_registry
    shown = os.fspath(path)
    blob = read_regular_file(path, what="task file")
    data, lines = load_yaml_text(decode_utf8(blob, shown, "task file"), shown)
    ctx = FileContext(shown, lines)
    if not isinstance(data, dict):
        got = "the file is empty" if data is None else f"not {type_name(data)}"
        raise ctx.fail((), f"a task file must be a mapping ({got})",
                       "start with 'name: ...', 'robot: ...'")
    schema = load_schema("task")
    validate(data, schema, ctx, schema_name="task")
    top = UnitConverter(schema, ctx, None, keep_refs=False).convert(data, schema, ())

    robot_file, robot_shown = relative_path(shown, data["robot"])
    if not robot_file.exists():
        raise ctx.fail(("robot",), f"robot file {data['robot']!r} not found (looked at "
                       f"{robot_shown})", "give a path relative to the task file")
    robot, urdf = load_robot_and_urdf(robot_shown)

    support = data["support"]
    if support not in robot.feet:
        raise ctx.fail(("support",), f"{support!r} is not a foot of robot {robot.name!r}",
                       f"{did_you_mean(support, robot.feet)}use one of: {', '.join(robot.feet)}")
    joints = expand_joints(data["joints"], robot, urdf, ctx, ("joints",))
    basis = _basis(data.get("basis", {}), ctx)
    duration = _duration(top["duration"], ctx)

    values: dict[str, float] = {}
    kinds: dict[str, str | None] = {}
    for name, value in data.get("targets", {}).items():
        values[name], kinds[name] = parse_quantity_any(value, ctx.origin(("targets", name)))
    targets = Targets(values, kinds)

    terms = TermBuilder(ctx, robot, urdf, targets,
                        {"cost": costs, "equality": constraints, "inequality": constraints})
    built: dict[str, tuple[TermSpec, ...]] = {}
    for section, kind in SECTIONS:
        built[section] = tuple(
            terms.build(kind, raw, (section, i)) for i, raw in enumerate(data.get(section, []))
        )
    ground = ground_spec(top.get("ground", {}))
    if ground is not None:
        built["inequalities"] += ground_terms(terms, data, built["inequalities"], support)
    posture = _posture(data.get("posture", {}), robot, joints, ctx)
    if "name" in data.get("backend", {}):
        check_backend_name(data["backend"]["name"], ("backend", "name"), ctx.fail,
                           verified=False)
    if "inflate" in data:
        resolve_inflate(data["inflate"], joints, robot.groups, basis.coefficients, ctx.fail,
                        posture)
    for name in values:
        if name not in targets.used:
            warnings.warn(f"{ctx.origin(('targets', name))}: target {name!r} is never used",
                          UserWarning, stacklevel=2)

    return TaskSpec(
        name=data["name"],
        file=Path(shown).resolve(),
        sha256=hashlib.sha256(blob).hexdigest(),
        robot=robot,
        support=support,
        joints=joints,
        basis=basis,
        duration=duration,
        targets=values,
        costs=built["cost"],
        equalities=built["equalities"],
        inequalities=built["inequalities"],
        backend=_section(BackendSpec, data.get("backend", {})),
        solver=_section(SolverSpec, data.get("solver", {})),
        raw=data,
        target_kinds={name: kind for name, kind in kinds.items() if kind is not None},
        registries=_registry.TermRegistries(constraints, costs),
        posture=posture,
        ground=ground,
    )


def _posture(raw: Mapping[str, Any], robot: RobotSpec, joints: Sequence[str],
             ctx: FileContext) -> PostureSpec:
    """``posture: {start, end}`` -> the angle of each joint fixed at that end (``rest``:
    every planned joint at the robot file's posture), or None (free)."""
    ends: dict[str, dict[str, float] | None] = {}
    for end in ("start", "end"):
        value = raw.get(end, "free")
        if value == "free":
            ends[end] = None
            continue
        if value == "rest":
            ends[end] = {j: float(robot.posture.get(j, 0.0)) for j in joints}
            continue
        angles: dict[str, float] = {}
        if isinstance(value, Mapping):
            for joint, angle in value.items():
                if joint not in joints:
                    raise ctx.fail(("posture", end, joint), f"{joint!r} is not a planned joint",
                                   f"{did_you_mean(joint, joints)}name one of the planned "
                                   "joints")
                angles[joint] = parse_quantity(angle, "angle",
                                               ctx.origin(("posture", end, joint)))
        ends[end] = angles
    return PostureSpec(ends["start"], ends["end"])


def _section(cls: Callable[..., Any], raw: Mapping[str, Any]) -> Any:
    """A settings dataclass from a validated mapping; absent keys keep their defaults."""
    return cls(**{key: copy.deepcopy(value) for key, value in raw.items()})
