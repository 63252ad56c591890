"""The example plugin package (examples/plugin, distribution motionspec-capsules) end to end.

It is a separate distribution: these tests skip unless it is installed
(``.venv/bin/pip install -e examples/plugin``, which ``.ci/run`` does). They check the term
the way a user meets it: through its entry point, from a task file, by the CLI chain plan
(certified) -> inflate -> replan -> verify; and its soundness: the squared axis distance is
exact, and the interval and taylor enclosures of its certificate rows contain every sampled
value over (time interval) x (box of X).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from conftest import ROOT, certificate_rows
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from typer.testing import CliRunner

capsules = pytest.importorskip(
    "motionspec_capsules",
    reason="the example plugin is not installed: .venv/bin/pip install -e examples/plugin")

from motionspec import registry  # noqa: E402
from motionspec.backends.interval import IntervalBackend  # noqa: E402
from motionspec.backends.taylor import TaylorBackend  # noqa: E402
from motionspec.cli import app  # noqa: E402
from motionspec.evaluate import state_values  # noqa: E402
from motionspec.sip.problem import compile_task  # noqa: E402
from motionspec.spec import load_task  # noqa: E402

TASK = ROOT / "examples" / "plugin" / "tasks" / "hoap3_cross_kick.yaml"
FIXTURE_OK = [HealthCheck.function_scoped_fixture]
# The term of the example task, as written there (for the copies below).
TERM_START = "  - name: self_collision\n"


def _cli(*args: str) -> tuple[int, str]:
    run = CliRunner().invoke(app, [str(a) for a in args])
    return run.exit_code, run.stdout + run.stderr


def _task_variant(folder: Path, old: str, new: str, name: str) -> Path:
    """The example task in ``folder`` (robot path made absolute), ``old`` replaced once."""
    text = TASK.read_text(encoding="utf-8")
    robot = "robot: ../../../robots/hoap3/hoap3.yaml"
    assert text.count(robot) == 1 and text.count(old) == 1, "test bug: task text changed"
    text = text.replace(robot, f"robot: {(ROOT / 'robots' / 'hoap3' / 'hoap3.yaml').as_posix()}")
    path = folder / name
    path.write_text(text.replace(old, new), encoding="utf-8")
    return path


def _without_term(folder: Path) -> Path:
    """The example task without its capsule_distance term (the term is the file's last
    inequality, up to ``backend:``)."""
    text = TASK.read_text(encoding="utf-8")
    term = text[text.index(TERM_START):text.index("backend:")]
    return _task_variant(folder, term, "", "no_capsules.yaml")


def _gaps(problem, x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(len(s), pairs) gaps (m) of the task's capsule_distance term, by float evaluation."""
    term = next(t for t in problem.pointwise if t.type == "capsule_distance")
    return state_values(problem, x, s)[term.label]


# --------------------------------------------------------------------------- the package


def test_the_entry_point_provides_the_term():
    points = {ep.name: ep for ep in registry.entry_points(group="motionspec.constraints")}
    assert points["capsule_distance"].dist.name == "motionspec-capsules"
    assert registry.constraints().get("capsule_distance") is capsules.CapsuleDistance


def _brute_distance_squared(a1, u, a2, v) -> float:
    """min over the unit square of |a1 + s u - a2 - t v|^2: a fine grid, then a bounded
    local solve from its best point (the function is a convex quadratic)."""
    grid = np.linspace(0.0, 1.0, 201)
    diff = (a1 - a2)[None, None, :] + grid[:, None, None] * u - grid[None, :, None] * v
    d2 = (diff ** 2).sum(-1)
    i, j = np.unravel_index(np.argmin(d2), d2.shape)
    res = minimize(lambda p: float(np.sum((a1 + p[0] * u - a2 - p[1] * v) ** 2)),
                   [grid[i], grid[j]], bounds=[(0, 1), (0, 1)], method="L-BFGS-B",
                   options={"ftol": 1e-15, "gtol": 1e-12})
    return min(float(d2.min()), float(res.fun))


