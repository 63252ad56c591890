"""Semi-infinite program -> finite NLP on a time grid.

The pointwise inequalities (torque, ZMP, ...) and the cost integrand are one SX function of
the state at an instant; it is ``map``-ped over the grid and the quadrature nodes, so the
NLP's graph holds the dynamics once however many instants there are, and its derivatives
(exact Hessian included) are derivatives of that one function.

The joint position/velocity limits enter as linear rows (B-spline convex hulls): exact for
all t, not just on the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from motionspec.constraints.base import State
from motionspec.sip.kernels import Kernels
from motionspec.sip.meta import CertificateMeta
from motionspec.sip.problem import Problem

QUADRATURE_PER_SPAN = 4
# IPOPT meets inequalities only to within its tolerances (and relaxes bounds by 1e-8), so the
# NLP's bounds sit this fraction of each limit's span inside the real ones: the solution then
# satisfies the real limits strictly.
SAFETY = 1e-6


@dataclass(frozen=True)
class Nlp:
    """``min f(X, p) s.t. lbg <= g(X, p) <= ubg, lbx <= X <= ubx``; ``p`` holds the targets.

    ``grad_f``, ``jac_g`` and ``hess_lag`` are the exact derivatives, assembled from the pointwise
    function's own Jacobian and Hessian (see :func:`build_nlp`). ``blocks`` describes g:
    (kind, term index, first row, number of rows).
    """

    x: ca.MX
    p: ca.MX
    f: ca.MX
    g: ca.MX
    grad_f: ca.Function
    jac_g: ca.Function
    hess_lag: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    samples: np.ndarray
    blocks: tuple[tuple[str, int, int, int], ...]

    def as_dict(self) -> dict[str, ca.MX]:
        return {"x": self.x, "p": self.p, "f": self.f, "g": self.g}


def pointwise_function(problem: Problem) -> ca.Function:
    """``z -> (values of every pointwise inequality, T * cost integrand)``.

    ``z = [q; dq/ds; d2q/ds2; T]`` is linear in the decision vector at any fixed instant, so
    the NLP's derivatives are this function's derivatives times constant matrices.
    """
    n = len(problem.joints)
    z = ca.SX.sym("z", 3 * n + 1)
    duration = z[3 * n]
    state = State(problem.dynamics, z[:n], z[n:2 * n] / duration,
                  z[2 * n:3 * n] / duration**2)
    values = [term.state_values(state) for term in problem.pointwise]
    integrand = sum((c.weight * c.integrand(state) for c in problem.costs), ca.SX(0))
    return ca.Function(
        "pointwise", [z],
        [ca.cse(ca.vertcat(*values)) if values else ca.SX(0, 1), ca.cse(duration * integrand)],
        ["z"], ["values", "cost"],
    )


def linear_value_function(problem) -> tuple[ca.Function, frozenset[int]]:
    """``z -> values`` of the linear terms that give ``state_values`` too, and which terms
    those are (by ``id``): what sampling reports for them."""
    n = len(problem.joints)
    z = ca.SX.sym("z", 3 * n + 1)
    duration = z[3 * n]
    state = State(problem.dynamics, z[:n], z[n:2 * n] / duration,
                  z[2 * n:3 * n] / duration**2)
    values, terms = [], set()
    for term in problem.linear:
        v = term.state_values(state)
        if v is not None:
            values.append(v)
            terms.add(id(term))
    fun = ca.Function("linear_values", [z],
                      [ca.vertcat(*values) if values else ca.SX(0, 1)], ["z"], ["values"])
    return fun, frozenset(terms)


def certificate_function(problem) -> tuple[ca.Function, CertificateMeta]:
    """``z -> g``: every pointwise term's certificate rows (``g <= 0`` proves the bounds)."""
    n = len(problem.joints)
    z = ca.SX.sym("z", 3 * n + 1)
    duration = z[3 * n]
    state = State(problem.dynamics, z[:n], z[n:2 * n] / duration,
                  z[2 * n:3 * n] / duration**2)
    g, labels, fams, comp, scale, windows, units = [], [], [], [], [], [], []
    offset = 0
    for term in problem.pointwise:
        rows = term.certificate_rows(state)
        g.append(rows.g)
        labels += rows.labels
        fams += list(rows.families or (term.family,) * len(rows.labels))
        comp += [offset + c for c in rows.component]
        scale += rows.scale
        windows += [term.window] * len(rows.labels)
        units += list(rows.units or (term.unit,) * len(rows.labels))
        offset += len(term.components)
    fun = ca.Function("certificate", [z], [ca.cse(ca.vertcat(*g)) if g else ca.SX(0, 1)],
                      ["z"], ["g"])
    return fun, CertificateMeta(tuple(labels), tuple(fams), tuple(comp), tuple(scale),
                                tuple(windows), tuple(units))


