"""The robot file -> :class:`RobotSpec`: its schema, its URDF's names, feet, groups, limits.

Every problem is a :class:`RobotError` at the robot file's ``file:line: field.path``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from motionspec.errors import RobotError, SpecError
from motionspec.spec.messages import FileContext, did_you_mean, listing, short, type_name
from motionspec.spec.model import FootSpec, FrameSpec, RobotSpec
from motionspec.spec.packaged import PackagedFile, PackagedFileError
from motionspec.spec.schema_errors import validate
from motionspec.spec.schemas import load_schema
from motionspec.spec.units import parse_quantity
from motionspec.spec.urdf_names import UrdfNames, joint_problem, read_urdf
from motionspec.spec.yaml_io import KeyPath, load_yaml_file

__all__ = ["is_robot_file", "load_robot", "load_robot_and_urdf", "relative_path"]


def relative_path(base: str, target: str) -> tuple[Path, str]:
    """``target`` (as written in the file shown as ``base``) -> (absolute path, display)."""
    shown = os.path.normpath(os.path.join(os.path.dirname(base), target))
    return Path(shown).resolve(), shown


def _flatten_groups(raw: Mapping[str, Any], urdf: UrdfNames,
                    ctx: FileContext) -> dict[str, tuple[str, ...]]:
    """Groups of joints and groups -> tuples of URDF joint names; cycles are errors."""
    movable = set(urdf.movable)
    done: dict[str, tuple[str, ...]] = {}

    def expand(group: str, chain: list[str]) -> tuple[str, ...]:
        if group in done:
            return done[group]
        chain = [*chain, group]
        out: list[str] = []
        for i, member in enumerate(raw[group]):
            if member in chain:  # reported at the reference that closes the cycle
                cycle = " -> ".join([*chain[chain.index(member):], member])
                raise ctx.fail(("groups", group, i), f"groups form a cycle: {cycle}",
                               "remove one of the references")
            if member in raw:
                joints = expand(member, chain)
            elif member in movable:
                joints = (member,)
            else:
                problem, fix = joint_problem(member, urdf, raw)
                raise ctx.fail(("groups", group, i), problem, fix)
            for joint in joints:
                if joint in out:
                    raise ctx.fail(("groups", group, i), f"joint {joint!r} appears twice in group "
                                   f"{group!r}", "list each joint once")
                out.append(joint)
        done[group] = tuple(out)
        return done[group]

    for group in raw:
        if group in urdf.joints:
            raise ctx.fail(("groups", group), f"group {group!r} has the name of a URDF joint",
                           "rename the group")
        expand(group, [])
    return done


def _range(value: Any, kind: str, ctx: FileContext, path: KeyPath) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ctx.fail(path, f"expected [lower, upper], got {short(value)}",
                       "write two values, e.g. [-0.05, 0.1]")
    lo, hi = (parse_quantity(v, kind, ctx.origin((*path, i))) for i, v in enumerate(value))
    if not lo < hi:
        raise ctx.fail(path, f"lower bound {lo:g} is not below upper bound {hi:g}",
                       "write [lower, upper] with lower < upper")
    return lo, hi


def _mapping(data: Mapping[str, Any], key: str, ctx: FileContext) -> dict[str, Any]:
    value = data.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ctx.fail((key,), f"expected a mapping, got {type_name(value)}",
                       f"write {key}: {{...}}")
    return value


def _urdf_location(
    raw: Any, shown: str, ctx: FileContext
) -> tuple[Path, str, PackagedFile | None]:
    """The robot file's ``urdf`` -> (absolute path, path as shown in messages, package).

    A string is a path relative to the robot file; a mapping names a file of an installed
    distribution, whose absence is a one-line error saying which pip command installs it.
    """
    if isinstance(raw, str):
        urdf_file, urdf_shown = relative_path(shown, raw)
        if not urdf_file.exists():
            raise ctx.fail(("urdf",), f"URDF {raw!r} not found (looked at {urdf_shown})",
                           "give a path relative to the robot file")
        return urdf_file, urdf_shown, None
    package = PackagedFile(raw["package"], raw["path"], raw.get("extra"))
    try:
        urdf_file = package.locate()
    except PackagedFileError as exc:
        raise ctx.fail(("urdf",), f"URDF {package.path!r}: {exc.problem}", exc.fix) from None
    return urdf_file, str(urdf_file), package


def _frames(raw: Sequence[Mapping[str, Any]], urdf: UrdfNames,
            ctx: FileContext) -> tuple[FrameSpec, ...]:
    """The robot file's ``frames``: each welded to a URDF link, named like nothing else."""
    out: list[FrameSpec] = []
    taken = {name: "a URDF link" for name in urdf.links}
    taken.update({name: "a URDF joint" for name in urdf.joints})
    for i, item in enumerate(raw):
        name, parent = item["name"], item["parent"]
        if name in taken:
            raise ctx.fail(("frames", i, "name"), f"frame {name!r} has the name of {taken[name]}",
                           "rename the frame")
        if parent not in urdf.links:
            raise ctx.fail(("frames", i, "parent"), f"unknown URDF link {parent!r}",
                           f"{did_you_mean(str(parent), urdf.links)}use a link of the URDF: "
                           f"{listing(urdf.links)}")
        vectors = []
        for key, kind in (("xyz", "length"), ("rpy", "angle")):
            values = item.get(key, [0.0, 0.0, 0.0])
            vectors.append(tuple(parse_quantity(v, kind, ctx.origin(("frames", i, key, k)))
                                 for k, v in enumerate(values)))
        taken[name] = f"frame {i} of 'frames'"
        out.append(FrameSpec(name, parent, vectors[0], vectors[1]))
    return tuple(out)


