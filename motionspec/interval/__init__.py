"""Interval arithmetic over a CasADi SX instruction tape (hand-written, outward rounded).

:class:`IntervalFunction` compiles an SX ``Function`` once and encloses its outputs over many
boxes per call; :mod:`motionspec.interval.arith` holds the interval operations on numpy arrays.
Why the engine is hand-written and why it is sound: see :mod:`motionspec.interval.tape`.

Example::

    F = IntervalFunction(casadi.Function("g", [x], [casadi.cse(expr)]))
    lo_outs, hi_outs = F(x_lo, x_hi)        # x_lo, x_hi: (n_boxes, numel) arrays
"""

from motionspec.interval import arith
from motionspec.interval.arith import LIBM_ULPS, is_poisoned, resolve
from motionspec.interval.tape import IntervalFunction, TraceStep, op_name, supported_operations

__all__ = [
    "LIBM_ULPS",
    "IntervalFunction",
    "TraceStep",
    "arith",
    "is_poisoned",
    "op_name",
    "resolve",
    "supported_operations",
]
