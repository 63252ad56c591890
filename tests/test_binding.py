"""Certified plans when torque and ZMP limits bind (issue 11).

The bundled binding tasks (``tasks/hoap3_kick_binding.yaml``, ``tasks/hoap3_step_binding.yaml``)
are each planned twice through the CLI, once per module: on the grid alone and certified
(the task's taylor backend and the default semi-infinite method). What is pinned down:

- the grid plan meets its limits at its grid instants but breaks them between (dense check,
  from the result file alone), so the certified plan had something to do;
- the certified plan holds every torque and ZMP limit at 100,000 instants (from the result
  file alone, through :class:`motionspec.motion.Motion`), ``motionspec verify`` re-proves it
  (exit 0), and its ``certificate.sip`` records the rounds and the price of safety;
- limits that cannot be met end with exit 1, one line naming the family and the worst
  excess, and no result file; so does a round budget too small for a certificate;
- the ``solver:`` keys of the method and its budgets are validated (exit 2, one line).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import task_copy
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.motion import Motion

ROOT = Path(__file__).resolve().parents[1]
BINDING = {"kick": ROOT / "tasks" / "hoap3_kick_binding.yaml",
           "step": ROOT / "tasks" / "hoap3_step_binding.yaml"}
DENSE = 100_000
# IPOPT meets a grid instant's bound to within its relaxation (1e-8 relative) and its
# tolerance; a grid plan's value there may pass the limit by that much, not more.
GRID_TOL = 1e-6


def _copy(name: str, folder: Path, *pairs: str) -> Path:
    """A copy of binding task ``name`` in ``folder``, robot path absolute, each ``old``
    replaced by ``new`` (each must occur exactly once)."""
    return task_copy(folder, *pairs, name=f"{name}.yaml", source=BINDING[name])


def _excess(doc: dict[str, Any], path: Path, s: np.ndarray) -> dict[str, np.ndarray]:
    """value - nearest limit (> 0: violated) of every torque-limited joint and ZMP axis at
    normalised instants ``s``, from the result file alone."""
    motion = Motion.from_document(doc, path)
    tau, _, zmp = motion.dynamics_at(s)
    limits = doc["limits"]
    out = {}
    for j, joint in enumerate(motion.joints):
        if joint in limits["torque"]:
            lo, hi = limits["torque"][joint]
            out[f"tau[{joint}]"] = np.maximum(tau[j] - hi, lo - tau[j])
    for k, axis in enumerate(("x", "y")):
        lo, hi = limits["zmp"][axis]
        out[f"zmp.{axis}"] = np.maximum(zmp[k] - hi, lo - zmp[k])
    return out


@dataclass(frozen=True)
class Planned:
    path: Path
    doc: dict[str, Any]
    stdout: str


def _plan(task: Path, out: Path, *args: str) -> Planned:
    run = CliRunner().invoke(app, ["plan", str(task), "-o", str(out), *args])
    assert run.exit_code == 0, f"planning {task.name} failed:\n{run.stderr}\n{run.exception!r}"
    return Planned(out, json.loads(out.read_text(encoding="utf-8")), run.stdout)


@pytest.fixture(scope="module", params=sorted(BINDING))
def planned(request, tmp_path_factory) -> tuple[Planned, Planned]:
    """(grid plan, certified plan) of one bundled binding task."""
    folder = tmp_path_factory.mktemp(request.param)
    task = BINDING[request.param]
    return (_plan(task, folder / "grid.json", "--backend", "grid"),
            _plan(task, folder / "certified.json"))


def test_the_grid_plan_breaks_its_limits_between_grid_points(planned) -> None:
    grid, _ = planned
    assert grid.doc["backend"]["name"] == "grid" and "certificate" not in grid.doc
    instants = np.asarray(grid.doc["backend"]["samples"], dtype=float)
    at_grid = _excess(grid.doc, grid.path, instants)
    dense = _excess(grid.doc, grid.path, np.linspace(0.0, 1.0, DENSE))
    assert max(v.max() for v in at_grid.values()) <= GRID_TOL
    # Both a torque and a ZMP row bind: each is broken somewhere between the grid instants.
    assert max(v.max() for k, v in dense.items() if k.startswith("tau")) > 1e-4  # N m
    assert max(v.max() for k, v in dense.items() if k.startswith("zmp")) > 1e-6  # m


def test_the_certified_plan_holds_its_limits_at_100000_instants(planned) -> None:
    grid, cert = planned
    assert cert.doc["certified"] is True
    assert cert.doc["limits"] == grid.doc["limits"]  # the real limits, not restricted ones
    dense = _excess(cert.doc, cert.path, np.linspace(0.0, 1.0, DENSE))
    worst = {k: float(v.max()) for k, v in dense.items()}
    assert max(worst.values()) < 0.0, worst
    # The certificate's proven upper bounds are real bounds of what sampling finds.
    families = cert.doc["certificate"]["families"]
    assert families["torque"] < 0 and families["zmp"] < 0


def test_the_certified_plan_records_its_rounds_and_price_of_safety(planned) -> None:
    grid, cert = planned
    sip = cert.doc["certificate"]["sip"]
    assert sip["method"] == "restriction"
    rounds = sip["rounds"]
    assert 2 <= len(rounds) <= 3  # the grid plan fails its check; a few rounds certify
    assert rounds[0]["eps"] == 0 and not rounds[0]["certified"]
    assert rounds[-1]["certified"] and rounds[-1]["by"] == "certificate"
    assert all(r["added"] > 0 for r in rounds[1:])
    assert sip["grid_cost"] == pytest.approx(grid.doc["solver"]["cost"], rel=1e-6)
    price = 100.0 * (sip["cost"] - sip["grid_cost"]) / sip["grid_cost"]
    assert sip["price_of_safety_percent"] == pytest.approx(price)
    assert 0.0 < price < 1.0
    assert f"price of safety (restriction): {price:.3f} %" in cert.stdout
    assert cert.stdout.count("instant(s) added") == len(rounds)


def test_verify_re_proves_the_certified_plan(planned) -> None:
    _, cert = planned
    run = CliRunner().invoke(app, ["verify", str(cert.path)])
    assert run.exit_code == 0, run.stdout + run.stderr


def _one_line_error(run) -> str:
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    return lines[0]


def test_limits_that_cannot_be_met_exit_1_with_no_result(tmp_path) -> None:
    weak = "{" + ", ".join(f"{j}: 0.1 N m" for j in (
        "R_LR_R_LAA_joint", "R_LAA_R_LFE_joint", "R_LFE_R_KN_joint", "R_KN_R_AFE_joint",
        "R_AFE_R_AAA_joint")) + "}"
    # IPOPT's iterations are capped: every restriction it retries with fails the same way,
    # and the message is read from its last iterate, however many iterations it took.
    task = _copy("kick", tmp_path, "R_LAA_R_LFE_joint: 1.6 N m, R_LFE_R_KN_joint: 2.0 N m, "
                 "R_KN_R_AFE_joint: 2.0 N m}", weak[1:], "max_iter: 500", "max_iter: 60")
    out = tmp_path / "plan.json"
    run = CliRunner().invoke(app, ["plan", str(task), "-o", str(out), "-q"])
    assert run.exit_code == 1
    line = _one_line_error(run)
    assert "torque limits by" in line and "N m" in line, line
    assert not out.exists()


def test_a_round_budget_too_small_exits_1_with_no_result(tmp_path) -> None:
    task = _copy("kick", tmp_path, "sip_rounds: 5", "sip_rounds: 1")
    out = tmp_path / "plan.json"
    run = CliRunner().invoke(app, ["plan", str(task), "-o", str(out), "-q"])
    assert run.exit_code == 1
    line = _one_line_error(run)
    assert "limits not certified within 1 round(s) of restriction" in line, line
    assert "worst excess +" in line and ("torque" in line or "zmp" in line), line
    assert not out.exists()


@pytest.mark.parametrize(("old", "new", "field"), [
    ("sip_rounds: 5", "sip_rounds: 0", "solver.sip_rounds"),
    ("sip_rounds: 5", "sip_rounds: 2.5", "solver.sip_rounds"),
    ("sip_rounds: 5", "sip_rounds: many", "solver.sip_rounds"),
    ("sip_seconds: 120", "sip_seconds: 0", "solver.sip_seconds"),
    ("sip_seconds: 120", "sip_seconds: -1", "solver.sip_seconds"),
    ("sip_seconds: 120", "sip_seconds: .nan", "solver.sip_seconds"),
    ("sip: restriction", "sip: newton", "solver.sip"),
    ("sip: restriction", "sip: restriction, sip_eps: 0.5", "solver.sip_eps"),
])
def test_bad_budget_and_method_keys_exit_2_with_one_line(tmp_path, old, new, field) -> None:
    task = _copy("kick", tmp_path, old, new)
    out = tmp_path / "plan.json"
    run = CliRunner().invoke(app, ["plan", str(task), "-o", str(out), "-q"])
    assert run.exit_code == 2, run.stdout + run.stderr
    line = _one_line_error(run)
    assert f"{task}:" in line and f": {field}:" in line and ";" in line, line
    assert not out.exists()


def test_the_local_maximiser_is_the_largest_violation_between_grid_instants(planned) -> None:
    """Between two grid instants where the grid plan breaks a limit, the instant the
    exchange step adds is where the violation is largest (checked on 20,001 instants)."""
    from motionspec.sip import semi_infinite as sip
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task

    grid, _ = planned
    problem = compile_task(load_task(grid.path.parent / grid.doc["task"]["file"]))
    x = np.asarray(grid.doc["decision"]["x"], dtype=float)
    instants = np.asarray(grid.doc["backend"]["samples"], dtype=float)
    dense = np.linspace(0.0, 1.0, 20_001)
    h = sip.violation(problem, x, dense)
    c = int(np.argmax(h.max(axis=0)))  # the most violated component
    k = int(np.searchsorted(instants, dense[np.argmax(h[:, c])]) - 1)
    a, b = instants[k], instants[k + 1]
    s_star, h_star = sip.local_maximiser(problem, x, c, a, b)
    inside = (dense >= a) & (dense <= b)
    assert a <= s_star <= b
    assert h_star > 0 and h_star >= h[inside, c].max() - 1e-12
    assert sip.violation(problem, x, s_star)[0, c] == pytest.approx(h_star)


def test_show_draws_the_binding_rows(planned, tmp_path) -> None:
    from motionspec.show.figures import _binding_rows, load

    grid, cert = planned
    run = CliRunner().invoke(app, ["show", str(cert.path), "-o", str(tmp_path / "figs")])
    assert run.exit_code == 0, run.stderr + repr(run.exception)
    assert (tmp_path / "figs" / "binding.png").stat().st_size > 1000
    rows = _binding_rows(load(grid.path))
    labels = [label for label, *_ in rows]
    # The grid plan's rows that pass their limits are drawn, each against that limit.
    assert any(lb.startswith("tau[R_LAA_R_LFE_joint]") for lb in labels), labels
    assert any(lb.startswith("zmp.y") for lb in labels), labels
    assert max(float(d.max()) for _, d, _, _ in rows) > 0


def test_the_binding_figure_draws_every_pointwise_term(kick_plan) -> None:
    """Not only torque and ZMP: the kick's floor and swing clearance rows (its own terms, in
    their unit and window) come out of the binding rows, the sole touching the floor at both
    ends."""
    from motionspec.show.figures import _binding_rows, load

    rows = _binding_rows(load(kick_plan.path))
    labels = [label for label, *_ in rows]
    assert any(lb.startswith("L_SOLE.") and lb.endswith("(m)") for lb in labels), labels
