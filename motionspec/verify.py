"""Re-check a result file on its own: rebuild the certificate and sample the motion densely.

Nothing of the task file is used: the robot comes from ``robot`` (URDF, locked posture,
support frame), the motion from ``trajectory`` and ``decision``, the constraints from
``limits`` (joint position, velocity and torque ranges, the ZMP rectangle). Constraints a
task added through its own plugins are not in ``limits`` and are not re-checked here.

Dense sampling evaluates the stored B-spline with scipy and the dynamics rebuilt from the
URDF, independently of the enclosure code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from motionspec import registry
from motionspec.certify import Certificate, certify
from motionspec.constraints.base import BuildContext, Inequality
from motionspec.constraints.joint_position import JointPosition
from motionspec.constraints.joint_torque import JointTorque
from motionspec.constraints.joint_velocity import JointVelocity
from motionspec.constraints.zmp import Zmp
from motionspec.errors import Origin, SpecError
from motionspec.motion import Motion
from motionspec.sip.problem import InequalityGraphs
from motionspec.spec.model import FootSpec, TermSpec
from motionspec.trajectory import BSplineBasis


@dataclass(frozen=True)
class _Context:
    """What the built-in limit terms read, taken from a result file."""

    joints: tuple[str, ...]
    basis: BSplineBasis
    dynamics: Any
    support_foot: FootSpec

    @property
    def n_x(self) -> int:
        return 1 + len(self.joints) * self.basis.n_free

    def term_joints(self, term: TermSpec) -> tuple[str, ...]:
        return tuple(term.params["joints"])

    joint_index = BuildContext.joint_index


@dataclass(frozen=True)
class ResultProblem(InequalityGraphs):
    """The inequalities of a result's ``limits`` over its motion, shaped like a Problem."""

    joints: tuple[str, ...]
    basis: BSplineBasis
    dynamics: Any
    inequalities: tuple[Inequality, ...]
    x: np.ndarray
    costs: tuple = field(default=())

    @property
    def n_x(self) -> int:
        return len(self.x)


def _bad(path: str, field_path: str, problem: str) -> SpecError:
    return SpecError(Origin(path, None, field_path), problem, "regenerate the result file")


def problem_from_result(motion: Motion, path: str) -> ResultProblem:
    """Rebuild basis, decision vector and limit terms; check they agree with the contract."""
    doc = motion.doc
    dec, traj, limits = doc.get("decision"), doc["trajectory"], doc["limits"]
    if dec is None:
        raise _bad(path, "decision", "missing: the certificate needs the decision vector")
    try:
        basis = BSplineBasis(int(traj["degree"]), int(dec["n_free"]),
                             tuple(dec.get("start_zero", (1, 2))),
                             tuple(dec.get("end_zero", (1, 2))))
    except ValueError as exc:
        raise _bad(path, "decision", str(exc)) from None
    joints = motion.joints
    x = np.asarray(dec["x"], dtype=float)
    if x.shape != (1 + len(joints) * basis.n_free,):
        raise _bad(path, "decision.x", f"has {x.size} entries, expected "
                   f"{1 + len(joints) * basis.n_free}")
    if not np.allclose(basis.knots, traj["knots"], rtol=0, atol=1e-12):
        raise _bad(path, "trajectory.knots", "do not match the decision's basis")
    ctrl = basis.to_control_points(x[1:].reshape(len(joints), basis.n_free))
    if not np.allclose(ctrl, traj["control_points"], rtol=0, atol=1e-12) or \
            abs(x[0] - motion.duration) > 1e-12:
        raise _bad(path, "trajectory", "control points or duration differ from decision.x")
    zmp = limits["zmp"]
    if zmp["frame"] != doc["robot"]["support_frame"] or any(zmp.get("rpy", [0, 0, 0])):
        raise _bad(path, "limits.zmp.frame", "ZMP bounds must be in the support sole frame")
    foot = FootSpec("support", zmp["frame"], tuple(zmp["x"]), tuple(zmp["y"]))
    ctx = _Context(joints, basis, motion.dynamics, foot)
    origin = Origin(path, None, "limits")
    terms: list[Inequality] = []
    for cls, key, value in (
        (JointPosition, "position", lambda lo_hi: list(lo_hi)),
        (JointVelocity, "velocity", lambda lo_hi: float(lo_hi[1])),
        (JointTorque, "torque", lambda lo_hi: float(lo_hi[1])),
    ):
        table = limits[key]
        names = [j for j in joints if j in table]
        if key != "position" and any(abs(table[j][0] + table[j][1]) > 0 for j in names):
            raise _bad(path, f"limits.{key}", "velocity and torque ranges must be symmetric")
        if names:
            spec = TermSpec(cls.type, {"joints": names,
                                       "limits": {j: value(table[j]) for j in names}}, origin)
            terms.append(cls(spec, ctx))
    terms.append(Zmp(TermSpec("zmp", {}, origin), ctx))
    return ResultProblem(joints, basis, motion.dynamics, tuple(terms), x)


