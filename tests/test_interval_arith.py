"""Interval operations of motionspec.interval.arith against a rigorous oracle.

The oracle must be tight for the containment test to mean anything (containing a loose
enclosure is not required): it is mpmath's interval arithmetic at 200 bits for + - * /, powers
and sin/cos, and monotone end-point evaluation at 200 bits widened by 2**-190 for monotone
functions (mpmath.iv's tan and expm1 are not tight). For every operation and many random
intervals the engine must

* contain the oracle's enclosure (soundness; the oracle's own excess is ~2**-200), and
* exceed it by no more than a few dozen ulps (tightness),

and be poisoned (NaN) exactly where the operation is undefined somewhere in the interval.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mpmath.ctx_iv import MPIntervalContext

from motionspec.interval import LIBM_ULPS, arith

# numpy warns about the invalid values that poisoned and out-of-domain intervals produce
pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")

IV = MPIntervalContext()
IV.prec = 200
MP = mpmath.MPContext()
MP.prec = 200

# tightness: libm slack + one ulp per rounding + margin, relative to the bound's magnitude
TIGHT_REL = (LIBM_ULPS + 8) * 2.0**-52
TIGHT_ABS = 2.0**-880  # above the engine's absolute outward steps (16 x 2**-900)
# the oracle's own outward rounding (200 bits)
ORACLE_SLACK_REL = 2.0**-180
ORACLE_SLACK_ABS = 2.0**-1070

SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)

Oracle = Callable[..., tuple[Any, Any] | None]  # (lo, hi) as mpf, or None: undefined


# ---------------------------------------------------------------------------------------------
# oracle helpers
# ---------------------------------------------------------------------------------------------


def _ends(x: Any) -> tuple[Any, Any]:
    """End points of an mpmath interval as mpf."""
    return MP.make_mpf(x._mpi_[0]), MP.make_mpf(x._mpi_[1])


def _iv(lo: float, hi: float) -> Any:
    return IV.mpf([lo, hi])


def _unary_iv(fn: Callable[[Any], Any]) -> Oracle:
    return lambda lo, hi: _ends(fn(_iv(lo, hi)))


def _binary_iv(fn: Callable[[Any, Any], Any]) -> Oracle:
    return lambda alo, ahi, blo, bhi: _ends(fn(_iv(alo, ahi), _iv(blo, bhi)))


def _widen(lo: Any, hi: Any) -> tuple[Any, Any]:
    """Outward slack for results computed by mpmath point functions at 200 bits."""
    return (
        lo - abs(lo) * MP.mpf(2) ** -190 - MP.mpf(2) ** -1100,
        hi + abs(hi) * MP.mpf(2) ** -190 + MP.mpf(2) ** -1100,
    )


def _monotone(fn: Callable[[Any], Any], increasing: bool = True) -> Oracle:
    def oracle(lo: float, hi: float) -> tuple[Any, Any]:
        a, b = fn(MP.mpf(lo)), fn(MP.mpf(hi))
        return _widen(a, b) if increasing else _widen(b, a)

    return oracle


def _mig_mag(lo: float, hi: float) -> tuple[float, float]:
    mig = 0.0 if lo <= 0.0 <= hi else min(abs(lo), abs(hi))
    return mig, max(abs(lo), abs(hi))


def _even(fn: Callable[[Any], Any]) -> Oracle:
    def oracle(lo: float, hi: float) -> tuple[Any, Any]:
        mig, mag = _mig_mag(lo, hi)
        return _widen(fn(MP.mpf(mig)), fn(MP.mpf(mag)))

    return oracle


def _has0(lo: float, hi: float) -> bool:
    return lo <= 0.0 <= hi


def _exact(lo: float, hi: float) -> tuple[Any, Any]:
    return MP.mpf(lo), MP.mpf(hi)


def _tan_oracle(lo: float, hi: float) -> tuple[Any, Any] | None:
    # a pole (k + 1/2) pi inside: undefined; else tan is increasing
    k = MP.ceil(MP.mpf(lo) / MP.pi - MP.mpf(0.5))
    if (k + MP.mpf(0.5)) * MP.pi <= hi:
        return None
    return _monotone(MP.tan)(lo, hi)


def _near_pole(lo: float, hi: float) -> bool:
    """An interval within 1e-7 of a pole of tan (the engine may poison it: conservative)."""
    for x in (lo, hi):
        t = MP.mpf(x) / MP.pi - MP.mpf(0.5)
        if abs(t - MP.nint(t)) < 1e-7:
            return True
    k = MP.ceil(MP.mpf(lo) / MP.pi - MP.mpf(0.5))
    return bool((k + MP.mpf(0.5)) * MP.pi <= hi)


def _pow_int_oracle(n: int) -> Oracle:
    def oracle(lo: float, hi: float) -> tuple[Any, Any] | None:
        if n < 0 and _has0(lo, hi):
            return None
        if n == 0:
            return MP.mpf(1), MP.mpf(1)
        return _ends(_iv(lo, hi) ** n)

    return oracle


def _pow_real_oracle(p: float) -> Oracle:
    def oracle(lo: float, hi: float) -> tuple[Any, Any] | None:
        if lo < 0.0 or (p < 0.0 and lo <= 0.0):
            return None
        a, b = MP.mpf(lo) ** MP.mpf(p), MP.mpf(hi) ** MP.mpf(p)
        return _widen(a, b) if p > 0 else _widen(b, a)

    return oracle


# name -> (engine, oracle, "undefined somewhere in the interval" or None, conservative case)
UNARY: dict[str, tuple[Callable[..., Any], Oracle, Any, Any]] = {
    "neg": (arith.neg, lambda lo, hi: (-MP.mpf(hi), -MP.mpf(lo)), None, None),
    "twice": (arith.twice, _unary_iv(lambda x: 2 * x), None, None),
    "fabs": (arith.fabs, _unary_iv(abs), None, None),
    "sq": (arith.sq, _unary_iv(lambda x: x**2), None, None),
    "inv": (arith.inv, _unary_iv(lambda x: 1 / x), _has0, None),
    "sqrt": (arith.sqrt, _monotone(MP.sqrt), lambda lo, hi: lo < 0, None),
    "exp": (arith.exp, _monotone(MP.exp), None, None),
    "expm1": (arith.expm1, _monotone(MP.expm1), None, None),
    "log": (arith.log, _monotone(MP.log), lambda lo, hi: lo <= 0, None),
    "log1p": (arith.log1p, _monotone(MP.log1p), lambda lo, hi: lo <= -1, None),
    "sin": (arith.sin, _unary_iv(IV.sin), None, None),
    "cos": (arith.cos, _unary_iv(IV.cos), None, None),
    "tan": (arith.tan, _tan_oracle, None, _near_pole),
    "atan": (arith.atan, _monotone(MP.atan), None, None),
    "asin": (arith.asin, _monotone(MP.asin), lambda lo, hi: lo < -1 or hi > 1, None),
    "acos": (arith.acos, _monotone(MP.acos, False), lambda lo, hi: lo < -1 or hi > 1, None),
    "tanh": (arith.tanh, _monotone(MP.tanh), None, None),
    "sinh": (arith.sinh, _monotone(MP.sinh), None, None),
    "cosh": (arith.cosh, _even(MP.cosh), None, None),
    "floor": (arith.floor, lambda lo, hi: _exact(math.floor(lo), math.floor(hi)), None, None),
    "ceil": (arith.ceil, lambda lo, hi: _exact(math.ceil(lo), math.ceil(hi)), None, None),
    "sign": (arith.sign, lambda lo, hi: _exact(np.sign(lo), np.sign(hi)), None, None),
}
for _n in (-3, -2, -1, 0, 3, 4, 5, 7):
    UNARY[f"pow_int({_n})"] = (
        lambda lo, hi, _n=_n: arith.pow_int(lo, hi, _n),
        _pow_int_oracle(_n),
        None,
        None,
    )
for _p in (0.5, 1.5, -0.5, 1 / 3, 2.5):
    UNARY[f"pow_real({_p:.3g})"] = (
        lambda lo, hi, _p=_p: arith.pow_real(lo, hi, _p),
        _pow_real_oracle(_p),
        None,
        None,
    )
for _c in (3.0, -0.7, 1e-3, 0.0):
    UNARY[f"mul_const({_c})"] = (
        lambda lo, hi, _c=_c: arith.mul_const(lo, hi, _c),
        _unary_iv(lambda x, _c=_c: x * _c),
        None,
        None,
    )
    if _c != 0.0:
        UNARY[f"div_const({_c})"] = (
            lambda lo, hi, _c=_c: arith.div_const(lo, hi, _c),
            _unary_iv(lambda x, _c=_c: x / _c),
            None,
            None,
        )


def _pow_oracle(alo: float, ahi: float, blo: float, bhi: float) -> tuple[Any, Any] | None:
    if alo > 0.0:
        return _ends(IV.exp(_iv(blo, bhi) * IV.log(_iv(alo, ahi))))
    if alo >= 0.0 and blo > 0.0:
        return _widen(MP.mpf(0), max(MP.mpf(ahi) ** MP.mpf(blo), MP.mpf(ahi) ** MP.mpf(bhi)))
    if blo == bhi and float(blo).is_integer():
        return _pow_int_oracle(int(blo))(alo, ahi)
    return None


def _atan2_conservative(ylo: float, yhi: float, xlo: float, xhi: float) -> bool:
    # boxes touching the branch cut or the origin get [-pi, pi]
    return not (xlo > 0 or ylo > 0 or yhi < 0)


BINARY: dict[str, tuple[Callable[..., Any], Oracle, Any, Any]] = {
    "add": (arith.add, _binary_iv(lambda x, y: x + y), None, None),
    "sub": (arith.sub, _binary_iv(lambda x, y: x - y), None, None),
    "mul": (arith.mul, _binary_iv(lambda x, y: x * y), None, None),
    "div": (arith.div, _binary_iv(lambda x, y: x / y), lambda a, b, c, d: _has0(c, d), None),
    "fmin": (arith.fmin, lambda a, b, c, d: _exact(min(a, c), min(b, d)), None, None),
    "fmax": (arith.fmax, lambda a, b, c, d: _exact(max(a, c), max(b, d)), None, None),
    "hypot": (arith.hypot, _binary_iv(lambda x, y: IV.sqrt(x**2 + y**2)), None, None),
    "atan2": (arith.atan2, _binary_iv(IV.atan2), None, _atan2_conservative),
    "pow": (arith.pow, _pow_oracle, None, None),
}


# ---------------------------------------------------------------------------------------------
# checking
# ---------------------------------------------------------------------------------------------


def check(
    name: str,
    lo: np.ndarray,
    hi: np.ndarray,
    oracle: Oracle,
    undefined: Any,
    conservative: Any,
    args: list[tuple[float, ...]],
) -> None:
    """Compare engine bounds (arrays over intervals) with the oracle, interval by interval."""
    for i, a in enumerate(args):
        elo, ehi = float(lo[i]), float(hi[i])
        poisoned = math.isnan(elo) or math.isnan(ehi)
        where = f"{name}{a}: engine [{elo!r}, {ehi!r}]"
        if undefined is not None and undefined(*a):
            assert poisoned, f"{where} should be poisoned (undefined somewhere)"
            continue
        ref = oracle(*a)
        if ref is None:
            assert poisoned, f"{where} should be poisoned (oracle: undefined)"
            continue
        olo, ohi = ref
        if poisoned:
            # allowed only where documented as conservative: unbounded results (0*inf,
            # overflow) or the operation's own conservative case
            ok = not (MP.isfinite(olo) and MP.isfinite(ohi))
            ok = ok or (conservative is not None and conservative(*a))
            ok = ok or max(abs(olo), abs(ohi)) > arith.MAX * (1 - 2.0**-40)
            assert ok, f"{where} poisoned but oracle is [{olo}, {ohi}]"
            continue
        assert elo <= ehi, where
        # soundness: contain the oracle (minus its own 2**-200 excess)
        if MP.isinf(olo):
            assert olo == MP.inf or elo == -math.inf, f"{where} UNSOUND: oracle lower {olo}"
        else:
            slack_lo = abs(olo) * ORACLE_SLACK_REL + ORACLE_SLACK_ABS
            assert MP.mpf(elo) <= olo + slack_lo, f"{where} UNSOUND: lower above oracle {olo}"
        if MP.isinf(ohi):
            assert ohi == -MP.inf or ehi == math.inf, f"{where} UNSOUND: oracle upper {ohi}"
        else:
            slack_hi = abs(ohi) * ORACLE_SLACK_REL + ORACLE_SLACK_ABS
            assert MP.mpf(ehi) >= ohi - slack_hi, f"{where} UNSOUND: upper below oracle {ohi}"
        # tightness (skip unbounded oracle ends and the documented conservative cases)
        if conservative is not None and conservative(*a):
            continue
        if MP.isfinite(olo) and abs(olo) < arith.MAX / 2:
            tol = abs(olo) * TIGHT_REL + TIGHT_ABS
            assert MP.mpf(elo) >= olo - tol, f"{where} too wide: oracle lower {olo}"
        if MP.isfinite(ohi) and abs(ohi) < arith.MAX / 2:
            tol = abs(ohi) * TIGHT_REL + TIGHT_ABS
            assert MP.mpf(ehi) <= ohi + tol, f"{where} too wide: oracle upper {ohi}"


# ---------------------------------------------------------------------------------------------
# strategies: intervals of many shapes (points, ulp-wide, around critical points, wide, huge)
# ---------------------------------------------------------------------------------------------

_centres = st.one_of(
    st.floats(-10, 10),
    st.floats(-1.2, 1.2),
    st.floats(-1e6, 1e6),
    st.floats(-1e-300, 1e-300),
    st.sampled_from([0.0, -0.0, 1.0, -1.0, math.pi, math.pi / 2, 2 * math.pi, 700.0]),
    st.builds(
        lambda k, e: k * math.pi / 2 + e,
        st.integers(-40, 40),
        st.floats(-1e-9, 1e-9),
    ),
)
_widths = st.one_of(
    st.just(0.0),
    st.integers(1, 8).map(lambda k: ("ulps", k)),
    st.floats(1e-12, 1e-3),
    st.floats(1e-3, 10.0),
    st.floats(10.0, 1e3),
)


@st.composite
def intervals(draw: st.DrawFn) -> tuple[float, float]:
    """One finite interval [lo, hi]."""
    c = draw(_centres)
    w = draw(_widths)
    if isinstance(w, tuple):
        hi = c
        for _ in range(w[1]):
            hi = math.nextafter(hi, math.inf)
    else:
        hi = c + w
    return c, hi


def _arrays(items: list[tuple[float, ...]]) -> list[np.ndarray]:
    return [np.array(col, dtype=np.float64) for col in zip(*items, strict=True)]


def _run_unary(name: str, items: list[tuple[float, float]]) -> None:
    fn, oracle, undefined, conservative = UNARY[name]
    lo, hi = _arrays(items)
    with np.errstate(all="ignore"):
        rlo, rhi = fn(lo, hi)
    rlo, rhi = np.broadcast_to(rlo, lo.shape), np.broadcast_to(rhi, lo.shape)
    check(name, rlo, rhi, oracle, undefined, conservative, items)


@pytest.mark.parametrize("name", sorted(UNARY))
@SETTINGS
@given(items=st.lists(intervals(), min_size=1, max_size=12))
def test_unary_against_oracle(name: str, items: list[tuple[float, float]]) -> None:
    _run_unary(name, items)


@pytest.mark.parametrize("name", sorted(BINARY))
@SETTINGS
@given(items=st.lists(st.tuples(intervals(), intervals()), min_size=1, max_size=12))
def test_binary_against_oracle(
    name: str, items: list[tuple[tuple[float, float], tuple[float, float]]]
) -> None:
    fn, oracle, undefined, conservative = BINARY[name]
    flat = [(a[0], a[1], b[0], b[1]) for a, b in items]
    if name == "pow":
        # keep the results in range: small exponents, and some integer point exponents
        flat = [(a, b, max(min(c, 8.0), -8.0), min(max(d, c), 8.0)) for a, b, c, d in flat]
        flat = [(a, b, c, max(c, d)) for a, b, c, d in flat]
        flat += [(a, b, float(round(c)), float(round(c))) for a, b, c, _ in flat]
    alo, ahi, blo, bhi = _arrays(flat)
    with np.errstate(all="ignore"):
        rlo, rhi = fn(alo, ahi, blo, bhi)
    check(name, rlo, rhi, oracle, undefined, conservative, flat)


# ---------------------------------------------------------------------------------------------
# sampled points: the float result of numpy at points of the interval lies inside
# ---------------------------------------------------------------------------------------------

_POINT_FUNCS: dict[str, tuple[Callable[..., Any], Callable[..., Any]]] = {
    "sin": (arith.sin, np.sin),
    "cos": (arith.cos, np.cos),
    "tanh": (arith.tanh, np.tanh),
    "exp": (arith.exp, np.exp),
    "sq": (arith.sq, np.square),
    "atan": (arith.atan, np.arctan),
    "cosh": (arith.cosh, np.cosh),
}


@pytest.mark.parametrize("name", sorted(_POINT_FUNCS))
def test_points_inside_enclosure(name: str) -> None:
    engine, point = _POINT_FUNCS[name]
    rng = np.random.default_rng(7)
    centre = rng.uniform(-20, 20, 2000)
    width = 10.0 ** rng.uniform(-12, 1.5, 2000)
    lo, hi = centre, centre + width
    rlo, rhi = engine(lo, hi)
    t = rng.uniform(0, 1, (50, 2000))
    t[0], t[1] = 0.0, 1.0  # the end points themselves
    x = np.minimum(lo + t * (hi - lo), hi)
    with np.errstate(over="ignore"):
        v = point(x)
    assert np.all((rlo <= v) & (v <= rhi)), name


# ---------------------------------------------------------------------------------------------
# edge cases
# ---------------------------------------------------------------------------------------------


def a(*xs: float) -> np.ndarray:
    return np.array(xs, dtype=np.float64)


def test_sin_cos_extrema_around_half_pi_and_two_pi() -> None:
    hp = math.pi / 2  # below the true pi/2 by ~6e-17
    lo, hi = arith.sin(a(1.5, hp, hp, math.nextafter(hp, 9), 1.0), a(1.6, hp, 1.6, 1.6, 1.2))
    assert np.all(hi[:4] == 1.0)  # contains the maximum (or within the margin of it)
    assert hi[4] < 1.0
    # the interval [pi/2 float, pi/2 float] may or may not contain the true pi/2: hi must be 1
    assert lo[1] <= math.sin(hp) <= hi[1]
    # cos across 2*pi: maximum 1; across pi: minimum -1
    lo, hi = arith.cos(a(6.2, 3.0, 2 * math.pi), a(6.4, 3.3, 2 * math.pi))
    assert hi[0] == 1.0 and lo[1] == -1.0 and hi[2] == 1.0
    assert lo[0] > 0.99
    # wider than 2*pi, huge and unbounded: [-1, 1]
    lo, hi = arith.sin(a(0.0, -1e300, 5.0, -math.inf), a(2 * math.pi + 0.1, 1e300, math.inf, 0))
    assert np.all(lo == -1.0) and np.all(hi == 1.0)
    # just inside one monotone piece: no extremum
    lo, hi = arith.sin(a(-1.0), a(1.0))
    assert -0.85 < lo[0] < -0.84 and 0.84 < hi[0] < 0.85


def test_sin_extremum_test_is_conservative_near_critical_points() -> None:
    # end points within a few ulps of k*pi/2 for many k: the extremum must be included
    # whenever the true critical point may be inside
    for k in range(-2000, 2000, 7):
        c = float(MP.mpf(k) * MP.pi / 2)
        true_c = MP.mpf(k) * MP.pi / 2
        lo_x, hi_x = math.nextafter(c, -math.inf), math.nextafter(c, math.inf)
        s_lo, s_hi = arith.sin(a(lo_x), a(hi_x))
        c_lo, c_hi = arith.cos(a(lo_x), a(hi_x))
        assert MP.mpf(lo_x) <= true_c <= MP.mpf(hi_x)
        if k % 4 == 1:
            assert s_hi[0] == 1.0
        if k % 4 == 3:
            assert s_lo[0] == -1.0
        if k % 4 == 0:
            assert c_hi[0] == 1.0
        if k % 4 == 2:
            assert c_lo[0] == -1.0


def test_extrema_are_found_at_large_arguments() -> None:
    # Near x ~ 1e9..1e15 the float spacing (1e-7..0.1) makes sin(end point) visibly less
    # than 1 and the computed phase x / (2 pi) carries an error of a few ulps (which the
    # margin of the extremum test covers): a 2-ulp interval around a true maximum must
    # still report 1.
    for e in range(9, 16):
        for j in range(5):
            k = 10**e + 37 * j
            for phase, fn, bound, want in ((0.25, arith.sin, 1, 1.0), (0.5, arith.cos, 0, -1.0)):
                c = (MP.mpf(k) + MP.mpf(phase)) * 2 * MP.pi  # max of sin, min of cos
                x = float(c)
                lo_x, hi_x = math.nextafter(x, -math.inf), math.nextafter(x, math.inf)
                assert MP.mpf(lo_x) <= c <= MP.mpf(hi_x)
                assert fn(a(lo_x), a(hi_x))[bound][0] == want, (k, fn.__name__)


def test_division_by_intervals_containing_zero() -> None:
    lo, hi = arith.div(a(1, 1, 1, -1, 1), a(2, 2, 2, 1, 2), a(-1, 0, -1, -0.0, 1), a(1, 1, 0, 1, 2))
    assert np.all(np.isnan(lo[:4]) & np.isnan(hi[:4]))  # poisoned: undefined at 0
    assert lo[4] <= 0.5 <= hi[4] and lo[4] <= 2 <= hi[4]
    r = arith.resolve(lo, hi)
    assert np.all(r[0][:4] == -math.inf) and np.all(r[1][:4] == math.inf)
    lo, hi = arith.inv(a(0.0, -1.0, 1.0), a(1.0, 0.0, 2.0))
    assert np.isnan(lo[0]) and np.isnan(lo[1]) and 0.5 >= lo[2] > 0.49 and 1 <= hi[2] < 1.01


def test_sq_of_mixed_sign_intervals() -> None:
    lo, hi = arith.sq(a(-2, -1, 2, -3, 0, -0.0), a(1, 3, 3, -2, 0, 0))
    assert list(lo[:4]) == pytest.approx([0, 0, 4, 4])
    assert lo[0] == 0.0 and lo[1] == 0.0 and lo[4] == 0.0 and lo[5] == 0.0  # clamped, not -tiny
    assert hi[0] >= 4 and hi[1] >= 9 and hi[2] >= 9 and hi[3] >= 9
    assert list(hi[:4]) == pytest.approx([4, 9, 9, 9])
    # x**4 and cosh are even too
    lo, hi = arith.pow_int(a(-2), a(1), 4)
    assert lo[0] == 0.0 and 16 <= hi[0] < 16.001


def test_zero_times_inf_is_the_whole_line() -> None:
    with np.errstate(invalid="ignore"):
        lo, hi = arith.mul(a(0.0, 0.0, -1.0), a(0.0, 1.0, 1.0), a(1.0, 1.0, 2.0), a(math.inf,) * 3)
    # documented: 0 * inf is poison (the whole line at outputs), never a NaN bound nor 0
    assert np.all(np.isnan(lo[:2]) | np.isnan(hi[:2]))
    assert lo[2] == -math.inf and hi[2] == math.inf


def test_nan_input_propagates_as_poison_everywhere() -> None:
    nan = math.nan
    with np.errstate(invalid="ignore"):
        for name, (fn, *_rest) in UNARY.items():
            lo, hi = fn(a(nan, 0.0), a(1.0, nan))
            assert np.all(arith.is_poisoned(lo, hi)), name
        for name, (fn, *_rest) in BINARY.items():
            lo, hi = fn(a(nan, 0.0), a(1.0, 1.0), a(0.5, 0.5), a(2.0, nan))
            assert np.all(arith.is_poisoned(lo, hi)), name
        for fn in (arith.lt, arith.le, arith.eq, arith.ne, arith.logic_and, arith.logic_or):
            lo, hi = fn(a(nan, 0.0), a(1.0, 1.0), a(0.5, 0.5), a(2.0, nan))
            assert np.all(arith.is_poisoned(lo, hi)), fn.__name__
        lo, hi = arith.if_else_zero(a(nan, 1.0), a(1.0, 1.0), a(0.5, nan), a(2.0, 1.0))
        assert np.all(arith.is_poisoned(lo, hi))


def test_overflow_goes_to_infinity_or_poison_never_to_a_finite_bound() -> None:
    with np.errstate(over="ignore", invalid="ignore"):
        lo, hi = arith.exp(a(710.0, 0.0), a(711.0, 710.0))
        assert np.isnan(lo[0])  # every value overflows: lower bound is not representable
        assert lo[1] <= 1.0 and hi[1] == math.inf
        lo, hi = arith.mul(a(1e200, -1e200), a(1e200, 1.0), a(1e200, 1e200), a(1e200, 1e200))
        assert np.isnan(lo[0]) and lo[1] == -math.inf and hi[1] >= 1e200
        lo, hi = arith.twice(a(1e308, -1e308), a(1e308, 1.0))
        assert lo[0] == arith.MAX and hi[0] == math.inf and lo[1] == -math.inf
        lo, hi = arith.add(a(arith.MAX), a(arith.MAX), a(arith.MAX), a(arith.MAX))
        assert np.isnan(lo[0]) or (lo[0] <= arith.MAX and hi[0] == math.inf)


def test_outward_rounding_widens_every_inexact_result() -> None:
    lo, hi = arith.add(a(0.1), a(0.1), a(0.2), a(0.2))
    assert lo[0] < 0.1 + 0.2 < hi[0]
    assert MP.mpf(lo[0]) < MP.mpf(0.1) + MP.mpf(0.2) < MP.mpf(hi[0])
    # a zero result still gets a (subnormal) margin on both sides
    lo, hi = arith.sub(a(1.0), a(1.0), a(1.0), a(1.0))
    assert lo[0] < 0.0 < hi[0]
    # the step is at least one ulp, at every magnitude
    x = 10.0 ** np.linspace(-320, 308, 2000)
    assert np.all(arith.down(x) < x) and np.all(arith.up(x) > x)
    assert np.all(arith.down(-x) < -x) and np.all(arith.up(-x) > -x)


def test_exact_operations_are_exact() -> None:
    lo, hi = arith.neg(a(1.0, -2.0), a(3.0, -1.0))
    assert list(lo) == [-3.0, 1.0] and list(hi) == [-1.0, 2.0]
    lo, hi = arith.fabs(a(-2.0, 1.0, -3.0), a(1.0, 2.0, -1.0))
    assert list(lo) == [0.0, 1.0, 1.0] and list(hi) == [2.0, 2.0, 3.0]
    lo, hi = arith.fmin(a(0.0), a(2.0), a(1.0), a(1.5))
    assert (lo[0], hi[0]) == (0.0, 1.5)
    lo, hi = arith.twice(a(0.1), a(0.3))
    assert (lo[0], hi[0]) == (0.2, 0.6)


def test_comparisons_logic_and_if_else_zero() -> None:
    lo, hi = arith.lt(a(0, 2, 0), a(1, 3, 2), a(2, 0, 1), a(3, 1, 3))
    assert list(lo) == [1, 0, 0] and list(hi) == [1, 0, 1]
    lo, hi = arith.le(a(1), a(1), a(1), a(2))
    assert (lo[0], hi[0]) == (1, 1)
    lo, hi = arith.eq(a(1, 0, 0), a(1, 1, 1), a(1, 2, 0.5), a(1, 3, 0.5))
    assert list(lo) == [1, 0, 0] and list(hi) == [1, 0, 1]
    lo, hi = arith.ne(a(1, 0), a(1, 1), a(1, 2), a(1, 3))
    assert list(lo) == [0, 1] and list(hi) == [0, 1]
    lo, hi = arith.logic_not(a(0, 1, -1), a(0, 2, 1))
    assert list(lo) == [1, 0, 0] and list(hi) == [1, 0, 1]
    lo, hi = arith.logic_and(a(1, 0, -1), a(2, 0, 1), a(1, 1, 1), a(1, 1, 1))
    assert list(lo) == [1, 0, 0] and list(hi) == [1, 0, 1]
    lo, hi = arith.logic_or(a(0, 0), a(0, 0), a(0, 0), a(0, 1))
    assert list(lo) == [0, 0] and list(hi) == [0, 1]
    # c certainly true -> x; certainly false -> exactly 0 (even if x is poisoned); else hull
    lo, hi = arith.if_else_zero(a(1, 0, 0), a(2, 0, 1), a(3, math.nan, 3), a(4, math.nan, 4))
    assert list(lo) == [3, 0, 0] and list(hi) == [4, 0, 4]


def test_pow_domains() -> None:
    with np.errstate(invalid="ignore", divide="ignore"):
        lo, hi = arith.pow_real(a(-1.0, 0.0, 0.0), a(4.0, 4.0, 4.0), 0.5)
        assert np.isnan(lo[0]) and lo[1] == 0.0 and 2.0 <= hi[1] < 2.001
        lo, hi = arith.pow_real(a(0.0), a(4.0), -0.5)
        assert np.isnan(lo[0])
        lo, hi = arith.pow_int(a(-2.0, -1.0), a(-1.0, 1.0), -1)
        assert -1.0 >= lo[0] > -1.001 and -0.5 <= hi[0] < -0.499 and np.isnan(lo[1])
        # general pow: negative base with an integer point exponent is defined
        lo, hi = arith.pow(a(-2.0, -2.0, 1.0), a(-1.0, -1.0, 2.0), a(3.0, 0.5, 0.5), a(3.0, 0.5, 1))
        assert -8.0 >= lo[0] > -8.001 and -1.0 <= hi[0] < -0.999
        assert np.isnan(lo[1])  # (-2)**0.5
        assert 1.0 >= lo[2] > 0.999 and 2.0 <= hi[2] < 2.001
        lo, hi = arith.pow_int(a(math.nan, 2.0), a(1.0, 3.0), 0)
        assert np.isnan(lo[0]) and (lo[1], hi[1]) == (1.0, 1.0)


# ---------------------------------------------------------------------------------------------
# the libm assumption: numpy's functions are within LIBM_ULPS / 2 ulps on this machine
# ---------------------------------------------------------------------------------------------


def _ulp_error(computed: np.ndarray, exact: list[Any]) -> float:
    worst = 0.0
    for c, e in zip(computed, exact, strict=True):
        ef = float(e)
        if not math.isfinite(ef) or not math.isfinite(c):
            continue
        worst = max(worst, float(abs(MP.mpf(c) - e) / math.ulp(ef if ef != 0 else 2.0**-1074)))
    return worst


_LIBM = {
    "sin": (np.sin, MP.sin, (-1e3, 1e3)),
    "cos": (np.cos, MP.cos, (-1e3, 1e3)),
    "tan": (np.tan, MP.tan, (-20, 20)),
    "exp": (np.exp, MP.exp, (-700, 700)),
    "expm1": (np.expm1, MP.expm1, (-30, 30)),
    "log": (np.log, MP.log, "log"),
    "log1p": (np.log1p, MP.log1p, (-0.999, 100)),
    "sqrt": (np.sqrt, MP.sqrt, "log"),
    "tanh": (np.tanh, MP.tanh, (-20, 20)),
    "sinh": (np.sinh, MP.sinh, (-700, 700)),
    "cosh": (np.cosh, MP.cosh, (-700, 700)),
    "atan": (np.arctan, MP.atan, (-1e3, 1e3)),
    "asin": (np.arcsin, MP.asin, (-1, 1)),
    "acos": (np.arccos, MP.acos, (-1, 1)),
}


@pytest.mark.parametrize("name", sorted(_LIBM))
def test_numpy_libm_error_is_within_half_the_slack(name: str) -> None:
    fn, exact, dom = _LIBM[name]
    rng = np.random.default_rng(3)
    if dom == "log":
        x = 10.0 ** rng.uniform(-300, 300, 1500)
    else:
        x = rng.uniform(dom[0], dom[1], 1500)
        x[:200] = rng.uniform(-1e-3, 1e-3, 200) * (dom[1] - dom[0])  # near 0 as well
        x = np.clip(x, dom[0], dom[1])
    err = _ulp_error(fn(x), [exact(MP.mpf(v)) for v in x])
    assert err < LIBM_ULPS / 2, f"{name}: numpy error {err:.2f} ulp"


def test_numpy_power_atan2_hypot_errors() -> None:
    rng = np.random.default_rng(4)
    b = 10.0 ** rng.uniform(-3, 3, 1000)
    e = rng.uniform(-20, 20, 1000)
    pairs = list(zip(b, e, strict=True))
    assert _ulp_error(np.power(b, e), [MP.mpf(u) ** MP.mpf(v) for u, v in pairs]) < LIBM_ULPS / 2
    y, x = rng.uniform(-10, 10, (2, 1000))
    pairs = list(zip(y, x, strict=True))
    exact = [MP.atan2(MP.mpf(u), MP.mpf(v)) for u, v in pairs]
    assert _ulp_error(np.arctan2(y, x), exact) < LIBM_ULPS / 2
    exact = [MP.hypot(MP.mpf(u), MP.mpf(v)) for u, v in pairs]
    assert _ulp_error(np.hypot(y, x), exact) < LIBM_ULPS / 2
