"""BSplineBasis: exact derivatives, boundary conditions, span polynomials, Bernstein hulls."""

from __future__ import annotations

import re
from itertools import pairwise

import casadi
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import BSpline

from motionspec.spec.model import BasisSpec
from motionspec.trajectory import BSplineBasis, power_to_bernstein, restrict_power

RNG = np.random.default_rng(20240611)


def scipy_basis(basis: BSplineBasis, s: np.ndarray, deriv: int) -> np.ndarray:
    """Independent oracle: scipy's B-splines on the control points, then expand."""
    spline = BSpline(basis.knots, np.eye(basis.n_ctrl), basis.degree)
    return spline(s, nu=deriv) @ basis.expand


def close(a: np.ndarray, b: np.ndarray, rel: float = 1e-12) -> bool:
    # Derivatives of order k scale like (n_spans)^k: compare relative to the magnitude.
    scale = max(1.0, float(np.max(np.abs(b))))
    return bool(np.max(np.abs(a - b)) <= rel * scale)


# Bases with several degrees, sizes and boundary conditions.
CASES = [
    (5, 5, (1, 2), (1, 2)),
    (3, 4, (1,), (1,)),
    (4, 6, (), (1, 2, 3)),
    (7, 4, (1, 2), (1, 2)),
    (3, 1, (1,), (1, 2)),
    (2, 3, (), ()),
]


@pytest.fixture(params=CASES, ids=lambda c: f"p{c[0]}n{c[1]}a{len(c[2])}b{len(c[3])}")
def basis(request: pytest.FixtureRequest) -> BSplineBasis:
    return BSplineBasis(*request.param)


# ---------------------------------------------------------------------------- the seed basis


def test_seed_basis_from_spec() -> None:
    b = BSplineBasis.from_spec(BasisSpec())
    assert (b.degree, b.n_free, b.n_ctrl) == (5, 5, 9)
    assert b.start_zero == (1, 2) and b.end_zero == (1, 2)
    np.testing.assert_array_equal(b.knots, [0.0] * 6 + [0.25, 0.5, 0.75] + [1.0] * 6)
    assert b.spans == ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))
    # [p0, p0, p0, p1, p2, p3, p4, p4, p4]
    p = np.array([10.0, 11.0, 12.0, 13.0, 14.0])
    np.testing.assert_array_equal(b.to_control_points(p), [10, 10, 10, 11, 12, 13, 14, 14, 14])
    assert b.expand.shape == (9, 5)
    assert set(np.unique(b.expand)) == {0.0, 1.0}
    np.testing.assert_array_equal(b.expand.sum(axis=1), np.ones(9))
    assert b == BSplineBasis(5, 5)
    assert hash(b) == hash(BSplineBasis(5, 5))


def test_arrays_are_read_only() -> None:
    b = BSplineBasis(5, 5)
    with pytest.raises(ValueError):
        b.knots[0] = 1.0
    with pytest.raises(ValueError):
        b.expand[0, 0] = 2.0
    with pytest.raises(AttributeError):
        b.degree = 3  # type: ignore[misc]


def test_to_control_points_2d_and_greville() -> None:
    b = BSplineBasis(5, 5)
    p = RNG.normal(size=(3, 5))
    x = b.to_control_points(p)
    assert x.shape == (3, 9)
    np.testing.assert_array_equal(x[:, :3], np.repeat(p[:, :1], 3, axis=1))
    g = b.greville()
    assert g.shape == (9,)
    assert g[0] == 0.0 and g[-1] == 1.0 and np.all(np.diff(g) >= 0)
    # Control points at the Greville abscissae reproduce linear functions exactly.
    s = np.linspace(0, 1, 11)
    free = BSplineBasis(3, 5, (), ())
    np.testing.assert_allclose(free.basis_matrix(s) @ (2.0 * free.greville() - 1.0), 2 * s - 1)


# ---------------------------------------------------------------------------- exactness


