"""The taylor backend's second-order form in X: sound on random boxes around the kick's X*,
and tighter than the first-order forms on a wide box.

The form is checked on its own (``TaylorBackend.second_order_x``), not only through the
intersection of every form, so that a wrong bound cannot hide behind a tighter one. Dense
float samples of ``g`` (CasADi, ``SpanFunctions.point``) at random (u, X) of each piece, the
box's corners and the interval's ends must lie inside; a sample that comes within 1e-9 of a
bound, and the few closest to the bounds in every case, are re-evaluated exactly enough
(mpmath, 160 bits, on the same tape) for float rounding not to decide the outcome.
"""

from __future__ import annotations

import functools

import casadi as ca
import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionspec.backends.spans import local_time, partition, span_coefficients, span_of, upper_pairs
from motionspec.backends.taylor import X2_MAX_MOVING, TaylorBackend
from motionspec.inflation import inflate_spec

MP = mpmath.MPContext()
MP.prec = 160
FIXTURE_OK = [HealthCheck.function_scoped_fixture]
#: A float sample this close to a bound (relative to 1 + |g|) is decided by mpmath.
NEAR = 1e-9
#: Samples per piece: random (u, X), then the box's corners at the interval's ends.
SAMPLES = 300


@pytest.fixture(scope="module")
def setup(kick_plan):
    problem = kick_plan.result.problem
    x_star = np.asarray(kick_plan.doc["decision"]["x"], dtype=float)
    idx = inflate_spec(problem).indices
    # A few moving sets, each a tape to build: the task's inflate parameters (2 .. 6 of
    # them), the duration with one of them, and coefficients of other joints.
    moving = [idx[:2], idx[:4], idx[:6], (0, idx[0]), (7, 31, 59)]
    return problem, x_star, TaylorBackend(problem), moving


@st.composite
def cases(draw):
    """A box around X* (entries of one moving set, widths 1e-6 .. 0.3 rad, not centred on
    X*), a knot span and three time intervals inside it, a sampling seed."""
    which = draw(st.integers(0, 4))
    n = 6
    log_w = draw(st.lists(st.floats(-6.0, np.log10(0.3)), min_size=n, max_size=n))
    offset = draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n))
    span = draw(st.integers(0, 3))
    log_t = draw(st.lists(st.floats(-4.0, 0.0), min_size=3, max_size=3))
    start = draw(st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3))
    seed = draw(st.integers(0, 2**32 - 1))
    return which, np.array(log_w), np.array(offset), span, np.array(log_t), np.array(start), seed


def _box(x_star, moving, log_w, offset):
    lo, hi = x_star.copy(), x_star.copy()
    for k, i in enumerate(moving):
        w = 10.0 ** log_w[k] * (0.05 if i == 0 else 1.0)  # the duration in s: T* = 0.45
        lo[i] -= w * offset[k]
        hi[i] += w * (1.0 - offset[k])
    return lo, hi


def _samples(rng, u_lo, u_hi, lo, hi, moving):
    """(u, X) samples of one piece: random inside, then corners of the box at both ends."""
    u = rng.uniform(u_lo, u_hi, SAMPLES)
    x = np.tile(lo, (SAMPLES, 1))
    x[:, moving] = rng.uniform(lo[moving], hi[moving], (SAMPLES, len(moving)))
    corners = (np.arange(2 ** len(moving))[:, None] >> np.arange(len(moving))) & 1
    cx = np.tile(lo, (2 * len(corners), 1))
    cx[:, moving] = np.where(np.vstack([corners, corners]), hi[moving], lo[moving])
    cu = np.repeat([u_lo, u_hi], len(corners))
    return np.concatenate([u, cu]), np.vstack([x, cx])


@functools.cache
def _tape(fun: ca.Function) -> list[tuple[int, list[int], list[int], float]]:
    """``fun``'s instructions (operation, inputs, outputs, constant), read once."""
    return [(fun.instruction_id(k), fun.instruction_input(k), fun.instruction_output(k),
             fun.instruction_constant(k) if fun.instruction_id(k) == ca.OP_CONST else 0.0)
            for k in range(fun.n_instructions())]


