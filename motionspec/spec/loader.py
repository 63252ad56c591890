"""Task and robot files -> frozen :class:`TaskSpec` / :class:`RobotSpec`.

Order of checks for a task file: safe YAML (:mod:`.yaml_io`), the task JSON Schema (which
checks the envelope of each term only), the robot file, then each term against its plugin's
``params_schema`` and every name the schemas cannot know (joints, groups, frames, feet,
targets). Every failure is one :class:`SpecError` whose message is
``file:line: field.path: problem; fix``; schema failures also carry every schema error found
on ``.errors``.

Quantities: a schema field annotated ``"x-unit": "<kind>"`` is converted to an SI float (see
:mod:`.units`); an annotation on an object or array applies to the values inside it. A field
that is also ``"x-target": true`` may name a task target instead of giving a value; such a
field keeps the target's *name* (a ``str``, a key of ``TaskSpec.targets``) in
``TermSpec.params`` so later commands can change the target without re-reading the file.

Names in term params follow conventions rather than schema keywords: a top-level ``joints``
list is expanded like the task's ``joints`` (groups allowed), the keys of a top-level
``limits`` mapping must be movable URDF joints and a top-level ``frame`` must be a URDF link
or a frame the robot file adds (``frames:``).
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import importlib
import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from jsonschema import Draft202012Validator
from jsonschema.exceptions import SchemaError, ValidationError, best_match, relevance

from motionspec import registry as _registry
from motionspec.errors import MotionspecError, Origin, RobotError, SpecError
from motionspec.spec.model import (
    BackendSpec,
    BasisSpec,
    DurationSpec,
    FootSpec,
    FrameSpec,
    GroundSpec,
    PostureSpec,
    RobotSpec,
    SolverSpec,
    TaskSpec,
    TermSpec,
)
from motionspec.spec.packaged import PackagedFile, PackagedFileError
from motionspec.spec.schemas import find_schema, load_schema
from motionspec.spec.units import (
    UNITS,
    format_units,
    is_quantity_text,
    parse_quantity,
    parse_quantity_any,
)
from motionspec.spec.yaml_io import (
    KeyPath,
    LineMap,
    decode_utf8,
    format_path,
    load_yaml_file,
    load_yaml_text,
    read_regular_file,
)

__all__ = ["DERIVATIVES", "MOVABLE_JOINT_TYPES", "ErrorAt", "inflate_schema", "is_robot_file",
           "load_robot", "load_task", "rephrase_schema_error", "resolve_inflate"]

#: Derivative names accepted in ``basis.start`` / ``basis.end`` and their orders.
DERIVATIVES: dict[str, int] = {"velocity": 1, "acceleration": 2, "jerk": 3, "snap": 4}
#: URDF joint types with one degree of freedom that a task may plan, lock or limit.
MOVABLE_JOINT_TYPES = frozenset({"revolute", "continuous", "prismatic"})

_URDF_MAX_BYTES = 16 << 20  # URDFs of real robots are tens of kB; meshes are separate files

# Used only while schemas/robot.schema.json (owned by the robot-file authors) is missing; it
# encodes the robot-file format the loader reads, so the code below can trust the shapes.
_RANGE: dict[str, Any] = {
    "type": "array", "minItems": 2, "maxItems": 2, "items": {"type": ["number", "string"]},
}
_VEC3: dict[str, Any] = {
    "type": "array", "minItems": 3, "maxItems": 3, "items": {"type": ["number", "string"]},
}
_ROBOT_FALLBACK_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    "additionalProperties": False,
    "required": ["name", "urdf", "feet"],
    "properties": {
        "name": {"type": "string", "minLength": 1},
        "urdf": {  # a path, or {package, path, extra}: the object keywords apply to objects
            "type": ["string", "object"],
            "minLength": 1,
            "additionalProperties": False,
            "required": ["package", "path"],
            "properties": {"package": {"type": "string", "minLength": 1},
                           "path": {"type": "string", "minLength": 1},
                           "extra": {"type": "string", "minLength": 1}},
        },
        "frames": {
            "type": "array",
            "items": {
                "type": "object",
                "additionalProperties": False,
                "required": ["name", "parent", "xyz"],
                "properties": {"name": {"type": "string"}, "parent": {"type": "string"},
                               "xyz": _VEC3, "rpy": _VEC3},
            },
        },
        "feet": {
            "type": "object",
            "minProperties": 1,
            "additionalProperties": {
                "type": "object",
                "additionalProperties": False,
                "required": ["frame", "x", "y"],
                "properties": {"frame": {"type": "string"}, "x": _RANGE, "y": _RANGE},
            },
        },
        "groups": {
            "type": "object",
            "additionalProperties": {"type": "array", "items": {"type": "string"}},
        },
        "posture": {"type": "object", "additionalProperties": {"type": ["number", "string"]}},
        "friction": {"type": "number", "exclusiveMinimum": 0, "maximum": 10},
        "limits": {
            "type": "object",
            "additionalProperties": False,
            "properties": {
                "velocity": {
                    "type": "object", "additionalProperties": {"type": ["number", "string"]},
                },
                "torque": {
                    "type": "object", "additionalProperties": {"type": ["number", "string"]},
                },
                "position": {"type": "object", "additionalProperties": _RANGE},
            },
        },
    },
}


# --------------------------------------------------------------------------- error plumbing


@dataclass
class _Ctx:
    """One file being loaded: how it is shown in messages and where its keys are."""

    file: str
    lines: LineMap
    error: type[SpecError] = SpecError

    def origin(self, path: Iterable[Any]) -> Origin:
        path = tuple(path)
        return Origin(self.file, self.lines.line_of(path), format_path(path))

    def fail(self, path: Iterable[Any], problem: str, fix: str) -> SpecError:
        return self.error(self.origin(path), problem, fix)


def _did_you_mean(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


def _listing(choices: Iterable[str], limit: int = 12) -> str:
    items = list(choices)
    shown = ", ".join(items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "") or "none"


def _short(value: Any, limit: int = 40) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


_JSON_TYPES = {
    "number": "a number", "integer": "an integer", "string": "a string", "array": "a list",
    "object": "a mapping", "boolean": "true or false", "null": "null",
}


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return f"a {type(value).__name__}"


def _in_property_names(error: ValidationError) -> bool:
    return "propertyNames" in error.absolute_schema_path


def rephrase_schema_error(error: ValidationError,
                          schema_name: str) -> tuple[KeyPath, str, str]:
    """A jsonschema error as ``(key path, problem, fix)`` for a one-line message (values
    quoted short, however large the instance)."""
    path: KeyPath = tuple(error.absolute_path)
    kind, value, instance, schema = error.validator, error.validator_value, error.instance, (
        error.schema if isinstance(error.schema, dict) else {}
    )
    hint = schema.get("description", "")
    if _in_property_names(error) and isinstance(instance, str):
        fix = f"use {hint}" if hint else f"rename {instance!r}"
        return (*path, instance), f"invalid key {instance!r}", fix
    if kind == "additionalProperties" and isinstance(instance, dict):
        allowed = list(schema.get("properties", {}))
        patterns = list(schema.get("patternProperties", {}))
        extras = [
            key for key in instance
            if key not in allowed and not any(re.search(p, key) for p in patterns)
        ]
        key = extras[0] if extras else "?"
        if not allowed:
            return (*path, key), f"unknown key {key!r}", "this mapping takes no keys; remove it"
        fix = f"{_did_you_mean(key, allowed)}allowed keys: {', '.join(allowed)}"
        return (*path, key), f"unknown key {key!r}", fix
    if kind == "required" and isinstance(instance, dict):
        missing = [key for key in value if key not in instance]
        key = missing[0] if missing else "?"
        sub = schema.get("properties", {}).get(key, {})
        extra = f" ({sub['description']})" if isinstance(sub, dict) and "description" in sub else ""
        # The path names the missing key; its line falls back to the enclosing mapping's.
        return (*path, key), f"missing required key {key!r}", f"add '{key}: ...'{extra}"
    if kind in ("enum", "const"):
        options = value if kind == "enum" else [value]
        listed = ", ".join(str(o) for o in options)
        fix = f"{_did_you_mean(str(instance), [str(o) for o in options])}use one of: {listed}"
        return path, f"{_short(instance)} is not allowed", fix
    if kind == "type":
        expected = [value] if isinstance(value, str) else list(value)
        if "integer" in expected and "number" in expected:
            expected.remove("integer")
        words = " or ".join(_JSON_TYPES.get(t, t) for t in expected)
        problem = f"expected {words}, got {_type_name(instance)} ({_short(instance, 24)})"
        return path, problem, f"write {words}" + (f": {hint}" if hint else "")
    bounds = {
        "minimum": (">=", "below the minimum"), "exclusiveMinimum": (">", "not above"),
        "maximum": ("<=", "above the maximum"), "exclusiveMaximum": ("<", "not below"),
    }
    if kind in bounds:
        op, words = bounds[kind]
        return path, f"{_short(instance)} is {words} {value}", f"use a value {op} {value}"
    if kind in ("minItems", "maxItems"):
        n = len(instance) if isinstance(instance, list) else "?"
        need = "at least" if kind == "minItems" else "at most"
        return path, f"has {n} items, {need} {value} expected", f"give {need} {value} items"
    if kind in ("minProperties", "maxProperties"):
        keys = list(schema.get("properties", {}))
        need = "at least" if kind == "minProperties" else "at most"
        of = f" of: {', '.join(keys)}" if keys else " keys"
        return path, f"needs {need} {value}{of}", f"give {need} {value}{of}"
    if kind == "minLength" and value == 1:
        return path, "must not be empty", "write a non-empty string"
    if kind in ("minLength", "maxLength"):
        need = "at least" if kind == "minLength" else "at most"
        return path, f"string of {need} {value} characters expected", f"use {need} {value}"
    if kind == "pattern":
        fix = f"use {hint}" if hint else f"match the pattern {value}"
        return path, f"{_short(instance)} is not a valid value here", fix
    if kind == "uniqueItems":
        return path, "has duplicate items", "list each item once"
    message = " ".join(error.message.split())
    if len(message) > 120:
        message = message[:117] + "..."
    return path, message, f"see schemas/{schema_name}.schema.json" if schema_name else "fix it"


def _validate(
    instance: Any,
    schema: Mapping[str, Any],
    ctx: _Ctx,
    *,
    schema_name: str,
    prefix: KeyPath = (),
) -> None:
    """Raise the most relevant schema error (all of them on ``.errors``), or return."""
    errors = list(Draft202012Validator(schema).iter_errors(instance))
    if not errors:
        return
    best = best_match(errors)
    rest = sorted((e for e in errors if e is not best), key=relevance, reverse=True)
    found: list[SpecError] = []
    for error in [best, *rest]:
        path, problem, fix = rephrase_schema_error(error, schema_name)
        found.append(ctx.fail((*prefix, *path), problem, fix))
    first = found[0]
    first.errors = found  # type: ignore[attr-defined]
    raise first


def _check_plugin_schema(name: str, schema: Any) -> Mapping[str, Any]:
    """The plugin's params schema, or a MotionspecError: a broken plugin is not bad input."""
    if not isinstance(schema, Mapping):
        raise MotionspecError(f"plugin {name!r}: params_schema must be a JSON Schema dict")
    try:
        Draft202012Validator.check_schema(schema)
    except SchemaError as exc:
        raise MotionspecError(f"plugin {name!r}: invalid params_schema: {exc.message}") from None
    return schema