def test_matches_scipy_all_derivatives(basis: BSplineBasis) -> None:
    # Includes every knot and both ends exactly.
    s = np.unique(np.concatenate([np.linspace(0, 1, 997), basis.knots]))
    for k in range(basis.degree):  # orders < degree are continuous at the knots
        assert close(basis.basis_matrix(s, k), scipy_basis(basis, s, k))
    # The degree-th derivative is piecewise constant: compare away from the knots.
    mid = np.array([(lo + hi) / 2 for lo, hi in basis.spans])
    k = basis.degree
    assert close(basis.basis_matrix(mid, k), scipy_basis(basis, mid, k))
    np.testing.assert_array_equal(basis.basis_matrix(s, k + 1), 0.0)


def test_partition_of_unity_and_shapes(basis: BSplineBasis) -> None:
    s = np.linspace(0, 1, 50)
    bm = basis.basis_matrix(s)
    assert bm.shape == (50, basis.n_free)
    np.testing.assert_allclose(bm.sum(axis=1), 1.0, atol=1e-14)
    assert np.all(bm >= -1e-15)
    assert basis.basis_matrix(0.3).shape == (1, basis.n_free)
    assert basis.basis_matrix(1.0).shape == (1, basis.n_free)


def test_derivatives_vs_finite_differences(basis: BSplineBasis) -> None:
    # Central differences away from knots: error O(h^2), so a loose tolerance.
    h = 1e-5
    spans = basis.spans
    s = np.concatenate(
        [np.linspace(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo), 7) for lo, hi in spans]
    )
    p = RNG.normal(size=basis.n_free)
    for k in range(basis.degree):
        fd = (basis.basis_matrix(s + h, k) - basis.basis_matrix(s - h, k)) @ p / (2 * h)
        exact = basis.basis_matrix(s, k + 1) @ p
        assert close(fd, exact, rel=1e-5)


def test_boundary_conditions(basis: BSplineBasis) -> None:
    p = RNG.normal(size=(4, basis.n_free))
    for k in basis.start_zero:
        assert np.max(np.abs(p @ basis.basis_matrix(0.0, k).T)) < 1e-12
    for k in basis.end_zero:
        assert np.max(np.abs(p @ basis.basis_matrix(1.0, k).T)) < 1e-12
    np.testing.assert_allclose((p @ basis.basis_matrix(0.0).T)[:, 0], p[:, 0], atol=1e-14)
    np.testing.assert_allclose((p @ basis.basis_matrix(1.0).T)[:, 0], p[:, -1], atol=1e-14)


def test_boundary_conditions_not_over_imposed() -> None:
    # The next order is free: zero velocity and acceleration, but not jerk.
    b = BSplineBasis(5, 5)
    p = RNG.normal(size=5)
    assert abs(b.basis_matrix(0.0, 3) @ p) > 1e-3
    assert abs(b.basis_matrix(1.0, 3) @ p) > 1e-3


# ---------------------------------------------------------------------------- span polynomials


def test_span_polynomials_reproduce_basis_matrix(basis: BSplineBasis) -> None:
    for k in range(basis.degree + 2):
        polys = basis.span_polynomials(k)
        assert len(polys) == basis.n_spans
        for (lo, hi), c in zip(basis.spans, polys, strict=True):
            assert c.shape == (max(basis.degree + 1 - k, 1), basis.n_free)
            # Stay off the end points: the degree-th derivative jumps there.
            u = np.linspace(0, 1, 201)[1:-1]
            s = lo + u * (hi - lo)
            via_poly = np.vander(u, c.shape[0], increasing=True) @ c
            assert close(via_poly, basis.basis_matrix(s, k))


def test_span_polynomials_continuity(basis: BSplineBasis) -> None:
    # C^(degree-1) across interior knots: end of one span meets start of the next.
    for k in range(basis.degree):
        polys = basis.span_polynomials(k)
        for left, right in pairwise(polys):
            assert close(left.sum(axis=0), right[0])


# ---------------------------------------------------------------------------- Bernstein hulls


