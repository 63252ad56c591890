"""The re-planner of a certified box (:class:`Replanner`): the NLP built once, and the SQP
solve of the millisecond path."""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from motionspec.boxdoc import BoxParameter, bounds_of_parameters
from motionspec.errors import Origin, SpecError
from motionspec.recheck import Recheck
from motionspec.replan.buffered import _Buffered
from motionspec.replan.closest import ClosestTargets
from motionspec.replan.file import FromBoxFile
from motionspec.replan.graph import RESIDUAL_TOL, Component, residual_graph
from motionspec.replan.outputs import TaskOutputs
from motionspec.replan.rank import refuse_over_constrained, row_dependence
from motionspec.replan.solution import Solution
from motionspec.replan.targets import target_vector
from motionspec.sip.ipopt import sqp_solver
from motionspec.sip.problem import Problem

#: A solution past the box by at most this (rad, or s for the duration) is clipped into it:
#: the solver works in scaled units, and scaling back can cross a bound by a few ulps.
BOX_SLACK = 1e-12


class Replanner(FromBoxFile, ClosestTargets, TaskOutputs):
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
        self._range_solver: tuple[int, ca.Function] | None = None  # (target index, solver)

    # ------------------------------------------------------------------ construction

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
        t0 = np.array([self.default_targets[n] for n in self.target_names])
        structural, moving, depends_p = row_dependence(h, u, p, self.u_lower, self.u_upper, t0)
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
        refuse_over_constrained(self.components, self.moving_rows, m,
                                str(self.source or "box"))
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

    # ------------------------------------------------------------------ helpers

    @property
    def labels(self) -> tuple[str, ...]:
        """Names of the moving parameters (``joint[i]``, or ``T``)."""
        return tuple(p.label for p in self.parameters)

    def target_vector(self, targets: Mapping[str, float] | None = None) -> np.ndarray:
        """The full target vector (``target_names`` order): the box's plan's, with ``targets``
        changed; unknown names are a :class:`SpecError` listing the valid ones."""
        return target_vector(self.default_targets, self.target_names, targets)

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
