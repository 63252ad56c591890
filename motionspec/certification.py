"""Certificates: every inequality proven over every time interval of a partition of [0, 1].

Pointwise inequalities (torque, ZMP, ...) are enclosed by a verified backend on intervals
split at the knots; an interval whose enclosure crosses a limit is bisected, down to a
depth budget. What is left is classified by sampling: a sampled value past the limit is a
true violation; otherwise the enclosure over-estimates by the measured excess.

Every certificate is also checked against values it has at hand: the float values at the
centres of the pieces it split (sampled anyway, for violations: both halves hold that
point), those of the unproven leaves it classified, the taylor backend's enclosures of the
value at each piece's centre (computed anyway), and float values at the ends and middle of
the tightest pieces (:func:`check_samples`; CasADi's own evaluation, independent of the
interval engine). One above the bound proven for a piece holding its point refutes the
enclosure, and :class:`~motionspec.errors.CertificateContradicted` is raised instead of a
certificate, so ``plan``, ``inflate``, ``verify`` and every replay of a box refuse it.

Joint position and velocity limits are linear in X through the B-spline convex hull; they
are proven by evaluating those rows with a rigorous bound on the rounding error.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from motionspec.backends.base import Backend
from motionspec.backends.spans import local_time, partition, span_of
from motionspec.errors import CertificateContradicted

MAX_CLASSIFIED = 256
GAMMA = 2.0**-52  # a bit more than the unit roundoff; used in error bounds of dot products
# Codes of a partition tree in preorder: a leaf, a halving of the time interval, or a
# halving of the box along X entry ``code - BOX_SPLIT``.
LEAF, TIME_SPLIT, BOX_SPLIT = 0, 1, 2
MAX_NODES = 4_000_000  # a replayed tree larger than this is refused, not enclosed
REPLAY_CHUNK = 8192  # pieces enclosed per backend call when a tree is replayed
#: A float sample refutes a bound only when above it by more than this times (1 + |value|):
#: the sample's own rounding error (the rows are sums of terms of ~1e2 at most, each off by
#: an ulp), not a tolerance of the proof, which never uses the samples.
SAMPLE_ROUNDING = 1e-9
#: Pieces whose ends and middle :func:`check_samples` evaluates per certificate (or chunk of
#: a replay): 6 float evaluations, about 0.5 ms on the kick (a float evaluation costs
#: about what an interval one does: more would slow the fastest certificates by > 10 %).
GUARD_PIECES = 2


@dataclass(frozen=True)
class Partition:
    """How a certificate cut (time interval) x (box of X) into pieces, replayable exactly.

    The roots are ``partition(problem, intervals)``; ``codes`` walks each root's bisection
    tree in preorder (:data:`LEAF`, :data:`TIME_SPLIT`, ``BOX_SPLIT + i``), every split at
    the midpoint computed as :func:`certify` computes it. Replaying the codes therefore
    rebuilds the very pieces that were proven, and they cover the whole box x [0, 1] by
    construction, whatever a file says. ``bounds`` is each leaf's largest upper bound
    (value - limit), in preorder: what was found, for information; a replay recomputes it.
    """

    intervals: int
    codes: tuple[int, ...]
    bounds: tuple[float, ...]

    @staticmethod
    def from_splits(intervals: int, roots: int, splits: dict[int, tuple[int, int, int]],
                    leaf_bound: dict[int, float]) -> Partition:
        codes: list[int] = []
        bounds: list[float] = []
        for root in range(roots):
            stack = [root]
            while stack:
                node = stack.pop()
                if node in splits:
                    code, left, right = splits[node]
                    codes.append(code)
                    stack += [right, left]  # left first out: preorder
                else:
                    codes.append(LEAF)
                    bounds.append(leaf_bound[node])
        return Partition(intervals, tuple(codes), tuple(bounds))

    def as_dict(self) -> dict:
        return {"intervals": self.intervals, "codes": list(self.codes),
                "leaf_bounds": [float(b) for b in self.bounds],
                "encoding": "preorder per root of partition(intervals): 0 leaf, 1 halve "
                            "the time interval, 2 + i halve the box along X[i]"}

    @staticmethod
    def from_dict(doc: dict) -> Partition:
        """Raises ValueError on a malformed tree (types, sizes)."""
        intervals, codes = doc.get("intervals"), doc.get("codes")
        if not isinstance(intervals, int) or not 1 <= intervals <= 100_000:
            raise ValueError("intervals must be an integer in 1 .. 100000")
        if not isinstance(codes, list) or not 1 <= len(codes) <= MAX_NODES or not all(
                isinstance(c, int) and not isinstance(c, bool) and c >= 0 for c in codes):
            raise ValueError(f"codes must be 1 .. {MAX_NODES} integers >= 0")
        bounds = doc.get("leaf_bounds", [])
        if not isinstance(bounds, list):
            raise ValueError("leaf_bounds must be a list")
        return Partition(intervals, tuple(codes), tuple(float(b) for b in bounds))

    def pieces(self, roots: np.ndarray, x_lo: np.ndarray,
               x_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The leaves: (time intervals, box lower, box upper); ValueError if the codes do
        not describe exactly one tree per root or split an entry X does not have."""
        n_x = len(x_lo)
        ivs, los, his = [], [], []
        pos = 0
        codes = self.codes
        for a, b in roots:
            stack = [(float(a), float(b), np.array(x_lo, dtype=float),
                      np.array(x_hi, dtype=float))]
            while stack:
                if pos >= len(codes):
                    raise ValueError("the codes end before every piece is described")
                lo_t, hi_t, lo, hi = stack.pop()
                code = codes[pos]
                pos += 1
                if code == LEAF:
                    ivs.append((lo_t, hi_t))
                    los.append(lo)
                    his.append(hi)
                elif code == TIME_SPLIT:
                    mid = 0.5 * (lo_t + hi_t)
                    stack += [(mid, hi_t, lo, hi), (lo_t, mid, lo, hi)]
                elif code - BOX_SPLIT < n_x:
                    i = code - BOX_SPLIT
                    mid = 0.5 * (lo[i] + hi[i])
                    left_hi, right_lo = hi.copy(), lo.copy()
                    left_hi[i] = right_lo[i] = mid
                    stack += [(lo_t, hi_t, right_lo, hi), (lo_t, hi_t, lo, left_hi)]
                else:
                    raise ValueError(f"code {code} splits X[{code - BOX_SPLIT}], past X")
        if pos != len(codes):
            raise ValueError(f"{len(codes) - pos} codes left after the last piece")
        return np.array(ivs).reshape(-1, 2), np.array(los), np.array(his)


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
    tree: Partition | None = None
    units: dict[str, str] = field(default_factory=dict)  # family -> unit of its bounds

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
            "units": dict(self.units),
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
    ids = np.arange(k)  # node of the bisection tree each piece is; roots 0 .. k-1
    splits: dict[int, tuple[int, int, int]] = {}  # node -> (code, left node, right node)
    next_id = k
    done: list[tuple[np.ndarray, ...]] = []
    count = 0
    # Float values at each piece's parent's centre (which lies in both halves), with its s:
    # evaluated anyway to look for violations, and checked against the halves' bounds.
    parent: tuple[np.ndarray, np.ndarray] | None = None
    while len(ivs):
        enc = backend.enclose(blo, bhi, ivs)
        count += len(ivs)
        ex = _excess(enc.upper, ivs, windows)
        _refute_centres(problem, backend, enc, ex)
        if parent is not None:
            _refute(problem, backend, parent[0], parent[1], ex, ivs)
        good = (ex <= 0).all(axis=1)
        out_of_budget = count >= max_pieces or (deadline is not None
                                                and time.perf_counter() > deadline)
        final = good | (depth >= max_depth) | out_of_budget
        if not final.all():
            # A piece whose centre already breaks a limit holds a true violation: no split
            # can prove it, so it is left as it is (and classified below) instead of being
            # bisected to max_depth, which on a violated motion costs 2**max_depth pieces.
            open_ = np.flatnonzero(~final)
            hit, centre = _violated_at_centre(problem, backend, ivs[open_], blo[open_],
                                              bhi[open_], ex[open_])
            final[open_[hit]] = True
            centre_vals = np.empty((len(ivs), ex.shape[1]))
            centre_vals[open_] = centre
        done.append((ivs[final], blo[final], bhi[final], ex[final], ids[final]))
        bad = ~final
        if bad.any():
            pv, ps = centre_vals[bad], 0.5 * (ivs[bad, 0] + ivs[bad, 1])
        ivs, blo, bhi, ids = ivs[bad], blo[bad], bhi[bad], ids[bad]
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
        new_pv, new_ps = [pv[t_rows]] * 2, [ps[t_rows]] * 2
        n_t = int(t_rows.sum())
        left = next_id + np.arange(n_t)
        new_ids = [left, left + n_t]
        next_id += 2 * n_t
        for parent, a in zip(ids[t_rows].tolist(), left.tolist(), strict=True):
            splits[parent] = (TIME_SPLIT, a, a + n_t)
        if by_box.any():
            rows = np.flatnonzero(by_box)
            col = _split_columns(problem, backend, ivs[rows], blo[rows], bhi[rows], ex[rows],
                                 split_box)
            left = next_id + np.arange(len(rows))
            new_ids += [left, left + len(rows)]
            next_id += 2 * len(rows)
            for parent, c, a in zip(ids[rows].tolist(), col.tolist(), left.tolist(),
                                    strict=True):
                splits[parent] = (BOX_SPLIT + c, a, a + len(rows))
            mid_x = 0.5 * (blo[rows, col] + bhi[rows, col])
            left_hi, right_lo = bhi[rows].copy(), blo[rows].copy()
            left_hi[np.arange(len(rows)), col] = mid_x
            right_lo[np.arange(len(rows)), col] = mid_x
            new_iv += [ivs[rows], ivs[rows]]
            new_lo += [blo[rows], right_lo]
            new_hi += [left_hi, bhi[rows]]
            new_td += [tdepth[rows]] * 2
            new_d += [depth[rows]] * 2
            new_pv += [pv[rows]] * 2
            new_ps += [ps[rows]] * 2
        ivs, blo, bhi = np.concatenate(new_iv), np.concatenate(new_lo), np.concatenate(new_hi)
        tdepth, depth = np.concatenate(new_td), np.concatenate(new_d)
        ids = np.concatenate(new_ids)
        parent = (np.concatenate(new_ps), np.concatenate(new_pv))

    leaves = np.concatenate([d[0] for d in done])
    leaf_lo = np.concatenate([d[1] for d in done])
    leaf_hi = np.concatenate([d[2] for d in done])
    excess = np.concatenate([d[3] for d in done])
    leaf_ids = np.concatenate([d[4] for d in done])
    tree = Partition.from_splits(intervals, k, splits, dict(zip(
        leaf_ids.tolist(), excess.max(axis=1, initial=-np.inf).tolist(), strict=True)))
    order = np.lexsort((leaves[:, 1], leaves[:, 0]))
    leaves, leaf_lo, leaf_hi, excess = leaves[order], leaf_lo[order], leaf_hi[order], excess[order]
    check_samples(problem, backend, leaves, leaf_lo, leaf_hi, excess)

    violations, over = _classify(problem, backend, leaf_lo, leaf_hi, leaves, excess, samples)
    per_comp = excess.max(axis=0) if len(excess) else np.full(len(comps), -np.inf)
    linear = linear_excess(problem, x_lo, x_hi)
    certified = bool((per_comp <= 0).all() and all(v <= 0 for v in linear.values()))
    return Certificate(certified, backend.name, comps, fams, leaves, per_comp, linear,
                       violations, over, count, time.perf_counter() - start, tree,
                       meta.family_units(problem.linear))


