"""The NLP solvers through CasADi: IPOPT for the plan (statuses mapped to motionspec's
words), and the small solvers of re-planning inside a box (sqpmethod + qrqp, a quiet IPOPT).

Every ``nlpsol`` of the package is made here. Raw IPOPT strings stop here; the rest of the
package sees :data:`STATUS` values.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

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


@contextmanager
def interrupts_seen() -> Iterator[list[int]]:
    """Record SIGINTs delivered while the block runs, then hand them on as before.

    CasADi turns the KeyboardInterrupt that Python raises in its callback into an IPOPT
    status (``NonIpopt_Exception_Thrown`` or ``User_Requested_Stop``) and swallows it, so
    without a record an interrupted solve would look like a failed one.
    """
    seen: list[int] = []
    previous = signal.getsignal(signal.SIGINT)
    # Handlers can only be installed from the main thread; elsewhere nothing is recorded
    # and the solve behaves as before.
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield seen
        return

    def record(signum: int, frame: object) -> None:
        seen.append(signum)
        previous(signum, frame)

    signal.signal(signal.SIGINT, record)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGINT, previous)


@dataclass
class SolveStats:
    """What the solver reports: motionspec status, IPOPT's own, iterations, times (s)."""

    status: str
    ipopt_status: str
    iterations: int
    build_time: float
    solve_time: float


@dataclass
class IpoptSolver:
    """An IPOPT solver for one NLP, built once and called many times."""

    nlp: Nlp
    solver: ca.Function
    build_time: float

    @staticmethod
    def build(nlp: Nlp, settings: SolverSpec) -> IpoptSolver:
        """Create the solver with the NLP's exact derivatives."""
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
        opts |= {"grad_f": nlp.grad_f, "jac_g": nlp.jac_g, "hess_lag": nlp.hess_lag}
        solver = ca.nlpsol("solver", "ipopt", nlp.as_dict(), opts)
        return IpoptSolver(nlp, solver, time.perf_counter() - start)

    def solve(self, x0: np.ndarray, p: np.ndarray, lbg: np.ndarray | None = None,
              ubg: np.ndarray | None = None) -> tuple[np.ndarray, float, SolveStats]:
        """Solve from ``x0`` with targets ``p``; returns (X, cost, stats).

        A SIGINT during the solve raises KeyboardInterrupt here (the CLI exits 130), not a
        failed status.
        """
        start = time.perf_counter()
        with interrupts_seen() as seen:
            out = self.solver(
                x0=x0, p=p, lbx=self.nlp.lbx, ubx=self.nlp.ubx,
                lbg=self.nlp.lbg if lbg is None else lbg,
                ubg=self.nlp.ubg if ubg is None else ubg,
            )
        if seen:
            raise KeyboardInterrupt
        elapsed = time.perf_counter() - start
        stats = self.solver.stats()
        raw = stats.get("return_status", "unknown")
        status = STATUS.get(raw, "failed")
        return (
            np.asarray(out["x"]).ravel(),
            float(out["f"]),
            SolveStats(status, raw, int(stats.get("iter_count", -1)), self.build_time, elapsed),
        )


#: The re-planners' small NLPs (a few variables in a certified box): CasADi's sqpmethod with
#: the qrqp active-set QP solver, quiet, failing fast.
SQP_OPTIONS: dict[str, Any] = {
    "qpsol": "qrqp",
    "print_time": False,
    "print_header": False,
    "print_iteration": False,
    "print_status": False,
    "error_on_fail": False,
    # With the Gauss-Newton Hessian (sqp_solver) the constraints converge fast and the
    # optimality only linearly: on the kick's atlas (400 targets) tol_du 1e-6 takes 5
    # iterations where 1e-8 takes 6 (p99 22 against 30), to the same targets re-planned and
    # the same distances to X* (ratios 1.000); any X of the box that meets the equalities
    # is certified, the distance is only a preference.
    "tol_pr": 1e-9,
    "tol_du": 1e-6,
    # An unreachable target makes the QPs infeasible: give up quickly (it costs ~0.1 ms
    # an iteration) and let the least-squares problem say what is reachable.
    "max_iter": 30,
    # qrqp's own default (1,000 active-set iterations) lets an infeasible QP of an
    # unreachable target take 60 ms; a 6-variable QP with 12 bounds that needs more than
    # 100 changes of its active set is not converging anyway.
    "qpsol_options": {"print_iter": False, "print_header": False, "print_info": False,
                      "error_on_fail": False, "max_iter": 100},
}

#: IPOPT on a small NLP over a certified box: tight, quiet, never outside its bounds.
BOX_IPOPT_OPTIONS: dict[str, Any] = {
    "print_time": False,
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "ipopt.tol": 1e-12,
    "ipopt.constr_viol_tol": 1e-10,
    "ipopt.max_iter": 500,
    "ipopt.bound_relax_factor": 0.0,  # the box is the certificate: never step outside it
}


def sqp_solver(name: str, nlp: dict[str, Any]) -> ca.Function:
    """sqpmethod + qrqp for a small NLP with a convex quadratic objective (the re-planning
    step, a distance in the box: well under a millisecond).

    Its Hessian of the Lagrangian is the objective's alone, a constant (Gauss-Newton: the
    constraints' curvature is left out). Every QP is then convex, and no second derivative
    of the kinematics is evaluated: on the kick's 80-box atlas (400 targets, each box's
    first solve) the median solve went from 0.59 to 0.39 ms with 6 iterations for 4, to the
    same solutions (one target more and one fewer re-planned). A fixed point is still a KKT
    point of the NLP: only the path to it changes.
    """
    x, p = nlp["x"], nlp["p"]
    sym = ca.SX.sym if isinstance(x, ca.SX) else ca.MX.sym
    lam_f, lam_g = sym("lam_f"), sym("lam_g", nlp["g"].numel())
    hess = ca.triu(lam_f * ca.hessian(nlp["f"], x)[0])
    hess_lag = ca.Function(f"{name}_hess_lag", [x, p, lam_f, lam_g], [hess],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return ca.nlpsol(name, "sqpmethod", nlp, SQP_OPTIONS | {"hess_lag": hess_lag})


def box_ipopt_solver(name: str, nlp: dict[str, Any]) -> ca.Function:
    """IPOPT for a small NLP whose bounds are a certified box (closest targets, reach)."""
    return ca.nlpsol(name, "ipopt", nlp, BOX_IPOPT_OPTIONS)
