"""Fast re-planning inside a certified box of safe motions (the seed's on-line step).

``motionspec inflate`` proves that every motion ``X`` with ``X[moving]`` in ``[lower, upper]``
(and every other entry at the optimum ``X*``) satisfies every inequality for every t. Inside
that box a new motion therefore needs no inequality at all: re-planning to new targets (the
ball moved) is the small NLP

    minimise   J'(X) = sum_i ((X_i - X*_i) / w_i)^2          (closest to the optimum)
    subject to h(X, targets) = 0                               (the task's equalities)
               lower <= X[moving] <= upper                     (the certified box)

over the moving parameters only (six for the kick), with ``w`` the box's half-widths. It is
solved with CasADi's ``sqpmethod`` and the ``qrqp`` active-set QP solver, warm-started at
``X*``, on an SX graph of the frame kinematics built once: a call takes a fraction of a
millisecond and rebuilds nothing.

Equality components that cannot depend on the moving parameters (the foot on the ground at
s = 0 and s = 1 does not depend on the middle B-spline coefficients) are dropped from the
NLP, which keeps its constraint Jacobian of full rank; every solve still checks the residual
of *every* component at the new targets, so a dropped one that a new target breaks makes
that target unreachable instead of being ignored.

A target the box cannot reach has a closest reachable one: the least-squares problem
``min ||t - t_requested||^2 s.t. h(X, t) = 0, X in the box`` (IPOPT, built on first use).

Thread safety: a :class:`Replanner` may be shared between threads: its solves are serialised
by a lock (CasADi's solver objects keep per-call work memory, so concurrent calls on one
object would race). This makes sharing safe, not parallel: for throughput build one
Replanner per thread, building them one at a time (building CasADi graphs is not
thread-safe: the robot model's frame functions are shared and cached).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from motionspec.boxdoc import BoxParameter, bounds_of_parameters, box_parameters
from motionspec.errors import NotCertifiedError, Origin, SpecError, TargetUnreachable
from motionspec.recheck import Recheck, recheck_box
from motionspec.sip.ipopt import box_ipopt_solver, sqp_solver
from motionspec.sip.nlp import trajectory
from motionspec.sip.problem import Problem
from motionspec.spec.units import si_unit

#: Worst equality residual accepted after a solve (m for positions, m/s for velocities).
RESIDUAL_TOL = 1e-6
#: A solution past the box by at most this (rad, or s for the duration) is clipped into it:
#: the solver works in scaled units, and scaling back can cross a bound by a few ulps.
BOX_SLACK = 1e-12
#: A Jacobian entry below this (in residual units per unit of scaled parameter) counts as a
#: numerical zero when deciding which equality components depend on the moving parameters.
JACOBIAN_ZERO = 1e-14
#: The least-squares closest-target problem measures targets in units of 1e-3 SI (mm, mm/s):
#: its objective is then O(1) for the displacements that matter, which IPOPT's relative
#: tolerances need.
TARGET_SCALE = 1e-3


class _Buffered:
    """A CasADi Function called through ``Function.buffer()``: numpy arrays bound once as
    its inputs and outputs, so that a call converts nothing.

    The Python call of a small Function converts every argument to a DM and every output
    back: ~40 us for the residual re-check and ~80 us around the SQP, against a re-plan
    budget of 1 ms (issue 13); through the buffer the call itself costs ~1 us. The arrays
    are reused by the next call: copy an output that must outlive it.
    """

    def __init__(self, fun: ca.Function, outputs: Sequence[str] | None = None) -> None:
        self.fun = fun  # the buffer does not keep its Function alive
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        # Outputs not bound are not computed (sqpmethod's multipliers, f, g).
        names = fun.name_out() if outputs is None else list(outputs)
        self.out = [np.zeros(fun.nnz_out(name)) for name in names]
        self._buffer, self._eval = fun.buffer()
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))
        for name, a in zip(names, self.out, strict=True):
            self._buffer.set_res(fun.index_out(name), memoryview(a))

    def __call__(self, *values: np.ndarray | float) -> list[np.ndarray]:
        """Evaluate with ``values`` as the first inputs (dense, in order; the others keep
        what their arrays hold); the outputs' arrays."""
        if len(values) > len(self.args):
            raise TypeError(f"{self.fun.name()} takes {len(self.args)} inputs")
        for a, v in zip(self.args, values, strict=False):
            a[:] = v
        self._eval()
        return self.out

    def stats(self) -> dict[str, Any]:
        """The solver statistics of the last call (this buffer has its own memory)."""
        return self._buffer.stats()