# --------------------------------------------------------------------------- quantities


@dataclass
class _Targets:
    """The task's targets and which quantity kind each turned out to be."""

    values: dict[str, float]
    kinds: dict[str, str | None]
    used: set[str] = field(default_factory=set)


class _Converter:
    """Walks an instance with its schema and turns ``x-unit`` fields into SI floats."""

    def __init__(
        self, root: Mapping[str, Any], ctx: _Ctx, targets: _Targets | None, keep_refs: bool
    ) -> None:
        self.root = root
        self.ctx = ctx
        self.targets = targets
        self.keep_refs = keep_refs

    def deref(self, schema: Any) -> Mapping[str, Any]:
        if not isinstance(schema, Mapping):
            return {}
        ref = schema.get("$ref")
        if isinstance(ref, str) and ref.startswith("#/"):
            target: Any = self.root
            for part in ref[2:].split("/"):
                target = target.get(part, {}) if isinstance(target, Mapping) else {}
            merged = {**self.deref(target), **{k: v for k, v in schema.items() if k != "$ref"}}
            return merged
        return schema

    def convert(
        self, value: Any, schema: Any, path: KeyPath, unit: str | None = None,
        target: bool = False,
    ) -> Any:
        schema = self.deref(schema)
        unit = schema.get("x-unit", unit)
        target = bool(schema.get("x-target", target))
        for sub in schema.get("allOf", ()):
            value = self.convert(value, sub, path, unit, target)
        for keyword in ("anyOf", "oneOf"):
            if keyword in schema:
                value = self.first_fit(value, schema[keyword], path, unit, target)
        if isinstance(value, dict):
            props = schema.get("properties", {})
            extra = schema.get("additionalProperties")
            out: dict[str, Any] = {}
            for key, item in value.items():
                sub = props.get(key)
                if sub is None:
                    sub = extra if isinstance(extra, Mapping) else {}
                out[key] = self.convert(item, sub, (*path, key), unit, target)
            return out
        if isinstance(value, list):
            prefix = schema.get("prefixItems", [])
            items = schema.get("items")
            return [
                self.convert(
                    item,
                    prefix[i] if i < len(prefix) else (items if isinstance(items, Mapping) else {}),
                    (*path, i), unit, target,
                )
                for i, item in enumerate(value)
            ]
        if unit is None:
            return value
        if unit not in UNITS:
            raise MotionspecError(f"schema names unknown x-unit {unit!r} at {format_path(path)}")
        if target and isinstance(value, str) and not is_quantity_text(value):
            return self.target(value, unit, path)
        return parse_quantity(value, unit, self.ctx.origin(path))

    def first_fit(
        self, value: Any, options: Sequence[Any], path: KeyPath, unit: str | None, target: bool
    ) -> Any:
        """The value converted by the first branch it then validates against (else as is)."""
        for option in options:
            try:
                converted = self.convert(value, option, path, unit, target)
            except SpecError:
                continue
            branch = {**self.deref(option), "$defs": self.root.get("$defs", {})}
            if Draft202012Validator(branch).is_valid(converted):
                return converted
        return value

    def target(self, name: str, unit: str, path: KeyPath) -> Any:
        targets = self.targets
        valid = list(targets.values) if targets is not None else []
        if targets is None or name not in targets.values:
            fix = f"{_did_you_mean(name, valid)}valid targets: {_listing(valid)}" if valid else (
                "declare it under 'targets:' or give a value such as '3 cm'"
            )
            raise self.ctx.fail(path, f"unknown target {name!r}", fix)
        kind = targets.kinds.get(name)
        if kind is not None and kind != unit:
            raise self.ctx.fail(
                path,
                f"target {name!r} is {_article(kind.replace('_', ' '))}, but this field "
                f"needs {_article(unit.replace('_', ' '))}",
                f"give the target in {format_units(unit)} or use another target",
            )
        if self.keep_refs:
            targets.kinds[name] = unit
            targets.used.add(name)
            return name
        return targets.values[name]


