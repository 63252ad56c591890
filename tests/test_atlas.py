"""``motionspec atlas``: a small atlas of the kick built on Dask, resumed on a scheduler and
workers started here on 127.0.0.1, re-planned from inside and outside its coverage, drawn;
bad ``--range`` values refused before anything is written.

The atlas is tiny on purpose (a 1 mm x 0.2 mm range, two seeds, a one-second inflation
budget: boxes of delta 0, each its seed's certified motion) so that CI on a 2-core machine
builds it in a minute or two; what is checked is the machinery (tasks, files, resume, index,
re-planning through the box's replayed certificate), not the size of the boxes.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motionspec.atlas import (
    PROBES_PER_GRID_TARGET,
    Atlas,
    AtlasUnreachable,
    NearIndex,
    TargetRange,
    cell_centres,
    grid_cells,
    grid_targets,
    next_seeds,
    probe_targets,
    seed_key,
)
from motionspec.atlas.seeding import _State
from motionspec.errors import SpecError

ROOT = Path(__file__).resolve().parents[1]
KICK = ROOT / "tasks" / "hoap3_kick_free_yaw.yaml"
RANGES = ["--range", "ball.x=0.95cm..1.05cm", "--range", "ball.height=2.98cm..3cm"]
SMALL = ["--max-boxes", "2", "--box-seconds", "1", "--grid", "3"]
TIMEOUT = 600  # s, per command: a loaded 2-core machine builds a box in about a minute


def _motionspec(*args: str, timeout: float = TIMEOUT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "motionspec", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT, check=False)


def _error_lines(run: subprocess.CompletedProcess[str]) -> list[str]:
    # Worker processes may log CasADi warnings on stderr; the error is motionspec's line.
    return [line for line in run.stderr.splitlines() if line.startswith("error:")]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, str]:
    """The atlas built once on a LocalCluster of two workers: (folder, atlas.json, stdout)."""
    folder = tmp_path_factory.mktemp("atlas") / "kick"
    run = _motionspec("atlas", str(KICK), *RANGES, *SMALL, "--workers", "2", "-o", str(folder))
    assert run.returncode == 0, run.stderr[-2000:]
    return folder, json.loads((folder / "atlas.json").read_text()), run.stdout


def test_local_cluster_build(built: tuple[Path, dict, str]) -> None:
    folder, doc, stdout = built
    schema = json.loads((ROOT / "schemas" / "atlas.schema.json").read_text())
    jsonschema.validate(doc, schema)
    assert len(doc["boxes"]) + len(doc["failed"]) == 2
    assert doc["boxes"], doc["failed"]
    grid = grid_targets([TargetRange(r["name"], r["lower"], r["upper"]) for r in doc["ranges"]],
                        [r["points"] for r in doc["ranges"]])
    assert len(grid) == doc["coverage"]["grid_targets"] == 9
    covered = {i for b in doc["boxes"] for i in b["covered"]}
    assert doc["coverage"]["covered"] == len(covered)
    assert doc["coverage"]["share"] == pytest.approx(len(covered) / len(grid))
    assert len(doc["holes"]) == len(grid) - len(covered)
    centres = {c for b in doc["boxes"] for c in b["covered_centres"]}
    assert doc["coverage"]["cells"] == len(grid_cells([3, 3])) == 4
    assert doc["coverage"]["centres_covered"] == len(centres)
    probes = {c for b in doc["boxes"] for c in b["covered_probes"]}
    assert doc["coverage"]["probes"] == PROBES_PER_GRID_TARGET * len(grid)
    assert doc["coverage"]["probes_covered"] == len(probes)
    sha = doc["task"]["sha256"]
    for box in doc["boxes"]:
        assert box["key"] == seed_key(sha, box["seed"])
        for name in ("box_file", "reach_file", "plan_file"):
            assert (folder / box[name]).is_file()
        # A box re-plans its own seed (X* reaches it), and the seed is a grid target.
        seed = np.array([box["seed"][r["name"]] for r in doc["ranges"]])
        index = int(np.argmin(np.abs(grid - seed).sum(axis=1)))
        assert index in box["covered"]
    assert not list(folder.rglob(".*"))  # atomic writes leave no temporary file
    assert f"{100 * doc['coverage']['share']:.1f} %" in stdout


def test_covered_targets_replan_in_process(built: tuple[Path, dict, str]) -> None:
    """Every grid target, cell centre and probe the build says a box covers is re-planned
    by ``Atlas.solve`` (the build and the atlas solve from the same start)."""
    folder, doc, _ = built
    atlas = Atlas.from_dir(folder)
    centres = cell_centres(atlas.grid, atlas.points)
    probes = probe_targets(atlas.ranges, doc["coverage"]["probes"])
    covered = [atlas.grid[i] for b in doc["boxes"] for i in b["covered"]]
    covered += [centres[i] for b in doc["boxes"] for i in b["covered_centres"]]
    covered += [probes[i] for b in doc["boxes"] for i in b["covered_probes"]]
    assert len(covered) >= len(doc["boxes"])  # each box covers its seed at least
    for target in covered:
        found = atlas.solve(dict(zip(atlas.names, target.tolist(), strict=True)))
        assert found.solution.ok and found.solution.in_box
        assert found.replanner.recheck is not None  # trusted through the replay only
    # Replanners are built once per box and kept.
    assert len(atlas._replanners) <= len(doc["boxes"])


def _covered_targets(atlas: Atlas, doc: dict) -> list[np.ndarray]:
    """Per box, the targets it covered (grid targets, cell centres, probes), normalised."""
    centres = cell_centres(atlas.grid, atlas.points)
    probes = probe_targets(atlas.ranges, doc["coverage"]["probes"])
    low = np.array([r.lower for r in atlas.ranges])
    span = np.array([r.upper - r.lower for r in atlas.ranges])
    return [(np.vstack([atlas.grid[b["covered"]], centres[b["covered_centres"]],
                        probes[b["covered_probes"]]]) - low) / span for b in doc["boxes"]]


def test_a_seeds_box_replans_from_its_own_targets(built: tuple[Path, dict, str]) -> None:
    """A seed's box file re-planned alone starts from the targets its plan was solved for
    (the seed, not the task file's): with no target changed it re-plans X* itself."""
    from motionspec.replan import Replanner

    folder, doc, _ = built
    task_targets = Atlas.from_dir(folder).default_targets
    moved = 0
    for box in doc["boxes"]:
        replanner = Replanner.from_file(folder / box["box_file"])
        assert {n: replanner.default_targets[n] for n in box["seed"]} == box["seed"]
        moved += box["seed"] != {n: task_targets[n] for n in box["seed"]}
        sol = replanner.solve()
        assert sol.ok and np.array_equal(sol.x, replanner.x_star)
    assert moved  # some seed is not the task's own target


def test_solve_tries_the_boxes_whose_enclosures_hold_the_target(
        built: tuple[Path, dict, str]) -> None:
    """``Atlas.solve`` tries exactly the boxes a test of every sub-box enclosure finds, each
    once, with a sub-box that holds the target (nearest its centre): first the boxes that
    covered targets within half a grid cell, most first; a target outside every enclosure
    costs no solve."""
    from motionspec.atlas.cover import _outer

    folder, doc, _ = built
    atlas = Atlas.from_dir(folder)
    reach = [_outer(json.loads((folder / b["reach_file"]).read_text())) for b in doc["boxes"]]
    lo = np.vstack([a for a, _ in reach])
    hi = np.vstack([b for _, b in reach])
    rng = np.random.default_rng(0)
    span = hi.max(axis=0) - lo.min(axis=0)
    points = np.vstack([lo, hi, 0.5 * (lo + hi),  # enclosures' corners are inside them
                        rng.uniform(lo.min(axis=0) - span, hi.max(axis=0) + span,
                                    size=(200, len(atlas.names)))])
    covered = _covered_targets(atlas, doc)
    scale = np.array([r["upper"] - r["lower"] for r in doc["ranges"]])
    low = np.array([r["lower"] for r in doc["ranges"]])
    half = 0.5 / (max(atlas.points) - 1)
    voted = 0
    for point in points:
        full = atlas.full_targets(dict(zip(atlas.names, point.tolist(), strict=True)))
        holding = [np.flatnonzero(np.all((a <= point) & (point <= b), axis=1))
                   for a, b in reach]
        found = list(atlas._candidates(full))
        boxes = [k for k, _ in found]
        assert sorted(boxes) == [k for k, rows in enumerate(holding) if rows.size]
        for k, sub in found:
            assert sub in holding[k]
        unit = (point - low) / scale
        counts = [int(np.sum(np.max(np.abs(covered[k] - unit), axis=1) <= half))
                  for k in boxes]
        first = [c for c in counts if c]
        assert first == sorted(first, reverse=True) and counts[:len(first)] == first
        voted += bool(first)
    assert voted  # some targets near covered ones
    outside = {n: float(v) for n, v in zip(atlas.names, hi.max(axis=0) + span, strict=True)}
    with pytest.raises(AtlasUnreachable, match=r"\(0 of \d+ tried"):
        atlas.solve(outside)
    with pytest.raises(SpecError, match="not a finite number"):
        atlas.solve({atlas.names[0]: float("nan")})


def test_boxes_voted_by_their_covered_targets_nearby() -> None:
    """The first boxes tried: those with covered targets within half a grid cell of the
    request in every range (normalised), most first, then the nearest such target, then
    box order; none near: none first."""
    atlas = Atlas.__new__(Atlas)  # only the index: no folder, task or box behind it
    atlas.boxes = [{}, {}, {}, {}]
    points = {0: [[0.50, 0.50], [0.54, 0.46]],           # two near (0.5, 0.5)
              1: [[0.52, 0.52], [0.48, 0.53], [0.5, 0.45]],  # three near
              2: [[0.46, 0.50], [0.9, 0.9]],             # one near, nearer than box 3's
              3: [[0.5, 0.549], [0.56, 0.5]]}            # one near (0.049 away), one not
    atlas._covered_t = np.vstack([points[k] for k in range(4)]).T.copy()
    atlas._covered_box = np.repeat(np.arange(4), [len(points[k]) for k in range(4)])
    atlas._near = NearIndex.build(atlas._covered_t, 0.05)
    assert atlas._voted(np.array([0.5, 0.5])) == [1, 0, 2, 3]
    assert atlas._voted(np.array([0.9, 0.86])) == [2]
    assert atlas._voted(np.array([0.2, 0.2])) == []


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3), st.floats(0.004, 0.6), st.integers(0, 2 ** 32 - 1))
def test_near_index_finds_what_a_scan_finds(d: int, radius: float, seed: int) -> None:
    """The bucketed index returns exactly the points a scan of all finds within the
    radius (in every coordinate), for targets inside, on the border of and outside
    [0, 1]^d, and for points on cell boundaries."""
    rng = np.random.default_rng(seed)
    width = radius * (1 + 1e-6)
    edges = np.clip(rng.integers(0, int(1 / width) + 2, size=(d, 50)) * width, 0.0, 1.0)
    points = np.hstack([rng.uniform(0, 1, size=(d, 300)), edges, np.zeros((d, 1)),
                        np.ones((d, 1))])
    index = NearIndex.build(points, radius)
    targets = np.vstack([rng.uniform(-0.2, 1.2, size=(100, d)), points[:, :40].T,
                         points[:, :40].T + radius, points[:, 300:340].T - radius])
    for unit in targets:
        scan = np.flatnonzero(np.all(np.abs(points - unit[:, None]) <= radius, axis=0))
        assert sorted(index.within(unit).tolist()) == scan.tolist()