def replay(problem, x_lo: np.ndarray, x_hi: np.ndarray, backend: Backend,
           tree: Partition) -> Certificate:
    """Re-prove a recorded certificate: enclose exactly the pieces of ``tree`` (no search).

    Sound whatever the tree says: its pieces are rebuilt from the box and the problem's own
    partition, so they cover box x [0, 1]; a piece the tree left too coarse just fails.
    Raises ValueError when the tree is malformed for this problem and box.
    """
    start = time.perf_counter()
    _, meta = problem.certificate_function
    if not backend.verified:
        raise ValueError(f"backend {backend.name!r} gives samples, not enclosures")
    windows = np.array(meta.windows, dtype=float).reshape(-1, 2)
    ivs, blo, bhi = tree.pieces(partition(problem, tree.intervals), x_lo, x_hi)
    excess = np.full(len(meta.labels), -np.inf)
    for a in range(0, len(ivs), REPLAY_CHUNK):
        part = slice(a, a + REPLAY_CHUNK)
        enc = backend.enclose(blo[part], bhi[part], ivs[part])
        ex = _excess(enc.upper, ivs[part], windows)
        _refute_centres(problem, backend, enc, ex)
        check_samples(problem, backend, ivs[part], blo[part], bhi[part], ex)
        excess = np.maximum(excess, ex.max(axis=0))
    linear = linear_excess(problem, x_lo, x_hi)
    certified = bool((excess <= 0).all() and all(v <= 0 for v in linear.values()))
    order = np.lexsort((ivs[:, 1], ivs[:, 0]))
    return Certificate(certified, backend.name, meta.labels, meta.families, ivs[order],
                       excess, linear, enclosures=len(ivs),
                       seconds=time.perf_counter() - start, tree=tree,
                       units=meta.family_units(problem.linear))


