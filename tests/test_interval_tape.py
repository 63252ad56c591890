"""IntervalFunction (the tape interpreter) on random expression graphs, dynamics Jacobians,
and the API's edge cases.

Three independent checks per random function and batch of boxes:

1. points: CasADi's float evaluation at the corners and at random points of every box lies
   inside the enclosure; where CasADi's value is not finite, the true value (mpmath, 200
   bits, interpreting the same tape) does, or the enclosure is the whole line where the
   function is undefined;
2. per instruction (via ``IntervalFunction.trace``): each operation's result contains the
   rigorous (mpmath) image of the engine's own operand intervals, and lies within the
   :func:`allowance`: that image widened by LIBM_ULPS + 8 ulps, plus the documented
   conservative cases (critical-point margins of sin/cos/tan, atan2 off its monotone
   regions, poison on overflow); by induction the whole evaluation is sound and tight;
3. whole function: the enclosure contains mpmath.iv's natural extension of the same tape;
   for smooth graphs it lies within the natural extension computed with the allowance, and
   where that is well-conditioned it agrees with the natural extension to 1e-9 relative to
   the largest intermediate magnitude.

The number of points checked is printed at the end of the run (``interval tape: ...``).
"""

from __future__ import annotations

import math
import threading
from collections import Counter
from collections.abc import Callable, Iterator
from typing import Any

import casadi as ca
import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from mpmath.ctx_iv import MPIntervalContext

from motionspec.interval import LIBM_ULPS, IntervalFunction, arith, op_name, supported_operations

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")

IV = MPIntervalContext()
IV.prec = 200
MP = mpmath.MPContext()
MP.prec = 200
UNDEF = None  # an undefined value (domain violation somewhere)
UNKNOWN = "unknown"  # an exact value beyond the float range: not checked
_BIG = MP.mpf(arith.MAX)

TIGHT_REL = (LIBM_ULPS + 8) * 2.0**-52
TIGHT_ABS = 2.0**-880  # above the engine's absolute outward steps (16 x 2**-900)
SLACK_REL = 2.0**-150
SLACK_ABS = 2.0**-1070
N_VARS = 3

SETTINGS = settings(
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def counter(request: pytest.FixtureRequest) -> Iterator[Counter[str]]:
    """Counts checked points; reported in the terminal summary of the run."""
    counts: Counter[str] = Counter()
    yield counts
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None and counts:
        reporter.write_line(
            "interval tape: "
            + ", ".join(f"{v:,} {k}" for k, v in sorted(counts.items()))
        )


# ---------------------------------------------------------------------------------------------
# random expressions
# ---------------------------------------------------------------------------------------------

_X = ca.SX.sym("x", N_VARS)

UNARY_SX: dict[str, Callable[[Any], Any]] = {
    "neg": lambda x: -x,
    "twice": lambda x: 2 * x,
    "sq": lambda x: x**2,
    "cube": lambda x: x**3,
    "inv": lambda x: 1 / x,
    "inv_sq": lambda x: x**-2,
    "sqrt": ca.sqrt,
    "pow_1.5": lambda x: x**1.5,
    "exp": ca.exp,
    "expm1": ca.expm1,
    "log": ca.log,
    "log1p": ca.log1p,
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "atan": ca.atan,
    "asin": ca.asin,
    "acos": ca.acos,
    "tanh": ca.tanh,
    "sinh": ca.sinh,
    "cosh": ca.cosh,
    "fabs": ca.fabs,
    "floor": ca.floor,
    "ceil": ca.ceil,
    "sign": ca.sign,
    "not": ca.logic_not,
}
BINARY_SX: dict[str, Callable[[Any, Any], Any]] = {
    "add": lambda x, y: x + y,
    "sub": lambda x, y: x - y,
    "mul": lambda x, y: x * y,
    "div": lambda x, y: x / y,
    "fmin": ca.fmin,
    "fmax": ca.fmax,
    "pow": lambda x, y: x**y,
    "atan2": ca.atan2,
    "hypot": ca.hypot,
    "lt": lambda x, y: x < y,
    "le": lambda x, y: x <= y,
    "eq": lambda x, y: x == y,
    "ne": lambda x, y: x != y,
    "and": ca.logic_and,
    "or": ca.logic_or,
}
SMOOTH_UNARY = ["neg", "twice", "sq", "cube", "sin", "cos", "atan", "tanh", "fabs", "exp"]
SMOOTH_BINARY = ["add", "sub", "mul", "fmin", "fmax", "hypot"]

_constants = st.one_of(
    st.sampled_from([0.5, 2.0, -1.5, 3.0, 0.1, 1e-3, 7.25, -0.0, 1.0]),
    st.floats(-5, 5, allow_subnormal=False),
)
# weights: the arithmetic of dynamics graphs is drawn more often than the exotic operations
_COMMON = ["add", "sub", "mul", "mul", "sq", "sin", "cos", "neg", "twice"]


@st.composite
def graphs(draw: st.DrawFn, unary: list[str], binary: list[str], ifelse: bool) -> Any:
    """A random expression DAG with shared sub-expressions, as (nodes, outputs).

    Nodes are built bottom-up; each operand is an earlier node, usually a recent one, so the
    graphs are deep and reuse values (like dynamics graphs: work slots get reused, shared
    values are read many times).
    """
    nodes: list[Any] = [("var", i) for i in range(N_VARS)]
    nodes += [("const", c) for c in draw(st.lists(_constants, min_size=1, max_size=3))]
    common = [op for op in _COMMON if op in unary or op in binary]
    n_ops = max(draw(st.integers(2, 30)), draw(st.integers(2, 30)))  # favour larger
    for _ in range(n_ops):
        def operand() -> int:
            lo = draw(st.sampled_from([0, max(0, len(nodes) - 4)]))
            return draw(st.integers(lo, len(nodes) - 1))

        op = draw(st.sampled_from(unary + binary + common * 2 + (["ifelse"] if ifelse else [])))
        if op == "ifelse":
            nodes.append((op, operand(), operand(), operand(), operand()))
        elif op in unary:
            nodes.append((op, operand()))
        else:
            nodes.append((op, operand(), operand()))
    extra = draw(st.lists(st.integers(0, len(nodes) - 1), max_size=2))
    return nodes, [*range(max(0, len(nodes) - 3), len(nodes)), *extra]


def build(graph: Any) -> Any:
    """SX outputs of a graph (CasADi simplifies as it builds, as it would in real use)."""
    nodes, outputs = graph
    sx: list[Any] = []
    for node in nodes:
        kind, args = node[0], node[1:]
        if kind == "var":
            sx.append(_X[args[0]])
        elif kind == "const":
            sx.append(ca.SX(args[0]))
        elif kind == "ifelse":
            c1, c2, t, e = (sx[i] for i in args)
            sx.append(ca.if_else(c1 < c2, t, e))
        elif kind in UNARY_SX:
            sx.append(UNARY_SX[kind](sx[args[0]]))
        else:
            sx.append(BINARY_SX[kind](sx[args[0]], sx[args[1]]))
    return ca.vertcat(*[sx[i] for i in outputs])


def function_of(graph: Any) -> ca.Function:
    """The cse'd SX function of a graph.

    Graphs that CasADi folds into a non-finite constant (log(-1.5), exp(1e3)) are skipped:
    the oracles cannot know the real value such a constant stands for (the engine's handling
    of non-finite constants is tested separately)."""
    f = ca.Function("g", [_X], [ca.cse(build(graph))])
    for k in range(f.n_instructions()):
        if f.instruction_id(k) == ca.OP_CONST:
            assume(math.isfinite(f.instruction_constant(k)))
    return f


# ---------------------------------------------------------------------------------------------
# boxes
# ---------------------------------------------------------------------------------------------

_centre = st.one_of(
    st.floats(-3, 3),
    st.floats(-1, 1),
    st.floats(-50, 50),
    st.sampled_from([0.0, 1.0, -1.0, math.pi / 2, math.pi]),
)
_width = st.one_of(
    st.just(0.0),
    st.just(2.0**-40),
    st.floats(1e-12, 1e-4),
    st.floats(1e-4, 0.5),
    st.floats(0.5, 4.0),
)
boxes = st.lists(
    st.lists(st.tuples(_centre, _width), min_size=N_VARS, max_size=N_VARS),
    min_size=1,
    max_size=6,
)


def box_arrays(spec: list[list[tuple[float, float]]]) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([[c for c, _ in b] for b in spec])
    hi = np.array([[c + w for c, w in b] for b in spec])
    return lo, hi


def sample_points(lo: np.ndarray, hi: np.ndarray, n_random: int, seed: int) -> np.ndarray:
    """Corners and random points of each box: shape (boxes, points, vars)."""
    rng = np.random.default_rng(seed)
    n_var = lo.shape[1]
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * n_var, indexing="ij")).reshape(n_var, -1).T
    t = np.concatenate([corners, rng.uniform(0, 1, (n_random, n_var))])
    pts = lo[:, None, :] + t[None, :, :] * (hi - lo)[:, None, :]
    return np.minimum(np.maximum(pts, lo[:, None, :]), hi[:, None, :])


