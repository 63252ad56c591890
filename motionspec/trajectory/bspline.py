"""Clamped B-spline basis on normalised time s in [0, 1], with boundary conditions built in.

One joint's trajectory is ``q(s) = sum_c N_c(s) x_c`` (rad), ``c = 0 .. n_ctrl - 1``, where
``N_c`` are the degree-``p`` B-splines on the clamped knot vector

    t = [0] * (p + 1) + [1/(K+1), ..., K/(K+1)] + [1] * (p + 1),    K = n_ctrl - p - 1

and the control points ``x = E @ p_free`` repeat the first free coefficient ``a + 1`` times and
the last one ``b + 1`` times (``a = len(start_zero)``, ``b = len(end_zero)``). On a clamped
knot vector the k-th derivative at s = 0 depends only on ``x_0 .. x_k`` (and at s = 1 on the
last ``k + 1``), so equal control points there make derivatives ``1 .. a`` vanish at s = 0 and
``1 .. b`` at s = 1 for every choice of the free coefficients: the boundary conditions need no
equality constraints in the NLP.

Physical time is ``t = s T`` with ``T`` (s) the motion duration, so
``d^k q / dt^k = (d^k q / ds^k) / T^k`` (rad/s^k).

Everything here is a constant matrix acting on the free coefficients; the methods taking
``p_free`` are thin wrappers that also accept CasADi SX/MX/DM for ``p_free`` and ``T`` where
said.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field
from itertools import pairwise
from math import factorial
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from motionspec.trajectory.bernstein import power_to_bernstein, restrict_power

if TYPE_CHECKING:
    from motionspec.spec.model import BasisSpec

__all__ = ["BSplineBasis", "BernsteinPieces"]


class BernsteinPieces(NamedTuple):
    """Bernstein coefficient matrices of one derivative, piece by piece.

    ``matrices[i]`` is ``(n_coef, n_free)``: ``matrices[i] @ p_free_j`` are the Bernstein
    coefficients of ``d^k q_j / ds^k`` on ``intervals[i] = (s_lo, s_hi)``; their min and max
    bound the derivative over that piece.
    """

    matrices: list[np.ndarray]
    intervals: list[tuple[float, float]]


def _is_casadi(x: Any) -> bool:
    # Checked by module name so that numpy-only callers never import casadi.
    return type(x).__module__.split(".")[0] == "casadi"


def _matmul(a: Any, b: Any) -> Any:
    if _is_casadi(a) or _is_casadi(b):
        import casadi

        return casadi.mtimes(a, b)
    return a @ b


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    try:
        v = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}") from None
    if v < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {v}")
    return v


def _check_orders(name: str, orders: Any, degree: int) -> tuple[int, ...]:
    try:
        got = tuple(operator.index(o) for o in orders)
    except TypeError:
        raise ValueError(
            f"{name} must be a sequence of derivative orders such as (1, 2), got {orders!r}"
        ) from None
    if got != tuple(range(1, len(got) + 1)):
        raise ValueError(
            f"{name}={got} is not valid: zero derivatives are enforced by repeating control "
            "points, which cancels the contiguous orders 1..k together; use (), (1,), (1, 2), "
            "(1, 2, 3), ..."
        )
    if len(got) > degree:
        raise ValueError(
            f"{name}={got} asks for derivative order {len(got)} to vanish but the degree is "
            f"{degree}; use at most {degree} orders or raise the degree"
        )
    return got


def _times_linear(c: np.ndarray, a: float, b: float) -> np.ndarray:
    """Power coefficients of ``c(u) * (a + b u)`` (the degree never exceeds len(c) - 1 here)."""
    out = a * c
    out[1:] += b * c[:-1]
    return out


def _span_power_basis(t: np.ndarray, i: int, p: int) -> np.ndarray:
    """Power coefficients in u of ``N_{i-p} .. N_i`` on span ``[t_i, t_{i+1}]``: (p+1, p+1).

    Cox-de Boor recursion carried out on polynomials in ``u = (s - t_i) / h``, so each
    ``(s - t_j)`` is the linear polynomial ``(t_i - t_j) + h u``. Column ``r`` is ``N_{i-p+r}``.
    """
    lo, h = t[i], t[i + 1] - t[i]
    n = {i: np.eye(p + 1)[0]}
    for d in range(1, p + 1):
        nxt = {}
        for j in range(i - d, i + 1):
            acc = np.zeros(p + 1)
            if j in n and t[j + d] > t[j]:
                acc += _times_linear(n[j], lo - t[j], h) / (t[j + d] - t[j])
            if j + 1 in n and t[j + d + 1] > t[j + 1]:
                acc += _times_linear(n[j + 1], t[j + d + 1] - lo, -h) / (t[j + d + 1] - t[j + 1])
            nxt[j] = acc
        n = nxt
    return np.column_stack([n[i - p + r] for r in range(p + 1)])


@dataclass(frozen=True)
class BSplineBasis:
    """Clamped B-spline basis on s in [0, 1] with zero end derivatives built in.

    Args:
        degree: polynomial degree ``p >= 1`` of every knot span.
        n_free: free coefficients per joint (rad), ``>= 1``.
        start_zero: derivative orders that vanish at s = 0; must be ``()`` or ``(1, ..., a)``.
        end_zero: derivative orders that vanish at s = 1; same rule, ``(1, ..., b)``.

    Derived (read-only):
        n_ctrl: ``n_free + a + b`` control points.
        knots: full clamped knot vector, ``n_ctrl + p + 1`` entries; the ``n_ctrl - p - 1``
            interior knots are uniform.
        expand: ``(n_ctrl, n_free)`` 0/1 matrix, control points ``= expand @ p_free``.
        spans: the non-empty knot spans ``(s_lo, s_hi)``, in order.

    Conventions: ``p_free`` is ``(n_joints, n_free)`` (one row per joint); ``s`` is a 1-D array
    in [0, 1]. At an interior knot the right-hand span is used (only matters for the
    ``degree``-th derivative, the only discontinuous one), at s = 1 the last span.
    """

    degree: int
    n_free: int
    start_zero: tuple[int, ...] = (1, 2)
    end_zero: tuple[int, ...] = (1, 2)
    knots: np.ndarray = field(init=False, repr=False, compare=False)
    expand: np.ndarray = field(init=False, repr=False, compare=False)
    spans: tuple[tuple[float, float], ...] = field(init=False, repr=False, compare=False)
    # _power[k]: (n_spans, n_coef_k, n_free) power coefficients in u of d^k q / ds^k.
    _power: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        p = _check_int("degree", self.degree, 1)
        n_free = _check_int("n_free", self.n_free, 1)
        a_orders = _check_orders("start_zero", self.start_zero, p)
        b_orders = _check_orders("end_zero", self.end_zero, p)
        a, b = len(a_orders), len(b_orders)
        n_ctrl = n_free + a + b
        n_interior = n_ctrl - p - 1
        if n_interior < 0:
            need = p + 1 - a - b
            raise ValueError(
                f"a degree-{p} B-spline needs at least {p + 1} control points, but "
                f"n_free={n_free} with start_zero={a_orders} and end_zero={b_orders} gives "
                f"{n_ctrl}; use at least {need} free coefficients (or lower the degree)"
            )
        interior = np.arange(1, n_interior + 1) / (n_interior + 1)
        knots = np.concatenate([np.zeros(p + 1), interior, np.ones(p + 1)])

        # Control point c takes free coefficient clip(c - a, 0, n_free - 1): the first a + 1
        # and the last b + 1 control points are copies.
        expand = np.zeros((n_ctrl, n_free))
        expand[np.arange(n_ctrl), np.clip(np.arange(n_ctrl) - a, 0, n_free - 1)] = 1.0

        edges = np.concatenate([[0.0], interior, [1.0]])
        spans = tuple((float(lo), float(hi)) for lo, hi in pairwise(edges))

        power0 = np.empty((len(spans), p + 1, n_free))
        for j in range(len(spans)):
            i = p + j  # knots[i] = edges[j]: clamped knots with simple interior knots
            local = np.zeros((p + 1, n_ctrl))
            local[:, i - p : i + 1] = _span_power_basis(knots, i, p)
            power0[j] = local @ expand

        # d/ds = (1/h) d/du, so the k-th s-derivative's coefficient m is
        # c[m + k] (m + k)! / m! / h^k.
        h = np.diff(edges)
        power = [power0]
        for k in range(1, p + 1):
            m = np.arange(p + 1 - k)
            fall = np.array([factorial(mm + k) / factorial(mm) for mm in m])
            power.append(power0[:, k:, :] * fall[None, :, None] / h[:, None, None] ** k)

        set_ = object.__setattr__
        set_(self, "degree", p)
        set_(self, "n_free", n_free)
        set_(self, "start_zero", a_orders)
        set_(self, "end_zero", b_orders)
        set_(self, "knots", _readonly(knots))
        set_(self, "expand", _readonly(expand))
        set_(self, "spans", spans)
        set_(self, "_power", tuple(_readonly(c) for c in power))

    # ------------------------------------------------------------------ construction / sizes

    @classmethod
    def from_spec(cls, spec: BasisSpec) -> BSplineBasis:
        """Basis from a :class:`motionspec.spec.model.BasisSpec` (``coefficients`` = n_free)."""
        return cls(spec.degree, spec.coefficients, tuple(spec.start_zero), tuple(spec.end_zero))

    @property
    def n_ctrl(self) -> int:
        """Number of control points, ``n_free + len(start_zero) + len(end_zero)``."""
        return self.n_free + len(self.start_zero) + len(self.end_zero)

    @property
    def n_spans(self) -> int:
        """Number of non-empty knot spans, ``n_ctrl - degree``."""
        return len(self.spans)

    # ------------------------------------------------------------------ constant matrices

    def _check_s(self, s: Any) -> np.ndarray:
        arr = np.atleast_1d(np.asarray(s, dtype=float))
        if arr.ndim != 1:
            raise ValueError(f"s must be a scalar or a 1-D array, got shape {arr.shape}")
        if not np.all((arr >= 0.0) & (arr <= 1.0)):
            bad = arr[~((arr >= 0.0) & (arr <= 1.0))][0]
            raise ValueError(f"s must lie in [0, 1] (normalised time), got {bad!r}")
        return arr

    @staticmethod
    def _check_deriv(deriv: Any) -> int:
        return _check_int("deriv", deriv, 0)

    def _span_index(self, s: np.ndarray) -> np.ndarray:
        lows = np.array([lo for lo, _ in self.spans])
        return np.clip(np.searchsorted(lows, s, side="right") - 1, 0, self.n_spans - 1)

    def _power_coefficients(self, deriv: int) -> np.ndarray:
        if deriv > self.degree:
            return np.zeros((self.n_spans, 1, self.n_free))
        return self._power[deriv]

    def basis_matrix(self, s: Any, deriv: int = 0) -> np.ndarray:
        """``(len(s), n_free)`` matrix ``B`` with ``d^k q / ds^k (s) = B @ p_free_j``.

        Exact (Horner on each span's polynomial); ``deriv > degree`` gives zeros.
        """
        k = self._check_deriv(deriv)
        s = self._check_s(s)
        coef = self._power_coefficients(k)
        idx = self._span_index(s)
        lo = np.array([sp[0] for sp in self.spans])[idx]
        h = np.array([sp[1] - sp[0] for sp in self.spans])[idx]
        u = ((s - lo) / h)[:, None]
        c = coef[idx]  # (len(s), n_coef, n_free)
        out = c[:, -1, :].copy()
        for m in range(c.shape[1] - 2, -1, -1):
            out = out * u + c[:, m, :]
        return out

    def span_polynomials(self, deriv: int = 0) -> list[np.ndarray]:
        """Per span, ``(degree + 1 - deriv, n_free)`` power coefficients in the local variable.

        With ``u = (s - s_lo) / (s_hi - s_lo)`` in [0, 1] on span ``(s_lo, s_hi)``,
        ``d^k q / ds^k (s) = sum_m (C[m] @ p_free_j) u^m``: the derivative is with respect to
        s (the chain-rule factor ``1 / (s_hi - s_lo)^k`` is included). For
        ``deriv > degree`` the zero polynomial, shape ``(1, n_free)``.
        """
        k = self._check_deriv(deriv)
        return list(self._power_coefficients(k))

    def bernstein_matrices(self, deriv: int = 0, subdivisions: int = 1) -> BernsteinPieces:
        """Bernstein coefficient matrices of ``d^k q / ds^k`` on each piece of each span.

        Each span is split into ``subdivisions`` equal pieces (in s). For a piece with matrix
        ``M`` (``(degree + 1 - deriv, n_free)``), ``min(M @ p_free_j) <= d^k q_j / ds^k (s) <=
        max(M @ p_free_j)`` for all s in the piece (convex hull property), and the enclosure
        tightens as O(piece width^2). The bound is exact in real arithmetic; the matrices
        carry rounding of order 1e-16 relative, which a certificate should absorb in a margin.
        For a physical-time bound divide by ``T^k``: e.g. ``|qd| <= v_max`` holds on the
        piece if ``-v_max T <= M @ p_free_j <= v_max T`` (linear in ``(T, p_free)``).
        """
        k = self._check_deriv(deriv)
        r = _check_int("subdivisions", subdivisions, 1)
        coef = self._power_coefficients(k)
        n = coef.shape[1] - 1
        to_bern = power_to_bernstein(n)
        pieces = [
            to_bern @ restrict_power(n, i / r, (i + 1) / r) for i in range(r)
        ]  # same for every span: they act on the local variable
        matrices: list[np.ndarray] = []
        intervals: list[tuple[float, float]] = []
        for (lo, hi), c in zip(self.spans, coef, strict=True):
            cuts = np.linspace(lo, hi, r + 1)
            for i in range(r):
                matrices.append(_readonly(pieces[i] @ c))
                intervals.append((float(cuts[i]), float(cuts[i + 1])))
        return BernsteinPieces(matrices, intervals)

    def hull_bounds(
        self, p_free: Any, deriv: int = 0, subdivisions: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """Numeric convex hull bounds of ``d^k q / ds^k`` per piece.

        Returns ``(lower, upper)``, each ``(n_joints, n_pieces)`` (``(n_pieces,)`` for a 1-D
        ``p_free``), pieces ordered as :meth:`bernstein_matrices` returns them.
        """
        p = self._check_p_numeric(p_free)
        pieces = self.bernstein_matrices(deriv, subdivisions)
        stack = np.stack(pieces.matrices)  # (n_pieces, n_coef, n_free)
        b = np.einsum("pcf,...f->...pc", stack, p)
        return b.min(axis=-1), b.max(axis=-1)

    def quadrature(self, points_per_span: int) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Legendre rule on [0, 1], ``points_per_span`` nodes inside each span.

        Returns ``(s_nodes, weights)``, both ``(n_spans * points_per_span,)``, nodes
        increasing and strictly inside the spans (never on a knot), weights summing to 1.
        ``integral_0^T f dt = T * sum_i w_i f(s_i T)``; exact for piecewise polynomials of
        degree ``<= 2 points_per_span - 1`` on the spans.
        """
        n = _check_int("points_per_span", points_per_span, 1)
        x, w = np.polynomial.legendre.leggauss(n)
        nodes, weights = [], []
        for lo, hi in self.spans:
            h = hi - lo
            nodes.append(lo + h * (x + 1.0) / 2.0)
            weights.append(h * w / 2.0)
        return np.concatenate(nodes), np.concatenate(weights)

    def greville(self) -> np.ndarray:
        """Greville abscissae ``(n_ctrl,)``: ``g_c = mean(t_{c+1} .. t_{c+p})``.

        Setting control point ``c`` to ``f(g_c)`` reproduces any linear ``f`` and is a good
        initial guess otherwise; the free coefficient ``i`` sits at ``g[i + len(start_zero)]``
        for interior ones, at 0 / 1 for the first / last.
        """
        p = self.degree
        t = self.knots
        return np.array([t[c + 1 : c + p + 1].mean() for c in range(self.n_ctrl)])

    # ------------------------------------------------------------------ acting on p_free

    def _check_p_numeric(self, p_free: Any) -> np.ndarray:
        p = np.asarray(p_free, dtype=float)
        if p.ndim not in (1, 2) or p.shape[-1] != self.n_free:
            raise ValueError(
                f"p_free must have shape (n_joints, {self.n_free}) or ({self.n_free},), "
                f"got {p.shape}"
            )
        return p

    def _check_p_any(self, p_free: Any) -> Any:
        if not _is_casadi(p_free):
            return self._check_p_numeric(p_free)
        if p_free.shape[1] != self.n_free:
            raise ValueError(
                f"p_free must have shape (n_joints, {self.n_free}) (one row per joint), got "
                f"{p_free.shape}; a joint-major decision vector becomes that with unflatten()"
            )
        return p_free

    def unflatten(self, p_flat: Any) -> Any:
        """Joint-major vector ``P`` (``P[j * n_free + i]``) to ``(n_joints, n_free)``.

        numpy arrays or CasADi column vectors (CasADi reshapes column-major, hence the
        transpose there).
        """
        if _is_casadi(p_flat):
            import casadi

            n = p_flat.numel()
            if p_flat.shape[1] != 1 or n % self.n_free:
                raise ValueError(
                    f"expected a column vector of n_joints * {self.n_free} entries, got shape "
                    f"{p_flat.shape}"
                )
            return casadi.reshape(p_flat, self.n_free, n // self.n_free).T
        p = np.asarray(p_flat, dtype=float)
        if p.ndim != 1 or p.size % self.n_free:
            raise ValueError(
                f"expected a 1-D vector of n_joints * {self.n_free} entries, got shape {p.shape}"
            )
        return p.reshape(-1, self.n_free)

    def to_control_points(self, p_free: Any) -> Any:
        """Control points after boundary conditions: ``(n_joints, n_ctrl)`` (``(n_ctrl,)`` for
        a 1-D ``p_free``). Accepts numpy or CasADi ``p_free``."""
        p = self._check_p_any(p_free)
        return _matmul(p, self.expand.T)

    def time_derivative(self, p_free: Any, T: float, s: Any, order: int) -> np.ndarray:
        """``d^k q / dt^k`` (rad/s^k) at ``t = s T``: ``(n_joints, len(s))``, numpy only."""
        p = self._check_p_numeric(p_free)
        k = self._check_deriv(order)
        T = float(T)
        if not T > 0.0:
            raise ValueError(f"duration T must be > 0 s, got {T}")
        return (p @ self.basis_matrix(s, k).T) / T**k

    def evaluate(self, p_free: Any, T: float, s: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (rad), velocity (rad/s), acceleration (rad/s^2) at ``t = s T``.

        ``p_free`` ``(n_joints, n_free)``, ``T`` (s) > 0, ``s`` in [0, 1]; each output is
        ``(n_joints, len(s))`` (``(len(s),)`` for a 1-D ``p_free``).
        """
        return (
            self.time_derivative(p_free, T, s, 0),
            self.time_derivative(p_free, T, s, 1),
            self.time_derivative(p_free, T, s, 2),
        )

    def evaluate_symbolic(self, p_free: Any, T: Any, s: Any) -> tuple[Any, Any, Any]:
        """Same as :meth:`evaluate` for CasADi ``p_free`` (SX/MX, ``(n_joints, n_free)``) and
        ``T``; ``s`` numeric. Returns ``(q, qd, qdd)`` CasADi matrices ``(n_joints, len(s))``.
        """
        import casadi

        p = self._check_p_any(p_free)
        out = []
        for k in range(3):
            b = casadi.DM(self.basis_matrix(s, k).T)  # constant (n_free, len(s))
            out.append(casadi.mtimes(p, b) / T**k)
        return out[0], out[1], out[2]

    def evaluate_on_span(
        self, p_free: Any, T: Any, span: int, u: Any, order: int = 2
    ) -> tuple[Any, ...]:
        """``(q, qd, ..., d^order q / dt^order)`` on span ``span`` at local ``u`` in [0, 1].

        ``s = s_lo + u (s_hi - s_lo)``. One polynomial per span, evaluated by Horner, so that a
        symbolic ``u`` (CasADi SX) gives an expression without branches, as interval and
        Taylor enclosures need. ``p_free`` ``(n_joints, n_free)``, ``T`` and ``u`` scalars;
        numpy or CasADi. Each output is ``(n_joints,)`` (numpy) or ``(n_joints, 1)`` (CasADi).
        """
        j = _check_int("span", span, 0)
        if j >= self.n_spans:
            raise ValueError(f"span must be < {self.n_spans} (number of spans), got {j}")
        p = self._check_p_any(p_free)
        k_max = self._check_deriv(order)
        out = []
        for k in range(k_max + 1):
            coef = self._power_coefficients(k)[j]  # (n_coef, n_free)
            c = _matmul(p, coef.T)  # (n_joints, n_coef): polynomial in u per joint
            if not _is_casadi(c) and (_is_casadi(u) or _is_casadi(T)):
                import casadi

                # numpy array * SX would build an object array of scalars
                c = casadi.DM(np.atleast_2d(c))
            # numpy allows 1-D p_free, CasADi matrices are always 2-D
            cols = [c[:, m] if _is_casadi(c) else c[..., m] for m in range(coef.shape[0])]
            acc = cols[-1]
            for col in reversed(cols[:-1]):
                acc = acc * u + col
            out.append(acc / T**k)
        return tuple(out)
