"""``motionspec terms``: every term's keys, units and defaults, from the schemas that validate."""

from __future__ import annotations

from typing import ClassVar

import pytest
from typer.testing import CliRunner

from motionspec import registry
from motionspec.catalog import catalog
from motionspec.cli import app
from motionspec.constraints.base import Inequality
from motionspec.errors import SpecError


class Upright(Inequality):
    """Keeps the trunk upright (a test plugin)."""

    type: ClassVar[str] = "trunk_upright"
    family: ClassVar[str] = "posture"
    unit: ClassVar[str] = "rad"
    params_schema: ClassVar[dict] = {
        "type": "object", "required": ["tilt"],
        "properties": {"tilt": {"type": ["number", "string"], "x-unit": "angle",
                                "description": "largest tilt"}},
        "additionalProperties": False,
    }


def test_every_registered_term_is_listed_with_its_schema_keys() -> None:
    constraints = registry.constraints()
    constraints.register(Upright.type, Upright)
    regs = registry.TermRegistries(constraints, registry.costs())
    docs = {d.name: d for d in catalog(regs)}
    assert set(docs) == set(constraints.names()) | set(registry.costs().names())
    for name, doc in docs.items():
        cls = (constraints if name in constraints else registry.costs()).get(name)
        assert {k.name for k in doc.keys} == set(cls.params_schema.get("properties", {}))
    upright = {k.name: k for k in docs["trunk_upright"].keys}
    assert upright["tilt"].required and upright["tilt"].unit.startswith("angle")
    assert {"during", "reserve"} <= set(upright)  # every inequality's own keys


def test_terms_zmp_lists_its_bounds_with_units() -> None:
    result = CliRunner().invoke(app, ["terms", "zmp"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    rows = {line.split("│")[1].strip(): line for line in result.output.splitlines()
            if line.startswith("│") and line.split("│")[1].strip()}
    for key in ("x", "y"):
        assert "length (m, cm, mm)" in rows[key]
    assert "1.0" in rows["min_normal_force"] and "force" in rows["min_normal_force"]


def test_an_unknown_term_is_one_line_exit_2() -> None:
    with pytest.raises(SpecError, match=r"unknown term 'zpm'; valid: .*zmp"):
        catalog(name="zpm")
    result = CliRunner().invoke(app, ["terms", "zpm"])
    assert result.exit_code == 2
    assert len(result.output.strip().splitlines()) == 1


def test_the_term_reference_in_docs_is_current() -> None:
    """docs/terms.md is generated; regenerate it with ``motionspec terms --markdown
    --builtin > docs/terms.md`` when a built-in term's schema changes."""
    from conftest import ROOT

    from motionspec.catalog import markdown

    expected = markdown(catalog(builtin=True)) + "\n"
    assert (ROOT / "docs" / "terms.md").read_text(encoding="utf-8") == expected
