"""Re-check a result file: rebuild its problem, re-prove the motion, sample it densely.

Nothing the file says about safety is taken on trust. The problem is rebuilt through the
registries from the task the result names (its file, SHA-256 checked, or the task embedded
in the result when that file is gone), so every inequality is re-derived: the built-in
limits, the step's clearance, any plugin's terms. Every contract field other tools read
(robot, trajectory basis, ``limits`` with their windows) must be the one that problem gives
(:mod:`motionspec.contract`): a result whose robot or limits were edited fails. The motion
(``decision.x``) must be the one ``trajectory`` describes, a box's bounds are read as
``replan`` reads them (:mod:`motionspec.boxdoc`), and any dense sample past a limit fails
whatever the certificate says.

Then the certificate is recomputed (for a box: its recorded pieces are replayed over the
box the file states, or searched afresh for a file without them), and the motion is sampled
densely twice: every inequality of the problem, and, independently of motionspec's basis
and dynamics code, the ``limits`` families from scipy's B-splines and the dynamics rebuilt
from the URDF (:class:`motionspec.motion.Motion`).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from motionspec import registry
from motionspec.certification import Certificate, Partition, certify, replay
from motionspec.errors import Origin, SpecError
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


def problem_of(doc: dict[str, Any], path: str | Path) -> tuple[Problem, str]:
    """The problem of the task a result was planned from, rebuilt through the registries,
    and what it was rebuilt from (for the report: the file or the embedded task, with its
    SHA-256).

    The task file named by ``task.file`` when it exists (its SHA-256 must be the recorded
    one); otherwise the task embedded in ``task.spec``, its robot file resolved from where
    the task file was.
    """
    import hashlib

    from motionspec.result import require_plugins, task_of
    from motionspec.spec import load_task

    path = Path(path)
    task_file = Path(doc["task"]["file"])
    if not task_file.is_absolute():
        task_file = path.resolve().parent / task_file
    if task_file.is_file():
        task = task_of(doc, path)
        return compile_task(task), f"task file {task_file.resolve()} (sha256 {task.sha256})"
    require_plugins(doc, path)  # before the embedded task fails on an unknown type
    spec = doc["task"]["spec"]
    robot = spec.get("robot") if isinstance(spec, dict) else None
    if not isinstance(robot, str):
        raise _bad(str(path), "task.spec.robot", "the embedded task names no robot file")
    robot_file = Path(robot) if Path(robot).is_absolute() else task_file.parent / robot
    embedded = dict(spec, robot=str(robot_file.resolve()))
    text = json.dumps(embedded)  # JSON is YAML
    digest = hashlib.sha256(text.encode()).hexdigest()
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / task_file.name
        copy.write_text(text, encoding="utf-8")
        try:
            problem = compile_task(load_task(copy))
        except SpecError as exc:
            raise SpecError(Origin(str(path), None, "task.spec"),
                            f"{task_file} is gone and the embedded task does not load: "
                            f"{exc.problem}", exc.fix or "keep the task file") from None
    # The temporary copy is gone: name what the terms came from, not where it was.
    return problem, (f"the task embedded in {path} (task.spec; {task_file} is gone), sha256 "
                     f"{digest} of its JSON")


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
    """Worst margin per family over ``samples`` evenly spaced instants; ``where`` the
    component and the time (s) of each worst, ``terms`` the term it belongs to."""

    samples: int
    worst: dict[str, float]
    where: dict[str, tuple[str, float]]
    violations: dict[str, int]
    terms: dict[str, str] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"samples": self.samples, "families": {
            f: {"worst_margin": self.worst[f], "component": self.where[f][0],
                "t": self.where[f][1], "violations": self.violations[f],
                "term": self.terms.get(f, "")} for f in self.worst}}

    def merge(self, other: DenseReport) -> None:
        """Fold in another report of the same instants: worst of both, violations added."""
        for f, m in other.worst.items():
            if f not in self.worst or m < self.worst[f]:
                self.worst[f], self.where[f] = m, other.where[f]
                self.terms[f] = other.terms.get(f, "")
            self.violations[f] = self.violations.get(f, 0) + other.violations[f]

    def first_violation(self) -> tuple[str, str, str, float, float] | None:
        """The family past its limit by the most: ``(family, term, component, t, excess)``."""
        bad = [f for f, m in self.worst.items() if m < 0 or not np.isfinite(m)]
        if not bad:
            return None
        f = min(bad, key=lambda f: self.worst[f] if np.isfinite(self.worst[f]) else -np.inf)
        comp, t = self.where[f]
        return f, self.terms.get(f, ""), comp, t, -self.worst[f]


def _table_terms(limits: dict[str, Any]) -> list[dict[str, Any]]:
    """A format-1 ``limits`` block as terms over the whole motion (it records no window)."""
    out = [{"term": family, "family": family, "during": [0.0, 1.0],
            "bounds": limits[family]} for family in ("position", "velocity", "torque")]
    z = limits["zmp"]
    return [*out, {"term": "zmp", "family": "zmp", "during": [0.0, 1.0],
                   "bounds": {"x": z["x"], "y": z["y"]}, "min_normal_force": 1.0}]


def dense_check(motion: Motion, samples: int, terms: list[dict[str, Any]] | None = None,
                chunk: int = DENSE_CHUNK) -> DenseReport:
    """Sample the ``limits`` terms (default: the file's ``limits.terms``, else its tables
    over the whole motion) with scipy's B-splines and the URDF's dynamics, each only inside
    its window ``during`` (s0 <= s <= s1, as the certificate holds it); a ZMP term also
    needs its support force ``fz >= min_normal_force`` there (family ``contact``)."""
    if terms is None:
        limits = motion.doc["limits"]
        terms = limits.get("terms") or _table_terms(limits)
    joints = motion.joints
    total = DenseReport(samples, {}, {}, {}, {})

    def update(report: DenseReport, family: str, term: str, values: np.ndarray,
               lo: np.ndarray, hi: np.ndarray, names: list[str], t: np.ndarray,
               active: np.ndarray) -> None:
        m = np.minimum(hi[:, None] - values, values - lo[:, None])
        m = np.where(active[None, :], m, np.inf)  # outside its window: free
        m = np.where(np.isnan(m), -np.inf, m)  # a NaN value is no proof of anything
        if not active.any():
            return
        c, i = np.unravel_index(int(np.argmin(m)), m.shape)
        if family not in report.worst or m[c, i] < report.worst[family]:
            report.worst[family] = float(m[c, i])
            report.where[family] = (names[c], float(t[i]))
            report.terms[family] = term
        report.violations[family] = report.violations.get(family, 0) + int(np.sum(m < 0))

    s_all = np.linspace(0.0, 1.0, samples)
    for start in range(0, samples, chunk):
        s = s_all[start:start + chunk]
        t = s * motion.duration
        q, qd, _ = motion.state(s)
        tau, wrench, zmp = motion.dynamics_at(s)
        part = DenseReport(len(s), {}, {}, {}, {})
        for entry in terms:
            family, name = entry["family"], entry["term"]
            s0, s1 = entry["during"]
            active = (s >= s0) & (s <= s1)
            bounds = entry["bounds"]
            if family == "zmp":
                keys = [k for k in ("x", "y") if k in bounds]
                values = zmp[[("x", "y").index(k) for k in keys]]
                names = [f"zmp.{k}" for k in keys]
                force = float(entry.get("min_normal_force", 1.0))
                update(part, "contact", name, wrench[2:3], np.array([force]),
                       np.array([np.inf]), ["fz"], t, active)
            else:
                table = {"position": (q, "q"), "velocity": (qd, "qd"), "torque": (tau, "tau")}
                state, prefix = table[family]
                keys = [j for j in joints if j in bounds]
                values = state[[joints.index(j) for j in keys]]
                names = [f"{prefix}[{j}]" for j in keys]
            if keys:
                update(part, family, name, values, np.array([bounds[k][0] for k in keys]),
                       np.array([bounds[k][1] for k in keys]), names, t, active)
        total.merge(part)
    return total


def problem_margins(problem: Problem, x: np.ndarray, samples: int,
                    chunk: int = DENSE_CHUNK) -> DenseReport:
    """Every inequality term of the problem at ``samples`` instants (the time in s), each
    only inside its window; the worst of each family is named with its own term."""
    from motionspec.evaluate import bounds_of, state_values

    names = _term_names(problem)
    s_all = np.linspace(0.0, 1.0, samples)
    total = DenseReport(samples, {}, {}, {}, {})
    for start in range(0, samples, chunk):
        s = s_all[start:start + chunk]
        values = state_values(problem, x, s)
        part = DenseReport(len(s), {}, {}, {}, {})
        for name, term in zip(names, problem.inequalities, strict=True):
            comps, lower, upper = bounds_of(problem, term)
            active = term.active(s)
            if not active.any():
                continue  # the window holds no sample
            v = values[term.label]
            m = np.where(active[:, None], np.minimum(upper - v, v - lower), np.inf)
            m = np.where(np.isnan(m), -np.inf, m)  # a NaN value is no proof of anything
            i, c = np.unravel_index(int(np.argmin(m)), m.shape)
            fam = term.family
            if fam not in part.worst or m[i, c] < part.worst[fam]:
                part.worst[fam] = float(m[i, c])
                part.where[fam] = (comps[c], float(s[i]) * float(x[0]))
                part.terms[fam] = name
            part.violations[fam] = part.violations.get(fam, 0) + int(np.sum(m < 0))
        total.merge(part)
    return total


def box_bounds(doc: dict, decision: Decision, path: str,
               duration: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """X bounds of a result's box, read exactly as ``replan`` reads them
    (:func:`motionspec.boxdoc.box_parameters`: ``inflate.parameters``, the duration
    included, and ``box.parameters`` saying the same)."""
    from motionspec.boxdoc import bounds_of_parameters, box_parameters, control_point_bounds

    if not isinstance(doc.get("box"), dict):
        raise _bad(path, "box", "missing: a box result states its bounds there")
    if "inflate" not in doc:
        return control_point_bounds(doc, decision.x, decision.joints, decision.basis, path)
    params = box_parameters(doc, decision.x, decision.joints, decision.basis, path, duration)
    return bounds_of_parameters(decision.x, params)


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
    contract: str | None = None  # the first contract field the task does not give
    versions: tuple[str, ...] = ()  # terms whose installed distribution is another version
    units: dict[str, str] = field(default_factory=dict)  # family -> unit of its values
    accept_versions: bool = False  # versions were accepted explicitly

    @property
    def certified(self) -> bool:
        """Proven, its contract the task's, no dense sample past a limit, and the terms'
        distributions the recorded ones (unless accepted): any one of these failing is a
        certificate that does not hold for what the file says."""
        return (self.certificate.certified and not self.limits and self.contract is None
                and self.dense.first_violation() is None
                and (not self.versions or self.accept_versions))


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


def _other_task(task_path: str | Path, motion: Motion, path: str) -> Problem:
    """The problem of another task file, which must plan the same robot (URDF, locked
    joints, frames, support), joints and basis; its limits are the ones checked."""
    from motionspec.contract import contract_mismatch
    from motionspec.spec import load_task

    problem = compile_task(load_task(task_path))
    differs = contract_mismatch(motion.doc, path, problem, limits=False)
    if differs is not None:
        field_path, _, problem_text = differs.partition(":")
        raise SpecError(Origin(str(task_path), None, field_path),
                        f"not the robot, joints or basis of {path}:{problem_text}",
                        "give a task of the robot, joints and basis the result was planned "
                        "for")
    return problem


def version_changes(doc: dict[str, Any], problem: Problem) -> tuple[str, ...]:
    """Each term type whose providing distribution here is not the name and version the
    result recorded (``task.terms``): the term's code, hence the certificate's rows, may
    differ. Results without the record give none."""
    from motionspec.result import term_sources

    here = {(t["section"], t["type"]): t for t in term_sources(problem.task)}
    out = []
    for k, rec in enumerate(doc["task"].get("terms", [])):
        now = here.get((rec["section"], rec["type"]))
        if now is None:
            continue  # a term of the file the task lacks: the contract check names it
        if (now["distribution"], now["version"]) != (rec["distribution"], rec["version"]):
            out.append(f"task.terms[{k}]: {rec['section']} type {rec['type']!r} is provided "
                       f"by {now['distribution']} {now['version']} here, the result was "
                       f"planned with {rec['distribution']} {rec['version']}")
    return tuple(out)


def verify(path: str | Path, backend: str = "taylor", samples: int = 100_000,
           intervals: int = 100, motions: int = 200, box_samples: int = 2_000,
           task: str | Path | None = None, accept_versions: bool = False) -> Verification:
    """Re-derive every inequality, compare the contract, recompute the certificate, sample
    the motion densely.

    The file's contract fields (robot, trajectory's joints and basis, limits with their
    windows) must be what its task gives (:func:`motionspec.contract.contract_mismatch`).
    For a result with a ``box``, the certificate covers every motion of the box (its
    bounds read as ``replan`` reads them; its recorded pieces replayed, or a fresh search),
    and the sampling covers ``motions`` random motions of it and its corners. With ``task``
    (another task file of the same robot, joints and basis) the motion is checked against
    that task's inequalities instead of its own (the file's ``limits`` are then not
    compared). A term whose distribution is installed in another version than recorded
    fails unless ``accept_versions``.
    """
    from motionspec.contract import contract_mismatch, limit_terms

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
    contract: str | None = None
    if task is not None:
        problem = _other_task(task, motion, str(path))
        source = f"task file {Path(task).resolve()} (sha256 {problem.task.sha256}, --task)"
        disagree: list[str] = []
    else:
        problem, source = problem_of(motion.doc, path)
        if tuple(problem.joints) != decision.joints or problem.n_x != len(decision.x) or \
                problem.basis.n_free != decision.basis.n_free:
            raise _bad(str(path), "trajectory.joints", "the task plans other joints or "
                       "another basis than the result holds")
        disagree = limits_disagreement(motion.doc, problem)
        contract = contract_mismatch(motion.doc, path, problem)
    versions = version_changes(motion.doc, problem)
    terms = _term_names(problem)
    # The task's limits terms, windows included, as the certificate holds them (the file's
    # own, when they differ, are reported by the contract check above).
    bounds = limit_terms(problem)
    engine = cls(problem, problem.task.backend.options)
    done = dict(terms=terms, limits=disagree, task=source, contract=contract,
                versions=versions, accept_versions=accept_versions,
                units={t.family: t.unit for t in problem.inequalities})
    if motion.doc["kind"] == "box":
        dur = problem.task.duration
        x_lo, x_hi = box_bounds(motion.doc, decision, str(path), (dur.min, dur.max))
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
        report = DenseReport(box_samples * len(xs), {}, {}, {}, {})
        basis, n = decision.basis, len(decision.joints)
        for x in xs:
            ctrl = basis.to_control_points(x[1:].reshape(n, basis.n_free))
            report.merge(dense_check(motion.with_trajectory(float(x[0]), ctrl), box_samples,
                                     bounds))
            report.merge(problem_margins(problem, x, box_samples))
        return Verification(cert, report, unproven=unproven_terms(problem, cert, x_lo, x_hi),
                            **done)
    cert = certify(problem, decision.x, decision.x, engine, intervals=intervals)
    # The motion's own dynamics (rebuilt from the URDF) against the task's limits terms,
    # and every inequality of the task through motionspec's kernels.
    report = dense_check(motion, samples, bounds)
    report.merge(problem_margins(problem, decision.x, samples))
    return Verification(cert, report, unproven=unproven_terms(problem, cert, decision.x,
                                                              decision.x), **done)