# ---------------------------------------------------------------------------------------------
# mpmath interpreters of a tape (independent of the engine: plain per-instruction loops)
# ---------------------------------------------------------------------------------------------


def _widen(lo: Any, hi: Any) -> tuple[Any, Any]:
    return (
        lo - abs(lo) * MP.mpf(2) ** -190 - MP.mpf(2) ** -1100,
        hi + abs(hi) * MP.mpf(2) ** -190 + MP.mpf(2) ** -1100,
    )


def _ends(x: Any) -> tuple[Any, Any]:
    return MP.make_mpf(x._mpi_[0]), MP.make_mpf(x._mpi_[1])


def _iv(x: tuple[Any, Any]) -> Any:
    return IV.mpf([x[0], x[1]])


def _mono(
    fn: Callable[[Any], Any],
    x: tuple[Any, Any],
    increasing: bool = True,
    floor: Any = None,
    ceil: Any = None,
) -> Any:
    """Monotone function on end points, widened by 2**-190; clamped to the function's range
    (``floor``, ``ceil``) so that the widening never leaves it (sqrt(sqrt([0, 0])) must not
    see a negative lower bound)."""
    a, b = fn(x[0]), fn(x[1])
    lo, hi = _widen(a, b) if increasing else _widen(b, a)
    if floor is not None:
        lo = max(lo, floor)
    if ceil is not None:
        hi = min(hi, ceil)
    return lo, hi


def _has0(x: tuple[Any, Any]) -> bool:
    return x[0] <= 0 <= x[1]


def _mig_mag(x: tuple[Any, Any]) -> tuple[Any, Any]:
    mig = MP.mpf(0) if _has0(x) else min(abs(x[0]), abs(x[1]))
    return mig, max(abs(x[0]), abs(x[1]))


def _truth(x: tuple[Any, Any]) -> tuple[int, int]:
    """(certainly nonzero, possibly nonzero) as 0/1."""
    return int(not _has0(x)), int(not (x[0] == 0 and x[1] == 0))


def _pole_inside(x: tuple[Any, Any]) -> bool:
    if not (MP.isfinite(x[0]) and MP.isfinite(x[1])):
        return True
    k = MP.ceil(x[0] / MP.pi - MP.mpf(0.5))
    return bool((k + MP.mpf(0.5)) * MP.pi <= x[1])


def _pow_iv(x: tuple[Any, Any], y: tuple[Any, Any]) -> Any:
    if x[0] > 0:
        return _ends(IV.exp(_iv(y) * IV.log(_iv(x))))
    if x[0] >= 0 and y[0] > 0:
        # x**y >= 0 exactly here: widening the 0 below it would put a following sqrt or log
        # outside its domain and make the oracle call a sound enclosure undefined.
        return MP.mpf(0), _widen(MP.mpf(0), max(x[1] ** y[0], x[1] ** y[1]))[1]
    if y[0] == y[1] and MP.isint(y[0]):
        n = int(y[0])
        if n == 0:
            return MP.mpf(1), MP.mpf(1)
        if n < 0 and _has0(x):
            return UNDEF
        return _ends(_iv(x) ** n)
    return UNDEF


