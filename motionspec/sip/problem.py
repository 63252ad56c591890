"""Task -> semi-infinite program: the robot, the dynamics, the basis and the built terms.

A :class:`Problem` is the inspectable result of compiling a task; it does not solve anything.
Its decision vector is ``X = [T, P]`` with ``P[j * n_free + i]`` the i-th free B-spline
coefficient of planned joint ``j`` (rad).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from motionspec import registry
from motionspec.constraints.base import BuildContext, Cost, Equality, Inequality, Targets
from motionspec.dynamics import Dynamics
from motionspec.errors import Origin, SpecError
from motionspec.robot import RobotModel, load_robot_model
from motionspec.sip.meta import CertificateMeta
from motionspec.spec.model import TaskSpec, TermSpec
from motionspec.trajectory import BSplineBasis


class InequalityGraphs:
    """What the NLP and the backends read of a problem's inequalities: the pointwise and
    linear terms, and the SX functions of one instant built from them (once).

    Shared by :class:`Problem` and the problem ``verify`` rebuilds from a result file; a
    subclass provides ``inequalities``, ``costs``, ``joints`` and ``dynamics``.
    """

    @cached_property
    def point_function(self) -> ca.Function:
        """``z -> (pointwise values, T * cost integrand)`` (see sip.nlp.pointwise_function)."""
        from motionspec.sip.nlp import pointwise_function

        return pointwise_function(self)

    @cached_property
    def sampling_function(self) -> ca.Function:
        """:attr:`point_function` for sampling motions: compiled when the kernel cache holds
        this task's library (same values, about 5x faster), else interpreted."""
        from motionspec.sip.kernels import cached_value

        return cached_value(self.point_function) or self.point_function

    @cached_property
    def _linear_values(self) -> tuple[ca.Function, frozenset[int]]:
        from motionspec.sip.nlp import linear_value_function

        return linear_value_function(self)

    @property
    def linear_value_function(self) -> ca.Function:
        """``z -> values of the linear terms that also give state_values`` (for sampling
        and reports: their rows, not these values, are what the NLP and certificates use)."""
        return self._linear_values[0]

    def linear_rows_only(self, term: Inequality) -> bool:
        """A linear term with no ``state_values``: sampled as its rows ``A X``."""
        return term.linear and id(term) not in self._linear_values[1]

    @cached_property
    def certificate_function(self) -> tuple[ca.Function, CertificateMeta]:
        """``z -> g`` (every pointwise term's certificate rows, ``g <= 0``) and their meta."""
        from motionspec.sip.nlp import certificate_function

        return certificate_function(self)

    def row_term(self, row: int) -> Inequality:
        """The pointwise term that owns certificate row ``row`` (for messages: its label
        names the task file and line)."""
        component = self.certificate_function[1].component[row]
        for term in self.pointwise:
            if component < len(term.components):
                return term
            component -= len(term.components)
        raise IndexError(f"certificate row {row} has no term")

    @property
    def pointwise(self) -> tuple[Inequality, ...]:
        """Inequalities evaluated from the state at an instant (torque, ZMP, ...)."""
        return tuple(t for t in self.inequalities if not t.linear)

    @property
    def linear(self) -> tuple[Inequality, ...]:
        """Inequalities made exact by linear rows on X (joint position, velocity, ...)."""
        return tuple(t for t in self.inequalities if t.linear)

    def active_components(self, s: np.ndarray) -> np.ndarray:
        """(len(s), n_values) booleans: which pointwise value components hold at each instant
        (their term's window ``during`` contains it)."""
        s = np.asarray(s, dtype=float).ravel()
        columns = [t.active(s) for t in self.pointwise for _ in t.components]
        return np.column_stack(columns) if columns else np.zeros((len(s), 0), dtype=bool)

    @property
    def time_breaks(self) -> np.ndarray:
        """Window edges inside (0, 1): time partitions and grids split there, so every
        interval lies inside or outside each window."""
        edges = {e for t in self.pointwise for e in t.window if 0.0 < e < 1.0}
        return np.array(sorted(edges), dtype=float)


