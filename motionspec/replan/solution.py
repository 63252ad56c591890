"""What re-planning returns: a solve's :class:`Solution`, the :class:`Closest` reachable
targets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Solution:
    """The outcome of one re-planning solve.

    ``status`` is ``"optimal"`` (the solver converged: J' is locally minimal), ``"feasible"``
    (the equalities hold and X is in the box, but optimality of J' is not proven) or
    ``"failed"``. ``residual`` is the worst residual over *every* equality component at
    ``targets`` (m, m/s); ``cost`` is J'.
    """

    targets: dict[str, float]
    x: np.ndarray
    status: str
    solver_status: str
    iterations: int
    seconds: float
    residual: float
    in_box: bool
    cost: float
    method: str = "sqpmethod"

    @property
    def ok(self) -> bool:
        return self.status != "failed"


@dataclass
class Closest:
    """The reachable targets closest to requested ones (least squares inside the box)."""

    requested: dict[str, float]
    targets: dict[str, float]
    x: np.ndarray
    distance: float  # Euclidean, in SI units
    residual: float
    seconds: float
