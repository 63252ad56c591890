"""What a constraint or cost plugin is: the interface every term implements.

A term says what it *is*; how it is evaluated (sampled on a grid, enclosed over time
intervals, made linear in the coefficients) is the compiler's and the backends' business.

- An :class:`Inequality` bounds values ``lower <= value <= upper`` for every t in [0, T]
  (or in a window ``during: [s0, s1]`` of normalised time). It gives either
  ``state_values`` (a function of the robot state at one instant, enclosed by the backends)
  or ``linear_rows`` (rows ``lower <= A X <= upper`` on the decision vector that imply the
  bound for all t, e.g. B-spline convex hulls).
- An :class:`Equality` gives a residual at one normalised instant ``at``.
- A :class:`Cost` gives an integrand; the compiler integrates it over [0, T].

Plugins are classes registered under the entry point groups ``motionspec.constraints``
and ``motionspec.costs``; ``params_schema`` is the JSON Schema of the term's keys besides
``type`` and ``name`` (quantity fields carry ``"x-unit"``, target-capable ones ``"x-target"``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints._schema import INEQUALITY_KEYS, plan_margin_schema
from motionspec.dynamics import Dynamics
from motionspec.errors import SpecError
from motionspec.spec.model import FootSpec, TaskSpec, TermSpec
from motionspec.trajectory import BSplineBasis


@dataclass(frozen=True)
class BuildContext:
    """Everything a term may read while it is built: the task, the robot, the dynamics, the
    basis and the planned joints (q vector order)."""

    task: TaskSpec
    robot: Any  # motionspec.robot.RobotModel
    dynamics: Dynamics
    basis: BSplineBasis
    joints: tuple[str, ...]

    @property
    def support_foot(self) -> FootSpec:
        return self.task.robot.feet[self.task.support]

    @property
    def n_x(self) -> int:
        """Length of the decision vector ``X = [T, P]``."""
        return 1 + len(self.joints) * self.basis.n_free

    def joint_index(self, term: TermSpec, name: str, field_path: str) -> int:
        """Index of a planned joint; a spec error naming the term's origin otherwise."""
        if name not in self.joints:
            raise SpecError(term.origin, f"{field_path}: joint {name!r} is not planned",
                            f"plan it or use one of {', '.join(self.joints)}")
        return self.joints.index(name)

    def frame(self, term: TermSpec, name: str) -> ca.Function:
        """``(q, qd) -> (p, v, R, w)`` of frame ``name`` in the support sole frame; a spec
        error naming the term's origin if no body of the re-rooted tree carries it."""
        if name not in self.dynamics.tree.frames:
            raise SpecError(term.origin, f"frame: {name!r} is not a link of the robot",
                            "name a URDF link that moves with the planned joints")
        return self.dynamics.frame(name)

    def term_joints(self, term: TermSpec) -> tuple[str, ...]:
        """The joints a term names (``joints:``), default every planned joint."""
        names = term.params.get("joints") or self.joints
        for name in names:
            self.joint_index(term, name, "joints")
        return tuple(names)


@dataclass
class State:
    """Symbolic robot state at one instant, with the dynamics computed on first use.

    The values a term may read, a stable API for plugins (all in SI units, expressed in the
    z-up support sole frame, CasADi SX in the planned joints' order): ``q`` (rad), ``qd``
    (rad/s), ``qdd`` (rad/s^2), ``tau`` (N m), ``wrench`` (the ground's ``[f; n]`` on the
    robot at the sole origin, N and N m), ``zmp`` (``[x, y]``, m), ``com`` (m),
    ``com_velocity`` (m/s) and ``frame(name)`` (``p, v, R, w`` of any frame).
    """

    dynamics: Dynamics
    q: ca.SX
    qd: ca.SX
    qdd: ca.SX

    @staticmethod
    def symbols(dynamics: Dynamics) -> State:
        n = dynamics.nq
        return State(dynamics, ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n))

    @cached_property
    def _inverse(self) -> tuple[ca.SX, ca.SX, ca.SX]:
        return tuple(self.dynamics.inverse(self.q, self.qd, self.qdd))

    @property
    def tau(self) -> ca.SX:
        """Joint torques (N m)."""
        return self._inverse[0]

    @property
    def wrench(self) -> ca.SX:
        """Ground wrench on the robot at the support sole, ``[f; n]`` in the sole frame."""
        return self._inverse[1]

    @property
    def zmp(self) -> ca.SX:
        """ZMP ``[x, y]`` (m) in the support sole frame."""
        return self._inverse[2]

    @cached_property
    def com(self) -> ca.SX:
        """Centre of mass ``[x, y, z]`` (m) of the whole robot in the support sole frame."""
        return self.dynamics.center_of_mass()(self.q, self.qd)[0]

    @cached_property
    def com_velocity(self) -> ca.SX:
        """Velocity of the centre of mass (m/s) in the support sole frame."""
        return self.dynamics.center_of_mass()(self.q, self.qd)[1]

    def frame(self, name: str) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """``(p, v, R, w)`` of frame ``name`` in the support sole frame: position (m), linear
        velocity (m/s), rotation and angular velocity (rad/s)."""
        return tuple(self.dynamics.frame(name)(self.q, self.qd))


