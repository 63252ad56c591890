"""The closest reachable targets of a box (least squares inside it, IPOPT), and re-planning
that falls back on them when the fast solve fails."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import casadi as ca
import numpy as np

from motionspec.errors import TargetUnreachable
from motionspec.replan.graph import RESIDUAL_TOL
from motionspec.replan.solution import Closest, Solution
from motionspec.sip.ipopt import box_ipopt_solver
from motionspec.spec.units import si_unit

#: The least-squares closest-target problem measures targets in units of 1e-3 SI (mm, mm/s):
#: its objective is then O(1) for the displacements that matter, which IPOPT's relative
#: tolerances need.
TARGET_SCALE = 1e-3


def _fmt(value: float, unit: str) -> str:
    return f"{value:.4g} {unit}".rstrip()


def _exact(value: float, unit: str) -> str:
    """The shortest text that reads back as the same float: a printed target can be pasted
    into ``--set`` and means exactly what was found reachable."""
    return f"{float(value)!r} {unit}".rstrip()


def _inward(lo: float, hi: float, unit: str) -> str:
    """``[lo, hi]`` to 4 significant digits rounded inwards, so that both printed ends are
    inside the interval (pasted into ``--set``, each re-plans); exact when that empties it."""
    def rounded(v: float, up: bool) -> float:
        if v == 0.0 or not math.isfinite(v):
            return v
        scale = 10.0 ** (3 - math.floor(math.log10(abs(v))))
        return (math.ceil(v * scale) if up else math.floor(v * scale)) / scale

    a, b = rounded(lo, True), rounded(hi, False)
    if not (lo <= a <= b <= hi):
        a, b = lo, hi
    return f"[{_exact(a, unit)}, {_exact(b, unit)}]"


class ClosestTargets:
    """:class:`~motionspec.replan.Replanner`'s closest-target search and its fallback."""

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

    def target_range(self, name: str, targets: Mapping[str, float] | None = None
                     ) -> tuple[float, float] | None:
        """The interval of target ``name`` the box re-plans with every other target held at
        ``targets`` (default the box's own) and every held equality kept: the least and the
        largest value by IPOPT from X* at the box's targets, each checked (its residual at
        a point of the box). None when neither end converges (no motion of the box meets
        the other targets)."""
        t_req = self.target_vector(targets)
        k = self.target_names.index(name)
        m = len(self.index)
        ends: list[float] = []
        with self._lock:
            solver = self._range_nlp(k)
            lbx = np.concatenate([self.u_lower, t_req])
            ubx = np.concatenate([self.u_upper, t_req])
            lbx[m + k], ubx[m + k] = -np.inf, np.inf
            t0 = t_req.copy()
            t0[k] = self.default_targets[name]
            for sign in (1.0, -1.0):
                sol = solver(x0=np.concatenate([np.zeros(m), t0]), p=sign, lbx=lbx, ubx=ubx,
                             lbg=0.0, ubg=0.0)
                v = np.asarray(sol["x"]).ravel()
                x, inside = self._finish(np.clip(v[:m], self.u_lower, self.u_upper))
                t = np.where(np.arange(len(t0)) == k, v[m + k], t_req)
                residual = float(np.max(np.abs(np.asarray(self._h(self.to_u(x), t)))))
                if inside and residual <= RESIDUAL_TOL:
                    ends.append(float(v[m + k]))
        return (min(ends), max(ends)) if ends else None

    def _range_nlp(self, k: int) -> ca.Function:
        """min sign * t_k subject to the held equalities, u in the box (one per target: the
        objective's target differs, the graph is the closest-target one)."""
        cached = self._range_solver
        if cached is not None and cached[0] == k:
            return cached[1]
        t = ca.SX.sym("t", len(self.target_names))
        sign = ca.SX.sym("sign")
        g = ca.substitute(self.h, self.p, t)[self._ls_rows.tolist()]
        nlp = {"x": ca.vertcat(self.u, t), "p": sign, "f": sign * t[k] / TARGET_SCALE, "g": g}
        solver = box_ipopt_solver("target_range", nlp)
        self._range_solver = (k, solver)
        return solver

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
        return (f"{head}; closest reachable: {best} (use --closest to accept it)"
                + self._why(requested, near, names))

    def _why(self, requested: dict[str, float], near: Closest, names: list[str]) -> str:
        """What stops the box: the faces its closest motion stands on, the range of the
        first requested target with the others held, the equalities held besides the ones
        that carry the requested targets, and the commands that would say or do more."""
        kinds = self.problem.task.target_kinds
        parts = []
        u = self.to_u(near.x)
        span = np.maximum(self.u_upper - self.u_lower, 1e-300)
        low = u - self.u_lower <= 1e-6 * span
        high = self.u_upper - u <= 1e-6 * span
        faces = [f"{p.label} at its {'lower' if low[k] else 'upper'} bound"
                 for k, p in enumerate(self.parameters) if low[k] or high[k]]
        if faces:
            shown = ", ".join(faces[:4]) + (f" and {len(faces) - 4} more" if len(faces) > 4
                                             else "")
            parts.append(f"the closest motion stands on the box's faces {shown}")
        # The range of a target the request moves (one asked at its box value says nothing).
        moved = [n for n in names if requested[n] != self.default_targets[n]]
        name = (moved or names)[0]
        held = {n: requested[n] for n in self.target_names if n != name}
        span_t = self.target_range(name, held)
        unit = si_unit(kinds.get(name))
        others = " with the other targets as asked" if held else ""
        if span_t is None:
            parts.append(f"no motion of the box keeps the held equalities{others}")
        else:
            parts.append(f"{name} re-plans in {_inward(*span_t, unit)}{others}")
        carrying = {c.equality for c in self.components if c.entry in names}
        extra = sorted({c.equality for c in self.components if c.moving} - carrying)
        if extra:
            parts.append(f"held besides {', '.join(sorted(carrying))}: {', '.join(extra)} "
                         f"(--equalities {','.join(sorted(carrying))} re-plans without them; "
                         "motionspec reach maps what the box reaches either way)")
        return "; " + "; ".join(parts) if parts else ""
