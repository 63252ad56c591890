"""The compiled interval VM (motionspec.interval.native) against the numpy engine and mpmath.

* Per operation: random boxes (wide, tiny, unbounded, NaN, straddling 0, single floats) give
  the numpy engine's bounds bit for bit for the exact operations, and for every operation
  bounds that contain the true value (mpmath, 200 bits) at points sampled in the box; NaN and
  division by an interval containing 0 give [-inf, inf], as numpy does.
* Real tapes (the HOAP-3 kick's certificate values and their time derivative) and random SX
  graphs: the same, with an mpmath interpreter of the CasADi tape as the oracle.
* Fallbacks: an operation without C code, no compiler, a corrupt cached library, concurrent
  first uses; pickling and threads.
"""

from __future__ import annotations

import math
import os
import pickle
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, reject, settings
from hypothesis import strategies as st
from mpmath.ctx_mp import MPContext

from motionspec import cache
from motionspec.interval import IntervalFunction, native

ROOT = Path(__file__).resolve().parents[1]
# a context of its own: 200 bits without changing the global mpmath precision of other tests
mp = MPContext()
mp.prec = 200

pytestmark = pytest.mark.skipif(native.library() is None, reason="no C compiler")

SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

# name -> (SX expression of x (2 components), mpmath value at a point, exact in both engines)
OPS: dict[str, tuple[Callable[[Any], Any], Callable[..., Any], bool]] = {
    "add": (lambda x: x[0] + x[1], lambda a, b: a + b, True),
    "sub": (lambda x: x[0] - x[1], lambda a, b: a - b, True),
    "mul": (lambda x: x[0] * x[1], lambda a, b: a * b, True),
    "div": (lambda x: x[0] / x[1], lambda a, b: a / b, True),
    "fmin": (lambda x: ca.fmin(x[0], x[1]), lambda a, b: min(a, b), True),
    "fmax": (lambda x: ca.fmax(x[0], x[1]), lambda a, b: max(a, b), True),
    "mul_const": (lambda x: 2.75 * x[0], lambda a, b: mp.mpf(2.75) * a, True),
    "mul_neg_const": (lambda x: -0.3 * x[0], lambda a, b: mp.mpf(-0.3) * a, True),
    "div_const": (lambda x: x[0] / 3.0, lambda a, b: a / 3, True),
    "inv": (lambda x: 1.0 / x[0], lambda a, b: 1 / a, True),
    "sq": (lambda x: x[0] * x[0], lambda a, b: a * a, True),
    "twice": (lambda x: x[0] + x[0], lambda a, b: 2 * a, True),
    "neg": (lambda x: -x[0], lambda a, b: -a, True),
    "fabs": (lambda x: ca.fabs(x[0]), lambda a, b: abs(a), True),
    "floor": (lambda x: ca.floor(x[0]), lambda a, b: mp.floor(a), True),
    "ceil": (lambda x: ca.ceil(x[0]), lambda a, b: mp.ceil(a), True),
    "sign": (lambda x: ca.sign(x[0]), lambda a, b: mp.sign(a), True),
    "sqrt": (lambda x: ca.sqrt(x[0]), lambda a, b: mp.sqrt(a), True),
    "exp": (lambda x: ca.exp(x[0]), lambda a, b: mp.exp(a), False),
    "expm1": (lambda x: ca.expm1(x[0]), lambda a, b: mp.expm1(a), False),
    "log": (lambda x: ca.log(x[0]), lambda a, b: mp.log(a), False),
    "log1p": (lambda x: ca.log1p(x[0]), lambda a, b: mp.log1p(a), False),
    "sin": (lambda x: ca.sin(x[0]), lambda a, b: mp.sin(a), False),
    "cos": (lambda x: ca.cos(x[0]), lambda a, b: mp.cos(a), False),
    "tan": (lambda x: ca.tan(x[0]), lambda a, b: mp.tan(a), False),
    "asin": (lambda x: ca.asin(x[0]), lambda a, b: mp.asin(a), False),
    "acos": (lambda x: ca.acos(x[0]), lambda a, b: mp.acos(a), False),
    "atan": (lambda x: ca.atan(x[0]), lambda a, b: mp.atan(a), False),
    "sinh": (lambda x: ca.sinh(x[0]), lambda a, b: mp.sinh(a), False),
    "cosh": (lambda x: ca.cosh(x[0]), lambda a, b: mp.cosh(a), False),
    "tanh": (lambda x: ca.tanh(x[0]), lambda a, b: mp.tanh(a), False),
}