def test_power_to_bernstein_small() -> None:
    # u^2 on [0, 1] has Bernstein coefficients (0, 0, 1); u: (0, 1/2, 1).
    np.testing.assert_allclose(power_to_bernstein(2) @ [0, 0, 1], [0, 0, 1])
    np.testing.assert_allclose(power_to_bernstein(2) @ [0, 1, 0], [0, 0.5, 1])
    # u on [0.5, 1] is 0.5 + 0.5 v.
    np.testing.assert_allclose(restrict_power(1, 0.5, 1.0) @ [0, 1], [0.5, 0.5])


def test_bernstein_interpolates_end_points() -> None:
    # First and last Bernstein coefficients are the values at the piece's ends.
    b = BSplineBasis(5, 5)
    p = RNG.normal(size=5)
    for k in range(4):
        pieces = b.bernstein_matrices(k, subdivisions=3)
        assert len(pieces.matrices) == len(pieces.intervals) == 12
        assert pieces.intervals[0][0] == 0.0 and pieces.intervals[-1][1] == 1.0
        for m, (lo, hi) in zip(pieces.matrices, pieces.intervals, strict=True):
            assert m.shape == (6 - k, 5)
            coef = m @ p
            ends = b.basis_matrix(np.array([lo, hi]), k) @ p
            assert close(coef[[0, -1]], ends, rel=1e-11)


@st.composite
def random_bases(draw: st.DrawFn) -> tuple[BSplineBasis, np.ndarray, int, int]:
    degree = draw(st.integers(3, 7))
    a = draw(st.integers(0, 2))
    b = draw(st.integers(0, 2))
    n_free = draw(st.integers(max(1, degree + 1 - a - b), 9))
    basis = BSplineBasis(degree, n_free, tuple(range(1, a + 1)), tuple(range(1, b + 1)))
    seed = draw(st.integers(0, 2**32 - 1))
    p = np.random.default_rng(seed).normal(scale=2.0, size=(2, n_free))
    deriv = draw(st.integers(0, 3))
    subdivisions = draw(st.sampled_from([1, 2, 5]))
    return basis, p, deriv, subdivisions


@settings(max_examples=60, deadline=None)
@given(random_bases())
def test_bernstein_hull_encloses_dense_samples(
    case: tuple[BSplineBasis, np.ndarray, int, int],
) -> None:
    basis, p, deriv, subdivisions = case
    lower, upper = basis.hull_bounds(p, deriv, subdivisions)
    pieces = basis.bernstein_matrices(deriv, subdivisions)
    assert lower.shape == upper.shape == (2, basis.n_spans * subdivisions)
    for i, (lo, hi) in enumerate(pieces.intervals):
        s = np.linspace(lo, hi, 400)
        if deriv == basis.degree:
            # Piecewise constant: at a knot basis_matrix takes the next span's value.
            s = s[1:-1]
        v = p @ basis.basis_matrix(s, deriv).T  # (2, 400)
        slack = 1e-12 * max(1.0, float(np.max(np.abs(v))))
        assert np.all(v.max(axis=1) <= upper[:, i] + slack)
        assert np.all(v.min(axis=1) >= lower[:, i] - slack)


def test_bernstein_hull_tightens_with_subdivisions() -> None:
    b = BSplineBasis(5, 5)
    s = np.linspace(0, 1, 40001)
    for p in RNG.normal(size=(4, 5)):
        for k in (0, 1, 2):
            v = b.basis_matrix(s, k) @ p
            curvature = np.max(np.abs(b.basis_matrix(s, k + 2) @ p))
            excess = []
            for r in (1, 2, 4, 8, 16, 32):
                lower, upper = b.hull_bounds(p, k, r)
                excess.append(max(upper.max() - v.max(), v.min() - lower.min()))
                # O(width^2): Bernstein coefficients lie within w^2 max|P''| / 8 of the
                # polynomial (the ratio stays ~0.06 here). Ratios of successive excesses
                # are erratic when the extremum sits near a cut, so bound each one.
                width = b.spans[0][1] / r
                assert excess[-1] <= curvature * width**2 / 8 + 1e-12
            excess = np.array(excess)
            assert np.all(excess >= -1e-12)
            # Halving pieces gives convex combinations of the coefficients: never looser.
            assert np.all(np.diff(excess) <= 1e-12)


