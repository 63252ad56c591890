"""motionspec simulate: the MuJoCo model transfer, a plan that stands, a plan whose ZMP
leaves the sole, the report and its figure, and bad input.

The plan that stands is a frozen copy of the bundled step's plan (``tests/data/sim``: no
planning here); the plan whose ZMP leaves the sole is the same motion played 2.9 times
faster (T = 0.34 s instead of 1 s), which the test first shows to push the planned ZMP more
than 1 cm outside the sole. Runs use dt 0.5 ms and short holds to stay within seconds.
"""

from __future__ import annotations

import json
from importlib import metadata
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.motion import Motion
from motionspec.result import urdf_of
from motionspec.robot.model import load_robot_model
from motionspec.simulate.model import ModelOptions, build_model, check_transfer
from motionspec.spec import load_robot

ROOT = Path(__file__).resolve().parents[1]
STEP = ROOT / "tests" / "data" / "sim" / "hoap3_step_plan.json"
HOAP3 = ROOT / "robots" / "hoap3" / "hoap3.yaml"
G1 = ROOT / "robots" / "g1" / "g1.yaml"
SCHEMA = ROOT / "schemas" / "simulation.schema.json"
FAST = ["--dt", "0.5 ms", "--hold", "0.2 s", "--settle", "0.1 s"]


def _g1_installed() -> bool:
    try:
        metadata.version("example-robot-data")
    except metadata.PackageNotFoundError:
        return False
    return True


def invoke(*args: str):
    return CliRunner().invoke(app, list(args))


def one_line(text: str) -> str:
    lines = [line for line in text.splitlines() if line.strip()]
    assert len(lines) == 1, text
    return lines[0]


def _step_doc() -> dict:
    """The step plan's document with its URDF and task paths absolute (for copies in tmp)."""
    doc = json.loads(STEP.read_text())
    doc["robot"]["urdf"] = str((STEP.parent / doc["robot"]["urdf"]).resolve())
    doc["task"]["file"] = str((STEP.parent / doc["task"]["file"]).resolve())
    return doc


def _synthetic(robot_file: Path, support: str, planned: list[str], seed: int,
               lock_shift: float = 0.0):
    """A random smooth motion of ``planned`` (every other joint at the robot file's posture)
    as a Motion, and the MuJoCo model built for it; ``lock_shift`` moves every locked joint
    of the MuJoCo model (not of the motion) by that angle."""
    spec = load_robot(robot_file)
    robot = load_robot_model(spec)
    rest = robot.neutral_posture()
    locked = {j: rest[j] for j in robot.joint_names if j not in planned}
    rng = np.random.default_rng(seed)
    ctrl = np.array([rest[j] + rng.uniform(-0.15, 0.15, 9) for j in planned])
    frames = [{"name": f.name, "parent": f.parent, "xyz": list(f.xyz), "rpy": list(f.rpy)}
              for f in spec.frames]
    doc = {"robot": {"name": spec.name, "urdf": str(spec.urdf), "support_frame": support,
                     "locked": locked, "extra_frames": frames},
           "trajectory": {"joints": planned, "degree": 5,
                          "knots": [0.0] * 6 + [0.25, 0.5, 0.75] + [1.0] * 6,
                          "control_points": ctrl.tolist(), "duration": 0.6}}
    motion = Motion.from_document(doc, "synthetic")
    foot = next(f for f in spec.feet.values() if f.frame == support)
    sim = build_model(spec.urdf, motion.joints, {j: v + lock_shift for j, v in locked.items()},
                      spec.frames, foot, tuple(spec.feet.values()), [], ModelOptions())
    total = sum(inertia.mass for inertia in robot.model.inertias)
    return motion, sim, total


# --- the model transfer ------------------------------------------------------------------------


def test_transfer_reproduces_the_planned_torques_and_zmp_of_the_step_plan() -> None:
    motion = Motion.from_file(STEP)
    spec = load_robot(HOAP3)
    foot = spec.feet["right"]
    sim = build_model(urdf_of(motion.doc, STEP), motion.joints, motion.doc["robot"]["locked"],
                      (), foot, tuple(spec.feet.values()), [], ModelOptions())
    check = check_transfer(sim, motion, instants=21)
    assert check.ok
    assert check.torque_relative <= 1e-9 and check.zmp_relative <= 1e-9
    assert check.wrench_relative <= 1e-9


@pytest.mark.parametrize("support", ["R_SOLE", "L_SOLE"])
def test_transfer_hoap3_random_motion_of_legs_and_an_arm(support: str) -> None:
    spec = load_robot(HOAP3)
    planned = [*spec.groups["legs"], "CHEST_R_SFE_joint", "WAIST_CHEST_joint"]
    motion, sim, mass = _synthetic(HOAP3, support, planned, seed=3)
    check = check_transfer(sim, motion)
    assert check.ok, check
    assert check.mass == pytest.approx(mass, rel=1e-12)  # the URDF's masses, no more