# --------------------------------------------------------------------------- URDF and robot


@dataclass(frozen=True)
class _Urdf:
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


def _read_urdf(shown: str, ctx: _Ctx) -> _Urdf:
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
    return _Urdf(joints, tuple(links))


def _relative(base: str, target: str) -> tuple[Path, str]:
    """``target`` (as written in the file shown as ``base``) -> (absolute path, display)."""
    shown = os.path.normpath(os.path.join(os.path.dirname(base), target))
    return Path(shown).resolve(), shown


def _joint_problem(name: str, urdf: _Urdf, groups: Iterable[str] = ()) -> tuple[str, str]:
    """Why ``name`` is not a usable joint: (problem, fix)."""
    if name in urdf.joints:
        return (
            f"URDF joint {name!r} is a {urdf.joints[name] or 'typeless'} joint, not movable",
            "list only revolute, continuous or prismatic joints",
        )
    groups = list(groups)
    valid = urdf.movable + groups
    what = "joint or group" if groups else "joint"
    more = f"; groups: {_listing(groups)}" if groups else ""
    return (
        f"unknown {what} {name!r}",
        f"{_did_you_mean(name, valid)}use a URDF joint name{' or group' if groups else ''}{more}",
    )


def _flatten_groups(raw: Mapping[str, Any], urdf: _Urdf, ctx: _Ctx) -> dict[str, tuple[str, ...]]:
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
                problem, fix = _joint_problem(member, urdf, raw)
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


