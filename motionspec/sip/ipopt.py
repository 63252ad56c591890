"""IPOPT through CasADi: builds the solver, compiles its functions to C, maps its statuses.

Function evaluation is ~90% of an interpreted solve (mostly the exact Hessian), so the NLP's
functions are generated as C, compiled with the system compiler and cached on disk under a
hash of the generated source: a second run of the same task loads the shared object and
skips both code generation cost and compilation. Without a compiler the interpreted
functions are used (same answers, slower).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from motionspec.errors import SolveError
from motionspec.sip.nlp import Nlp
from motionspec.spec.model import SolverSpec

# IPOPT's return statuses -> motionspec's words; anything else is a failure.
STATUS = {
    "Solve_Succeeded": "optimal",
    "Solved_To_Acceptable_Level": "acceptable",
    "Infeasible_Problem_Detected": "infeasible",
    "Maximum_Iterations_Exceeded": "iteration_limit",
    "Maximum_CpuTime_Exceeded": "time_limit",
    "Restoration_Failed": "restoration_failed",
    "Search_Direction_Becomes_Too_Small": "step_too_small",
    "Invalid_Number_Detected": "invalid_number",
}
SUCCESS = {"optimal", "acceptable"}


def cache_dir() -> Path:
    """Where compiled NLPs are kept: ``$MOTIONSPEC_CACHE`` or the XDG cache folder."""
    env = os.environ.get("MOTIONSPEC_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motionspec"


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _compile(solver: ca.Function, name: str) -> tuple[Path | None, bool]:
    """C code of the solver's functions, compiled into the cache; (library, was cached)."""
    compiler = _compiler()
    if compiler is None:
        return None, False
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)  # generate_dependencies writes into the working directory
        try:
            solver.generate_dependencies(f"{name}.c")
        finally:
            os.chdir(cwd)
        source = Path(tmp) / f"{name}.c"
        digest = hashlib.sha256(source.read_bytes()).hexdigest()[:24]
        folder = cache_dir()
        library = folder / f"{name}_{digest}.so"
        if library.exists():
            return library, True
        folder.mkdir(parents=True, exist_ok=True)
        partial = Path(tmp) / library.name
        cmd = [compiler, "-O1", "-fPIC", "-shared", str(source), "-o", str(partial), "-lm"]
        result = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if result.returncode != 0:
            return None, False
        # A rename is atomic: another process never sees half a library.
        shutil.move(str(partial), str(library.with_suffix(".tmp")))
        os.replace(library.with_suffix(".tmp"), library)
        return library, False


@dataclass
class SolveStats:
    """What the solver reports: motionspec status, IPOPT's own, iterations, times (s)."""

    status: str
    ipopt_status: str
    iterations: int
    build_time: float
    solve_time: float
    compiled: bool
    cached: bool


@dataclass
class IpoptSolver:
    """An IPOPT solver for one NLP, built once and called many times."""

    nlp: Nlp
    solver: ca.Function
    build_time: float
    compiled: bool
    cached: bool

    @staticmethod
    def build(nlp: Nlp, settings: SolverSpec, name: str = "motionspec_nlp") -> IpoptSolver:
        """Create the solver; compile it to C when ``settings.compile`` allows."""
        start = time.perf_counter()
        ipopt = {
            "max_iter": settings.max_iter,
            "tol": settings.tol,
            "print_level": settings.print_level,
            "sb": "yes",
            "mu_strategy": "adaptive",
            **settings.options,
        }
        opts = {"ipopt": ipopt, "print_time": False}
        opts_full = {**opts, "jac_g": nlp.jac_g, "hess_lag": nlp.hess_lag}
        solver = ca.nlpsol("solver", "ipopt", nlp.as_dict(), opts_full)
        compiled = cached = False
        if settings.compile in ("auto", "always"):
            library, cached = _compile(solver, name)
            if library is not None:
                solver = ca.nlpsol("solver", "ipopt", str(library), opts)
                compiled = True
            elif settings.compile == "always":
                raise SolveError("solver.compile is 'always' but no C compiler worked; "
                                 "install gcc or set solver.compile: auto")
        return IpoptSolver(nlp, solver, time.perf_counter() - start, compiled, cached)

    def solve(self, x0: np.ndarray, p: np.ndarray, lbg: np.ndarray | None = None,
              ubg: np.ndarray | None = None) -> tuple[np.ndarray, float, SolveStats]:
        """Solve from ``x0`` with targets ``p``; returns (X, cost, stats)."""
        start = time.perf_counter()
        out = self.solver(
            x0=x0, p=p, lbx=self.nlp.lbx, ubx=self.nlp.ubx,
            lbg=self.nlp.lbg if lbg is None else lbg, ubg=self.nlp.ubg if ubg is None else ubg,
        )
        elapsed = time.perf_counter() - start
        stats = self.solver.stats()
        raw = stats.get("return_status", "unknown")
        status = STATUS.get(raw, "failed")
        return (
            np.asarray(out["x"]).ravel(),
            float(out["f"]),
            SolveStats(status, raw, int(stats.get("iter_count", -1)), self.build_time, elapsed,
                       self.compiled, self.cached),
        )