@dataclass(frozen=True)
class Component:
    """One scalar equality component: ``value(X) = entry`` at normalised time ``at``."""

    equality: str  # the equality's label (its ``name`` in the task)
    name: str  # e.g. "L_SOLE.position.x"
    at: float
    entry: float | str  # a constant (SI) or a target name
    moving: bool  # depends on the moving parameters (kept in the NLP)


@dataclass
class Solution:
    """The outcome of one re-planning solve.

    ``status`` is ``"optimal"`` (the solver converged: J' is locally minimal), ``"feasible"``
    (the equalities hold and X is in the box, but optimality of J' is not proven) or
    ``"failed"``. ``residual`` is the worst residual over *every* equality component at
    ``targets`` (m, m/s); ``cost`` is J'.
    """

    targets: dict[str, float]
    x: np.ndarray
    status: str
    solver_status: str
    iterations: int
    seconds: float
    residual: float
    in_box: bool
    cost: float
    method: str = "sqpmethod"

    @property
    def ok(self) -> bool:
        return self.status != "failed"


@dataclass
class Closest:
    """The reachable targets closest to requested ones (least squares inside the box)."""

    requested: dict[str, float]
    targets: dict[str, float]
    x: np.ndarray
    distance: float  # Euclidean, in SI units
    residual: float
    seconds: float


def _fmt(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}".rstrip()


def _exact(value: float, unit: str) -> str:
    """The shortest text that reads back as the same float: a printed target can be pasted
    into ``--set`` and means exactly what was found reachable."""
    return f"{float(value)!r} {unit}".rstrip()


def _planned_targets(task: Any, doc: dict[str, Any], where: str) -> Any:
    """``task`` with the targets the box's plan was solved for (the file's
    ``task.targets``): X* meets those, which are not the task file's when the plan set
    others (an atlas seed's box). Re-planning changes targets from there."""
    planned = doc["task"].get("targets") or {}
    for name, value in planned.items():
        if name not in task.targets:
            raise SpecError(Origin(where, None, f"task.targets.{name}"),
                            "is not a target of the task", "regenerate the box file")
        if not math.isfinite(float(value)):
            raise SpecError(Origin(where, None, f"task.targets.{name}"),
                            f"{value!r} is not a finite number", "regenerate the box file")
    return replace(task, targets={**task.targets,
                                  **{k: float(v) for k, v in planned.items()}})