def _range(value: Any, kind: str, ctx: _Ctx, path: KeyPath) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ctx.fail(path, f"expected [lower, upper], got {_short(value)}",
                       "write two values, e.g. [-0.05, 0.1]")
    lo, hi = (parse_quantity(v, kind, ctx.origin((*path, i))) for i, v in enumerate(value))
    if not lo < hi:
        raise ctx.fail(path, f"lower bound {lo:g} is not below upper bound {hi:g}",
                       "write [lower, upper] with lower < upper")
    return lo, hi


def _mapping(data: Mapping[str, Any], key: str, ctx: _Ctx) -> dict[str, Any]:
    value = data.get(key, {})
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ctx.fail((key,), f"expected a mapping, got {_type_name(value)}",
                       f"write {key}: {{...}}")
    return value


def _urdf_location(
    raw: Any, shown: str, ctx: _Ctx
) -> tuple[Path, str, PackagedFile | None]:
    """The robot file's ``urdf`` -> (absolute path, path as shown in messages, package).

    A string is a path relative to the robot file; a mapping names a file of an installed
    distribution, whose absence is a one-line error saying which pip command installs it.
    """
    if isinstance(raw, str):
        urdf_file, urdf_shown = _relative(shown, raw)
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


def _frames(raw: Sequence[Mapping[str, Any]], urdf: _Urdf, ctx: _Ctx) -> tuple[FrameSpec, ...]:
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
                           f"{_did_you_mean(str(parent), urdf.links)}use a link of the URDF: "
                           f"{_listing(urdf.links)}")
        vectors = []
        for key, kind in (("xyz", "length"), ("rpy", "angle")):
            values = item.get(key, [0.0, 0.0, 0.0])
            vectors.append(tuple(parse_quantity(v, kind, ctx.origin(("frames", i, key, k)))
                                 for k, v in enumerate(values)))
        taken[name] = f"frame {i} of 'frames'"
        out.append(FrameSpec(name, parent, vectors[0], vectors[1]))
    return tuple(out)


