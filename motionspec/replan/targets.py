"""The target vector of a re-planning request: names checked, values finite."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from motionspec.errors import SpecError


def target_vector(defaults: Mapping[str, float], names: Sequence[str],
                  targets: Mapping[str, float] | None = None) -> np.ndarray:
    """The full target vector (``names`` order): ``defaults`` (the box's plan's), with
    ``targets`` changed; unknown names are a :class:`SpecError` listing the valid ones."""
    values = dict(defaults)
    for name, value in (targets or {}).items():
        if name not in values:
            raise SpecError("--set", f"unknown target {name!r}",
                            f"valid targets: {', '.join(sorted(values)) or 'none'}")
        value = float(value)
        if not math.isfinite(value):
            raise SpecError("--set", f"{name}: {value!r} is not a finite number",
                            "give a finite value")
        values[name] = value
    return np.array([values[n] for n in names], dtype=float)