def lift_matrix(problem: Problem, s: float) -> np.ndarray:
    """Constant ``D`` with ``z(s) = D @ X``, ``z = [q; dq/ds; d2q/ds2; T]``."""
    basis, n = problem.basis, len(problem.joints)
    d = np.zeros((3 * n + 1, problem.n_x))
    for k in range(3):
        row = basis.basis_matrix(np.array([s]), k)[0]
        for j in range(n):
            d[k * n + j, 1 + j * basis.n_free: 1 + (j + 1) * basis.n_free] = row
    d[3 * n, 0] = 1.0
    return d


def trajectory(problem: Problem, x: ca.MX, s: np.ndarray) -> tuple[ca.MX, ca.MX, ca.MX]:
    """Symbolic ``(q, qd, qdd)``, each (n_joints x len(s)), at normalised instants ``s``."""
    basis = problem.basis
    duration = x[0]
    coef = ca.reshape(x[1:], basis.n_free, len(problem.joints))  # column j: joint j
    b0, b1, b2 = (ca.DM(basis.basis_matrix(s, k)) for k in range(3))
    q = ca.mtimes(b0, coef).T
    qd = ca.mtimes(b1, coef).T / duration
    qdd = ca.mtimes(b2, coef).T / duration**2
    return q, qd, qdd