def _mp_values(fun: ca.Function, inputs: list[np.ndarray]) -> list:
    """The tape of ``fun`` run in mpmath (160 bits): its output's entries."""
    args = [[MP.mpf(float(v)) for v in np.ravel(a, order="F")] for a in inputs]
    ops = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b,
           ca.OP_MUL: lambda a, b: a * b, ca.OP_DIV: lambda a, b: a / b,
           ca.OP_NEG: lambda a: -a, ca.OP_SQ: lambda a: a * a, ca.OP_SIN: MP.sin,
           ca.OP_COS: MP.cos}
    unary = {ca.OP_NEG, ca.OP_SQ, ca.OP_SIN, ca.OP_COS}
    w: list = [None] * fun.sz_w()
    out: list = [MP.mpf(0)] * fun.nnz_out(0)
    for op, i, o, const in _tape(fun):
        if op == ca.OP_INPUT:
            w[o[0]] = args[i[0]][i[1]]
        elif op == ca.OP_OUTPUT:
            out[o[1]] = w[i[0]]
        elif op == ca.OP_CONST:
            w[o[0]] = MP.mpf(const)
        else:
            w[o[0]] = ops[op](*[w[a] for a in i[:1 if op in unary else 2]])
    return out


def _check_inside(name, lo, hi, values, exact):
    """Every sampled value inside [lo, hi]; near or past a bound, the exact value decides."""
    near = NEAR * (1.0 + np.abs(values))
    doubtful = np.flatnonzero(((values < lo + near) | (values > hi - near)).any(axis=1))
    # The three samples closest to a bound are checked exactly in every case.
    gap = np.minimum(values - lo, hi - values).min(axis=1)
    for s in {*doubtful.tolist(), *np.argsort(gap)[:3].tolist()}:
        truth = exact(s)
        for r, v in enumerate(truth):
            assert MP.mpf(float(lo[r])) <= v <= MP.mpf(float(hi[r])), (
                f"{name}: row {r} sample {s}: {v} outside [{lo[r]!r}, {hi[r]!r}]")


@settings(max_examples=20, deadline=None, suppress_health_check=FIXTURE_OK)
@given(case=cases())
def test_second_order_form_encloses_every_sample(setup, case):
    problem, x_star, backend, moving_sets = setup
    which, log_w, offset, span, log_t, start, seed = case
    moving = list(moving_sets[which])
    lo, hi = _box(x_star, moving, log_w, offset)
    a, b = problem.basis.spans[span]
    width = (b - a) * 10.0**log_t
    s_lo = a + start * (b - a - width)
    s_hi = np.minimum(s_lo + width, b)
    u_lo, u_hi = local_time(problem, span, s_lo, s_hi)
    fun = backend.bound(span, len(u_lo))
    form = backend.second_order_x(fun, u_lo, u_hi, lo, hi)
    both = backend.enclose(lo, hi, np.column_stack([s_lo, s_hi]))
    assert np.isfinite(form[0]).all() and np.isfinite(form[1]).all()
    rng = np.random.default_rng(seed)
    point = backend.functions.point
    poly = span_coefficients(problem, span)
    for q in range(len(u_lo)):
        us, xs = _samples(rng, u_lo[q], u_hi[q], lo, hi, moving)
        values = np.asarray(point.map(len(us))(us[None, :], xs.T,
                                                np.tile(poly[:, None], len(us)))).T

        @functools.cache
        def exact(s, us=us, xs=xs):
            return _mp_values(point, [np.array([us[s]]), xs[s], poly])

        _check_inside("second-order form", form[0][q], form[1][q], values, exact)
        _check_inside("intersection", both.lower[q], both.upper[q], values, exact)
        # The intersection is never looser than the form it includes.
        assert (both.lower[q] >= form[0][q]).all() and (both.upper[q] <= form[1][q]).all()


