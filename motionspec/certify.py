"""Certificates: every inequality proven over every time interval of a partition of [0, 1].

Pointwise inequalities (torque, ZMP, ...) are enclosed by a verified backend on intervals
split at the knots; an interval whose enclosure crosses a limit is bisected, down to a
depth budget. What is left is classified by sampling: a sampled value past the limit is a
true violation; otherwise the enclosure over-estimates by the measured excess.

Joint position and velocity limits are linear in X through the B-spline convex hull; they
are proven by evaluating those rows with a rigorous bound on the rounding error.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from motionspec.backends.base import Backend
from motionspec.backends.spans import local_time, partition, span_of

GAMMA = 2.0**-52  # a bit more than the unit roundoff; used in error bounds of dot products


@dataclass
class Certificate:
    """The result of certifying one motion (or one box of motions).

    ``excess[c]`` is the largest upper bound found of ``value - upper`` or ``lower - value``
    for pointwise component ``c`` over every leaf interval; all <= 0 means proven.
    ``linear`` gives the same per family for the hull rows (position, velocity).
    """

    certified: bool
    backend: str
    components: tuple[str, ...]
    families: tuple[str, ...]
    leaves: np.ndarray
    excess: np.ndarray
    linear: dict[str, float]
    violations: list[tuple[float, int, float]] = field(default_factory=list)
    overestimated: list[tuple[float, float, int, float]] = field(default_factory=list)
    enclosures: int = 0
    seconds: float = 0.0

    def by_family(self) -> dict[str, float]:
        """Largest excess per constraint family (pointwise and linear)."""
        out = dict(self.linear)
        for fam, e in zip(self.families, self.excess, strict=True):
            out[fam] = max(out.get(fam, -np.inf), float(e))
        return out

    def as_dict(self) -> dict:
        return {
            "certified": self.certified,
            "backend": self.backend,
            "partition": self.leaves.tolist(),
            "intervals": len(self.leaves),
            "enclosures": self.enclosures,
            "seconds": round(self.seconds, 4),
            "families": self.by_family(),
            "constraints": [
                {"component": c, "family": f, "max_upper_bound": float(e)}
                for c, f, e in zip(self.components, self.families, self.excess, strict=True)
            ],
            "violations": [{"s": s, "component": self.components[c], "value": v}
                           for s, c, v in self.violations],
            "overestimated": [{"interval": [a, b], "component": self.components[c],
                               "excess": e} for a, b, c, e in self.overestimated],
        }


def pointwise_meta(problem) -> tuple[tuple[str, ...], tuple[str, ...], np.ndarray, np.ndarray]:
    """(components, families, lower, upper) of the pointwise inequalities."""
    terms = problem.pointwise
    comps = tuple(c for t in terms for c in t.components)
    fams = tuple(t.family for t in terms for _ in t.components)
    lower = np.concatenate([t.lower for t in terms]) if terms else np.zeros(0)
    upper = np.concatenate([t.upper for t in terms]) if terms else np.zeros(0)
    return comps, fams, lower, upper


def linear_excess(problem, x_lo: np.ndarray, x_hi: np.ndarray) -> dict[str, float]:
    """Rigorous upper bound of ``A X - upper`` over the box, per family, for hull rows."""
    out: dict[str, float] = {}
    x_lo, x_hi = np.asarray(x_lo, dtype=float), np.asarray(x_hi, dtype=float)
    for term in problem.linear:
        rows = term.linear_rows()
        a = rows.A
        # max over the box of a . x, plus a bound on the float error of the dot product.
        top = np.maximum(a * x_lo, a * x_hi).sum(axis=1)
        err = (a.shape[1] + 2) * GAMMA * (np.abs(a) * np.maximum(np.abs(x_lo), np.abs(x_hi))
                                          ).sum(axis=1)
        bound = np.nextafter(top + err - rows.upper + np.abs(rows.upper) * GAMMA, np.inf)
        out[term.family] = max(out.get(term.family, -np.inf), float(bound.max()))
    return out


def _excess(lower_b, upper_b, lower, upper) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        e = np.maximum(upper_b - upper, lower - lower_b)
    return np.where(np.isnan(e), np.inf, e)


def certify(problem, x_lo: np.ndarray, x_hi: np.ndarray, backend: Backend,
            intervals: int = 100, max_depth: int = 10, samples: int = 9) -> Certificate:
    """Prove every inequality for every X in [x_lo, x_hi] and every t, or say where not."""
    start = time.perf_counter()
    comps, fams, lower, upper = pointwise_meta(problem)
    if not backend.verified:
        raise ValueError(f"backend {backend.name!r} gives samples, not enclosures")
    pending = partition(problem, intervals)
    leaves, leaf_excess = [], []
    count = 0
    for depth in range(max_depth + 1):
        if not len(pending):
            break
        enc = backend.enclose(x_lo, x_hi, pending)
        count += len(pending)
        ex = _excess(enc.lower, enc.upper, lower, upper)
        good = (ex <= 0).all(axis=1)
        leaves.append(pending[good])
        leaf_excess.append(ex[good])
        bad = pending[~good]
        if depth == max_depth:
            leaves.append(bad)
            leaf_excess.append(ex[~good])
            break
        mid = 0.5 * (bad[:, 0] + bad[:, 1])
        pending = np.concatenate([np.column_stack([bad[:, 0], mid]),
                                  np.column_stack([mid, bad[:, 1]])])
    all_leaves = np.concatenate(leaves) if leaves else np.zeros((0, 2))
    all_excess = np.concatenate(leaf_excess) if leaf_excess else np.zeros((0, len(comps)))
    order = np.argsort(all_leaves[:, 0])
    all_leaves, all_excess = all_leaves[order], all_excess[order]

    violations, over = _classify(problem, backend, x_lo, x_hi, all_leaves, all_excess,
                                 lower, upper, samples)
    per_comp = all_excess.max(axis=0) if len(all_excess) else np.full(len(comps), -np.inf)
    linear = linear_excess(problem, x_lo, x_hi)
    certified = bool((per_comp <= 0).all() and all(v <= 0 for v in linear.values()))
    return Certificate(certified, backend.name, comps, fams, all_leaves, per_comp, linear,
                       violations, over, count, time.perf_counter() - start)


def _classify(problem, backend, x_lo, x_hi, leaves, excess, lower, upper, samples):
    """Sample each unproven leaf: a point past a limit is a violation, else over-estimation."""
    violations: list[tuple[float, int, float]] = []
    over: list[tuple[float, float, int, float]] = []
    x_mid = 0.5 * (np.asarray(x_lo) + np.asarray(x_hi))
    for k in np.flatnonzero((excess > 0).any(axis=1)):
        a, b = leaves[k]
        s = np.linspace(a, b, samples)
        j = span_of(problem, a, b)
        u, _ = local_time(problem, j, s, s)
        vals = np.asarray(backend.bound(j).point(np.clip(u, 0, 1)[None, :],
                                                 np.tile(x_mid[:, None], len(s)))).T
        point_excess = np.maximum(vals - upper, lower - vals)
        for c in np.flatnonzero(excess[k] > 0):
            i = int(np.argmax(point_excess[:, c]))
            if point_excess[i, c] > 0:
                violations.append((float(s[i]), int(c), float(point_excess[i, c])))
            else:
                over.append((float(a), float(b), int(c), float(excess[k, c])))
    return violations, over