def test_grid_cells_and_their_centres() -> None:
    """Cells list their corners' grid indices (first range slowest, as the grid), each
    corner set a square of neighbouring grid targets; a range of one point adds no
    corner; a cell's centre is its corners' mean."""
    ranges = [TargetRange("a", 0.0, 1.0), TargetRange("b", 0.0, 2.0)]
    points = [3, 5]
    grid = grid_targets(ranges, points)
    cells = grid_cells(points)
    assert cells.shape == (2 * 4, 4)
    for corners in grid[cells]:
        assert np.all(corners.max(axis=0) - corners.min(axis=0) == pytest.approx([0.5, 0.5]))
    assert len({tuple(sorted(c)) for c in cells.tolist()}) == len(cells)
    centres = cell_centres(grid, points)
    assert centres[0] == pytest.approx([0.25, 0.25]) and centres[-1] == pytest.approx(
        [0.75, 1.75])
    assert grid_cells([4, 1]).tolist() == [[0, 1], [1, 2], [2, 3]]


def test_seeds_go_to_the_centres_no_box_replans() -> None:
    """Once every grid target is covered, seeds go to untried centres of cells that no box
    re-plans (nearest a covered centre first, a round's picks spread apart), warm-started
    from the box covering the nearest covered centre; seed indices past the grid name
    centres."""
    ranges = [TargetRange("a", 0.0, 1.0), TargetRange("b", 0.0, 1.0)]
    # Exact binary fractions (so that no tie of distances depends on rounding): index =
    # 5 * ia + ib; cells 4 x 4, c = 4 * ia + ib.
    grid = grid_targets(ranges, [5, 5])
    state = _State(grid, cell_centres(grid, [5, 5]), np.zeros((0, 2)))
    n = len(grid)
    assert state.targets.shape == (25 + 16, 2)
    assert state.targets[n + 5] == pytest.approx([0.375, 0.375])
    state.tried.update({0, 24})
    state.add({"status": "box", "covered": list(range(n)), "centres": [0, 1, 4],
               "key": "p", "seed": {"a": 0.0, "b": 0.0}})
    state.add({"status": "box", "covered": [24], "centres": [15], "key": "q",
               "seed": {"a": 1.0, "b": 1.0}})
    assert state.share == 1.0
    # (The ranges are [0, 1]: the targets are normalised already.) One cell from a covered
    # centre: 2, 5, 6, 8, 9 (box p's) and 10, 11, 14 (q's): 2 first, then the first two
    # cells from it.
    assert next_seeds(state, state.targets, 0, 2) == [(n + 2, 0), (n + 8, 0)]
    state.tried.update({n + 2, n + 8})
    assert next_seeds(state, state.targets, 0, 1) == [(n + 5, 0)]
    state.tried.update({n + 5, n + 6, n + 9})
    assert next_seeds(state, state.targets, 0, 1) == [(n + 10, 1)]
    state.add({"status": "box", "covered": [], "centres": list(range(16)), "key": "r",
               "seed": {"a": 0.5, "b": 0.5}})
    assert next_seeds(state, state.targets, 0, 2) == []