def check_samples(problem, backend: Backend, ivs: np.ndarray, blo: np.ndarray,
                  bhi: np.ndarray, bounds: np.ndarray, pieces: int = GUARD_PIECES) -> None:
    """Raise :class:`~motionspec.errors.CertificateContradicted` when a row's float value
    exceeds the upper bound proven for a piece holding its point (by more than its
    rounding, :data:`SAMPLE_ROUNDING`).

    ``bounds`` are excesses as :func:`_excess` gives them (-inf outside a row's window, inf
    where unbounded). The points are both ends and the middle of the time interval, at the
    box's centre, of up to ``pieces`` pieces: for each row, worst first, the piece of its
    largest bound (where the certificate is tightest, so where a bound too low matters);
    each point is checked against every piece holding it (a neighbour shares an end). A
    guard against an enclosure bug, not a part of the proof: a rigorous bound is never below
    a true value. Float samples cost about what an enclosure does, so they are few.
    """
    if not len(ivs) or pieces <= 0:
        return
    finite = np.where(np.isfinite(bounds), bounds, -np.inf)
    worst_rows = np.argsort(-finite.max(axis=0), kind="stable")
    chosen = list(dict.fromkeys(int(np.argmax(finite[:, r])) for r in worst_rows
                                if np.isfinite(finite[:, r]).any()))[:pieces]
    if not chosen:
        return
    sel = np.array(chosen)
    s = np.concatenate([ivs[sel, 0], 0.5 * (ivs[sel, 0] + ivs[sel, 1]), ivs[sel, 1]])
    xm = 0.5 * (blo[sel] + bhi[sel])
    x = np.concatenate([xm, xm, xm])
    vals = np.empty((len(s), bounds.shape[1]))
    for j, rows, u, xr in _points(problem, np.concatenate([ivs[sel]] * 3), s, x):
        vals[rows] = np.asarray(backend.bound(j).point(u[None, :], xr.T)).T
    inside = ((s[:, None] >= ivs[None, :, 0]) & (s[:, None] <= ivs[None, :, 1])
              & np.all((x[:, None, :] >= blo[None]) & (x[:, None, :] <= bhi[None]), axis=2))
    for p, k in zip(*np.nonzero(inside), strict=True):
        _refute(problem, backend, s[p:p + 1], vals[p:p + 1], bounds[k:k + 1], ivs[k:k + 1])


