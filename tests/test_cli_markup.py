"""Names with brackets survive the terminal: rich markup is opt-in, never applied to data."""

from __future__ import annotations

from motionspec.cli.planning import _margin_table
from motionspec.cli.terminal import _out, _warn_line


def test_margin_tables_keep_bracketed_joint_names(capsys) -> None:
    margins = {"torque": {"worst_margin": 0.5, "unit": "N m",
                          "component": "tau[left_hip_yaw_joint]", "s": 0.25, "violations": 0}}
    _out.print(_margin_table("margins [grid]", margins))
    _out.print("worst: q[bold] and [/] stay literal")
    out = capsys.readouterr().out
    assert "tau[left_hip_yaw_joint]" in out
    assert "margins [grid]" in out
    assert "q[bold] and [/] stay literal" in out


def test_errors_print_names_with_brackets(capsys) -> None:
    _warn_line("joint [left_knee_joint] at its limit", UserWarning, "x.py", 1)
    err = capsys.readouterr().err
    assert "joint [left_knee_joint] at its limit" in err