_VEC = st.lists(st.floats(-1, 1, allow_subnormal=False), min_size=3, max_size=3).map(np.array)


@settings(max_examples=200, deadline=None)
@given(a1=_VEC, u=_VEC, a2=_VEC, v=_VEC, shape=st.sampled_from(["any", "parallel", "sphere"]),
       guard=st.booleans())
def test_segment_distance_is_the_minimum_over_both_segments(a1, u, a2, v, shape, guard):
    """Exact, segments in any position, a sphere (zero-length axis) too; parallel axes in
    the float form (``guard``), which the certificate form leaves to the interval engine
    (a division by 0 there: no bound)."""
    if shape == "parallel":
        v = -0.7 * u
    elif shape == "sphere":
        u = np.zeros(3)
    uu, vv = float(u @ u), float(v @ v)
    if 0.0 < min(uu, vv) < 1e-8:  # capsule axes are 0 (a sphere) or at least 0.1 mm long
        return
    if not guard and uu * vv > 0 and float(np.cross(u, v) @ np.cross(u, v)) <= 1e-6 * uu * vv:
        return
    x = ca.SX.sym("x", 12)
    d2 = capsules.segment_distance_squared(x[0:3], x[3:6], x[6:9], x[9:12], uu, vv, guard)
    got = float(ca.Function("d2", [x], [d2])(np.r_[a1, u, a2, v]))
    scale = max(1.0, float(np.abs(np.r_[a1, u, a2, v]).max())) ** 2
    assert got == pytest.approx(_brute_distance_squared(a1, u, a2, v), abs=1e-9 * scale)
    if shape == "any" and not guard and uu > 0 and vv > 0:
        # The certificate's division-free interior row is det^2 (reach^2 - interior).
        candidates, _ = capsules.distance_candidates(x[0:3], x[3:6], x[6:9], x[9:12], uu, vv)
        row = capsules.interior_row(x[0:3], x[3:6], x[6:9], x[9:12], uu, vv, 0.25)
        both = ca.Function("rows", [x], [row, dict(candidates)["interior"]])
        row_value, interior = (float(o) for o in both(np.r_[a1, u, a2, v]))
        det = float(np.cross(u, v) @ np.cross(u, v))
        assert row_value == pytest.approx(det * det * (0.25 - interior), rel=1e-9,
                                          abs=1e-12 * scale ** 4)


def test_bad_plugin_input_is_one_line_naming_file_line_and_field(tmp_path):
    cases = {
        "unknown capsule": ("pairs: [[swing_foot, support_shin], [swing_foot, support_foot]]",
                            "pairs: [[swing_foot, support_shin], [swing_foot, support_fot]]",
                            "pairs[1][1]: unknown capsule 'support_fot'; did you mean "
                            "'support_foot'?"),
        "negative radius": ("[-10.5 cm, 0, 0], radius: 2 cm", "[-10.5 cm, 0, 0], radius: -2 cm",
                            "support_shin.radius"),
        "missing unit": ("min_distance: 5 mm", "min_distance: '5'", "'5' has no unit"),
        "wrong unit": ("min_distance: 5 mm", "min_distance: 5 kg", "a length is expected"),
        "unknown frame": ("frame: R_KN,", "frame: R_KNEE,", "capsules.support_shin.frame"),
        "same frame": ("swing_foot: {frame: L_SOLE,", "swing_foot: {frame: R_SOLE,",
                       "are both on frame 'R_SOLE'"),
    }
    lines = TASK.read_text(encoding="utf-8").splitlines()
    first = lines.index(TERM_START.rstrip("\n")) + 1  # the term's lines, 1-based
    last = next(n for n, text in enumerate(lines, 1) if text.startswith("backend:")) - 1
    for k, (old, new, expected) in enumerate(cases.values()):
        task = _task_variant(tmp_path, old, new, f"bad{k}.yaml")
        code, out = _cli("validate", task)
        assert code == 2, out
        message = out.strip()
        assert len(message.splitlines()) == 1, message
        # The field's own line for schema errors, the term's for the term's own checks.
        where = re.search(rf"{re.escape(task.name)}:(\d+): inequalities\[4\]", message)
        assert where and first <= int(where.group(1)) <= last, message
        assert expected in message, message


