"""Fast re-planning inside a certified box of safe motions (the seed's on-line step).

``motionspec inflate`` proves that every motion ``X`` with ``X[moving]`` in ``[lower, upper]``
(and every other entry at the optimum ``X*``) satisfies every inequality for every t. Inside
that box a new motion therefore needs no inequality at all: re-planning to new targets (the
ball moved) is the small NLP

    minimise   J'(X) = sum_i ((X_i - X*_i) / w_i)^2          (closest to the optimum)
    subject to h(X, targets) = 0                               (the task's equalities)
               lower <= X[moving] <= upper                     (the certified box)

over the moving parameters only (six for the kick), with ``w`` the box's half-widths. It is
solved with CasADi's ``sqpmethod`` and the ``qrqp`` active-set QP solver, warm-started at
``X*``, on an SX graph of the frame kinematics built once: a call takes a fraction of a
millisecond and rebuilds nothing.

Equality components that cannot depend on the moving parameters (the foot on the ground at
s = 0 and s = 1 does not depend on the middle B-spline coefficients) are dropped from the
NLP, which keeps its constraint Jacobian of full rank; every solve still checks the residual
of *every* component at the new targets, so a dropped one that a new target breaks makes
that target unreachable instead of being ignored.

A target the box cannot reach has a closest reachable one: the least-squares problem
``min ||t - t_requested||^2 s.t. h(X, t) = 0, X in the box`` (IPOPT, built on first use).

Thread safety: a :class:`Replanner` may be shared between threads: its solves are serialised
by a lock (CasADi's solver objects keep per-call work memory, so concurrent calls on one
object would race). This makes sharing safe, not parallel: for throughput build one
Replanner per thread, building them one at a time (building CasADi graphs is not
thread-safe: the robot model's frame functions are shared and cached).
"""

from __future__ import annotations

from motionspec.errors import TargetUnreachable
from motionspec.replan.closest import TARGET_SCALE
from motionspec.replan.graph import RESIDUAL_TOL, Component, residual_graph
from motionspec.replan.rank import JACOBIAN_ZERO
from motionspec.replan.sampling import SampleSet, sample_reachable
from motionspec.replan.solution import Closest, Solution
from motionspec.replan.solver import BOX_SLACK, Replanner

__all__ = [
    "BOX_SLACK",
    "JACOBIAN_ZERO",
    "RESIDUAL_TOL",
    "TARGET_SCALE",
    "Closest",
    "Component",
    "Replanner",
    "SampleSet",
    "Solution",
    "TargetUnreachable",
    "residual_graph",
    "sample_reachable",
]
