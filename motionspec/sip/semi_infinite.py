"""Rounds of the semi-infinite method: what the next grid NLP holds after a failed certificate.

The grid NLP holds the pointwise inequalities (torque, ZMP, ...) at finitely many instants;
the certificate (:func:`motionspec.certification.certify`, always with the real limits) says on
which intervals of time they are not proven. When limits bind at the optimum, the grid
solution sits on them at the grid instants and overshoots between them; adding instants
alone chases the overshoot (the optimum slides onto the limit at each new instant and
overshoots beside it). The methods here, selected by ``solver.sip``:

- ``restriction`` (default): restriction of the right-hand side (Mitsos 2011) combined
  with exchange of local maximisers (Blankenship and Falk 1976). Each row found failing is
  held ``eps`` inside its limit at every grid instant (``eps`` a fraction
  ``solver.sip_eps`` of the row's span), and the instant maximising it on each stretch
  where it fails joins the grid: every peak of a dense sampling past the limit (or past
  ``-eps`` for a row already restricted), and every grid cell holding intervals the
  certificate left unproven; dense sampling of the stretch, then a bounded scalar
  refinement. Near a local maximiser the overshoot between instants is second order in
  their distance, so once the maximiser is a grid instant the ``eps`` restriction covers
  the drift of the maximiser from one solve to the next: a few rounds reach a certified
  point.
- ``exchange``: the same local maximisers, with no restriction (``eps = 0``).
- ``tighten``: the earlier heuristic: sampled violations are added, over-estimated intervals
  get their midpoint tightened by 1.5x the excess.

Where the certificate fails although the samples keep the limit (the enclosure
over-estimates by more than ``eps``), that row's restriction grows by 1.5x the largest such
excess, at every grid instant: a loose enclosure over-estimates wherever the row comes near
its limit, not only where it failed first. A restricted NLP IPOPT cannot solve halves
``eps`` (:func:`motionspec.planning.plan` drives the rounds).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from motionspec.certification import Certificate
from motionspec.evaluate import state_values
from motionspec.sip.problem import Problem

TIGHTEN_SLACK = 0.5  # tighten by 1.5x the excess: the next enclosure moves with the values
CELL_SAMPLES = 65  # dense samples per grid cell before the scalar refinement
S_TOL = 1e-10  # normalised time: instants closer than this are the same instant


@dataclass
class Round:
    """One round: the instants the NLP gained before it (``added``), the restriction (a
    fraction of each row's span), and what the certificate left unproven after it."""

    added: int
    eps: float
    grid_points: int
    by: str  # "certificate", or "samples" when a dense sample was past a limit
    worst_excess: float  # the largest upper bound of a row (<= 0: proven), or sampled value
    family: str  # the family of that row
    component: str
    unit: str
    certified: bool
    seconds: float

    def as_dict(self) -> dict:
        """The round as the result file's ``certificate.sip.rounds[i]``."""
        return {"added": self.added, "eps": self.eps, "grid_points": self.grid_points,
                "by": self.by, "worst_excess": self.worst_excess, "family": self.family,
                "component": self.component, "unit": self.unit, "certified": self.certified,
                "seconds": round(self.seconds, 4)}


@dataclass(frozen=True)
class Bracket:
    """An interval [a, b] of normalised time in which value component ``component`` has a
    local maximiser to add; ``over`` is how much the certificate over-estimated there (in
    the component's unit; 0 when a sample was past the limit)."""

    component: int
    a: float
    b: float
    over: float


@dataclass
class Grid:
    """The grid NLP's instants (sorted) and, per instant and value component, how far inside
    its real bounds the NLP holds it (``tightening``, in the component's unit)."""

    samples: np.ndarray
    tightening: np.ndarray

    def restrict(self, eps: np.ndarray) -> None:
        """Hold every instant at least ``eps`` (per component) inside the limits (the
        restriction of the right-hand side)."""
        self.tightening = np.maximum(self.tightening, eps[None, :])

    def index(self, s: float) -> int | None:
        """The grid instant at ``s`` (within S_TOL), if there is one."""
        k = int(np.searchsorted(self.samples, s))
        for j in (k - 1, k):
            if 0 <= j < len(self.samples) and abs(self.samples[j] - s) < S_TOL:
                return j
        return None

    def add(self, s: float, row: np.ndarray) -> bool:
        """Add instant ``s`` with restriction ``row`` (an instant already on the grid gets
        the larger of its restriction and ``row``); False when nothing changed."""
        j = self.index(s)
        if j is not None:
            if (row <= self.tightening[j]).all():
                return False
            self.tightening[j] = np.maximum(self.tightening[j], row)
            return True
        k = int(np.searchsorted(self.samples, s))
        self.samples = np.insert(self.samples, k, s)
        self.tightening = np.insert(self.tightening, k, row, axis=0)
        return True


def span_eps(problem: Problem, fraction: float, x: np.ndarray,
             samples: int = 2001) -> np.ndarray:
    """Per pointwise value component, ``fraction`` of its scale: the span of a two-sided
    bound; for a one-sided bound (no span) the larger of its magnitude and the largest
    magnitude the motion ``x`` gives the value (a bound at 0 has no magnitude of its own)."""
    s = np.linspace(0.0, 1.0, samples)
    values = state_values(problem, x, s)
    out = []
    for term in problem.pointwise:
        span = term.upper - term.lower
        bound = np.where(np.isfinite(term.lower), term.lower, term.upper)
        seen = np.abs(np.where(term.active(s)[:, None], values[term.label], 0.0)).max(axis=0)
        out.append(fraction * np.where(np.isfinite(span), span,
                                       np.maximum(np.abs(bound), seen)))
    return np.concatenate(out) if out else np.zeros(0)


def pointwise_bounds(problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """The real (lower, upper) bounds of every pointwise value component."""
    lower = np.concatenate([t.lower for t in problem.pointwise])
    upper = np.concatenate([t.upper for t in problem.pointwise])
    return lower, upper


def violation(problem: Problem, x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(len(s), n_components): how far each value is past its real bounds (> 0: violated),
    -inf outside the component's window."""
    s = np.atleast_1d(np.asarray(s, dtype=float))
    values = state_values(problem, x, s)
    v = np.hstack([values[t.label] for t in problem.pointwise])
    lower, upper = pointwise_bounds(problem)
    with np.errstate(invalid="ignore"):
        h = np.maximum(v - upper, lower - v)
    return np.where(problem.active_components(s), h, -np.inf)


def local_maximiser(problem: Problem, x: np.ndarray, comp: int, a: float,
                    b: float) -> tuple[float, float]:
    """The instant of [a, b] where component ``comp`` is furthest past (or least inside) its
    bounds, and that amount: dense sampling, then a bounded scalar refinement around the
    best sample."""
    s = np.linspace(a, b, CELL_SAMPLES)
    h = violation(problem, x, s)[:, comp]
    i = int(np.argmax(h))
    lo, hi = s[max(i - 1, 0)], s[min(i + 1, len(s) - 1)]
    best_s, best_h = float(s[i]), float(h[i])
    if hi > lo:
        res = minimize_scalar(lambda t: -violation(problem, x, t)[0, comp], bounds=(lo, hi),
                              method="bounded", options={"xatol": 1e-9})
        if -res.fun > best_h:
            best_s, best_h = float(res.x), float(-res.fun)
    return best_s, best_h


def sampled_brackets(problem: Problem, x: np.ndarray, eps: np.ndarray, samples: int
                     ) -> tuple[list[Bracket], float, int]:
    """Every local maximum of every component's violation, on ``samples`` evenly spaced
    instants, that is past its restricted bound (``h > -eps``; ``eps = 0``: past the real
    limit), as a bracket of its two neighbouring samples; and the largest sampled
    violation and its component."""
    s = np.linspace(0.0, 1.0, samples)
    h = violation(problem, x, s)
    out: list[Bracket] = []
    for c in range(h.shape[1]):
        col = h[:, c]
        left = np.concatenate([[-np.inf], col[:-1]])
        right = np.concatenate([col[1:], [-np.inf]])
        peaks = np.flatnonzero((col >= left) & (col >= right) & (col > -eps[c]))
        out += [Bracket(c, float(s[max(i - 1, 0)]), float(s[min(i + 1, samples - 1)]), 0.0)
                for i in peaks]
    flat = int(np.argmax(h)) if h.size else 0
    worst = float(h.flat[flat]) if h.size else -np.inf
    return out, worst, flat % max(h.shape[1], 1)


def certificate_brackets(problem: Problem, cert: Certificate, samples: np.ndarray
                         ) -> list[Bracket]:
    """Where the certificate failed, one bracket per (grid cell, value component): for a
    sampled violation the whole cell (the violation peaks somewhere between the grid
    instants), else the cell's worst unproven leaf (the maximiser that matters is where the
    enclosure over-estimates), with its excess in the component's unit. Cell ``k`` is
    [samples[k], samples[k + 1]]."""
    meta = problem.certificate_function[1]
    cells: dict[tuple[int, int], Bracket] = {}

    def note(a: float, b: float, row: int, over: float, whole_cell: bool) -> None:
        k = int(np.clip(np.searchsorted(samples, 0.5 * (a + b)) - 1, 0, len(samples) - 2))
        key = (k, meta.component[row])
        if whole_cell:
            a, b = float(samples[k]), float(samples[k + 1])
        # The contact row (fz >= f_min) has no conversion to its component (scale 0).
        over = over * meta.scale[row]
        known = cells.get(key)
        if known is None or (known.over > 0 and (whole_cell or over > known.over)):
            cells[key] = Bracket(meta.component[row], a, b, over)

    leaves = cert.leaves
    for s, row, _excess, _x in cert.violations:
        j = int(np.clip(np.searchsorted(leaves[:, 0], s, side="right") - 1, 0,
                        len(leaves) - 1))
        note(float(leaves[j, 0]), float(leaves[j, 1]), row, 0.0, True)
    for a, b, row, excess in cert.overestimated:
        note(a, b, row, excess, False)
    return [cells[key] for key in sorted(cells)]


def exchange(problem: Problem, x: np.ndarray, brackets: list[Bracket], grid: Grid,
             eps: np.ndarray) -> int:
    """Add the local maximiser of each bracket's component to ``grid``, held ``eps`` inside
    the limits. Returns how many instants were added or tightened."""
    changed = 0
    for br in brackets:
        s_star, _ = local_maximiser(problem, x, br.component, br.a, br.b)
        row = np.zeros(grid.tightening.shape[1])
        row[br.component] = eps[br.component]
        changed += grid.add(s_star, row)
    return changed


def overestimates(brackets: list[Bracket], n_values: int) -> np.ndarray:
    """Per value component, the largest excess of an enclosure over a stretch where the
    samples kept the limit (0 where none): the restriction must grow by about that much
    for the enclosure to prove the row there."""
    out = np.zeros(n_values)
    for br in brackets:
        out[br.component] = max(out[br.component], br.over)
    return out


def tighten(problem: Problem, cert: Certificate, grid: Grid) -> int:
    """The ``tighten`` method: violation instants are added as they are, over-estimated
    intervals get their midpoint tightened by 1.5x the excess."""
    meta = problem.certificate_function[1]
    n = grid.tightening.shape[1]
    changed = 0
    for s, *_ in cert.violations:
        changed += grid.add(s, np.zeros(n))
    for a, b, r, excess in cert.overestimated:
        row = np.zeros(n)
        row[meta.component[r]] = excess * meta.scale[r] * (1.0 + TIGHTEN_SLACK)
        changed += grid.add(0.5 * (a + b), row)
    return changed


def worst_row(cert: Certificate) -> tuple[float, str, str]:
    """The certificate's largest excess over every row (pointwise and linear), its family
    and its component label (the family's name for the hull rows)."""
    best = (-np.inf, "", "")
    if len(cert.excess):
        r = int(np.argmax(cert.excess))
        best = (float(cert.excess[r]), cert.families[r], cert.components[r])
    for family, excess in cert.linear.items():
        if excess > best[0]:
            best = (float(excess), family, family)
    return best


def component_of(problem: Problem, comp: int) -> tuple[str, str, str]:
    """(family, label, unit) of pointwise value component ``comp``."""
    offset = 0
    for term in problem.pointwise:
        if comp < offset + len(term.components):
            return term.family, term.components[comp - offset], term.unit
        offset += len(term.components)
    raise IndexError(comp)


def row_unit(problem: Problem, family: str) -> str:
    """The unit of a certificate row's excess: the ZMP is certified as moments about the
    sole's bounds (N m) with a normal-force row (N); other rows are in their term's unit."""
    certified_as = {"zmp": "N m", "contact": "N"}
    if family in certified_as:
        return certified_as[family]
    return next((t.unit for t in problem.inequalities if t.family == family), "")
