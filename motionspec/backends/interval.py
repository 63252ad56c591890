"""``interval`` backend: the natural interval extension over (time interval, box of X)."""

from __future__ import annotations

from motionspec.backends.base import Backend, tile


class IntervalBackend(Backend):
    """Interval arithmetic on the SX tape of each span's values: rigorous, but wide
    (dependency effect: ~7x the true range on the HOAP-3 torques, whatever the width)."""

    name = "interval"
    verified = True

    def _enclose_span(self, fun, u_lo, u_hi, x_lo, x_hi):
        n = len(u_lo)
        lo, hi = fun.value([u_lo[:, None], tile(x_lo, n)], [u_hi[:, None], tile(x_hi, n)])
        return lo[0], hi[0]