def test_then_the_probes_no_box_replans() -> None:
    """Once no untried centre is uncovered, seeds go to the uncovered probes, nearest a
    covered probe first, warm-started from the box covering it; their indices come after
    the centres'. Every probe covered: the build is done."""
    ranges = [TargetRange("a", 0.0, 1.0), TargetRange("b", 0.0, 1.0)]
    grid = grid_targets(ranges, [5, 5])
    centres = cell_centres(grid, [5, 5])
    probes = np.array([[0.1, 0.1], [0.9, 0.9], [0.15, 0.1], [0.6, 0.6]])
    state = _State(grid, centres, probes)
    base = len(grid) + len(centres)
    assert state.targets[base + 3] == pytest.approx([0.6, 0.6])
    state.add({"status": "box", "covered": list(range(len(grid))), "centres": [],
               "probes": [0], "key": "p", "seed": {"a": 0.0, "b": 0.0}})
    state.add({"status": "box", "covered": [], "centres": list(range(len(centres))),
               "probes": [1], "key": "q", "seed": {"a": 1.0, "b": 1.0}})
    # Probe 2 is 0.05 from probe 0 (box 0's), probe 3 0.3 from probe 1 (box 1's); a
    # round's picks two cells (0.5) apart, closer when too few are.
    assert next_seeds(state, state.targets, 0, 1) == [(base + 2, 0)]
    assert next_seeds(state, state.targets, 0, 2) == [(base + 2, 0), (base + 3, 1)]
    state.tried.update({base + 2})
    assert next_seeds(state, state.targets, 0, 2) == [(base + 3, 1)]
    state.add({"status": "box", "covered": [], "centres": [], "probes": [2, 3], "key": "r",
               "seed": {"a": 0.6, "b": 0.6}})
    assert next_seeds(state, state.targets, 0, 2) == []