@dataclass(frozen=True)
class LinearRows:
    """Rows ``lower <= A @ X <= upper`` whose satisfaction implies the inequality for all t.

    ``component[r]`` names the inequality component row ``r`` bounds, ``interval[r]`` the
    normalised time piece (s_lo, s_hi) it covers.
    """

    A: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    component: tuple[int, ...]
    interval: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class CertificateRows:
    """``g <= 0`` rows of one term; ``component[r]`` is the value component row ``r`` guards
    and ``scale[r]`` converts an excess of ``g`` into that component's unit (approximately,
    for tightening the grid)."""

    g: ca.SX
    labels: tuple[str, ...]
    component: tuple[int, ...]
    scale: tuple[float, ...]
    families: tuple[str, ...] | None = None  # default: the term's family for every row
    units: tuple[str, ...] | None = None  # default: the term's unit for every row


class Term:
    """Base of every plugin: built from its :class:`TermSpec` and the :class:`BuildContext`."""

    type: ClassVar[str]
    kind: ClassVar[str]
    params_schema: ClassVar[dict[str, Any]] = {"type": "object", "additionalProperties": False}

    def __init__(self, spec: TermSpec, ctx: BuildContext) -> None:
        self.spec = spec
        self.ctx = ctx

    @property
    def label(self) -> str:
        """Name for messages: the task's ``name`` or ``type (file:line)``."""
        return self.spec.name or f"{self.type} ({self.spec.origin.file}:{self.spec.origin.line})"


