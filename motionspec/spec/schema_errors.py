"""JSON Schema validation of spec files, its errors as one-line ``problem; fix`` messages.

:func:`validate` raises the most relevant error and carries every error found on
``.errors``; :func:`rephrase_schema_error` is also what the result, atlas and ``show``
files use to word their own schema errors.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from jsonschema import Draft202012Validator
from jsonschema.exceptions import SchemaError, ValidationError, best_match, relevance

from motionspec.errors import MotionspecError, SpecError
from motionspec.spec.messages import FileContext, did_you_mean, short, type_name
from motionspec.spec.yaml_io import KeyPath

__all__ = ["check_plugin_schema", "rephrase_schema_error", "validate"]

_JSON_TYPES = {
    "number": "a number", "integer": "an integer", "string": "a string", "array": "a list",
    "object": "a mapping", "boolean": "true or false", "null": "null",
}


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
        fix = f"{did_you_mean(key, allowed)}allowed keys: {', '.join(allowed)}"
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
        fix = f"{did_you_mean(str(instance), [str(o) for o in options])}use one of: {listed}"
        return path, f"{short(instance)} is not allowed", fix
    if kind == "type":
        expected = [value] if isinstance(value, str) else list(value)
        if "integer" in expected and "number" in expected:
            expected.remove("integer")
        words = " or ".join(_JSON_TYPES.get(t, t) for t in expected)
        problem = f"expected {words}, got {type_name(instance)} ({short(instance, 24)})"
        return path, problem, f"write {words}" + (f": {hint}" if hint else "")
    bounds = {
        "minimum": (">=", "below the minimum"), "exclusiveMinimum": (">", "not above"),
        "maximum": ("<=", "above the maximum"), "exclusiveMaximum": ("<", "not below"),
    }
    if kind in bounds:
        op, words = bounds[kind]
        return path, f"{short(instance)} is {words} {value}", f"use a value {op} {value}"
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
        return path, f"{short(instance)} is not a valid value here", fix
    if kind == "uniqueItems":
        return path, "has duplicate items", "list each item once"
    message = " ".join(error.message.split())
    if len(message) > 120:
        message = message[:117] + "..."
    return path, message, f"see schemas/{schema_name}.schema.json" if schema_name else "fix it"


def validate(
    instance: Any,
    schema: Mapping[str, Any],
    ctx: FileContext,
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


def check_plugin_schema(name: str, schema: Any) -> Mapping[str, Any]:
    """The plugin's params schema, or a MotionspecError: a broken plugin is not bad input."""
    if not isinstance(schema, Mapping):
        raise MotionspecError(f"plugin {name!r}: params_schema must be a JSON Schema dict")
    try:
        Draft202012Validator.check_schema(schema)
    except SchemaError as exc:
        raise MotionspecError(f"plugin {name!r}: invalid params_schema: {exc.message}") from None
    return schema
