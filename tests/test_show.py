"""``motionspec show``: figures of plan and box results, the self-contained HTML report, and
its 3D player run in a headless browser when one is installed."""

from __future__ import annotations

import copy
import json
import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.result import validate_document

PLAN_FIGURES = ("joints", "zmp", "foot", "certificate")


def _run(*args: str):
    return CliRunner().invoke(app, ["show", *args])


@pytest.fixture(scope="module")
def box_file(kick_plan, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A cheap box result: the plan with its 6 middle coefficients +- 0.5 deg."""
    doc = copy.deepcopy(kick_plan.doc)
    doc["kind"] = "box"
    traj = doc["trajectory"]
    joints = ["R_LAA_R_LFE_joint", "R_LFE_R_KN_joint", "R_KN_R_AFE_joint",
              "L_LAA_L_LFE_joint", "L_LFE_L_KN_joint", "L_KN_L_AFE_joint"]
    middle = len(traj["knots"]) - traj["degree"] - 1
    index = middle // 2
    d = math.radians(0.5)
    doc["box"] = {"parameters": [
        {"joint": j, "index": index,
         "lower": traj["control_points"][traj["joints"].index(j)][index] - d,
         "upper": traj["control_points"][traj["joints"].index(j)][index] + d}
        for j in joints]}
    validate_document(doc, "box")
    folder = tmp_path_factory.mktemp("show_box")
    urdf = (kick_plan.path.parent / doc["robot"]["urdf"]).resolve()
    doc["robot"]["urdf"] = str(urdf)
    path = folder / "box.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def plan_report(kick_plan, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("show_plan")
    figs, html = folder / "figs", folder / "report.html"
    run = _run(str(kick_plan.path), "-o", str(figs), "--html", str(html))
    assert run.exit_code == 0, run.stderr + repr(run.exception)
    return figs, html


def test_plan_figures_written(plan_report) -> None:
    figs, _ = plan_report
    for name in PLAN_FIGURES:
        for ext in ("png", "svg"):
            f = figs / f"{name}.{ext}"
            assert f.is_file() and f.stat().st_size > 1000, f
    assert (figs / "joints.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (figs / "envelope.png").exists()  # a plan has no box


def test_box_envelope(box_file: Path, tmp_path: Path) -> None:
    run = _run(str(box_file), "-o", str(tmp_path / "figs"))
    assert run.exit_code == 0, run.stderr + repr(run.exception)
    for name in ("envelope", "foot"):
        assert (tmp_path / "figs" / f"{name}.png").stat().st_size > 1000
        assert (tmp_path / "figs" / f"{name}.svg").stat().st_size > 1000


def test_html_self_contained(plan_report) -> None:
    _, html = plan_report
    text = html.read_text(encoding="utf-8")
    assert '<canvas id="robot"' in text
    assert not re.search(r"https?://", text), "the report must not reference the network"
    assert "<link" not in text and "src=\"data:image/png;base64," in text
    data = re.search(r'<script id="motion-data" type="application/json">(.*?)</script>', text,
                     re.S)
    assert data is not None
    frames = json.loads(data.group(1))
    assert len(frames["positions"]) == 60 == len(frames["t"])
    n_points = len(frames["positions"][0])
    assert all(len(f) == n_points for f in frames["positions"])
    assert all(0 <= i < n_points for seg in frames["segments"] for i in seg)
    assert len(frames["swing"]) == 60 and frames["marker"] is not None
    # The support sole origin is the world origin: the lowest body sits above it.
    assert min(p[2] for p in frames["positions"][0]) > -1e-6


def test_bad_input(tmp_path: Path, kick_plan) -> None:
    garbage = tmp_path / "garbage.json"
    garbage.write_text("{not json", encoding="utf-8")
    for path in (tmp_path / "missing.json", garbage):
        run = _run(str(path), "-o", str(tmp_path / "out"))
        assert run.exit_code == 2
        assert len(run.stderr.strip().splitlines()) == 1, run.stderr
    run = _run(str(kick_plan.path))
    assert run.exit_code == 2 and "nothing to write" in run.stderr
    bad_reach = tmp_path / "reach.json"
    bad_reach.write_text("{}", encoding="utf-8")
    run = _run(str(kick_plan.path), "-o", str(tmp_path / "out"), "--reach", str(bad_reach))
    assert run.exit_code == 2 and len(run.stderr.strip().splitlines()) == 1


def test_browser_plays(plan_report, tmp_path: Path) -> None:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed")
    _, html = plan_report
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--no-first-run",
             f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=3000"]
    url = html.resolve().as_uri()
    dom = subprocess.run([browser, *flags, "--dump-dom", url], capture_output=True, text=True,
                         timeout=60, check=False).stdout
    frame = re.search(r'<span id="frame">(\d+)</span>', dom)
    assert frame is not None, dom[:500]
    assert int(frame.group(1)) > 0, "the animation did not advance"
    shot = tmp_path / "report.png"
    subprocess.run([browser, *flags, "--window-size=1000,800", f"--screenshot={shot}", url],
                   capture_output=True, timeout=60, check=False, cwd=tmp_path)
    assert shot.is_file() and shot.stat().st_size > 0