# ---------------------------------------------------------------------------- time scaling


def test_evaluate_time_scaling() -> None:
    b = BSplineBasis(5, 5)
    p = RNG.normal(size=(3, 5))
    T = 1.7
    s = np.linspace(0.01, 0.99, 31)
    q, qd, qdd = b.evaluate(p, T, s)
    assert q.shape == qd.shape == qdd.shape == (3, 31)
    # Finite differences in physical time t = s T.
    dt = 1e-5
    qp, qdp, _ = b.evaluate(p, T, s + dt / T)
    qm, qdm, _ = b.evaluate(p, T, s - dt / T)
    np.testing.assert_allclose((qp - qm) / (2 * dt), qd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose((qdp - qdm) / (2 * dt), qdd, rtol=1e-6, atol=1e-6)
    jerk = b.time_derivative(p, T, s, 3)
    np.testing.assert_allclose(jerk, p @ b.basis_matrix(s, 3).T / T**3)
    q1, _, _ = b.evaluate(p[0], T, s)
    assert q1.shape == (31,)


def test_casadi_symbolic_matches_numeric() -> None:
    b = BSplineBasis(5, 5)
    n_joints = 3
    P = casadi.SX.sym("P", n_joints * b.n_free)
    T = casadi.SX.sym("T")
    p_sym = b.unflatten(P)
    s = np.linspace(0, 1, 23)
    q, qd, qdd = b.evaluate_symbolic(p_sym, T, s)
    x_sym = b.to_control_points(p_sym)
    f = casadi.Function("f", [P, T], [q, qd, qdd, x_sym])
    p_num = RNG.normal(size=(n_joints, b.n_free))
    p_flat = p_num.reshape(-1)  # joint-major: P[j * n_free + i]
    np.testing.assert_array_equal(b.unflatten(p_flat), p_num)
    out = [np.array(o) for o in f(p_flat, 1.3)]
    ref = b.evaluate(p_num, 1.3, s)
    for got, want in zip(out[:3], ref, strict=True):
        assert got.shape == (n_joints, 23)
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(out[3], b.to_control_points(p_num), atol=0)

    # MX works too.
    pm = casadi.MX.sym("p", n_joints, b.n_free)
    tm = casadi.MX.sym("T")
    g = casadi.Function("g", [pm, tm], list(b.evaluate_symbolic(pm, tm, s)))
    np.testing.assert_allclose(np.array(g(p_num, 1.3)[2]), ref[2], rtol=1e-13, atol=1e-12)


def test_evaluate_on_span_symbolic_and_numeric() -> None:
    b = BSplineBasis(5, 5)
    p_num = RNG.normal(size=(2, 5))
    T_num = 0.9
    p = casadi.SX.sym("p", 2, 5)
    T = casadi.SX.sym("T")
    u = casadi.SX.sym("u")
    for j, (lo, hi) in enumerate(b.spans):
        exprs = b.evaluate_on_span(p, T, j, u, order=3)
        f = casadi.Function("f", [p, T, u], list(exprs))
        for uu in (0.0, 0.37, 1.0):
            s = lo + uu * (hi - lo)
            want = [b.time_derivative(p_num, T_num, s, k)[:, 0] for k in range(4)]
            got_sym = [np.array(o).ravel() for o in f(p_num, T_num, uu)]
            got_num = b.evaluate_on_span(p_num, T_num, j, uu, order=3)
            for gs, gn, w in zip(got_sym, got_num, want, strict=True):
                assert close(gs, w) and close(gn, w)
    # Numeric coefficients with a symbolic u and T still give one SX expression per joint.
    _, qd = b.evaluate_on_span(p_num, T, 2, u, order=1)
    assert isinstance(qd, casadi.SX) and qd.shape == (2, 1)
    f = casadi.Function("f", [T, u], [qd])
    want = b.time_derivative(p_num, T_num, 0.5 + 0.25 * 0.6, 1)[:, 0]
    assert close(np.array(f(T_num, 0.6)).ravel(), want)


# ---------------------------------------------------------------------------- quadrature


def test_quadrature(basis: BSplineBasis) -> None:
    n = 3
    s, w = basis.quadrature(n)
    assert s.shape == w.shape == (basis.n_spans * n,)
    assert abs(w.sum() - 1.0) < 1e-14
    assert np.all(np.diff(s) > 0) and np.all(w > 0)
    assert not np.any(np.isclose(s[:, None], np.unique(basis.knots)[None, :], atol=1e-9))
    for lo, hi in basis.spans:
        assert np.sum((s > lo) & (s < hi)) == n
    # Exact for piecewise polynomials of degree 2n - 1 = 5: integral of q^2 for degree 2.
    if basis.degree <= 2:
        p = RNG.normal(size=basis.n_free)
        fine_s, fine_w = basis.quadrature(20)
        exact = fine_w @ (basis.basis_matrix(fine_s) @ p) ** 2
        assert abs(w @ (basis.basis_matrix(s) @ p) ** 2 - exact) < 1e-13


# ---------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        ((5, 5, (2,), (1, 2)), "contiguous orders 1..k"),
        ((5, 5, (1, 2), (1, 3)), "end_zero=(1, 3) is not valid"),
        ((5, 5, (2, 1), (1, 2)), "start_zero=(2, 1)"),
        ((5, 1, (1, 2), (1, 2)), "needs at least 6 control points"),
        ((5, 1, (1, 2), (1, 2)), "use at least 2 free coefficients"),
        ((7, 2, (1,), ()), "use at least 7 free coefficients"),
        ((2, 5, (1, 2, 3), ()), "but the degree is 2"),
        ((0, 5, (), ()), "degree must be an integer >= 1"),
        ((5, 0, (1, 2), (1, 2)), "n_free must be an integer >= 1"),
        ((2.5, 5, (), ()), "degree must be an integer"),
        ((5, 5, "ab", (1, 2)), "start_zero must be a sequence"),
    ],
)
def test_bad_specs(args: tuple, fragment: str) -> None:
    with pytest.raises(ValueError, match=re.escape(fragment)):
        BSplineBasis(*args)