class Replanner:
    """Re-plans a certified box's motion to new targets; built once, solved many times.

    Build with :meth:`from_file` (a ``motionspec inflate`` box file) or directly from a
    compiled problem, ``X*`` and the box. :meth:`solve` is the fast path (no fallback);
    :meth:`replan` adds the closest-target analysis for targets the box cannot reach.
    """

    def __init__(self, problem: Problem, x_star: np.ndarray,
                 parameters: Sequence[BoxParameter], weights: np.ndarray | None = None,
                 source: Path | None = None, doc: dict[str, Any] | None = None,
                 equalities: Sequence[str] | None = None) -> None:
        self.problem = problem
        labels = [eq.label for eq in problem.equalities]
        unknown = [name for name in (equalities or ()) if name not in labels]
        if unknown:
            raise SpecError("--equalities", f"unknown equality {unknown[0]!r}",
                            f"name one of {', '.join(labels)}")
        # The seed's re-planning (IROS 2009, eq. 14) keeps only the equalities it changes;
        # None keeps every equality of the task.
        self.keep = tuple(equalities) if equalities else None
        self.x_star = np.array(x_star, dtype=float)
        self.parameters = tuple(parameters)
        self.source = source
        self.doc = doc
        self.index = np.array([p.x_index for p in self.parameters], dtype=int)
        self.lower = np.array([p.lower for p in self.parameters], dtype=float)
        self.upper = np.array([p.upper for p in self.parameters], dtype=float)
        self._check_box()
        half = 0.5 * (self.upper - self.lower)
        # A zero half-width is a parameter that cannot move: any positive scale works.
        self.weights = np.asarray(np.where(half > 0, half, 1.0) if weights is None
                                  else weights, dtype=float)
        if self.weights.shape != half.shape or not np.all(self.weights > 0) \
                or not np.all(np.isfinite(self.weights)):
            raise SpecError("weights", f"needs {len(half)} positive finite values",
                            "one per moving parameter")
        # The solver works in scaled units u = (X[moving] - X*[moving]) / w: the box's sides
        # differ by orders of magnitude (0.0004 to 0.2 rad for the kick), and J' becomes
        # ||u||^2 (identity Hessian).
        self.u_lower = (self.lower - self.x_star[self.index]) / self.weights
        self.u_upper = (self.upper - self.x_star[self.index]) / self.weights
        defaults = problem.targets()
        self.target_names: tuple[str, ...] = defaults.names
        self.default_targets: dict[str, float] = dict(zip(defaults.names,
                                                          defaults.values.tolist(),
                                                          strict=True))
        # Set by from_document once the box file's certificate has been replayed: only then
        # may a re-planned motion be written as certified.
        self.recheck: Recheck | None = None
        self._lock = threading.Lock()
        self._build()
        self._closest_solver: ca.Function | None = None

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_file(cls, path: str | Path, weights: np.ndarray | None = None,
                  equalities: Sequence[str] | None = None, task: Any = None) -> Replanner:
        """Read a box file, re-load and re-compile its task, replay the box's certificate
        (:func:`motionspec.recheck.recheck_box`, cached), build the NLP once.

        ``equalities`` names the task equalities to keep (default: all of them); ``task``
        (see :meth:`from_document`) the task the box must belong to.
        """
        from motionspec.result import read_json

        path = Path(path)
        return cls.from_document(read_json(path), path, weights, equalities, task)

    @classmethod
    def from_document(cls, doc: dict[str, Any], path: str | Path,
                      weights: np.ndarray | None = None,
                      equalities: Sequence[str] | None = None,
                      task: Any = None) -> Replanner:
        """Like :meth:`from_file` from an already read box document (``path``: its file).

        ``task`` (a loaded task, e.g. an atlas's): the box must be one of that task (its
        recorded task SHA-256 and every contract field), else it is refused; default: the
        task the box file names."""
        from motionspec.contract import contract_mismatch
        from motionspec.result import task_of
        from motionspec.sip.problem import compile_task

        path = Path(path)
        where = str(path)
        if doc.get("kind") != "box" or "inflate" not in doc or "box" not in doc:
            raise SpecError(Origin(where, None, "kind"),
                            f"is {doc.get('kind')!r}, not a certified box",
                            "run motionspec inflate PLAN -o box.json and re-plan from its box")
        if not doc.get("certified"):
            raise SpecError(Origin(where, None, "certified"), "the box is not certified",
                            "re-run motionspec inflate (a larger time budget)")
        if task is not None and doc["task"]["sha256"] != task.sha256:
            raise NotCertifiedError(Origin(where, None, "task.sha256"),
                                    f"a box of another task than {task.file} (sha256 "
                                    f"{doc['task']['sha256'][:12]}... vs {task.sha256[:12]}...)",
                                    "re-plan only with the boxes the atlas built for its task")
        problem = compile_task(_planned_targets(task if task is not None
                                                else task_of(doc, path), doc, where))
        if "decision" not in doc:
            raise SpecError(Origin(where, None, "decision"), "missing: X* is needed",
                            "regenerate the box file")
        x_star = np.asarray(doc["decision"]["x"], dtype=float)
        if x_star.shape != (problem.n_x,):
            raise SpecError(Origin(where, None, "decision.x"),
                            f"has {x_star.size} entries, the task has {problem.n_x}",
                            "re-run motionspec plan and inflate")
        # Every field a reader of the box (or of a motion re-planned from it) takes from the
        # file must be the task's: the certificate below is proven for the task's problem.
        differs = contract_mismatch(doc, path, problem)
        if differs is not None:
            raise NotCertifiedError(Origin(where, None, differs.split(":", 1)[0]),
                                    f"not the task's contract: {differs.split(':', 1)[1].strip()}",
                                    "regenerate the box file from its task")
        dur = problem.task.duration
        params = box_parameters(doc, x_star, problem.joints, problem.basis, where,
                                (dur.min, dur.max))
        replanner = cls(problem, x_star, params, weights, source=path, doc=doc,
                        equalities=equalities)
        # The file's "certified" is a claim: replay its certificate over these very bounds.
        replanner.recheck = recheck_box(problem, doc, *replanner.box_bounds(), where)
        return replanner

    def box_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The box as full X bounds: the moving entries' ranges, X* elsewhere."""
        return bounds_of_parameters(self.x_star, self.parameters)

    def _check_box(self) -> None:
        where = str(self.source or "box")
        if len(set(self.index.tolist())) != len(self.index):
            raise SpecError(Origin(where, None, "inflate.parameters"), "a parameter is listed "
                            "twice", "regenerate the box file")
        for k, p in enumerate(self.parameters):
            if not (p.lower <= p.optimal <= p.upper) or p.optimal != self.x_star[p.x_index]:
                raise SpecError(Origin(where, None, f"inflate.parameters[{k}]"),
                                f"{p.label}: X* = {self.x_star[p.x_index]!r} is not the "
                                f"optimal {p.optimal!r} inside [{p.lower!r}, {p.upper!r}]",
                                "regenerate the box file")

    def _build(self) -> None:
        """The SX graph of every equality residual as a function of (u, targets), once."""
        m = len(self.index)
        u, p, h, comps = residual_graph(self.problem, self.x_star, self.index, self.weights,
                                        self.keep)
        jac_u = ca.jacobian(h, u)
        jac_p = ca.jacobian(h, p)
        structural = np.zeros(h.numel(), dtype=bool)
        r, _ = jac_u.sparsity().get_triplet()
        structural[np.asarray(r, dtype=int)] = True
        # Structural nonzeros that are numerically zero wherever we look are dropped too:
        # they would make the constraint Jacobian rank deficient; the full residual check
        # after every solve keeps this safe if a row only looked constant.
        jac_fun = ca.Function("jac_u", [u, p], [jac_u])
        rng = np.random.default_rng(0)
        probes = [np.zeros(m)] + [rng.uniform(self.u_lower, self.u_upper) for _ in range(4)]
        t0 = np.array([self.default_targets[n] for n in self.target_names])
        numeric = np.zeros(h.numel(), dtype=bool)
        for probe in probes:
            numeric |= (np.abs(np.asarray(jac_fun(probe, t0))) > JACOBIAN_ZERO).any(axis=1)
        moving = structural & numeric
        depends_p = np.zeros(h.numel(), dtype=bool)
        r, _ = jac_p.sparsity().get_triplet()
        depends_p[np.asarray(r, dtype=int)] = True
        self.components = tuple(Component(lab, name, at, entry, bool(mv))
                                for (lab, name, at, entry), mv in zip(comps, moving,
                                                                      strict=True))
        self.moving_rows = np.flatnonzero(moving)
        self.static_rows = np.flatnonzero(~moving)
        # Rows of the closest-target problem: everything that can change with u or t.
        self._ls_rows = np.flatnonzero(moving | depends_p)
        self.u, self.p, self.h = u, p, h
        self._h = ca.Function("h", [u, p], [h])
        # The fast path evaluates the residual in two parts: rows structurally free of u
        # (substituting u = 0 leaves a few operations on the targets), and the others at
        # the solution (the kinematics at their own instants only). A row dropped from the
        # NLP only because its Jacobian looked numerically zero is in the second part.
        independent = np.flatnonzero(~structural).tolist()
        self._h_static = _Buffered(ca.Function(
            "h_static", [p], [ca.densify(ca.substitute(h[independent], u, ca.DM.zeros(m)))]))
        self._h_moving = _Buffered(ca.Function(
            "h_moving", [u, p], [ca.densify(h[np.flatnonzero(structural).tolist()])]))
        if len(self.moving_rows) > m:
            self._over_constrained(m)
        g = h[self.moving_rows.tolist()]
        nlp = {"x": u, "p": p, "f": ca.sumsqr(u), "g": g}
        self._solver = sqp_solver("replan", nlp)
        # Called through its buffer with the constant arguments bound once: the keyword
        # call converts every numpy argument and returns a dict of all six outputs, ~0.3 ms
        # of a ~1 ms re-plan (the atlas's latency target is 1 ms).
        self._sqp = _Buffered(self._solver, ["x"])
        n_g = int(g.numel())
        constant = {"lbx": self.u_lower, "ubx": self.u_upper, "lbg": np.zeros(n_g),
                    "ubg": np.zeros(n_g), "lam_x0": np.zeros(m), "lam_g0": np.zeros(n_g)}
        for name, value in constant.items():
            self._sqp.args[self._solver.index_in(name)][:] = value
        # solve() passes (x0, p) positionally, as the first two inputs.
        assert self._solver.name_in()[:2] == ["x0", "p"]

    def _over_constrained(self, m: int) -> None:
        """More equality components move with the box than it has parameters: generically
        no new target is reachable, so say which equalities to keep instead of solving."""
        moving = [self.components[r] for r in self.moving_rows]
        labels = list(dict.fromkeys(c.equality for c in moving))
        with_targets = list(dict.fromkeys(c.equality for c in moving
                                          if isinstance(c.entry, str)))
        where = str(self.source or "box")
        raise SpecError(Origin(where, None, "inflate.parameters"),
                        f"{len(moving)} equality components ({', '.join(labels)}) move with "
                        f"the box's {m} parameters: more equations than unknowns",
                        "keep fewer with --equalities NAMES, e.g. --equalities "
                        f"{','.join(with_targets or labels[:1])} (those whose targets change), "
                        "or inflate more parameters")

    # ------------------------------------------------------------------ helpers

    @property
    def labels(self) -> tuple[str, ...]:
        """Names of the moving parameters (``joint[i]``, or ``T``)."""
        return tuple(p.label for p in self.parameters)

    def target_vector(self, targets: Mapping[str, float] | None = None) -> np.ndarray:
        """The full target vector (``target_names`` order): the box's plan's, with ``targets``
        changed; unknown names are a :class:`SpecError` listing the valid ones."""
        values = dict(self.default_targets)
        for name, value in (targets or {}).items():
            if name not in values:
                raise SpecError("--set", f"unknown target {name!r}",
                                f"valid targets: {', '.join(sorted(values)) or 'none'}")
            value = float(value)
            if not math.isfinite(value):
                raise SpecError("--set", f"{name}: {value!r} is not a finite number",
                                "give a finite value")
            values[name] = value
        return np.array([values[n] for n in self.target_names], dtype=float)

    def to_x(self, u: np.ndarray) -> np.ndarray:
        """Scaled moving parameters -> the full decision vector X."""
        x = self.x_star.copy()
        x[self.index] = self.x_star[self.index] + self.weights * np.asarray(u, dtype=float)
        return x

    def to_u(self, x: np.ndarray) -> np.ndarray:
        """The full decision vector X -> scaled moving parameters."""
        return (np.asarray(x, dtype=float)[self.index] - self.x_star[self.index]) / self.weights

    def residuals(self, x: np.ndarray, targets: Mapping[str, float] | None = None) -> np.ndarray:
        """Every equality component's residual at X (which must equal X* off the box)."""
        t = self.target_vector(targets)
        with self._lock:
            return np.asarray(self._h(self.to_u(x), t)).ravel()

    def x_star_meets(self, targets: Mapping[str, float] | None = None) -> bool:
        """Whether X* itself meets every equality at ``targets`` (within RESIDUAL_TOL), as
        :meth:`solve` would check it: through the buffered residual parts (~40 us)."""
        t = self.target_vector(targets)
        with self._lock:
            return self._recheck(self.x_star, t, self._worst_static(t)) <= RESIDUAL_TOL

    def _worst_static(self, t: np.ndarray) -> float:
        """The worst residual of the components free of the box's parameters at ``t``."""
        if not self._h_static.out[0].size:  # a box keeping only moving equalities has none
            return 0.0
        return float(np.max(np.abs(self._h_static(t)[0])))

    def in_box(self, x: np.ndarray) -> bool:
        """X[moving] inside the certified box and every other entry exactly X*."""
        x = np.asarray(x, dtype=float)
        rest = np.ones(len(x), dtype=bool)
        rest[self.index] = False
        xm = x[self.index]
        return bool(np.all(xm >= self.lower) and np.all(xm <= self.upper)
                    and np.array_equal(x[rest], self.x_star[rest]))

    def _finish(self, u: np.ndarray) -> tuple[np.ndarray, bool]:
        """X from the solver's u, clipped into the box if it is past it by <= BOX_SLACK."""
        if not np.all(np.isfinite(u)):
            return self.x_star.copy(), False
        x = self.to_x(u)
        xm = x[self.index]
        over = max(float(np.max(self.lower - xm)), float(np.max(xm - self.upper)), 0.0)
        if over > BOX_SLACK:
            return x, False
        x[self.index] = np.clip(xm, self.lower, self.upper)
        return x, True

    # ------------------------------------------------------------------ solving

    def solve(self, targets: Mapping[str, float] | None = None,
              x0: np.ndarray | None = None) -> Solution:
        """Minimise J' to ``targets`` (the box's plan's, changed by name) inside the box.

        Warm-started at X* (or ``x0``). Never raises for an unreachable target: the
        :class:`Solution` says ``failed``; see :meth:`replan` for the closest target.
        """
        t = self.target_vector(targets)
        start = time.perf_counter()
        with self._lock:
            # A component free of the box's parameters: if the new targets break it, no X
            # of the box reaches them and there is nothing to solve.
            worst_static = self._worst_static(t)
            if worst_static > RESIDUAL_TOL:
                return self._result(t, self.x_star.copy(), "failed",
                                    "an equality the box cannot change is violated", 0,
                                    time.perf_counter() - start)
            u0 = np.zeros(len(self.index)) if x0 is None else self.to_u(x0)
            u = self._sqp(u0, t)[0].copy()
            stats = self._sqp.stats()
            x, inside = self._finish(u)
            residual = self._recheck(x, t, worst_static)
            seconds = time.perf_counter() - start
        if not inside or not residual <= RESIDUAL_TOL:
            status = "failed"
        else:
            status = "optimal" if stats["success"] else "feasible"
        return self._result(t, x, status, str(stats["return_status"]),
                            int(stats["iter_count"]), seconds, residual, inside)

    def _recheck(self, x: np.ndarray, t: np.ndarray, worst_static: float) -> float:
        """The worst residual of every component at the X actually returned (after
        clipping), dropped ones included: re-checked here, not taken from a solver."""
        kept = np.abs(self._h_moving(self.to_u(x), t)[0])
        return max(float(kept.max()) if kept.size else 0.0, worst_static)

    def _result(self, t: np.ndarray, x: np.ndarray, status: str, solver_status: str,
                iterations: int, seconds: float, residual: float | None = None,
                inside: bool | None = None, method: str = "sqpmethod") -> Solution:
        if residual is None:
            residual = float(np.max(np.abs(np.asarray(self._h(self.to_u(x), t)))))
        if inside is None:
            inside = self.in_box(x)
        u = self.to_u(x)
        return Solution(dict(zip(self.target_names, t.tolist(), strict=True)), x, status,
                        solver_status, iterations, seconds, residual, inside,
                        float(u @ u), method)

    def closest(self, targets: Mapping[str, float] | None = None, starts: int = 4,
                seed: int = 0) -> Closest | None:
        """The reachable targets closest (least squares, SI units) to ``targets``.

        ``min ||t - t_requested||^2 s.t. h(X, t) = 0, X in the box`` with IPOPT, from X* at
        the box's plan's targets (a feasible point) and ``starts`` random points of the box; the
        best verified answer is returned (None if none of them converged).
        """
        t_req = self.target_vector(targets)
        start = time.perf_counter()
        with self._lock:
            solver = self._closest_nlp()
            m, n = len(self.index), len(self.target_names)
            lbx = np.concatenate([self.u_lower, np.full(n, -np.inf)])
            ubx = np.concatenate([self.u_upper, np.full(n, np.inf)])
            t_task = np.array([self.default_targets[k] for k in self.target_names])
            rng = np.random.default_rng(seed)
            guesses = [np.zeros(m)] + [rng.uniform(self.u_lower, self.u_upper)
                                       for _ in range(starts)]
            best: Closest | None = None
            for u0 in guesses:
                sol = solver(x0=np.concatenate([u0, t_task]), p=t_req, lbx=lbx, ubx=ubx,
                             lbg=0.0, ubg=0.0)
                v = np.asarray(sol["x"]).ravel()
                # IPOPT may end a hair past a bound; any point of the box will do, as the
                # residual is re-checked at it.
                x, inside = self._finish(np.clip(v[:m], self.u_lower, self.u_upper))
                t = v[m:]
                residual = float(np.max(np.abs(np.asarray(self._h(self.to_u(x), t)))))
                if not inside or not residual <= RESIDUAL_TOL:
                    continue
                dist = float(np.linalg.norm(t - t_req))
                if best is None or dist < best.distance:
                    best = Closest(dict(zip(self.target_names, t_req.tolist(), strict=True)),
                                   dict(zip(self.target_names, t.tolist(), strict=True)),
                                   x, dist, residual, 0.0)
        if best is not None:
            best.seconds = time.perf_counter() - start
        return best

    def _closest_nlp(self) -> ca.Function:
        if self._closest_solver is None:
            t = ca.SX.sym("t", len(self.target_names))
            t_req = ca.SX.sym("t_req", len(self.target_names))
            g = ca.substitute(self.h, self.p, t)[self._ls_rows.tolist()]
            nlp = {"x": ca.vertcat(self.u, t), "p": t_req,
                   "f": ca.sumsqr((t - t_req) / TARGET_SCALE), "g": g}
            self._closest_solver = box_ipopt_solver("closest", nlp)
        return self._closest_solver

    def replan(self, targets: Mapping[str, float] | None = None,
               closest: bool = False) -> Solution:
        """Solve; when that fails, find the closest reachable targets.

        Reachable after all (the fast solve only failed from X*): re-solved from the
        least-squares point, or that point itself. Unreachable: raises
        :class:`TargetUnreachable` naming the closest reachable targets, unless ``closest``,
        which re-plans to them instead (``Solution.targets`` then says which).
        """
        sol = self.solve(targets)
        if sol.ok:
            return sol
        t_req = self.target_vector(targets)
        near = self.closest(targets)
        if near is not None:
            at_req = np.asarray(self._h(self.to_u(near.x), t_req)).ravel()
            if np.max(np.abs(at_req)) <= RESIDUAL_TOL:
                return self._polish(t_req, near)
        requested = dict(zip(self.target_names, t_req.tolist(), strict=True))
        if near is None:
            raise TargetUnreachable(self._message(requested, None, targets), requested, None)
        if not closest:
            raise TargetUnreachable(self._message(requested, near, targets), requested, near)
        return self._polish(np.array([near.targets[n] for n in self.target_names]), near)

    def _polish(self, t: np.ndarray, near: Closest) -> Solution:
        """Minimise J' at targets the least-squares point ``near`` reaches."""
        targets = dict(zip(self.target_names, t.tolist(), strict=True))
        for x0 in (None, near.x):
            sol = self.solve(targets, x0)
            if sol.ok:
                sol.seconds += near.seconds
                return sol
        # Targets on the edge of what the box reaches can leave the SQP without a
        # full-rank step; the least-squares point satisfies them, only J' is not minimal.
        residual = float(np.max(np.abs(np.asarray(self._h(self.to_u(near.x), t)))))
        status = "feasible" if residual <= RESIDUAL_TOL and self.in_box(near.x) else "failed"
        return self._result(t, near.x, status, "least-squares point", 0, near.seconds,
                            residual, None, "least-squares")

    def _message(self, requested: dict[str, float], near: Closest | None,
                 changed: Mapping[str, float] | None) -> str:
        kinds = self.problem.task.target_kinds
        names = [n for n in self.target_names if changed and n in changed] or \
            list(self.target_names)
        asked = ", ".join(f"{n} = {_fmt(requested[n], si_unit(kinds.get(n)))}"
                          for n in names)
        verb = "is" if len(names) == 1 else "are"
        head = f"{asked} {verb} not reachable inside the certified box"
        if near is None:
            return f"{head}; no reachable target was found near it (the box may be too small)"
        order = names + [n for n in self.target_names if n not in names]
        best = ", ".join(f"{n} = {_exact(near.targets[n], si_unit(kinds.get(n)))}"
                         for n in order)
        return f"{head}; closest reachable: {best} (use --closest to accept it)"

    # ------------------------------------------------------------------ outputs

    def output_rows(self, names: Sequence[str]) -> list[int]:
        """For each target name, the first equality component whose value it sets."""
        rows = []
        for name in names:
            if name not in self.default_targets:
                raise SpecError("--outputs", f"unknown target {name!r}",
                                f"valid targets: {', '.join(sorted(self.default_targets))}")
            hits = [r for r, c in enumerate(self.components) if c.entry == name]
            if not hits:
                raise SpecError("--outputs", f"target {name!r} sets no equality",
                                "name a target an equality uses")
            rows.append(hits[0])
        return rows

    def output_expr(self, names: Sequence[str]) -> ca.SX:
        """SX of the task outputs the targets ``names`` set, as functions of ``u`` only.

        An equality component reads ``value - target``; adding the target back gives the
        value (the foot's position, ...), which must then not depend on any target.
        """
        rows = self.output_rows(names)
        out = ca.vertcat(*[self.h[r] + self.p[self.target_names.index(n)]
                           for r, n in zip(rows, names, strict=True)])
        if ca.depends_on(out, self.p):
            raise SpecError("--outputs", "an output depends on the targets",
                            "name targets that an equality sets as value = target")
        return ca.substitute(out, self.p, ca.DM.zeros(self.p.numel()))

    def outputs(self, x: np.ndarray, names: Sequence[str] | None = None) -> dict[str, float]:
        """The task outputs (positions, ...) each target sets, at the motion X."""
        names = tuple(names or self.target_names)
        fun = ca.Function("outputs", [self.u], [self.output_expr(names)])
        values = np.asarray(fun(self.to_u(x))).ravel()
        return dict(zip(names, values.tolist(), strict=True))