def test_transfer_fails_when_the_locked_joints_differ() -> None:
    spec = load_robot(HOAP3)
    motion, sim, _ = _synthetic(HOAP3, "R_SOLE", list(spec.groups["legs"]), seed=4,
                                lock_shift=0.2)
    check = check_transfer(sim, motion)
    assert not check.ok and check.torque_relative > 1e-4


@pytest.mark.skipif(not _g1_installed(), reason="example-robot-data (the G1 URDF) missing")
def test_transfer_g1_with_its_meshes_dropped() -> None:
    spec = load_robot(G1)
    planned = [*spec.groups["right_leg"], *spec.groups["left_leg"], *spec.groups["waist"]]
    motion, sim, mass = _synthetic(G1, "right_sole", planned, seed=5)
    assert sim.model.ngeom == 1 + len(spec.feet)  # the floor and the sole boxes, no mesh
    assert sim.model.nmesh == 0
    check = check_transfer(sim, motion)
    assert check.ok, check
    assert check.mass == pytest.approx(mass, rel=1e-12)


# --- simulating --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def step_report(tmp_path_factory: pytest.TempPathFactory):
    """``motionspec simulate`` of the step plan, once per module: the run and its report."""
    out = tmp_path_factory.mktemp("sim") / "sim.json"
    return invoke("simulate", str(STEP), "-o", str(out), "-q", *FAST), out


def test_the_step_plan_stands(step_report) -> None:
    run, out = step_report
    assert run.exit_code == 0, run.stdout + run.stderr
    assert "simulation: ok" in run.stdout
    doc = json.loads(out.read_text())
    jsonschema.Draft202012Validator(json.loads(SCHEMA.read_text())).validate(doc)
    assert doc["ok"] and doc["exit_code"] == 0 and doc["transfer"]["ok"]
    x = doc["runs"][0]
    assert not x["fell"] and x["edge_time"] == 0.0
    # The marks: tilt <= 0.5 deg, slip <= 1 mm, CoP within 5 mm of the planned ZMP
    # where the plan's contact model holds (the support sole alone on the floor), the
    # sole within 2 mm of the lift-off and landing spots (the landing funnel's doing).
    assert x["tilt_max"] <= 0.5 and x["slip_max"] <= 1e-3
    assert x["cop_error_single_max"] <= 5e-3
    assert {f["name"] for f in x["frames"]} == {"lift_off", "landing"}
    assert all(f["error"] <= 2e-3 for f in x["frames"])
    # The swing sole meets the floor before T (the support sole sinks into the compliant
    # floor, the PD lags); the CoP of both soles then leaves the single-support ZMP.
    assert x["touch_first"] is not None and x["touch_first"] < x["duration"]
    assert x["touch_force_max"] > 0 and x["cop_error_touch_max"] >= x["cop_error_single_max"]
    assert len(x["series"]["t"]) == len(x["series"]["cop_x"]) > 100


def test_a_plan_whose_zmp_leaves_the_sole_rocks_or_falls(tmp_path: Path) -> None:
    doc = _step_doc()
    doc["trajectory"]["duration"] = doc["decision"]["x"][0] = 0.34  # 2.9 times faster
    fast = tmp_path / "fast.json"
    fast.write_text(json.dumps(doc))
    # Honest about the input: the planned ZMP of this motion leaves the sole by > 1 cm.
    _, _, zmp = Motion.from_file(fast).dynamics_at(np.linspace(0.0, 1.0, 2001))
    sole = doc["limits"]["zmp"]
    outside = max(np.max(zmp[0] - sole["x"][1]), np.max(sole["x"][0] - zmp[0]),
                  np.max(zmp[1] - sole["y"][1]), np.max(sole["y"][0] - zmp[1]))
    assert outside > 0.01
    out = tmp_path / "sim.json"
    run = invoke("simulate", str(fast), "-o", str(out), "-q", *FAST)
    assert run.exit_code == 1, run.stdout + run.stderr
    assert "rocked onto an edge" in run.stdout or "fell at" in run.stdout
    report = json.loads(out.read_text())
    assert report["exit_code"] == 1 and not report["ok"]
    assert report["runs"][0]["edge_time"] > 0.01 or report["runs"][0]["fell"]


def test_a_box_simulates_x_star_and_samples(tmp_path: Path) -> None:
    doc = _step_doc()
    cp = doc["trajectory"]["control_points"][2][4]  # right hip pitch, free coefficient 2
    doc["kind"] = "box"
    doc["box"] = {"parameters": [{"joint": doc["trajectory"]["joints"][2], "index": 4,
                                  "lower": cp - 0.005, "upper": cp + 0.005}]}
    box = tmp_path / "box.json"
    box.write_text(json.dumps(doc))
    out = tmp_path / "sim.json"
    run = invoke("simulate", str(box), "--samples", "2", "-o", str(out), "-q",
                 "--dt", "1 ms", "--hold", "0", "--settle", "0.05 s")
    report = json.loads(out.read_text())
    assert [r["label"] for r in report["runs"]] == ["X*", "sample 1", "sample 2"]
    assert "series" in report["runs"][0] and "series" not in report["runs"][1]
    assert run.exit_code == report["exit_code"]


