"""inflate(plan) -> FeasibleBox: the largest certified box X* + delta [-W-, W+] of safe motions.

Every motion in the box satisfies every inequality for every t: the box is accepted only
when a verified backend proves it, by branch and bound over (box of X) x (time interval):
time intervals are bisected first (cheap), then the box itself along the parameter that
moves the piece's worst constraint most. A sampled point of a sub-box past a limit is a
counterexample: no larger box can be safe, so delta is bounded by the smallest delta whose
box contains it (the seed's rule).

delta is then found by bisection between the largest certified value and the smallest
value refuted or left unproven, to a relative tolerance; the best certified delta is never
lost, and a time budget stops the search with what is proven so far.

Weights ``W`` (per moving parameter, each sign separately):

- ``distance``: the distance from X* to the first violation along each axis (the seed's),
- ``uniform``: 1 for every parameter (rad, or s for the duration),
- ``linearized``: the maximum-volume box inside the feasible set linearised at X* (cvxpy),
- explicit ``{lower: [...], upper: [...]}`` or ``{values: [...]}``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import jsonschema
import numpy as np

from motionspec import registry
from motionspec.backends.base import Backend
from motionspec.certification import Certificate, Partition, certify, linear_excess
from motionspec.errors import NotCertifiedError, Origin, SpecError
from motionspec.evaluate import margins_batch
from motionspec.sip.problem import Problem
from motionspec.spec.inflate_section import inflate_schema, resolve_inflate
from motionspec.spec.schema_errors import rephrase_schema_error
from motionspec.spec.yaml_io import format_path

#: The ``inflate:`` section's schema: the task schema's, so that ``motionspec validate``
#: checks exactly what :func:`inflate_spec` reads.
SCHEMA: dict[str, Any] = inflate_schema()


@dataclass(frozen=True)
class InflateSpec:
    """The task's ``inflate:`` section, resolved to indices of X."""

    indices: tuple[int, ...]
    labels: tuple[str, ...]
    weights: Any = "distance"
    backend: str = "taylor"
    tolerance: float = 0.02
    intervals: int = 100
    seconds: float = 300.0
    max_pieces: int = 4_000


def inflate_spec(problem: Problem, x_star: np.ndarray | None = None,
                 parameters: list[dict[str, Any]] | dict[str, Any] | None = None,
                 ) -> InflateSpec:
    """Parse and check ``inflate:`` of the task (errors name the task file and field).

    ``parameters: {auto: k}`` is resolved at ``x_star`` (:func:`auto_parameters`).
    ``parameters``, when given, replaces the section's (``motionspec inflate
    --parameters``; the task then needs no ``inflate:`` section), and errors about it name
    ``--parameters``.
    """
    task = problem.task
    raw = task.raw.get("inflate")
    where = str(task.file)
    if parameters is not None:
        raw = {**(raw or {}), "parameters": parameters}
    if raw is None:
        raise SpecError(Origin(where, None, "inflate"), "the task has no inflate section",
                        "add inflate: {parameters: [{joints: [...], index: 2}]}, or give "
                        "motionspec inflate --parameters")

    def fail(path: tuple, problem_: str, fix: str) -> SpecError:
        if parameters is not None and tuple(path[:2]) == ("inflate", "parameters"):
            return SpecError(Origin("--parameters", None, format_path(path[1:])), problem_,
                             fix)
        return SpecError(Origin(where, None, format_path(path)), problem_, fix)

    error = jsonschema.exceptions.best_match(jsonschema.Draft202012Validator(SCHEMA)
                                             .iter_errors(raw))
    if error is not None:  # a task built by hand, or --parameters: load_task checks files
        path, problem_, fix = rephrase_schema_error(error, "task")
        raise fail(("inflate", *path), problem_, fix)

    indices, labels = resolve_inflate(raw, problem.joints, task.robot.groups,
                                      problem.basis.n_free, fail, task.posture)
    if isinstance(raw["parameters"], dict):
        if x_star is None:
            raise fail(("inflate", "parameters", "auto"), "auto parameters are chosen at X*",
                       "call inflate_spec(problem, x_star)")
        indices, labels = auto_parameters(problem, x_star, int(raw["parameters"]["auto"]))
    opts = {k: raw[k] for k in ("weights", "backend", "tolerance", "intervals", "seconds",
                                "max_pieces") if k in raw}
    return InflateSpec(indices, labels, **opts)


