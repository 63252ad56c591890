"""plan(task) -> PlanResult: compile the task, solve the grid NLP with IPOPT, report margins."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from motionspec import registry
from motionspec.backends.base import Backend
from motionspec.certification import certify
from motionspec.errors import SolveError, SpecError, UncertifiedPlanError
from motionspec.evaluate import Margins, equality_residuals, margins, state_values
from motionspec.sip import semi_infinite as sip
from motionspec.sip.ipopt import SUCCESS, IpoptSolver, SolveStats
from motionspec.sip.kernels import Kernels, build_kernels
from motionspec.sip.nlp import build_nlp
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


def grid_samples(n: int, breaks: np.ndarray = ()) -> np.ndarray:
    """``n`` evenly spaced normalised instants including both ends, plus ``breaks`` (the
    inequalities' window edges, so that a window's bound is sampled where it starts)."""
    return np.union1d(np.linspace(0.0, 1.0, n), breaks)


def plan(task: TaskSpec, progress: Progress | None = None, points: int | None = None,
         verify: type[Backend] | None = None, initial: np.ndarray | None = None) -> PlanResult:
    """Plan the task's motion on a grid of ``points`` instants (default: the task's).

    With a verified backend (the task's ``backend.name``, or ``verify``), the grid solution
    is then certified with the real limits over every time interval; where it is not, the
    semi-infinite method of ``solver.sip`` (:mod:`motionspec.sip.semi_infinite`; default:
    restriction of the right-hand side with exchange of local maximisers) re-solves the
    grid NLP, warm-started, until certified or ``solver.sip_rounds`` rounds or
    ``solver.sip_seconds`` are spent. The result's ``certificate.sip`` records the rounds
    and the price of safety (certified cost over the plain grid's, in %). ``initial``
    (default: the task's initial guess) is IPOPT's starting X.

    Raises :class:`SolveError` when IPOPT does not converge (naming the families its last
    iterate breaks), and :class:`UncertifiedPlanError` (a SolveError: exit code 1; its
    ``result`` holds the uncertified plan) when the budget ends before a certificate.
    """
    say = progress or (lambda _msg: None)
    times: dict[str, float] = {}
    start = time.perf_counter()
    say("building the robot model and dynamics")
    problem = compile_task(task)
    times["compile"] = time.perf_counter() - start

    n = points or task.backend.points
    samples = grid_samples(n, problem.time_breaks)
    say(f"building the NLP ({problem.n_x} parameters, {n} grid points)")
    start = time.perf_counter()
    # A first run does not wait for the compiler: it solves interpreted (same X) while a
    # detached process compiles the kernels for the next run.
    kernels = build_kernels(problem.point_function, task.solver.compile, background=True,
                            progress=say)
    nlp = build_nlp(problem, samples, kernels)
    solver = IpoptSolver.build(nlp, task.solver)
    times["build"] = time.perf_counter() - start

    say("solving with IPOPT")
    # ``initial`` warm-starts IPOPT (motionspec atlas: from a neighbouring seed's plan).
    x0 = problem.initial_guess() if initial is None else np.asarray(initial, dtype=float)
    if x0.shape != (problem.n_x,):
        raise SpecError("initial", f"has {x0.size} entries, the task has {problem.n_x}",
                        "warm-start from a plan of the same task")
    x, cost, stats = solver.solve(x0, problem.targets().values)
    times["solve"] = stats.solve_time
    _check(stats, task, problem, x)

    certificate = None
    backend_cls = _backend_class(task) if verify is None else verify
    if backend_cls.verified:
        x, cost, stats, samples, certificate = _semi_infinite(
            problem, kernels, x, cost, stats, samples, backend_cls(problem, task.backend.options),
            say, times)

    say("checking the motion")
    result = PlanResult(
        problem=problem, x=x, cost=cost, stats=stats, samples=samples,
        grid_margins=margins(problem, x, samples),
        dense_margins=margins(problem, x, np.linspace(0.0, 1.0, DENSE_SAMPLES)),
        residuals=equality_residuals(problem, x), kernels=kernels, times=times,
        certificate=certificate,
    )
    if certificate is not None and not certificate["certified"]:
        record = certificate["sip"]
        last = record["rounds"][-1]
        raise UncertifiedPlanError(
            f"{task.file}: {last['family']} limits not certified within "
            f"{len(record['rounds'])} round(s) of {record['method']} "
            f"({sum(r['seconds'] for r in record['rounds']):.1f} s): "
            f"worst excess {last['worst_excess']:+.3g} {last['unit']} ({last['component']}, "
            f"by {last['by']}); "
            "the limits may not be reachable: loosen them, or raise solver.sip_rounds / "
            "solver.sip_seconds", result)
    return result


def _semi_infinite(problem: Problem, kernels: Kernels, x: np.ndarray, cost: float,
                   stats: SolveStats, samples: np.ndarray, backend: Backend, say: Progress,
                   times: dict[str, float]
                   ) -> tuple[np.ndarray, float, SolveStats, np.ndarray, dict]:
    """Certify the grid solution with the real limits; while it is not certified, re-solve
    the grid NLP the task's ``solver.sip`` method makes of the certificate (see
    :mod:`motionspec.sip.semi_infinite`), warm-started, within ``solver.sip_rounds``
    rounds and ``solver.sip_seconds``. Returns (X, cost, stats, grid, certificate dict)."""
    task = problem.task
    settings = task.solver
    started = time.perf_counter()
    deadline = started + settings.sip_seconds
    fraction = settings.sip_eps if settings.sip == "restriction" else 0.0
    n_values = sum(len(t.components) for t in problem.pointwise)
    grid = sip.Grid(np.asarray(samples, dtype=float), np.zeros((len(samples), n_values)))
    grid_cost = cost
    rounds: list[sip.Round] = []
    added, solved_eps, round_start = 0, 0.0, started  # round 1 is the plain grid's solve
    # Components restricted so far: those a round found failing. A row that never fails
    # is left at its limit (restricting a row that an equality pins near its bound, such
    # as a foot's clearance at lift-off, would make the NLP infeasible for nothing).
    restricted = np.zeros(n_values, dtype=bool)
    grown = np.zeros(n_values)  # restriction added where enclosures over-estimated
    while True:
        t0 = time.perf_counter()
        last = len(rounds) + 1 >= settings.sip_rounds or t0 >= deadline
        eps = sip.span_eps(problem, fraction, x)
        # Peaks past the real limit, and for restricted rows past the restricted one.
        brackets, sampled, comp = sip.sampled_brackets(
            problem, x, np.where(restricted, eps, 0.0), DENSE_SAMPLES)
        if sampled > 0 and settings.sip != "tighten":
            # A dense sample is past a limit: no certificate can succeed, and enclosing the
            # violations down to the bisection depth is the slowest part of a failed one.
            family, component, unit = sip.component_of(problem, comp)
            cert, by, worst = None, "samples", sampled
        else:
            say(f"certifying with the {backend.name} backend (round {len(rounds) + 1})")
            cert = certify(problem, x, x, backend, intervals=task.backend.intervals,
                           deadline=deadline)
            times["certify"] = times.get("certify", 0.0) + time.perf_counter() - t0
            worst, family, component = sip.worst_row(cert)
            by, unit = "certificate", sip.row_unit(problem, family)
        certified = cert is not None and cert.certified
        rounds.append(sip.Round(added, solved_eps, len(grid.samples), by, worst, family,
                                component, unit, certified, time.perf_counter() - round_start))
        say(f"round {len(rounds)}: {added} instant(s) added ({len(grid.samples)} grid points), "
            f"eps {solved_eps:.3g} of each span; worst excess ({by}) {family} {worst:+.3g} "
            f"{unit}" + (": certified" if certified else ""))
        if certified or last or time.perf_counter() >= deadline:
            break
        if settings.sip == "tighten":
            added = sip.tighten(problem, cert, grid)
        else:
            if cert is not None:
                unproven = sip.certificate_brackets(problem, cert, grid.samples)
                grown += (1.0 + sip.TIGHTEN_SLACK) * sip.overestimates(unproven, n_values)
                brackets += unproven
            restricted[[b.component for b in brackets]] = True
            eps = np.where(restricted, eps + grown, 0.0)
            grid.restrict(eps)
            added = sip.exchange(problem, x, brackets, grid, eps)
        if not added:
            break  # the same NLP again would give the same plan: the budget cannot help
        round_start = time.perf_counter()
        x, cost, stats, fraction = _resolve(problem, kernels, grid, x, fraction, say, times)
        solved_eps = fraction
    # A last round refuted by a sample has no certificate, only the record of the rounds.
    checked = cert.as_dict() if cert is not None else {"certified": False,
                                                       "backend": backend.name}
    certificate = checked | {"rounds": len(rounds), "sip": {
        "method": settings.sip,
        "rounds": [r.as_dict() for r in rounds],
        "grid_cost": grid_cost,
        "cost": cost,
        "price_of_safety_percent": 100.0 * (cost - grid_cost) / abs(grid_cost)
        if grid_cost else 0.0,
    }}
    return x, cost, stats, grid.samples, certificate


def _resolve(problem: Problem, kernels: Kernels, grid: sip.Grid, x: np.ndarray,
             fraction: float, say: Progress, times: dict[str, float]
             ) -> tuple[np.ndarray, float, SolveStats, float]:
    """The grid NLP on ``grid``, warm-started at ``x``. A restricted NLP IPOPT cannot solve
    has its restriction halved (Mitsos: a smaller eps keeps the restricted problem
    feasible), down to no restriction. Returns (X, cost, stats, the restriction used)."""
    task = problem.task
    while True:
        say(f"re-solving on {len(grid.samples)} grid points")
        t0 = time.perf_counter()
        nlp = build_nlp(problem, grid.samples, kernels, grid.tightening)
        solver = IpoptSolver.build(nlp, task.solver)
        times["build"] += time.perf_counter() - t0
        x_new, cost, stats = solver.solve(x, problem.targets().values)
        times["solve"] += stats.solve_time
        if stats.status in SUCCESS or not grid.tightening.any():
            _check(stats, task, problem, x_new)
            return x_new, cost, stats, fraction
        say(f"IPOPT: {stats.ipopt_status} with eps {fraction:.3g}; halving the restriction")
        grid.tightening *= 0.5
        fraction *= 0.5
        if fraction < 1e-6:
            grid.tightening[:] = 0.0


def _backend_class(task: TaskSpec) -> type[Backend]:
    backends = registry.backends()
    if task.backend.name not in backends:
        raise SpecError(f"{task.file}", f"backend.name: unknown backend {task.backend.name!r}",
                        f"use one of {', '.join(backends.names())}")
    return backends.get(task.backend.name)


def _check(stats: SolveStats, task: TaskSpec, problem: Problem, x: np.ndarray) -> None:
    """A SolveError unless IPOPT succeeded, naming the likely cause.

    It names every constraint family the last iterate breaks, worst first relative to the
    limits' spans, each by its worst excess in its unit; the equalities it misses (label with
    file:line, by how much); and the fix that fits: a one-sided bound broken at its limit
    gets ``plan_margin`` or a moved bound, a fixed posture broken at its end (``posture:``)
    a posture that stands, missed targets reachable targets.
    """
    if stats.status in SUCCESS:
        return
    s = np.linspace(0.0, 1.0, DENSE_SAMPLES)
    values = state_values(problem, x, s)
    broken: dict[str, tuple[float, str]] = {}
    one_sided: list[str] = []
    at_ends = False
    for term in problem.inequalities:
        v = values[term.label]
        excess = np.where(term.active(s)[:, None],
                          np.maximum(v - term.upper, term.lower - v), -np.inf)
        bound = np.where(np.isfinite(term.lower), term.lower, term.upper)
        span = np.where(np.isfinite(term.upper - term.lower), term.upper - term.lower,
                        np.maximum(np.abs(bound), 1.0))
        i, c = np.unravel_index(int(np.argmax(excess / span)), excess.shape)
        rel = float(excess[i, c] / span[c])
        if rel <= 0:
            continue
        if not np.isfinite(term.upper[c] - term.lower[c]):
            one_sided.append(term.label)
        at_ends |= bool(s[i] < 0.02 or s[i] > 0.98)
        if rel > broken.get(term.family, (0.0, ""))[0]:
            broken[term.family] = (rel, f"{term.family} limits by {excess[i, c]:.3g} {term.unit} "
                                        f"({term.components[c]} at s = {s[i]:.3f})")
    ranked = sorted(broken.values(), reverse=True)
    hint = f"; its last iterate breaks the {', '.join(b for _, b in ranked)}" if ranked else ""
    missed = sorted(((float(np.max(np.abs(r["residual"]))), r["name"])
                     for r in equality_residuals(problem, x)), reverse=True)
    missed = [(v, name) for v, name in missed if v > 1e-6]
    if missed:
        hint += "; it misses " + ", ".join(f"{name} by {v:.3g}" for v, name in missed[:3])
    fixes = []
    if one_sided:
        fixes.append(f"a one-sided bound at its limit ({one_sided[0]}): give it plan_margin: "
                     "or move the bound")
    if at_ends and (task.posture.start or task.posture.end):
        fixes.append("the fixed posture: check that posture.start / posture.end can stand "
                     "(centre of mass over the support sole) and meets the limits")
    if missed:
        fixes.append("the targets: they may be out of reach within the limits and the "
                     "duration (try nearer targets, more basis.coefficients or a wider "
                     "duration range)")
    fix = "; check " + "; ".join(fixes) if fixes else (
        "; check that the equality targets are reachable within the limits")
    raise SolveError(
        f"{task.file}: IPOPT stopped with {stats.ipopt_status} after {stats.iterations} "
        f"iterations{hint}{fix}; or raise solver.max_iter"
    )