def test_bad_spec_from_basis_spec() -> None:
    with pytest.raises(ValueError, match="at least 2 free coefficients"):
        BSplineBasis.from_spec(BasisSpec(degree=5, coefficients=1))


def test_bad_calls() -> None:
    b = BSplineBasis(5, 5)
    with pytest.raises(ValueError, match=r"s must lie in \[0, 1\]"):
        b.basis_matrix([0.5, 1.0 + 1e-12])
    with pytest.raises(ValueError, match=r"s must lie in \[0, 1\]"):
        b.basis_matrix([np.nan])
    with pytest.raises(ValueError, match="deriv must be an integer >= 0"):
        b.basis_matrix([0.5], -1)
    with pytest.raises(ValueError, match="subdivisions must be an integer >= 1"):
        b.bernstein_matrices(0, 0)
    with pytest.raises(ValueError, match="points_per_span must be an integer >= 1"):
        b.quadrature(0)
    with pytest.raises(ValueError, match=r"p_free must have shape \(n_joints, 5\)"):
        b.evaluate(np.zeros((2, 4)), 1.0, [0.5])
    with pytest.raises(ValueError, match="T must be > 0"):
        b.evaluate(np.zeros((2, 5)), 0.0, [0.5])
    with pytest.raises(ValueError, match="unflatten"):
        b.evaluate_symbolic(casadi.SX.sym("p", 5), 1.0, [0.5])
    with pytest.raises(ValueError, match="n_joints \\* 5 entries"):
        b.unflatten(np.zeros(7))
    with pytest.raises(ValueError, match="span must be < 4"):
        b.evaluate_on_span(np.zeros((1, 5)), 1.0, 4, 0.5)
