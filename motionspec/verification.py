"""Re-check a result file: rebuild its problem, re-prove the motion, sample it densely.

Nothing the file says about safety is taken on trust. The problem is rebuilt through the
registries from the task the result names (its file, SHA-256 checked, or the task embedded
in the result when that file is gone), so every inequality is re-derived: the built-in
limits, the step's clearance, any plugin's terms. The file's ``limits`` block (the contract
other tools read) must be the one that problem gives: a result whose limits were edited
fails. The motion (``decision.x``) must be the one ``trajectory`` describes.

Then the certificate is recomputed (for a box: its recorded pieces are replayed over the
box the file states, or searched afresh for a file without them), and the motion is sampled
densely twice: every inequality of the problem, and, independently of motionspec's basis
and dynamics code, the ``limits`` families from scipy's B-splines and the dynamics rebuilt
from the URDF (:class:`motionspec.motion.Motion`).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from motionspec import registry
from motionspec.certification import Certificate, Partition, certify, replay
from motionspec.errors import Origin, SpecError
from motionspec.evaluate import Margins, margins
from motionspec.motion import Motion
from motionspec.sip.problem import Problem, compile_task
from motionspec.trajectory import BSplineBasis

DENSE_CHUNK = 20_000


def _bad(path: str, field_path: str, problem: str) -> SpecError:
    return SpecError(Origin(path, None, field_path), problem, "regenerate the result file")


@dataclass(frozen=True)
class Decision:
    """A result's decision vector and the basis it lives in (checked against trajectory)."""

    joints: tuple[str, ...]
    basis: BSplineBasis
    x: np.ndarray


def decision_of(motion: Motion, path: str) -> Decision:
    """``decision.x`` with its basis; it must describe the stored trajectory exactly."""
    doc = motion.doc
    dec, traj = doc.get("decision"), doc["trajectory"]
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
    return Decision(joints, basis, x)


def problem_of(doc: dict[str, Any], path: str | Path) -> Problem:
    """The problem of the task a result was planned from, rebuilt through the registries.

    The task file named by ``task.file`` when it exists (its SHA-256 must be the recorded
    one); otherwise the task embedded in ``task.spec``, its robot file resolved from where
    the task file was.
    """
    from motionspec.result import require_plugins, task_of
    from motionspec.spec import load_task

    path = Path(path)
    task_file = Path(doc["task"]["file"])
    if not task_file.is_absolute():
        task_file = path.resolve().parent / task_file
    if task_file.is_file():
        return compile_task(task_of(doc, path))
    require_plugins(doc, path)  # before the embedded task fails on an unknown type
    spec = doc["task"]["spec"]
    robot = spec.get("robot") if isinstance(spec, dict) else None
    if not isinstance(robot, str):
        raise _bad(str(path), "task.spec.robot", "the embedded task names no robot file")
    robot_file = Path(robot) if Path(robot).is_absolute() else task_file.parent / robot
    embedded = dict(spec, robot=str(robot_file.resolve()))
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / task_file.name
        copy.write_text(json.dumps(embedded), encoding="utf-8")  # JSON is YAML
        try:
            return compile_task(load_task(copy))
        except SpecError as exc:
            raise SpecError(Origin(str(path), None, "task.spec"),
                            f"{task_file} is gone and the embedded task does not load: "
                            f"{exc.problem}", exc.fix or "keep the task file") from None


def limits_disagreement(doc: dict[str, Any], problem: Problem) -> list[str]:
    """Where the file's ``limits`` differ from the problem's (``field: file vs task``)."""
    from motionspec.result import limits_of

    want = json.loads(json.dumps(limits_of(problem)))
    have = doc["limits"]
    out: list[str] = []
    for family, table in want.items():
        got = have.get(family)
        if not isinstance(got, dict):
            out.append(f"limits.{family}: missing")
            continue
        for key in sorted(set(table) | set(got)):
            a, b = got.get(key), table.get(key)
            if isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and all(
                    isinstance(u, int | float) and isinstance(v, int | float) for u, v in
                    zip(a, b, strict=True)):
                if np.allclose(a, b, rtol=1e-12, atol=0.0):
                    continue
            elif a == b:
                continue
            out.append(f"limits.{family}.{key}: the file says {a}, the task gives {b}")
    return out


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

    def merge(self, other: DenseReport) -> None:
        """Fold in another report of the same instants: worst of both, violations added."""
        for f, m in other.worst.items():
            if f not in self.worst or m < self.worst[f]:
                self.worst[f], self.where[f] = m, other.where[f]
            self.violations[f] = self.violations.get(f, 0) + other.violations[f]