def _atan2_iv(y: tuple[Any, Any], x: tuple[Any, Any]) -> Any:
    if x[0] > 0 or y[0] > 0 or y[1] < 0:
        corners = [MP.atan2(a, b) for a in y for b in x]
        return _widen(min(corners), max(corners))
    return -MP.pi, MP.pi


def _bool(certain: bool, possible: bool) -> tuple[Any, Any]:
    return MP.mpf(int(certain)), MP.mpf(int(possible))


def iv_op(op: int, args: list[Any], same: bool) -> Any:
    """Rigorous, tight image of one operation over interval operands (mpf pairs).

    ``same``: both operands are the same value (the same work slot), e.g. x*x.
    """
    if any(a is UNDEF for a in args):
        if op == ca.OP_IF_ELSE_ZERO and args[0] is not UNDEF and _truth(args[0])[1] == 0:
            return MP.mpf(0), MP.mpf(0)
        return UNDEF
    x = args[0]
    y = args[1] if len(args) > 1 else None
    if op == ca.OP_ASSIGN:
        return x
    if op == ca.OP_ADD:
        return _ends(2 * _iv(x)) if same else _ends(_iv(x) + _iv(y))
    if op == ca.OP_SUB:
        return _ends(_iv(x) - _iv(y))
    if op == ca.OP_MUL:
        return _ends(_iv(x) ** 2) if same else _ends(_iv(x) * _iv(y))
    if op == ca.OP_DIV:
        return UNDEF if _has0(y) else _ends(_iv(x) / _iv(y))
    if op == ca.OP_NEG:
        return -x[1], -x[0]
    if op == ca.OP_TWICE:
        return 2 * x[0], 2 * x[1]
    if op == ca.OP_SQ:
        return _ends(_iv(x) ** 2)
    if op == ca.OP_INV:
        return UNDEF if _has0(x) else _ends(1 / _iv(x))
    if op == ca.OP_SQRT:
        return UNDEF if x[0] < 0 else _mono(MP.sqrt, x, floor=0)
    if op == ca.OP_EXP:
        return _mono(MP.exp, x, floor=0)
    if op == ca.OP_EXPM1:
        return _mono(MP.expm1, x, floor=-1)
    if op == ca.OP_LOG:
        return UNDEF if x[0] <= 0 else _mono(MP.log, x)
    if op == ca.OP_LOG1P:
        return UNDEF if x[0] <= -1 else _mono(MP.log1p, x)
    if op == ca.OP_SIN:
        return _ends(IV.sin(_iv(x)))
    if op == ca.OP_COS:
        return _ends(IV.cos(_iv(x)))
    if op == ca.OP_TAN:
        return UNDEF if _pole_inside(x) else _mono(MP.tan, x)
    if op == ca.OP_ATAN:
        return _mono(MP.atan, x)
    if op in (ca.OP_ASIN, ca.OP_ACOS):
        if x[0] < -1 or x[1] > 1:
            return UNDEF
        return _mono(MP.asin, x) if op == ca.OP_ASIN else _mono(MP.acos, x, False, floor=0)
    if op == ca.OP_TANH:
        return _mono(MP.tanh, x, floor=-1, ceil=1)
    if op == ca.OP_SINH:
        return _mono(MP.sinh, x)
    if op == ca.OP_COSH:
        mig, mag = _mig_mag(x)
        lo, hi = _widen(MP.cosh(mig), MP.cosh(mag))
        return max(lo, 1), hi
    if op == ca.OP_FABS:
        return _mig_mag(x)
    if op == ca.OP_FLOOR:
        return MP.floor(x[0]), MP.floor(x[1])
    if op == ca.OP_CEIL:
        return MP.ceil(x[0]), MP.ceil(x[1])
    if op == ca.OP_SIGN:
        return MP.sign(x[0]), MP.sign(x[1])
    if op == ca.OP_FMIN:
        return min(x[0], y[0]), min(x[1], y[1])
    if op == ca.OP_FMAX:
        return max(x[0], y[0]), max(x[1], y[1])
    if op in (ca.OP_POW, ca.OP_CONSTPOW):
        return _pow_iv(x, y)
    if op == ca.OP_ATAN2:
        return _atan2_iv(x, y)
    if op == ca.OP_HYPOT:
        return _ends(IV.sqrt(_iv(x) ** 2 + _iv(y) ** 2))
    if op == ca.OP_LT:
        return _bool(x[1] < y[0], x[0] < y[1])
    if op == ca.OP_LE:
        return _bool(x[1] <= y[0], x[0] <= y[1])
    overlap = x[0] <= y[1] and y[0] <= x[1] if y is not None else False
    certain_eq = y is not None and x[0] == x[1] == y[0] == y[1]
    if op == ca.OP_EQ:
        return _bool(certain_eq, overlap)
    if op == ca.OP_NE:
        return _bool(not overlap, not certain_eq)
    if op == ca.OP_NOT:
        c, p = _truth(x)
        return _bool(not p, not c)
    if op in (ca.OP_AND, ca.OP_OR):
        (cx, px), (cy, py) = _truth(x), _truth(y)
        if op == ca.OP_AND:
            return _bool(bool(cx and cy), bool(px and py))
        return _bool(bool(cx or cy), bool(px or py))
    if op == ca.OP_IF_ELSE_ZERO:
        c, p = _truth(x)
        if c:
            return y
        if not p:
            return MP.mpf(0), MP.mpf(0)
        return min(y[0], 0), max(y[1], 0)
    raise AssertionError(f"no oracle for {op_name(op)}")


def point_op(op: int, args: list[Any]) -> Any:
    """Exact value (200 bits) of one operation at a point; UNDEF outside its domain."""
    if op == ca.OP_IF_ELSE_ZERO and args[0] not in (UNDEF, UNKNOWN) and args[0] == 0:
        return MP.mpf(0)
    if any(a is UNDEF for a in args):
        return UNDEF
    if any(a is UNKNOWN for a in args):
        return UNKNOWN
    r = iv_op(op, [(a, a) for a in args], same=False)
    if r is UNDEF:
        return UNDEF
    lo, hi = r
    if op in (ca.OP_FLOOR, ca.OP_CEIL, ca.OP_SIGN, ca.OP_FABS, ca.OP_NEG, ca.OP_TWICE):
        return lo
    return (lo + hi) / 2  # a degenerate enclosure of width ~2**-190 relative