def test_probe_targets() -> None:
    """The probes: the Halton sequence without its first point (the lower corner), scaled
    to the ranges, the same every time; a range of one value keeps it."""
    from scipy.stats import qmc

    ranges = [TargetRange("a", -1.0, 3.0), TargetRange("b", 2.0, 2.5)]
    probes = probe_targets(ranges, 100)
    assert probes.shape == (100, 2) and len(np.unique(probes, axis=0)) == 100
    assert np.all(probes >= [-1.0, 2.0]) and np.all(probes <= [3.0, 2.5])
    assert np.array_equal(probes, probe_targets(ranges, 100))
    assert np.array_equal(probes[:10], probe_targets(ranges, 10))  # a prefix: same points
    unit = qmc.Halton(d=2, scramble=False).random(4)
    assert probes[0] == pytest.approx(unit[1] * [4.0, 0.5] + [-1.0, 2.0])
    # Each axis a van der Corput sequence: with the lower corner, 2^k (3^k) points are the
    # multiples of 2^-k (3^-k), each once.
    for axis, base in ((0, 2), (1, 3)):
        n = base ** 4
        u = (probe_targets(ranges, n - 1)[:, axis] - ranges[axis].lower) / (
            ranges[axis].upper - ranges[axis].lower)
        assert sorted(np.rint(u * n).tolist()) == list(range(1, n))
        assert np.allclose(u * n, np.rint(u * n), atol=1e-9)
    flat = probe_targets([TargetRange("a", 0.0, 1.0), TargetRange("b", 5.0, 5.0)], 20)
    assert np.all(flat[:, 1] == 5.0)


