"""A solve that fails names its likely cause: the equality it misses, a one-sided bound at its
limit, and the fix that fits, not only ``max_iter``."""

from __future__ import annotations

import pytest
from conftest import task_copy

from motionspec.errors import SolveError
from motionspec.planning import plan
from motionspec.spec import load_task

FEW = ("solver: {max_iter: 500, tol: 1.0e-8}", "solver: {max_iter: 25, tol: 1.0e-8}",
       "backend: {name: taylor, points: 50, intervals: 100}",
       "backend: {name: grid, points: 20}")


def test_an_unreachable_target_names_the_equality_and_the_targets(tmp_path) -> None:
    task = task_copy(tmp_path, *FEW, "ball.x: 1 cm ", "ball.x: 60 cm ")
    with pytest.raises(SolveError) as err:
        plan(load_task(task))
    text = str(err.value)
    missed = text.split("; it misses ")[1].split(";")[0]
    assert "ball_contact by" in missed, text
    assert "the targets: they may be out of reach" in text
    assert len(text.splitlines()) == 1


def test_a_one_sided_bound_out_of_reach_names_plan_margin(tmp_path) -> None:
    task = task_copy(
        tmp_path, *FEW, "  - {type: zmp} ",
        "  - {name: too_high, type: frame_clearance, frame: L_SOLE, min: 40 cm, "
        "during: [0.45, 0.55]}\n  - {type: zmp} ")
    with pytest.raises(SolveError) as err:
        plan(load_task(task))
    text = str(err.value)
    assert "clearance limits by" in text
    assert "one-sided bound at its limit (too_high)" in text and "plan_margin" in text