# --------------------------------------------------------------------------- end to end


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``motionspec plan`` of the example task: solved, then certified by taylor."""
    out = tmp_path_factory.mktemp("plugin") / "plan.json"
    code, text = _cli("plan", TASK, "-o", out)
    assert code == 0, text
    return out


@pytest.fixture(scope="module")
def chain(planned: Path) -> dict[str, Path]:
    """... -> inflate (the task's 20 s budget) -> replan, by the CLI.

    The box is whatever the budget certifies: on a loaded 2-core machine the budget can end
    at delta 0 (X* alone certified), so the replan asks for the closest reachable targets.
    """
    files = {"plan": planned, "box": planned.with_name("box.json"),
             "replan": planned.with_name("replan.json")}
    code, out = _cli("inflate", files["plan"], "-o", files["box"])
    assert code == 0, out
    box = json.loads(files["box"].read_text(encoding="utf-8"))
    assert box["certified"] is True and box["inflate"]["delta"] >= 0
    code, out = _cli("replan", files["box"], "--set", "ball.x=8.05cm", "--closest",
                     "-o", files["replan"])
    assert code == 0, out
    return files


def test_the_plan_is_certified_and_records_the_plugin(planned):
    doc = json.loads(planned.read_text(encoding="utf-8"))
    assert doc["certified"] is True
    assert doc["certificate"]["families"]["collision"] <= 0.0
    terms = {t["type"]: t for t in doc["task"]["terms"]}
    assert terms["capsule_distance"]["distribution"] == "motionspec-capsules"
    assert terms["joint_torque"]["distribution"] == "motionspec"
    # Dense sampling agrees: every gap at least min_distance.
    problem = compile_task(load_task(TASK))
    gaps = _gaps(problem, np.asarray(doc["decision"]["x"]), np.linspace(0, 1, 20_001))
    assert gaps.min() >= 0.005


def test_verify_re_checks_the_capsule_term(chain):
    for name in ("plan", "box", "replan"):
        code, out = _cli("verify", chain[name], "--samples", "5000", "--box-motions", "10")
        assert code == 0, out
        assert "self_collision" in out, out


def test_without_the_term_the_kick_goes_through_the_support_leg(tmp_path):
    """The same task without capsule_distance: its (grid) plan's swing foot comes closer to
    the support leg than min_distance, on dense samples: the term is what keeps them apart."""
    task = _without_term(tmp_path)
    out_file = tmp_path / "no_capsules.json"
    code, out = _cli("plan", task, "--backend", "grid", "-o", out_file)
    assert code == 0, out
    x = np.asarray(json.loads(out_file.read_text(encoding="utf-8"))["decision"]["x"])
    problem = compile_task(load_task(TASK))  # the term is evaluated, not planned with
    gaps = _gaps(problem, x, np.linspace(0, 1, 20_001))
    assert gaps.min() < 0.005
    assert gaps[:, 0].min() < 0.0  # the swing foot passes through the support shin


def test_a_result_whose_plugin_is_missing_names_the_distribution(planned, monkeypatch,
                                                                 tmp_path):
    """verify of a result planned with the plugin, where the plugin is not installed: exit 2,
    the distribution to install named; with the task file gone too (the embedded task)."""
    real = registry.entry_points

    def without_capsules(**kwargs):
        return [ep for ep in real(**kwargs) if ep.name != "capsule_distance"]

    monkeypatch.setattr(registry, "entry_points", without_capsules)
    code, out = _cli("verify", planned)
    assert code == 2, out
    assert "capsule_distance" in out and "pip install 'motionspec-capsules==0.1.0'" in out, out
    doc = json.loads(planned.read_text(encoding="utf-8"))
    doc["task"]["file"] = str(tmp_path / "gone.yaml")
    moved = tmp_path / "moved.json"
    moved.write_text(json.dumps(doc), encoding="utf-8")
    code, out = _cli("verify", moved)
    assert code == 2 and "pip install 'motionspec-capsules==0.1.0'" in out, out


# --------------------------------------------------------------------------- soundness


@pytest.fixture(scope="module")
def enclosing(planned):
    problem = compile_task(load_task(TASK))
    x = np.asarray(json.loads(planned.read_text(encoding="utf-8"))["decision"]["x"])
    _, meta = problem.certificate_function
    rows = [r for r, label in enumerate(meta.labels) if "gap >=" in label]
    assert len(rows) == 2 * 5  # two pairs, five candidates each
    return problem, x, rows, {"interval": IntervalBackend(problem),
                              "taylor": TaylorBackend(problem)}


@settings(max_examples=30, deadline=None, suppress_health_check=FIXTURE_OK)
@given(span=st.integers(0, 3), a=st.floats(0, 1), width=st.floats(1e-4, 0.1),
       radius=st.floats(0, 2e-2), moving=st.integers(1, 8), seed=st.integers(0, 2**31 - 1),
       backend=st.sampled_from(["interval", "taylor"]))
def test_enclosures_of_the_capsule_rows_contain_samples(enclosing, span, a, width, radius,
                                                        moving, seed, backend):
    """(time interval) x (box of ``moving`` coefficients, half-width ``radius`` rad): every
    sampled motion and instant lies inside the enclosure of both capsule rows."""
    problem, x0, rows, backends = enclosing
    rng = np.random.default_rng(seed)
    axes = rng.choice(np.arange(1, len(x0)), size=moving, replace=False)
    x_lo, x_hi = x0.copy(), x0.copy()
    x_lo[axes] -= radius
    x_hi[axes] += radius
    lo, hi = problem.basis.spans[span]
    s_lo = lo + a * (hi - lo) * (1 - width)
    s_hi = min(hi, s_lo + width * (hi - lo))
    enc = backends[backend].enclose(x_lo, x_hi, np.array([[s_lo, s_hi]]))
    for corner in range(6):
        x = x0.copy()
        x[axes] = (x_lo[axes] if corner == 0 else x_hi[axes] if corner == 1
                   else rng.uniform(x_lo[axes], x_hi[axes]))
        s = np.concatenate([[s_lo, s_hi], rng.uniform(s_lo, s_hi, 40)])
        values = certificate_rows(problem, x, s)[:, rows]
        assert np.all(values >= enc.lower[0, rows]), (values.min(0), enc.lower[0, rows])
        assert np.all(values <= enc.upper[0, rows]), (values.max(0), enc.upper[0, rows])


def test_taylor_encloses_the_binding_capsule_row_tightly(enclosing):
    """Around the plan's instant of smallest margin, on an interval of 1e-3 in s, taylor
    over-estimates the binding row by less than 0.1 mm as a gap (1/20 of the task's
    plan_margin): a plan that holds min_distance is certified without deep bisection."""
    problem, x, rows, backends = enclosing
    _, meta = problem.certificate_function
    scale = np.array([meta.scale[r] for r in rows])  # row unit -> m of gap (about)
    s = np.linspace(0, 1, 20_001)
    g = certificate_rows(problem, x, s)[:, rows] * scale
    k, r = np.unravel_index(np.argmax(g), g.shape)
    s0 = float(s[k])
    lo, hi = next(span for span in problem.basis.spans if span[0] <= s0 <= span[1])
    iv = np.array([[max(lo, s0 - 5e-4), min(hi, s0 + 5e-4)]])
    enc = backends["taylor"].enclose(x, x, iv)
    dense = certificate_rows(problem, x, np.linspace(iv[0, 0], iv[0, 1], 2001))[:, rows].max(axis=0)
    excess_as_gap = (enc.upper[0, rows[r]] - dense[r]) * scale[r]
    assert 0 <= excess_as_gap < 1e-4, (meta.labels[rows[r]], excess_as_gap)
