"""Numeric evaluation of a motion: every inequality at given instants, margins per family.

A margin is ``min(upper - value, value - lower)`` (in the constraint's unit): positive means
satisfied with that much room, negative is a violation of that size.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from motionspec.sip.problem import Problem


@dataclass(frozen=True)
class Margins:
    """Worst margin per constraint family over a set of instants, and where it occurs."""

    worst: dict[str, float]
    where: dict[str, tuple[str, float]]  # family -> (component, s)
    violations: dict[str, int]  # family -> number of (instant, component) pairs violated
    samples: int
    units: dict[str, str]

    def as_dict(self) -> dict:
        return {
            family: {"worst_margin": self.worst[family], "component": self.where[family][0],
                     "s": self.where[family][1], "violations": self.violations[family],
                     "unit": self.units[family]}
            for family in self.worst
        } | {"samples": self.samples}


def state_values(problem: Problem, x: np.ndarray, s: np.ndarray) -> dict[str, np.ndarray]:
    """Per inequality term label, values (len(s) x components) at normalised instants.

    Every term is read the same way: its ``state_values`` at each instant (through the
    problem's compiled functions). A linear term without ``state_values`` is sampled as its
    rows ``A X`` instead (one column per row, constant in time; see :func:`bounds_of`).
    """
    x = np.asarray(x, dtype=float).ravel()
    return {label: v[0] for label, v in state_values_batch(problem, x[None, :], s).items()}


def state_values_batch(problem: Problem, xs: np.ndarray,
                       s: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`state_values` of several motions (rows of ``xs``) at the same instants, in one
    call of each function: per term label, values (motions x len(s) x components), each
    motion's exactly as :func:`state_values` gives them alone."""
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    s = np.asarray(s, dtype=float)
    n_m, n_s = len(xs), len(s)
    b = [problem.basis.basis_matrix(s, k) for k in range(3)] if n_s else []
    blocks = []
    for x in xs:
        # per motion, the same products as for one motion alone (identical floats)
        duration, p_free = problem.split(x)
        blocks.append(np.hstack([b[0] @ p_free.T, b[1] @ p_free.T, b[2] @ p_free.T,
                                 np.full((n_s, 1), duration)]) if n_s else None)
    columns = {"pointwise": problem.sampling_function, "linear": problem.linear_value_function}
    tables = {}
    for kind, fun in columns.items():
        if n_s and n_m:
            tables[kind] = map_call(fun, [[z] for z in blocks])
        else:
            tables[kind] = np.zeros((n_m, n_s, fun.size1_out(0)))
    offsets = {"pointwise": 0, "linear": 0}
    out: dict[str, np.ndarray] = {}
    for term in problem.inequalities:
        if term.linear and problem.linear_rows_only(term):
            rows = term.linear_rows()
            out[term.label] = np.stack([np.tile(rows.A @ x, (n_s, 1)) for x in xs])
            continue
        kind = "linear" if term.linear else "pointwise"
        n = len(term.components)
        out[term.label] = tables[kind][:, :, offsets[kind]:offsets[kind] + n]
        offsets[kind] += n
    return out


def map_call(fun: ca.Function, blocks: Sequence[Sequence[np.ndarray]]) -> np.ndarray:
    """``fun``'s first output, dense, at every instant of each block: (blocks x n x numel).

    A block holds one (n, numel) array per input of ``fun`` (row k: the k-th instant's
    input, inputs dense), ``n`` the same in every block. Evaluates one map over the ``n``
    instants, built once and run on each block through ``Function.buffer()`` on numpy
    memory, with the same values as ``fun.map(n)`` called on each block: the usual call
    converts the inputs to DMs and the output back, which costs more than the evaluation
    (on the HOAP-3 kick, 1.8 ms of 3 ms for 401 instants), and building a map costs ~1.3 us
    per instant, so one map of all the blocks' instants would cost more than these runs.
    The rows of a C-ordered (n, k) array are the columns CasADi reads, so nothing is copied;
    the other outputs are left unbound (not computed).
    """
    n = len(blocks[0][0]) if blocks else 0
    sparsity = fun.sparsity_out(0)
    out = np.zeros((len(blocks), n, sparsity.numel()))
    if out.size == 0:
        return out
    for i in range(fun.n_in()):
        if not fun.sparsity_in(i).is_dense():
            raise ValueError(f"{fun.name()}: input {i} is sparse; map_call needs dense inputs")
    dense = sparsity.is_dense()
    find = np.asarray(sparsity.find(), dtype=np.intp)
    res = np.empty((n, sparsity.nnz()))
    mapped = fun.map(n)
    # The buffer keeps no reference to its Function or arrays: all stay bound to names here.
    buffer, run = mapped.buffer()
    for block, target in zip(blocks, out, strict=True):
        args = [np.ascontiguousarray(arg, dtype=float) for arg in block]
        for i, arg in enumerate(args):
            if arg.shape != (n, fun.numel_in(i)):
                raise ValueError(f"{fun.name()}: input {i} has shape {arg.shape}, expected "
                                 f"({n}, {fun.numel_in(i)})")
            buffer.set_arg(i, memoryview(arg.ravel()))
        buffer.set_res(0, memoryview(target.ravel() if dense else res.ravel()))
        run()
        if not dense:
            target[:, find] = res
    return out


def bounds_of(problem: Problem, term) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """(component names, lower, upper) of the columns :func:`state_values` gives a term."""
    if term.linear and problem.linear_rows_only(term):
        rows = term.linear_rows()
        names = tuple(f"{term.components[c]} (row {r})" for r, c in enumerate(rows.component))
        return names, rows.lower, rows.upper
    return term.components, term.lower, term.upper


def margins(problem: Problem, x: np.ndarray, s: np.ndarray,
            pointwise_only: bool = False) -> Margins:
    """Worst margin of each family over the instants ``s`` (``pointwise_only``: leave out
    the linear terms, which their rows prove exactly)."""
    x = np.asarray(x, dtype=float).ravel()
    return margins_batch(problem, x[None, :], s, pointwise_only)[0]


def margins_batch(problem: Problem, xs: np.ndarray, s: np.ndarray,
                  pointwise_only: bool = False) -> list[Margins]:
    """:func:`margins` of each motion (row of ``xs``), all sampled in one call per
    function (:func:`state_values_batch`): the same margins as one by one."""
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    values = state_values_batch(problem, xs, s)
    s = np.asarray(s, dtype=float)
    terms = []
    for term in problem.inequalities:
        if pointwise_only and term.linear:
            continue
        names, lower, upper = bounds_of(problem, term)
        terms.append((term, names, lower, upper, term.active(s)[:, None]))
    out = []
    for k in range(len(xs)):
        worst: dict[str, float] = {}
        where: dict[str, tuple[str, float]] = {}
        count: dict[str, int] = {}
        units: dict[str, str] = {}
        for term, names, lower, upper, active in terms:
            v = values[term.label][k]
            m = np.minimum(upper - v, v - lower)
            m = np.where(active, m, np.inf)  # outside its window: free
            if not np.isfinite(m).any():
                continue
            i, c = np.unravel_index(int(np.argmin(m)), m.shape)
            fam = term.family
            units[fam] = term.unit
            if fam not in worst or m[i, c] < worst[fam]:
                worst[fam] = float(m[i, c])
                where[fam] = (names[c], float(s[i]))
            count[fam] = count.get(fam, 0) + int(np.sum(m < 0))
        out.append(Margins(worst, where, count, len(s), units))
    return out


def equality_residuals(problem: Problem, x: np.ndarray,
                       targets: dict[str, float] | None = None) -> list[dict]:
    """Residual of every equality component at the solution (m, m/s, ...)."""
    tg = problem.targets(targets)
    tg = tg.with_symbol(ca.DM(tg.values))
    out = []
    duration, p_free = problem.split(x)
    for eq in problem.equalities:
        q, qd, _ = problem.basis.evaluate(p_free, duration, np.array([eq.at]))
        res = np.asarray(ca.DM(eq.residual(q, qd, tg))).ravel()
        out.append({"name": eq.label, "at": eq.at, "components": list(eq.components),
                    "residual": res.tolist()})
    return out