@dataclass
class DenseReport:
    """Worst margin per family over ``samples`` evenly spaced instants."""

    samples: int
    worst: dict[str, float]
    where: dict[str, tuple[str, float]]
    violations: dict[str, int]

    def as_dict(self) -> dict:
        return {"samples": self.samples, "families": {
            f: {"worst_margin": self.worst[f], "component": self.where[f][0],
                "t": self.where[f][1], "violations": self.violations[f]} for f in self.worst}}


def dense_check(motion: Motion, samples: int, chunk: int = 20000) -> DenseReport:
    """Sample position, velocity, torque and ZMP margins from the result's ``limits``."""
    limits = motion.doc["limits"]
    joints = motion.joints
    worst: dict[str, float] = {}
    where: dict[str, tuple[str, float]] = {}
    count: dict[str, int] = {}

    def update(family: str, values: np.ndarray, lo: np.ndarray, hi: np.ndarray,
               names: list[str], t: np.ndarray) -> None:
        m = np.minimum(hi[:, None] - values, values - lo[:, None])
        c, i = np.unravel_index(int(np.argmin(m)), m.shape)
        if family not in worst or m[c, i] < worst[family]:
            worst[family] = float(m[c, i])
            where[family] = (names[c], float(t[i]))
        count[family] = count.get(family, 0) + int(np.sum(m < 0))

    s_all = np.linspace(0.0, 1.0, samples)
    for start in range(0, samples, chunk):
        s = s_all[start:start + chunk]
        t = s * motion.duration
        q, qd, _ = motion.state(s)
        tau, wrench, zmp = motion.dynamics_at(s)
        # The ZMP exists only while the foot presses on the ground (Zmp's default 1 N).
        update("contact", wrench[2:3], np.array([1.0]), np.array([np.inf]), ["fz"], t)
        for family, values, prefix in (("position", q, "q"), ("velocity", qd, "qd"),
                                       ("torque", tau, "tau")):
            idx = [k for k, j in enumerate(joints) if j in limits[family]]
            if idx:
                lo = np.array([limits[family][joints[k]][0] for k in idx])
                hi = np.array([limits[family][joints[k]][1] for k in idx])
                update(family, values[idx], lo, hi, [f"{prefix}[{joints[k]}]" for k in idx], t)
        z = limits["zmp"]
        update("zmp", zmp, np.array([z["x"][0], z["y"][0]]), np.array([z["x"][1], z["y"][1]]),
               ["zmp.x", "zmp.y"], t)
    return DenseReport(samples, worst, where, count)


