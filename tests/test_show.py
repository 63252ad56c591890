"""``motionspec show``: figures of plan and box results, the self-contained HTML report, its
meshcat 3D view (fitted primitives for the HOAP-3, meshes for the G1 when example-robot-data
is installed), and the report run in a headless browser when one is installed."""

from __future__ import annotations

import copy
import html as html_module
import importlib.metadata as metadata
import json
import math
import re
import shutil
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import umsgpack
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.result import validate_document
from motionspec.show import scene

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


def _srcdoc(text: str) -> str:
    """The meshcat page embedded in the report's frame."""
    found = re.search(r'<iframe id="scene"[^>]*srcdoc="([^"]*)"', text, re.S)
    assert found is not None, "no 3D view in the report"
    return html_module.unescape(found.group(1))


def _urls(text: str) -> set[str]:
    return set(re.findall(r"(?:https?|wss?|ftp)://[^\s\"'<>)&]*", text))


def test_html_self_contained(plan_report) -> None:
    _, html = plan_report
    text = html.read_text(encoding="utf-8")
    assert "<canvas" not in text  # the hand-written player is gone
    # The only URLs anywhere are the two inert ones in meshcat's script (never fetched).
    assert _urls(text) <= set(scene.INERT_URLS), _urls(text) - set(scene.INERT_URLS)
    assert "<link" not in text and "src=\"data:image/png;base64," in text
    view = _srcdoc(text)
    assert "new MeshCat.Viewer(" in view and "handle_command" in view
    commands = view[view.index("new MeshCat.Viewer("):]
    assert ".connect(" not in commands  # the static page never opens the live websocket
    assert _urls(view) <= set(scene.INERT_URLS)
    assert not re.search(r"\b(?:src|href)\s*=\s*[\"']?(?:https?:)?//", view)


def test_hoap3_scene_is_fitted_and_animated(kick_plan) -> None:
    from motionspec.show.figures import load

    data = load(kick_plan.path)
    recorder = scene.Recorder()
    vis = scene.meshcat.Visualizer(window=recorder)
    info = scene.build(vis, data)
    model, geometry, own = scene.robot_model(scene.urdf_of(data.doc, data.path))
    assert not own and info["geometry"] == "fitted" and geometry.ngeoms == info["objects"]
    # Every link with mass or a child joint away from it is drawn (a capsule or a box):
    # only massless joints coincident with their children (H_TILT, frame links) are not.
    carried = {o.parentJoint for o in geometry.geometryObjects}
    offset = {model.parents[j] for j in range(1, model.njoints)
              if np.linalg.norm(model.jointPlacements[j].translation) > 5e-3}
    massive = {j for j in range(1, model.njoints) if model.inertias[j].mass > 1e-6}
    assert carried >= (offset | massive) - {0} and len(carried) >= model.njoints - 4
    # Real timing: frames cover [0, T] at the frame rate.
    assert info["frames"] == math.ceil(data.motion.duration * info["fps"]) + 1
    tree = recorder.tree["meshcat"]  # the Visualizer's own path
    drawn = [n for n in scene.walk(tree["robot"]["visuals"]) if n.object is not None]
    assert len(drawn) == geometry.ngeoms
    for group, name in (("task", "support_sole"), ("task", "zmp"), ("task", "ball")):
        assert name in tree[group] and tree[group][name].object is not None, name
    animation = umsgpack.unpackb(recorder.tree.animation)
    tracks = animation["animations"]
    assert len(tracks) == geometry.ngeoms + 1  # every body and the robot's root node
    assert {len(t["clip"]["tracks"][0]["keys"]) for t in tracks} == {info["frames"]}
    assert {t["clip"]["fps"] for t in tracks} == {info["fps"]}


def test_box_scene_has_ghosts(box_file: Path) -> None:
    from motionspec.show.figures import load

    data = load(box_file, box_motions=10)
    recorder = scene.Recorder()
    scene.build(scene.meshcat.Visualizer(window=recorder), data)
    ghosts = recorder.tree["meshcat"]["ghosts"]
    assert len([k for k in ghosts if k.startswith("body_")]) == scene.GHOSTS
    assert all(ghosts[k].object is not None for k in ghosts)


