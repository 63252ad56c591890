"""A CasADi Function called through its buffer: the numpy arrays of its inputs and outputs
bound once."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np


class _Buffered:
    """A CasADi Function called through ``Function.buffer()``: numpy arrays bound once as
    its inputs and outputs, so that a call converts nothing.

    The Python call of a small Function converts every argument to a DM and every output
    back: ~40 us for the residual re-check and ~80 us around the SQP, against a re-plan
    budget of 1 ms (issue 13); through the buffer the call itself costs ~1 us. The arrays
    are reused by the next call: copy an output that must outlive it.
    """

    def __init__(self, fun: ca.Function, outputs: Sequence[str] | None = None) -> None:
        self.fun = fun  # the buffer does not keep its Function alive
        self.args = [np.zeros(fun.nnz_in(i)) for i in range(fun.n_in())]
        # Outputs not bound are not computed (sqpmethod's multipliers, f, g).
        names = fun.name_out() if outputs is None else list(outputs)
        self.out = [np.zeros(fun.nnz_out(name)) for name in names]
        self._buffer, self._eval = fun.buffer()
        for i, a in enumerate(self.args):
            self._buffer.set_arg(i, memoryview(a))
        for name, a in zip(names, self.out, strict=True):
            self._buffer.set_res(fun.index_out(name), memoryview(a))

    def __call__(self, *values: np.ndarray | float) -> list[np.ndarray]:
        """Evaluate with ``values`` as the first inputs (dense, in order; the others keep
        what their arrays hold); the outputs' arrays."""
        if len(values) > len(self.args):
            raise TypeError(f"{self.fun.name()} takes {len(self.args)} inputs")
        for a, v in zip(self.args, values, strict=False):
            a[:] = v
        self._eval()
        return self.out

    def stats(self) -> dict[str, Any]:
        """The solver statistics of the last call (this buffer has its own memory)."""
        return self._buffer.stats()