def test_derivative_tapes_match_finite_differences(setup):
    """At a point, ``hess_subset``'s column (i, j) is d2g/dX_i dX_j (layout, symmetry) and
    ``jac_subset_du`` is d/du dg/dX (layout as ``jac_subset``'s)."""
    _, x_star, backend, moving_sets = setup
    moving = moving_sets[0]
    k, n_comp = len(moving), backend.n_components
    fun = backend.bound(1, 1)
    u = np.array([[0.37]])
    x = x_star[None, :]
    (h_lo,), (h_hi,) = fun.hess_x([u, x], [u, x], moving)
    pairs = upper_pairs(k)
    h = 0.5 * (h_lo + h_hi).reshape(len(pairs), n_comp)
    step = 1e-4

    def g(dx):
        xs = x_star.copy()
        xs[list(moving)] += dx
        return np.asarray(fun.point(u, xs[:, None])).ravel()

    for p, (i, j) in enumerate(pairs):
        ei, ej = np.eye(k)[i] * step, np.eye(k)[j] * step
        fd = (g(ei + ej) - g(ei - ej) - g(ej - ei) + g(-ei - ej)) / (4 * step * step)
        np.testing.assert_allclose(h[p], fd, rtol=1e-4, atol=1e-4 * (1 + np.abs(fd).max()))

    (d_lo,), (d_hi,) = fun.jac_x_du([u, x], [u, x], moving)

    def jac(at):
        (lo,), (hi,) = fun.jac_x([at, x], [at, x], moving)
        return 0.5 * (lo + hi)

    fd = (jac(u + step) - jac(u - step)) / (2 * step)
    np.testing.assert_allclose(0.5 * (d_lo + d_hi), fd, rtol=1e-4,
                               atol=1e-4 * (1 + np.abs(fd).max()))


def test_second_order_form_is_tighter_on_a_wide_box(setup):
    """On a box 0.05 rad wide in each of the six inflate parameters, over the partition of
    [0, 1], the form alone is narrower on average than the first-order forms' intersection
    (``x_order: 1``), and adding it narrows the intersection on average."""
    problem, x_star, backend, moving_sets = setup
    first = TaylorBackend(problem, {"x_order": 1})
    idx = list(moving_sets[2])
    lo, hi = x_star.copy(), x_star.copy()
    lo[idx] -= 0.025
    hi[idx] += 0.025
    ivs = partition(problem, 100)
    one = first.enclose(lo, hi, ivs)
    two = backend.enclose(lo, hi, ivs)
    form_lo, form_hi = np.empty_like(one.lower), np.empty_like(one.upper)
    owner = np.array([span_of(problem, a, b) for a, b in ivs])
    for j in np.unique(owner).tolist():
        rows = owner == j
        u_lo, u_hi = local_time(problem, j, ivs[rows, 0], ivs[rows, 1])
        form_lo[rows], form_hi[rows] = backend.second_order_x(
            backend.bound(j, int(rows.sum())), u_lo, u_hi, lo, hi)
    w_form = form_hi - form_lo
    w_one, w_two = one.upper - one.lower, two.upper - two.lower
    assert (w_two <= w_one).all()
    assert w_form.mean() < w_one.mean()
    assert w_two.mean() < w_one.mean()


def test_x_order_must_be_1_or_2(setup):
    problem, x_star, _, _ = setup
    with pytest.raises(ValueError, match="x_order"):
        TaylorBackend(problem, {"x_order": 3}).enclose(x_star, x_star, np.array([[0.0, 0.1]]))


def test_boxes_moving_many_entries_keep_the_first_order_forms(setup, monkeypatch):
    """Past X2_MAX_MOVING entries no Hessian tape is built (all 61 would take minutes)."""
    problem, x_star, _, _ = setup
    backend = TaylorBackend(problem)
    monkeypatch.setattr(backend.functions, "hess_subset", None)  # calling it would fail
    idx = np.arange(1, X2_MAX_MOVING + 2)
    lo, hi = x_star.copy(), x_star.copy()
    lo[idx] -= 1e-4
    hi[idx] += 1e-4
    enc = backend.enclose(lo, hi, np.array([[0.0, 0.05]]))
    assert np.isfinite(enc.upper).all()
