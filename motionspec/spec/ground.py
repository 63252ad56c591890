"""A task's ``ground:`` section: its :class:`GroundSpec` and the terms it adds.

Unless a task says ``ground: none``, every foot but the support gets a ``floor`` term and
the support sole a ``contact_wrench`` term; the task's own terms of those types win.
"""

from __future__ import annotations

import copy
import importlib
from collections.abc import Mapping, Sequence
from typing import Any

from motionspec.spec.model import GroundSpec, TermSpec
from motionspec.spec.terms import TermBuilder
from motionspec.spec.yaml_io import KeyPath

__all__ = ["ground_spec", "ground_terms"]

#: The terms ``ground:`` adds, motionspec's own whatever the registry: type -> class.
_GROUND_TERMS = {"floor": "motionspec.constraints.floor:Floor",
                 "contact_wrench": "motionspec.constraints.contact_wrench:ContactWrench"}


def ground_spec(raw: Any) -> GroundSpec | None:
    """``ground:`` (schema-valid, units converted) -> its spec, None for ``none``."""
    if raw == "none":
        return None
    planes = tuple(dict(p) for p in raw.get("planes", [{}]))
    friction = raw.get("friction")
    return GroundSpec(planes, None if friction is None else float(friction))


def ground_terms(terms: TermBuilder, data: Mapping[str, Any], given: Sequence[TermSpec],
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
