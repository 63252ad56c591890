"""``plan_margin``: room for the planner on any bound, one-sided ones too (a ``reserve`` is a
fraction of a two-sided range and is refused on them)."""

from __future__ import annotations

import numpy as np
import pytest
from test_windows import _task

from motionspec.errors import SpecError
from motionspec.sip.nlp import SAFETY
from motionspec.sip.problem import compile_task
from motionspec.spec import load_task

CLEARANCE = "{name: under_test, type: frame_clearance, frame: L_SOLE, min: -1 cm"


def _term(tmp_path, extra: str, name: str = "task.yaml"):
    problem = compile_task(load_task(_task(tmp_path, CLEARANCE + extra + "}", name=name)))
    (term,) = [t for t in problem.inequalities if t.spec.name == "under_test"]
    return term


def test_a_one_sided_bound_gets_its_margin_in_the_planner_only(tmp_path) -> None:
    plain = _term(tmp_path, "", "plain.yaml")
    padded = _term(tmp_path, ", plan_margin: 2 mm", "padded.yaml")
    np.testing.assert_array_equal(padded.lower, plain.lower)  # certificates: the real bound
    lo, hi = padded.planning_bounds(SAFETY)
    lo0, hi0 = plain.planning_bounds(SAFETY)
    np.testing.assert_allclose(lo - lo0, 0.002, rtol=0, atol=1e-15)
    assert np.all(np.isinf(hi)) and np.all(np.isinf(hi0))


def test_reserve_on_a_one_sided_bound_names_plan_margin(tmp_path) -> None:
    with pytest.raises(SpecError, match="plan_margin"):
        _term(tmp_path, ", reserve: 0.1")


@pytest.mark.parametrize("extra,match", [
    (", max: 1 cm, plan_margin: 1 cm", "no room between the bounds"),
    (", plan_margin: -1 mm", "minimum"),
    (", plan_margin: 2 deg", "angle"),
])
def test_bad_margins_are_refused(tmp_path, extra, match) -> None:
    with pytest.raises(SpecError, match=match):
        _term(tmp_path, extra)


def test_linear_terms_refuse_it(tmp_path) -> None:
    with pytest.raises(SpecError, match="reserve"):
        compile_task(load_task(_task(tmp_path, "{type: joint_velocity, plan_margin: 0.1}")))