def load_robot_and_urdf(path: str | os.PathLike[str]) -> tuple[RobotSpec, UrdfNames]:
    """:func:`load_robot`, with the URDF's names the task file's checks need too."""
    shown = os.fspath(path)
    data, lines = load_yaml_file(path, "robot file")
    ctx = FileContext(shown, lines, RobotError)
    if not isinstance(data, dict):
        got = "the file is empty" if data is None else f"not {type_name(data)}"
        raise ctx.fail((), f"a robot file must be a mapping ({got})",
                       "start with 'name: ...', 'urdf: ...', 'feet: ...'")
    validate(data, load_schema("robot"), ctx, schema_name="robot")

    urdf_file, urdf_shown, package = _urdf_location(data["urdf"], shown, ctx)
    urdf = read_urdf(urdf_shown, ctx)
    frames = _frames(data.get("frames") or [], urdf, ctx)
    urdf = UrdfNames(urdf.joints, urdf.links, tuple(f.name for f in frames))
    known = set(urdf.frames)
    movable = urdf.movable

    feet: dict[str, FootSpec] = {}
    for foot, spec in _mapping(data, "feet", ctx).items():
        frame = spec.get("frame")
        if frame not in known:
            what, added = ("frame", " or a frame of 'frames'") if urdf.added else ("URDF link", "")
            raise ctx.fail(("feet", foot, "frame"), f"unknown {what} {frame!r}",
                           f"{did_you_mean(str(frame), urdf.frames)}use a link of the URDF"
                           f"{added}")
        feet[foot] = FootSpec(
            foot, frame,
            _range(spec.get("x"), "length", ctx, ("feet", foot, "x")),
            _range(spec.get("y"), "length", ctx, ("feet", foot, "y")),
        )
    groups = _flatten_groups(_mapping(data, "groups", ctx), urdf, ctx)

    def joint_keys(section: KeyPath, values: Mapping[str, Any]) -> None:
        for joint in values:
            if joint not in movable:
                problem, fix = joint_problem(joint, urdf)
                raise ctx.fail((*section, joint), problem, fix)

    posture = _mapping(data, "posture", ctx)
    joint_keys(("posture",), posture)
    limits = _mapping(data, "limits", ctx)
    for key in limits:
        if not isinstance(limits[key], dict):
            raise ctx.fail(("limits", key), "expected a mapping joint -> limit",
                           "write e.g. velocity: {JOINT: 6.0}")
        joint_keys(("limits", key), limits[key])

    def positive(section: str, kind: str) -> dict[str, float]:
        out = {}
        for joint, value in limits.get(section, {}).items():
            where = ("limits", section, joint)
            number = parse_quantity(value, kind, ctx.origin(where))
            if not number > 0:
                raise ctx.fail(where, f"{section} limit must be > 0, got {number:g}",
                               "give the magnitude of the symmetric limit")
            out[joint] = number
        return out

    spec = RobotSpec(
        name=data["name"],
        file=Path(shown).resolve(),
        urdf=urdf_file,
        feet=feet,
        groups=groups,
        posture={
            joint: parse_quantity(value, "angle", ctx.origin(("posture", joint)))
            for joint, value in posture.items()
        },
        position_limits={
            joint: _range(value, "angle", ctx, ("limits", "position", joint))
            for joint, value in limits.get("position", {}).items()
        },
        velocity_limits=positive("velocity", "angular_velocity"),
        torque_limits=positive("torque", "torque"),
        frames=frames,
        urdf_package=package,
        friction=float(data["friction"]) if "friction" in data else None,
    )
    return spec, urdf


#: Keys only a robot file has (schemas/robot.schema.json); a task file names its robot.
_ROBOT_ONLY = frozenset({"urdf", "feet", "groups", "posture", "frames"})
_TASK_ONLY = frozenset({"robot", "support", "joints", "duration"})


def is_robot_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` reads as a robot file rather than a task file: a mapping with a
    robot file's keys (``urdf``, ``feet``, ...) and none of a task's. Anything else,
    unreadable files included, is left to :func:`load_task` to report."""
    try:
        data, _ = load_yaml_file(path, "file")
    except SpecError:
        return False
    return isinstance(data, dict) and bool(_ROBOT_ONLY & set(data)) and not (
        _TASK_ONLY & set(data))


def load_robot(path: str | os.PathLike[str]) -> RobotSpec:
    """Load and check a robot file (and the names in its URDF); errors are RobotError.

    ``urdf`` is resolved relative to the robot file, or found in the installed distribution
    it names; ``file`` and ``urdf`` in the result are absolute. Validated against
    ``schemas/robot.schema.json``.
    """
    return load_robot_and_urdf(path)[0]