@dataclass
class BoxCheck:
    """Outcome of one box: certified, refuted by a counterexample, or undecided."""

    # "certified"; "counterexample" (a sampled motion of the box violates a limit); "hull"
    # (the position/velocity hull rows fail at a corner); "undecided" (budget spent).
    status: str
    pieces: int
    min_margin: float | None  # smallest proven margin (-largest upper bound) if certified
    counterexample: dict | None = None
    tree: Partition | None = None  # the certificate's pieces, to replay it (if certified)
    unproven: tuple[str, ...] = ()  # undecided: the rows (term: row) left unproven

    def describe(self) -> str:
        """What decided the check, for progress lines: the term and row of a counterexample
        (at which instant, by how much) or the rows left unproven."""
        text = f"{self.status} ({self.pieces} pieces)"
        ce = self.counterexample
        if ce:
            where = f"{ce.get('term', '')}: " if ce.get("term") else ""
            text += f": {where}{ce['component']}"
            if ce.get("s") is not None:
                text += f" at s = {ce['s']:.4f}"
            if ce.get("excess") is not None:
                text += f", past its limit by {ce['excess']:.3g}"
        elif self.unproven:
            more = len(self.unproven) - 3
            text += ": not proven " + "; ".join(self.unproven[:3]) + (
                f" and {more} more" if more > 0 else "")
        return text


def check_box(problem: Problem, x_lo: np.ndarray, x_hi: np.ndarray, backend: Backend,
              spec: InflateSpec, weights: np.ndarray, deadline: float) -> BoxCheck:
    """Prove the box, or find a counterexample, by branch and bound over pieces."""
    moving = np.asarray(spec.indices)
    if not _in_duration(problem, x_lo[0], x_hi[0]):
        return BoxCheck("hull", 0, None, {"x": x_lo[moving].tolist(), "s": None,
                                          "component": "duration bounds", "excess": None})
    # Hull rows are linear in X: their maximum over the box is at a corner, and no split
    # helps. Past their bound the box cannot be certified (the hull is only sufficient).
    lin = linear_excess(problem, x_lo, x_hi)
    lin_bad = [f for f, v in lin.items() if v > 0]
    if lin_bad:
        corner = _worst_linear_corner(problem, x_lo, x_hi, lin_bad[0])
        return BoxCheck("hull", 0, None, {
            "x": (corner if corner is not None else x_hi)[moving].tolist(), "s": None,
            "component": f"{lin_bad[0]} limits (B-spline convex hull)", "excess": None,
            "term": next(t.label for t in problem.linear if t.family == lin_bad[0])})
    sampled = _sampled_counterexample(problem, x_lo, x_hi, moving)
    if sampled is not None:
        return BoxCheck("counterexample", 0, None, sampled)
    split = np.zeros(len(x_lo))
    split[moving] = weights
    cert = certify(problem, x_lo, x_hi, backend, intervals=spec.intervals, max_depth=40,
                   split_box=split, max_pieces=spec.max_pieces, deadline=deadline)
    if cert.violations:
        s, c, v, x = max(cert.violations, key=lambda item: item[2])
        return BoxCheck("counterexample", cert.enclosures, None, {
            "s": s, "component": cert.components[c], "excess": v, "x": x[moving].tolist(),
            "term": problem.row_term(c).label})
    if not cert.certified:
        rows = dict.fromkeys(f"{problem.row_term(c).label}: {cert.components[c]}"
                             for _, _, c, _ in sorted(cert.overestimated,
                                                      key=lambda item: -item[3]))
        return BoxCheck("undecided", cert.enclosures, None, unproven=tuple(rows))
    return _certified(cert)


def _certified(cert: Certificate) -> BoxCheck:
    return BoxCheck("certified", cert.enclosures, -max(cert.by_family().values()),
                    tree=cert.tree)