def interpret(
    f: ca.Function,
    inputs: list[Any],
    op_fn: Callable[..., Any],
    interval: bool,
    overflow: list[bool] | None = None,
) -> Any:
    """Run the tape of ``f`` with mpmath values: a list of outputs (nonzeros), each a list.

    ``overflow`` (interval mode): set to [True] if some value left the float range."""
    w: list[Any] = [None] * f.sz_w()
    outs: list[list[Any]] = [[MP.mpf(0)] * f.nnz_out(i) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins = f.instruction_input(k)
        o = f.instruction_output(k)
        if op == ca.OP_INPUT:
            w[o[0]] = inputs[ins[0]][ins[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = w[ins[0]]
        elif op == ca.OP_CONST:
            c = MP.mpf(f.instruction_constant(k))
            w[o[0]] = (c, c) if interval else c
        elif interval:
            r = op_fn(op, [w[i] for i in ins], len(ins) == 2 and ins[0] == ins[1])
            if r is not UNDEF:
                # beyond the float range the engine has overflowed: widen to infinity
                # (this also keeps mpmath from reducing sin(10**1000) modulo pi)
                lo, hi = r
                if overflow is not None and max(abs(lo), abs(hi)) > _BIG:
                    overflow[0] = True
                lo = -MP.inf if lo < -_BIG else min(lo, _BIG)
                hi = MP.inf if hi > _BIG else max(hi, -_BIG)
                r = (lo, hi)
            w[o[0]] = r
        else:
            r = op_fn(op, [w[i] for i in ins])
            w[o[0]] = UNKNOWN if r not in (UNDEF, UNKNOWN) and abs(r) > _BIG else r
    return outs


# ---------------------------------------------------------------------------------------------
# the three checks
# ---------------------------------------------------------------------------------------------


def _mpf(x: float) -> Any:
    return MP.mpf(float(x))


def _contains(lo: float, hi: float, v: Any, rel: float) -> bool:
    """v (mpf) inside [lo, hi] up to the oracle's own slack."""
    slack = abs(v) * rel + SLACK_ABS
    return bool(_mpf(lo) <= v + slack and v - slack <= _mpf(hi))


def check_points(
    f: ca.Function,
    F: IntervalFunction,
    lo: np.ndarray,
    hi: np.ndarray,
    counter: Counter[str],
    n_random: int = 56,
    n_exact: int = 3,
    seed: int = 0,
) -> None:
    """Check 1: CasADi (and exact mpmath) values at points of every box are enclosed."""
    elo, ehi = F(lo, hi)
    pts = sample_points(lo, hi, n_random, seed)
    n_box, n_pts, _ = pts.shape
    flat = pts.reshape(-1, N_VARS)
    fm = f.map(flat.shape[0])
    vals = [np.asarray(v).reshape(-1, flat.shape[0]).T for v in fm.call([flat.T])]
    for o, v in enumerate(vals):
        v = v.reshape(n_box, n_pts, -1)
        inside = (elo[o][:, None, :] <= v) & (v <= ehi[o][:, None, :])
        counter["CasADi points"] += v.size
        for b, p, j in zip(*np.nonzero(~inside), strict=True):
            x = [[_mpf(t) for t in pts[b, p]]]
            exact = interpret(f, x, point_op, interval=False)[o][j]
            where = f"output {o}[{j}] box {b} point {pts[b, p]!r}: CasADi {v[b, p, j]!r}"
            enc = f"[{elo[o][b, j]!r}, {ehi[o][b, j]!r}]"
            assert not np.isfinite(v[b, p, j]), f"{where} outside {enc}"
            if exact is UNKNOWN:
                continue
            if exact is UNDEF:
                assert elo[o][b, j] == -math.inf and ehi[o][b, j] == math.inf, f"{where} {enc}"
            else:
                assert _contains(elo[o][b, j], ehi[o][b, j], exact, 2.0**-100), f"{where} {enc}"
    # exact values at the first corners (and a random point) of each box
    for b in range(n_box):
        for p in [*range(min(n_exact - 1, n_pts)), n_pts - 1]:
            x = [[_mpf(t) for t in pts[b, p]]]
            exact = interpret(f, x, point_op, interval=False)
            for o, out in enumerate(exact):
                for j, e in enumerate(out):
                    if e is UNKNOWN:
                        continue
                    counter["exact points"] += 1
                    if e is UNDEF:
                        assert elo[o][b, j] == -math.inf and ehi[o][b, j] == math.inf
                    else:
                        assert _contains(elo[o][b, j], ehi[o][b, j], e, 2.0**-100), (
                            f"output {o}[{j}] at {pts[b, p]!r}: exact {e} outside "
                            f"[{elo[o][b, j]!r}, {ehi[o][b, j]!r}]"
                        )


def _sound(elo: float, ehi: float, ref: tuple[Any, Any], scale: Any = None) -> bool:
    """[elo, ehi] contains the exact image ``ref`` (up to the oracle's own slack, relative to
    ``scale`` or to the bound itself); infinite exact ends must be matched."""
    lo, hi = _mpf(elo), _mpf(ehi)
    ok = True
    for e, r, sign in ((lo, ref[0], 1), (hi, ref[1], -1)):
        if MP.isinf(r):
            ok = ok and (e == r or sign * r > 0)  # -inf lower must be -inf; +inf lower: any
        else:
            slack = abs(r if scale is None else scale) * SLACK_REL + SLACK_ABS
            ok = ok and bool(sign * (e - r) <= slack)
    return ok


def _within(elo: float, ehi: float, allowed: tuple[Any, Any]) -> bool:
    """[elo, ehi] inside the allowance (unbounded or beyond-float allowance ends: no limit)."""
    ok = True
    if MP.isfinite(allowed[0]) and abs(allowed[0]) < arith.MAX / 2:
        ok = ok and bool(_mpf(elo) >= allowed[0])
    if MP.isfinite(allowed[1]) and abs(allowed[1]) < arith.MAX / 2:
        ok = ok and bool(_mpf(ehi) <= allowed[1])
    return ok


def _crit_margin(x: tuple[Any, Any], period: Any) -> Any:
    """Twice the engine's critical-point margin of sin/cos/tan, in radians."""
    t = max(abs(x[0]), abs(x[1])) / period
    return 2 * period * (arith._CRIT_ABS + arith._CRIT_REL * t)


def allowance(op: int, args: list[Any], same: bool) -> Any:
    """The widest result the engine may return for one operation: the exact image of the
    operands, with the documented conservative cases (sin/cos/tan see critical points within
    their margin, atan2 gives [-pi, pi] off its monotone regions), widened by TIGHT_REL."""
    if op in (ca.OP_SIN, ca.OP_COS, ca.OP_TAN) and args[0] is not UNDEF:
        x = args[0]
        if MP.isfinite(x[0]) and MP.isfinite(x[1]):
            m = _crit_margin(x, 2 * MP.pi if op != ca.OP_TAN else MP.pi)
            args = [(x[0] - m, x[1] + m)]
    if op == ca.OP_ATAN2 and UNDEF not in args:
        y, x = args
        if not (x[0] > 0 or y[0] > 0 or y[1] < 0):
            return -MP.pi * (1 + TIGHT_REL), MP.pi * (1 + TIGHT_REL)
    r = iv_op(op, args, same)
    if r is UNDEF:
        return r
    return (
        r[0] - abs(r[0]) * TIGHT_REL - TIGHT_ABS,
        r[1] + abs(r[1]) * TIGHT_REL + TIGHT_ABS,
    )


def check_trace(f: ca.Function, F: IntervalFunction, lo: Any, hi: Any, n_boxes: int) -> int:
    """Check 2: every operation against the oracle applied to the engine's own operands."""
    checked = 0
    for step in F.trace(lo, hi):
        op = f.instruction_id(step.instruction)
        if op in (ca.OP_INPUT, ca.OP_CONST, ca.OP_PARAMETER):
            continue
        ins = f.instruction_input(step.instruction)
        same = len(ins) == 2 and ins[0] == ins[1]
        rlo, rhi = (np.broadcast_to(r, (n_boxes,)) for r in step.result)
        for b in range(n_boxes):
            args = [(float(np.broadcast_to(a[0], rlo.shape)[b]),
                     float(np.broadcast_to(a[1], rlo.shape)[b])) for a in step.args]
            poisoned_args = [math.isnan(a) or math.isnan(c) for a, c in args]
            poisoned = math.isnan(rlo[b]) or math.isnan(rhi[b])
            where = f"{step.op} (instruction {step.instruction}) box {b}: args {args}"
            mp_args = [UNDEF if bad else (_mpf(a), _mpf(c))
                       for (a, c), bad in zip(args, poisoned_args, strict=True)]
            ref = iv_op(op, mp_args, same)
            checked += 1
            if ref is UNDEF:
                assert poisoned, f"{where}: should be poisoned, got [{rlo[b]!r}, {rhi[b]!r}]"
                continue
            allowed = allowance(op, mp_args, same)
            if poisoned:
                unbounded = not (MP.isfinite(ref[0]) and MP.isfinite(ref[1]))
                huge = max(abs(ref[0]), abs(ref[1])) > arith.MAX / 4
                assert unbounded or huge or allowed is UNDEF, (
                    f"{where}: poisoned but the exact image is [{ref[0]}, {ref[1]}]"
                )
                continue
            assert _sound(rlo[b], rhi[b], ref), (
                f"{where}: UNSOUND [{rlo[b]!r}, {rhi[b]!r}] misses exact [{ref[0]}, {ref[1]}]"
            )
            assert allowed is UNDEF or _within(rlo[b], rhi[b], allowed), (
                f"{where}: [{rlo[b]!r}, {rhi[b]!r}] wider than allowed {allowed} "
                f"(exact [{ref[0]}, {ref[1]}])"
            )
    return checked


_DISCONTINUOUS = {
    ca.OP_FLOOR, ca.OP_CEIL, ca.OP_SIGN, ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_NOT,
    ca.OP_AND, ca.OP_OR, ca.OP_IF_ELSE_ZERO,
}


def check_natural_extension(
    f: ca.Function, F: IntervalFunction, lo: np.ndarray, hi: np.ndarray, tight: bool
) -> None:
    """Check 3: the enclosure contains mpmath.iv's natural extension of the same tape, and
    (``tight``) lies inside the natural extension computed with check 2's per-operation
    :func:`allowance` instead of the exact image; where the allowance changes the result by
    less than 1e-10 of the largest intermediate magnitude (a well-conditioned graph), the
    engine must also agree with the natural extension to 1e-9 of it.

    Skipped for tapes with discontinuous operations (floor, sign, comparisons, ...): there
    the oracle's own 2**-190 widening can cross a jump that the engine, rightly, does not
    (floor(cosh([0, 0])): the engine clamps cosh to >= 1 and gets [1, 1], the widened oracle
    [0, 1]). Check 2 covers those operations rigorously, one at a time.
    """
    ops = {f.instruction_id(k) for k in range(f.n_instructions())}
    if ops & _DISCONTINUOUS:
        return
    elo, ehi = F(lo, hi)
    for b in range(lo.shape[0]):
        box = [[(_mpf(lo[b, i]), _mpf(hi[b, i])) for i in range(N_VARS)]]
        scale = [MP.mpf(1)]

        def op_fn(op: int, args: list[Any], same: bool, scale: list[Any] = scale) -> Any:
            r = iv_op(op, args, same)
            if r is not UNDEF:
                scale.extend(abs(t) for t in r if MP.isfinite(t))
            return r

        overflow = [False]
        ref = interpret(f, box, op_fn, interval=True, overflow=overflow)
        wide = interpret(f, box, allowance, interval=True) if tight else ref
        s = max(scale)
        for o, out in enumerate(ref):
            for j, r in enumerate(out):
                e_lo, e_hi = _mpf(elo[o][b, j]), _mpf(ehi[o][b, j])
                where = f"output {o}[{j}] box {b}: [{e_lo}, {e_hi}] vs natural extension {r}"
                if r is UNDEF:
                    assert e_lo == -MP.inf and e_hi == MP.inf, where
                    continue
                assert _sound(elo[o][b, j], ehi[o][b, j], r, s), f"UNSOUND: {where}"
                w = wide[o][j]
                # an overflow poisons the engine's value (documented): no tightness to check
                if not tight or overflow[0] or not all(MP.isfinite(t) for t in (*r, *w)):
                    continue
                assert w[0] <= e_lo and e_hi <= w[1], f"too wide: {where}, allowance {w}"
                if max(r[0] - w[0], w[1] - r[1]) <= s * 1e-10:
                    tol = s * 1e-9
                    assert r[0] - e_lo <= tol and e_hi - r[1] <= tol, f"{where} (scale {s})"


# ---------------------------------------------------------------------------------------------
# property tests
# ---------------------------------------------------------------------------------------------


@SETTINGS
@given(graph=graphs(list(UNARY_SX), list(BINARY_SX), ifelse=True), spec=boxes)
def test_random_graphs_enclose_casadi_and_exact_values(
    graph: Any, spec: list[list[tuple[float, float]]], counter: Counter[str]
) -> None:
    f = function_of(graph)
    F = IntervalFunction(f)
    lo, hi = box_arrays(spec)
    check_points(f, F, lo, hi, counter)
    counter["traced operations"] += check_trace(f, F, lo, hi, lo.shape[0])
    check_natural_extension(f, F, lo, hi, tight=False)


@SETTINGS
@given(graph=graphs(SMOOTH_UNARY, SMOOTH_BINARY, ifelse=False), spec=boxes)
def test_smooth_graphs_agree_with_mpmath_natural_extension(
    graph: Any, spec: list[list[tuple[float, float]]], counter: Counter[str]
) -> None:
    f = function_of(graph)
    F = IntervalFunction(f)
    lo, hi = box_arrays(spec)
    check_natural_extension(f, F, lo, hi, tight=True)
    check_points(f, F, lo, hi, counter, n_random=8, n_exact=1)


# ---------------------------------------------------------------------------------------------
# a rigid-body-like graph and its Jacobians
# ---------------------------------------------------------------------------------------------


def planar_chain_torques(n: int) -> tuple[Any, Any, Any, Any]:
    """Inverse dynamics (recursive Newton-Euler) of an n-link planar chain in SX."""
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    length = [0.3 - 0.03 * i for i in range(n)]
    mass = [2.0 - 0.3 * i for i in range(n)]
    inertia = [m * ell**2 / 12 for m, ell in zip(mass, length, strict=True)]
    theta, w, al, acc = 0, 0, 0, ca.vertcat(0, 9.81)  # gravity as a base acceleration
    frames = []
    for i in range(n):
        theta, w, al = theta + q[i], w + qd[i], al + qdd[i]
        r = length[i] * ca.vertcat(ca.cos(theta), ca.sin(theta))
        rc = 0.5 * r
        a_c = acc + al * ca.vertcat(-rc[1], rc[0]) - w**2 * rc
        acc = acc + al * ca.vertcat(-r[1], r[0]) - w**2 * r
        frames.append((r, rc, a_c, al))
    force, torque, taus = ca.vertcat(0, 0), 0, [None] * n
    cross = lambda u, v: u[0] * v[1] - u[1] * v[0]  # noqa: E731
    for i in reversed(range(n)):
        r, rc, a_c, al = frames[i]
        f_i = mass[i] * a_c
        torque = torque + inertia[i] * al + cross(rc, f_i) + cross(r, force)
        force = f_i + force
        taus[i] = torque
    return q, qd, qdd, ca.vertcat(*taus)


def test_jacobians_of_rigid_body_dynamics(counter: Counter[str]) -> None:
    q, qd, qdd, tau = planar_chain_torques(3)
    x = ca.vertcat(q, qd, qdd)
    v = ca.SX.sym("v", 9)
    jac = ca.jacobian(ca.vertcat(tau, ca.sin(q[0]) * qd[1]), x)  # last row sparse
    jt = ca.jtimes(tau, x, v)  # forward mode, as the mean-value forms use it
    f = ca.Function("dyn", [x, v], [ca.cse(tau), ca.cse(jac), ca.cse(jt)])
    F = IntervalFunction(f)
    assert f.sparsity_out(1).nnz() < f.numel_out(1)  # a sparse Jacobian
    rng = np.random.default_rng(11)
    n_box, n_pts = 40, 250
    mid = rng.uniform(-2, 2, (n_box, 18))
    rad = 10.0 ** rng.uniform(-6, -1, (n_box, 1)) * np.ones((1, 18))
    lo, hi = mid - rad, mid + rad
    elo, ehi = F([lo[:, :9], lo[:, 9:]], [hi[:, :9], hi[:, 9:]])
    pts = lo[:, None, :] + rng.uniform(0, 1, (n_box, n_pts, 18)) * (hi - lo)[:, None, :]
    pts[:, 0], pts[:, 1] = lo, hi
    flat = pts.reshape(-1, 18)
    vals = f.map(flat.shape[0]).call([flat[:, :9].T, flat[:, 9:].T])
    for o, val in enumerate(vals):
        dense = np.asarray(ca.densify(val)) if o == 1 else np.asarray(val)
        dense = dense.reshape(f.size1_out(o), f.size2_out(o), -1, order="F")
        dense = dense.reshape(f.numel_out(o), -1, order="F").T.reshape(n_box, n_pts, -1)
        assert np.all(elo[o][:, None, :] <= dense) and np.all(dense <= ehi[o][:, None, :])
        counter["Jacobian points"] += dense.size
    # structural zeros of the Jacobian are exactly zero
    zero = np.ones(f.numel_out(1), dtype=bool)
    zero[np.asarray(f.sparsity_out(1).find())] = False
    assert np.all(elo[1][:, zero] == 0.0) and np.all(ehi[1][:, zero] == 0.0)
    # width shrinks with the box (the natural extension is first-order tight)
    width = (ehi[0] - elo[0]).max(axis=1)
    assert np.all(width[rad[:, 0] < 1e-5] < 1e-2)
    # every operation of the tape is sound and tight on a few of the boxes
    counter["traced operations"] += check_trace(
        f, F, [lo[:3, :9], lo[:3, 9:]], [hi[:3, :9], hi[:3, 9:]], 3
    )


# ---------------------------------------------------------------------------------------------
# API and edge cases
# ---------------------------------------------------------------------------------------------


def test_unsupported_operation_raises_at_construction() -> None:
    x = ca.SX.sym("x")
    for expr, name in ((ca.erf(x), "OP_ERF"), (ca.fmod(x, 2), "OP_FMOD")):
        with pytest.raises(NotImplementedError, match=name):
            IntervalFunction(ca.Function("f", [x], [expr]))
    assert "OP_SIN" in supported_operations() and "OP_ERF" not in supported_operations()


def test_mx_functions_must_be_expanded() -> None:
    x = ca.MX.sym("x", 2)
    f = ca.Function("f", [x], [ca.sin(x) * 2])
    with pytest.raises(TypeError, match="expand"):
        IntervalFunction(f)
    lo, hi = IntervalFunction(f.expand())(np.array([[0.0, 1.0]]), np.array([[0.5, 1.5]]))
    assert lo[0][0, 0] <= 0 and hi[0][0, 1] >= 2 * math.sin(1.5)


def test_sparse_inputs_and_outputs() -> None:
    s = ca.SX.sym("s", ca.Sparsity.lower(3))  # 6 nonzeros of 9, column-major
    y = ca.SX.sym("y")
    out = ca.SX(3, 3)
    out[0, 0] = s[2, 0] * y
    out[2, 2] = s[1, 1] + 1
    f = ca.Function("f", [s, y], [out, s.T])
    F = IntervalFunction(f)
    lo_s = np.arange(9.0).reshape(1, 9) - 0.5
    hi_s = lo_s + 1.0
    lo, hi = F([lo_s, np.array([[2.0]])], [hi_s, np.array([[3.0]])])
    assert lo[0].shape == (1, 9) and lo[1].shape == (1, 9)
    # s[2, 0] is dense index 2; s[1, 1] is dense index 4
    assert lo[0][0, 0] <= 1.5 * 2 and hi[0][0, 0] >= 2.5 * 3
    assert lo[0][0, 8] <= 4.5 and hi[0][0, 8] >= 5.5
    mask = np.ones(9, dtype=bool)
    mask[[0, 8]] = False
    assert np.all(lo[0][0, mask] == 0.0) and np.all(hi[0][0, mask] == 0.0)
    # s.T is upper triangular: dense (1, 0) of s.T is s[0, 1], a structural zero
    assert lo[1][0, 1] == 0.0 and lo[1][0, 3] == lo_s[0, 1]
    # the nonzero layout gives the same numbers
    nz_lo, nz_hi = F.call_nonzeros(
        [lo_s[:, f.sparsity_in(0).find()], np.array([[2.0]])],
        [hi_s[:, f.sparsity_in(0).find()], np.array([[3.0]])],
    )
    assert np.array_equal(nz_lo[0], lo[0][:, f.sparsity_out(0).find()])
    assert np.array_equal(nz_hi[1], hi[1][:, f.sparsity_out(1).find()])


def test_broadcast_chunks_and_repeated_calls_agree() -> None:
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p")
    f = ca.Function("f", [x, p], [ca.sin(x[0] * p) + x[1] ** 2, ca.cse(x * p)])
    rng = np.random.default_rng(5)
    lo = rng.uniform(-1, 1, (10, 2))
    hi = lo + rng.uniform(0, 0.5, (10, 2))
    a_lo, a_hi = IntervalFunction(f)([lo, np.array([[0.5]])], [hi, np.array([[0.7]])])
    F = IntervalFunction(f, chunk=3)
    b_lo, b_hi = F([lo, np.full((10, 1), 0.5)], [hi, np.full((10, 1), 0.7)])
    c_lo, c_hi = F([lo, [0.5]], [hi, [0.7]])
    for o in range(2):
        assert np.array_equal(a_lo[o], b_lo[o]) and np.array_equal(a_hi[o], b_hi[o])
        assert np.array_equal(b_lo[o], c_lo[o]) and np.array_equal(b_hi[o], c_hi[o])


def test_row_recycling_memory_budget_and_batch_splitting_do_not_change_results() -> None:
    q, qd, qdd, tau = planar_chain_torques(4)
    x = ca.vertcat(q, qd, qdd)
    f = ca.Function("j", [x], [ca.cse(ca.vertcat(tau, ca.vec(ca.jacobian(tau, x))))])
    rng = np.random.default_rng(8)
    lo = rng.uniform(-1, 1, (700, 12))
    hi = lo + rng.uniform(0, 0.1, (700, 12))
    ref = IntervalFunction(f)
    assert ref.n_work_rows < ref.n_instructions / 3  # dead values' rows are reused
    small = IntervalFunction(f, max_work_bytes=16 * ref.n_work_rows * 50, batch_elements=64)
    budget = 16 * ref.n_work_rows * 50
    assert small.chunk < 1024 and 16 * small.n_work_rows * small.chunk <= budget
    assert small.n_batches > ref.n_batches
    a_lo, a_hi = ref(lo, hi)
    b_lo, b_hi = small(lo, hi)
    assert np.array_equal(a_lo[0], b_lo[0]) and np.array_equal(a_hi[0], b_hi[0])
    # trace() runs without recycling rows: the values it reports for the instructions that
    # feed the outputs are the call's output numbers
    steps = {s.instruction: s for s in ref.trace(lo[:5], hi[:5])}
    find = f.sparsity_out(0).find()
    for k in range(f.n_instructions()):
        if f.instruction_id(k) != ca.OP_OUTPUT:
            continue
        slot = f.instruction_input(k)[0]
        writer = max(j for j in steps if j < k and f.instruction_output(j)[0] == slot)
        r_lo, r_hi = (np.broadcast_to(r, (5,)) for r in steps[writer].result)
        col = find[f.instruction_output(k)[1]]
        ok_lo = np.isnan(r_lo) | (r_lo == a_lo[0][:5, col])
        assert np.all(ok_lo) and np.all(np.isnan(r_hi) | (r_hi == a_hi[0][:5, col]))


def test_threads_do_not_share_work_arrays() -> None:
    q, qd, qdd, tau = planar_chain_torques(3)
    f = ca.Function("tau", [q, qd, qdd], [ca.cse(tau)])
    F = IntervalFunction(f)
    rng = np.random.default_rng(6)
    inputs = []
    for _ in range(4):
        lo = [rng.uniform(-1, 1, (300, 3)) for _ in range(3)]
        inputs.append((lo, [x + 0.01 for x in lo]))
    expected = [F(lo, hi)[0][0] for lo, hi in inputs]
    results: list[Any] = [None] * 4

    def work(i: int) -> None:
        for _ in range(5):
            results[i] = F(*inputs[i])[0][0]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r, e in zip(results, expected, strict=True):
        assert np.array_equal(r, e)


def test_input_validation() -> None:
    x = ca.SX.sym("x", 2)
    F = IntervalFunction(ca.Function("f", [x], [x[0] + x[1]]))
    with pytest.raises(ValueError, match="above"):
        F(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]]))
    with pytest.raises(ValueError, match="shape"):
        F(np.zeros((2, 3)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="rows"):
        F(np.zeros((2, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="1 input"):
        F([np.zeros((1, 2))] * 2, [np.zeros((1, 2))] * 2)


def test_nan_inputs_give_the_whole_line_only_where_used() -> None:
    x = ca.SX.sym("x", 2)
    F = IntervalFunction(
        ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]), x[1] * 2, ca.if_else(x[1] > 0, x[0], 0))])
    )
    lo, hi = F(np.array([[math.nan, -1.0]]), np.array([[1.0, -0.5]]))
    assert lo[0][0, 0] == -math.inf and hi[0][0, 0] == math.inf  # not [-1, 1]
    assert -2.0 >= lo[0][0, 1] > -2.001 and -1.0 <= hi[0][0, 1] < -0.999
    assert lo[0][0, 2] == 0.0 and hi[0][0, 2] == 0.0  # the NaN branch is never taken
    # [inf, inf] is not an interval of reals: unknown as well
    G = IntervalFunction(ca.Function("g", [x], [ca.vertcat(ca.sin(x[0]), -x[0], ca.fmin(x[0], 1))]))
    for bad in (math.inf, -math.inf):
        lo, hi = G(np.array([[bad, 1.0]]), np.array([[bad, 1.0]]))
        assert np.all(lo[0] == -math.inf) and np.all(hi[0] == math.inf)


