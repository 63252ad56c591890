"""Every enclosure form of the taylor backend, and the interval backend's natural extension,
contains the true values of random rows built from every operation the interval engine
implements, jumps and kinks included (issue 22).

A row is a random expression of the local time ``u`` and two entries of X; each example
encloses it over a small time interval at a point X and over a small box of X, through
:meth:`TaylorBackend.forms` (each form checked on its own, so that a wrong one cannot hide
behind a tighter one). The oracle is independent of CasADi and of the interval engine: the
same expression evaluated with mpmath (120 bits) at the interval's ends, the box's corners
and random points. Where the real row is undefined at a sample (a square root of a negative,
a division by 0, ...) the oracle gives no verdict and the example is rejected.
"""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import casadi as ca
import mpmath
import numpy as np
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from motionspec.backends import smooth
from motionspec.backends.taylor import TaylorBackend
from motionspec.interval import IntervalFunction

MP = mpmath.MPContext()
MP.prec = 120

UNARY = ("neg", "sq", "twice", "sqrt", "exp", "expm1", "log", "log1p", "sin", "cos", "tan",
         "asin", "acos", "atan", "sinh", "cosh", "tanh", "fabs", "floor", "ceil", "sign",
         "not", "inv")
BINARY = ("add", "sub", "mul", "div", "pow", "fmin", "fmax", "atan2", "hypot", "lt", "le",
          "eq", "ne", "and", "or")


def _node(children):
    return st.one_of(
        st.tuples(st.sampled_from(UNARY), children),
        st.tuples(st.just("constpow"), children, st.sampled_from(POWERS)),
        st.tuples(st.sampled_from(BINARY), children, children),
        st.tuples(st.just("if_else"), children, children, children))


#: Exponents of ``constpow``: integers of both signs and fractions below and above 1 and 2.
POWERS = (-2.0, -1.0, 0.5, 1.5, 2.0, 2.5, 3.0)
LEAVES = st.one_of(st.just(("u",)), st.just(("x", 0)), st.just(("x", 1)),
                   st.tuples(st.just("c"), st.sampled_from([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0,
                                                            1.5, 2.0, 3.0])))
EXPRS = st.recursive(LEAVES, _node, max_leaves=6)


def _sx(e, u, x):
    """The CasADi expression of a tree."""
    if e[0] == "u":
        return u
    if e[0] == "x":
        return x[e[1]]
    if e[0] == "c":
        return ca.SX(e[1])
    if e[0] == "constpow":
        return _sx(e[1], u, x) ** e[2]
    a = [_sx(c, u, x) for c in e[1:]]
    op = e[0]
    table = {
        "neg": lambda: -a[0], "sq": lambda: a[0] * a[0], "twice": lambda: a[0] + a[0],
        "sqrt": lambda: ca.sqrt(a[0]), "exp": lambda: ca.exp(a[0]),
        "expm1": lambda: ca.expm1(a[0]), "log": lambda: ca.log(a[0]),
        "log1p": lambda: ca.log1p(a[0]), "sin": lambda: ca.sin(a[0]),
        "cos": lambda: ca.cos(a[0]), "tan": lambda: ca.tan(a[0]),
        "asin": lambda: ca.asin(a[0]), "acos": lambda: ca.acos(a[0]),
        "atan": lambda: ca.atan(a[0]), "sinh": lambda: ca.sinh(a[0]),
        "cosh": lambda: ca.cosh(a[0]), "tanh": lambda: ca.tanh(a[0]),
        "fabs": lambda: ca.fabs(a[0]), "floor": lambda: ca.floor(a[0]),
        "ceil": lambda: ca.ceil(a[0]), "sign": lambda: ca.sign(a[0]),
        "not": lambda: ca.logic_not(a[0]), "inv": lambda: 1 / a[0],
        "add": lambda: a[0] + a[1], "sub": lambda: a[0] - a[1], "mul": lambda: a[0] * a[1],
        "div": lambda: a[0] / a[1], "pow": lambda: ca.power(a[0], a[1]),
        "fmin": lambda: ca.fmin(a[0], a[1]), "fmax": lambda: ca.fmax(a[0], a[1]),
        "atan2": lambda: ca.atan2(a[0], a[1]), "hypot": lambda: ca.hypot(a[0], a[1]),
        "lt": lambda: a[0] < a[1], "le": lambda: a[0] <= a[1], "eq": lambda: a[0] == a[1],
        "ne": lambda: a[0] != a[1], "and": lambda: ca.logic_and(a[0], a[1]),
        "or": lambda: ca.logic_or(a[0], a[1]),
        "if_else": lambda: ca.if_else(a[0], a[1], a[2]),
    }
    return table[op]()


class Undefined(Exception):
    """The real row has no value at this point."""