def _refute_centres(problem, backend: Backend, enc, bounds: np.ndarray) -> None:
    """:func:`_refute` with the values at the pieces' centres the backend gave (rigorous
    lower bounds of a point's value, computed anyway: free), if any."""
    if enc.centre is not None:
        mid = 0.5 * (enc.intervals[:, 0] + enc.intervals[:, 1])
        _refute(problem, backend, mid, enc.centre, bounds, enc.intervals)


def _refute(problem, backend: Backend, s: np.ndarray, vals: np.ndarray, bounds: np.ndarray,
            ivs: np.ndarray) -> None:
    """Raise when ``vals[i]`` (float values at instant ``s[i]``, at a point of piece ``i``)
    exceed ``bounds[i]`` (see :func:`check_samples`)."""
    with np.errstate(invalid="ignore"):
        gap = vals - bounds
        over = np.isfinite(bounds) & (gap > SAMPLE_ROUNDING * (1 + np.abs(vals)))
    if not over.any():
        return
    k, c = np.unravel_index(np.argmax(np.where(over, gap, -np.inf)), over.shape)
    _, meta = problem.certificate_function
    raise CertificateContradicted(
        f"certificate contradicted by a sample at s = {s[k]:.9g}, term {meta.labels[c]!r} "
        f"({meta.families[c]}): value {vals[k, c]:.6g} above the bound {bounds[k, c]:.6g} "
        f"the {backend.name} backend proved on [{ivs[k, 0]:.9g}, {ivs[k, 1]:.9g}]; the "
        "enclosure is unsound, no certificate is given")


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
    for j, rows, u, xm in _centres(problem, ivs, blo, bhi):
        u = u[:, None]
        jac_lo, jac_hi = (a[0] for a in backend.bound(j, len(rows)).jac_x([u, xm], [u, xm],
                                                                          moving))
        jac = 0.5 * (jac_lo + jac_hi).reshape(len(rows), len(moving), -1)  # (piece, col, row)
        sens = np.abs(jac[np.arange(len(rows)), :, worst[rows]]) * width[rows]
        sens = np.where(np.isfinite(sens), sens, np.inf)
        col[rows] = np.asarray(moving)[np.argmax(sens, axis=1)]
    return col


