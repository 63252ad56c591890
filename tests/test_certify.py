"""Certificates of the kick: enclosures contain every sampled value; certify and verify agree.

Soundness is checked against dense float sampling of the same motion (the B-spline and the
re-rooted dynamics, whose torques are tested against pinocchio in test_dynamics.py).
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from conftest import URDF, certificate_rows, task_copy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motionspec.backends.grid import GridBackend
from motionspec.backends.interval import IntervalBackend
from motionspec.backends.taylor import TaylorBackend
from motionspec.certification import certify
from motionspec.evaluate import state_values
from motionspec.verification import verify

CHECKED = {"points": 0}
FIXTURE_OK = [HealthCheck.function_scoped_fixture]


@pytest.fixture(scope="module")
def setup(kick_plan):
    problem = kick_plan.result.problem
    x = np.asarray(kick_plan.doc["decision"]["x"])
    return problem, x, {"interval": IntervalBackend(problem), "taylor": TaylorBackend(problem)}


def _pointwise(problem, x, s):
    values = state_values(problem, x, s)
    return np.hstack([values[t.label] for t in problem.pointwise])


def test_kick_plan_is_certified(kick_plan):
    doc = kick_plan.doc
    assert doc["certified"] is True
    cert = doc["certificate"]
    assert cert["backend"] == "taylor"
    assert all(v <= 0 for v in cert["families"].values())
    assert {"position", "velocity", "torque", "zmp"} <= set(cert["families"])
    # The partition covers [0, 1] without gaps and never straddles a knot.
    leaves = np.array(cert["partition"])
    assert leaves[0, 0] == 0.0 and leaves[-1, 1] == 1.0
    np.testing.assert_array_equal(leaves[1:, 0], leaves[:-1, 1])
    knots = np.unique(doc["trajectory"]["knots"])
    for a, b in leaves:
        assert not np.any((knots > a) & (knots < b))


def test_verify_agrees_and_dense_sampling_finds_no_violation(kick_plan):
    check = verify(kick_plan.path, "taylor", samples=100_000)
    cert, dense = check.certificate, check.dense
    assert check.certified and not check.limits
    assert dense.samples == 100_000
    assert all(n == 0 for n in dense.violations.values()), dense.violations
    assert all(m > 0 for m in dense.worst.values()), dense.worst
    # The certified upper bound can only be above the sampled worst value (same units:
    # the ZMP is certified as moments, reported by sampling in metres).
    bounds = cert.by_family()
    for family in ("position", "velocity", "torque"):
        assert bounds[family] >= -dense.worst[family] - 1e-12
    assert bounds["contact"] >= -(dense.worst["contact"]) - 1e-9


@settings(max_examples=25, deadline=None, suppress_health_check=FIXTURE_OK)
@given(span=st.integers(0, 3), a=st.floats(0, 1), width=st.floats(1e-4, 1.0),
       scale=st.floats(0, 0.05), seed=st.integers(0, 2**31 - 1),
       backend=st.sampled_from(["interval", "taylor"]))
def test_point_enclosures_contain_samples(setup, span, a, width, scale, seed, backend):
    problem, x0, backends = setup
    rng = np.random.default_rng(seed)
    x = x0 + scale * rng.standard_normal(len(x0)) * np.r_[0.0, np.ones(len(x0) - 1)]
    lo, hi = problem.basis.spans[span]
    s_lo = lo + a * (hi - lo) * (1 - width)
    s_hi = min(hi, s_lo + width * (hi - lo))
    enc = backends[backend].enclose(x, x, np.array([[s_lo, s_hi]]))
    s = np.concatenate([[s_lo, s_hi], rng.uniform(s_lo, s_hi, 60)])
    values = certificate_rows(problem, x, s)
    CHECKED["points"] += values.size
    assert np.all(values >= enc.lower[0]), (values.min(axis=0) - enc.lower[0]).min()
    assert np.all(values <= enc.upper[0]), (enc.upper[0] - values.max(axis=0)).min()


@settings(max_examples=10, deadline=None, suppress_health_check=FIXTURE_OK)
@given(span=st.integers(0, 3), a=st.floats(0, 0.9), radius=st.floats(1e-4, 2e-2),
       seed=st.integers(0, 2**31 - 1))
def test_box_enclosures_contain_samples(setup, span, a, radius, seed):
    """Taylor over (time interval) x (box of 6 coefficients): every motion in the box."""
    problem, x0, backends = setup
    rng = np.random.default_rng(seed)
    # Three sets of six moving entries, drawn once: each set costs its own Hessian tape (the
    # second-order form in X), so the examples vary the box and the interval more than the set.
    sets = np.random.default_rng(7).permuted(np.tile(np.arange(1, len(x0)), (3, 1)), axis=1)
    moving = sets[seed % 3, :6]
    x_lo, x_hi = x0.copy(), x0.copy()
    x_lo[moving] -= radius
    x_hi[moving] += radius
    lo, hi = problem.basis.spans[span]
    s_lo = lo + a * (hi - lo)
    s_hi = min(hi, s_lo + 0.05 * (hi - lo))
    enc = backends["taylor"].enclose(x_lo, x_hi, np.array([[s_lo, s_hi]]))
    for _ in range(8):
        x = x0.copy()
        x[moving] = rng.uniform(x_lo[moving], x_hi[moving])
        s = rng.uniform(s_lo, s_hi, 12)
        values = certificate_rows(problem, x, s)
        CHECKED["points"] += values.size
        assert np.all(values >= enc.lower[0]) and np.all(values <= enc.upper[0])


def test_taylor_is_tighter_than_interval(setup):
    problem, x, backends = setup
    from motionspec.backends.spans import partition

    iv = partition(problem, 100)
    t = backends["taylor"].enclose(x, x, iv)
    n = backends["interval"].enclose(x, x, iv)
    width_t = np.median(t.upper - t.lower)
    width_n = np.median(n.upper - n.lower)
    assert width_t < 0.5 * width_n


def test_grid_backend_cannot_certify(setup):
    problem, x, _ = setup
    with pytest.raises(ValueError, match="samples"):
        certify(problem, x, x, GridBackend(problem))


def _limit_at(doc, joint, limit, folder, name):
    """The plan's motion under a task whose torque limit of ``joint`` is ``limit`` (N m):
    verify re-derives limits from the task, so the change is made there, and the result's
    ``limits`` and task fields follow it."""
    import hashlib

    import yaml

    task = task_copy(folder, "- {type: joint_torque}",
                     f"- {{type: joint_torque, limits: {{{joint}: {limit!r} N m}}}}",
                     name=f"{name}.yaml")
    from motionspec.contract import limit_terms
    from motionspec.result import limits_of
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task

    doc = copy.deepcopy(doc)
    problem = compile_task(load_task(task))
    doc["limits"] = {**limits_of(problem), "terms": limit_terms(problem)}
    assert doc["limits"]["torque"][joint] == [-limit, limit]
    doc["task"] |= {"file": task.name, "sha256": hashlib.sha256(task.read_bytes()).hexdigest(),
                    "spec": yaml.safe_load(task.read_text())}
    doc["robot"]["urdf"] = str(URDF)  # the copy lives in another folder than the plan
    path = folder / f"{name}.json"
    path.write_text(json.dumps(doc))
    return path


def test_a_limit_below_the_true_peak_is_a_violation(kick_plan, tmp_path):
    """Lower one torque limit under its sampled peak: verify must find the violation."""
    problem = kick_plan.result.problem
    x = np.asarray(kick_plan.doc["decision"]["x"])
    comps = [c for t in problem.pointwise for c in t.components]
    s = np.linspace(0, 1, 4001)
    values = _pointwise(problem, x, s)
    c = int(np.argmax(np.abs(values[:, :12]).max(axis=0)))
    joint = comps[c][4:-1]
    peak = float(np.abs(values[:, c]).max())
    where = s[int(np.argmax(np.abs(values[:, c])))]

    low = _limit_at(kick_plan.doc, joint, peak - 0.05, tmp_path, "low")
    check = verify(low, "taylor", samples=4001)
    cert, dense = check.certificate, check.dense
    assert not check.limits
    assert not cert.certified
    assert dense.violations["torque"] > 0
    assert cert.violations, "a sampled violation must be reported as such"
    assert any(abs(v_s - where) < 0.05 for v_s, *_ in cert.violations)

    # Just above the peak the bisection proves it again.
    high = _limit_at(kick_plan.doc, joint, peak + 0.01, tmp_path, "high")
    check = verify(high, "taylor", samples=4001)
    assert check.certified and check.dense.violations["torque"] == 0


def test_points_checked_report():
    """Keep the count visible in the test log (pytest -rP shows it)."""
    print(f"enclosure soundness: {CHECKED['points']} sampled values checked")
    assert CHECKED["points"] > 0


def test_taylor_sums_stay_rigorous_under_cancellation():
    """1 + 1e16 - 1e16 is 0 in floats; the enclosure of the exact sum 1 must contain 1."""
    from motionspec.backends.taylor import _add

    one, big = np.array([1.0]), np.array([1e16])
    lo, hi = _add((one, one), (big, big), (-big, -big))
    assert lo[0] <= 1.0 <= hi[0]


def _linear_problem(a, lower, upper):
    from types import SimpleNamespace

    from motionspec.constraints.base import LinearRows

    rows = LinearRows(a, lower, upper, tuple(range(len(a))), ((0.0, 1.0),) * len(a))
    term = SimpleNamespace(family="plugin", linear_rows=lambda: rows)
    return SimpleNamespace(linear=[term])


def test_a_finite_lower_linear_bound_is_certified_only_when_it_holds():
    """Pins the bug where the hull check read only ``upper``: a plugin's linear term with a
    finite lower bound was certified while X broke it."""
    from motionspec.certification import linear_excess

    problem = _linear_problem(np.array([[1.0, 2.0]]), np.array([1.0]), np.array([np.inf]))
    x_bad, x_good = np.array([0.1, 0.2]), np.array([0.5, 0.5])  # A x = 0.5 < 1, 1.5 >= 1
    assert linear_excess(problem, x_bad, x_bad)["plugin"] > 0.49
    assert linear_excess(problem, x_good, x_good)["plugin"] < 0


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), rows=st.integers(1, 6), cols=st.integers(1, 6))
def test_linear_excess_bounds_every_violation_in_the_box(seed, rows, cols):
    from motionspec.certification import linear_excess

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(rows, cols)) * 10.0 ** rng.integers(-3, 3, size=(rows, 1))
    centre = rng.normal(size=cols)
    lower = a @ centre - rng.uniform(-1, 2, size=rows)
    upper = a @ centre + rng.uniform(-1, 2, size=rows)
    lower[rng.uniform(size=rows) < 0.3] = -np.inf
    upper[rng.uniform(size=rows) < 0.3] = np.inf
    lo = centre - rng.uniform(0, 1, size=cols)
    hi = centre + rng.uniform(0, 1, size=cols)
    bound = linear_excess(_linear_problem(a, lower, upper), lo, hi)["plugin"]
    corners = (np.arange(2**cols)[:, None] >> np.arange(cols)) & 1
    xs = np.vstack([np.where(corners, hi, lo), lo + rng.uniform(size=(200, cols)) * (hi - lo)])
    ax = xs @ a.T
    worst = np.max(np.maximum(ax - upper, lower - ax))
    assert worst <= bound