def certify_optimum(problem: Problem, x_star: np.ndarray, backend: Backend,
                    spec: InflateSpec) -> BoxCheck:
    """The certificate of X* alone (the box at delta 0): a box grows only from a motion
    proven safe here, whatever the plan file says of it."""
    if not _in_duration(problem, x_star[0], x_star[0]):
        raise NotCertifiedError(Origin(str(problem.task.file), None, "duration"),
                                f"T* = {x_star[0]!r} s is outside the duration bounds",
                                "re-run motionspec plan")
    cert = certify(problem, x_star, x_star, backend, intervals=spec.intervals)
    if not cert.certified:
        if cert.violations:  # a sampled instant past a limit: say where, by how much
            s, c, v, _ = max(cert.violations, key=lambda item: item[2])
            why = f"{cert.components[c]} is past its limit by {v:.3g} at s = {s:.4g}"
        else:
            family, worst = max(cert.by_family().items(), key=lambda kv: kv[1])
            why = f"{family} exceeds its limit bound by {worst:.3g}"
        raise NotCertifiedError(
            Origin(str(problem.task.file), None, "inflate"),
            f"the plan's motion X* is not certified ({why})", "plan with a verified backend "
            "(backend: {name: taylor}) or check the plan with motionspec verify")
    return _certified(cert)


def _sampled_counterexample(problem: Problem, x_lo: np.ndarray, x_hi: np.ndarray,
                            moving: np.ndarray, samples: int = 401,
                            corners: int = 64) -> dict | None:
    """A motion of the box (a corner or the centre) that violates a pointwise limit at a
    sampled instant: float evaluations refute a too-large box long before branch and bound
    would run out of pieces."""
    rng = np.random.default_rng(0)
    k = len(moving)
    if 2**k <= corners:
        bits = (np.arange(2**k)[:, None] >> np.arange(k)) & 1
    else:
        bits = rng.integers(0, 2, size=(corners, k))
    s = np.linspace(0.0, 1.0, samples)
    candidates = [0.5 * (x_lo + x_hi)]
    for row in bits:
        x = 0.5 * (x_lo + x_hi)
        x[moving] = np.where(row, x_hi[moving], x_lo[moving])
        candidates.append(x)
    # All candidates in one sampling call (identical margins): the first one in order that
    # fails is the counterexample, as when they were sampled one by one.
    for x, m in zip(candidates, margins_batch(problem, np.array(candidates), s,
                                              pointwise_only=True), strict=True):
        for family, worst in m.worst.items():
            if worst < 0:
                comp, at = m.where[family]
                owner = next((t.label for t in problem.pointwise
                              if t.family == family and comp in t.components), None)
                return {"x": x[moving].tolist(), "s": at, "component": comp,
                        "excess": -worst, "term": owner}
    return None


def _worst_linear_corner(problem, lo, hi, family) -> np.ndarray | None:
    for term in problem.linear:
        if term.family != family:
            continue
        rows = term.linear_rows()
        r = int(np.argmax(np.maximum(rows.A * lo, rows.A * hi).sum(axis=1) - rows.upper))
        corner = np.where(rows.A[r] > 0, hi, lo)
        if rows.A[r] @ corner > rows.upper[r]:
            return corner
    return None


def _in_duration(problem: Problem, t_lo: float, t_hi: float) -> bool:
    dur = problem.task.duration
    return dur.min <= t_lo and t_hi <= dur.max


def _feasible_points(problem: Problem, xs: np.ndarray, samples: np.ndarray) -> list[bool]:
    """Sampled check of each motion (row of ``xs``; pointwise, one sampling call for all)
    plus the exact hull rows."""
    inside = [_in_duration(problem, x[0], x[0]) for x in xs]
    sampled = [x for x, ok in zip(xs, inside, strict=True) if ok]
    found = iter(margins_batch(problem, np.array(sampled), samples, pointwise_only=True)
                 if sampled else ())
    out = []
    for x, ok in zip(xs, inside, strict=True):
        if ok:
            m = next(found)
            ok = (not any(v < 0 for v in m.worst.values())
                  and all(v <= 0 for v in linear_excess(problem, x, x).values()))
        out.append(ok)
    return out


