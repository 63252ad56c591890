"""Option values parsed from the command line: targets (``--set``, ``--range``), box
parameters (``--parameters``) and comma-separated names."""

from __future__ import annotations

import re
from typing import Any

from motionspec.errors import SpecError


def _box_parameters(text: str) -> list[dict[str, Any]] | dict[str, Any]:
    """``--parameters``: ``auto:K``, or comma-separated ``NAME[i]`` (a planned joint or a
    robot group, coefficient i) and ``T`` items -> the task file's ``inflate.parameters``."""

    text = text.strip()
    auto = re.fullmatch(r"auto\s*:\s*(\d+)", text)
    if auto:
        return {"auto": int(auto.group(1))}
    items: list[dict[str, Any]] = []
    for part in (p.strip() for p in text.split(",")):
        if part == "T":
            items.append({"duration": True})
            continue
        item = re.fullmatch(r"([A-Za-z_][\w.-]*)\[(\d+)\]", part)
        if item is None:
            raise SpecError("--parameters", f"{part!r} is not NAME[i], T or auto:K",
                            "e.g. --parameters auto:8, or --parameters "
                            "L_LFE_L_KN_joint[2],L_LAA_L_LFE_joint[2],T")
        items.append({"joints": [item.group(1)], "index": int(item.group(2))})
    return items


_PLAIN_NUMBER = r"\s*[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?\s*"


def _target_value(name: str, text: str, kinds: dict[str, str], flag: str = "--set") -> float:
    """A target's new value from the command line: SI, or with a unit of the target's kind."""

    from motionspec.spec import parse_quantity, parse_quantity_any

    where = f"{flag} {name}"
    if re.fullmatch(_PLAIN_NUMBER, text):
        # parse_quantity refuses a unit-less *string* (a YAML "3" is a typo for 3 cm);
        # on the command line a bare number is SI, as the help says.
        return parse_quantity(float(text), kinds.get(name, "length"), where)
    if name in kinds:
        return parse_quantity(text, kinds[name], where)
    return parse_quantity_any(text, where)[0]


def _parse_sets(items: list[str], kinds: dict[str, str],
                valid: dict[str, float]) -> dict[str, float]:
    """``--set NAME=VALUE`` options -> {name: SI value}; names (of ``valid``, the task's
    targets) checked before values."""
    out: dict[str, float] = {}
    for item in items:
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or not name or not text.strip():
            raise SpecError("--set", f"{item!r} is not NAME=VALUE",
                            "e.g. --set ball.x=1.5cm or --set ball.x=0.015")
        if name not in valid:
            raise SpecError("--set", f"unknown target {name!r}",
                            f"valid targets: {', '.join(sorted(valid))}")
        if name in out:
            raise SpecError("--set", f"{name} is set twice", "set each target once")
        out[name] = _target_value(name, text.strip(), kinds)
    return out


def _names(csv_names: str | None) -> list[str] | None:
    return [n.strip() for n in csv_names.split(",") if n.strip()] if csv_names else None


def _parse_range(item: str, kinds: dict[str, str], valid: dict[str, float]):
    """``--range NAME=LO..HI`` -> :class:`motionspec.atlas.TargetRange` (SI), names first."""
    import math

    from motionspec.atlas import TargetRange

    name, eq, text = item.partition("=")
    name = name.strip()
    lo_text, dots, hi_text = text.partition("..")
    if not eq or not name or not dots or not lo_text.strip() or not hi_text.strip():
        raise SpecError("--range", f"{item!r} is not NAME=LO..HI",
                        "e.g. --range ball.x=-1cm..1.7cm")
    if name not in valid:
        raise SpecError("--range", f"unknown target {name!r}",
                        f"valid targets: {', '.join(sorted(valid))}")
    lo, hi = (_target_value(name, t.strip(), kinds, "--range") for t in (lo_text, hi_text))
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SpecError(f"--range {name}", "the bounds must be finite", "e.g. 1cm..2cm")
    if lo > hi:
        raise SpecError(f"--range {name}", f"LO {lo:g} is above HI {hi:g}",
                        "write LO..HI with LO <= HI")
    return TargetRange(name, lo, hi)