def _pow(a, b):
    if a > 0:
        return MP.power(a, b)
    if a == 0:
        if b > 0:
            return MP.mpf(0)
        if b == 0:
            return MP.mpf(1)
        raise Undefined
    if b == MP.floor(b):
        return MP.power(a, b)
    raise Undefined


_FOLDED: dict[int, float | None] = {}


def _folded(e) -> float | None:
    """The float constant CasADi folds a subtree into (``if_else`` of a constant condition,
    a function of constants...), or None: where it folds, that constant is the row's graph."""
    if id(e) not in _FOLDED:
        sx = _sx(e, ca.SX.sym("u"), ca.SX.sym("x", 2))
        _FOLDED[id(e)] = float(ca.DM(sx)) if sx.is_constant() else None
    return _FOLDED[id(e)]


def _mp(e, u, x):
    """The real value of a tree at (u, x) (mpmath), or :class:`Undefined`."""
    if e[0] != "c" and (value := _folded(e)) is not None:
        if not np.isfinite(value):
            raise Undefined
        return MP.mpf(value)
    if e[0] == "u":
        return u
    if e[0] == "x":
        return x[e[1]]
    if e[0] == "c":
        return MP.mpf(e[1])
    op = e[0]
    if op == "constpow":
        return _pow(_mp(e[1], u, x), MP.mpf(e[2]))
    if op == "if_else":  # only the branch taken is evaluated, as CasADi's value is
        return _mp(e[2] if _mp(e[1], u, x) != 0 else e[3], u, x)
    a = [_mp(c, u, x) for c in e[1:]]

    def need(ok):
        if not ok:
            raise Undefined

    if op in ("sqrt",):
        need(a[0] >= 0)
    if op == "log":
        need(a[0] > 0)
    if op == "log1p":
        need(a[0] > -1)
    if op in ("asin", "acos"):
        need(-1 <= a[0] <= 1)
    if op == "inv":
        need(a[0] != 0)
    if op == "div":
        need(a[1] != 0)
    if op == "tan":
        need(MP.cos(a[0]) != 0)
    truth = [v != 0 for v in a]
    table = {
        "neg": lambda: -a[0], "sq": lambda: a[0] ** 2, "twice": lambda: 2 * a[0],
        "sqrt": lambda: MP.sqrt(a[0]), "exp": lambda: MP.exp(a[0]),
        "expm1": lambda: MP.expm1(a[0]), "log": lambda: MP.log(a[0]),
        "log1p": lambda: MP.log1p(a[0]), "sin": lambda: MP.sin(a[0]),
        "cos": lambda: MP.cos(a[0]), "tan": lambda: MP.tan(a[0]),
        "asin": lambda: MP.asin(a[0]), "acos": lambda: MP.acos(a[0]),
        "atan": lambda: MP.atan(a[0]), "sinh": lambda: MP.sinh(a[0]),
        "cosh": lambda: MP.cosh(a[0]), "tanh": lambda: MP.tanh(a[0]),
        "fabs": lambda: abs(a[0]), "floor": lambda: MP.floor(a[0]),
        "ceil": lambda: MP.ceil(a[0]), "sign": lambda: MP.sign(a[0]),
        "not": lambda: MP.mpf(not truth[0]), "inv": lambda: 1 / a[0],
        "add": lambda: a[0] + a[1], "sub": lambda: a[0] - a[1], "mul": lambda: a[0] * a[1],
        "div": lambda: a[0] / a[1], "pow": lambda: _pow(a[0], a[1]),
        "fmin": lambda: min(a[0], a[1]), "fmax": lambda: max(a[0], a[1]),
        "atan2": lambda: MP.atan2(a[0], a[1]), "hypot": lambda: MP.hypot(a[0], a[1]),
        "lt": lambda: MP.mpf(a[0] < a[1]), "le": lambda: MP.mpf(a[0] <= a[1]),
        "eq": lambda: MP.mpf(a[0] == a[1]), "ne": lambda: MP.mpf(a[0] != a[1]),
        "and": lambda: MP.mpf(truth[0] and truth[1]),
        "or": lambda: MP.mpf(truth[0] or truth[1]),
    }
    return table[op]()