def dense_check(motion: Motion, samples: int, min_normal_force: float = 1.0,
                chunk: int = DENSE_CHUNK) -> DenseReport:
    """Sample position, velocity, torque and ZMP margins from the result's ``limits`` with
    scipy's B-splines and the URDF's dynamics; ``min_normal_force`` (N) is the support
    force the ZMP needs."""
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
        update("contact", wrench[2:3], np.array([min_normal_force]), np.array([np.inf]),
               ["fz"], t)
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


def problem_margins(problem: Problem, x: np.ndarray, samples: int,
                    chunk: int = DENSE_CHUNK) -> DenseReport:
    """Every inequality term of the problem at ``samples`` instants (the time in s)."""
    s_all = np.linspace(0.0, 1.0, samples)
    total = DenseReport(samples, {}, {}, {})
    for start in range(0, samples, chunk):
        m: Margins = margins(problem, x, s_all[start:start + chunk])
        total.merge(DenseReport(m.samples, dict(m.worst),
                                {f: (c, s * float(x[0])) for f, (c, s) in m.where.items()},
                                dict(m.violations)))
    return total


def box_bounds(doc: dict, decision: Decision, path: str) -> tuple[np.ndarray, np.ndarray]:
    """X bounds of a result's ``box`` (control points -> free coefficients, ties checked)."""
    if not isinstance(doc.get("box"), dict):
        raise _bad(path, "box", "missing: a box result states its bounds there")
    x_lo, x_hi = decision.x.copy(), decision.x.copy()
    basis, joints = decision.basis, decision.joints
    for k, item in enumerate(doc["box"]["parameters"]):
        where = f"box.parameters[{k}]"
        if item["joint"] not in joints or not 0 <= item["index"] < basis.n_ctrl:
            raise _bad(path, where, "names no control point of trajectory")
        free = int(np.argmax(basis.expand[item["index"]]))
        i = 1 + joints.index(item["joint"]) * basis.n_free + free
        lo, hi = float(item["lower"]), float(item["upper"])
        if not lo <= decision.x[i] <= hi:
            raise _bad(path, where, "the box does not contain the motion it was built around")
        if x_lo[i] != decision.x[i] and (x_lo[i], x_hi[i]) != (lo, hi):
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


@dataclass
class Verification:
    """What ``verify`` found: the recomputed certificate, the dense samples, the terms."""

    certificate: Certificate
    dense: DenseReport
    terms: tuple[str, ...]  # every inequality re-checked, by name
    limits: list[str]  # disagreements of the file's limits with the task's (empty: none)
    unproven: tuple[str, ...] = ()  # the terms the certificate does not prove
    task: str = ""  # where the terms came from

    @property
    def certified(self) -> bool:
        return self.certificate.certified and not self.limits


def _term_names(problem: Problem) -> tuple[str, ...]:
    return tuple(t.spec.name or f"{t.type} (inequalities[{k}])"
                 for k, t in enumerate(problem.inequalities))


def unproven_terms(problem: Problem, cert: Certificate, x_lo: np.ndarray,
                   x_hi: np.ndarray) -> tuple[str, ...]:
    """The inequality terms (by name) with a certificate row or hull row not proven."""
    from types import SimpleNamespace

    from motionspec.certification import linear_excess

    names = dict(zip((id(t) for t in problem.inequalities), _term_names(problem),
                     strict=True))
    _, meta = problem.certificate_function
    owner: list[int] = []
    for term in problem.pointwise:
        owner += [id(term)] * len(term.components)
    bad = {owner[meta.component[r]] for r in np.flatnonzero(cert.excess > 0)}
    for term in problem.linear:
        if max(linear_excess(SimpleNamespace(linear=[term]), x_lo, x_hi).values()) > 0:
            bad.add(id(term))
    return tuple(names[id(t)] for t in problem.inequalities if id(t) in bad)


