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
    coefs = np.vstack(pieces.matrices)
    piece_of = [piece for matrix, piece in zip(pieces.matrices, pieces.intervals, strict=True)
                for _ in range(len(matrix))]
    nonzero = np.flatnonzero(np.any(coefs != 0, axis=1))  # dq/ds at a clamped end is 0
    side = np.tile([-1.0, 1.0], len(nonzero))  # per coefficient: its lower, then upper row
    blocks, upper, comp, where = [], [], [], []
    for c, joint in enumerate(term.joints):
        j = ctx.joints.index(joint)
        pad = shrink * (term.upper[c] - term.lower[c])
        bound = np.tile([term.lower[c] + pad, term.upper[c] - pad], len(nonzero))
        rows = np.zeros((len(side), ctx.n_x))
        rows[:, 1 + j * n_free: 1 + (j + 1) * n_free] = side[:, None] * np.repeat(
            coefs[nonzero], 2, axis=0)
        if scale_by_duration:
            rows[:, 0] = -side * bound
            upper.append(np.zeros(len(side)))
        else:
            upper.append(side * bound)
        blocks.append(rows)
        comp += [c] * len(side)
        where += [piece_of[i] for i in nonzero for _ in range(2)]
    upper_all = np.concatenate(upper) if upper else np.zeros(0)
    return LinearRows(np.vstack(blocks) if blocks else np.zeros((0, ctx.n_x)),
                      np.full(len(upper_all), -np.inf), upper_all, tuple(comp), tuple(where))