def test_replan_inside_then_verify(built: tuple[Path, dict, str], tmp_path: Path) -> None:
    folder, doc, _ = built
    target = doc["boxes"][0]["seed"]
    out = tmp_path / "replanned.json"
    sets = [f"--set={n}={v!r}" for n, v in target.items()]
    run = _motionspec("replan", str(folder), *sets, "-o", str(out))
    assert run.returncode == 0, run.stderr[-2000:]
    result = json.loads(out.read_text())
    assert result["kind"] == "replan" and result["certified"] is True
    assert result["certificate"]["by"] == "box"
    assert result["task"]["targets"]["ball.x"] == pytest.approx(target["ball.x"], abs=1e-12)
    # The certificate names a box file of the atlas, which verify replays.
    assert (out.parent / result["certificate"]["box_file"]).resolve().parent == \
        (folder / "boxes").resolve()
    check = _motionspec("verify", str(out), "--samples", "5000", "--box-motions", "0")
    assert check.returncode == 0, check.stdout[-2000:] + check.stderr[-2000:]
    assert "certified: true" in check.stdout


def test_replan_outside_exits_3(built: tuple[Path, dict, str], tmp_path: Path) -> None:
    folder, _, _ = built
    out = tmp_path / "replanned.json"
    run = _motionspec("replan", str(folder), "--set", "ball.x=1.6cm", "-o", str(out))
    assert run.returncode == 3, run.stderr[-2000:]
    errors = _error_lines(run)
    assert len(errors) == 1 and "nearest covered: ball.x = " in errors[0]
    assert not out.exists()


