"""``grid`` backend: values sampled at each interval's ends and middle. Not rigorous."""

from __future__ import annotations

import numpy as np

from motionspec.backends.base import Backend


class GridBackend(Backend):
    """Samples (``options.samples`` per interval, default 3): fast, unsafe between them.

    Its bounds are ``verified = False``: a certificate never accepts them.
    """

    name = "grid"
    verified = False

    def _enclose_span(self, fun, u_lo, u_hi, x_lo, x_hi):
        k = int(self.options.get("samples", 3))
        x = 0.5 * (x_lo + x_hi)  # (n, n_x), one box per interval
        ts = np.linspace(0.0, 1.0, k)
        u = (u_lo[:, None] + ts[None, :] * (u_hi - u_lo)[:, None]).ravel()
        vals = np.asarray(fun.point(u[None, :], np.repeat(x, k, axis=0).T))
        vals = vals.T.reshape(len(u_lo), k, -1)
        return vals.min(axis=1), vals.max(axis=1)