def test_free_variables_and_infinite_constants() -> None:
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function(
        "f", [x], [x + y, ca.sin(y), ca.fmin(x, ca.inf), x * ca.inf], {"allow_free": True}
    )
    F = IntervalFunction(f)
    assert F.op_counts["OP_PARAMETER"] >= 1
    lo, hi = F(np.array([[1.0]]), np.array([[2.0]]))
    assert (lo[0][0, 0], hi[0][0, 0]) == (-math.inf, math.inf)
    assert (lo[1][0, 0], hi[1][0, 0]) == (-1.0, 1.0)
    assert (lo[2][0, 0], hi[2][0, 0]) == (1.0, 2.0)
    assert hi[3][0, 0] == math.inf


def test_products_and_quotients_with_constants(counter: Counter[str]) -> None:
    # constants on either side of * and / take the specialised path: check it against CasADi
    x = ca.SX.sym("x")
    consts = [2.5, -0.7, 3.0, -1e-3, 1e5, 0.1]
    exprs = [e for c in consts for e in (x * c, c * x, x / c, c / x, c - x * c)]
    f = ca.Function("f", [x], [ca.vertcat(*exprs)])
    F = IntervalFunction(f)
    lo = np.array([[-2.0], [0.3], [1.0], [-1e-3], [5.0]])
    hi = np.array([[-1.0], [0.3], [4.0], [-1e-3], [5.5]])
    elo, ehi = F(lo, hi)
    t = np.linspace(0, 1, 101)
    pts = (lo + t[None, :] * (hi - lo)).ravel()
    vals = np.asarray(f.map(pts.size).call([pts[None, :]])[0]).T.reshape(5, 101, -1)
    assert np.all((elo[0][:, None, :] <= vals) & (vals <= ehi[0][:, None, :]))
    counter["CasADi points"] += vals.size
    # and tight: a few ulps around the exact point values of the point boxes
    for b in (1, 3):
        exact = vals[b, 0]
        assert np.allclose(elo[0][b], exact, rtol=1e-15, atol=0)
        assert np.allclose(ehi[0][b], exact, rtol=1e-15, atol=0)


