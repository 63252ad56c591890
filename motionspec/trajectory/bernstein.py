"""Power basis to Bernstein basis on [0, 1], and affine re-parametrisation of a piece.

A polynomial of degree ``n`` in ``u`` on [0, 1] written in the power basis,
``P(u) = sum_m a_m u^m``, has Bernstein coefficients

    b_j = sum_{m <= j} C(j, m) / C(n, m) a_m,      P(u) = sum_j b_j C(n, j) u^j (1 - u)^(n - j).

Because the Bernstein basis is non-negative and sums to one, ``min_j b_j <= P(u) <= max_j b_j``
on [0, 1] (convex hull property). Both maps below are constant matrices, so when ``a`` is
linear in decision variables, so is ``b``: bounds on ``b`` are linear constraints.
"""

from __future__ import annotations

from math import comb

import numpy as np

__all__ = ["power_to_bernstein", "restrict_power"]


def power_to_bernstein(n: int) -> np.ndarray:
    """Matrix ``M`` ((n+1) x (n+1), lower triangular) with ``b = M @ a``.

    ``a`` are power-basis coefficients (``a[m]`` multiplies ``u^m``) of a degree-``n``
    polynomial on [0, 1]; ``b`` its Bernstein coefficients.
    """
    if n < 0:
        raise ValueError(f"polynomial degree must be >= 0, got {n}")
    m = np.zeros((n + 1, n + 1))
    for j in range(n + 1):
        for i in range(j + 1):
            m[j, i] = comb(j, i) / comb(n, i)
    return m


def restrict_power(n: int, u0: float, u1: float) -> np.ndarray:
    """Matrix ``S`` ((n+1) x (n+1)) with ``a' = S @ a`` for the piece ``u in [u0, u1]``.

    ``a'`` are the power coefficients in ``v in [0, 1]`` of ``P(u0 + (u1 - u0) v)``:
    ``a'_l = sum_{m >= l} a_m C(m, l) u0^(m - l) w^l`` with ``w = u1 - u0``.
    """
    if not u1 > u0:
        raise ValueError(f"piece must have u1 > u0, got [{u0}, {u1}]")
    w = u1 - u0
    s = np.zeros((n + 1, n + 1))
    for m in range(n + 1):
        for ell in range(m + 1):
            s[ell, m] = comb(m, ell) * u0 ** (m - ell) * w**ell
    return s
