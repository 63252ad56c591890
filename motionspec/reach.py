"""What a certified box can reach: the task outputs (contact point, ...) of its motions.

The seed's figure 11 maps the contact couples (x, h) a re-plan inside the box can reach.
Two sets are reported, and kept apart because they differ a lot for the kick:

- the **image** of the box: the outputs (e.g. ``ball.x``, ``ball.height``: the foot's x and
  z at contact) of every motion of the box, whatever the task's other equalities;
- the **re-plannable** set: the outputs of the motions of the box that also keep the other
  equalities (the foot's speed at contact, ...), i.e. the targets ``motionspec replan`` can
  reach. It is a subset of the image.

For each, three views:

(a) samples: the image from uniform random motions of the box plus its corners; the
    re-plannable set from random motions projected onto the other equalities;
(b) a guaranteed OUTER enclosure: the box is cut into 2^k sub-boxes (bisecting the sides
    that move the outputs most) and each sub-box's outputs are enclosed by interval
    arithmetic (:class:`motionspec.interval.IntervalFunction`: the natural extension
    intersected with the mean-value form ``f(m) + J([box]) ([box] - m)``); a sub-box whose
    other equalities provably cannot vanish holds no re-plannable motion and is dropped
    from the re-plannable enclosure;
(c) at a level of the second output (``ball.height = 3 cm``) the range of the first: the
    smallest and largest value found by NLPs (each end is a witness motion, checked), the
    range among the samples near that level, and the guaranteed outer range from (b).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from motionspec.errors import SpecError
from motionspec.interval import IntervalFunction
from motionspec.replan import (
    RESIDUAL_TOL,
    Replanner,
    residual_graph,
    sample_reachable,
)
from motionspec.sip.ipopt import box_ipopt_solver
from motionspec.spec.units import si_unit

MAX_CORNERS = 4096  # 2^12: past 12 moving parameters, a random subset of the corners


@dataclass
class Enclosure:
    """Outer enclosures of the outputs over sub-boxes of the box (X units)."""

    box_lower: np.ndarray  # (k, m) sub-boxes of the moving parameters
    box_upper: np.ndarray
    lower: np.ndarray  # (k, n_outputs) enclosure of the outputs over each sub-box
    upper: np.ndarray
    replannable: np.ndarray  # (k,) False: the other equalities provably fail in the sub-box
    seconds: float = 0.0

    def hull(self, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """The smallest box holding the enclosures of the sub-boxes in ``mask``."""
        mask = np.ones(len(self.lower), dtype=bool) if mask is None else mask
        if not mask.any():
            return None
        return self.lower[mask].min(axis=0), self.upper[mask].max(axis=0)

    def contains(self, points: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
        """Per point: inside the hull (or, given the motions ``x`` of the points' moving
        parameters, inside the enclosure of a sub-box that holds the motion)."""
        points = np.atleast_2d(points)
        if x is None:
            lo, hi = self.hull()
            return np.all((points >= lo) & (points <= hi), axis=1)
        out = np.zeros(len(points), dtype=bool)
        for k, (pt, xm) in enumerate(zip(points, np.atleast_2d(x), strict=True)):
            holds = np.all((xm >= self.box_lower) & (xm <= self.box_upper), axis=1)
            inside = np.all((pt >= self.lower) & (pt <= self.upper), axis=1)
            out[k] = bool(np.any(holds & inside))
        return out


@dataclass
class Range:
    """Range of the first output at a level of the second (SI); None where nothing."""

    nlp: tuple[float, float] | None  # ends found by NLPs (witness motions checked)
    samples: tuple[float, float] | None  # among samples within ``band`` of the level
    n_samples: int
    band: float
    outer: tuple[float, float] | None  # guaranteed: no motion of the box lies outside

    def as_dict(self) -> dict[str, Any]:
        return {"nlp": _pair(self.nlp), "samples": _pair(self.samples),
                "samples_in_band": self.n_samples, "band": self.band,
                "outer": _pair(self.outer)}


@dataclass
class ReachResult:
    """What :func:`reach` found; ``as_dict`` is the reach.json document."""

    outputs: tuple[str, ...]
    units: tuple[str, ...]
    held: tuple[str, ...]  # the other equality components the re-plannable set keeps
    level: float | None
    image_samples: np.ndarray  # (n, n_outputs)
    image_x: np.ndarray  # (n, m) the sampled motions' moving parameters
    replan_samples: np.ndarray  # (n2, n_outputs)
    replan_x: np.ndarray
    enclosure: Enclosure
    image_range: Range | None
    replan_range: Range | None
    times: dict[str, float] = field(default_factory=dict)

    def as_dict(self, box_file: str = "") -> dict[str, Any]:
        enc = self.enclosure
        hull = enc.hull()
        hull_r = enc.hull(enc.replannable)
        return {
            "format": "motionspec.reach/1",
            "box_file": box_file,
            "outputs": list(self.outputs),
            "units": list(self.units),
            "level": None if self.level is None else {"output": self.outputs[-1],
                                                       "value": self.level},
            "held": list(self.held),
            "image": {
                "samples": self.image_samples.tolist(),
                "enclosure_hull": _hull(hull),
                "range_at_level": None if self.image_range is None
                else self.image_range.as_dict(),
            },
            "replannable": {
                "samples": self.replan_samples.tolist(),
                "enclosure_hull": _hull(hull_r),
                "range_at_level": None if self.replan_range is None
                else self.replan_range.as_dict(),
            },
            "sub_boxes": {
                "count": len(enc.lower),
                "parameters_lower": enc.box_lower.tolist(),
                "parameters_upper": enc.box_upper.tolist(),
                "outputs_lower": enc.lower.tolist(),
                "outputs_upper": enc.upper.tolist(),
                "replannable": enc.replannable.tolist(),
            },
            "times": {k: round(v, 4) for k, v in self.times.items()},
        }


def _pair(p: tuple[float, float] | None) -> list[float] | None:
    return None if p is None else [float(p[0]), float(p[1])]


def _hull(h: tuple[np.ndarray, np.ndarray] | None) -> dict[str, list[float]] | None:
    return None if h is None else {"lower": h[0].tolist(), "upper": h[1].tolist()}


class _Enclosing:
    """Interval enclosures of an SX vector function of the moving parameters (X units):
    natural extension intersected with the mean-value form."""

    def __init__(self, y: ca.SX, expr: ca.SX, name: str) -> None:
        self.natural = IntervalFunction(ca.Function(f"{name}_nat", [y], [ca.cse(expr)]))
        mid, xi, v = (ca.SX.sym(s, y.numel()) for s in ("m", "xi", "v"))
        # f(v) = f(m) + J(xi_i) (v - m) for some xi_i of the box (mean value theorem, per
        # output): with xi and v separate inputs their intervals are independent, which is
        # exactly what the theorem needs.
        jac = ca.substitute(ca.jacobian(expr, y), y, xi)
        mv = ca.substitute(expr, y, mid) + ca.mtimes(jac, v - mid)
        self.mean_value = IntervalFunction(ca.Function(f"{name}_mv", [mid, xi, v],
                                                       [ca.cse(mv)]))

    def __call__(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        (n_lo,), (n_hi,) = self.natural([lo], [hi])
        mid = 0.5 * (lo + hi)
        (m_lo,), (m_hi,) = self.mean_value([mid, lo, lo], [mid, hi, hi])
        return np.maximum(n_lo, m_lo), np.minimum(n_hi, m_hi)


def _split(lower: np.ndarray, upper: np.ndarray, weight: np.ndarray,
           rounds: int) -> tuple[np.ndarray, np.ndarray]:
    """2^rounds sub-boxes: each round halves every box along its side of largest
    ``width * weight`` (the outputs' sensitivity), so the outputs shrink evenly."""
    lo, hi = lower[None, :].copy(), upper[None, :].copy()
    for _ in range(rounds):
        score = (hi - lo) * weight
        side = np.argmax(score, axis=1)
        rows = np.arange(len(lo))
        mid = 0.5 * (lo[rows, side] + hi[rows, side])
        left_hi, right_lo = hi.copy(), lo.copy()
        left_hi[rows, side] = mid
        right_lo[rows, side] = mid
        lo, hi = np.vstack([lo, right_lo]), np.vstack([left_hi, hi])
    return lo, hi


def reach(replanner: Replanner, outputs: Sequence[str], level: float | None = None,
          samples: int = 2000, replan_samples: int = 500, splits: int = 12,
          band: float | None = None, seed: int = 0) -> ReachResult:
    """The outputs the box reaches (see the module docstring).

    ``outputs``: target names (their equality components' values are the outputs); with
    two or more, ``level`` fixes the last one (default: its task value) for the range of the
    first. ``band``: half-width of the level band for the sampled range (default: 2% of the
    last output's spread over the re-plannable samples, or of its enclosure).
    """
    times: dict[str, float] = {}
    outputs = tuple(outputs)
    if not outputs:
        raise SpecError("--outputs", "no output named", "e.g. --outputs ball.x,ball.height")
    if len(set(outputs)) != len(outputs):
        raise SpecError("--outputs", "an output is named twice", "name each once")
    kinds = replanner.problem.task.target_kinds
    units = tuple(si_unit(kinds.get(n)) for n in outputs)
    if level is None and len(outputs) > 1:
        level = replanner.default_targets[outputs[-1]]
    rng = np.random.default_rng(seed)

    # Outputs and the other equalities as SX of the moving parameters in X units.
    start = time.perf_counter()
    rows = replanner.output_rows(outputs)
    y, p, h, _ = residual_graph(replanner.problem, replanner.x_star, replanner.index,
                                keep=replanner.keep)
    names = replanner.target_names
    out = ca.vertcat(*[h[r] + p[names.index(n)] for r, n in zip(rows, outputs, strict=True)])
    out = ca.substitute(out, p, ca.DM.zeros(p.numel()))
    set_by_outputs = {r for r, c in enumerate(replanner.components) if c.entry in outputs}
    other = [int(r) for r in replanner.moving_rows if int(r) not in set_by_outputs]
    h_other = ca.substitute(h, p, ca.DM(replanner.target_vector()))[other] if other \
        else ca.SX(0, 1)
    out_fun = ca.Function("outputs", [y], [out])
    times["build"] = time.perf_counter() - start

    # (a) image samples: uniform motions of the box and its corners.
    start = time.perf_counter()
    m = len(replanner.index)
    lo_x, hi_x = replanner.lower, replanner.upper
    draws = rng.uniform(lo_x, hi_x, size=(samples, m))
    n_corners = 2 ** m
    if n_corners <= MAX_CORNERS:
        bits = np.array(list(itertools.product((0, 1), repeat=m)), dtype=bool)
    else:
        bits = rng.integers(0, 2, size=(MAX_CORNERS, m)).astype(bool)
    corners = np.where(bits, hi_x, lo_x)
    image_x = np.vstack([draws, corners, replanner.x_star[replanner.index]])
    image = np.asarray(out_fun.map(len(image_x))(image_x.T)).T
    times["image_samples"] = time.perf_counter() - start

    # Re-plannable samples: random motions projected onto the other equalities.
    start = time.perf_counter()
    sampled = sample_reachable(replanner, replan_samples, seed=seed, names=outputs)
    replan_x = sampled.x[:, replanner.index] if len(sampled.x) else np.zeros((0, m))
    replan = np.array([[t[n] for n in outputs] for t in sampled.targets]).reshape(-1,
                                                                                   len(outputs))
    times["replan_samples"] = time.perf_counter() - start

    # (b) outer enclosure over 2^splits sub-boxes.
    start = time.perf_counter()
    jac = np.abs(np.asarray(ca.Function("j", [y], [ca.jacobian(out, y)])(
        replanner.x_star[replanner.index])))
    width = hi_x - lo_x
    spread = (jac * width).sum(axis=1, keepdims=True)
    weight = (jac / np.where(spread > 0, spread, 1.0)).sum(axis=0) + 1e-300
    b_lo, b_hi = _split(lo_x, hi_x, weight, splits)
    e_lo, e_hi = _Enclosing(y, out, "outputs")(b_lo, b_hi)
    possible = np.ones(len(b_lo), dtype=bool)
    if other:
        g_lo, g_hi = _Enclosing(y, h_other, "other")(b_lo, b_hi)
        possible = np.all((g_lo <= 0.0) & (g_hi >= 0.0), axis=1)
    enclosure = Enclosure(b_lo, b_hi, e_lo, e_hi, possible, time.perf_counter() - start)
    times["enclosure"] = enclosure.seconds

    # (c) the first output's range at the level of the last one.
    image_range = replan_range = None
    if level is not None:
        start = time.perf_counter()
        at_level = (e_lo[:, -1] <= level) & (e_hi[:, -1] >= level)
        image_range = Range(
            _extremes(replanner, out, y, h_other, level, image_x, image, False),
            *_sample_range(image, level, band), _outer(e_lo, e_hi, at_level))
        replan_range = Range(
            _extremes(replanner, out, y, h_other, level, replan_x, replan, True, outputs),
            *_sample_range(replan, level, band), _outer(e_lo, e_hi, at_level & possible))
        times["ranges"] = time.perf_counter() - start
    # By equality name and axis: a frame's name alone repeats for each instant it is held at.
    comps = [replanner.components[r] for r in other]
    held = tuple(f"{c.equality}.{c.name.rsplit('.', 1)[-1]}" for c in comps)
    return ReachResult(outputs, units, held, level, image, image_x, replan, replan_x,
                       enclosure, image_range, replan_range, times)


def _sample_range(values: np.ndarray, level: float, band: float | None
                  ) -> tuple[tuple[float, float] | None, int, float]:
    """Range of the first output among the samples within ``band`` of the level."""
    if band is None:
        band = 0.02 * float(np.ptp(values[:, -1])) if len(values) else 0.0
    near = values[np.abs(values[:, -1] - level) <= band] if len(values) else values
    if not len(near):
        return None, 0, band
    return (float(near[:, 0].min()), float(near[:, 0].max())), len(near), band


def _outer(lo: np.ndarray, hi: np.ndarray, mask: np.ndarray) -> tuple[float, float] | None:
    if not mask.any():
        return None
    return float(lo[mask, 0].min()), float(hi[mask, 0].max())


def _extremes(replanner: Replanner, out: ca.SX, y: ca.SX, h_other: ca.SX, level: float,
              x_samples: np.ndarray, values: np.ndarray, keep_other: bool,
              outputs: Sequence[str] = (), starts: int = 3) -> tuple[float, float] | None:
    """min and max of the first output s.t. last output = level (and the other equalities
    when ``keep_other``), over the box, by IPOPT from X* and from the samples nearest the
    level with the smallest / largest first output. Every end is checked at its motion."""
    g = out[-1] - level
    if keep_other and h_other.numel():
        g = ca.vertcat(g, h_other)
    # IPOPT in scaled units, as the re-planner: the box's sides differ 500-fold.
    u = ca.SX.sym("u", y.numel())
    y_of_u = ca.DM(replanner.x_star[replanner.index]) + ca.DM(replanner.weights) * u
    lbx, ubx = replanner.u_lower, replanner.u_upper
    found: list[float | None] = []
    for sense in (1.0, -1.0):
        f = ca.substitute(sense * out[0], y, y_of_u)
        gu = ca.substitute(g, y, y_of_u)
        solver = box_ipopt_solver("extreme", {"x": u, "f": f, "g": gu})
        guesses = [np.zeros(len(lbx))]
        if len(values):
            order = np.argsort(np.abs(values[:, -1] - level))[:50]
            order = order[np.argsort(sense * values[order, 0])][:starts]
            guesses += [replanner.to_u(_full(replanner, x_samples[k])) for k in order]
        best = None
        for u0 in guesses:
            sol = solver(x0=u0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
            x, inside = replanner._finish(np.clip(np.asarray(sol["x"]).ravel(), lbx, ubx))
            if not inside:
                continue
            vals = np.asarray(ca.Function("o", [y], [out])(x[replanner.index])).ravel()
            if abs(vals[-1] - level) > RESIDUAL_TOL:
                continue
            if keep_other:
                targets = dict(zip(outputs, vals.tolist(), strict=True))
                if np.max(np.abs(replanner.residuals(x, targets))) > RESIDUAL_TOL:
                    continue
            if best is None or sense * vals[0] < sense * best:
                best = float(vals[0])
        found.append(best)
    if found[0] is None or found[1] is None:
        return None
    return found[0], found[1]


def _full(replanner: Replanner, moving: np.ndarray) -> np.ndarray:
    x = replanner.x_star.copy()
    x[replanner.index] = moving
    return x