@pytest.mark.parametrize(("field", "value", "says"), [
    ("probes", 10 ** 12, "coverage.probes: 1000000000000 is more than 16 per grid target"),
    ("grid_targets", 10, "coverage.grid_targets: is 10, but the ranges' points give 9"),
    ("cells", 5, "coverage.cells: is 5, but the ranges' points give 4"),
])
def test_edited_counts_are_refused(built: tuple[Path, dict, str], tmp_path: Path,
                                   field: str, value: int, says: str) -> None:
    """An atlas.json whose counts disagree with its ranges (or would make a reader hold a
    trillion probes) is refused with one line, before any box is opened."""
    source, doc, _ = built
    folder = source.parent / f"edited-{field}"  # beside it: the relative paths stay valid
    subprocess.run(["cp", "-r", str(source), str(folder)], check=True)
    edited = json.loads((folder / "atlas.json").read_text())
    edited["coverage"][field] = value
    (folder / "atlas.json").write_text(json.dumps(edited))
    out = tmp_path / "replanned.json"
    target = doc["boxes"][0]["seed"]
    run = _motionspec("replan", str(folder), *[f"--set={n}={v!r}" for n, v in target.items()],
                      "-o", str(out), timeout=120)
    assert run.returncode == 2, run.stderr[-2000:]
    errors = _error_lines(run)
    assert len(errors) == 1 and says in errors[0], run.stderr
    assert not out.exists()


def test_too_many_grid_targets(tmp_path: Path) -> None:
    out = tmp_path / "atlas"
    run = _motionspec("atlas", str(KICK), *RANGES, "--grid", "5000", "-o", str(out),
                      timeout=120)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1, run.stderr
    assert "--grid: 25000000 grid targets in all: at most 1,000,000" in run.stderr
    assert not out.exists()


def test_show_draws_the_coverage_map(built: tuple[Path, dict, str], tmp_path: Path) -> None:
    folder, _, _ = built
    run = _motionspec("show", str(folder), "-o", str(tmp_path / "figs"), "--html",
                      str(tmp_path / "atlas.html"))
    assert run.returncode == 0, run.stderr[-2000:]
    assert (tmp_path / "figs" / "coverage.png").stat().st_size > 1000
    assert "data:image/png;base64," in (tmp_path / "atlas.html").read_text()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=20)