class Inequality(Term):
    """``lower <= value <= upper`` for every instant of the motion, or of its window.

    Every inequality also takes the keys of ``INEQUALITY_KEYS``: ``during`` (the window, for
    pointwise terms), ``reserve`` (a planning margin, a fraction of a two-sided range) and
    ``plan_margin`` (an amount in the term's ``unit``). They are added to each subclass's
    ``params_schema`` when the class is defined, so a plugin gets them without declaring them.
    """

    kind: ClassVar[str] = "inequality"
    family: ClassVar[str]
    #: Unit of the values and bounds, for reports (SI: "m", "rad", "N m", ...).
    unit: ClassVar[str] = ""
    #: True when the term gives ``linear_rows`` (exact for all t) instead of ``state_values``.
    linear: ClassVar[bool] = False
    #: Informative only: whether the term's rows are continuously differentiable. No
    #: certificate relies on it (a declaration is not a proof; the taylor backend decides
    #: from each row's graph where its derivative-based forms are valid:
    #: :mod:`motionspec.backends.smooth`). Kept so that plugins setting it still load.
    continuously_differentiable: ClassVar[bool] = False

    components: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        schema = cls.params_schema
        properties = schema.get("properties", {})
        if not all(key in properties for key in INEQUALITY_KEYS):
            common = {**INEQUALITY_KEYS,
                      "plan_margin": plan_margin_schema(getattr(cls, "unit", None))}
            cls.params_schema = {**schema, "properties": {**common, **properties}}

    def __init__(self, spec: TermSpec, ctx: BuildContext) -> None:
        super().__init__(spec, ctx)
        s0, s1 = self.window
        if not 0.0 <= s0 < s1 <= 1.0:
            raise SpecError(spec.origin, f"during: [{s0}, {s1}] is not a time window",
                            "give [s0, s1] with 0 <= s0 < s1 <= 1 (normalised time)")
        if self.linear and "during" in spec.params:
            raise SpecError(spec.origin, f"during: {self.type} holds over the whole motion",
                            "remove 'during' (windows apply to state-dependent inequalities)")
        if self.linear and "plan_margin" in spec.params:
            raise SpecError(spec.origin, f"plan_margin: {self.type} is planned on its exact "
                            "hull rows", "give reserve: (a fraction of each range) instead")

    @property
    def window(self) -> tuple[float, float]:
        """The normalised time window ``(s0, s1)`` in which the bounds hold."""
        s0, s1 = self.spec.params.get("during", (0.0, 1.0))
        return float(s0), float(s1)

    def active(self, s: np.ndarray) -> np.ndarray:
        """Which normalised instants ``s`` lie in the window (booleans, shape of ``s``)."""
        s0, s1 = self.window
        s = np.asarray(s, dtype=float)
        return (s >= s0) & (s <= s1)

    @property
    def reserve(self) -> float:
        """Fraction of each bound's span the planner keeps free (0: plan to the limit)."""
        return float(self.spec.params.get("reserve", 0.0))

    def planning_bounds(self, safety: float) -> tuple[np.ndarray, np.ndarray]:
        """The bounds the planner uses: pulled inwards by ``safety + reserve`` of each span,
        plus ``plan_margin``.

        A one-sided bound (the other infinite) has no span; ``safety`` then scales the bound's
        magnitude (at least 1 unit) and a reserve is refused, since no fraction is defined:
        ``plan_margin`` is the one-sided bound's room.
        """
        span = self.upper - self.lower
        finite = np.isfinite(span)
        margin = float(self.spec.params.get("plan_margin", 0.0))
        if self.reserve and not finite.all():
            raise SpecError(self.spec.origin, "reserve: needs two-sided bounds",
                            "give plan_margin: (an amount in the term's unit) for a "
                            "one-sided bound")
        if finite.any() and 2 * margin >= span[finite].min():
            raise SpecError(self.spec.origin, f"plan_margin: {margin:.6g} leaves "
                            "no room between the bounds", "give less than half the range")
        bound = np.where(np.isfinite(self.lower), self.lower, self.upper)
        pad = np.where(finite, (safety + self.reserve) * np.where(finite, span, 0.0),
                       safety * np.maximum(np.abs(bound), 1.0)) + margin
        return self.lower + pad, self.upper - pad

    def state_values(self, state: State) -> ca.SX | None:
        """Values at one instant as a function of the state, or None if not pointwise."""
        return None

    def certificate_rows(self, state: State) -> CertificateRows:
        """Functions ``g(state) <= 0`` that together imply the bounds: what backends prove.

        The default is ``value - upper`` and ``lower - value`` for every finite bound. A term
        overrides it when an equivalent form encloses better (e.g. without a division).
        """
        values = self.state_values(state)
        g, labels, comp, scale = [], [], [], []
        for c, name in enumerate(self.components):
            if np.isfinite(self.upper[c]):
                g.append(values[c] - self.upper[c])
                labels.append(f"{name} <= {self.upper[c]:.6g}")
                comp.append(c)
                scale.append(1.0)
            if np.isfinite(self.lower[c]):
                g.append(self.lower[c] - values[c])
                labels.append(f"{name} >= {self.lower[c]:.6g}")
                comp.append(c)
                scale.append(1.0)
        return CertificateRows(ca.vertcat(*g), tuple(labels), tuple(comp), tuple(scale))

    def linear_rows(self, shrink: float = 0.0) -> LinearRows | None:
        """Exact linear rows on X implying the bound for all t, or None.

        ``shrink`` pulls the bounds inwards by that fraction of their span.
        """
        return None


@dataclass
class Targets:
    """Named targets and how to read them inside the NLP (a parameter vector)."""

    names: tuple[str, ...]
    values: np.ndarray
    symbol: Any = field(default=None)

    def with_symbol(self, symbol: Any) -> Targets:
        """The same targets read from ``symbol`` (a parameter vector of the NLP, or their
        values as a DM), in ``names`` order."""
        return Targets(self.names, self.values, symbol)

    def value(self, entry: float | str) -> Any:
        """A float stays a constant; a target name reads the parameter vector."""
        if isinstance(entry, str):
            return self.symbol[self.names.index(entry)]
        return float(entry)


class Equality(Term):
    """A residual that must vanish at the normalised instant ``at``."""

    kind: ClassVar[str] = "equality"

    components: tuple[str, ...]

    @property
    def at(self) -> float:
        return float(self.spec.params["at"])

    def residual(self, q: Any, qd: Any, targets: Targets) -> Any:
        """Residual (same shape as ``components``) from the state at ``at``."""
        raise NotImplementedError

    def target_entries(self) -> list[float | str]:
        """What each component must equal: a float or a target name."""
        raise NotImplementedError


class Cost(Term):
    """``weight * integral over [0, T] of integrand(state) dt``."""

    kind: ClassVar[str] = "cost"

    def integrand(self, state: State) -> ca.SX:
        raise NotImplementedError

    @property
    def weight(self) -> float:
        return float(self.spec.params.get("weight", 1.0))
