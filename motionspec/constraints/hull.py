"""Convex-hull rows shared by the joint position and velocity limits."""

from __future__ import annotations

import casadi as ca
import numpy as np

from motionspec.constraints.base import Inequality, LinearRows


def joint_entries(term: Inequality, vector: ca.SX) -> ca.SX:
    """The entries of a per-planned-joint ``vector`` (q, qd) for the term's joints, in its
    order: what sampling and reports read of a hull term (its rows are what is enforced)."""
    return ca.vertcat(*[vector[term.ctx.joints.index(j)] for j in term.joints])


def hull_rows(term: Inequality, deriv: int, scale_by_duration: bool,
              shrink: float = 0.0) -> LinearRows:
    """Rows bounding every Bernstein coefficient of ``d^deriv q / ds^deriv`` of each joint.

    The B-spline lies in the convex hull of its Bernstein coefficients on each piece, so
    bounding the coefficients bounds the curve for all s. For a time derivative of order k
    the bound is ``lower T^k <= c <= upper T^k``; only k <= 1 keeps that linear in X, so the
    ``T`` column carries ``-bound`` and the row's own bound becomes 0. ``shrink`` (a fraction
    of each limit's span) pulls both bounds inwards.
    """
    ctx = term.ctx
    n_free = ctx.basis.n_free
    pieces = ctx.basis.bernstein_matrices(deriv, term.spec.params.get("subdivisions", 1))
    rows, lower, upper, comp, where = [], [], [], [], []
    for c, joint in enumerate(term.joints):
        j = ctx.joints.index(joint)
        for matrix, piece in zip(pieces.matrices, pieces.intervals, strict=True):
            for coef in matrix:
                if not np.any(coef):
                    continue  # an identically zero coefficient (e.g. dq/ds at a clamped end)
                pad = shrink * (term.upper[c] - term.lower[c])
                for side, bound in ((-1.0, term.lower[c] + pad), (1.0, term.upper[c] - pad)):
                    row = np.zeros(ctx.n_x)
                    row[1 + j * n_free: 1 + (j + 1) * n_free] = side * coef
                    if scale_by_duration:
                        row[0] = -side * bound
                        rhs = 0.0
                    else:
                        rhs = side * bound
                    rows.append(row)
                    lower.append(-np.inf)
                    upper.append(rhs)
                    comp.append(c)
                    where.append(piece)
    return LinearRows(np.array(rows), np.array(lower), np.array(upper), tuple(comp), tuple(where))