def distance_weights(problem: Problem, x_star: np.ndarray, indices, limit: float = 1.0,
                     steps: int = 18) -> tuple[np.ndarray, np.ndarray]:
    """Distance from X* to the first sampled violation along each axis, each sign.

    The bisections of every (sign, axis) run in lockstep, so that each step samples all
    their motions in one call; each bisection sees the same points as on its own.
    """
    samples = np.linspace(0.0, 1.0, 401)
    axes = []  # (side, k, direction)
    for side, sign in enumerate((-1.0, 1.0)):
        for k, i in enumerate(indices):
            e = np.zeros_like(x_star)
            e[i] = sign
            axes.append((side, k, e))
    out = np.zeros((2, len(indices)))
    lo = np.zeros(len(axes))
    hi = np.full(len(axes), limit)
    at_limit = _feasible_points(problem, np.array([x_star + limit * e for _, _, e in axes]),
                                samples)
    open_ = [a for a, ok in enumerate(at_limit) if not ok]  # the others stay at the limit
    for _ in range(steps):
        if not open_:
            break
        mid = 0.5 * (lo[open_] + hi[open_])
        feasible = _feasible_points(
            problem, np.array([x_star + m * axes[a][2] for a, m in zip(open_, mid, strict=True)]),
            samples)
        for a, m, ok in zip(open_, mid, feasible, strict=True):
            if ok:
                lo[a] = m
            else:
                hi[a] = m
    for a, (side, k, _) in enumerate(axes):
        out[side, k] = hi[a]
    return out[0], out[1]


def linear_model(problem: Problem, x_star: np.ndarray,
                 indices) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``a @ dX <= b`` of the feasible set linearised at X* over ``X[indices]``: the
    pointwise bounds at 201 instants (their Jacobians) and the hull rows, both sides of
    each finite bound; ``b`` is each row's slack at X*."""
    from motionspec.sip.nlp import lift_matrix

    s = np.linspace(0.0, 1.0, 201)
    point = problem.point_function
    z = ca.SX.sym("z", point.size1_in(0))
    jac = ca.Function("j", [z], [ca.jacobian(point(z)[0], z)])
    lower = np.concatenate([t.lower for t in problem.pointwise])
    upper = np.concatenate([t.upper for t in problem.pointwise])
    rows, rhs = [], []
    idx = list(indices)
    for si, active in zip(s, problem.active_components(s), strict=True):
        d = lift_matrix(problem, si)
        v = np.asarray(point(d @ x_star)[0]).ravel()
        j = np.asarray(jac(d @ x_star)) @ d[:, idx]
        for a, b in ((j, upper - v), (-j, v - lower)):
            keep = active & np.isfinite(b)
            rows.append(a[keep])
            rhs.append(b[keep])
    for term in problem.linear:
        lr = term.linear_rows()
        for a, bound, sign in ((lr.A, lr.upper, 1.0), (-lr.A, lr.lower, -1.0)):
            keep = np.isfinite(bound)
            rows.append(a[keep][:, idx])
            rhs.append(sign * bound[keep] - a[keep] @ x_star)
    return np.vstack(rows), np.concatenate(rhs)


def linearized_weights(problem: Problem, x_star: np.ndarray,
                       indices) -> tuple[np.ndarray, np.ndarray]:
    """Maximum-volume box inside the feasible set linearised at X* (sampled Jacobians)."""
    import cvxpy as cp

    a, b = linear_model(problem, x_star, indices)
    n = len(list(indices))
    wm, wp = cp.Variable(n, nonneg=True), cp.Variable(n, nonneg=True)
    ap, an = np.maximum(a, 0), np.maximum(-a, 0)
    prob = cp.Problem(cp.Maximize(cp.sum(cp.log(wm + wp))),
                      [ap @ wp + an @ wm <= np.maximum(b, 0), wm <= 1, wp <= 1])
    prob.solve()
    if wm.value is None:
        raise SpecError("inflate.weights", "the linearised box problem has no solution",
                        "use weights: distance")
    return np.maximum(wm.value, 1e-9), np.maximum(wp.value, 1e-9)