class Span:
    """The span functions :class:`TaylorBackend` calls (as ``SpanFunctions`` through the
    backend's ``_Bound``), for one row of the test's own, of ``(u, X)``."""

    def __init__(self, row: ca.SX, u: ca.SX, x: ca.SX, branches: smooth.Branches) -> None:
        self.row, self.u, self.x, self.branches = row, u, x, branches
        self._tapes: dict = {}

    def _tape(self, key, build):
        if key not in self._tapes:
            self._tapes[key] = IntervalFunction(ca.Function("f", [self.u, self.x], [build()]))
        return self._tapes[key]

    def value(self, lo, hi):
        return self._tape("value", lambda: self.row)(lo, hi)

    def d1(self, lo, hi):
        return self._tape("d1", lambda: ca.jtimes(self.row, self.u, ca.SX(1)))(lo, hi)

    def d2(self, lo, hi):
        return self._tape("d2", lambda: ca.jtimes(ca.jtimes(self.row, self.u, ca.SX(1)),
                                                  self.u, ca.SX(1)))(lo, hi)

    def jac_x(self, lo, hi, moving=None):
        moving = tuple(range(self.x.numel())) if moving is None else moving
        return self._tape(("jac", moving),
                          lambda: ca.jacobian(self.row, self.x[list(moving)]))(lo, hi)

    def jac_x_du(self, lo, hi, moving):
        return self._tape(("jac_du", moving), lambda: ca.jtimes(
            ca.jacobian(self.row, self.x[list(moving)]), self.u, ca.SX(1)))(lo, hi)

    def hess_x(self, lo, hi, moving):
        def upper():
            xs = self.x[list(moving)]
            grad = ca.jacobian(self.row, xs)
            return ca.horzcat(*[ca.jacobian(grad[:, i], xs[i:]) for i in range(len(moving))])

        return self._tape(("hess", moving), upper)(lo, hi)

    def guards(self, lo, hi):
        return self._tape("guards", lambda: ca.vertcat(*self.branches.guards))(lo, hi)


def _backend(row: ca.SX, u: ca.SX, x: ca.SX) -> tuple[TaylorBackend, Span]:
    """A taylor backend whose only row is ``row`` (its problem-free parts set by hand)."""
    fun = ca.Function("row", [u, x], [row])
    unsafe = any(fun.instruction_id(k) not in smooth.SAFE for k in range(fun.n_instructions()))
    branches = smooth.Branches.of(row, np.flatnonzero([unsafe]))
    backend = TaylorBackend.__new__(TaylorBackend)
    backend.options = {}
    backend.__dict__["functions"] = SimpleNamespace(branches=branches)
    backend.__dict__["rough"] = branches.rows_mask(1)
    return backend, Span(row, u, x, branches)


def _check(name, lo, hi, values, where):
    lo, hi = float(lo), float(hi)
    for v, (uu, xx) in zip(values, where, strict=True):
        assert MP.mpf(lo) <= v <= MP.mpf(hi), (name, lo, hi, float(v), uu, xx)


#: A coordinate of the box's centre: often exactly where fabs, sign, comparisons with 0 and
#: atan2's cut switch, so that boxes straddle them.
COORD = st.one_of(st.just(0.0), st.just(-1.0), st.floats(-2.0, 2.0))