def _load_robot(path: str | os.PathLike[str]) -> tuple[RobotSpec, _Urdf]:
    shown = os.fspath(path)
    data, lines = load_yaml_file(path, "robot file")
    ctx = _Ctx(shown, lines, RobotError)
    if not isinstance(data, dict):
        got = "the file is empty" if data is None else f"not {_type_name(data)}"
        raise ctx.fail((), f"a robot file must be a mapping ({got})",
                       "start with 'name: ...', 'urdf: ...', 'feet: ...'")
    schema_path = find_schema("robot")
    schema = load_schema("robot") if schema_path is not None else _ROBOT_FALLBACK_SCHEMA
    _validate(data, schema, ctx, schema_name="robot")

    urdf_file, urdf_shown, package = _urdf_location(data["urdf"], shown, ctx)
    urdf = _read_urdf(urdf_shown, ctx)
    frames = _frames(data.get("frames") or [], urdf, ctx)
    urdf = _Urdf(urdf.joints, urdf.links, tuple(f.name for f in frames))
    known = set(urdf.frames)
    movable = urdf.movable

    feet: dict[str, FootSpec] = {}
    for foot, spec in _mapping(data, "feet", ctx).items():
        frame = spec.get("frame")
        if frame not in known:
            what, added = ("frame", " or a frame of 'frames'") if urdf.added else ("URDF link", "")
            raise ctx.fail(("feet", foot, "frame"), f"unknown {what} {frame!r}",
                           f"{_did_you_mean(str(frame), urdf.frames)}use a link of the URDF"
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
                problem, fix = _joint_problem(joint, urdf)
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
    ``schemas/robot.schema.json`` when that file is installed.
    """
    return _load_robot(path)[0]


# --------------------------------------------------------------------------- task


def _expand_joints(
    names: Sequence[Any], robot: RobotSpec, urdf: _Urdf, ctx: _Ctx, path: KeyPath
) -> tuple[str, ...]:
    """Joint and group names -> URDF joint names in order; a joint reached twice is an error."""
    movable = set(urdf.movable)
    source: dict[str, str] = {}
    out: list[str] = []
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise ctx.fail((*path, i), f"expected a joint name, got {_type_name(name)}",
                           "write a URDF joint or group name")
        if name in robot.groups:
            members, via = robot.groups[name], f"group {name!r}"
        elif name in movable:
            members, via = (name,), "its own name"
        else:
            problem, fix = _joint_problem(name, urdf, robot.groups)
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


def _basis(raw: Mapping[str, Any], ctx: _Ctx) -> BasisSpec:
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


def _duration(raw: Mapping[str, float], ctx: _Ctx) -> DurationSpec:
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


_SECTIONS = (("cost", "cost"), ("equalities", "equality"), ("inequalities", "inequality"))
_SECTION_OF = {kind: section for section, kind in _SECTIONS}


@dataclass
class _Terms:
    """Builds TermSpecs for one task: registries, robot names, targets."""

    ctx: _Ctx
    robot: RobotSpec
    urdf: _Urdf
    targets: _Targets
    registries: dict[str, _registry.Registry]  # kind -> registry ("equality" and "inequality"
    # share the constraint registry)
    checked: dict[int, Mapping[str, Any]] = field(default_factory=dict)
    names: dict[str, KeyPath] = field(default_factory=dict)

    def plugin_kind(self, registry: _registry.Registry, name: str) -> str | None:
        try:
            return getattr(registry.get(name), "kind", None)
        except Exception:  # a broken third-party plugin must not hide the user's error
            return None

    def valid_names(self, kind: str) -> list[str]:
        registry = self.registries[kind]
        return [n for n in registry.names() if self.plugin_kind(registry, n) == kind]

    def plugin(self, kind: str, type_: str, path: KeyPath) -> Any:
        registry = self.registries[kind]
        where = (*path, "type")
        if type_ not in registry:
            for other_kind, other in self.registries.items():
                if other is not registry and type_ in other:
                    actual = self.plugin_kind(other, type_) or other_kind
                    raise self.ctx.fail(
                        where, f"{type_!r} is {_article(actual)} term, not {_article(kind)}",
                        f"move it to '{_SECTION_OF.get(actual, actual)}'",
                    )
            valid = self.valid_names(kind)
            raise self.ctx.fail(
                where, f"unknown {kind} type {type_!r}",
                f"{_did_you_mean(type_, valid)}valid {kind} types: {_listing(valid)}",
            )
        plugin = registry.get(type_)
        actual = getattr(plugin, "kind", None)
        if actual != kind:
            if actual in _SECTION_OF:
                raise self.ctx.fail(
                    where, f"{type_!r} is {_article(actual)} term, not {_article(kind)}",
                    f"move it to '{_SECTION_OF[actual]}'",
                )
            raise MotionspecError(f"plugin {type_!r} has kind {actual!r}; expected {kind!r}")
        return plugin

    def build(self, kind: str, raw: Mapping[str, Any], path: KeyPath) -> TermSpec:
        type_ = raw["type"]
        plugin = self.plugin(kind, type_, path)
        schema = self.checked.get(id(plugin))
        if schema is None:
            default = {"type": "object", "properties": {}, "additionalProperties": False}
            schema = _check_plugin_schema(type_, getattr(plugin, "params_schema", default))
            self.checked[id(plugin)] = schema
        params = {k: v for k, v in raw.items() if k not in ("type", "name")}
        params = _Converter(schema, self.ctx, self.targets, keep_refs=True).convert(
            params, schema, path)
        # Validate the SI view (targets replaced by their values) so plugin schemas can
        # state bounds and types in SI numbers.
        si = _Converter(schema, self.ctx, self.targets, keep_refs=False).convert(
            {k: v for k, v in raw.items() if k not in ("type", "name")}, schema, path)
        _validate(si, schema, self.ctx, schema_name="", prefix=path)
        self.check_names(params, path)
        for key, sub in schema.get("properties", {}).items():
            if key not in params and isinstance(sub, Mapping) and "default" in sub:
                params[key] = copy.deepcopy(sub["default"])
        name = raw.get("name")
        if name is not None:
            if name in self.names:
                raise self.ctx.fail(
                    (*path, "name"),
                    f"term name {name!r} is already used at {format_path(self.names[name])}",
                    "give each term a unique name",
                )
            self.names[name] = path
        return TermSpec(type_, params, self.ctx.origin(path), name)

    def check_names(self, params: dict[str, Any], path: KeyPath) -> None:
        joints = params.get("joints")
        if isinstance(joints, list):
            params["joints"] = list(
                _expand_joints(joints, self.robot, self.urdf, self.ctx, (*path, "joints")))
        limits = params.get("limits")
        if isinstance(limits, dict):
            movable = self.urdf.movable
            for joint in limits:
                if joint not in movable:
                    problem, fix = _joint_problem(joint, self.urdf)
                    raise self.ctx.fail((*path, "limits", joint), problem, fix)
        for key in ("frame", "relative_to"):
            frame = params.get(key)
            if isinstance(frame, str) and frame not in self.urdf.frames:
                added = " or a frame of the robot file" if self.urdf.added else ""
                raise self.ctx.fail(
                    (*path, key), f"unknown frame {frame!r}",
                    f"{_did_you_mean(frame, self.urdf.frames)}use a URDF link name{added}",
                )


def _article(kind: str) -> str:
    return f"an {kind}" if kind[:1] in "aeiou" else f"a {kind}"


#: Raises nothing itself: builds the error for (key path, problem, fix), which the caller
#: raises, so the loader can add a line number and other callers need not.
ErrorAt = Callable[[KeyPath, str, str], SpecError]


def inflate_schema() -> dict[str, Any]:
    """The JSON Schema of a task's ``inflate:`` section (a part of the task schema)."""
    section: dict[str, Any] = load_schema("task")["properties"]["inflate"]
    return section


def _backend_name(name: Any, path: KeyPath, fail: ErrorAt, *, verified: bool) -> None:
    """``name`` must be a registered backend (and a verified one when ``verified``)."""
    backends = _registry.backends()
    names = backends.names()
    if name not in backends:
        raise fail(path, f"unknown backend {name!r}",
                   f"{_did_you_mean(str(name), names)}use one of: {', '.join(names)}")
    if verified and not getattr(backends.get(name), "verified", False):
        proven = [n for n in names if getattr(backends.get(n), "verified", False)]
        raise fail(path, f"backend {name!r} samples, it cannot certify a box",
                   f"use one of: {', '.join(proven)}")


def resolve_inflate(
    raw: Mapping[str, Any], joints: Sequence[str], groups: Mapping[str, Sequence[str]],
    n_free: int, fail: ErrorAt, posture: PostureSpec | None = None,
) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """A schema-valid ``inflate:`` section -> (indices into X = [T, P], labels).

    Checks what the schema cannot: joint and group names against the planned joints, each
    index against the ``n_free`` free coefficients, a parameter listed twice, the length of
    explicit weights, and the backend against the registry. Paths start at ``inflate``.
    """
    base: KeyPath = ("inflate", "parameters")
    indices: list[int] = []
    labels: list[str] = []
    first: dict[int, int] = {}
    if isinstance(raw["parameters"], Mapping):  # {auto: k}: chosen at X*, by inflate
        k = int(raw["parameters"]["auto"])
        free = len(joints) * n_free - len(_fixed_indices(posture, joints, n_free))
        if k > free:
            raise fail((*base, "auto"), f"{k} coefficients asked, {free} can move",
                       f"use 1 .. {free}")
        _check_weights(raw, k, tuple(f"auto[{i}]" for i in range(k)), fail)
        return (), ()

    def add(i: int, label: str, k: int) -> None:
        if i in first:
            raise fail((*base, k), f"{label} is already listed in inflate.parameters"
                       f"[{first[i]}]", "list each joint and index once")
        first[i] = k
        indices.append(i)
        labels.append(label)

    for k, item in enumerate(raw["parameters"]):
        if item.get("duration"):
            if len(item) > 1:
                extra = next(key for key in item if key != "duration")
                raise fail((*base, k, extra), "duration: true takes no other key",
                           "write the duration as its own item: {duration: true}")
            add(0, "T", k)
            continue
        for key in ("joints", "index"):
            if key not in item:
                raise fail((*base, k, key), f"missing required key {key!r}",
                           "give joints and index, e.g. {joints: [legs], index: 2}, "
                           "or {duration: true}")
        names: list[str] = []
        for j, name in enumerate(item["joints"]):
            members = list(groups.get(name, (name,)))
            for member in members:
                if member not in joints:
                    via = f" (in group {name!r})" if name in groups else ""
                    raise fail((*base, k, "joints", j),
                               f"{member!r}{via} is not a planned joint",
                               f"{_did_you_mean(member, joints)}planned joints: "
                               f"{_listing(joints)}")
            names.extend(members)
        index = item["index"]
        listed = index if isinstance(index, list) else [index]
        for j, i in enumerate(listed):
            if i >= n_free:
                where = (*base, k, "index", j) if isinstance(index, list) else (
                    *base, k, "index")
                raise fail(where, f"index {i} is past the {n_free} free coefficients of "
                           "each joint", f"use 0 .. {n_free - 1} (basis.coefficients)")
        for name in names:
            fixed = {}
            for i, end in ((0, "start"), (n_free - 1, "end")):
                angles = getattr(posture, end, None)
                if angles is not None and name in angles:
                    fixed[i] = end
            for i in listed:
                if i in fixed:
                    raise fail((*base, k, "index"), f"{name}[{i}] is q at the {fixed[i]}, "
                               f"which posture.{fixed[i]} fixes", "move another coefficient")
                add(1 + list(joints).index(name) * n_free + i, f"{name}[{i}]", k)
    _check_weights(raw, len(indices), tuple(labels), fail)
    return tuple(indices), tuple(labels)


def _fixed_indices(posture: PostureSpec | None, joints: Sequence[str], n_free: int) -> set[int]:
    """Entries of X that ``posture:`` fixes (first / last free coefficient of a joint)."""
    out: set[int] = set()
    for i, end in ((0, "start"), (n_free - 1, "end")):
        angles = getattr(posture, end, None) or {}
        out |= {1 + list(joints).index(j) * n_free + i for j in angles if j in joints}
    return out


def _check_weights(raw: Mapping[str, Any], n: int, labels: tuple[str, ...],
                   fail: ErrorAt) -> None:
    """Explicit weights: values, or lower and upper, one per parameter; the backend."""
    indices = range(n)
    weights = raw.get("weights")
    if isinstance(weights, Mapping):
        if "values" in weights and len(weights) > 1:
            raise fail(("inflate", "weights"), "values and lower/upper are given together",
                       "give values, or lower and upper")
        if "values" not in weights and not {"lower", "upper"} <= set(weights):
            missing = "upper" if "lower" in weights else "lower"
            raise fail(("inflate", "weights", missing), f"missing required key {missing!r}",
                       "give values, or lower and upper")
        for key, values in weights.items():
            if len(values) != len(indices):
                raise fail(("inflate", "weights", key), f"has {len(values)} values for "
                           f"{len(indices)} parameters", f"give one per parameter, in order: "
                           f"{_listing(labels)}")
    if "backend" in raw:
        _backend_name(raw["backend"], ("inflate", "backend"), fail, verified=True)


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
    ctx = _Ctx(shown, lines)
    if not isinstance(data, dict):
        got = "the file is empty" if data is None else f"not {_type_name(data)}"
        raise ctx.fail((), f"a task file must be a mapping ({got})",
                       "start with 'name: ...', 'robot: ...'")
    schema = load_schema("task")
    _validate(data, schema, ctx, schema_name="task")
    top = _Converter(schema, ctx, None, keep_refs=False).convert(data, schema, ())

    robot_file, robot_shown = _relative(shown, data["robot"])
    if not robot_file.exists():
        raise ctx.fail(("robot",), f"robot file {data['robot']!r} not found (looked at "
                       f"{robot_shown})", "give a path relative to the task file")
    robot, urdf = _load_robot(robot_shown)

    support = data["support"]
    if support not in robot.feet:
        raise ctx.fail(("support",), f"{support!r} is not a foot of robot {robot.name!r}",
                       f"{_did_you_mean(support, robot.feet)}use one of: {', '.join(robot.feet)}")
    joints = _expand_joints(data["joints"], robot, urdf, ctx, ("joints",))
    basis = _basis(data.get("basis", {}), ctx)
    duration = _duration(top["duration"], ctx)

    values: dict[str, float] = {}
    kinds: dict[str, str | None] = {}
    for name, value in data.get("targets", {}).items():
        values[name], kinds[name] = parse_quantity_any(value, ctx.origin(("targets", name)))
    targets = _Targets(values, kinds)

    terms = _Terms(ctx, robot, urdf, targets,
                   {"cost": costs, "equality": constraints, "inequality": constraints})
    built: dict[str, tuple[TermSpec, ...]] = {}
    for section, kind in _SECTIONS:
        built[section] = tuple(
            terms.build(kind, raw, (section, i)) for i, raw in enumerate(data.get(section, []))
        )
    ground = _ground(top.get("ground", {}))
    if ground is not None:
        built["inequalities"] += _ground_terms(terms, data, built["inequalities"], support)
    posture = _posture(data.get("posture", {}), robot, joints, ctx)
    if "name" in data.get("backend", {}):
        _backend_name(data["backend"]["name"], ("backend", "name"), ctx.fail, verified=False)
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


def _ground(raw: Any) -> GroundSpec | None:
    """``ground:`` (schema-valid, units converted) -> its spec, None for ``none``."""
    if raw == "none":
        return None
    planes = tuple(dict(p) for p in raw.get("planes", [{}]))
    friction = raw.get("friction")
    return GroundSpec(planes, None if friction is None else float(friction))


#: The terms ``ground:`` adds, motionspec's own whatever the registry: type -> class.
_GROUND_TERMS = {"floor": "motionspec.constraints.floor:Floor",
                 "contact_wrench": "motionspec.constraints.contact_wrench:ContactWrench"}


def _ground_terms(terms: _Terms, data: Mapping[str, Any], given: Sequence[TermSpec],
                  support: str) -> tuple[TermSpec, ...]:
    """The terms ``ground:`` adds: a ``floor`` for every foot but the support and the
    support sole's ``contact_wrench``, each unless the task writes its own (a task's
    ``floor`` for a foot, windowed say, replaces that foot's default)."""
    registry = terms.registries["inequality"]
    for name, where_from in _GROUND_TERMS.items():
        if name not in registry:  # a registry of the caller's own: the ground's are built-in
            module, cls = where_from.split(":")
            registry.register(name, getattr(importlib.import_module(module), cls))
    raw_ground = data.get("ground", {})
    planes = raw_ground.get("planes") if isinstance(raw_ground, Mapping) else None
    have_floor = {t.params.get("foot") for t in given if t.type == "floor"}
    out: list[TermSpec] = []
    where: KeyPath = ("ground",) if "ground" in data else ("support",)
    for foot in terms.robot.feet:
        if foot == support or foot in have_floor:
            continue
        raw: dict[str, Any] = {"type": "floor", "name": f"floor_{foot}", "foot": foot}
        if planes is not None:
            raw["planes"] = copy.deepcopy(planes)
        out.append(terms.build("inequality", raw, where))
    if not any(t.type == "contact_wrench" for t in given):
        out.append(terms.build("inequality", {"type": "contact_wrench",
                                              "name": "contact_wrench"}, where))
    return tuple(out)


def _posture(raw: Mapping[str, Any], robot: RobotSpec, joints: Sequence[str],
             ctx: _Ctx) -> PostureSpec:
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
                                   f"{_did_you_mean(joint, joints)}name one of the planned "
                                   "joints")
                angles[joint] = parse_quantity(angle, "angle",
                                               ctx.origin(("posture", end, joint)))
        ends[end] = angles
    return PostureSpec(ends["start"], ends["end"])


def _section(cls: Callable[..., Any], raw: Mapping[str, Any]) -> Any:
    """A settings dataclass from a validated mapping; absent keys keep their defaults."""
    return cls(**{key: copy.deepcopy(value) for key, value in raw.items()})