def box_bounds(doc: dict, problem: ResultProblem, path: str) -> tuple[np.ndarray, np.ndarray]:
    """X bounds of a result's ``box`` (control points -> free coefficients, ties checked)."""
    x_lo, x_hi = problem.x.copy(), problem.x.copy()
    basis, joints = problem.basis, problem.joints
    for k, item in enumerate(doc["box"]["parameters"]):
        where = f"box.parameters[{k}]"
        if item["joint"] not in joints or not 0 <= item["index"] < basis.n_ctrl:
            raise _bad(path, where, "names no control point of trajectory")
        free = int(np.argmax(basis.expand[item["index"]]))
        i = 1 + joints.index(item["joint"]) * basis.n_free + free
        lo, hi = float(item["lower"]), float(item["upper"])
        if not lo <= problem.x[i] <= hi:
            raise _bad(path, where, "the box does not contain the motion it was built around")
        if x_lo[i] != problem.x[i] and (x_lo[i], x_hi[i]) != (lo, hi):
            raise _bad(path, where, "tied control points disagree on their bounds")
        x_lo[i], x_hi[i] = lo, hi
    return x_lo, x_hi


def box_motions(x_star: np.ndarray, x_lo: np.ndarray, x_hi: np.ndarray, motions: int,
                seed: int = 0) -> list[np.ndarray]:
    """``motions`` random decision vectors of the box, then all its corners (up to 2^10)."""
    rng = np.random.default_rng(seed)
    moving = np.flatnonzero(x_hi > x_lo)
    xs = [x_lo + rng.uniform(size=len(x_lo)) * (x_hi - x_lo) for _ in range(motions)]
    if len(moving) <= 10:
        for corner in range(2 ** len(moving)):
            x = x_star.copy()
            bits = (corner >> np.arange(len(moving))) & 1
            x[moving] = np.where(bits, x_hi[moving], x_lo[moving])
            xs.append(x)
    return xs


def sample_box(motion: Motion, problem: ResultProblem, x_lo: np.ndarray, x_hi: np.ndarray,
               motions: int, samples: int, seed: int = 0) -> DenseReport:
    """Dense sampling of random motions in the box and of all its corners (up to 2^10)."""
    xs = box_motions(problem.x, x_lo, x_hi, motions, seed)
    total: DenseReport | None = None
    basis, n = problem.basis, len(problem.joints)
    for x in xs:
        ctrl = basis.to_control_points(x[1:].reshape(n, basis.n_free))
        report = dense_check(motion.with_trajectory(float(x[0]), ctrl), samples)
        if total is None:
            total = report
            continue
        for f, m in report.worst.items():
            if m < total.worst[f]:
                total.worst[f], total.where[f] = m, report.where[f]
            total.violations[f] += report.violations[f]
    assert total is not None
    total.samples = samples * len(xs)
    return total


def verify(path: str | Path, backend: str = "taylor", samples: int = 100_000,
           intervals: int = 100, box_motions: int = 200,
           box_samples: int = 2_000) -> tuple[Certificate, DenseReport]:
    """The certificate recomputed from the file, and the dense sampling report.

    For a result with a ``box``, the certificate covers every motion of the box, and the
    sampling covers ``box_motions`` random motions of it and its corners.
    """
    motion = Motion.from_file(path)
    problem = problem_from_result(motion, str(path))
    backends = registry.backends()
    if backend not in backends:
        raise SpecError("--backend", f"unknown backend {backend!r}",
                        f"use one of {', '.join(backends.names())}")
    cls = backends.get(backend)
    if not cls.verified:
        raise SpecError("--backend", f"{backend!r} samples, it cannot certify",
                        "use interval or taylor")
    if motion.doc["kind"] == "box":
        x_lo, x_hi = box_bounds(motion.doc, problem, str(path))
        split = np.where(x_hi > x_lo, x_hi - x_lo, 0.0)
        cert = certify(problem, x_lo, x_hi, cls(problem), intervals=intervals, max_depth=40,
                       split_box=split, max_pieces=50_000)
        return cert, sample_box(motion, problem, x_lo, x_hi, box_motions, box_samples)
    cert = certify(problem, problem.x, problem.x, cls(problem), intervals=intervals)
    return cert, dense_check(motion, samples)
