"""Outward-rounded interval operations on numpy arrays of lower and upper bounds.

Every function takes the bounds of its operands as numpy arrays (any broadcastable shapes;
one element per box) and returns ``(lo, hi)``: an enclosure of the exact range of the real
operation over the operand intervals. The rules that make the enclosures sound:

* **Outward rounding.** After every inexact operation the lower bound is moved down and the
  upper bound up by ``|x| * 2**-52 + 2**-900`` (:func:`down`, :func:`up`). That is at least one
  ulp of ``x``, and the step itself is computed so that the result is at or beyond the
  neighbouring float in *any* rounding mode, so it covers the <= 1 ulp error of a correctly
  rounded ``+ - * /`` even if some library switched the FPU rounding mode. The absolute term
  only needs to be >= 2**-1074 (one subnormal step); it is 2**-900, a normal number, because
  the bounds of values that are exactly 0 would otherwise be subnormals, and arithmetic on
  subnormals is ~15x slower on x86 (measured: a dynamics tape ran 5x slower). The cost is a
  width of ~1e-271 around zeros.
* **libm slack.** numpy's transcendental functions (sin, cos, exp, log, tanh, pow, ...) are not
  correctly rounded: glibc's own tables list errors of 1-2 ulp on x86-64, and numpy's AVX-512
  kernels (from Intel's SVML, numpy PR #19478) up to 4 ulp. Their results are widened by
  :data:`LIBM_ULPS` = 16 ulps instead (:func:`down_libm`, :func:`up_libm`), which costs ~4e-15
  relative width; the test suite measures the actual error on the running machine and fails
  if it ever exceeds half of that allowance.
* **Monotone pieces.** A function is evaluated at the end points only where it is monotone on
  the whole interval; sin/cos first test, conservatively, whether the interval may contain a
  critical point (see :func:`sin`), tan whether it may contain a pole, even functions (sq, cosh,
  even powers) use the mignitude/magnitude of the interval.
* **Undefined results are poison, never bounds.** A NaN in either bound marks an interval as
  *poisoned*: the value is unknown or undefined somewhere in the box. Every operation maps a
  poisoned operand to a poisoned result (numpy's ``minimum``/``maximum`` propagate NaN; the
  branchy operations check explicitly), and the following produce poison themselves:

  - a domain violation anywhere in the operand interval (sqrt or pow of negatives, log of
    values <= 0, asin/acos outside [-1, 1], tan at a pole, ``0**negative``);
  - division (or ``inv``) by an interval that contains 0 - the enclosure is the whole real line,
    but it is marked undefined rather than ``[-inf, inf]`` so that a bounded function applied
    later (sin, tanh, a comparison) cannot turn the undefined point back into a finite bound;
  - ``0 * inf`` and ``inf / inf`` inside ``mul``/``div`` (reachable only with unbounded operands):
    treated as the whole line, not as 0; conservative, and it costs no time on finite boxes;
  - a lower bound that overflows to ``+inf`` (or an upper bound to ``-inf``).

  A subnormal result is not a problem for soundness (the absolute step covers it), only for
  speed.

  :func:`resolve` turns poison into the whole line ``[-inf, inf]``;
  :class:`motionspec.interval.IntervalFunction` does that at its outputs.

Exact operations (neg, fabs, fmin, fmax, floor, ceil, sign, comparisons, if_else_zero) return
exact bounds; ``twice`` is exact except on overflow, where it saturates the lower bound at the
largest float (still a valid enclosure of a real number beyond it).

Operands must be valid intervals (``lo <= hi``, ``lo < inf``, ``hi > -inf``) or poisoned.
numpy may warn about invalid values on poisoned or out-of-domain input; wrap calls in
``np.errstate(invalid="ignore", divide="ignore", over="ignore")`` (the tape interpreter does).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

__all__ = [
    "ABS_STEP",
    "EPS",
    "LIBM_ULPS",
    "MAX",
    "Array",
    "Interval",
    "acos",
    "add",
    "asin",
    "atan",
    "atan2",
    "ceil",
    "cos",
    "cosh",
    "div",
    "div_const",
    "down",
    "down_libm",
    "eq",
    "exp",
    "expm1",
    "fabs",
    "floor",
    "fmax",
    "fmin",
    "hypot",
    "identity",
    "if_else_zero",
    "inv",
    "is_poisoned",
    "le",
    "log",
    "log1p",
    "logic_and",
    "logic_not",
    "logic_or",
    "lt",
    "mul",
    "mul_const",
    "ne",
    "neg",
    "pow",
    "pow_int",
    "pow_real",
    "resolve",
    "sign",
    "sin",
    "sinh",
    "sq",
    "sqrt",
    "sub",
    "tan",
    "tanh",
    "twice",
    "up",
    "up_libm",
]

Array = npt.NDArray[np.float64]
Interval = tuple[Array, Array]

#: Relative outward step (one ulp: 2**-52) and absolute outward step (see the module docstring:
#: any value >= 2**-1074 is sound; a normal number keeps zeros' bounds out of the subnormals).
EPS = 2.0**-52
ABS_STEP = 2.0**-900
#: Slack, in ulps, allowed for numpy's (not correctly rounded) transcendental functions.
LIBM_ULPS = 16
_LIBM_REL = LIBM_ULPS * EPS
_LIBM_ABS = LIBM_ULPS * ABS_STEP
MAX = float(np.finfo(np.float64).max)

_NAN = math.nan
_INF = math.inf
# Floats just above pi and pi/2 (the nearest floats are below the true values).
_PI_HI = math.nextafter(math.pi, _INF)
_HALF_PI_HI = math.nextafter(math.pi / 2, _INF)
# The float nearest to 1/(2*pi) and 1/pi; their own error is covered by the margins below.
_INV_2PI = 1.0 / (2.0 * math.pi)
_INV_PI = 1.0 / math.pi
# Margins (in turns) of the critical-point test of sin/cos/tan. The computed phase
# t = fl(x * fl(1/(2*pi))), shifted by c and by the margin, is off by at most ~4 ulps of t,
# i.e. |t| * 9e-16, in any rounding mode: the relative margin is 11x that, the absolute one
# covers small |t|. Including a critical point that lies just outside the interval costs
# (2*pi*margin)**2 / 2 in width: < 1e-16 for |x| < 1e3, 1e-13 at |x| = 1e6.
_CRIT_ABS = 1e-9
_CRIT_REL = 1e-14


# ---------------------------------------------------------------------------------------------
# rounding, poison
# ---------------------------------------------------------------------------------------------


def down(x: Array) -> Array:
    """Move ``x`` down by at least one ulp: ``x - (|x| * 2**-52 + 2**-900)``.

    A lower bound of ``+inf`` becomes NaN (poison): the true value overflowed.
    """
    t = np.abs(x)
    t *= -EPS
    t -= ABS_STEP
    t += x
    return t


def up(x: Array) -> Array:
    """Move ``x`` up by at least one ulp: ``x + (|x| * 2**-52 + 2**-900)``.

    An upper bound of ``-inf`` becomes NaN (poison).
    """
    t = np.abs(x)
    t *= EPS
    t += ABS_STEP
    t += x
    return t


def down_libm(x: Array) -> Array:
    """Move a libm result down by :data:`LIBM_ULPS` ulps (see the module docstring)."""
    t = np.abs(x)
    t *= -_LIBM_REL
    t -= _LIBM_ABS
    t += x
    return t


def up_libm(x: Array) -> Array:
    """Move a libm result up by :data:`LIBM_ULPS` ulps (see the module docstring)."""
    t = np.abs(x)
    t *= _LIBM_REL
    t += _LIBM_ABS
    t += x
    return t


def is_poisoned(lo: Array, hi: Array) -> npt.NDArray[np.bool_]:
    """Per element: True where the interval is poisoned (a NaN in either bound)."""
    return np.isnan(lo) | np.isnan(hi)


def resolve(lo: Array, hi: Array) -> Interval:
    """Replace poisoned intervals by the whole real line ``[-inf, inf]`` (returns new arrays)."""
    bad = is_poisoned(lo, hi)
    return np.where(bad, -_INF, lo), np.where(bad, _INF, hi)


def _poison(mask: npt.NDArray[np.bool_], lo: Array, hi: Array) -> Interval:
    """Poison the elements where ``mask`` is True."""
    return np.where(mask, _NAN, lo), np.where(mask, _NAN, hi)


def _nan_in(*bounds: Array) -> npt.NDArray[np.bool_]:
    """True where any of the given bounds is NaN."""
    mask = np.isnan(bounds[0])
    for b in bounds[1:]:
        mask = mask | np.isnan(b)
    return mask


def _mig_mag(lo: Array, hi: Array) -> Interval:
    """Mignitude (smallest |x|) and magnitude (largest |x|) of [lo, hi]; NaN propagates."""
    mig = np.maximum(np.maximum(lo, -hi), 0.0)
    mag = np.maximum(-lo, hi)
    return mig, mag


# ---------------------------------------------------------------------------------------------
# exact operations
# ---------------------------------------------------------------------------------------------


def identity(lo: Array, hi: Array) -> Interval:
    """The interval itself (CasADi's OP_ASSIGN)."""
    return lo, hi


def neg(lo: Array, hi: Array) -> Interval:
    """``-x``: exact."""
    return -hi, -lo


def twice(lo: Array, hi: Array) -> Interval:
    """``2 * x``: exact unless it overflows; an overflowing lower bound saturates at MAX."""
    # 2*lo == +inf means the true lower bound exceeds MAX: [MAX, ...] still encloses it and
    # keeps lo < inf (a valid interval); symmetrically for the upper bound.
    return np.minimum(2.0 * lo, MAX), np.maximum(2.0 * hi, -MAX)


def fabs(lo: Array, hi: Array) -> Interval:
    """``|x|``: exact."""
    return _mig_mag(lo, hi)


def fmin(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``min(x, y)``: exact (a NaN bound stays NaN: np.minimum propagates it)."""
    return np.minimum(alo, blo), np.minimum(ahi, bhi)


def fmax(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``max(x, y)``: exact."""
    return np.maximum(alo, blo), np.maximum(ahi, bhi)


def floor(lo: Array, hi: Array) -> Interval:
    """``floor(x)``: monotone, exact."""
    return np.floor(lo), np.floor(hi)


def ceil(lo: Array, hi: Array) -> Interval:
    """``ceil(x)``: monotone, exact."""
    return np.ceil(lo), np.ceil(hi)


def sign(lo: Array, hi: Array) -> Interval:
    """``sign(x)`` in {-1, 0, 1}: monotone, exact."""
    return np.sign(lo), np.sign(hi)


# ---------------------------------------------------------------------------------------------
# + - * /
# ---------------------------------------------------------------------------------------------


def add(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x + y``."""
    return down(alo + blo), up(ahi + bhi)


def sub(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x - y``."""
    return down(alo - bhi), up(ahi - blo)


def mul(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x * y``: min and max of the four end-point products.

    ``0 * inf`` is NaN in numpy; np.minimum/np.maximum propagate it, so the result is poisoned
    (the whole line at the outputs). Only unbounded operands can produce it.
    """
    p1 = alo * blo
    p2 = alo * bhi
    p3 = ahi * blo
    p4 = ahi * bhi
    lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
    hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
    return down(lo), up(hi)


def mul_const(lo: Array, hi: Array, c: float | Array) -> Interval:
    """``c * x`` for a point constant ``c``: a float, or an array broadcast against the bounds
    (e.g. shape (k, 1) for k rows with one constant each). Two products instead of four."""
    if np.ndim(c) == 0:
        if c >= 0.0:
            return down(lo * c), up(hi * c)
        if c < 0.0:
            return down(hi * c), up(lo * c)
    p1 = lo * c
    p2 = hi * c
    # NaN in c (or 0 * inf) propagates through np.minimum/np.maximum: poison
    return down(np.minimum(p1, p2)), up(np.maximum(p1, p2))


def inv(lo: Array, hi: Array) -> Interval:
    """``1 / x``; poisoned where ``x`` contains 0 (the whole line, undefined at 0)."""
    rlo = down(1.0 / hi)
    rhi = up(1.0 / lo)
    return _poison((lo <= 0.0) & (hi >= 0.0), rlo, rhi)


def div(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x / y``; poisoned where ``y`` contains 0, and for ``inf / inf`` (see :func:`mul`)."""
    q1 = alo / blo
    q2 = alo / bhi
    q3 = ahi / blo
    q4 = ahi / bhi
    lo = down(np.minimum(np.minimum(q1, q2), np.minimum(q3, q4)))
    hi = up(np.maximum(np.maximum(q1, q2), np.maximum(q3, q4)))
    return _poison((blo <= 0.0) & (bhi >= 0.0), lo, hi)


def div_const(lo: Array, hi: Array, c: float | Array) -> Interval:
    """``x / c`` for a point constant ``c`` (float or broadcast array); poison where ``c`` is 0
    or NaN."""
    if np.ndim(c) == 0:
        if c > 0.0:
            return down(lo / c), up(hi / c)
        if c < 0.0:
            return down(hi / c), up(lo / c)
    q1 = lo / c
    q2 = hi / c
    return _poison(~(c != 0.0), down(np.minimum(q1, q2)), up(np.maximum(q1, q2)))


# ---------------------------------------------------------------------------------------------
# powers, roots, exponentials
# ---------------------------------------------------------------------------------------------


def sq(lo: Array, hi: Array) -> Interval:
    """``x**2``: ``[mig**2, mag**2]``, so ``[0, max]`` when the interval contains 0."""
    mig, mag = _mig_mag(lo, hi)
    # squares are >= 0 exactly: clamp the widened lower bound (np.maximum keeps NaN)
    return np.maximum(down(mig * mig), 0.0), up(mag * mag)


def sqrt(lo: Array, hi: Array) -> Interval:
    """``sqrt(x)``; poisoned where ``x`` has negative values."""
    rlo = np.maximum(down_libm(np.sqrt(lo)), 0.0)
    rhi = up_libm(np.sqrt(hi))
    return _poison(lo < 0.0, rlo, rhi)


def exp(lo: Array, hi: Array) -> Interval:
    """``exp(x)``."""
    return np.maximum(down_libm(np.exp(lo)), 0.0), up_libm(np.exp(hi))


def expm1(lo: Array, hi: Array) -> Interval:
    """``exp(x) - 1``."""
    return np.maximum(down_libm(np.expm1(lo)), -1.0), up_libm(np.expm1(hi))


def log(lo: Array, hi: Array) -> Interval:
    """``log(x)``; poisoned where ``x`` has values <= 0."""
    return _poison(~(lo > 0.0), down_libm(np.log(lo)), up_libm(np.log(hi)))


def log1p(lo: Array, hi: Array) -> Interval:
    """``log(1 + x)``; poisoned where ``x`` has values <= -1."""
    return _poison(~(lo > -1.0), down_libm(np.log1p(lo)), up_libm(np.log1p(hi)))


def pow_int(lo: Array, hi: Array, n: int) -> Interval:
    """``x**n`` for an integer ``n``; poisoned where ``n < 0`` and ``x`` contains 0."""
    n = int(n)
    if n == 0:
        # pow(x, 0) == 1 even at 0 and inf; keep poison poisoned
        one = np.where(_nan_in(lo, hi), _NAN, 1.0)
        return one, one.copy()
    if n == 1:
        return lo, hi
    if n == 2:
        return sq(lo, hi)
    e = float(n)
    if n % 2 == 0:
        mig, mag = _mig_mag(lo, hi)
        if n > 0:
            return np.maximum(down_libm(np.power(mig, e)), 0.0), up_libm(np.power(mag, e))
        rlo = np.maximum(down_libm(np.power(mag, e)), 0.0)
        rhi = up_libm(np.power(mig, e))
        return _poison((lo <= 0.0) & (hi >= 0.0), rlo, rhi)
    if n > 0:
        return down_libm(np.power(lo, e)), up_libm(np.power(hi, e))
    # odd negative power: decreasing on each side of 0
    rlo = down_libm(np.power(hi, e))
    rhi = up_libm(np.power(lo, e))
    return _poison((lo <= 0.0) & (hi >= 0.0), rlo, rhi)


def pow_real(lo: Array, hi: Array, p: float) -> Interval:
    """``x**p`` for a constant ``p``; integer ``p`` goes to :func:`pow_int`.

    For non-integer ``p`` the interval must lie in ``x >= 0`` (``x > 0`` if ``p < 0``),
    otherwise the result is poisoned (CasADi gives NaN for negative bases).
    """
    p = float(p)
    if math.isnan(p):
        nan = np.full(np.broadcast(lo, hi).shape, _NAN)
        return nan, nan.copy()
    # every float beyond 2**53 is an (even) integer: those take the integer rules too
    if p.is_integer():
        return pow_int(lo, hi, int(p))
    if p > 0.0:
        rlo = np.maximum(down_libm(np.power(lo, p)), 0.0)
        rhi = up_libm(np.power(hi, p))
        return _poison(lo < 0.0, rlo, rhi)
    rlo = np.maximum(down_libm(np.power(hi, p)), 0.0)
    rhi = up_libm(np.power(lo, p))
    return _poison(~(lo > 0.0), rlo, rhi)


def pow(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x**y`` for interval ``x`` and ``y``.

    For ``x > 0``, or ``x >= 0`` with ``y > 0``, ``x**y`` is monotone in each argument, so the
    range is spanned by the four corners. Where ``y`` is a point integer, :func:`pow_int` rules
    apply (negative bases allowed). Everything else is poisoned.
    """
    c1 = np.power(alo, blo)
    c2 = np.power(alo, bhi)
    c3 = np.power(ahi, blo)
    c4 = np.power(ahi, bhi)
    clo = np.maximum(down_libm(np.minimum(np.minimum(c1, c2), np.minimum(c3, c4))), 0.0)
    chi = up_libm(np.maximum(np.maximum(c1, c2), np.maximum(c3, c4)))
    corners_ok = (alo > 0.0) | ((alo >= 0.0) & (blo > 0.0))

    # integer point exponent, per box (exponents may differ between boxes)
    n = blo
    is_int = (blo == bhi) & (np.floor(n) == n)  # finite: floor(inf) == inf, excluded below
    is_int &= np.isfinite(n)
    n_safe = np.where(is_int, n, 2.0)
    even = np.fmod(n_safe, 2.0) == 0.0
    mig, mag = _mig_mag(alo, ahi)
    has0 = (alo <= 0.0) & (ahi >= 0.0)
    pos = n_safe > 0.0
    # end points whose powers give the bounds, by parity and sign of n
    b_lo = np.where(even, np.where(pos, mig, mag), np.where(pos, alo, ahi))
    b_hi = np.where(even, np.where(pos, mag, mig), np.where(pos, ahi, alo))
    ilo = down_libm(np.power(b_lo, n_safe))
    ihi = up_libm(np.power(b_hi, n_safe))
    ilo = np.where(even, np.maximum(ilo, 0.0), ilo)
    zero_pow = n_safe == 0.0
    ilo = np.where(zero_pow, 1.0, ilo)
    ihi = np.where(zero_pow, 1.0, ihi)
    int_ok = is_int & ~(has0 & ~pos & ~zero_pow)

    lo = np.where(corners_ok, clo, np.where(int_ok, ilo, _NAN))
    hi = np.where(corners_ok, chi, np.where(int_ok, ihi, _NAN))
    return _poison(_nan_in(alo, ahi, blo, bhi), lo, hi)


def hypot(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``sqrt(x**2 + y**2)``: increasing in |x| and |y|."""
    amig, amag = _mig_mag(alo, ahi)
    bmig, bmag = _mig_mag(blo, bhi)
    rlo = np.maximum(down_libm(np.hypot(amig, bmig)), 0.0)
    rhi = up_libm(np.hypot(amag, bmag))
    # np.hypot(inf, nan) is inf: keep poison explicitly
    return _poison(_nan_in(alo, ahi, blo, bhi), rlo, rhi)


# ---------------------------------------------------------------------------------------------
# trigonometric and hyperbolic
# ---------------------------------------------------------------------------------------------


def _phase_bounds(lo: Array, hi: Array, inv_period: float) -> Interval:
    """Phases ``lo/period`` and ``hi/period`` moved outward by the critical-point margin."""
    tlo = lo * inv_period
    thi = hi * inv_period
    m = np.maximum(np.abs(tlo), np.abs(thi))
    m *= _CRIT_REL
    m += _CRIT_ABS
    return tlo - m, thi + m


def _contains(tlo: Array, thi: Array, c: float) -> npt.NDArray[np.bool_]:
    """Whether ``[tlo, thi]`` contains ``c + k`` for some integer ``k`` (False on NaN).

    ``floor(thi - c)`` is the largest candidate ``k``; it is in range iff ``>= tlo - c``.
    Infinite end points give True, which is right (the interval contains every phase).
    """
    return np.floor(thi - c) >= tlo - c


def sin(lo: Array, hi: Array) -> Interval:
    """``sin(x)``, with interior extrema.

    The maxima are at ``x = 2*pi*(k + 1/4)``, the minima at ``2*pi*(k + 3/4)``. pi is not a float,
    so the test works in turns, ``t = x / (2*pi)`` (critical phases 1/4, 3/4 are exact), and
    widens ``[t_lo, t_hi]`` by a margin far above the rounding error of ``t``: an interval that
    comes within that margin of a critical point is treated as containing it (costing < 1e-16).
    Where no critical point is inside, sin is monotone and the end points give the range.
    Wide or unbounded intervals thus give [-1, 1]. Poison survives without an explicit test:
    a NaN bound makes the margin NaN, the containment tests False, and the end-point values NaN.
    """
    s1 = np.sin(lo)
    s2 = np.sin(hi)
    tlo, thi = _phase_bounds(lo, hi, _INV_2PI)
    rlo = np.where(_contains(tlo, thi, 0.75), -1.0, down_libm(np.minimum(s1, s2)))
    rhi = np.where(_contains(tlo, thi, 0.25), 1.0, up_libm(np.maximum(s1, s2)))
    return np.maximum(rlo, -1.0), np.minimum(rhi, 1.0)


def cos(lo: Array, hi: Array) -> Interval:
    """``cos(x)``: maxima at phase 0, minima at phase 1/2 (in turns; see :func:`sin`)."""
    c1 = np.cos(lo)
    c2 = np.cos(hi)
    tlo, thi = _phase_bounds(lo, hi, _INV_2PI)
    rlo = np.where(_contains(tlo, thi, 0.5), -1.0, down_libm(np.minimum(c1, c2)))
    rhi = np.where(_contains(tlo, thi, 0.0), 1.0, up_libm(np.maximum(c1, c2)))
    return np.maximum(rlo, -1.0), np.minimum(rhi, 1.0)


def tan(lo: Array, hi: Array) -> Interval:
    """``tan(x)``; poisoned where the interval may contain a pole ``pi/2 + k*pi``.

    The pole test works in half turns ``t = x / pi`` (poles at phase 1/2) with the same
    conservative margin as :func:`sin`.
    """
    tlo, thi = _phase_bounds(lo, hi, _INV_PI)
    rlo = down_libm(np.tan(lo))
    rhi = up_libm(np.tan(hi))
    return _poison(_contains(tlo, thi, 0.5) | _nan_in(lo, hi), rlo, rhi)


def atan(lo: Array, hi: Array) -> Interval:
    """``atan(x)``: increasing, in [-pi/2, pi/2]."""
    return (
        np.maximum(down_libm(np.arctan(lo)), -_HALF_PI_HI),
        np.minimum(up_libm(np.arctan(hi)), _HALF_PI_HI),
    )


def asin(lo: Array, hi: Array) -> Interval:
    """``asin(x)``: increasing; poisoned outside [-1, 1]."""
    rlo = np.maximum(down_libm(np.arcsin(lo)), -_HALF_PI_HI)
    rhi = np.minimum(up_libm(np.arcsin(hi)), _HALF_PI_HI)
    return _poison(~((lo >= -1.0) & (hi <= 1.0)), rlo, rhi)


def acos(lo: Array, hi: Array) -> Interval:
    """``acos(x)``: decreasing; poisoned outside [-1, 1]."""
    rlo = np.maximum(down_libm(np.arccos(hi)), 0.0)
    rhi = np.minimum(up_libm(np.arccos(lo)), _PI_HI)
    return _poison(~((lo >= -1.0) & (hi <= 1.0)), rlo, rhi)


def atan2(ylo: Array, yhi: Array, xlo: Array, xhi: Array) -> Interval:
    """``atan2(y, x)`` (CasADi's argument order: ``atan2(y, x)``).

    On a box that lies in the open right half plane ``x > 0``, or in ``y > 0``, or in
    ``y < 0``, atan2 is continuous and monotone in each argument separately, so the range is
    spanned by the four corners. Any other box touches the branch cut (``y = 0, x <= 0``) or
    the origin and gets the full range ``[-pi, pi]``.
    """
    c1 = np.arctan2(ylo, xlo)
    c2 = np.arctan2(ylo, xhi)
    c3 = np.arctan2(yhi, xlo)
    c4 = np.arctan2(yhi, xhi)
    clo = down_libm(np.minimum(np.minimum(c1, c2), np.minimum(c3, c4)))
    chi = up_libm(np.maximum(np.maximum(c1, c2), np.maximum(c3, c4)))
    corners_ok = (xlo > 0.0) | (ylo > 0.0) | (yhi < 0.0)
    lo = np.maximum(np.where(corners_ok, clo, -_PI_HI), -_PI_HI)
    hi = np.minimum(np.where(corners_ok, chi, _PI_HI), _PI_HI)
    return _poison(_nan_in(ylo, yhi, xlo, xhi), lo, hi)


def tanh(lo: Array, hi: Array) -> Interval:
    """``tanh(x)``: increasing, in [-1, 1]."""
    return (
        np.maximum(down_libm(np.tanh(lo)), -1.0),
        np.minimum(up_libm(np.tanh(hi)), 1.0),
    )


def sinh(lo: Array, hi: Array) -> Interval:
    """``sinh(x)``: increasing."""
    return down_libm(np.sinh(lo)), up_libm(np.sinh(hi))


def cosh(lo: Array, hi: Array) -> Interval:
    """``cosh(x)``: even, increasing in |x|, >= 1."""
    mig, mag = _mig_mag(lo, hi)
    return np.maximum(down_libm(np.cosh(mig)), 1.0), up_libm(np.cosh(mag))


# ---------------------------------------------------------------------------------------------
# comparisons, logic, if_else_zero (results are 0/1 sets: [0,0], [1,1] or [0,1]; exact)
# ---------------------------------------------------------------------------------------------


def _bool_interval(
    certain: npt.NDArray[np.bool_], possible: npt.NDArray[np.bool_], *operands: Array
) -> Interval:
    """[certain, possible] as floats; poisoned where an operand bound is NaN."""
    # comparisons with NaN are False, which would silently drop the poison
    return _poison(_nan_in(*operands), certain.astype(np.float64), possible.astype(np.float64))


def lt(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x < y`` as 0/1."""
    return _bool_interval(ahi < blo, alo < bhi, alo, ahi, blo, bhi)


def le(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x <= y`` as 0/1."""
    return _bool_interval(ahi <= blo, alo <= bhi, alo, ahi, blo, bhi)


def eq(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x == y`` as 0/1."""
    overlap = (alo <= bhi) & (blo <= ahi)
    certain = (alo == ahi) & (blo == bhi) & (alo == blo)
    return _bool_interval(certain, overlap, alo, ahi, blo, bhi)


def ne(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x != y`` as 0/1."""
    overlap = (alo <= bhi) & (blo <= ahi)
    certain = (alo == ahi) & (blo == bhi) & (alo == blo)
    return _bool_interval(~overlap, ~certain, alo, ahi, blo, bhi)


def _truth(lo: Array, hi: Array) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(certainly nonzero, possibly nonzero) for CasADi's truth test ``x != 0``."""
    has0 = (lo <= 0.0) & (hi >= 0.0)
    is0 = (lo == 0.0) & (hi == 0.0)
    return ~has0, ~is0


def logic_not(lo: Array, hi: Array) -> Interval:
    """``!x`` as 0/1."""
    t_cert, t_poss = _truth(lo, hi)
    return _bool_interval(~t_poss, ~t_cert, lo, hi)


def logic_and(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x && y`` as 0/1."""
    a_cert, a_poss = _truth(alo, ahi)
    b_cert, b_poss = _truth(blo, bhi)
    return _bool_interval(a_cert & b_cert, a_poss & b_poss, alo, ahi, blo, bhi)


def logic_or(alo: Array, ahi: Array, blo: Array, bhi: Array) -> Interval:
    """``x || y`` as 0/1."""
    a_cert, a_poss = _truth(alo, ahi)
    b_cert, b_poss = _truth(blo, bhi)
    return _bool_interval(a_cert | b_cert, a_poss | b_poss, alo, ahi, blo, bhi)


def if_else_zero(clo: Array, chi: Array, xlo: Array, xhi: Array) -> Interval:
    """``c ? x : 0``: ``x`` where ``c`` is certainly nonzero, exactly 0 where ``c`` is
    certainly 0 (even if ``x`` is poisoned, as CasADi returns 0 there), else the hull of 0 and
    ``x``. Poisoned where ``c`` is."""
    c_cert, c_poss = _truth(clo, chi)
    zero = np.zeros(np.broadcast(clo, chi, xlo, xhi).shape)
    # np.minimum/np.maximum keep a poisoned x poisoned in the "maybe" case
    lo = np.where(c_cert, xlo, np.where(c_poss, np.minimum(xlo, 0.0), zero))
    hi = np.where(c_cert, xhi, np.where(c_poss, np.maximum(xhi, 0.0), zero))
    return _poison(_nan_in(clo, chi), lo, hi)
