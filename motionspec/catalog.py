"""What every registered term takes: its keys, units, defaults, read from its own schema.

The schema that validates a term's keys in a task file (``params_schema``, with the keys
every inequality takes) is the only source, so the listing cannot drift from what the
loader accepts. Built-ins and installed plugins are listed alike, from the registries.
"""

from __future__ import annotations

import inspect
import json
from dataclasses import dataclass
from typing import Any

from motionspec import registry
from motionspec.errors import SpecError
from motionspec.spec.units import UNITS


@dataclass(frozen=True)
class KeyDoc:
    """One key of a term: JSON type(s), unit of its quantities, default and description."""

    name: str
    type: str
    unit: str | None
    required: bool
    default: Any
    description: str


@dataclass(frozen=True)
class TermDoc:
    """A registered term: its type name, kind, family and unit of its values, summary, keys."""

    name: str
    kind: str
    family: str | None
    unit: str | None
    summary: str
    source: str
    keys: tuple[KeyDoc, ...]


def _type_of(schema: dict[str, Any]) -> str:
    if "enum" in schema:
        return " | ".join(repr(v) for v in schema["enum"])
    kind = schema.get("type")
    if kind == "array":
        items = schema.get("items", {})
        size = schema.get("minItems"), schema.get("maxItems")
        of = _type_of(items) if isinstance(items, dict) else "any"
        return f"[{of}] x {size[0]}" if size[0] is not None and size[0] == size[1] \
            else f"list of {of}"
    if kind == "object":
        props = schema.get("properties")
        return "{" + ", ".join(props) + "}" if props else "mapping"
    if isinstance(kind, list):
        return " | ".join(kind)
    return str(kind or "any")


def _unit_of(schema: dict[str, Any]) -> str | None:
    """The unit kind of a key's quantities (``x-unit``) and its first spellings (SI first: a
    bare number is SI), looking into arrays and objects."""
    if "x-unit" in schema:
        kind = str(schema["x-unit"])
        spellings = list(UNITS.get(kind, ()))
        return f"{kind} ({', '.join(spellings[:3])})" if spellings else kind
    for inner in (schema.get("items"), schema.get("additionalProperties"),
                  *(schema.get("properties") or {}).values()):
        if isinstance(inner, dict) and (unit := _unit_of(inner)):
            return unit
    return None


def describe(cls: Any, name: str) -> TermDoc:
    """The :class:`TermDoc` of a term class registered as ``name``."""
    schema = getattr(cls, "params_schema", {}) or {}
    required = set(schema.get("required", ()))
    keys = tuple(
        KeyDoc(key, _type_of(sub), _unit_of(sub), key in required, sub.get("default"),
               " ".join(str(sub.get("description", "")).split()))
        for key, sub in (schema.get("properties") or {}).items())
    doc = inspect.getdoc(cls) or ""
    return TermDoc(name, str(getattr(cls, "kind", "?")), getattr(cls, "family", None),
                   getattr(cls, "unit", None),
                   " ".join(doc.split("\n\n")[0].split()).replace("``", "`"),
                   f"{cls.__module__}.{cls.__qualname__}", keys)


def catalog(registries: registry.TermRegistries | None = None,
            name: str | None = None, builtin: bool = False) -> list[TermDoc]:
    """Every registered constraint and cost term (or only ``name``; with ``builtin`` only
    motionspec's own), sorted by kind and name.

    Raises :class:`SpecError` (bad input) listing the valid names when ``name`` is not
    registered.
    """
    registries = registries or registry.TermRegistries.installed()
    found = [describe(reg.get(n), n) for reg in (registries.constraints, registries.costs)
             for n in reg.names() if name is None or n == name]
    if name is not None and not found:
        valid = ", ".join(sorted({*registries.constraints.names(), *registries.costs.names()}))
        raise SpecError("terms", f"unknown term {name!r}", f"valid: {valid}")
    if builtin:
        found = [d for d in found if d.source.startswith("motionspec.")]
    order = {"cost": 0, "equality": 1, "inequality": 2}
    return sorted(found, key=lambda t: (order.get(t.kind, 3), t.name))


def markdown(docs: list[TermDoc]) -> str:
    """The term reference as Markdown (``docs/terms.md`` is this, for the built-in terms)."""
    out = ["# Term reference", "",
           "Every built-in term with its keys, generated from the schemas that validate them "
           "(`motionspec terms NAME` prints the same for any installed term). Quantities take a "
           "bare number in SI units or a string with a unit of the kind shown.", ""]
    for doc in docs:
        what = doc.kind + (f", family `{doc.family}`, values in {doc.unit}" if doc.family
                           else "")
        out += [f"## `{doc.name}` ({what})", "", doc.summary, "",
                "| key | type | unit | default | description |", "|---|---|---|---|---|"]
        for key in doc.keys:
            default = "required" if key.required else (
                "" if key.default is None else f"`{json.dumps(key.default)}`")
            cells = (f"`{key.name}`", key.type, key.unit or "", default, key.description)
            out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        out.append("")
    return "\n".join(out)
