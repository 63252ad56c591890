"""plan(task) -> PlanResult: compile the task, solve the grid NLP with IPOPT, report margins."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from motionspec import registry
from motionspec.backends.base import Backend
from motionspec.certify import Certificate, certify
from motionspec.errors import SolveError, SpecError
from motionspec.evaluate import Margins, equality_residuals, margins
from motionspec.sip.ipopt import SUCCESS, IpoptSolver, SolveStats
from motionspec.sip.kernels import Kernels, build_kernels
from motionspec.sip.meta import CertificateMeta
from motionspec.sip.nlp import build_nlp
from motionspec.sip.problem import Problem, compile_task
from motionspec.spec.model import TaskSpec

DENSE_SAMPLES = 2001
MAX_ROUNDS = 4
TIGHTEN_SLACK = 0.5  # tighten by 1.5x the excess: the next enclosure moves with the values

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


def grid_samples(n: int, breaks: np.ndarray = ()) -> np.ndarray:
    """``n`` evenly spaced normalised instants including both ends, plus ``breaks`` (the
    inequalities' window edges, so that a window's bound is sampled where it starts)."""
    return np.union1d(np.linspace(0.0, 1.0, n), breaks)


def plan(task: TaskSpec, progress: Progress | None = None, points: int | None = None,
         verify: type[Backend] | None = None) -> PlanResult:
    """Plan the task's motion on a grid of ``points`` instants (default: the task's).

    With a verified backend (the task's ``backend.name``, or ``verify``), the grid solution
    is then certified (hybrid planning): intervals whose enclosure crosses a limit are
    bisected; a true violation adds its instant to the grid, an over-estimate tightens that
    constraint at the interval's midpoint by the measured excess; the NLP is re-solved
    warm-started, until certified or ``MAX_ROUNDS`` re-solves are spent.

    Raises :class:`SolveError` when IPOPT does not converge.
    """
    say = progress or (lambda _msg: None)
    times: dict[str, float] = {}
    start = time.perf_counter()
    say("building the robot model and dynamics")
    problem = compile_task(task)
    times["compile"] = time.perf_counter() - start

    n = points or task.backend.points
    samples = grid_samples(n, problem.time_breaks)
    say(f"building the NLP ({problem.n_x} parameters, {n} grid points; the first run of a "
        "task compiles its kernels, about a minute)")
    start = time.perf_counter()
    kernels = build_kernels(problem.point_function, task.solver.compile)
    nlp = build_nlp(problem, samples, kernels)
    solver = IpoptSolver.build(nlp, task.solver)
    times["build"] = time.perf_counter() - start

    say("solving with IPOPT")
    x, cost, stats = solver.solve(problem.initial_guess(), problem.targets().values)
    times["solve"] = stats.solve_time
    _check(stats, task)

    certificate = None
    backend_cls = _backend_class(task) if verify is None else verify
    if backend_cls.verified:
        backend = backend_cls(problem, task.backend.options)
        n_values = sum(len(t.components) for t in problem.pointwise)
        meta = problem.certificate_function[1]
        tightening = np.zeros((len(samples), n_values))
        for round_ in range(MAX_ROUNDS + 1):
            say(f"certifying with the {backend.name} backend (round {round_ + 1})")
            start = time.perf_counter()
            cert = certify(problem, x, x, backend, intervals=task.backend.intervals)
            times["certify"] = times.get("certify", 0.0) + time.perf_counter() - start
            if cert.certified or round_ == MAX_ROUNDS:
                break
            samples, tightening = _refine(samples, tightening, cert, meta)
            say(f"re-solving on {len(samples)} grid points")
            nlp = build_nlp(problem, samples, kernels, tightening)
            solver = IpoptSolver.build(nlp, task.solver)
            x, cost, stats = solver.solve(x, problem.targets().values)
            times["solve"] += stats.solve_time
            _check(stats, task)
        certificate = cert.as_dict() | {"rounds": round_ + 1}

    say("checking the motion")
    return PlanResult(
        problem=problem, x=x, cost=cost, stats=stats, samples=samples,
        grid_margins=margins(problem, x, samples),
        dense_margins=margins(problem, x, np.linspace(0.0, 1.0, DENSE_SAMPLES)),
        residuals=equality_residuals(problem, x), kernels=kernels, times=times,
        certificate=certificate,
    )


def _backend_class(task: TaskSpec) -> type[Backend]:
    backends = registry.backends()
    if task.backend.name not in backends:
        raise SpecError(f"{task.file}", f"backend.name: unknown backend {task.backend.name!r}",
                        f"use one of {', '.join(backends.names())}")
    return backends.get(task.backend.name)


def _check(stats: SolveStats, task: TaskSpec) -> None:
    if stats.status not in SUCCESS:
        raise SolveError(
            f"{task.file}: IPOPT stopped with {stats.ipopt_status} after {stats.iterations} "
            "iterations; check that the equality targets are reachable within the limits, "
            "or raise solver.max_iter"
        )


def _refine(samples: np.ndarray, tightening: np.ndarray, cert: Certificate,
            meta: CertificateMeta) -> tuple[np.ndarray, np.ndarray]:
    """The grid for the next round: instants of true violations, and interval midpoints
    where the enclosure over-estimates, with that constraint tightened by the excess."""
    new_s, new_t = [], []
    n = tightening.shape[1]
    for s, *_ in cert.violations:
        new_s.append(s)
        new_t.append(np.zeros(n))
    for a, b, r, excess in cert.overestimated:
        row = np.zeros(n)
        row[meta.component[r]] = excess * meta.scale[r] * (1.0 + TIGHTEN_SLACK)
        new_s.append(0.5 * (a + b))
        new_t.append(row)
    if not new_s:
        return samples, tightening
    return (np.concatenate([samples, new_s]), np.vstack([tightening, new_t]))
