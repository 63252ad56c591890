"""Targets a box reaches by construction: its motions projected onto the other equalities."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from motionspec.replan.graph import RESIDUAL_TOL
from motionspec.replan.solver import Replanner
from motionspec.sip.ipopt import sqp_solver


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