def test_show_draws_the_simulation_and_refuses_another_results_report(
        step_report, tmp_path: Path) -> None:
    from motionspec.errors import SpecError
    from motionspec.show.simulation import fig_simulation, read_sim

    _, out = step_report
    fig = fig_simulation(read_sim(out, STEP))
    assert len(fig.axes) == 3
    other = tmp_path / "other.json"
    other.write_text(STEP.read_text() + " ")
    with pytest.raises(SpecError, match="a simulation of"):
        read_sim(out, other)


# --- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("flags", "says"), [
    (["--controller", "pid"], "is not a controller"),
    (["--kp", "-1"], "--kp"),
    (["--kd", "stiff"], "is not a number"),
    (["--dt", "-0.25 ms"], "--dt"),
    (["--friction", "0"], "--friction"),
    (["--hold", "-1 s"], "--hold"),
    (["--samples", "2"], "no box to sample"),
])
def test_bad_flags_are_one_line_exit_2_nothing_written(tmp_path: Path, flags, says) -> None:
    out = tmp_path / "sim.json"
    run = invoke("simulate", str(STEP), "-o", str(out), *flags)
    assert run.exit_code == 2, run.stdout + run.stderr
    assert says in one_line(run.stderr)
    assert not out.exists()


def _robot_copy(tmp_path: Path, feet: str, name: str = "hoap3") -> Path:
    urdf = ROOT / "robots" / "hoap3" / "hoap3.urdf"
    text = HOAP3.read_text()
    body = text[text.index("groups:"):]
    path = tmp_path / "robot.yaml"
    path.write_text(f"name: {name}\nurdf: {urdf}\nfeet:\n{feet}\n{body}")
    return path


def test_no_sole_rectangle_for_the_support_is_exit_2(tmp_path: Path) -> None:
    robot = _robot_copy(tmp_path, "  left: {frame: L_SOLE, x: [-0.054, 0.054], "
                                  "y: [-0.0365, 0.0365]}")
    out = tmp_path / "sim.json"
    run = invoke("simulate", str(STEP), "--robot", str(robot), "-o", str(out))
    assert run.exit_code == 2, run.stdout + run.stderr
    assert "no sole rectangle for the support frame 'R_SOLE'" in one_line(run.stderr)
    assert not out.exists()


def test_a_result_of_another_robot_is_exit_2(tmp_path: Path) -> None:
    robot = _robot_copy(tmp_path, "  right: {frame: R_SOLE, x: [-0.054, 0.054], "
                                  "y: [-0.0365, 0.0365]}", name="other")
    out = tmp_path / "sim.json"
    run = invoke("simulate", str(STEP), "--robot", str(robot), "-o", str(out))
    assert run.exit_code == 2, run.stdout + run.stderr
    assert "a result of robot 'hoap3'" in one_line(run.stderr)
    assert not out.exists()


def test_the_3d_view_draws_the_floor_at_the_support_sole_plane() -> None:
    import meshcat

    from motionspec.show.figures import load
    from motionspec.show.scene import Recorder, build

    recorder = Recorder()
    build(meshcat.Visualizer(window=recorder), load(STEP, box_motions=0))
    task = recorder.tree["meshcat"]["task"]
    assert "floor" in task and "support_sole" in task
    assert task["floor"].object is not None


def test_transfer_of_a_robot_added_by_a_robot_file_alone(tmp_path: Path) -> None:
    # A robot motionspec has never seen: a URDF and a robot file in a folder of their own.
    (tmp_path / "walker.urdf").write_bytes((ROOT / "robots" / "hoap3" / "hoap3.urdf")
                                           .read_bytes())
    text = HOAP3.read_text()
    robot = tmp_path / "walker.yaml"
    robot.write_text("name: walker\nurdf: walker.urdf\n" + text[text.index("feet:"):])
    motion, sim, mass = _synthetic(robot, "L_SOLE", list(load_robot(robot).groups["legs"]),
                                   seed=6)
    check = check_transfer(sim, motion)
    assert check.ok, check
    assert check.mass == pytest.approx(mass, rel=1e-12)


def test_a_model_that_does_not_transfer_is_one_line_exit_1(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    import motionspec.simulate as simulate_module

    original = simulate_module.check_transfer
    # Tolerance 0: MuJoCo's 1e-14 round-off now counts as a model that does not transfer.
    monkeypatch.setattr(simulate_module, "check_transfer",
                        lambda sim, motion: original(sim, motion, tolerance=0.0))
    out = tmp_path / "sim.json"
    run = invoke("simulate", str(STEP), "-o", str(out), "-q")
    assert run.exit_code == 1, run.stdout + run.stderr
    assert "does not reproduce the plan" in one_line(run.stderr)
    assert not out.exists()
