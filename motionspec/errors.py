"""The exceptions motionspec raises; the CLI turns each into a one-line message and an exit code."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = [
    "AtlasUnreachable",
    "CacheWarning",
    "CertificateContradicted",
    "MotionspecError",
    "NotCertifiedError",
    "Origin",
    "PackagedFileError",
    "RobotError",
    "SchemaMissingError",
    "SolveError",
    "SpecError",
    "TargetUnreachable",
    "TransferError",
    "UncertifiedPlanError",
    "UnreachableError",
]


class MotionspecError(Exception):
    """Root of every error motionspec raises on purpose."""

    exit_code = 1


@dataclass
class Origin:
    """Where a value came from: a file, a line (1-based, if known) and a key path."""

    file: str
    line: int | None = None
    path: str = ""

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        return f"{where}: {self.path}" if self.path else where


class SpecError(MotionspecError):
    """Bad input: a task, robot or result file that cannot be used as written (exit code 2).

    The message is one line: ``file:line: field: problem; fix``.
    """

    exit_code = 2

    def __init__(self, origin: Origin | str, problem: str, fix: str = "") -> None:
        self.origin = origin
        self.problem = problem
        self.fix = fix
        text = f"{origin}: {problem}"
        if fix:
            text += f"; {fix}"
        super().__init__(text)


class RobotError(SpecError):
    """A robot file or URDF that cannot be turned into a model (unknown joint, frame, ...)."""


class NotCertifiedError(SpecError):
    """An input that is, or claims to be, safe but is not proven so by a re-check (exit 2):
    an uncertified plan given to inflate, a box file whose certificate does not replay."""


class CertificateContradicted(MotionspecError):
    """A value evaluated at a point of a proven piece lies above the bound proven for that
    piece: the enclosure is wrong, and no certificate resting on it is given (exit code 1)."""


class SolveError(MotionspecError):
    """The optimiser did not find an acceptable solution (exit code 1)."""


class TransferError(MotionspecError):
    """MuJoCo's inverse dynamics do not reproduce the plan's: the model did not transfer
    (``motionspec simulate``, exit code 1)."""

    exit_code = 1


class UnreachableError(MotionspecError):
    """Replanning targets outside what the certified box can reach (exit code 3)."""

    exit_code = 3


class UncertifiedPlanError(SolveError):
    """The semi-infinite method's budget ended before a certificate (exit code 1): no
    result claiming safety is written. ``result`` is the last, uncertified, plan
    (a :class:`motionspec.planning.PlanResult`)."""

    def __init__(self, message: str, result: Any) -> None:
        super().__init__(message)
        self.result = result


class TargetUnreachable(UnreachableError):
    """Targets the certified box cannot reach (exit code 3); ``closest`` may say what can
    (a :class:`motionspec.replan.Closest`)."""

    def __init__(self, message: str, requested: dict[str, float],
                 closest: Any | None) -> None:
        super().__init__(message)
        self.requested = requested
        self.closest = closest


class AtlasUnreachable(UnreachableError):
    """No box of the atlas re-plans the targets (exit code 3); ``nearest`` is the nearest
    covered grid target, if any."""

    def __init__(self, message: str, nearest: dict[str, float] | None) -> None:
        super().__init__(message)
        self.nearest = nearest


class SchemaMissingError(MotionspecError):
    """A schema file the package needs is not installed (a packaging problem, not bad input)."""


class PackagedFileError(LookupError):
    """A packaged file that cannot be found: what is wrong and how to fix it."""

    def __init__(self, problem: str, fix: str) -> None:
        super().__init__(f"{problem}; {fix}")
        self.problem = problem
        self.fix = fix


class CacheWarning(UserWarning):
    """The cache cannot be used; the work is done again (slower, the same results)."""