_FUNCS: dict[str, tuple[IntervalFunction, IntervalFunction]] = {}


def engines(name: str) -> tuple[IntervalFunction, IntervalFunction]:
    """(native, numpy) evaluators of one operation."""
    if name not in _FUNCS:
        x = ca.SX.sym("x", 2)
        f = ca.Function(name, [x], [OPS[name][0](x)])
        _FUNCS[name] = (IntervalFunction(f, engine="native"), IntervalFunction(f, engine="numpy"))
    return _FUNCS[name]


_SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, math.pi / 2, math.pi, 1e-300, 5e-324, 1e300, 1.7e308,
            math.inf, -math.inf, math.nan, 700.0, -745.0, 1e16, 2.0**-1022]


def random_boxes(seed: int, n: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` boxes of ``width`` components: ordinary, tiny, wide, huge, unbounded, NaN and
    special end points, and single floats."""
    rng = np.random.default_rng(seed)
    kind = rng.integers(0, 7, (n, width))
    mid = rng.uniform(-3, 3, (n, width)) * 10.0 ** rng.integers(-3, 3, (n, width))
    rad = 10.0 ** rng.uniform(-16, 1, (n, width))
    lo, hi = mid - rad, mid + rad
    wide = kind == 1
    lo[wide], hi[wide] = -(10.0 ** rng.uniform(0, 300, wide.sum())), 10.0 ** rng.uniform(
        -5, 300, wide.sum())
    single = kind == 2
    hi[single] = lo[single]
    special = kind == 3
    a = rng.choice(_SPECIAL, special.sum()) * rng.choice([-1.0, 1.0], special.sum())
    b = rng.choice(_SPECIAL, special.sum())
    lo[special], hi[special] = np.fmin(a, b), np.fmax(a, b)
    nan = kind == 4
    lo[nan] = math.nan
    unbounded = kind == 5
    hi[unbounded] = math.inf
    return lo, hi


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal values (+0 == -0; outputs carry no NaN: poison is [-inf, inf])."""
    return bool(np.array_equal(a, b))


def between(lo: np.ndarray, hi: np.ndarray, t: float | np.ndarray) -> np.ndarray:
    """``(1 - t) lo + t hi`` (which cannot overflow), in the box; an unbounded side is cut
    at the largest float, NaN bounds give 0."""
    big = np.finfo(np.float64).max
    flo = np.nan_to_num(lo, nan=0.0, posinf=big, neginf=-big)
    fhi = np.nan_to_num(hi, nan=0.0, posinf=big, neginf=-big)
    return np.clip((1.0 - t) * flo + t * fhi, np.minimum(flo, fhi), fhi)


def sample_points(lo: np.ndarray, hi: np.ndarray, k: int, rng: np.random.Generator
                  ) -> list[np.ndarray]:
    """Points of a box: the corners lo, hi and k uniform ones."""
    ts = [0.0, 1.0] + [rng.uniform(size=lo.shape) for _ in range(k)]
    return [between(lo, hi, t) for t in ts]


def inside(value: Any, lo: float, hi: float) -> bool:
    """Whether an mpmath value lies in [lo, hi] (True when it is not a real number: outside
    the domain, where the bounds' own tests check the poison)."""
    if not isinstance(value, mp.mpf) or not mp.isfinite(value):
        return True
    return mp.mpf(lo) <= value <= mp.mpf(hi)


def mp_point(f: Callable[..., Any], *args: float) -> Any:
    try:
        return f(*(mp.mpf(a) for a in args))
    except (ZeroDivisionError, ValueError):
        return None


@pytest.mark.parametrize("name", sorted(OPS))
@SETTINGS
@given(seed=st.integers(0, 2**32 - 1),
       extra=st.lists(st.tuples(st.floats(), st.floats()), max_size=4))
def test_operation_matches_numpy_and_mpmath(name: str, seed: int,
                                            extra: list[tuple[float, float]]) -> None:
    fast, slow = engines(name)
    assert fast.engine == "native"
    lo, hi = random_boxes(seed, 64, 2)
    for i, (a, b) in enumerate(extra):  # hypothesis' own floats, NaN and inf included
        lo[i, 0], hi[i, 0] = (a, b) if not a > b else (b, a)
    (nlo,), (nhi,) = fast(lo, hi)
    (plo,), (phi,) = slow(lo, hi)
    # poison, domain, overflow and the whole line: the same boxes in both engines
    assert same(np.isinf(nlo) & np.isinf(nhi), np.isinf(plo) & np.isinf(phi))
    exact = OPS[name][2]
    if exact:
        assert same(nlo, plo) and same(nhi, phi)
    else:
        finite = np.isfinite(plo) & np.isfinite(phi)
        tol = 1e-13 * np.maximum(np.abs(plo), np.abs(phi)) + 1e-300
        assert np.all(np.abs(nlo[finite] - plo[finite]) <= tol[finite])
        assert np.all(np.abs(nhi[finite] - phi[finite]) <= tol[finite])
    nan_in = np.isnan(lo).any(axis=1) | np.isnan(hi).any(axis=1)
    uses_y = name in ("add", "sub", "mul", "div", "fmin", "fmax")
    nan_in = nan_in if uses_y else np.isnan(lo[:, 0]) | np.isnan(hi[:, 0])
    assert np.all(np.isneginf(nlo[nan_in])) and np.all(np.isposinf(nhi[nan_in]))
    if name in ("div", "inv"):
        zero = (lo[:, 1] <= 0) & (hi[:, 1] >= 0) if name == "div" else (lo[:, 0] <= 0) & (
            hi[:, 0] >= 0)
        assert np.all(np.isneginf(nlo[zero])) and np.all(np.isposinf(nhi[zero]))
    rng = np.random.default_rng(seed)
    oracle = OPS[name][1]
    for box in range(0, 64, 4):
        if nan_in[box]:
            continue
        for p in sample_points(lo[box], hi[box], 3, rng):
            value = mp_point(oracle, p[0], p[1])
            assert inside(value, nlo[box, 0], nhi[box, 0]), (name, p, value, nlo[box], nhi[box])


# ---------------------------------------------------------------------------------------------
# tapes: an mpmath interpreter of CasADi's instructions is the oracle
# ---------------------------------------------------------------------------------------------

_MP_OPS: dict[int, Callable[..., Any]] = {
    ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b, ca.OP_MUL: lambda a, b: a * b,
    ca.OP_DIV: lambda a, b: a / b, ca.OP_NEG: lambda a: -a, ca.OP_SQ: lambda a: a * a,
    ca.OP_TWICE: lambda a: 2 * a, ca.OP_SIN: mp.sin, ca.OP_COS: mp.cos, ca.OP_EXP: mp.exp,
    ca.OP_TANH: mp.tanh, ca.OP_SQRT: mp.sqrt, ca.OP_ASSIGN: lambda a: a,
    ca.OP_INV: lambda a: 1 / a, ca.OP_FABS: abs, ca.OP_LOG: mp.log, ca.OP_TAN: mp.tan,
}
_UNARY_CODES = {ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE, ca.OP_SIN, ca.OP_COS, ca.OP_EXP, ca.OP_TANH,
                ca.OP_SQRT, ca.OP_ASSIGN, ca.OP_INV, ca.OP_FABS, ca.OP_LOG, ca.OP_TAN}


# Operations whose mpmath evaluation costs memory or time growing with the argument's
# magnitude (argument reduction, cosh/sinh's exp(-2x) test builds a 2**mag integer).
_MAG_BOUNDED = {ca.OP_SIN, ca.OP_COS, ca.OP_TAN, ca.OP_EXP, ca.OP_TANH}
#: Beyond 2**this the oracle gives up (the engine's floats overflowed long before: 2**1024).
_MAX_MAG = 1 << 16


class OracleGaveUp(Exception):
    """The mpmath oracle cannot evaluate this point: no verdict, neither pass nor fail."""


def mp_tape(f: ca.Function, args: list[np.ndarray]) -> list[list[Any]]:
    """Every output nonzero of ``f`` at one point (per input, its nonzeros), in mpmath;
    :class:`OracleGaveUp` where mpmath cannot (a chain of products reaches 2**(2**60),
    whose cosh raises OverflowError inside mpmath, or would allocate gigabytes first)."""
    work: dict[int, Any] = {}
    outs: list[list[Any]] = [[None] * f.nnz_out(i) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        ins, res = f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_CONST:
            work[res[0]] = mp.mpf(f.instruction_constant(k))
        elif op == ca.OP_INPUT:
            work[res[0]] = mp.mpf(float(args[ins[0]][ins[1]]))
        elif op == ca.OP_OUTPUT:
            outs[res[0]][res[1]] = work[ins[0]]
        else:
            operands = [work[i] for i in (ins[:1] if op in _UNARY_CODES else ins[:2])]
            if op in _MAG_BOUNDED and any(mp.isfinite(a) and a != 0 and mp.mag(a) > _MAX_MAG
                                          for a in operands):
                raise OracleGaveUp(f"{_MP_OPS[op]} of a number above 2**{_MAX_MAG}")
            try:
                work[res[0]] = _MP_OPS[op](*operands)
            except (OverflowError, MemoryError) as exc:
                raise OracleGaveUp(str(exc)) from None
    return outs


def check_tape(fast: IntervalFunction, slow: IntervalFunction, lo: list[np.ndarray],
               hi: list[np.ndarray], points: int, rng: np.random.Generator) -> None:
    """Native vs numpy bounds, and mpmath and CasADi values at sampled points inside."""
    assert fast.engine == "native" and slow.engine == "numpy"
    nlo, nhi = fast.call_nonzeros(lo, hi)
    plo, phi = slow.call_nonzeros(lo, hi)
    for a_lo, a_hi, b_lo, b_hi in zip(nlo, nhi, plo, phi, strict=True):
        finite = np.isfinite(b_lo) & np.isfinite(b_hi)
        assert same(finite, np.isfinite(a_lo) & np.isfinite(a_hi))
        a_lo, a_hi, b_lo, b_hi = a_lo[finite], a_hi[finite], b_lo[finite], b_hi[finite]
        scale = np.maximum(np.abs(b_lo), np.abs(b_hi)) + 1e-300
        # only the libm functions may differ (C's against numpy's), by a few ulps, amplified
        assert np.all(np.abs(a_lo - b_lo) <= 1e-9 * scale)
        assert np.all(np.abs(a_hi - b_hi) <= 1e-9 * scale)
    f = fast.function
    n = max(a.shape[0] for a in lo)
    for box in rng.choice(n, size=min(n, points), replace=False):
        box_lo = [a[min(box, a.shape[0] - 1)] for a in lo]
        box_hi = [a[min(box, a.shape[0] - 1)] for a in hi]
        t = rng.uniform()
        point = [between(bl, bh, t) for bl, bh in zip(box_lo, box_hi, strict=True)]
        try:
            exact = mp_tape(f, point)
        except ZeroDivisionError:  # a point where the function is undefined
            continue
        except OracleGaveUp:
            reject()  # no verdict on this example: not a pass of the engine either
        floats = [np.asarray(v).ravel(order="F") for v in f.call(point)]
        for o, values in enumerate(exact):
            for nz, v in enumerate(values):
                assert inside(v, nlo[o][box, nz], nhi[o][box, nz])
                if np.isfinite(floats[o][nz]):
                    assert nlo[o][box, nz] <= floats[o][nz] <= nhi[o][box, nz]


@pytest.fixture(scope="module")
def kick() -> dict[str, Any]:
    from motionspec.backends.spans import SpanFunctions, span_coefficients
    from motionspec.sip.problem import compile_task
    from motionspec.spec.loader import load_task

    problem = compile_task(load_task(str(ROOT / "tasks" / "hoap3_kick.yaml")))
    spans = SpanFunctions(problem)
    funcs = {}
    for name in ("value", "d1"):
        fast = getattr(spans, name)
        funcs[name] = (fast, IntervalFunction(fast.function, engine="numpy"))
    return {"problem": problem, "funcs": funcs, "poly": span_coefficients,
            "x0": np.asarray(problem.initial_guess(), dtype=float)}


@pytest.mark.parametrize("name", ["value", "d1"])
@settings(max_examples=6, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**32 - 1), log_radius=st.floats(-9, -1))
def test_kick_tapes(kick: dict[str, Any], name: str, seed: int, log_radius: float) -> None:
    problem = kick["problem"]
    fast, slow = kick["funcs"][name]
    rng = np.random.default_rng(seed)
    n = 300
    span = int(rng.integers(len(problem.basis.spans)))
    poly = kick["poly"](problem, span)[None, :]
    u_lo = rng.uniform(0, 1, (n, 1))
    u_hi = np.minimum(1.0, u_lo + 10.0 ** rng.uniform(-6, -1, (n, 1)))
    x = kick["x0"] + rng.normal(0, 0.05, (n, problem.n_x))
    rad = 10.0**log_radius * rng.uniform(0, 1, (n, problem.n_x))
    check_tape(fast, slow, [u_lo, x - rad, poly], [u_hi, x + rad, poly], 2, rng)


_GRAPH_OPS: dict[str, Callable[[Any, Any], Any]] = {
    "add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b, "sin": lambda a, b: ca.sin(a), "cos": lambda a, b: ca.cos(a),
    "sq": lambda a, b: a * a, "neg": lambda a, b: -a, "const": lambda a, b: 1.7 * a + 0.25,
    "exp": lambda a, b: ca.exp(ca.tanh(a)), "tanh": lambda a, b: ca.tanh(a),
    "twice": lambda a, b: a + a, "sqrt": lambda a, b: ca.sqrt(a),
}


@st.composite
def graphs(draw: st.DrawFn) -> ca.Function:
    """A small random SX graph over 3 inputs (shared sub-expressions, every VM op kind)."""
    x = ca.SX.sym("x", 3)
    nodes = [x[0], x[1], x[2]]
    for _ in range(draw(st.integers(3, 30))):
        i, j = draw(st.integers(0, len(nodes) - 1)), draw(st.integers(0, len(nodes) - 1))
        kind = draw(st.sampled_from(sorted(_GRAPH_OPS)))
        nodes.append(_GRAPH_OPS[kind](nodes[i], nodes[j]))
    return ca.Function("g", [x], [ca.cse(ca.vertcat(*nodes[-4:]))])


def _tower(n: int = 70) -> ca.Function:
    """tanh and sin of x0**(2**n): the kind of graph whose mpmath value overflowed
    mpmath's own cosh (a 2**(2**60) argument) and failed the test by chance (issue 24)."""
    x = ca.SX.sym("x", 3)
    e = x[0]
    for _ in range(n):
        e = e * e
    return ca.Function("g", [x], [ca.vertcat(ca.tanh(e), ca.sin(e * x[1]), x[2])])


@settings(max_examples=15, deadline=None)
@given(f=graphs(), seed=st.integers(0, 2**32 - 1))
@example(f=_tower(), seed=60)  # the oracle gives up: rejected, neither a pass nor a failure
def test_random_graphs(f: ca.Function, seed: int) -> None:
    fast, slow = IntervalFunction(f), IntervalFunction(f, engine="numpy")
    lo, hi = random_boxes(seed, 40, 3)
    check_tape(fast, slow, [lo], [hi], 4, np.random.default_rng(seed))


# ---------------------------------------------------------------------------------------------
# threads, pickling, fallbacks
# ---------------------------------------------------------------------------------------------


def _big_graph() -> ca.Function:
    x = ca.SX.sym("x", 3)
    e = x
    for k in range(20):
        e = ca.vertcat(ca.sin(e[0]) * e[1] + 0.5 * e[2], e[0] - e[2] / (3 + e[1] ** 2),
                       ca.cos(e[1] + k) * e[0])
    return ca.Function("big", [x], [e])


def test_threads_and_pickle_give_the_same_bounds() -> None:
    f = _big_graph()
    lo, hi = random_boxes(7, 5000, 3)
    one = IntervalFunction(f, threads=1)
    two = IntervalFunction(f, threads=2)
    back = pickle.loads(pickle.dumps(two))
    (a_lo,), (a_hi,) = one(lo, hi)
    for F in (two, back):
        (b_lo,), (b_hi,) = F(lo, hi)
        assert F.engine == "native" and same(a_lo, b_lo) and same(a_hi, b_hi)


def test_unsupported_operation_runs_on_numpy() -> None:
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.atan2(x[0], x[1]) + x[0] * x[1]])
    F = IntervalFunction(f)
    assert F.engine == "numpy"
    lo, hi = random_boxes(3, 50, 2)
    (a,), (b,) = F(lo, hi)
    (c,), (d,) = IntervalFunction(f, engine="numpy")(lo, hi)
    assert same(a, c) and same(b, d)
    with pytest.raises(NotImplementedError):
        IntervalFunction(f, engine="native")


_SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np, casadi as ca
    from motionspec.interval import IntervalFunction, native
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [ca.vertcat(ca.sin(x[0]) * x[1], x[0] / x[1])])
    rng = np.random.default_rng(0)
    lo = rng.uniform(-2, 2, (300, 2)); hi = lo + rng.uniform(0, 1, (300, 2))
    auto, ref = IntervalFunction(f), IntervalFunction(f, engine="numpy")
    a, b = auto(lo, hi), ref(lo, hi)
    ok = all(np.array_equal(p, q) for p, q in zip(a[0] + a[1], b[0] + b[1]))
    try:
        IntervalFunction(f, engine="native")(lo, hi)
        strict = "ran"
    except RuntimeError:
        strict = "refused"
    print(json.dumps({"engine": auto.engine, "ok": ok, "strict": strict}))
""")


def _run(env_extra: dict[str, str], tmp_path: Path) -> dict[str, Any]:
    import json

    env = {k: v for k, v in os.environ.items() if k != "MOTIONSPEC_CACHE"}
    env.update({"XDG_CACHE_HOME": str(tmp_path / "cache"), **env_extra})
    done = subprocess.run([sys.executable, "-c", _SCRIPT], env=env, capture_output=True,
                          text=True, timeout=120, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_no_compiler_falls_back_to_numpy(tmp_path: Path) -> None:
    res = _run({"CC": str(tmp_path / "no-such-cc")}, tmp_path)
    assert res == {"engine": "numpy", "ok": True, "strict": "refused"}
    assert not list((tmp_path / "cache").glob("**/interval_vm_*"))


def test_corrupt_cache_is_rebuilt_and_concurrent_first_uses(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "MOTIONSPEC_CACHE"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    procs = [subprocess.Popen([sys.executable, "-c", _SCRIPT], env=env, text=True,
                              stdout=subprocess.PIPE) for _ in range(3)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert all('"engine": "native", "ok": true' in o for o in outs)
    (lib,) = (tmp_path / "cache" / "motionspec").glob("interval_vm_*.so")
    assert cache.signature_file(lib).is_file()
    lib.write_bytes(lib.read_bytes()[:1000])  # truncated: mapping it would crash
    assert _run({}, tmp_path) == {"engine": "native", "ok": True, "strict": "ran"}
    sidecar = cache.signature_file(lib).read_text().split()
    assert int(sidecar[0]) == lib.stat().st_size > 1000


def test_inputs_constants_and_broadcast_inputs_as_outputs() -> None:
    """Outputs that are inputs or constants, a structural zero, and a one-box input
    broadcast to every box: the same as numpy."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    out = ca.vertcat(x[0], ca.SX(3.5), x[1] * p[0], p[1], x[0] * x[0] + p[0])
    out = ca.vertcat(out, ca.SX(1, 1))  # a structural zero
    f = ca.Function("f", [x, p], [out])
    lo, hi = random_boxes(11, 100, 2)
    p_lo, p_hi = np.array([[0.5, -2.0]]), np.array([[0.75, 1.0]])
    fast, slow = IntervalFunction(f), IntervalFunction(f, engine="numpy")
    assert fast.engine == "native"
    for dense in (True, False):
        call = (lambda F: F) if dense else (lambda F: F.call_nonzeros)
        (a_lo,), (a_hi,) = call(fast)([lo, p_lo], [hi, p_hi])
        (b_lo,), (b_hi,) = call(slow)([lo, p_lo], [hi, p_hi])
        assert same(a_lo, b_lo) and same(a_hi, b_hi)