#: Room (rad) along an axis is counted up to this: past it the linearisation says nothing.
AUTO_ROOM_CAP = 0.5
#: A column that changes a target row's rank by less than this (relative) adds no direction.
AUTO_RANK_TOL = 1e-6


def auto_parameters(problem: Problem, x_star: np.ndarray,
                    k: int) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """The ``k`` free coefficients that move the task's targets furthest before a limit.

    For each coefficient, how far the targets' equality outputs move per unit of it (their
    Jacobian at X*) times the room the linearised constraints leave along it (both signs,
    capped at :data:`AUTO_ROOM_CAP`): a coefficient that moves the ball but sits on a limit
    scores nothing. The first picks also raise the rank of the Jacobian of the targets'
    equalities and the others held at the same instants (the kick speed at contact), so
    that the box's re-plannable set has the dimension of the targets; the rest go by
    score.
    Coefficients a fixed ``posture:`` holds are never picked.
    """
    from motionspec.replan import residual_graph

    fixed = set(problem.fixed_entries())
    cols = np.array([i for i in range(1, problem.n_x) if i not in fixed], dtype=int)
    u, p, h, comps = residual_graph(problem, x_star, cols, np.ones(len(cols)))
    target_rows = [r for r, c in enumerate(comps) if isinstance(c[3], str)]
    if not target_rows:
        raise SpecError(Origin(str(problem.task.file), None, "inflate.parameters.auto"),
                        "no equality of the task names a target", "list the parameters")
    # Re-planning moves the targets while it holds the other equalities of the same instants
    # (the kick speed at contact): the picks must span those rows too.
    instants = {comps[r][2] for r in target_rows}
    coupled = [r for r, c in enumerate(comps) if c[2] in instants]
    t0 = problem.targets().values
    jac = np.asarray(ca.Function("j", [u, p], [ca.jacobian(h, u)])(np.zeros(len(cols)), t0))
    jt, jc = jac[target_rows], jac[coupled]
    a, b = linear_model(problem, x_star, cols)
    b = np.maximum(b, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(a > 0, b[:, None] / a, np.inf).min(axis=0)
        down = np.where(a < 0, b[:, None] / -a, np.inf).min(axis=0)
    room = np.minimum(up, AUTO_ROOM_CAP) + np.minimum(down, AUTO_ROOM_CAP)
    score = np.linalg.norm(jt, axis=0) * room
    tol = AUTO_RANK_TOL * max(float(np.abs(jc).max()), 1e-300)
    chosen: list[int] = []
    for _ in range(k):
        rest = [c for c in np.argsort(-score) if c not in chosen]
        base = np.linalg.matrix_rank(jc[:, chosen], tol=tol) if chosen else 0
        raising = [c for c in rest if score[c] > 0 and np.linalg.matrix_rank(
            jc[:, [*chosen, c]], tol=tol) > base]
        chosen.append(int(raising[0] if raising else rest[0]))
    n_free = problem.basis.n_free
    indices = tuple(int(cols[c]) for c in chosen)
    labels = tuple(f"{problem.joints[(i - 1) // n_free]}[{(i - 1) % n_free}]" for i in indices)
    return indices, labels


@dataclass
class FeasibleBox:
    """A certified box of motions around X*."""

    x_star: np.ndarray
    spec: InflateSpec
    w_lower: np.ndarray
    w_upper: np.ndarray
    delta: float
    check: BoxCheck
    larger: dict
    counterexamples: list[dict] = field(default_factory=list)
    history: list[dict] = field(default_factory=list)
    seconds: float = 0.0

    def bounds(self, delta: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Full X bounds of the box at ``delta`` (default: the certified one)."""
        d = self.delta if delta is None else delta
        lo, hi = self.x_star.copy(), self.x_star.copy()
        idx = list(self.spec.indices)
        lo[idx] -= d * self.w_lower
        hi[idx] += d * self.w_upper
        return lo, hi


def inflate(problem: Problem, x_star: np.ndarray, spec: InflateSpec | None = None,
            progress: Callable[[str], None] | None = None) -> FeasibleBox:
    """Find the largest certified delta for the task's inflate section.

    X* itself is certified first (:class:`NotCertifiedError` if it is not): the box at
    delta 0 is then the motion with its own certificate, never a bare claim.
    """
    say = progress or (lambda _m: None)
    start = time.perf_counter()
    spec = spec or inflate_spec(problem, x_star)
    deadline = start + spec.seconds
    backend = registry.backends().get(spec.backend)(problem, problem.task.backend.options)
    idx = np.asarray(spec.indices)
    say("certifying the plan's motion X*")
    optimum = certify_optimum(problem, x_star, backend, spec)
    say("weights")
    if spec.weights == "distance":
        w_lo, w_hi = distance_weights(problem, x_star, idx)
        d_hi = 1.0  # at delta = 1 the box reaches a sampled violation along some axis
    elif spec.weights == "uniform":
        w_lo = w_hi = np.ones(len(idx))
        d_hi = None
    elif spec.weights == "linearized":
        w_lo, w_hi = linearized_weights(problem, x_star, idx)
        d_hi = None
    else:
        w = spec.weights
        w_lo = np.asarray(w.get("lower", w.get("values")), dtype=float)
        w_hi = np.asarray(w.get("upper", w.get("values")), dtype=float)
        if w_lo.shape != (len(idx),) or w_hi.shape != (len(idx),):
            raise SpecError("inflate.weights", f"needs {len(idx)} values, one per parameter",
                            f"parameters: {', '.join(spec.labels)}")
        d_hi = None
    w_lo = np.where(w_lo > 0, w_lo, 1e-12)
    w_hi = np.where(w_hi > 0, w_hi, 1e-12)
    weights = 0.5 * (w_lo + w_hi)

    def box(d: float) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = x_star.copy(), x_star.copy()
        lo[idx] -= d * w_lo
        hi[idx] += d * w_hi
        return lo, hi

    def test(d: float) -> BoxCheck:
        t0 = time.perf_counter()
        result = check_box(problem, *box(d), backend, spec, weights, deadline)
        history.append({"delta": d, "status": result.status, "pieces": result.pieces,
                        "seconds": round(time.perf_counter() - t0, 3)})
        say(f"delta {d:.4g}: {result.describe()}")
        return result

    history: list[dict] = []
    counterexamples: list[dict] = []
    best, best_check = 0.0, optimum
    # Grow from a small box to bracket delta: large undecided boxes are the costly ones.
    limit = d_hi if d_hi is not None else np.inf
    d, d_hi = (limit / 64 if np.isfinite(limit) else 0.01), None
    while time.perf_counter() < deadline and d < limit:
        r = test(d)
        if r.status != "certified":
            d_hi = d
            if r.counterexample:
                counterexamples.append(r.counterexample | {"delta": d})
            break
        best, best_check, d = d, r, 2 * d
    d_hi = d_hi if d_hi is not None else min(d, limit)
    while d_hi - best > spec.tolerance * max(best, 1e-12) and time.perf_counter() < deadline:
        d = 0.5 * (best + d_hi)
        r = test(d)
        if r.status == "certified":
            best, best_check = d, r
        else:
            if r.counterexample:
                counterexamples.append(r.counterexample | {"delta": d})
                z = np.asarray(r.counterexample["x"]) - x_star[idx]
                d_z = float(np.max(np.where(z < 0, -z / w_lo, z / w_hi)))
                d = min(d, d_z) if d_z > best else d
            d_hi = d
    # Maximality: a box 5% larger in delta is refuted or not certifiable. One that certifies
    # (the bisection stops within the tolerance, and a box's certificate is not monotone in
    # delta under a piece budget) is kept, and the next 5% tried, while time remains.
    r = test(1.05 * best) if best > 0 else BoxCheck("undecided", 0, None)
    while r.status == "certified" and (d_next := 1.05 * best) < limit:
        best, best_check = d_next, r
        if time.perf_counter() >= deadline:
            r = BoxCheck("undecided", 0, None)
            break
        r = test(1.05 * best)
    larger = {"delta": 1.05 * best, "status": r.status, "counterexample": r.counterexample,
              "unproven": list(r.unproven)}
    return FeasibleBox(x_star, spec, w_lo, w_hi, best, best_check, larger, counterexamples,
                       history, time.perf_counter() - start)
