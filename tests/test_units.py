"""Quantities: "<number> <unit>" strings and plain SI numbers -> SI floats, or a SpecError."""

from __future__ import annotations

import math

import pytest

from motionspec.errors import SpecError
from motionspec.spec.units import (
    KINDS,
    UNITS,
    is_quantity_text,
    parse_quantity,
    parse_quantity_any,
    unit_kind,
)


@pytest.mark.parametrize(
    ("value", "kind", "expected"),
    [
        (0.5, "length", 0.5),
        (2, "length", 2.0),
        ("3 cm", "length", 0.03),
        ("3cm", "length", 0.03),
        ("  -12.5 mm ", "length", -0.0125),
        ("1e2 mm", "length", 0.1),
        ("1 m", "length", 1.0),
        ("180 deg", "angle", math.pi),
        ("0.5 rad", "angle", 0.5),
        (1.0, "angle", 1.0),  # a plain number is radians, never degrees
        ("90 deg/s", "angular_velocity", math.pi / 2),
        ("2 rad/s", "angular_velocity", 2.0),
        ("0.6 m/s", "velocity", 0.6),
        ("60 cm/s", "velocity", 0.6),
        ("600 mm/s", "velocity", 0.6),
        ("2.5 N m", "torque", 2.5),
        ("2.5 N  m", "torque", 2.5),
        ("2.5 N*m", "torque", 2.5),
        ("2.5 Nm", "torque", 2.5),
        ("300 ms", "time", 0.3),
        ("2 s", "time", 2.0),
        ("10 N", "force", 10.0),
        ("1.5 kg", "mass", 1.5),
        (0.25, "dimensionless", 0.25),
        (".5 m", "length", 0.5),
        ("+4 s", "time", 4.0),
    ],
)
def test_parse_quantity(value: object, kind: str, expected: float) -> None:
    result = parse_quantity(value, kind)
    assert isinstance(result, float)
    assert result == pytest.approx(expected, rel=1e-15, abs=0)


@pytest.mark.parametrize(
    ("value", "kind", "problem", "fix"),
    [
        ("3 kg", "length", "'kg' is a mass unit, but a length is expected", "m, cm, mm"),
        ("30 deg", "length", "angle unit", "m, cm, mm"),
        ("3 m", "angle", "length unit", "rad, deg"),
        ("1 deg", "angular_velocity", "angle unit", "rad/s, deg/s"),
        ("2 furlong", "length", "unknown unit 'furlong'", "m, cm, mm"),
        ("2 cms", "length", "unknown unit 'cms'", "did you mean 'cm'?"),
        ("3", "length", "has no unit", "unquoted"),
        ("3 m", "dimensionless", "takes no unit", "plain number"),
        ("three cm", "length", "is not a quantity", "'<number> <unit>'"),
        ("", "length", "is not a quantity", "e.g. '3 m'"),
        (True, "length", "got a boolean", "e.g. '3 m'"),
        (None, "time", "got null", "e.g. '3 s'"),
        ([1, 2], "time", "got a list", "e.g. '3 s'"),
        (float("nan"), "length", "not a finite number", "finite"),
        (float("inf"), "length", "not a finite number", "finite"),
        (-float("inf"), "torque", "not a finite number", "finite"),
        (10**400, "length", "not a finite number", "finite"),
        ("nan", "length", "not a finite number", "finite"),
        (".nan", "length", "not a finite number", "finite"),
        ("NaN m", "length", "not a finite number", "finite"),
        ("inf", "time", "not a finite number", "finite"),
        ("-inf s", "time", "not a finite number", "finite"),
        ("-.inf", "time", "not a finite number", "finite"),
        ("Infinity rad", "angle", "not a finite number", "finite"),
        ("1e999 m", "length", "not a finite number", "finite"),
        ("1_000 m", "length", "unknown unit", "m, cm, mm"),
    ],
)
def test_parse_quantity_errors(value: object, kind: str, problem: str, fix: str) -> None:
    with pytest.raises(SpecError) as info:
        parse_quantity(value, kind, "task.yaml:3: duration.min")
    error = info.value
    assert problem in error.problem
    assert fix in error.fix
    assert str(error).startswith("task.yaml:3: duration.min: ")
    assert "\n" not in str(error)
    assert error.exit_code == 2


def test_unknown_kind_is_a_programming_error() -> None:
    with pytest.raises(ValueError, match="unknown quantity kind"):
        parse_quantity(1.0, "lenght")


def test_every_kind_has_its_si_unit_with_factor_one() -> None:
    for kind in KINDS:
        if UNITS[kind]:
            assert next(iter(UNITS[kind].values())) == 1.0
            for unit in UNITS[kind]:
                assert unit_kind(unit) == kind


def test_parse_quantity_any() -> None:
    assert parse_quantity_any(0.03) == (0.03, None)
    assert parse_quantity_any("3 cm") == (pytest.approx(0.03), "length")
    assert parse_quantity_any("0.6 m/s") == (pytest.approx(0.6), "velocity")
    assert parse_quantity_any("90 deg") == (pytest.approx(math.pi / 2), "angle")
    with pytest.raises(SpecError, match="unknown unit 'parsec'"):
        parse_quantity_any("3 parsec")
    with pytest.raises(SpecError, match="not a finite number"):
        parse_quantity_any("nan")
    with pytest.raises(SpecError, match="not a finite number"):
        parse_quantity_any(float("nan"))


@pytest.mark.parametrize(
    ("text", "expected"),
    [("3 cm", True), ("-0.5", True), (".5 m", True), ("ball.x", False), ("x", False),
     ("nan", True), ("-inf m", True), ("infield", False)],
)
def test_is_quantity_text(text: str, expected: bool) -> None:
    assert is_quantity_text(text) is expected
