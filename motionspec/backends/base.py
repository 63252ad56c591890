"""The backend interface: bounds of every certificate row over time intervals.

Given a box of the decision vector ``[x_lo, x_hi]`` (equal for a point) and time intervals
``[s_lo, s_hi]`` (each inside one knot span), a backend returns lower and upper bounds of
each certificate row ``g`` (torque minus its limit, ZMP moments, ...; ``g <= 0`` is safe) per
interval. ``verified`` says whether
the bounds are rigorous enclosures (interval, taylor) or mere samples (grid).

Backends are plugins registered under the ``motionspec.backends`` entry point group;
each is a class constructed from a compiled :class:`~motionspec.sip.problem.Problem`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np

from motionspec.backends.spans import SpanFunctions, local_time, span_coefficients, span_of
from motionspec.evaluate import map_call
from motionspec.sip.problem import Problem


@dataclass(frozen=True)
class Enclosure:
    """Per interval (rows) and certificate row (columns): bounds of ``g``."""

    intervals: np.ndarray  # (K, 2) normalised time
    lower: np.ndarray  # (K, n_comp)
    upper: np.ndarray  # (K, n_comp)
    verified: bool
    #: (K, n_comp) lower bounds of ``g`` at each piece's centre (the middle of its interval,
    #: its box's centre), where the backend evaluated them anyway (taylor), else None: the
    #: certify core checks them against ``upper`` (a guard, not part of the proof).
    centre: np.ndarray | None = None


def outward(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One ulp outward: covers the rounding of one float operation (round to nearest)."""
    return np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)


class Backend:
    """Base of the evaluation backends; subclasses implement :meth:`_enclose_span`."""

    name: ClassVar[str]
    verified: ClassVar[bool]

    def __init__(self, problem: Problem, options: dict | None = None) -> None:
        self.problem = problem
        self.options = dict(options or {})

    @cached_property
    def functions(self) -> SpanFunctions:
        return SpanFunctions(self.problem)

    def bound(self, span: int, boxes: int = 1) -> _Bound:
        """The functions of ``span``, for ``boxes`` boxes per call."""
        poly = span_coefficients(self.problem, span)
        return _Bound(self.functions, np.broadcast_to(poly, (boxes, len(poly))))

    @property
    def n_components(self) -> int:
        """Number of certificate rows ``g <= 0`` (see ``Inequality.certificate_rows``)."""
        return len(self.problem.certificate_function[1].labels)

    def enclose(self, x_lo: np.ndarray, x_hi: np.ndarray, intervals: np.ndarray) -> Enclosure:
        """Bounds of ``g`` over each interval, for every X in the box.

        The box is one (n_x,) pair for all intervals, or one row per interval (K, n_x).
        """
        intervals = np.asarray(intervals, dtype=float).reshape(-1, 2)
        x_lo = tile(x_lo, len(intervals))
        x_hi = tile(x_hi, len(intervals))
        lower = np.empty((len(intervals), self.n_components))
        upper = np.empty_like(lower)
        centre: np.ndarray | None = None
        owner = np.array([span_of(self.problem, a, b) for a, b in intervals], dtype=int)
        for j in np.unique(owner):
            rows = np.flatnonzero(owner == j)
            u_lo, u_hi = local_time(self.problem, j, intervals[rows, 0], intervals[rows, 1])
            lo, hi, at_centre = self._enclose_span_and_centre(
                self.bound(j, len(rows)), u_lo, u_hi, x_lo[rows], x_hi[rows])
            lower[rows], upper[rows] = lo, hi
            if at_centre is not None:
                if centre is None:
                    centre = np.full_like(lower, -np.inf)
                centre[rows] = at_centre
        return Enclosure(intervals, lower, upper, self.verified, centre)

    def _enclose_span_and_centre(self, fun, u_lo, u_hi, x_lo, x_hi):
        """:meth:`_enclose_span` and, if the backend has them at no cost, lower bounds of the
        rows at each piece's centre (else None)."""
        return (*self._enclose_span(fun, u_lo, u_hi, x_lo, x_hi), None)

    def _enclose_span(self, fun: SpanFunctions, u_lo: np.ndarray, u_hi: np.ndarray,
                      x_lo: np.ndarray, x_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError


class _Bound:
    """The span functions with one span's polynomial already supplied (as point boxes)."""

    def __init__(self, functions: SpanFunctions, poly: np.ndarray) -> None:
        self._f, self._poly = functions, poly

    def _call(self, fun, lo, hi):
        return fun([*lo, self._poly], [*hi, self._poly])

    def value(self, lo, hi):
        return self._call(self._f.value, lo, hi)

    def d1(self, lo, hi):
        return self._call(self._f.d1, lo, hi)

    def d2(self, lo, hi):
        return self._call(self._f.d2, lo, hi)

    def guards(self, lo, hi):
        return self._call(self._f.guards, lo, hi)

    def jac_x(self, lo, hi, moving: tuple[int, ...] | None = None):
        fun = self._f.jac_x if moving is None else self._f.jac_subset(moving)
        return self._call(fun, lo, hi)

    def jac_x_du(self, lo, hi, moving: tuple[int, ...]):
        return self._call(self._f.jac_subset_du(moving), lo, hi)

    def hess_x(self, lo, hi, moving: tuple[int, ...]):
        return self._call(self._f.hess_subset(moving), lo, hi)

    def point(self, u, x) -> np.ndarray:
        """Float values (n_comp, n) at local times ``u`` (1, n) for X columns ``x`` (n_x, n):
        ``point.map(n)``'s, called without converting to and from DMs (:func:`map_call`)."""
        n = np.shape(u)[1]
        args = [np.reshape(u, (n, 1)), np.asarray(x, dtype=float).T,
                np.tile(self._poly[:1], (n, 1))]
        return map_call(self._f.point, [args])[0].T


def tile(x: np.ndarray, n: int) -> np.ndarray:
    """A decision vector repeated as ``n`` rows (one per box); rows are kept as they are."""
    x = np.asarray(x, dtype=float)
    return np.broadcast_to(x, (n, x.shape[-1]))
