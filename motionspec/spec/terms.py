"""A task's terms (``cost``, ``equalities``, ``inequalities``) -> :class:`TermSpec`.

Each term is checked against its plugin's ``params_schema`` (on its SI values, so a schema
states bounds in SI numbers) and against every name the schema cannot know. Names in term
params follow conventions rather than schema keywords: a top-level ``joints`` list is
expanded like the task's ``joints`` (groups allowed), the keys of a top-level ``limits``
mapping must be movable URDF joints and a top-level ``frame`` (or ``relative_to``) must be a
URDF link or a frame the robot file adds (``frames:``).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from motionspec import registry as _registry
from motionspec.errors import MotionspecError
from motionspec.spec.messages import FileContext, article, did_you_mean, listing
from motionspec.spec.model import RobotSpec, TermSpec
from motionspec.spec.quantities import Targets, UnitConverter
from motionspec.spec.schema_errors import check_plugin_schema, validate
from motionspec.spec.urdf_names import UrdfNames, expand_joints, joint_problem
from motionspec.spec.yaml_io import KeyPath, format_path

__all__ = ["SECTIONS", "TermBuilder"]

#: The task file's term sections, each with the kind of term it holds.
SECTIONS = (("cost", "cost"), ("equalities", "equality"), ("inequalities", "inequality"))
_SECTION_OF = {kind: section for section, kind in SECTIONS}


@dataclass
class TermBuilder:
    """Builds TermSpecs for one task: registries, robot names, targets."""

    ctx: FileContext
    robot: RobotSpec
    urdf: UrdfNames
    targets: Targets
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
                        where, f"{type_!r} is {article(actual)} term, not {article(kind)}",
                        f"move it to '{_SECTION_OF.get(actual, actual)}'",
                    )
            valid = self.valid_names(kind)
            raise self.ctx.fail(
                where, f"unknown {kind} type {type_!r}",
                f"{did_you_mean(type_, valid)}valid {kind} types: {listing(valid)}",
            )
        plugin = registry.get(type_)
        actual = getattr(plugin, "kind", None)
        if actual != kind:
            if actual in _SECTION_OF:
                raise self.ctx.fail(
                    where, f"{type_!r} is {article(actual)} term, not {article(kind)}",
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
            schema = check_plugin_schema(type_, getattr(plugin, "params_schema", default))
            self.checked[id(plugin)] = schema
        params = {k: v for k, v in raw.items() if k not in ("type", "name")}
        params = UnitConverter(schema, self.ctx, self.targets, keep_refs=True).convert(
            params, schema, path)
        # Validate the SI view (targets replaced by their values) so plugin schemas can
        # state bounds and types in SI numbers.
        si = UnitConverter(schema, self.ctx, self.targets, keep_refs=False).convert(
            {k: v for k, v in raw.items() if k not in ("type", "name")}, schema, path)
        validate(si, schema, self.ctx, schema_name="", prefix=path)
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
                expand_joints(joints, self.robot, self.urdf, self.ctx, (*path, "joints")))
        limits = params.get("limits")
        if isinstance(limits, dict):
            movable = self.urdf.movable
            for joint in limits:
                if joint not in movable:
                    problem, fix = joint_problem(joint, self.urdf)
                    raise self.ctx.fail((*path, "limits", joint), problem, fix)
        for key in ("frame", "relative_to"):
            frame = params.get(key)
            if isinstance(frame, str) and frame not in self.urdf.frames:
                added = " or a frame of the robot file" if self.urdf.added else ""
                raise self.ctx.fail(
                    (*path, key), f"unknown frame {frame!r}",
                    f"{did_you_mean(frame, self.urdf.frames)}use a URDF link name{added}",
                )
