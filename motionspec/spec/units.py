"""Quantities in spec files: a plain number (already SI) or a string ``"<number> <unit>"``.

Each field that holds a quantity has a *kind* (``length``, ``angle``, ...); a unit of another
kind is an error rather than a silent conversion, and a plain number is always taken as SI,
so an angle is in degrees only where the file says ``deg``. NaN and infinity are refused in
every spelling, because one non-finite bound would poison an optimisation without any error.
"""

from __future__ import annotations

import difflib
import math
import re
from typing import Any

from motionspec.errors import Origin, SpecError

__all__ = [
    "KINDS",
    "UNITS",
    "format_units",
    "is_quantity_text",
    "parse_quantity",
    "parse_quantity_any",
    "si_unit",
    "unit_kind",
]

#: kind -> {unit spelling -> factor to SI}. Spellings are matched after collapsing spaces.
UNITS: dict[str, dict[str, float]] = {
    "length": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "angle": {"rad": 1.0, "deg": math.pi / 180.0},
    "angular_velocity": {"rad/s": 1.0, "deg/s": math.pi / 180.0},
    "velocity": {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3},
    "torque": {"N m": 1.0, "N*m": 1.0, "Nm": 1.0},
    "time": {"s": 1.0, "ms": 1e-3},
    "force": {"N": 1.0},
    "mass": {"kg": 1.0},
    "dimensionless": {},
}

#: Every quantity kind, in a stable order (for messages).
KINDS: tuple[str, ...] = tuple(UNITS)

# The number part is deliberately narrower than float(): float() accepts "nan", "inf",
# "infinity" and "1_000", none of which a spec file should mean.
_NUMBER = r"[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
_QUANTITY_RE = re.compile(rf"^\s*(?P<num>{_NUMBER})\s*(?P<unit>.*?)\s*$")
_NONFINITE_RE = re.compile(r"^\s*[-+]?\.?(?:nan|inf|infinity)\b", re.IGNORECASE)
_SI_UNIT = {kind: next(iter(units)) for kind, units in UNITS.items() if units}


def format_units(kind: str) -> str:
    """The allowed spellings for ``kind``, comma separated (for messages)."""
    units = UNITS.get(kind, {})
    return ", ".join(units) if units else "none (a plain number)"


def si_unit(kind: str | None) -> str:
    """The SI unit of a quantity of ``kind`` as printed after its value ("" for none)."""
    units = UNITS.get(kind or "", {})
    return next(iter(units), "")


def unit_kind(unit: str) -> str | None:
    """The kind a unit spelling belongs to, or None if it is not a known unit."""
    unit = " ".join(unit.split())
    for kind, units in UNITS.items():
        if unit in units:
            return kind
    return None


def is_quantity_text(text: str) -> bool:
    """True if ``text`` starts like a number (so it is meant as a quantity, not a name)."""
    return bool(re.match(r"^\s*[-+]?\.?[0-9]", text)) or bool(_NONFINITE_RE.match(text))


def _a(kind: str) -> str:
    """'length' -> 'a length', 'angular_velocity' -> 'an angular velocity'."""
    words = kind.replace("_", " ")
    return f"an {words}" if words[:1] in "aeiou" else f"a {words}"


def _nonfinite(origin: Origin | str, value: Any) -> SpecError:
    return SpecError(origin, f"{value!r} is not a finite number", "write a finite number")


def _number(value: Any, origin: Origin | str) -> float | None:
    """``value`` as a finite float if it is a plain number, None if it is something else."""
    # bool is an int subclass: `true` must not read as 1.0.
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:  # an int too big for a float
        raise _nonfinite(origin, value) from None
    if not math.isfinite(number):
        raise _nonfinite(origin, value)
    return number


def _split(text: str, origin: Origin | str, example: str) -> tuple[float, str]:
    """``"3 cm"`` -> ``(3.0, "cm")`` with the unit's spaces collapsed; errors otherwise."""
    if _NONFINITE_RE.match(text):
        raise _nonfinite(origin, text)
    match = _QUANTITY_RE.match(text)
    if match is None:
        raise SpecError(
            origin,
            f"{text!r} is not a quantity",
            f"write a number (SI) or '<number> <unit>', e.g. {example!r}",
        )
    number = float(match["num"])
    if not math.isfinite(number):  # "1e999"
        raise _nonfinite(origin, text)
    return number, " ".join(match["unit"].split())


def parse_quantity(value: Any, kind: str, origin: Origin | str = "value") -> float:
    """``value`` (a number in SI, or ``"<number> <unit>"``) of ``kind``, as an SI float.

    Raises :class:`SpecError` (located at ``origin``) for a unit of another kind, an unknown
    unit, a missing unit on a string, NaN or infinity, and anything that is not a quantity.
    """
    if kind not in UNITS:
        raise ValueError(f"unknown quantity kind {kind!r}; valid: {', '.join(KINDS)}")
    number = _number(value, origin)
    if number is not None:
        return number
    units = UNITS[kind]
    example = f"3 {next(iter(units))}" if units else "3"
    if not isinstance(value, str):
        what = (
            "a boolean" if isinstance(value, bool)
            else "null" if value is None
            else "a list" if isinstance(value, list)
            else "a mapping" if isinstance(value, dict)
            else f"a {type(value).__name__}"
        )
        fix = f"write a number (SI) or '<number> <unit>', e.g. {example!r}"
        if not units:
            fix = "write a plain number"
        raise SpecError(origin, f"expected {_a(kind)}, got {what}", fix)
    number, unit = _split(value, origin, example)
    if not units:
        raise SpecError(
            origin, f"{value!r}: {_a(kind)} value takes no unit", "write a plain number"
        )
    if not unit:
        raise SpecError(
            origin,
            f"{value!r} has no unit",
            f"write it unquoted as a number in {_SI_UNIT[kind]}, or add a unit: "
            f"{format_units(kind)}",
        )
    factor = units.get(unit)
    if factor is None:
        other = unit_kind(unit)
        if other is not None:
            problem = f"{unit!r} is {_a(other)} unit, but {_a(kind)} is expected"
        else:
            problem = f"unknown unit {unit!r} for {_a(kind)}"
        close = difflib.get_close_matches(unit, list(units), n=1)
        hint = f"did you mean {close[0]!r}? " if close and other is None else ""
        raise SpecError(origin, problem, f"{hint}use one of: {format_units(kind)}")
    return number * factor


def parse_quantity_any(value: Any, origin: Origin | str = "value") -> tuple[float, str | None]:
    """A quantity whose kind is not known yet (a task target): ``(SI value, kind or None)``.

    A plain number has no kind (it fits wherever it is used); a string's kind is its unit's.
    """
    number = _number(value, origin)
    if number is not None:
        return number, None
    if not isinstance(value, str):
        raise SpecError(
            origin,
            f"expected a number or '<number> <unit>', got a {type(value).__name__}",
            "write e.g. 0.03 or '3 cm'",
        )
    number, unit = _split(value, origin, "3 cm")
    if not unit:
        raise SpecError(origin, f"{value!r} has no unit", "write it unquoted, or add a unit")
    kind = unit_kind(unit)
    if kind is None:
        every = ", ".join(u for units in UNITS.values() for u in units)
        raise SpecError(origin, f"unknown unit {unit!r}", f"use one of: {every}")
    return number * UNITS[kind][unit], kind