def test_resume_on_a_scheduler(built: tuple[Path, dict, str]) -> None:
    """An interrupted build (atlas.json gone, one box without its reach file, as if killed
    between the two writes) resumed on `dask scheduler` / `dask worker` on 127.0.0.1:
    finished boxes are skipped (their files untouched), the atlas comes out the same."""
    source, first, _ = built
    folder = source.parent / "resumed"  # beside it: the files' relative paths stay valid
    subprocess.run(["cp", "-r", str(source), str(folder)], check=True)
    (folder / "atlas.json").unlink()
    (folder / first["boxes"][0]["reach_file"]).unlink()
    boxes = {p: p.stat().st_mtime_ns for p in (folder / "boxes").glob("*.box.json")}
    dask = Path(sys.executable).with_name("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port",
                                  str(port), "--no-dashboard"], stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
    worker = None
    try:
        worker = subprocess.Popen([str(dask), "worker", address, "--nworkers", "2",
                                   "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the scheduler listens once it is up
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        run = _motionspec("atlas", str(KICK), *RANGES, *SMALL, "--scheduler", address,
                          "-o", str(folder))
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                _stop(proc)
    assert run.returncode == 0, run.stderr[-2000:]
    doc = json.loads((folder / "atlas.json").read_text())
    assert all(b["resumed"] for b in doc["boxes"])
    assert {p: p.stat().st_mtime_ns for p in (folder / "boxes").glob("*.box.json")} == boxes
    assert (folder / first["boxes"][0]["reach_file"]).is_file()
    assert [(b["key"], b["covered"]) for b in doc["boxes"]] == \
        [(b["key"], b["covered"]) for b in first["boxes"]]
    assert doc["coverage"] == first["coverage"]
    assert doc["build"]["scheduler"] == address


@pytest.mark.parametrize(("value", "says"), [
    ("ball.z=1cm..2cm", "unknown target 'ball.z'; valid targets: ball.height, ball.x"),
    ("ball.x=2cm..1cm", "is above HI"),
    ("ball.x=1deg..2deg", "angle unit"),
    ("ball.x=nan..1cm", "not a finite number"),
    ("ball.x=1cm", "is not NAME=LO..HI"),
])
def test_bad_range(value: str, says: str, tmp_path: Path) -> None:
    out = tmp_path / "atlas"
    run = _motionspec("atlas", str(KICK), "--range", value, "-o", str(out), timeout=120)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and says in run.stderr, run.stderr
    assert not out.exists()


def test_unknown_equality(tmp_path: Path) -> None:
    out = tmp_path / "atlas"
    run = _motionspec("atlas", str(KICK), *RANGES, "--equalities", "ball_kontact", "-o",
                      str(out), timeout=120)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "unknown equality 'ball_kontact'" in run.stderr
    assert not out.exists()


@pytest.mark.parametrize("value,says", [
    ("FOO[2]", "'FOO' is not a planned joint"),
    ("auto:x", "is not NAME[i], T or auto:K"),
])
def test_bad_box_parameters(value: str, says: str, tmp_path: Path) -> None:
    out = tmp_path / "atlas"
    run = _motionspec("atlas", str(KICK), *RANGES, "--parameters", value, "-o", str(out),
                      timeout=120)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and run.stderr.startswith("error: --parameters")
    assert says in run.stderr, run.stderr
    assert not out.exists()


def test_box_parameters_reach_the_seeds_box(tmp_path: Path) -> None:
    """``--parameters`` replaces the task's box parameters in every seed (in process here,
    as a worker runs it), and is part of the seed's key: a box of other parameters is
    another file."""
    from motionspec.atlas import build_seed
    from motionspec.result import read_json
    from motionspec.spec import load_task

    sha = load_task(KICK).sha256
    seed = {"ball.x": 0.01, "ball.height": 0.03}
    parameters = [{"joints": ["L_LAA_L_LFE_joint"], "index": 2},
                  {"joints": ["L_LR_L_LAA_joint"], "index": 2}]
    key = seed_key(sha, seed, ["ball_contact"], parameters)
    assert key != seed_key(sha, seed, ["ball_contact"])
    grid = [[0.01, 0.03]]
    record = build_seed({"task": str(KICK), "folder": str(tmp_path), "key": key, "seed": seed,
                         "initial": None, "box_seconds": 1.0,
                         "ranges": [["ball.x", 0.0, 0.02], ["ball.height", 0.02, 0.04]],
                         "grid": grid, "centres": [], "probes": [],
                         "equalities": ["ball_contact"],
                         "parameters": parameters})
    assert record["status"] == "box", record
    box = read_json(tmp_path / "boxes" / f"{key}.box.json")
    assert [p["label"] for p in box["inflate"]["parameters"]] == [
        "L_LAA_L_LFE_joint[2]", "L_LR_L_LAA_joint[2]"]
    assert record["covered"] == [0]  # the seed's own target, through the replayed box


def test_cover_solves_from_the_sub_box_holding_the_target() -> None:
    """Each target inside some sub-box's enclosure is solved once, from the centre of the
    sub-box that holds it nearest its middle (normalised over the ranges), or from X* if
    X* meets it already: the start ``Atlas.solve`` takes; one outside every enclosure
    costs no solve."""
    from types import SimpleNamespace

    from motionspec.atlas import cover

    # Sub-boxes overlap on a in [1, 1.2]; in normalised units (a over 10, b over 1) a
    # target at a = 1.15, b = 0.9 is nearer the second's middle (1.6, 0.5) than the
    # first's (0.6, 0.5) only because b does not count more than a.
    reach_doc = {"sub_boxes": {
        "outputs_lower": [[0.0, 0.0], [1.0, 0.0]], "outputs_upper": [[1.2, 1.0], [2.2, 1.0]],
        "parameters_lower": [[10.0], [20.0]], "parameters_upper": [[12.0], [22.0]]}}
    calls: list[tuple[float, float]] = []

    def solve(targets, x0=None):
        calls.append((targets["a"], float(x0[1])))
        return SimpleNamespace(ok=float(x0[1]) == 21.0 or targets["a"] < 0.7)

    def x_star_meets(targets):  # X* is the motion of a = 0.3, b = 0.5
        return abs(targets["a"] - 0.3) <= 1e-6 and abs(targets["b"] - 0.5) <= 1e-6

    replanner = SimpleNamespace(x_star=np.array([0.3, 11.0]), index=np.array([1]),
                                solve=solve, x_star_meets=x_star_meets)
    ranges = [TargetRange("a", 0.0, 10.0), TargetRange("b", 0.0, 1.0)]
    grid = np.array([[0.5, 0.5], [1.8, 0.5], [5.0, 0.5], [1.15, 0.9], [0.9, 0.5],
                     [0.3, 0.5]])
    assert cover(replanner, ranges, grid, reach_doc) == [0, 1, 3, 5]
    assert calls == [(0.5, 11.0), (1.8, 21.0), (1.15, 21.0), (0.9, 11.0), (0.3, 11.0)]
    assert replanner.x_star.tolist() == [0.3, 11.0]  # starts are copies


def test_seeds_follow_the_coverage() -> None:
    """Without coverage: the task's own target first, then far targets. With coverage: the
    targets where a box shaped like those built so far (shifted to the new seed) covers the
    most uncovered targets, warm-started from the box covering their nearest neighbour;
    a round's picks do not count the targets an earlier pick is expected to cover."""
    ranges = [TargetRange("a", 0.0, 1.0), TargetRange("b", 0.0, 1.0)]
    grid = grid_targets(ranges, [11, 11])  # index = 11 * ia + ib
    state = _State(grid, cell_centres(grid, [11, 11]), np.zeros((0, 2)))
    first = 60  # (0.5, 0.5)
    seeds = next_seeds(state, state.targets, first, 2)
    assert seeds[0] == (first, None) and seeds[1][1] is None
    assert np.max(np.abs(grid[seeds[1][0]] - grid[first])) >= 0.5
    state.tried.update(i for i, _ in seeds)
    # A box that covers its seed and the three targets below it in b (a wedge, as with
    # the kick speed held).
    state.add({"status": "box", "covered": [first - 3, first - 2, first - 1, first],
               "key": "k", "seed": {"a": 0.5, "b": 0.5}})
    seeds = next_seeds(state, state.targets, first, 2)
    assert all(source == 0 for _, source in seeds)
    picks = [i for i, _ in seeds]
    # Each pick's own column below it is uncovered (4 expected targets): not a target
    # right under the covered ones, whose shifted wedge would fall on covered ones.
    for i in picks:
        assert all(state.covered_by[j] < 0 for j in range(i - 3, i + 1)), i
    # The second pick does not expect the first pick's targets.
    a, b = picks
    assert not set(range(a - 3, a + 1)) & set(range(b - 3, b + 1))
    assert seeds == next_seeds(state, state.targets, first, 2)  # deterministic


def test_seed_keys() -> None:
    a = seed_key("0" * 64, {"ball.x": 0.01, "ball.height": 0.03})
    assert a != seed_key("0" * 64, {"ball.x": 0.01, "ball.height": 0.03}, ["ball_contact"])
    assert a == seed_key("0" * 64, {"ball.height": 0.03, "ball.x": 0.01})
    assert a != seed_key("0" * 64, {"ball.x": 0.01, "ball.height": 0.0300001})
    assert a != seed_key("1" * 64, {"ball.x": 0.01, "ball.height": 0.03})
