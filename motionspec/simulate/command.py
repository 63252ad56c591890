"""What ``motionspec simulate`` does between parsing and printing: the flags' values
checked (one-line errors, exit 2), the simulation run, the report written (``-o``)."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from motionspec.errors import SpecError
from motionspec.simulate import SimOptions, Simulation, simulate

_NUMBER = r"\s*[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?\s*"


def _number(flag: str, text: str, fix: str) -> float:
    if not re.fullmatch(_NUMBER, text):
        raise SpecError(flag, f"{text!r} is not a number", fix)
    return float(text)


def _time(flag: str, text: str) -> float:
    """A duration: SI seconds, or with a unit (``1 s``, ``250 ms``)."""
    from motionspec.spec import parse_quantity

    if re.fullmatch(_NUMBER, text):
        return float(text)
    return parse_quantity(text, "time", flag)


def parse_options(controller: str, kp: str, kd: str, friction: str, hold: str, settle: str,
                  dt: str, samples: str) -> tuple[SimOptions, int]:
    """The simulation options from the flags' text; bad values are one-line SpecErrors."""
    n = _number("--samples", samples, "give a whole number of motions, >= 0")
    if n != int(n) or n < 0:
        raise SpecError("--samples", f"{samples} is not a whole number >= 0",
                        "give a whole number of motions, >= 0")
    options = SimOptions(
        controller=controller.strip(),
        kp=_number("--kp", kp, "give the stiffness in N m/rad, >= 0"),
        kd=_number("--kd", kd, "give the damping in N m s/rad, >= 0"),
        friction=_number("--friction", friction, "give a friction coefficient > 0"),
        hold=_time("--hold", hold), settle=_time("--settle", settle), dt=_time("--dt", dt))
    return options, int(n)


def run_command(result: Path, options: SimOptions, robot: Path | None, samples: int,
                output: Path | None, say: Callable[[str], None] | None
                ) -> tuple[Simulation, list[Any]]:
    """Simulate, write the report when asked, and return what the terminal shows."""
    from motionspec.result import atomic_write_text
    from motionspec.simulate.report import document, summary, tables, to_json

    sim = simulate(result, options, robot, samples, say=say)
    text: list[Any] = [*tables(sim), *summary(sim)]
    if output is not None:
        atomic_write_text(output, to_json(document(sim)), "simulation report")
        text.append(f"wrote {output}")
    return sim, text
