"""The fields of a file that a schema marks as quantities, converted to SI floats.

A schema field annotated ``"x-unit": "<kind>"`` is converted to an SI float (see
:mod:`.units`); an annotation on an object or array applies to the values inside it. A field
that is also ``"x-target": true`` may name a task target instead of giving a value; such a
field keeps the target's *name* (a ``str``, a key of ``TaskSpec.targets``) in
``TermSpec.params`` so later commands can change the target without re-reading the file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from jsonschema import Draft202012Validator

from motionspec.errors import MotionspecError, SpecError
from motionspec.spec.messages import FileContext, article, did_you_mean, listing
from motionspec.spec.units import UNITS, format_units, is_quantity_text, parse_quantity
from motionspec.spec.yaml_io import KeyPath, format_path

__all__ = ["Targets", "UnitConverter"]


@dataclass
class Targets:
    """The task's targets and which quantity kind each turned out to be."""

    values: dict[str, float]
    kinds: dict[str, str | None]
    used: set[str] = field(default_factory=set)


class UnitConverter:
    """Walks an instance with its schema and turns ``x-unit`` fields into SI floats."""

    def __init__(
        self, root: Mapping[str, Any], ctx: FileContext, targets: Targets | None,
        keep_refs: bool,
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
            fix = f"{did_you_mean(name, valid)}valid targets: {listing(valid)}" if valid else (
                "declare it under 'targets:' or give a value such as '3 cm'"
            )
            raise self.ctx.fail(path, f"unknown target {name!r}", fix)
        kind = targets.kinds.get(name)
        if kind is not None and kind != unit:
            raise self.ctx.fail(
                path,
                f"target {name!r} is {article(kind.replace('_', ' '))}, but this field "
                f"needs {article(unit.replace('_', ' '))}",
                f"give the target in {format_units(unit)} or use another target",
            )
        if self.keep_refs:
            targets.kinds[name] = unit
            targets.used.add(name)
            return name
        return targets.values[name]
