"""plan(task) -> PlanResult: compile the task, solve the grid NLP with IPOPT, report margins."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from motionspec.errors import SolveError
from motionspec.evaluate import Margins, equality_residuals, margins
from motionspec.sip.ipopt import SUCCESS, IpoptSolver, SolveStats
from motionspec.sip.kernels import Kernels, build_kernels
from motionspec.sip.nlp import build_nlp, pointwise_function
from motionspec.sip.problem import Problem, compile_task
from motionspec.spec.model import TaskSpec

DENSE_SAMPLES = 2001

Progress = Callable[[str], None]


@dataclass
class PlanResult:
    """An optimal motion: decision vector, cost, solver statistics and what was checked."""

    problem: Problem
    x: np.ndarray
    cost: float
    stats: SolveStats
    samples: np.ndarray
    grid_margins: Margins
    dense_margins: Margins
    residuals: list[dict]
    kernels: Kernels | None = None
    times: dict[str, float] = field(default_factory=dict)
    certificate: dict | None = None

    @property
    def duration(self) -> float:
        return float(self.x[0])

    @property
    def certified(self) -> bool:
        return bool(self.certificate and self.certificate.get("certified"))


def grid_samples(n: int) -> np.ndarray:
    """``n`` evenly spaced normalised instants including both ends."""
    return np.linspace(0.0, 1.0, n)


def plan(task: TaskSpec, progress: Progress | None = None, points: int | None = None) -> PlanResult:
    """Plan the task's motion on a grid of ``points`` instants (default: the task's).

    Raises :class:`SolveError` when IPOPT does not converge.
    """
    say = progress or (lambda _msg: None)
    times: dict[str, float] = {}
    start = time.perf_counter()
    say("building the robot model and dynamics")
    problem = compile_task(task)
    times["compile"] = time.perf_counter() - start

    n = points or task.backend.points
    samples = grid_samples(n)
    say(f"building the NLP ({problem.n_x} parameters, {n} grid points; the first run of a "
        "task compiles its kernels, about a minute)")
    start = time.perf_counter()
    kernels = build_kernels(pointwise_function(problem), task.solver.compile)
    nlp = build_nlp(problem, samples, kernels)
    solver = IpoptSolver.build(nlp, task.solver)
    times["build"] = time.perf_counter() - start

    say("solving with IPOPT")
    x, cost, stats = solver.solve(problem.initial_guess(), problem.targets().values)
    times["solve"] = stats.solve_time
    if stats.status not in SUCCESS:
        raise SolveError(
            f"{task.file}: IPOPT stopped with {stats.ipopt_status} after {stats.iterations} "
            "iterations; check that the equality targets are reachable within the limits, "
            "or raise solver.max_iter"
        )
    say("checking the motion")
    return PlanResult(
        problem=problem, x=x, cost=cost, stats=stats, samples=samples,
        grid_margins=margins(problem, x, samples),
        dense_margins=margins(problem, x, np.linspace(0.0, 1.0, DENSE_SAMPLES)),
        residuals=equality_residuals(problem, x), kernels=kernels, times=times,
    )
