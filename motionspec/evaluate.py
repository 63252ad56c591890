"""Numeric evaluation of a motion: every inequality at given instants, margins per family.

A margin is ``min(upper - value, value - lower)`` (in the constraint's unit): positive means
satisfied with that much room, negative is a violation of that size.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from motionspec.sip.problem import Problem


@dataclass(frozen=True)
class Margins:
    """Worst margin per constraint family over a set of instants, and where it occurs."""

    worst: dict[str, float]
    where: dict[str, tuple[str, float]]  # family -> (component, s)
    violations: dict[str, int]  # family -> number of (instant, component) pairs violated
    samples: int
    units: dict[str, str]

    def as_dict(self) -> dict:
        return {
            family: {"worst_margin": self.worst[family], "component": self.where[family][0],
                     "s": self.where[family][1], "violations": self.violations[family],
                     "unit": self.units[family]}
            for family in self.worst
        } | {"samples": self.samples}


def state_values(problem: Problem, x: np.ndarray, s: np.ndarray) -> dict[str, np.ndarray]:
    """Per inequality term label, values (len(s) x components) at normalised instants."""
    s = np.asarray(s, dtype=float)
    duration, p_free = problem.split(x)
    q, qd, _ = problem.basis.evaluate(p_free, duration, s)
    out: dict[str, np.ndarray] = {}
    point = problem.point_function
    b = [problem.basis.basis_matrix(s, k) for k in range(3)]
    z = np.hstack([b[0] @ p_free.T, b[1] @ p_free.T, b[2] @ p_free.T,
                   np.full((len(s), 1), duration)]).T if len(s) else None
    pointwise = np.asarray(point.map(len(s))(z)[0]).T if z is not None else None
    offset = 0
    for term in problem.inequalities:
        n = len(term.components)
        if term.family == "position" and term.linear:
            idx = [problem.joints.index(j) for j in term.joints]
            out[term.label] = q[idx].T
        elif term.family == "velocity" and term.linear:
            idx = [problem.joints.index(j) for j in term.joints]
            out[term.label] = qd[idx].T
        else:
            out[term.label] = pointwise[:, offset:offset + n]
            offset += n
    return out


def margins(problem: Problem, x: np.ndarray, s: np.ndarray) -> Margins:
    """Worst margin of each family over the instants ``s``."""
    values = state_values(problem, x, s)
    worst: dict[str, float] = {}
    where: dict[str, tuple[str, float]] = {}
    count: dict[str, int] = {}
    units: dict[str, str] = {}
    s = np.asarray(s, dtype=float)
    for term in problem.inequalities:
        v = values[term.label]
        m = np.minimum(term.upper - v, v - term.lower)
        m = np.where(term.active(s)[:, None], m, np.inf)  # outside its window: free
        if not np.isfinite(m).any():
            continue
        i, c = np.unravel_index(int(np.argmin(m)), m.shape)
        fam = term.family
        units[fam] = term.unit
        if fam not in worst or m[i, c] < worst[fam]:
            worst[fam] = float(m[i, c])
            where[fam] = (term.components[c], float(s[i]))
        count[fam] = count.get(fam, 0) + int(np.sum(m < 0))
    return Margins(worst, where, count, len(s), units)


def equality_residuals(problem: Problem, x: np.ndarray,
                       targets: dict[str, float] | None = None) -> list[dict]:
    """Residual of every equality component at the solution (m, m/s, ...)."""
    tg = problem.targets(targets)
    tg.symbol = ca.DM(tg.values)
    out = []
    duration, p_free = problem.split(x)
    for eq in problem.equalities:
        q, qd, _ = problem.basis.evaluate(p_free, duration, np.array([eq.at]))
        res = np.asarray(ca.DM(eq.residual(q, qd, tg))).ravel()
        out.append({"name": eq.label, "at": eq.at, "components": list(eq.components),
                    "residual": res.tolist()})
    return out
