"""motionspec: certified-safe motion planning and fast re-planning for humanoid robots.

Pipeline: spec -> robot -> trajectory -> dynamics -> constraints -> backends -> plan.
"""

from __future__ import annotations

__version__ = "0.1.0"

from motionspec.errors import (
    MotionspecError,
    RobotError,
    SolveError,
    SpecError,
    UnreachableError,
)

__all__ = [
    "MotionspecError",
    "RobotError",
    "SolveError",
    "SpecError",
    "UnreachableError",
    "__version__",
]
