"""The interval engine on the real HOAP-3 graphs: torques, ground wrench, ZMP of random states.

Random boxes of (q, qd, qdd) around random states; every sampled point's float value (CasADi)
must lie in the enclosure, and the enclosure of a narrow box must shrink around the point
value (no gratuitous width). Widths of small sub-graphs are compared with mpmath.iv.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import mpmath
import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionspec.dynamics import Dynamics
from motionspec.interval import IntervalFunction

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "hoap3" / "hoap3.urdf"
LEGS = ["WAIST_R_LR_joint", "R_LR_R_LAA_joint", "R_LAA_R_LFE_joint", "R_LFE_R_KN_joint",
        "R_KN_R_AFE_joint", "R_AFE_R_AAA_joint", "WAIST_L_LR_joint", "L_LR_L_LAA_joint",
        "L_LAA_L_LFE_joint", "L_LFE_L_KN_joint", "L_KN_L_AFE_joint", "L_AFE_L_AAA_joint"]
CHECKED = {"points": 0}


@pytest.fixture(scope="module")
def graphs():
    model = pin.buildModelFromUrdf(str(URDF))
    lock = [model.getJointId(n) for n in model.names[1:] if n not in LEGS]
    reduced = pin.buildReducedModel(model, lock, pin.neutral(model))
    dyn = Dynamics.build(reduced, "R_SOLE", LEGS)
    q, qd, qdd = (ca.SX.sym(n, 12) for n in ("q", "qd", "qdd"))
    tau, wrench, zmp = dyn.inverse(q, qd, qdd)
    fun = ca.Function("f", [ca.vertcat(q, qd, qdd)], [ca.cse(ca.vertcat(tau, wrench, zmp))])
    return fun, IntervalFunction(fun)


@settings(max_examples=30, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), radius=st.floats(1e-6, 0.05))
def test_random_state_boxes_contain_every_sample(graphs, seed, radius):
    fun, ifun = graphs
    rng = np.random.default_rng(seed)
    centre = np.concatenate([rng.uniform(-1, 1, 12), rng.uniform(-3, 3, 12),
                             rng.uniform(-20, 20, 12)])
    scale = np.concatenate([np.ones(12), 3 * np.ones(12), 20 * np.ones(12)])
    lo, hi = centre - radius * scale, centre + radius * scale
    (out_lo,), (out_hi,) = ifun([lo[None, :]], [hi[None, :]])
    points = lo + rng.uniform(size=(200, 36)) * (hi - lo)
    points[:2] = lo, hi
    values = np.asarray(fun.map(len(points))(points.T)).T
    finite = np.isfinite(out_lo[0]) & np.isfinite(out_hi[0])
    assert np.all(values >= out_lo[0]) and np.all(values <= out_hi[0])
    CHECKED["points"] += values.size
    # The ZMP encloses badly only when the normal force's enclosure reaches 0.
    assert finite[:18].all()


def test_narrow_boxes_shrink_to_the_point(graphs):
    fun, ifun = graphs
    rng = np.random.default_rng(1)
    centre = np.concatenate([rng.uniform(-1, 1, 12), rng.uniform(-3, 3, 12),
                             rng.uniform(-20, 20, 12)])
    value = np.asarray(fun(centre)).ravel()
    (lo,), (hi,) = ifun([centre[None, :]], [centre[None, :]])
    # A point box is only widened by outward rounding: a few ulps per instruction.
    assert np.all(hi[0] - lo[0] <= 1e-9 * (1 + np.abs(value)))
    assert np.all((lo[0] <= value) & (value <= hi[0]))


def _iv_eval(fun: ca.Function, lo: np.ndarray, hi: np.ndarray) -> list:
    """Natural interval extension of an SX function's tape with mpmath.iv (the oracle)."""
    iv = mpmath.iv
    work: dict[int, object] = {}
    out = [None] * fun.nnz_out(0)
    ops = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b,
           ca.OP_MUL: lambda a, b: a * b, ca.OP_DIV: lambda a, b: a / b,
           ca.OP_NEG: lambda a: -a, ca.OP_SQ: lambda a: a**2, ca.OP_TWICE: lambda a: 2 * a,
           ca.OP_SIN: iv.sin, ca.OP_COS: iv.cos}
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        o = fun.instruction_output(k)
        i = fun.instruction_input(k)
        if op == ca.OP_CONST:
            c = fun.instruction_constant(k)
            work[o[0]] = iv.mpf([c, c])
        elif op == ca.OP_INPUT:
            work[o[0]] = iv.mpf([lo[i[1]], hi[i[1]]])
        elif op == ca.OP_OUTPUT:
            out[o[1]] = work[i[0]]
        else:
            args = [work[a] for a in i if a >= 0][: (1 if op in (ca.OP_NEG, ca.OP_SQ,
                                                                   ca.OP_TWICE, ca.OP_SIN,
                                                                   ca.OP_COS) else 2)]
            work[o[0]] = ops[op](*args)
    return out


def test_widths_agree_with_mpmath_iv(graphs):
    """Torques of the support leg's first joints over a small box: same natural extension."""
    fun, _ = graphs
    sub = ca.Function("sub", [fun.sx_in(0)], [fun(fun.sx_in(0))[:3]])
    isub = IntervalFunction(sub)
    rng = np.random.default_rng(5)
    mpmath.iv.prec = 80
    for _ in range(2):
        centre = np.concatenate([rng.uniform(-1, 1, 12), rng.uniform(-3, 3, 12),
                                 rng.uniform(-20, 20, 12)])
        lo, hi = centre - 1e-3, centre + 1e-3
        (e_lo,), (e_hi,) = isub([lo[None, :]], [hi[None, :]])
        oracle = _iv_eval(sub, lo, hi)
        for c, ref in enumerate(oracle):
            a, b = float(ref.a), float(ref.b)
            # Sound against the oracle, and no wider than it beyond rounding slack.
            assert e_lo[0, c] <= a and b <= e_hi[0, c]
            assert (e_hi[0, c] - e_lo[0, c]) <= (b - a) * (1 + 1e-6) + 1e-12


def test_report_points():
    print(f"HOAP-3 graph enclosures: {CHECKED['points']} sampled values checked")
    assert CHECKED["points"] > 0