def _other_task(task_path: str | Path, motion: Motion, decision: Decision,
                path: str) -> Problem:
    """The problem of another task file, which must plan the same robot, joints and basis."""
    from motionspec.result import urdf_of
    from motionspec.spec import load_task
    from motionspec.spec.packaged import sha256_of

    problem = compile_task(load_task(task_path))
    where = Origin(str(task_path), None, "")
    robot = motion.doc["robot"]
    urdf_here = Path(problem.task.robot.urdf).resolve()
    if sha256_of(urdf_here) != sha256_of(urdf_of(motion.doc, path)):
        raise SpecError(where, f"another robot than {path}'s (its URDF differs)",
                        "give a task of the robot the result was planned for")
    if problem.ctx.support_foot.frame != robot["support_frame"]:
        raise SpecError(where, f"support: sole {problem.ctx.support_foot.frame!r}, the result "
                        f"stands on {robot['support_frame']!r}", "give a task on the same foot")
    if tuple(problem.joints) != decision.joints:
        raise SpecError(where, "joints: plans other joints than the result",
                        f"plan {', '.join(decision.joints)}")
    b, d = problem.basis, decision.basis
    if (b.degree, b.n_free, b.start_zero, b.end_zero) != (d.degree, d.n_free, d.start_zero,
                                                          d.end_zero):
        raise SpecError(where, "basis: another B-spline basis than the result's",
                        "use the result's basis (degree, coefficients, start, end)")
    return problem


def _min_normal_force(problem: Problem) -> float:
    forces = [float(t.spec.params.get("min_normal_force", 1.0)) for t in problem.inequalities
              if t.family == "zmp"]
    return max(forces, default=1.0)


def verify(path: str | Path, backend: str = "taylor", samples: int = 100_000,
           intervals: int = 100, motions: int = 200, box_samples: int = 2_000,
           task: str | Path | None = None) -> Verification:
    """Re-derive every inequality, recompute the certificate, sample the motion densely.

    For a result with a ``box``, the certificate covers every motion of the box (its
    recorded pieces replayed, or a fresh search), and the sampling covers ``motions``
    random motions of it and its corners. With ``task`` (another task file of the same
    robot, joints and basis) the motion is checked against that task's inequalities
    instead of its own (the file's ``limits`` are then not compared).
    """
    path = Path(path)
    motion = Motion.from_file(path)
    decision = decision_of(motion, str(path))
    backends = registry.backends()
    if backend not in backends:
        raise SpecError("--backend", f"unknown backend {backend!r}",
                        f"use one of {', '.join(backends.names())}")
    cls = backends.get(backend)
    if not cls.verified:
        raise SpecError("--backend", f"{backend!r} samples, it cannot certify",
                        "use interval or taylor")
    if task is not None:
        problem = _other_task(task, motion, decision, str(path))
        disagree: list[str] = []
    else:
        problem = problem_of(motion.doc, path)
        if tuple(problem.joints) != decision.joints or problem.n_x != len(decision.x) or \
                problem.basis.n_free != decision.basis.n_free:
            raise _bad(str(path), "trajectory.joints", "the task plans other joints or "
                       "another basis than the result holds")
        disagree = limits_disagreement(motion.doc, problem)
    terms = _term_names(problem)
    source = str(problem.task.file)
    fz = _min_normal_force(problem)
    engine = cls(problem, problem.task.backend.options)
    if motion.doc["kind"] == "box":
        x_lo, x_hi = box_bounds(motion.doc, decision, str(path))
        tree = (motion.doc.get("inflate") or {}).get("certificate", {}).get("tree")
        if isinstance(tree, dict):
            try:
                cert = replay(problem, x_lo, x_hi, engine, Partition.from_dict(tree))
            except ValueError as exc:
                raise _bad(str(path), "inflate.certificate.tree", str(exc)) from None
        else:
            split = np.where(x_hi > x_lo, x_hi - x_lo, 0.0)
            cert = certify(problem, x_lo, x_hi, engine, intervals=intervals, max_depth=40,
                           split_box=split, max_pieces=50_000)
        xs = box_motions(decision.x, x_lo, x_hi, motions)
        report = DenseReport(box_samples * len(xs), {}, {}, {})
        basis, n = decision.basis, len(decision.joints)
        for x in xs:
            ctrl = basis.to_control_points(x[1:].reshape(n, basis.n_free))
            report.merge(dense_check(motion.with_trajectory(float(x[0]), ctrl), box_samples,
                                     fz))
            report.merge(problem_margins(problem, x, box_samples))
        return Verification(cert, report, terms, disagree,
                            unproven_terms(problem, cert, x_lo, x_hi), source)
    cert = certify(problem, decision.x, decision.x, engine, intervals=intervals)
    # The file's limits are sampled only when they are the task's (with --task they are not
    # the terms being checked); the task's own terms always are.
    report = dense_check(motion, samples, fz) if task is None else DenseReport(samples, {},
                                                                               {}, {})
    report.merge(problem_margins(problem, decision.x, samples))
    return Verification(cert, report, terms, disagree,
                        unproven_terms(problem, cert, decision.x, decision.x), source)
