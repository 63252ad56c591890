"""Every equality residual of a task as one SX graph of a box's moving parameters and the
targets, its components, and the residual a re-planned motion may leave."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from motionspec.sip.nlp import trajectory
from motionspec.sip.problem import Problem

#: Worst equality residual accepted after a solve (m for positions, m/s for velocities).
RESIDUAL_TOL = 1e-6


@dataclass(frozen=True)
class Component:
    """One scalar equality component: ``value(X) = entry`` at normalised time ``at``."""

    equality: str  # the equality's label (its ``name`` in the task)
    name: str  # e.g. "L_SOLE.position.x"
    at: float
    entry: float | str  # a constant (SI) or a target name
    moving: bool  # depends on the moving parameters (kept in the NLP)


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