@settings(max_examples=50, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(expr=EXPRS, u0=st.floats(0.0, 1.0), log_w=st.floats(-5.0, 0.0),
       centre=st.tuples(COORD, COORD),
       log_r=st.floats(-5.0, -0.3), seed=st.integers(0, 2**31 - 1))
# Pieces straddling a kink, a step or atan2's cut, in u or in X, always tried first.
@example(("fabs", ("x", 0)), 0.2, -1.0, (0.0, 0.0), -1.0, 0)
@example(("atan2", ("x", 0), ("x", 1)), 0.2, -1.0, (0.0, -1.0), -1.0, 1)
@example(("atan2", ("sub", ("u",), ("c", 0.5)), ("c", -1.0)), 0.45, -1.0, (0.0, 0.0), -2.0, 2)
@example(("floor", ("add", ("u",), ("u",))), 0.45, -1.0, (0.0, 0.0), -2.0, 3)
@example(("sign", ("sub", ("u",), ("x", 0))), 0.45, -1.0, (0.5, 0.0), -2.0, 4)
@example(("fmax", ("u",), ("mul", ("x", 0), ("x", 1))), 0.45, -1.0, (0.5, 1.0), -2.0, 5)
@example(("fmin", ("neg", ("u",)), ("x", 1)), 0.45, -1.0, (0.0, -0.5), -1.5, 6)
@example(("if_else", ("lt", ("u",), ("x", 0)), ("u",), ("neg", ("u",))), 0.45, -1.0,
         (0.5, 0.0), -2.0, 7)
@example(("mul", ("u",), ("le", ("x", 0), ("u",))), 0.45, -1.0, (0.5, 0.0), -2.0, 8)
@example(("ceil", ("sub", ("x", 0), ("u",))), 0.45, -1.0, (0.5, 0.0), -2.0, 9)
@example(("sqrt", ("sub", ("u",), ("c", 0.5))), 0.5, -1.0, (0.0, 0.0), -2.0, 10)
@example(("constpow", ("x", 0), 1.5), 0.5, -1.0, (0.0, 0.0), -2.0, 11)
def test_every_form_encloses_random_rows(expr, u0, log_w, centre, log_r, seed) -> None:
    u, x = ca.SX.sym("u"), ca.SX.sym("x", 2)
    try:
        row = _sx(expr, u, x)
        backend, span = _backend(row, u, x)
    except NotImplementedError:  # an operation CasADi's simplification made unsupported
        return
    _FOLDED.clear()  # keyed by id: this example's trees only
    rng = np.random.default_rng(seed)
    w = 10.0 ** log_w
    u_lo, u_hi = min(u0, 1.0 - w), min(u0, 1.0 - w) + w
    c = np.array(centre)
    r = 10.0 ** log_r
    pieces = [(c, c), (c - r, c + r)]  # at a point X, and over a box of X
    for x_lo, x_hi in pieces:
        forms = backend.forms(span, np.array([u_lo]), np.array([u_hi]), x_lo[None, :],
                              x_hi[None, :])
        us = np.concatenate([[u_lo, u_hi, 0.5 * (u_lo + u_hi)], rng.uniform(u_lo, u_hi, 20)])
        corners = [np.where(bits, x_hi, x_lo) for bits in itertools.product([0, 1], repeat=2)]
        xs = corners + [x_lo + (x_hi - x_lo) * rng.random(2) for _ in range(4)]
        where = [(uu, xx) for uu in us for xx in (xs if x_hi[0] > x_lo[0] else [x_lo])]
        try:
            values = [_mp(expr, MP.mpf(float(uu)), [MP.mpf(float(v)) for v in xx])
                      for uu, xx in where]
        except (Undefined, ZeroDivisionError, ValueError):
            assume(False)  # no verdict: the real row is undefined at a sample
        for name, (f_lo, f_hi) in forms.items():
            _check(name, f_lo[0, 0], f_hi[0, 0], values, where)


def test_natural_extensions_of_branch_operations_hold_across_their_jumps() -> None:
    """atan2 on boxes that touch or cross its cut (y = 0 exactly, -0.0, x <= 0) or hold the
    origin, and floor, ceil, sign, fabs, fmin, fmax on intervals across their jumps and
    kinks, by both engines where they implement them: every mpmath value of a dense grid of
    each box (corners and edges included) lies inside."""
    y, x = ca.SX.sym("y"), ca.SX.sym("x")
    cases = {
        "atan2": (ca.atan2(y, x), lambda a, b: MP.atan2(a, b)),
        "floor": (ca.floor(y + x), lambda a, b: MP.floor(a + b)),
        "ceil": (ca.ceil(y - x), lambda a, b: MP.ceil(a - b)),
        "sign": (ca.sign(y * x), lambda a, b: MP.sign(a * b)),
        "fabs": (ca.fabs(y - x), lambda a, b: abs(a - b)),
        "fmin": (ca.fmin(y, x), lambda a, b: min(a, b)),
        "fmax": (ca.fmax(y, x), lambda a, b: max(a, b)),
    }
    boxes = [((0.0, 0.0), (-2.0, -1.0)), ((-0.0, 0.0), (-2.0, -1.0)), ((-1e-300, 0.0),
             (-1.0, -1.0)), ((0.0, 1e-300), (-1.0, -0.5)), ((-0.5, 0.5), (-1.0, -1.0)),
             ((-0.5, 0.5), (-0.5, 0.5)), ((0.0, 1.0), (-1.0, 0.0)), ((-1.0, -0.0),
             (-1.0, 1.0)), ((-3.0, 3.0), (-3.0, -2.0)), ((1.0, 2.0), (-3.0, 3.0)),
             ((-1.0, 1.0), (1.0, 1.0)), ((2.0, 2.0), (-2.0, -2.0))]
    grid = np.linspace(0.0, 1.0, 13)
    for name, (expr, exact) in cases.items():
        fun = ca.Function(name, [y, x], [expr])
        # "auto" runs the compiled VM where it implements the operation (and a compiler
        # exists), else numpy: both engines' rules are checked where both exist.
        for engine in dict.fromkeys(["numpy", IntervalFunction(fun).engine]):
            tape = IntervalFunction(fun, engine=engine)
            for (ylo, yhi), (xlo, xhi) in boxes:
                (lo,), (hi,) = tape([[ylo], [xlo]], [[yhi], [xhi]])
                lo, hi = MP.mpf(float(lo[0, 0])), MP.mpf(float(hi[0, 0]))
                for a in ylo + (yhi - ylo) * grid:
                    for b in xlo + (xhi - xlo) * grid:
                        v = exact(MP.mpf(float(a)), MP.mpf(float(b)))
                        assert lo <= v <= hi, (name, engine, (ylo, yhi, xlo, xhi), a, b)
