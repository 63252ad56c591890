"""Shared fixtures: the bundled HOAP-3 kick is planned ONCE per test session.

Planning is the slow part (a few seconds with the compiled kernels cached in the default
cache, ``~/.cache/motionspec``), so :func:`kick_plan` runs ``motionspec plan
tasks/hoap3_kick.yaml -o <tmp>/plan.json`` once, in process, and every plan, result and CLI
test reads what it produced: the result file, its JSON document, the :class:`PlanResult` the
command computed (captured by wrapping :func:`motionspec.planning.plan`) and the command's output.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.interpolate import BSpline
from typer.testing import CliRunner

ROOT = Path(__file__).resolve().parents[1]
KICK = ROOT / "tasks" / "hoap3_kick.yaml"
FREE_YAW = ROOT / "tasks" / "hoap3_kick_free_yaw.yaml"  # the kick with its hip yaws free
ROBOT_FILE = ROOT / "robots" / "hoap3" / "hoap3.yaml"
URDF = ROOT / "robots" / "hoap3" / "hoap3.urdf"
RESULT_SCHEMA = ROOT / "schemas" / "result.schema.json"


#: Modules whose tests plan, inflate, simulate or build an atlas end to end (each minutes on
#: this machine). With the tests that read the session's kick plan they are marked ``e2e``:
#: ``python -m pytest -m "not e2e"`` is the fast inner loop, the whole suite is CI's.
E2E_MODULES = frozenset({
    "test_atlas", "test_binding", "test_cache_trust", "test_certify", "test_cli", "test_com",
    "test_false_certificates", "test_first_run", "test_floor", "test_g1", "test_hostile",
    "test_inflate", "test_packaging", "test_plan", "test_plugin_package", "test_region",
    "test_replan", "test_replan_fast", "test_show", "test_simulate", "test_solve_hints",
    "test_step",
})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark the end-to-end tests ``e2e`` (see :data:`E2E_MODULES`)."""
    for item in items:
        module = item.module.__name__ if item.module is not None else ""
        if module in E2E_MODULES or "kick_plan" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.e2e)


@dataclass(frozen=True)
class KickPlan:
    """What one ``motionspec plan`` of the kick left behind."""

    path: Path  # the result file
    doc: dict[str, Any]  # its JSON, read back from disk
    result: Any  # the motionspec.planning.PlanResult the command computed
    stdout: str
    stderr: str
    task_bytes: bytes  # the task file as it was when planned

    def __iter__(self) -> Iterator[Any]:  # (path, doc, result) = kick_plan
        return iter((self.path, self.doc, self.result))


@pytest.fixture(scope="session")
def kick_plan(tmp_path_factory: pytest.TempPathFactory) -> KickPlan:
    import motionspec.planning as plan_module
    from motionspec.cli import app

    captured: list[Any] = []
    original = plan_module.plan

    def spy(*args: Any, **kwargs: Any) -> Any:
        result = original(*args, **kwargs)
        captured.append(result)
        return result

    out = tmp_path_factory.mktemp("kick") / "plan.json"
    task_bytes = KICK.read_bytes()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plan_module, "plan", spy)
        run = CliRunner().invoke(app, ["plan", str(KICK), "-o", str(out)])
    assert run.exit_code == 0, f"planning the kick failed:\n{run.stderr}\n{run.exception!r}"
    assert len(captured) == 1
    doc = json.loads(out.read_text(encoding="utf-8"))
    return KickPlan(out, doc, captured[0], run.stdout, run.stderr, task_bytes)


@pytest.fixture(scope="session")
def kick_box(kick_plan: KickPlan, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A certified box around the session's kick plan, found with a coarse tolerance (a box
    a little smaller than ``motionspec inflate``'s, still certified). The tolerance ends the
    search in seconds; the time budget is only a bound, generous so that a loaded machine
    (weights and certificates slowed down) still grows a box instead of stopping at 0."""
    import dataclasses

    from motionspec.inflation import inflate, inflate_spec
    from motionspec.result import box_document, write_json

    plan_path, plan_doc, result = kick_plan
    problem = result.problem
    spec = dataclasses.replace(inflate_spec(problem), tolerance=0.5, seconds=120.0)
    box = inflate(problem, np.asarray(plan_doc["decision"]["x"], dtype=float), spec)
    assert box.delta > 0 and box.check.status == "certified"
    out = tmp_path_factory.mktemp("box") / "box.json"
    write_json(box_document(plan_doc, box, problem, out, plan_path), out)
    return out


def splines_of(doc: dict[str, Any]) -> list[BSpline]:
    """One scipy B-spline per planned joint, on normalised time, from the result alone."""
    traj = doc["trajectory"]
    knots = np.asarray(traj["knots"], dtype=float)
    return [BSpline(knots, np.asarray(row, dtype=float), int(traj["degree"]))
            for row in traj["control_points"]]


def joint_state(doc: dict[str, Any], s: np.ndarray) -> tuple[np.ndarray, ...]:
    """``(q, qd, qdd)`` in rad, rad/s, rad/s^2, each (n_joints, len(s)), from the result alone."""
    T = float(doc["trajectory"]["duration"])
    splines = splines_of(doc)
    q = np.array([b(s) for b in splines])
    qd = np.array([b.derivative(1)(s) for b in splines]) / T
    qdd = np.array([b.derivative(2)(s) for b in splines]) / T**2
    return q, qd, qdd


def task_copy(folder: Path, *pairs: str, name: str = "task.yaml", source: Path = KICK) -> Path:
    """A copy of a bundled task (default the kick) in ``folder`` with its robot path made
    absolute, then each ``old`` replaced by ``new`` (pairs; each must occur exactly once)."""
    text = source.read_text(encoding="utf-8")
    robot_line = "robot: ../robots/hoap3/hoap3.yaml"
    assert text.count(robot_line) == 1
    text = text.replace(robot_line, f"robot: {ROBOT_FILE.as_posix()}")
    for old, new in zip(pairs[::2], pairs[1::2], strict=True):
        assert text.count(old) == 1, f"test bug: {old!r} occurs {text.count(old)} times"
        text = text.replace(old, new)
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


@contextmanager
def fifo_watchdog(fifo: Path, after: float = 5.0) -> Iterator[None]:
    """If the code under test ever opens ``fifo`` blocking, a writer appearing after ``after``
    seconds releases it, so a regression fails a timing assertion instead of hanging."""
    done = threading.Event()

    def unblock() -> None:
        if done.wait(after):
            return
        while not done.is_set():
            try:
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            except OSError:
                time.sleep(0.05)

    watchdog = threading.Thread(target=unblock, daemon=True)
    watchdog.start()
    try:
        yield
    finally:
        done.set()
        watchdog.join()


def certificate_rows(problem: Any, x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Certificate rows g (what the backends enclose) at instants s, by float evaluation."""
    duration, p_free = problem.split(x)
    b = [problem.basis.basis_matrix(s, k) for k in range(3)]
    z = np.hstack([b[0] @ p_free.T, b[1] @ p_free.T, b[2] @ p_free.T,
                   np.full((len(s), 1), duration)]).T
    fun, _ = problem.certificate_function
    return np.asarray(fun.map(len(s))(z)).T
