"""motionspec: certified-safe motion planning and fast re-planning for humanoid robots.

Pipeline: spec -> robot -> trajectory -> dynamics -> constraints -> backends -> plan.
"""

from __future__ import annotations

__version__ = "0.1.0"

from motionspec.errors import (
    AtlasUnreachable,
    CacheWarning,
    CertificateContradicted,
    MotionspecError,
    NotCertifiedError,
    PackagedFileError,
    RobotError,
    SchemaMissingError,
    SolveError,
    SpecError,
    TargetUnreachable,
    TransferError,
    UncertifiedPlanError,
    UnreachableError,
)

# The public API, imported on first use (PEP 562): ``import motionspec`` and the CLI's
# start stay light, since most of these pull in CasADi and pinocchio. No public function
# shares its name with a module (``motionspec.plan`` is the function of
# ``motionspec.planning``): importing a submodule binds its name on the package, which
# would replace the function by the module.
_API = {
    "load_task": "motionspec.spec",
    "load_robot": "motionspec.spec",
    "compile_task": "motionspec.sip.problem",
    "Problem": "motionspec.sip.problem",
    "plan": "motionspec.planning",
    "PlanResult": "motionspec.planning",
    "certify": "motionspec.certification",
    "Certificate": "motionspec.certification",
    "inflate": "motionspec.inflation",
    "inflate_spec": "motionspec.inflation",
    "FeasibleBox": "motionspec.inflation",
    "Replanner": "motionspec.replan",
    "recheck_box": "motionspec.recheck",
    "verify": "motionspec.verification",
    "Motion": "motionspec.motion",
    "margins": "motionspec.evaluate",
    "read_json": "motionspec.result",
    "write_json": "motionspec.result",
    "plan_document": "motionspec.result",
    "box_document": "motionspec.result",
    "replan_document": "motionspec.result",
    "Registry": "motionspec.registry",
    "TermRegistries": "motionspec.registry",
    "bundled_tasks": "motionspec.bundled",
}


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'motionspec' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)


__all__ = [
    "AtlasUnreachable",
    "CacheWarning",
    "CertificateContradicted",
    "MotionspecError",
    "NotCertifiedError",
    "PackagedFileError",
    "RobotError",
    "SchemaMissingError",
    "SolveError",
    "SpecError",
    "TargetUnreachable",
    "TransferError",
    "UncertifiedPlanError",
    "UnreachableError",
    "__version__",
    *_API,
]
