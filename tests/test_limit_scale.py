"""``scale:`` on joint torque and velocity limits: a fraction of every limit in one number."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import task_copy
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.sip.problem import compile_task
from motionspec.spec import load_task


def _term(problem, family: str):
    (term,) = [t for t in problem.inequalities if t.family == family]
    return term


@pytest.mark.parametrize("family", ["torque", "velocity"])
def test_scale_is_a_fraction_of_every_limit(tmp_path, family) -> None:
    name = f"joint_{family}"
    plain = compile_task(load_task(task_copy(tmp_path, name="plain.yaml")))
    scaled_task = task_copy(tmp_path, f"- {{type: {name}}}",
                            f"- {{type: {name}, scale: 0.6}}", name="scaled.yaml")
    scaled = compile_task(load_task(scaled_task))
    ref, term = _term(plain, family), _term(scaled, family)
    assert term.components == ref.components
    np.testing.assert_allclose(term.upper, 0.6 * ref.upper, rtol=0, atol=0)
    np.testing.assert_allclose(term.lower, 0.6 * ref.lower, rtol=0, atol=0)
    assert np.all(np.isfinite(ref.upper)) and np.all(ref.upper > 0)


@pytest.mark.parametrize("value", ["0", "1.5", "-0.2", "'half'"])
def test_a_bad_scale_is_one_line(tmp_path, value) -> None:
    task = task_copy(tmp_path, "- {type: joint_torque}",
                     f"- {{type: joint_torque, scale: {value}}}")
    result = CliRunner().invoke(app, ["validate", str(task)])
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "scale" in lines[0], result.output