def _g1_urdf() -> Path | None:
    from motionspec.spec.packaged import PackagedFile

    try:
        metadata.version("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    return PackagedFile("example-robot-data",
                        "robots/g1_description/urdf/g1_29dof_rev_1_0.urdf").locate()


def test_g1_scene_uses_its_meshes() -> None:
    urdf = _g1_urdf()
    if urdf is None:
        pytest.skip("example-robot-data is not installed (pip install 'motionspec[robots]')")
    model, visual, own = scene.robot_model(urdf)
    assert own and visual.ngeoms > 10
    meshes = [Path(o.meshPath) for o in visual.geometryObjects]
    assert all(p.suffix.lower() == ".stl" and p.is_file() for p in meshes), meshes[:3]
    recorder = scene.Recorder()
    vis = scene.meshcat.Visualizer(window=recorder)
    viz = scene.MeshcatVisualizer(model, None, visual)
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=scene.ROBOT)
    objects = [umsgpack.unpackb(n.object)
               for n in scene.walk(recorder.tree["meshcat"][scene.ROBOT])
               if n.object is not None]
    kinds = [(o["object"]["geometries"][0]["type"], o["object"]["geometries"][0]["format"])
             for o in objects]
    assert len(kinds) == visual.ngeoms and set(kinds) == {("_meshfile", "stl")}
    # The mesh bytes travel inside the scene: the page needs no file beside it.
    sizes = [len(o["object"]["geometries"][0]["data"].data) for o in objects]  # umsgpack Ext
    assert min(sizes) > 100
    assert _urls(vis.static_html()) <= set(scene.INERT_URLS)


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


def _robot_pixels(png: Path, box: tuple[int, int, int, int]) -> int:
    """Pixels of the robot's grey material inside ``box`` (x0, y0, x1, y1) of a screenshot:
    meshcat's background is a blue gradient, so a blank or failed WebGL canvas has none."""
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=int)[box[1]:box[3], box[0]:box[2]]
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return int(np.sum((abs(r - g) < 25) & (abs(g - b) < 45) & (r > 50) & (r < 200)))


def test_browser_plays(plan_report, tmp_path: Path) -> None:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium not installed")
    _, html = plan_report
    # Offline: no network service, a proxy that refuses everything.
    flags = ["--headless", "--no-sandbox", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
             "--disable-background-networking", "--disable-component-update", "--no-first-run",
             "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
             f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1000,900",
             "--virtual-time-budget=3000"]
    url = html.resolve().as_uri()
    dom = subprocess.run([browser, *flags, "--dump-dom", url], capture_output=True, text=True,
                         timeout=90, check=False).stdout
    clock = re.search(r'<span id="time">([0-9.]+)</span>', dom)
    assert clock is not None, dom[:500]
    assert float(clock.group(1)) > 0, "the animation did not advance"
    shot = tmp_path / "report.png"
    subprocess.run([browser, *flags, f"--screenshot={shot}", url], capture_output=True,
                   timeout=90, check=False, cwd=tmp_path)
    assert shot.is_file() and shot.stat().st_size > 0
    # The frame sits below the title (about 170 px down, 800 x 560): the robot is drawn.
    assert _robot_pixels(shot, (30, 180, 820, 720)) > 1000


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_live_port_in_use_is_one_line(kick_plan) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        run = _run(str(kick_plan.path), "--live", "--port", str(port))
    assert run.exit_code == 2, run.stderr + repr(run.exception)
    line = run.stderr.strip()
    assert len(line.splitlines()) == 1 and f"port {port}" in line and "in use" in line


def test_live_serves_on_loopback_and_ends_with_its_server(kick_plan) -> None:
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "motionspec", "show", str(kick_plan.path),
                             "--live", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert f"serving the 3D view at http://127.0.0.1:{port}/static/" in line, (
            line + proc.stderr.read() if proc.poll() is not None else line)
        opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))
        with opener.open(f"http://127.0.0.1:{port}/static/", timeout=20) as page:
            assert page.status == 200 and b"MeshCat" in page.read()
    finally:
        proc.terminate()  # a plain kill: the command ends its server on the way out
        proc.wait(timeout=30)
    with socket.socket() as again:  # the server is gone: its port can be bound again
        again.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        again.bind(("127.0.0.1", port))