def _violated_at_centre(problem, backend, ivs, blo, bhi, ex) -> tuple[np.ndarray, np.ndarray]:
    """Per piece: whether the motion at the centre of its box breaks, at the middle of its
    time interval, a row the piece has not proven (float evaluation); and those values."""
    hit = np.zeros(len(ivs), dtype=bool)
    values = np.empty(ex.shape)
    for j, rows, u, xm in _centres(problem, ivs, blo, bhi):
        vals = np.asarray(backend.bound(j).point(u[None, :], xm.T)).T
        values[rows] = vals
        hit[rows] = ((vals > 0) & (ex[rows] > 0)).any(axis=1)
    return hit, values


def _centres(problem, ivs, blo, bhi):
    """Per knot span holding pieces: (span, the pieces' rows, the local time of their
    intervals' middles, their boxes' centres)."""
    mid = 0.5 * (ivs[:, 0] + ivs[:, 1])
    yield from _points(problem, ivs, mid, 0.5 * (blo + bhi))


def _points(problem, ivs, s, x):
    """Per knot span holding the intervals ``ivs``: (span, their rows, the local times of the
    instants ``s`` (one per interval, inside it), the points ``x`` (rows))."""
    owner = np.array([span_of(problem, a, b) for a, b in ivs], dtype=int)
    for j in np.unique(owner):
        rows = np.flatnonzero(owner == j)
        u, _ = local_time(problem, j, s[rows], s[rows])
        yield j, rows, np.clip(u, 0.0, 1.0), x[rows]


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
        _refute(problem, backend, s, vals, np.tile(excess[k], (len(s), 1)),
                np.tile(leaves[k], (len(s), 1)))
        point_excess = vals
        for c in np.flatnonzero(excess[k] > 0):
            i = int(np.argmax(point_excess[:, c]))
            if point_excess[i, c] > 0:
                violations.append((float(s[i]), int(c), float(point_excess[i, c]), x_mid))
            else:
                over.append((float(a), float(b), int(c), float(excess[k, c])))
    return violations, over
