"""A first run does not wait for the compiler: it solves with interpreted kernels while a
detached process compiles the library into the cache, which the next run loads.

The unit tests use a tiny function (its library compiles in about a second); the plan test
runs the bundled kick on an empty cache and stops the background compile it started (the
kick's library takes a minute or more to compile, too long for the suite to wait for).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from typer.testing import CliRunner

from motionspec import cache
from motionspec.sip import kernels

needs_cc = pytest.mark.skipif(cache.compiler() is None, reason="no C compiler")
Z = [0.3, 2.0, 1.5, -1.0]
KICK = Path(__file__).resolve().parents[1] / "tasks" / "hoap3_kick.yaml"


def _tiny() -> ca.Function:
    z = ca.SX.sym("z", 4)
    return ca.Function("f", [z], [ca.vertcat(ca.sin(z[0]) * z[1], z[2] ** 2), z[3] ** 2 + z[0]])


def _wait_for_library(folder: Path, seconds: float = 120.0) -> Path:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        libs = [p for p in folder.glob("kernels_*.so") if cache.intact(p)]
        building = list(folder.glob("*.building"))
        if libs and not building:
            return libs[0]
        time.sleep(0.2)
    raise AssertionError(f"no library in {folder} after {seconds:.0f} s: "
                         f"{sorted(p.name for p in folder.iterdir())}")


def _evaluate(k: kernels.Kernels) -> list[np.ndarray]:
    lam, mu = [0.5, -2.0], 1.5
    return [np.asarray(v, dtype=float) for v in
            (*k.value(Z), k.jac(Z), k.grad(Z), k.hess(Z, lam, mu))]


@needs_cc
def test_a_first_run_is_interpreted_and_the_next_loads_the_library(monkeypatch,
                                                                     tmp_path) -> None:
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(tmp_path))
    said: list[str] = []
    first = kernels.build_kernels(_tiny(), background=True, progress=said.append)
    assert not first.compiled and first.background is not None
    assert len(said) == 1 and "in the background" in said[0] and " s " in said[0]
    library = _wait_for_library(tmp_path)
    # The claim and the staging folder are gone: only the library and its digest remain.
    assert sorted(p.name for p in tmp_path.iterdir()) == [library.name, library.name + ".sig"]
    second = kernels.build_kernels(_tiny(), background=True)
    assert second.compiled and second.cached and second.background is None
    for a, b in zip(_evaluate(first), _evaluate(second), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert float(second.value(Z)[0][0]) == pytest.approx(math.sin(0.3) * 2.0)


@needs_cc
def test_the_compile_is_detached_and_claimed_once(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(tmp_path))
    first = kernels.build_kernels(_tiny(), background=True)
    pid = first.background
    assert pid is not None
    try:
        # Its own session, its standard streams on /dev/null: a terminal's Ctrl-C, a test
        # runner or a reader of this process's pipes never waits for it.
        assert os.getsid(pid) == pid != os.getsid(0)
        for fd in (0, 1, 2):
            assert os.readlink(f"/proc/{pid}/fd/{fd}") == os.devnull
    except (ProcessLookupError, FileNotFoundError):
        pass  # already finished: nothing left to inspect
    # A concurrent first run finds the claim and starts no second compile.
    again = kernels.build_kernels(_tiny(), background=True)
    assert not again.compiled and (again.background is None or not _running(pid))
    _wait_for_library(tmp_path)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@needs_cc
def test_a_stale_claim_is_taken_over(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(tmp_path))
    value = _tiny()
    named = ca.Function(kernels.NAMES[0], [value.sx_in(0)], value.call([value.sx_in(0)]),
                        value.name_in(), value.name_out())
    library = tmp_path / f"kernels_{kernels._key(named)}.so"
    claim = kernels._lock_file(library)
    claim.write_text("", encoding="ascii")
    fresh = kernels.build_kernels(value, background=True)
    assert fresh.background is None  # a live claim: someone else compiles it
    old = time.time() - kernels.COMPILE_SECONDS - 120
    os.utime(claim, (old, old))  # its process was killed long ago ...
    leftover = tmp_path / f".{library.stem}.killed"  # ... and left its staging folder
    leftover.mkdir()
    took = kernels.build_kernels(value, background=True)
    assert took.background is not None and not leftover.exists()
    assert _wait_for_library(tmp_path) == library


@needs_cc
def test_a_cold_plan_solves_interpreted_to_the_same_motion(kick_plan, tmp_path,
                                                           monkeypatch) -> None:
    import motionspec.planning as plan_module
    from motionspec.cli import app

    folder = tmp_path / "cache"
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(folder))
    captured = []
    original = plan_module.plan
    monkeypatch.setattr(plan_module, "plan",
                        lambda *a, **k: captured.append(original(*a, **k)) or captured[-1])
    out = tmp_path / "plan.json"
    run = CliRunner().invoke(app, ["plan", str(KICK), "-o", str(out)])
    assert run.exit_code == 0, run.stderr
    pid = captured[0].kernels.background
    try:
        assert "compiling the kernels in the background" in run.stdout + run.stderr
        doc = json.loads(out.read_text(encoding="utf-8"))
        assert doc["solver"]["compiled"] is False
        # Claimed while it compiles (or, on a fast machine, already published).
        assert pid is not None and (list(folder.glob("*.building"))
                                    or any(cache.intact(p) for p in folder.glob("*.so")))
        np.testing.assert_allclose(doc["decision"]["x"], kick_plan.doc["decision"]["x"],
                                   rtol=1e-5, atol=1e-6)
    finally:
        if pid is not None and _running(pid):
            os.killpg(pid, signal.SIGTERM)  # the compile this test started (and its compiler)


@needs_cc
def test_a_killed_compile_leaves_no_claim_nor_staging(monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(tmp_path))
    pid = kernels.build_kernels(_tiny(), background=True).background
    assert pid is not None
    # Killed once it is at work (its C written), not while Python is still starting.
    deadline = time.monotonic() + 60
    while (_running(pid) and not list(tmp_path.glob(".kernels_*/kernels.c"))
           and time.monotonic() < deadline):
        time.sleep(0.02)
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGTERM)  # the compile this test started
    deadline = time.monotonic() + 60
    while _running(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _running(pid)
    left = sorted(p.name for p in tmp_path.iterdir())
    # Killed: nothing left; or it had finished first: its library and digest only.
    assert all(not n.startswith(".") and not n.endswith(".building") for n in left), left
