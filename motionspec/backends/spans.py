"""The certificate rows ``g <= 0`` as functions of (u, X) on a knot span, for enclosures.

On knot span ``j`` the trajectory is one polynomial in the local time ``u`` in [0, 1]
(``s = s_lo + u h``), so every pointwise value is a branch-free SX expression of
``(u, X)``: interval arithmetic can enclose it over a time interval and a box of X, and its
derivatives in ``u`` and ``X`` give the mean-value and Taylor forms. Intervals must not
straddle a knot: each enclosure is computed with the function of the span it lies in.
"""

from __future__ import annotations

import hashlib
import itertools
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from motionspec.backends import smooth
from motionspec.interval import IntervalFunction
from motionspec.sip.problem import Problem


def span_coefficients(problem: Problem, span: int) -> np.ndarray:
    """The span's polynomial matrices (q, dq/ds, d2q/ds2 in the local time), flattened."""
    basis = problem.basis
    return np.concatenate([basis.span_polynomials(k)[span].ravel(order="F")
                           for k in range(3)])


def span_state(problem: Problem, poly: ca.SX, u: ca.SX, x: ca.SX) -> ca.SX:
    """``z = [q; dq/ds; d2q/ds2; T]`` at local time ``u``, from X (Horner).

    ``poly`` holds a span's polynomial matrices (:func:`span_coefficients`), so one
    function serves every span.
    """
    basis, n = problem.basis, len(problem.joints)
    coef = ca.reshape(x[1:], basis.n_free, n)  # column j: joint j's free coefficients
    parts, offset = [], 0
    for k in range(3):
        rows = basis.degree + 1 - k
        c = ca.mtimes(ca.reshape(poly[offset:offset + rows * basis.n_free], rows,
                                 basis.n_free), coef)  # (n_coef, n)
        offset += rows * basis.n_free
        acc = c[rows - 1, :]
        for m in range(rows - 2, -1, -1):
            acc = acc * u + c[m, :]
        parts.append(acc.T)
    return ca.vertcat(*parts, x[0])


