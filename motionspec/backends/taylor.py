"""``taylor`` backend: mean-value and second-order Taylor forms, intersected with the
natural extension, plus a monotonicity test.

For an interval ``[u] = m + [-r, r]`` of one span's local time and a box ``[X]``:

- first order (mean value): ``v(m, X_m) + v_u([u], [X]) [-r, r] + v_X([u], [X]) ([X] - X_m)``
- centred in X only (box of X): ``T(X_m) + v_X([u], [X]) ([X] - X_m)`` with ``T(X_m)`` the
  point-X enclosure below over the whole time interval
- second order in X (box of X, ``options.x_order: 2``, the default):
  ``T(X_m) + sum_i v_i([u], X_m) dX_i + 1/2 sum_ij v_ij([u], [X]) dX_i dX_j`` over the
  entries that move, ``dX = [X] - X_m``: Taylor's theorem in X with the Lagrange remainder at
  each fixed u, then enclosed over ``[u]``. The slope is taken at the point X_m, so its
  overestimate does not grow with the box, and is intersected with its own mean value in u,
  ``v_i(m, X_m) + v_iu([u], X_m) [-r, r]``; only the Hessian (upper triangle, ``i <= j``) is
  over the whole box, and it multiplies the square of the box's radius. The kick's inflated
  boxes need far fewer pieces with it, and a larger box certifies (``benchmarks/README.md``);
  ``x_order: 1`` drops it (its two tapes, about 6x the Jacobian's, are then never built),
  and boxes moving more than :data:`X2_MAX_MOVING` entries go without it
- second order in time (point X): ``v(m) + v_u(m) [-r, r] + v_uu([u]) [0, r^2] / 2``
- monotone (``v_u([u])`` excludes 0, point X): ``hull(v(u_lo), v(u_hi))``
- natural: ``v([u], [X])``

Each is a rigorous enclosure; their intersection is returned (:meth:`TaylorBackend.forms`
gives each on its own, for tests). Derivatives along ``u`` are
forward mode (``jtimes``), tighter than reverse mode here. Every combination step below is
rounded outward by one ulp, so the bounds stay rigorous in round-to-nearest.

The forms other than the natural extension are valid only where the row is smooth and
CasADi's derivatives are its derivatives. Which operations keep them valid is a list,
:data:`motionspec.backends.smooth.SAFE`, each entry with its reason (domain edges and poles
included). A row holding any other operation gets the natural extension alone, except on
pieces where every kink, step or cut of it (:data:`~motionspec.backends.smooth.BRANCH`:
``fabs``, ``fmin``/``fmax``, comparisons, ``floor``, ``if_else``, ``atan2``, ...) is decided
by the enclosures of its operands over the piece (:func:`~motionspec.backends.smooth.decided`;
one extra tape, built only for such rows): there the row is one analytic function. Any other
operation (one the interval engine lacks, or one a future CasADi adds) never gets a form. A
term's ``continuously_differentiable`` declaration changes none of this: it is not a proof
(the :mod:`~motionspec.backends.smooth` docstring says why it would not suffice even when
true). The value enclosure at each piece's centre, computed for the forms anyway, goes
with the bounds (``Enclosure.centre``) for the certify core's sample guard.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from motionspec.backends.base import Backend, outward, tile
from motionspec.backends.smooth import decided, unsafe_rows
from motionspec.backends.spans import upper_pairs

#: Boxes moving more entries of X than this keep the first-order forms: the Hessian tape
#: grows with the pairs (kick: 49k instructions for 6 entries, 150k for 12, 296k for 24; all
#: 61 do not build within minutes).
X2_MAX_MOVING = 12

def non_smooth_rows(fun: ca.Function) -> np.ndarray:
    """Which outputs of an SX function (one vector output) hold an operation not in
    :data:`~motionspec.backends.smooth.SAFE` (:func:`~motionspec.backends.smooth.unsafe_rows`)."""
    return unsafe_rows(fun)


def _mul_sym(a_lo, a_hi, r):
    """``[a] * [-r, r]`` with ``r >= 0`` (r per row)."""
    m = np.maximum(np.abs(a_lo), np.abs(a_hi)) * r
    m = np.nextafter(m, np.inf)
    return -m, m


def _mul(a_lo, a_hi, b_lo, b_hi):
    """``[a] * [b]``; non-finite products give the whole line."""
    with np.errstate(invalid="ignore", over="ignore"):
        p = np.stack([a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi])
    lo, hi = outward(p.min(axis=0), p.max(axis=0))
    bad = ~np.isfinite(p).all(axis=0)
    return np.where(bad, -np.inf, lo), np.where(bad, np.inf, hi)


def _add(*terms):
    """Sum of intervals, rounded outward after every addition.

    Each addition's error is half an ulp of *its own* result, which can be far larger than
    an ulp of the final sum when terms cancel: the widening must follow every step.
    """
    lo, hi = terms[0]
    with np.errstate(invalid="ignore"):
        for t_lo, t_hi in terms[1:]:
            lo, hi = outward(lo + t_lo, hi + t_hi)
        bad = np.isnan(lo) | np.isnan(hi)
    return np.where(bad, -np.inf, lo), np.where(bad, np.inf, hi)


class TaylorBackend(Backend):
    """Tight rigorous enclosures (``options.order``, in time, and ``options.x_order``, in X
    over a box: 1 or 2, default 2)."""

    name = "taylor"
    verified = True

    @cached_property
    def rough(self) -> np.ndarray:
        """Certificate rows holding an operation not in
        :data:`~motionspec.backends.smooth.SAFE`: they take the derivative-based forms only on
        the pieces that decide all their branches (:meth:`forms_valid`), whatever their term
        declares."""
        return self.functions.branches.rows_mask(self.n_components)

    def forms_valid(self, fun, u_lo: np.ndarray, u_hi: np.ndarray, x_lo: np.ndarray,
                    x_hi: np.ndarray) -> np.ndarray | None:
        """Per piece and row: whether the derivative-based forms are valid on the piece
        (``u`` bounds as columns, boxes as rows); None when they are everywhere."""
        if not self.rough.any():
            return None
        ok = np.tile(~self.rough, (len(x_lo), 1))
        branches = self.functions.branches
        if branches.guards:
            g_lo, g_hi = (a[0] for a in fun.guards([u_lo, x_lo], [u_hi, x_hi]))
            ok[:, branches.rows] = decided(branches, g_lo, g_hi)
        return ok

    @cached_property
    def x_order(self) -> int:
        """Order of the Taylor form in X over a box (``options.x_order``: 1 or 2)."""
        order = self.options.get("x_order", 2)
        if order not in (1, 2) or isinstance(order, bool):
            raise ValueError(f"taylor backend: x_order must be 1 or 2, not {order!r}")
        return int(order)

    def second_order_x(self, fun, u_lo: np.ndarray, u_hi: np.ndarray, x_lo: np.ndarray,
                       x_hi: np.ndarray, at_mid: tuple[np.ndarray, np.ndarray] | None = None,
                       ) -> tuple[np.ndarray, np.ndarray]:
        """The second-order form in X alone (module doc), per box and row.

        ``fun`` is a span's :meth:`~motionspec.backends.base.Backend.bound`; ``at_mid`` the
        point-X enclosure at the boxes' midpoints if already computed. A row on a piece
        where the forms are not valid (:meth:`forms_valid`) gets the whole line.
        """
        n = len(u_lo)
        xl, xh = tile(x_lo, n), tile(x_hi, n)
        xm = 0.5 * (xl + xh)
        if at_mid is None:
            at_mid = self._enclose_span(fun, u_lo, u_hi, xm, xm)
        moving = tuple(int(i) for i in np.flatnonzero((xh != xl).any(axis=0)))
        k = len(moving)
        if k == 0:
            return at_mid
        ub = (u_lo[:, None], u_hi[:, None])
        dl, dh = outward(xl[:, moving] - xm[:, moving], xh[:, moving] - xm[:, moving])
        # Slope at the point X_m over the time interval, intersected with its own mean value
        # in u (the time intervals B&B leaves are short, so this is the tighter one there).
        m = 0.5 * (u_lo + u_hi)
        r = np.nextafter(np.maximum(u_hi - m, m - u_lo), np.inf)[:, None]
        jac_lo, jac_hi = (a[0] for a in fun.jac_x([ub[0], xm], [ub[1], xm], moving))
        jc = [a[0] for a in fun.jac_x([m[:, None], xm], [m[:, None], xm], moving)]
        ju = [a[0] for a in fun.jac_x_du([ub[0], xm], [ub[1], xm], moving)]
        mv_lo, mv_hi = _add(jc, _mul_sym(ju[0], ju[1], r))
        jac_lo, jac_hi = np.maximum(jac_lo, mv_lo), np.minimum(jac_hi, mv_hi)
        # Layout as in _enclose_span.
        jl = jac_lo.reshape(n, k, -1).transpose(0, 2, 1)
        jh = jac_hi.reshape(n, k, -1).transpose(0, 2, 1)
        slope = _mul(jl, jh, dl[:, None, :], dh[:, None, :])
        # Remainder: v_ij over the whole box times dX_i dX_j / 2 for i = j (in [0, a_i^2 / 2],
        # a_i the radius: dX need not be centred to the ulp) and times dX_i dX_j for i < j
        # (the pair counted twice), in [-a_i a_j, a_i a_j].
        pairs = upper_pairs(k)
        rad = np.maximum(-dl, dh)
        i, j = (np.array(c) for c in zip(*pairs, strict=True))
        c = np.nextafter(rad[:, i] * rad[:, j], np.inf)
        diag = i == j
        c = np.where(diag, np.nextafter(0.5 * c, np.inf), c)
        c_lo = np.where(diag, 0.0, -c)
        hess_lo, hess_hi = (a[0] for a in fun.hess_x([ub[0], xl], [ub[1], xh], moving))
        hl = hess_lo.reshape(n, len(pairs), -1).transpose(0, 2, 1)
        hh = hess_hi.reshape(n, len(pairs), -1).transpose(0, 2, 1)
        rem = _mul(hl, hh, c_lo[:, None, :], c[:, None, :])
        terms = [at_mid]
        terms += [(slope[0][:, :, q], slope[1][:, :, q]) for q in range(k)]
        terms += [(rem[0][:, :, p], rem[1][:, :, p]) for p in range(len(pairs))]
        lo, hi = _add(*terms)
        valid = self.forms_valid(fun, ub[0], ub[1], xl, xh)
        if valid is None:
            return lo, hi
        return np.where(valid, lo, -np.inf), np.where(valid, hi, np.inf)

    def _enclose_span(self, fun, u_lo, u_hi, x_lo, x_hi):
        return self._enclose_span_and_centre(fun, u_lo, u_hi, x_lo, x_hi)[:2]

    def _enclose_span_and_centre(self, fun, u_lo, u_hi, x_lo, x_hi):
        out, centre = self._forms(fun, u_lo, u_hi, x_lo, x_hi)
        forms = iter(out.values())
        lo, hi = next(forms)
        for f_lo, f_hi in forms:
            lo, hi = np.maximum(lo, f_lo), np.minimum(hi, f_hi)
        return lo, hi, centre

    def forms(self, fun, u_lo: np.ndarray, u_hi: np.ndarray, x_lo: np.ndarray,
              x_hi: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each enclosure of the module doc on its own, per piece and row, by name: the
        ``natural`` extension first, then the forms that apply (``mean_value``; over a box
        ``centred_x`` and ``second_order_x``; at a point X ``second_order_t`` and
        ``monotone``). A derivative-based form is the whole line for a row on a piece where it
        is not valid (:meth:`forms_valid`), and ``monotone`` where the row is not monotone.
        :meth:`enclose` returns their intersection.
        """
        return self._forms(fun, u_lo, u_hi, x_lo, x_hi)[0]

    def _forms(self, fun, u_lo, u_hi, x_lo, x_hi):
        """:meth:`forms`, and the lower bounds of the values at the pieces' centres."""
        n = len(u_lo)
        order = int(self.options.get("order", 2))
        x_order = self.x_order  # a bad option fails here, before any tape is built
        xl, xh = tile(x_lo, n), tile(x_hi, n)
        point_x = bool(np.array_equal(xl, xh))
        m = 0.5 * (u_lo + u_hi)
        r = np.nextafter(np.maximum(u_hi - m, m - u_lo), np.inf)[:, None]
        uc, ub = m[:, None], (u_lo[:, None], u_hi[:, None])
        xm = 0.5 * (xl + xh)
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}

        out["natural"] = tuple(a[0] for a in fun.value([ub[0], xl], [ub[1], xh]))
        v_m = [a[0] for a in fun.value([uc, xm], [uc, xm])]
        d1 = [a[0] for a in fun.d1([ub[0], xl], [ub[1], xh])]
        terms = [v_m, _mul_sym(d1[0], d1[1], r)]
        if not point_x:
            moving = tuple(int(i) for i in np.flatnonzero((xh != xl).any(axis=0)))
            jac_lo, jac_hi = (a[0] for a in fun.jac_x([ub[0], xl], [ub[1], xh], moving))
            dx_lo, dx_hi = outward(xl - xm, xh - xm)
            k = len(moving)
            # Dense Jacobians come column-major: per box, index = comp + n_comp * column.
            jl = jac_lo.reshape(n, k, -1).transpose(0, 2, 1)
            jh = jac_hi.reshape(n, k, -1).transpose(0, 2, 1)
            dl, dh = dx_lo[:, moving], dx_hi[:, moving]
            prod = _mul(jl, jh, dl[:, None, :], dh[:, None, :])
            x_terms = [(prod[0][:, :, i], prod[1][:, :, i]) for i in range(k)]
            terms += x_terms
        out["mean_value"] = _add(*terms)
        if not point_x:
            # Centred in X only: the tight point-X enclosure at X_m plus the X slope term.
            at_mid = self._enclose_span(fun, u_lo, u_hi, xm, xm)
            out["centred_x"] = _add(at_mid, *x_terms)
            if x_order >= 2 and k <= X2_MAX_MOVING:
                out["second_order_x"] = self.second_order_x(fun, u_lo, u_hi, xl, xh, at_mid)
        else:
            if order >= 2:
                d1m = [a[0] for a in fun.d1([uc, xm], [uc, xm])]
                d2 = [a[0] for a in fun.d2([ub[0], xl], [ub[1], xh])]
                half_r2 = np.nextafter(np.nextafter(r * r, np.inf) * 0.5, np.inf)
                quad = _mul(d2[0], d2[1], np.zeros_like(half_r2), half_r2)
                out["second_order_t"] = _add(v_m, _mul_sym(d1m[0], d1m[1], r), quad)
            monotone = (d1[0] > 0) | (d1[1] < 0)
            if np.any(monotone):
                a = [x[0] for x in fun.value([ub[0], xm], [ub[0], xm])]
                b = [x[0] for x in fun.value([ub[1], xm], [ub[1], xm])]
                out["monotone"] = (np.where(monotone, np.minimum(a[0], b[0]), -np.inf),
                                   np.where(monotone, np.maximum(a[1], b[1]), np.inf))
        valid = self.forms_valid(fun, ub[0], ub[1], xl, xh)
        if valid is not None:
            for name in out:
                if name not in ("natural", "second_order_x"):  # that one masks itself
                    f_lo, f_hi = out[name]
                    out[name] = np.where(valid, f_lo, -np.inf), np.where(valid, f_hi, np.inf)
        return out, v_m[0]