def residual_graph(problem: Problem, x_star: np.ndarray, index: np.ndarray,
                   weights: np.ndarray | None = None, keep: Sequence[str] | None = None
                   ) -> tuple[ca.SX, ca.SX, ca.SX, list[tuple[str, str, float, float | str]]]:
    """Every equality residual as one SX graph of the moving parameters and the targets.

    X is X* with ``X[index] = X*[index] + weights * u`` (``u`` scaled), or, without
    ``weights``, ``X[index] = u`` (X units, for interval enclosures: the box's bounds are
    then used exactly as written, with no rounding in a change of variables). Returns
    ``(u, p, h, components)`` with ``p`` the targets in ``Problem.targets()`` order and one
    ``(equality label, component name, at, entry)`` per row of ``h``.
    """
    u = ca.SX.sym("u", len(index))
    names = problem.targets().names
    p = ca.SX.sym("p", len(names))
    targets = problem.targets().with_symbol(p)
    x = ca.SX(ca.DM(np.asarray(x_star, dtype=float)))
    for k, i in enumerate(index):
        x[int(i)] = u[k] if weights is None else float(x_star[i]) + float(weights[k]) * u[k]
    rows, comps = [], []
    for eq in problem.equalities:
        if keep is not None and eq.label not in keep:
            continue
        q, qd, _ = trajectory(problem, x, np.array([eq.at]))
        rows.append(eq.residual(q, qd, targets))
        for name, entry in zip(eq.components, eq.target_entries(), strict=True):
            comps.append((eq.label, name, eq.at, entry))
    # cse: CasADi shares nothing by default; the frame kinematics at one instant repeat
    # the same products for each component.
    h = ca.cse(ca.vertcat(*rows)) if rows else ca.SX(0, 1)
    return u, p, h, comps