@dataclass
class SpanFunctions:
    """Interval evaluators of the certificate rows on a span and their derivatives.

    Each takes inputs ``(u, X, poly)`` (boxes of shape (n, 1), (n, n_x) and the span's
    :func:`span_coefficients` as point intervals) and returns the values (``value``),
    ``dv/du`` (``d1``), ``d2v/du2`` (``d2``), ``dv/dX`` (``jac_x``), and over some entries of
    X ``dv/dX`` (``jac_subset``), its derivative along u (``jac_subset_du``) or the upper
    triangle of ``d2v/dX2`` (``hess_subset``).
    """

    problem: Problem
    _subset_cache: dict = field(default_factory=dict, repr=False)  # (name, moving) -> tape

    @cached_property
    def _symbols(self) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        u = ca.SX.sym("u")
        x = ca.SX.sym("X", self.problem.n_x)
        poly = ca.SX.sym("poly", len(span_coefficients(self.problem, 0)))
        certificate, _ = self.problem.certificate_function
        values = certificate(span_state(self.problem, poly, u, x))
        return u, x, poly, values

    @cached_property
    def _graph_digest(self) -> bytes:
        """SHA-256 of the values' graph in ``(u, X, poly)`` and of this module (which
        derives the tapes from it): with a tape's name and moving tuple, it names the tape
        exactly, so a change of task, robot, URDF, limits or derivation changes the key."""
        u, x, poly, values = self._symbols
        h = hashlib.sha256(ca.Function("span_values", [u, x, poly], [values])
                           .serialize().encode())
        h.update(Path(__file__).read_bytes())
        return h.digest()

    def _interval(self, name: str, expr_of, moving: tuple[int, ...] = ()) -> IntervalFunction:
        """The tape of ``expr_of(u, X, values)``, from the disk cache of tapes when it holds
        it: building one (derivatives, CSE, tape compilation) takes 0.2-4 s on the kick,
        paid again by every process otherwise."""
        u, x, poly, values = self._symbols
        key = hashlib.sha256(self._graph_digest + repr((name, moving)).encode()).hexdigest()
        return IntervalFunction.cached(key, lambda: ca.Function(
            name, [u, x, poly], [ca.cse(expr_of(u, x, values))]))

    def _subset(self, name: str, moving: tuple[int, ...], expr_of) -> IntervalFunction:
        """:meth:`_interval` of a function of the entries ``moving``, built once per tuple."""
        key = (name, moving)
        if key not in self._subset_cache:
            self._subset_cache[key] = self._interval(name, expr_of, moving)
        return self._subset_cache[key]

    @cached_property
    def value(self) -> IntervalFunction:
        return self._interval("value", lambda u, x, v: v)

    @cached_property
    def d1(self) -> IntervalFunction:
        # Forward mode along u: tighter enclosures than reverse mode (design notes).
        return self._interval("d1", lambda u, x, v: ca.jtimes(v, u, ca.SX(1)))

    @cached_property
    def d2(self) -> IntervalFunction:
        return self._interval(
            "d2", lambda u, x, v: ca.jtimes(ca.jtimes(v, u, ca.SX(1)), u, ca.SX(1)))

    @cached_property
    def jac_x(self) -> IntervalFunction:
        return self._interval("jac_x", lambda u, x, v: ca.jacobian(v, x))

    def jac_subset(self, moving: tuple[int, ...]) -> IntervalFunction:
        """``dv/dX[moving]``: the mean-value form needs only the parameters that move."""
        return self._subset("jac_sub", moving,
                            lambda u, x, v: ca.jacobian(v, x[list(moving)]))

    def jac_subset_du(self, moving: tuple[int, ...]) -> IntervalFunction:
        """``d/du dv/dX[moving]`` (forward mode, as ``d1``): the mean value in time of the
        slope the second-order form in X takes at the box's centre."""
        return self._subset(
            "jac_sub_du", moving,
            lambda u, x, v: ca.jtimes(ca.jacobian(v, x[list(moving)]), u, ca.SX(1)))

    def hess_subset(self, moving: tuple[int, ...]) -> IntervalFunction:
        """``d2v/(dX_i dX_j)`` for ``i <= j`` in ``moving``: one column per pair, in the order
        of :func:`upper_pairs` (the Hessian is symmetric, the lower triangle adds nothing).

        About 3x the instructions of ``jac_subset`` for six entries on the kick, so it is
        built only for the second-order form in X, once per moving tuple.
        """
        def upper(u, x, v):
            xs = x[list(moving)]
            grad = ca.jacobian(v, xs)
            return ca.horzcat(*[ca.jacobian(grad[:, i], xs[i:]) for i in range(len(moving))])

        return self._subset("hess_sub", moving, upper)

    @cached_property
    def branches(self) -> smooth.Branches:
        """The rows holding an operation not in :data:`~motionspec.backends.smooth.SAFE`,
        and the branch nodes that decide where they may take derivative-based forms."""
        fun, _ = self.problem.certificate_function
        rows = np.flatnonzero(smooth.unsafe_rows(fun))
        return smooth.Branches.of(self._symbols[3], rows)

    @cached_property
    def guards(self) -> IntervalFunction:
        """The enclosures of :attr:`branches`' guard expressions (one output, a column).

        Its cache key adds the source of :mod:`~motionspec.backends.smooth`, which derives
        the guards from the graph.
        """
        digest = hashlib.sha256(Path(smooth.__file__).read_bytes()).hexdigest()[:16]
        guards = self.branches.guards
        return self._interval(f"guards_{digest}", lambda u, x, v: ca.vertcat(*guards))

    @cached_property
    def point(self) -> ca.Function:
        """Float evaluation ``(u, X, poly) -> values`` (for samples and counterexamples)."""
        u, x, poly, values = self._symbols
        return ca.Function("point", [u, x, poly], [values])


def upper_pairs(k: int) -> list[tuple[int, int]]:
    """The ``(i, j)``, ``i <= j < k``, of :meth:`SpanFunctions.hess_subset`'s columns."""
    return [(i, j) for i in range(k) for j in range(i, k)]


def span_of(problem: Problem, s_lo: float, s_hi: float) -> int:
    """Index of the knot span holding [s_lo, s_hi]; raises if the interval straddles a knot."""
    for j, (lo, hi) in enumerate(problem.basis.spans):
        if lo <= s_lo and s_hi <= hi:
            return j
    raise ValueError(f"time interval [{s_lo}, {s_hi}] straddles a knot; split it at the knots")


def local_time(problem: Problem, span: int, s_lo: np.ndarray,
               s_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``u`` bounds of s-intervals on ``span``, rounded outward (covering a bit more time)."""
    lo, hi = problem.basis.spans[span]
    h = hi - lo
    u_lo = np.nextafter(np.nextafter((np.asarray(s_lo) - lo) / h, -np.inf), -np.inf)
    u_hi = np.nextafter(np.nextafter((np.asarray(s_hi) - lo) / h, np.inf), np.inf)
    return u_lo, u_hi


def partition(problem: Problem, k: int) -> np.ndarray:
    """About ``k`` equal time intervals, split at the knots and at the inequalities' window
    edges (``problem.time_breaks``): array (K, 2) of s."""
    spans = problem.basis.spans
    per = max(1, round(k / len(spans)))
    breaks = problem.time_breaks
    out = []
    for lo, hi in spans:
        edges = np.linspace(lo, hi, per + 1)
        inside = breaks[(breaks > lo) & (breaks < hi)]
        edges = np.union1d(edges, inside)
        out.extend(itertools.pairwise(edges))
    return np.array(out)
