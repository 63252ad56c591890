"""The names a URDF defines (joints, links) and the checks of joint names against them.

The loader checks names only; the model itself is built later (:mod:`motionspec.robot`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from motionspec.errors import SpecError
from motionspec.spec.messages import FileContext, did_you_mean, listing, type_name
from motionspec.spec.model import RobotSpec
from motionspec.spec.yaml_io import KeyPath, read_regular_file

__all__ = ["MOVABLE_JOINT_TYPES", "UrdfNames", "expand_joints", "joint_problem", "read_urdf"]

#: URDF joint types with one degree of freedom that a task may plan, lock or limit.
MOVABLE_JOINT_TYPES = frozenset({"revolute", "continuous", "prismatic"})

_URDF_MAX_BYTES = 16 << 20  # URDFs of real robots are tens of kB; meshes are separate files


@dataclass(frozen=True)
class UrdfNames:
    """What the loader needs from a URDF: names only, read with xml.etree (no pinocchio).

    ``added`` are the names of the frames the robot file adds to it (``frames:``).
    """

    joints: dict[str, str]  # name -> URDF joint type
    links: tuple[str, ...]
    added: tuple[str, ...] = ()

    @property
    def movable(self) -> list[str]:
        return [name for name, kind in self.joints.items() if kind in MOVABLE_JOINT_TYPES]

    @property
    def frames(self) -> tuple[str, ...]:
        """Every frame a foot or a task term may name: the links, then the added frames."""
        return self.links + self.added


def read_urdf(shown: str, ctx: FileContext) -> UrdfNames:
    """Joint and link names of the URDF at ``shown`` (a usable path, as shown in messages).

    Every problem is the robot file's, at its ``urdf`` field, and quotes the URDF's path
    (and line, for malformed XML): the fix may be in either file.
    """

    def bad(problem: str, fix: str, line: int | None = None) -> SpecError:
        at = f"{shown}:{line}" if line is not None else shown
        return ctx.fail(("urdf",), f"URDF {at}: {problem}", fix)

    try:
        data = read_regular_file(shown, what="URDF", max_bytes=_URDF_MAX_BYTES)
    except SpecError as exc:  # its problem already says "URDF ..."
        raise ctx.fail(("urdf",), f"{exc.problem}: {shown}",
                       "give the path of a URDF file, relative to the robot file") from None
    # expat expands internal entities (an entity bomb); no URDF needs a DTD.
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise bad("declares a DTD or entities", "remove the <!DOCTYPE> block")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        line, column = exc.position
        raise bad(f"is not well-formed XML ({exc.msg})",
                  f"fix the XML near column {column + 1}", line) from None
    if root.tag != "robot":
        raise bad(f"root element is <{root.tag}>", "use <robot>")
    joints: dict[str, str] = {}
    links: list[str] = []
    for element in root:
        name = element.get("name")
        if element.tag not in ("joint", "link"):
            continue
        if not name:
            raise bad(f"a <{element.tag}> has no name", "name it")
        if element.tag == "joint":
            if name in joints:
                raise bad(f"joint {name!r} is defined twice", "rename one")
            joints[name] = element.get("type", "")
        else:
            if name in links:
                raise bad(f"link {name!r} is defined twice", "rename one")
            links.append(name)
    return UrdfNames(joints, tuple(links))


def joint_problem(name: str, urdf: UrdfNames, groups: Iterable[str] = ()) -> tuple[str, str]:
    """Why ``name`` is not a usable joint: (problem, fix)."""
    if name in urdf.joints:
        return (
            f"URDF joint {name!r} is a {urdf.joints[name] or 'typeless'} joint, not movable",
            "list only revolute, continuous or prismatic joints",
        )
    groups = list(groups)
    valid = urdf.movable + groups
    what = "joint or group" if groups else "joint"
    more = f"; groups: {listing(groups)}" if groups else ""
    return (
        f"unknown {what} {name!r}",
        f"{did_you_mean(name, valid)}use a URDF joint name{' or group' if groups else ''}{more}",
    )


def expand_joints(
    names: Sequence[Any], robot: RobotSpec, urdf: UrdfNames, ctx: FileContext, path: KeyPath
) -> tuple[str, ...]:
    """Joint and group names -> URDF joint names in order; a joint reached twice is an error."""
    movable = set(urdf.movable)
    source: dict[str, str] = {}
    out: list[str] = []
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise ctx.fail((*path, i), f"expected a joint name, got {type_name(name)}",
                           "write a URDF joint or group name")
        if name in robot.groups:
            members, via = robot.groups[name], f"group {name!r}"
        elif name in movable:
            members, via = (name,), "its own name"
        else:
            problem, fix = joint_problem(name, urdf, robot.groups)
            raise ctx.fail((*path, i), problem, fix)
        for joint in members:
            if joint in source:
                raise ctx.fail(
                    (*path, i),
                    f"joint {joint!r} appears twice (via {source[joint]} and {via})",
                    "list each joint once",
                )
            source[joint] = via
            out.append(joint)
    return tuple(out)
