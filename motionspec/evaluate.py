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
    """Per inequality term label, values (len(s) x components) at normalised instants.

    Every term is read the same way: its ``state_values`` at each instant (through the
    problem's compiled functions). A linear term without ``state_values`` is sampled as its
    rows ``A X`` instead (one column per row, constant in time; see :func:`bounds_of`).
    """
    s = np.asarray(s, dtype=float)
    duration, p_free = problem.split(x)
    b = [problem.basis.basis_matrix(s, k) for k in range(3)]
    z = np.hstack([b[0] @ p_free.T, b[1] @ p_free.T, b[2] @ p_free.T,
                   np.full((len(s), 1), duration)]).T if len(s) else None
    columns = {"pointwise": problem.sampling_function, "linear": problem.linear_value_function}
    tables = {}
    for kind, fun in columns.items():
        tables[kind] = (np.asarray(fun.map(len(s)).call([z])[0]).T if z is not None
                        else np.zeros((0, fun.size1_out(0))))
    offsets = {"pointwise": 0, "linear": 0}
    out: dict[str, np.ndarray] = {}
    for term in problem.inequalities:
        if term.linear and problem.linear_rows_only(term):
            rows = term.linear_rows()
            out[term.label] = np.tile(rows.A @ np.asarray(x, dtype=float), (len(s), 1))
            continue
        kind = "linear" if term.linear else "pointwise"
        n = len(term.components)
        out[term.label] = tables[kind][:, offsets[kind]:offsets[kind] + n]
        offsets[kind] += n
    return out


def bounds_of(problem: Problem, term) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(component names, lower, upper) of the columns :func:`state_values` gives a term."""
    if term.linear and problem.linear_rows_only(term):
        rows = term.linear_rows()
        names = tuple(f"{term.components[c]} (row {r})" for r, c in enumerate(rows.component))
        return names, rows.lower, rows.upper
    return term.components, term.lower, term.upper


def margins(problem: Problem, x: np.ndarray, s: np.ndarray,
            pointwise_only: bool = False) -> Margins:
    """Worst margin of each family over the instants ``s`` (``pointwise_only``: leave out
    the linear terms, which their rows prove exactly)."""
    values = state_values(problem, x, s)
    worst: dict[str, float] = {}
    where: dict[str, tuple[str, float]] = {}
    count: dict[str, int] = {}
    units: dict[str, str] = {}
    s = np.asarray(s, dtype=float)
    for term in problem.inequalities:
        if pointwise_only and term.linear:
            continue
        names, lower, upper = bounds_of(problem, term)
        v = values[term.label]
        m = np.minimum(upper - v, v - lower)
        m = np.where(term.active(s)[:, None], m, np.inf)  # outside its window: free
        if not np.isfinite(m).any():
            continue
        i, c = np.unravel_index(int(np.argmin(m)), m.shape)
        fam = term.family
        units[fam] = term.unit
        if fam not in worst or m[i, c] < worst[fam]:
            worst[fam] = float(m[i, c])
            where[fam] = (names[c], float(s[i]))
        count[fam] = count.get(fam, 0) + int(np.sum(m < 0))
    return Margins(worst, where, count, len(s), units)


def equality_residuals(problem: Problem, x: np.ndarray,
                       targets: dict[str, float] | None = None) -> list[dict]:
    """Residual of every equality component at the solution (m, m/s, ...)."""
    tg = problem.targets(targets)
    tg = tg.with_symbol(ca.DM(tg.values))
    out = []
    duration, p_free = problem.split(x)
    for eq in problem.equalities:
        q, qd, _ = problem.basis.evaluate(p_free, duration, np.array([eq.at]))
        res = np.asarray(ca.DM(eq.residual(q, qd, tg))).ravel()
        out.append({"name": eq.label, "at": eq.at, "components": list(eq.components),
                    "residual": res.tolist()})
    return out