@dataclass(frozen=True)
class Problem(InequalityGraphs):
    """A compiled task: ``min cost(X) s.t. equalities(X) = 0, g(X, t) in bounds for all t``."""

    task: TaskSpec
    robot: RobotModel
    ctx: BuildContext
    costs: tuple[Cost, ...]
    equalities: tuple[Equality, ...]
    inequalities: tuple[Inequality, ...]

    @property
    def dynamics(self) -> Dynamics:
        return self.ctx.dynamics

    @property
    def basis(self) -> BSplineBasis:
        return self.ctx.basis

    @property
    def joints(self) -> tuple[str, ...]:
        return self.ctx.joints

    @property
    def n_x(self) -> int:
        return self.ctx.n_x

    def targets(self, overrides: dict[str, float] | None = None) -> Targets:
        """The task's named targets, optionally changed (unknown names are errors)."""
        values = dict(self.task.targets)
        for name, value in (overrides or {}).items():
            if name not in values:
                valid = ", ".join(sorted(values)) or "none"
                raise SpecError("--set", f"unknown target {name!r}", f"valid targets: {valid}")
            values[name] = float(value)
        names = tuple(sorted(values))
        return Targets(names, np.array([values[n] for n in names], dtype=float))

    def split(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """``X -> (T, p_free)`` with ``p_free`` of shape (n_joints, n_free)."""
        x = np.asarray(x, dtype=float).ravel()
        return float(x[0]), x[1:].reshape(len(self.joints), self.basis.n_free)

    def join(self, duration: float, p_free: np.ndarray) -> np.ndarray:
        """``(T, p_free) -> X``."""
        return np.concatenate([[duration], np.asarray(p_free, dtype=float).ravel()])

    def fixed_entries(self) -> dict[int, float]:
        """Entries of X the task's ``posture:`` fixes: the first free coefficient of each
        joint is q(0), the last q(T) (clamped B-splines interpolate their end points)."""
        out: dict[int, float] = {}
        n_free = self.basis.n_free
        for coefficient, angles in ((0, self.task.posture.start),
                                    (n_free - 1, self.task.posture.end)):
            for j, joint in enumerate(self.joints):
                if angles is not None and joint in angles:
                    out[1 + j * n_free + coefficient] = float(angles[joint])
        return out

    def initial_guess(self) -> np.ndarray:
        """A motion that holds the robot file's posture for the task's initial duration
        (with the fixed start and end postures, if any)."""
        posture = self.robot.neutral_posture()
        p_free = np.repeat([[posture.get(j, 0.0)] for j in self.joints], self.basis.n_free, 1)
        x = self.join(self.task.duration.initial, p_free)
        for i, value in self.fixed_entries().items():
            x[i] = value
        return x


def _build_term(spec: TermSpec, section: str, ctx: BuildContext, want: str,
                registries: registry.TermRegistries):
    reg = registries.costs if want == "cost" else registries.constraints
    try:
        cls = reg.get(spec.type)
    except Exception as exc:  # the registry lists the valid names
        raise SpecError(spec.origin, f"{section}: {exc}") from None
    if cls.kind != want:
        raise SpecError(spec.origin, f"{section}: {spec.type!r} is an {cls.kind}, not an {want}",
                        f"move it to the {cls.kind} section")
    return cls(spec, ctx)


def _check_standing(task: TaskSpec, robot: RobotModel) -> None:
    """A ``posture:`` end that fixes every planned joint must be able to stand: the centre
    of mass over the support sole (else no motion starts or ends there at rest)."""
    from motionspec.robot.balance import standing_problem

    foot = task.robot.feet[task.support]
    for end in ("start", "end"):
        angles = getattr(task.posture, end)
        if angles is None or set(task.joints) - set(angles):
            continue  # some planned joint is free there: the optimiser places the CoM
        problem = standing_problem(robot, angles, foot)
        if problem is not None:
            raise SpecError(Origin(str(task.file), _line_of(task, ("posture", end)),
                                   f"posture.{end}"),
                            f"the robot cannot stand at this posture: {problem}",
                            f"use posture.{end}: free, or angles that put the centre of mass "
                            f"over the {task.support} sole")


def _line_of(task: TaskSpec, path: tuple[str, ...]) -> int | None:
    """The task file's line of ``path`` (None if the file cannot be read again)."""
    from motionspec.spec.yaml_io import load_yaml_file

    try:
        _, lines = load_yaml_file(task.file)
    except Exception:  # the task may live only inside a result file now
        return None
    return lines.line_of(path)


def compile_task(task: TaskSpec,
                 registries: registry.TermRegistries | None = None) -> Problem:
    """Load the robot, re-root the dynamics at the support sole and build every term.

    Terms come from ``registries``, default the ones ``load_task`` resolved the task with
    (``task.registries``), else the installed plugins.
    """
    registries = registries or task.registries or registry.TermRegistries.installed()
    robot = load_robot_model(task.robot)
    foot = task.robot.feet[task.support]
    model = robot.reduced(task.joints)
    dynamics = Dynamics.build(model, foot.frame, task.joints)
    basis = BSplineBasis.from_spec(task.basis)
    ctx = BuildContext(task, robot, dynamics, basis, tuple(task.joints))
    costs = tuple(_build_term(t, "cost", ctx, "cost", registries) for t in task.costs)
    equalities = tuple(_build_term(t, "equalities", ctx, "equality", registries)
                       for t in task.equalities)
    inequalities = tuple(_build_term(t, "inequalities", ctx, "inequality", registries)
                         for t in task.inequalities)
    for end in ("start", "end"):
        for joint, angle in (getattr(task.posture, end) or {}).items():
            lo, hi = robot.position_limits(joint)
            if not lo <= angle <= hi:
                raise SpecError(Origin(str(task.file), None, f"posture.{end}.{joint}"),
                                f"{angle:.6g} rad is outside the joint's limits "
                                f"[{lo:.6g}, {hi:.6g}] rad",
                                "a bare number is in rad: give a unit, e.g. 10 deg")
    _check_standing(task, robot)
    for term in inequalities:
        term.planning_bounds(0.0)  # a reserve it cannot honour fails here, not at solve time
    for eq in equalities:
        for entry in eq.target_entries():
            if isinstance(entry, str) and entry not in task.targets:
                raise SpecError(eq.spec.origin, f"unknown target {entry!r}",
                                f"declare it under targets: ({', '.join(task.targets)})")
    return Problem(task, robot, ctx, costs, equalities, inequalities)