@dataclass
class SampleSet:
    """Motions of the box that satisfy the other equalities, and their outputs."""

    x: np.ndarray  # (n, n_x)
    targets: list[dict[str, float]] = field(default_factory=list)


def sample_reachable(replanner: Replanner, n: int, seed: int = 0,
                     names: Sequence[str] | None = None) -> SampleSet:
    """``n`` targets reachable by construction: X drawn uniformly in the box, projected onto
    the equalities whose targets are not ``names`` (default: every target, so the equalities
    with constant values such as the kick speed), and the outputs of the projected X.

    The projection ``min ||u - u_drawn||^2 s.t. h_other(u) = 0, u in box`` is needed because
    a uniform X of the box does not keep, e.g., the foot's speed at contact: its contact
    point alone would not be a reachable target.
    """
    names = tuple(names or replanner.target_names)
    rows = set(replanner.output_rows(names))
    for name in names:  # every component a named target sets is free, not only the first
        rows |= {r for r, c in enumerate(replanner.components) if c.entry == name}
    other = [int(r) for r in replanner.moving_rows if int(r) not in rows]
    u, p = replanner.u, replanner.p
    u0 = ca.SX.sym("u0", u.numel())
    t0 = replanner.target_vector()
    g = ca.substitute(replanner.h, p, ca.DM(t0))[other] if other else ca.SX(0, 1)
    solver = sqp_solver("project", {"x": u, "p": u0, "f": ca.sumsqr(u - u0), "g": g})
    out_fun = ca.Function("outputs", [u], [replanner.output_expr(replanner.target_names)])
    rng = np.random.default_rng(seed)
    xs, targets = [], []
    tries = 0
    while len(xs) < n and tries < 20 * n:
        tries += 1
        draw = rng.uniform(replanner.u_lower, replanner.u_upper)
        sol = solver(x0=draw, p=draw, lbx=replanner.u_lower, ubx=replanner.u_upper,
                     lbg=0.0, ubg=0.0)
        x, inside = replanner._finish(np.asarray(sol["x"]).ravel())
        if not inside:
            continue
        values = np.asarray(out_fun(replanner.to_u(x))).ravel()
        t = dict(zip(replanner.target_names, values.tolist(), strict=True))
        if np.max(np.abs(replanner.residuals(x, t))) > RESIDUAL_TOL:
            continue
        xs.append(x)
        targets.append(t)
    return SampleSet(np.array(xs).reshape(len(xs), -1), targets)