def build_nlp(problem: Problem, samples: np.ndarray, kernels: Kernels,
              tightening: np.ndarray | None = None) -> Nlp:
    """The grid NLP: pointwise inequalities at ``samples`` (normalised instants).

    ``tightening`` (len(samples) x n_components, >= 0) shrinks each pointwise bound at each
    sample by that amount; the certified planner uses it where enclosures over-estimate.

    Derivatives: IPOPT needs the exact Hessian (a limited-memory one does not converge on
    these problems), and CasADi's automatic one pushes every direction of X through the
    dynamics at every instant. Since ``z_k = D_k X`` is linear, the Hessian is instead
    ``sum_k D_k' H(z_k) D_k`` with ``H`` the per-instant Hessian (37 x 37), built once
    symbolically; the Jacobian likewise.
    """
    samples = np.asarray(samples, dtype=float)
    x = ca.MX.sym("X", problem.n_x)
    p = ca.MX.sym("p", len(problem.targets().names))
    targets = problem.targets().with_symbol(p)
    lam_f = ca.MX.sym("lam_f")
    point, point_jac, point_hess = kernels.value, kernels.jac, kernels.hess

    nodes, weights = problem.basis.quadrature(QUADRATURE_PER_SPAN)
    n_grid, n_quad = len(samples), len(nodes)
    lifts = [lift_matrix(problem, s) for s in np.concatenate([samples, nodes])]
    d_grid = _sparse(np.vstack(lifts[:n_grid])) if n_grid else None
    d_quad = _sparse(np.vstack(lifts[n_grid:]))
    nz = point.size1_in(0)
    z_quad = ca.reshape(ca.mtimes(d_quad, x), nz, n_quad)
    _, cost_q = point.map(n_quad)(z_quad)
    cost = ca.mtimes(cost_q, ca.DM(weights))

    g, lbg, ubg, blocks = [], [], [], []
    row = 0

    def add(kind: str, index: int, expr, lo, hi) -> None:
        nonlocal row
        n = expr.numel()
        g.append(ca.vec(expr))
        lbg.append(np.broadcast_to(lo, (n,)).astype(float))
        ubg.append(np.broadcast_to(hi, (n,)).astype(float))
        blocks.append((kind, index, row, n))
        row += n

    for k, eq in enumerate(problem.equalities):
        qa, qda, _ = trajectory(problem, x, np.array([eq.at]))
        add("equality", k, eq.residual(qa, qda, targets), 0.0, 0.0)
    n_eq = row
    for k, term in enumerate(problem.inequalities):
        if term.linear:
            rows = term.linear_rows(SAFETY + term.reserve)
            add("linear", k, ca.mtimes(_sparse(rows.A), x), rows.lower, rows.upper)
    n_smooth = row
    n_comp = point.size1_out(0)
    if n_comp and n_grid:
        bounds = [t.planning_bounds(SAFETY) for t in problem.pointwise]
        lower = np.concatenate([lo for lo, _ in bounds])
        upper = np.concatenate([hi for _, hi in bounds])
        shrink = np.zeros((n_grid, n_comp)) if tightening is None else tightening
        z_grid = ca.reshape(ca.mtimes(d_grid, x), nz, n_grid)
        values, _ = point.map(n_grid)(z_grid)
        # Column-major vec: sample after sample, each with all components. A component
        # outside its window at a sample is left free there.
        active = problem.active_components(samples)
        lbg_grid = np.where(active, lower + shrink, -np.inf)
        ubg_grid = np.where(active, upper - shrink, np.inf)
        add("pointwise", -1, values, lbg_grid.ravel(), ubg_grid.ravel())
    g_all = ca.vertcat(*g)
    lam_g = ca.MX.sym("lam_g", row)

    # Exact first and second derivatives, block by block.
    # Slicing g_all would make CasADi differentiate through the pointwise block too.
    smooth = ca.vertcat(*g[:len(problem.equalities) + len(problem.linear)])
    jac_blocks = [ca.jacobian(smooth, x)]
    lag_smooth = ca.dot(lam_g[:n_eq], ca.vertcat(*g[:len(problem.equalities)])) if n_eq \
        else ca.MX(0)
    hess = ca.hessian(lag_smooth, x)[0]
    hess_q = point_hess.map(n_quad)(z_quad, ca.MX.zeros(n_comp, n_quad), lam_f * weights.T)
    hess = hess + _sandwich(lifts[n_grid:], hess_q, nz)
    if n_comp and n_grid:
        jac_k = point_jac.map(n_grid)(z_grid)
        jac_blocks.append(ca.vertcat(*[
            ca.mtimes(jac_k[:, k * nz:(k + 1) * nz], _sparse(lifts[k])) for k in range(n_grid)
        ]))
        lam_grid = ca.reshape(lam_g[n_smooth:], n_comp, n_grid)
        hess_k = point_hess.map(n_grid)(z_grid, lam_grid, ca.MX.zeros(1, n_grid))
        hess = hess + _sandwich(lifts[:n_grid], hess_k, nz)
    grad_q = kernels.grad.map(n_quad)(z_quad)
    grad = ca.mtimes(d_quad.T, ca.vec(ca.mtimes(grad_q, ca.diag(ca.DM(weights)))))
    grad_f = ca.Function("grad_f", [x, p], [cost, grad])
    jac_g = ca.Function("jac_g", [x, p], [g_all, ca.vertcat(*jac_blocks)])
    hess_lag = ca.Function("hess_lag", [x, p, lam_f, lam_g], [ca.triu(hess)])

    dur = problem.task.duration
    lbx = np.full(problem.n_x, -np.inf)
    ubx = np.full(problem.n_x, np.inf)
    pad = SAFETY * (dur.max - dur.min)  # IPOPT relaxes bounds too: stay strictly inside
    lbx[0], ubx[0] = dur.min + pad, dur.max - pad
    for i, value in problem.fixed_entries().items():
        lbx[i] = ubx[i] = value  # IPOPT takes a fixed variable out of the problem: exact
    return Nlp(x, p, cost, g_all, grad_f, jac_g, hess_lag, np.concatenate(lbg), np.concatenate(ubg),
               lbx, ubx, samples, tuple(blocks))


def _sparse(matrix: np.ndarray) -> ca.DM:
    """A constant matrix with its structural zeros dropped, so products skip them."""
    out = ca.DM(matrix)
    return ca.sparsify(out)


def _sandwich(lifts: list[np.ndarray], stacked: ca.MX, nz: int) -> ca.MX:
    """``sum_k D_k' H_k D_k`` from ``stacked = [H_0, H_1, ...]`` (nz x nz*K)."""
    d = _sparse(np.vstack(lifts))
    blocks = ca.diagcat(*[stacked[:, k * nz:(k + 1) * nz] for k in range(len(lifts))])
    return ca.mtimes(ca.mtimes(d.T, blocks), d)
