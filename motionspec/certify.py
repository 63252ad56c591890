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

MAX_CLASSIFIED = 256
GAMMA = 2.0**-52  # a bit more than the unit roundoff; used in error bounds of dot products


@dataclass
class Certificate:
    """The result of certifying one motion (or one box of motions).

    ``excess[r]`` is the largest upper bound found of certificate row ``r`` (``g_r <= 0``:
    torque minus its limit, ZMP moment bounds, ...) over every leaf interval; all <= 0 means
    proven.
    ``linear`` gives the same per family for the hull rows (position, velocity).
    """

    certified: bool
    backend: str
    components: tuple[str, ...]
    families: tuple[str, ...]
    leaves: np.ndarray
    excess: np.ndarray
    linear: dict[str, float]
    # (s, certificate row, excess, X of the violating motion)
    violations: list[tuple[float, int, float, np.ndarray]] = field(default_factory=list)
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
                           for s, c, v, _ in self.violations],
            "overestimated": [{"interval": [a, b], "component": self.components[c],
                               "excess": e} for a, b, c, e in self.overestimated],
        }


def linear_excess(problem, x_lo: np.ndarray, x_hi: np.ndarray) -> dict[str, float]:
    """Rigorous upper bound of the violation of ``lower <= A X <= upper`` over the box, per
    family: the larger of ``max A X - upper`` and ``lower - min A X`` (a row with an
    infinite bound on one side has nothing to prove there)."""
    out: dict[str, float] = {}
    x_lo, x_hi = np.asarray(x_lo, dtype=float), np.asarray(x_hi, dtype=float)
    for term in problem.linear:
        rows = term.linear_rows()
        worst = -np.inf
        # lower <= A X is -A X <= -lower: the same bound as the upper side, mirrored.
        for a, bound in ((rows.A, rows.upper), (-rows.A, -rows.lower)):
            keep = np.isfinite(bound)
            if not keep.any():
                continue
            worst = max(worst, float(_row_bound(a[keep], bound[keep], x_lo, x_hi).max()))
        out[term.family] = max(out.get(term.family, -np.inf), worst)
    return out


def _row_bound(a: np.ndarray, bound: np.ndarray, x_lo: np.ndarray,
               x_hi: np.ndarray) -> np.ndarray:
    """Upper bound of ``a . x - bound`` over the box, rounding error of the dot included."""
    top = np.maximum(a * x_lo, a * x_hi).sum(axis=1)
    err = (a.shape[1] + 2) * GAMMA * (np.abs(a) * np.maximum(np.abs(x_lo), np.abs(x_hi))
                                      ).sum(axis=1)
    return np.nextafter(top + err - bound + np.abs(bound) * GAMMA, np.inf)


def _excess(upper_b: np.ndarray, intervals: np.ndarray, windows: np.ndarray) -> np.ndarray:
    """Upper bounds as excesses: NaN counts as unbounded; a row whose window does not
    overlap the interval has nothing to prove there (-inf). Intervals are split at the
    window edges, so an interval overlaps a window only if it lies inside it."""
    outside = ((intervals[:, 1:2] <= windows[:, 0]) | (intervals[:, 0:1] >= windows[:, 1]))
    return np.where(outside, -np.inf, np.where(np.isnan(upper_b), np.inf, upper_b))