def test_if_else_with_a_decided_condition_is_exact_branch() -> None:
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.if_else(x > 0, ca.sqrt(x), -x)])
    F = IntervalFunction(f)
    lo, hi = F(np.array([[1.0], [-2.0], [-1.0]]), np.array([[4.0], [-1.0], [1.0]]))
    assert 1.0 >= lo[0][0, 0] > 0.999 and 2.0 <= hi[0][0, 0] < 2.001
    assert 1.0 >= lo[0][1, 0] > 0.999 and 2.0 <= hi[0][1, 0] < 2.001
    # undecided and sqrt of negatives on the untaken side: undefined somewhere -> whole line
    assert lo[0][2, 0] == -math.inf and hi[0][2, 0] == math.inf


def test_trace_and_properties() -> None:
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.sin(x[0]) * x[1] + 2.5])
    F = IntervalFunction(f)
    assert F.n_in == 1 and F.n_out == 1 and F.n_instructions == f.n_instructions()
    assert F.op_counts["OP_SIN"] == 1 and "IntervalFunction('f'" in repr(F)
    steps = F.trace(np.array([[0.0, 1.0]]), np.array([[1.0, 2.0]]))
    assert [s.op for s in steps] == [
        op_name(f.instruction_id(k))
        for k in range(f.n_instructions())
        if f.instruction_id(k) != ca.OP_OUTPUT
    ]
    assert steps[-1].op == "OP_ADD" and len(steps[-1].args) == 2
