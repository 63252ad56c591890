"""The re-planning hot path (issue 13): buffered CasADi calls give what the plain calls give.

``Replanner.solve`` calls its sqpmethod solver and its residual functions through
``Function.buffer()`` (numpy arrays bound once) instead of the Python call, which converts
every argument. These tests pin down that this changes nothing but the time: same X,
status and iterations as the keyword call of the same solver from the same start, for
reachable and unreachable targets; the re-checked residual is the worst of every component
at the returned X; a returned X is not overwritten by the next solve. And the atlas's
column-wise distance is bit for bit numpy's row sum, so the boxes' order is unchanged.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motionspec.atlas.grid import _squared_distance
from motionspec.replan import RESIDUAL_TOL, Replanner, sample_reachable


@pytest.fixture(scope="module")
def replanner(kick_box: Path) -> Replanner:
    return Replanner.from_file(kick_box)


def _plain(replanner: Replanner, t: np.ndarray, u0: np.ndarray) -> tuple[np.ndarray, dict]:
    """The solver's keyword call (every argument converted), as before the buffer."""
    m, n_g = len(replanner.index), len(replanner.moving_rows)
    sol = replanner._solver(x0=u0, p=t, lbx=replanner.u_lower, ubx=replanner.u_upper,
                            lbg=np.zeros(n_g), ubg=np.zeros(n_g), lam_x0=np.zeros(m),
                            lam_g0=np.zeros(n_g))
    return np.asarray(sol["x"]).ravel(), replanner._solver.stats()


def _targets(replanner: Replanner) -> list[dict[str, float]]:
    reachable = sample_reachable(replanner, 6, seed=5).targets
    far = [{"ball.x": 0.05, "ball.height": 0.03}, {"ball.x": -0.04, "ball.height": 0.05}]
    return [*reachable, *far]


def test_buffered_solve_is_the_plain_solve(replanner: Replanner) -> None:
    targets = _targets(replanner)
    outcomes = []
    for targets_k in targets:
        t = replanner.target_vector(targets_k)
        for x0 in (None, replanner.to_x(0.5 * (replanner.u_lower + replanner.u_upper))):
            sol = replanner.solve(targets_k, x0)
            u0 = np.zeros(len(replanner.index)) if x0 is None else replanner.to_u(x0)
            u, stats = _plain(replanner, t, u0)
            x, inside = replanner._finish(u)
            np.testing.assert_array_equal(sol.x, x)
            assert sol.iterations == stats["iter_count"]
            assert sol.solver_status == stats["return_status"]
            assert sol.in_box == inside
            outcomes.append(sol.ok)
    assert any(outcomes) and not all(outcomes)  # reachable and unreachable both seen


def test_recheck_is_every_component_at_the_returned_x(replanner: Replanner) -> None:
    for targets_k in _targets(replanner):
        sol = replanner.solve(targets_k)
        worst = float(np.max(np.abs(replanner.residuals(sol.x, targets_k))))
        assert sol.residual == pytest.approx(worst, rel=0, abs=1e-15)
        assert sol.ok == (sol.in_box and replanner.in_box(sol.x) and worst <= RESIDUAL_TOL)


def test_x_star_meets_its_own_targets_only(replanner: Replanner) -> None:
    """``x_star_meets`` (the buffered residual parts at X*) agrees with the plain residual
    of every component at X*: true at the box's own targets (its plan's), false once a
    target moves by more than the tolerance."""
    own = {k: float(v) for k, v in replanner.doc["task"]["targets"].items()}
    assert replanner.x_star_meets(own)
    for targets in [own, *_targets(replanner),
                    {**own, "ball.x": own["ball.x"] + 1e-4},
                    {**own, "ball.height": own["ball.height"] - 1e-4}]:
        worst = float(np.max(np.abs(replanner.residuals(replanner.x_star, targets))))
        assert replanner.x_star_meets(targets) == (worst <= RESIDUAL_TOL), targets
    assert not replanner.x_star_meets({**own, "ball.x": own["ball.x"] + 1e-4})


def test_a_returned_motion_survives_the_next_solve(replanner: Replanner) -> None:
    first, second = sample_reachable(replanner, 2, seed=7).targets
    a = replanner.solve(first)
    kept = a.x.copy()
    b = replanner.solve(second)
    np.testing.assert_array_equal(a.x, kept)
    assert not np.array_equal(a.x, b.x)


@pytest.mark.parametrize("width", [1, 2, 3])
def test_squared_distance_is_numpys_row_sum(width: int) -> None:
    rng = np.random.default_rng(width)
    points = rng.normal(size=(500, width))
    point = rng.normal(size=width)
    expected = np.sum((points - point) ** 2, axis=1)
    np.testing.assert_array_equal(_squared_distance(points.T.copy(), point), expected)