def certify(problem, x_lo: np.ndarray, x_hi: np.ndarray, backend: Backend,
            intervals: int = 100, max_depth: int = 10, samples: int = 9,
            split_box: np.ndarray | None = None, max_pieces: int = 200_000,
            deadline: float | None = None) -> Certificate:
    """Prove every inequality for every X in [x_lo, x_hi] and every t, or say where not.

    Branch and bound over pieces (box of X) x (time interval): a piece whose enclosure
    crosses a limit is bisected in time, or, with ``split_box`` (one value per X entry,
    > 0 for the entries that move), along the entry that moves its worst row most
    (:func:`_split_columns`) once its time interval has been halved twice. Pieces past
    ``max_depth`` splits, ``max_pieces`` or the ``deadline`` (``time.perf_counter()``) are
    left unproven and sampled for violations.
    """
    start = time.perf_counter()
    _, meta = problem.certificate_function
    comps, fams = meta.labels, meta.families
    if not backend.verified:
        raise ValueError(f"backend {backend.name!r} gives samples, not enclosures")
    windows = np.array(meta.windows, dtype=float).reshape(-1, 2)
    ivs = partition(problem, intervals)
    k = len(ivs)
    blo = np.tile(np.asarray(x_lo, dtype=float), (k, 1))
    bhi = np.tile(np.asarray(x_hi, dtype=float), (k, 1))
    tdepth = np.zeros(k, dtype=int)
    depth = np.zeros(k, dtype=int)
    done: list[tuple[np.ndarray, ...]] = []
    count = 0
    while len(ivs):
        enc = backend.enclose(blo, bhi, ivs)
        count += len(ivs)
        ex = _excess(enc.upper, ivs, windows)
        good = (ex <= 0).all(axis=1)
        out_of_budget = count >= max_pieces or (deadline is not None
                                                and time.perf_counter() > deadline)
        final = good | (depth >= max_depth) | out_of_budget
        done.append((ivs[final], blo[final], bhi[final], ex[final]))
        bad = ~final
        ivs, blo, bhi = ivs[bad], blo[bad], bhi[bad]
        tdepth, depth = tdepth[bad], depth[bad] + 1
        if not len(ivs):
            break
        if split_box is not None:
            by_box = (tdepth >= 2) & ((bhi - blo)[:, split_box > 0] > 0).any(axis=1)
        else:
            by_box = np.zeros(len(ivs), dtype=bool)
        mid_t = 0.5 * (ivs[:, 0] + ivs[:, 1])
        t_rows = ~by_box
        new_iv = [np.column_stack([ivs[t_rows, 0], mid_t[t_rows]]),
                  np.column_stack([mid_t[t_rows], ivs[t_rows, 1]])]
        new_lo = [blo[t_rows], blo[t_rows]]
        new_hi = [bhi[t_rows], bhi[t_rows]]
        new_td = [tdepth[t_rows] + 1] * 2
        new_d = [depth[t_rows]] * 2
        if by_box.any():
            rows = np.flatnonzero(by_box)
            col = _split_columns(problem, backend, ivs[rows], blo[rows], bhi[rows], ex[rows],
                                 split_box)
            mid_x = 0.5 * (blo[rows, col] + bhi[rows, col])
            left_hi, right_lo = bhi[rows].copy(), blo[rows].copy()
            left_hi[np.arange(len(rows)), col] = mid_x
            right_lo[np.arange(len(rows)), col] = mid_x
            new_iv += [ivs[rows], ivs[rows]]
            new_lo += [blo[rows], right_lo]
            new_hi += [left_hi, bhi[rows]]
            new_td += [tdepth[rows]] * 2
            new_d += [depth[rows]] * 2
        ivs, blo, bhi = np.concatenate(new_iv), np.concatenate(new_lo), np.concatenate(new_hi)
        tdepth, depth = np.concatenate(new_td), np.concatenate(new_d)

    leaves = np.concatenate([d[0] for d in done])
    leaf_lo = np.concatenate([d[1] for d in done])
    leaf_hi = np.concatenate([d[2] for d in done])
    excess = np.concatenate([d[3] for d in done])
    order = np.lexsort((leaves[:, 1], leaves[:, 0]))
    leaves, leaf_lo, leaf_hi, excess = leaves[order], leaf_lo[order], leaf_hi[order], excess[order]

    violations, over = _classify(problem, backend, leaf_lo, leaf_hi, leaves, excess, samples)
    per_comp = excess.max(axis=0) if len(excess) else np.full(len(comps), -np.inf)
    linear = linear_excess(problem, x_lo, x_hi)
    certified = bool((per_comp <= 0).all() and all(v <= 0 for v in linear.values()))
    return Certificate(certified, backend.name, comps, fams, leaves, per_comp, linear,
                       violations, over, count, time.perf_counter() - start)


def _split_columns(problem, backend, ivs, blo, bhi, ex, split_box) -> np.ndarray:
    """Which X entry to halve in each piece: the one that moves the worst row the most.

    The worst row's sensitivity to each moving entry is its derivative at the piece's
    centre (the span's Jacobian function on point arguments) times the entry's width;
    halving the widest side instead would often split parameters the row hardly depends
    on. Any choice is sound: this only decides how fast the pieces get proven.
    """
    moving = tuple(int(i) for i in np.flatnonzero(split_box > 0))
    worst = np.argmax(ex, axis=1)
    width = (bhi - blo)[:, moving]
    col = np.empty(len(ivs), dtype=int)
    owner = np.array([span_of(problem, a, b) for a, b in ivs], dtype=int)
    for j in np.unique(owner):
        rows = np.flatnonzero(owner == j)
        mid = 0.5 * (ivs[rows, 0] + ivs[rows, 1])
        u, _ = local_time(problem, j, mid, mid)
        u = np.clip(u, 0.0, 1.0)[:, None]
        xm = 0.5 * (blo[rows] + bhi[rows])
        jac_lo, jac_hi = (a[0] for a in backend.bound(j, len(rows)).jac_x([u, xm], [u, xm],
                                                                          moving))
        jac = 0.5 * (jac_lo + jac_hi).reshape(len(rows), len(moving), -1)  # (piece, col, row)
        sens = np.abs(jac[np.arange(len(rows)), :, worst[rows]]) * width[rows]
        sens = np.where(np.isfinite(sens), sens, np.inf)
        col[rows] = np.asarray(moving)[np.argmax(sens, axis=1)]
    return col


def _classify(problem, backend, leaf_lo, leaf_hi, leaves, excess, samples):
    """Sample each unproven leaf (at the middle of its box): a point past a limit is a
    violation, else the enclosure over-estimates."""
    violations: list[tuple[float, int, float, np.ndarray]] = []
    over: list[tuple[float, float, int, float]] = []
    unproven = np.flatnonzero((excess > 0).any(axis=1))
    # The worst leaves first, and a bounded number: past that, they are all unproven anyway.
    unproven = unproven[np.argsort(-excess[unproven].max(axis=1))][:MAX_CLASSIFIED]
    for k in unproven:
        x_mid = 0.5 * (leaf_lo[k] + leaf_hi[k])
        a, b = leaves[k]
        s = np.linspace(a, b, samples)
        j = span_of(problem, a, b)
        u, _ = local_time(problem, j, s, s)
        vals = np.asarray(backend.bound(j).point(np.clip(u, 0, 1)[None, :],
                                                 np.tile(x_mid[:, None], len(s)))).T
        point_excess = vals
        for c in np.flatnonzero(excess[k] > 0):
            i = int(np.argmax(point_excess[:, c]))
            if point_excess[i, c] > 0:
                violations.append((float(s[i]), int(c), float(point_excess[i, c]), x_mid))
            else:
                over.append((float(a), float(b), int(c), float(excess[k, c])))
    return violations, over
