"""The floor, the contact wrench cone, ``ground:`` and the standing-posture check.

- The closed-form contact wrench cone rows against its definition (a linear program over
  the four corner forces, each in its friction pyramid) and, on the planned kick, against
  the ground wrench of pinocchio's RNEA on the free-flyer model (the absolute values
  computed directly, not split); the certificate's bounds contain the dense samples.
- The floor's corner heights against pinocchio's frame placements; the old kick (its sole
  pitched into the floor) refused by the certificate, naming the floor term.
- ``ground:`` and ``friction:`` keys, good and bad (one line, exit 2); a posture whose centre
  of mass is off the support sole refused by ``validate`` before any solve.
"""

from __future__ import annotations

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog
from test_dynamics import reference
from typer.testing import CliRunner

from motionspec.cli import app
from motionspec.constraints.base import State
from motionspec.constraints.contact_wrench import ContactWrench, cwc_rows
from motionspec.constraints.floor import Floor
from motionspec.errors import SpecError
from motionspec.motion import Motion
from motionspec.sip.problem import compile_task
from motionspec.spec.loader import load_task

ROOT = Path(__file__).resolve().parents[1]
KICK = ROOT / "tasks" / "hoap3_kick.yaml"
ROBOT = ROOT / "robots" / "hoap3" / "hoap3.yaml"
URDF = ROOT / "robots" / "hoap3" / "hoap3.urdf"
OLD_KICK_X = ROOT / "tests" / "data" / "old_kick_x.json"


def _rows(half_x: float, half_y: float, mu: float) -> ca.Function:
    w = ca.SX.sym("w", 6)
    rows, _, _ = cwc_rows(w, half_x, half_y, mu)
    return ca.Function("cwc", [w], [ca.vertcat(*rows)])


def _in_cone_lp(wrench: np.ndarray, half_x: float, half_y: float, mu: float) -> bool:
    """Whether four corner forces, each in its Coulomb pyramid, sum to ``wrench`` about the
    rectangle's centre (the cone's definition)."""
    corners = [(sx * half_x, sy * half_y) for sx in (1, -1) for sy in (1, -1)]
    a_eq = np.zeros((6, 12))
    for i, (x, y) in enumerate(corners):
        fx, fy, fz = 3 * i, 3 * i + 1, 3 * i + 2
        a_eq[0, fx] = a_eq[1, fy] = a_eq[2, fz] = 1.0
        a_eq[3, fz] = y  # tau = p x f with p = (x, y, 0)
        a_eq[4, fz] = -x
        a_eq[5, fy], a_eq[5, fx] = x, -y
    a_ub, b_ub = [], []
    for i in range(4):
        for k in (0, 1):
            for sign in (1.0, -1.0):
                row = np.zeros(12)
                row[3 * i + k], row[3 * i + 2] = sign, -mu
                a_ub.append(row)
                b_ub.append(0.0)
    res = linprog(np.zeros(12), A_ub=np.array(a_ub), b_ub=b_ub, A_eq=a_eq, b_eq=wrench,
                  bounds=[(None, None)] * 12, method="highs")
    return res.status == 0


@pytest.mark.parametrize("half_x,half_y,mu", [(0.054, 0.0365, 0.8), (0.085, 0.025, 0.3)])
def test_cwc_rows_are_the_cone_of_the_corner_forces(half_x, half_y, mu) -> None:
    rows = _rows(half_x, half_y, mu)
    rng = np.random.default_rng(3)
    inside = outside = 0
    for _ in range(600):
        fz = rng.uniform(1.0, 100.0)
        scale = np.array([mu, mu, 1.0, half_y, half_x, mu * (half_x + half_y)]) * fz
        w = rng.uniform(-1.2, 1.2, 6) * scale
        w[2] = fz
        g = np.asarray(rows(w)).ravel()
        worst = g.max() / fz  # rows are homogeneous of degree 1 in the wrench
        if abs(worst) < 1e-6:
            continue  # on the cone's boundary: either answer is right
        feasible = _in_cone_lp(w, half_x, half_y, mu)
        assert feasible == (worst < 0), (w, g)
        inside += feasible
        outside += not feasible
    assert inside > 50 and outside > 50  # both sides of the cone were exercised


def _abs_form(w: np.ndarray, half_x: float, half_y: float, mu: float) -> np.ndarray:
    """The paper's formulae with absolute values, as written, one value per kind of row:
    friction x, y, tilt x, y, tau_min - tau_z, tau_z - tau_max (each <= 0 inside)."""
    fx, fy, fz, tx, ty, tz = w
    tau_min = (-mu * (half_x + half_y) * fz + abs(half_y * fx - mu * tx)
               + abs(half_x * fy - mu * ty))
    tau_max = (mu * (half_x + half_y) * fz - abs(half_y * fx + mu * tx)
               - abs(half_x * fy + mu * ty))
    return np.array([abs(fx) - mu * fz, abs(fy) - mu * fz, abs(tx) - half_y * fz,
                     abs(ty) - half_x * fz, tau_min - tz, tz - tau_max])


def _term(problem, cls):
    return next(t for t in problem.inequalities if isinstance(t, cls))


def _values(problem, term) -> ca.Function:
    state = State.symbols(problem.dynamics)
    return ca.Function("v", [state.q, state.qd, state.qdd], [term.state_values(state)])


def test_contact_wrench_against_pinocchio_and_the_certificate(kick_plan) -> None:
    path, doc, _ = kick_plan
    problem = compile_task(load_task(KICK))
    term = _term(problem, ContactWrench)
    assert term.mu == pytest.approx(0.8)  # robots/hoap3/hoap3.yaml: friction
    half_x, half_y = term.half
    values = _values(problem, term)
    motion = Motion.from_file(path)
    s = np.linspace(0.0, 1.0, 41)
    q, qd, qdd = motion.state(s)
    planned = list(problem.joints)
    posture = problem.robot.neutral_posture()
    kinds = ["friction", "friction", "tilt", "tilt", "friction", "friction", "tilt", "tilt"]
    kinds += ["yaw"] * 8
    sampled = np.full(len(term.components), -np.inf)
    for k in range(len(s)):
        _, w_ref = reference(URDF, "R_SOLE", planned, posture, q[:, k], qd[:, k], qdd[:, k])
        g = np.asarray(values(q[:, k], qd[:, k], qdd[:, k])).ravel()
        sampled = np.maximum(sampled, g)
        direct = _abs_form(w_ref, half_x, half_y, term.mu)
        # Each absolute-value form is the largest of its split rows.
        split = [max(g[0], g[4]), max(g[1], g[5]), max(g[2], g[6]), max(g[3], g[7]),
                 g[8::2].max(), g[9::2].max()]
        np.testing.assert_allclose(split, direct, atol=1e-8)
    assert kinds.count("yaw") == 8 and (sampled < 0).all()  # the kick stays in its cone
    bounds = {c["component"]: c["max_upper_bound"] for c in doc["certificate"]["constraints"]}
    for name, value in zip(term.components, sampled, strict=True):
        assert bounds[f"{name} <= 0"] >= value  # the certificate encloses the samples


def _corner_heights(robot, frame: str, foot, q_full: np.ndarray, support: str) -> np.ndarray:
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_full)
    ground = data.oMf[model.getFrameId(support)]
    sole = ground.actInv(data.oMf[model.getFrameId(frame)])
    return np.array([(sole.act(np.array([x, y, 0.0])))[2] for x in foot.x for y in foot.y])


def test_floor_heights_against_pinocchio_and_the_old_kick_is_refused() -> None:
    from motionspec import registry
    from motionspec.certification import certify
    from motionspec.verification import unproven_terms

    problem = compile_task(load_task(KICK))
    floor = _term(problem, Floor)
    assert floor.spec.name == "floor_left" and floor.frame == "L_SOLE"
    x = np.array(json.loads(OLD_KICK_X.read_text(encoding="utf-8"))["x"])
    duration, p_free = problem.split(x)
    values = _values(problem, floor)
    s = np.linspace(0.0, 1.0, 201)
    q, _, _ = problem.basis.evaluate(p_free, duration, s)
    robot = problem.robot
    foot = problem.task.robot.feet["left"]
    lowest = np.inf
    for k in range(len(s)):
        angles = dict(zip(problem.joints, q[:, k], strict=True))
        h_ref = _corner_heights(robot, "L_SOLE", foot, robot.configuration(angles), "R_SOLE")
        h = np.asarray(values(q[:, k], np.zeros(len(q)), np.zeros(len(q)))).ravel()
        np.testing.assert_allclose(h, h_ref, atol=1e-12)
        lowest = min(lowest, h.min())
    assert lowest < -0.02  # the seed's kick: a corner more than 2 cm into the floor
    backend = registry.backends().get("taylor")(problem)
    cert = certify(problem, x, x, backend, intervals=100)
    assert not cert.certified
    assert "floor_left" in unproven_terms(problem, cert, x, x)


def _task(tmp_path: Path, extra: str = "", replace: tuple[str, str] | None = None) -> Path:
    text = KICK.read_text(encoding="utf-8").replace(
        "robot: ../robots/hoap3/hoap3.yaml", f"robot: {ROBOT.as_posix()}")
    if replace is not None:
        assert replace[0] in text
        text = text.replace(*replace)
    path = tmp_path / "task.yaml"
    path.write_text(text + extra, encoding="utf-8")
    return path


def test_ground_adds_the_floor_and_the_contact_wrench_and_none_removes_them(tmp_path) -> None:
    task = load_task(KICK)
    added = [t for t in task.inequalities if t.type in ("floor", "contact_wrench")]
    assert [t.name for t in added] == ["floor_left", "contact_wrench"]
    bare = load_task(_task(tmp_path, "ground: none\n"))
    assert bare.ground is None
    assert not any(t.type in ("floor", "contact_wrench") for t in bare.inequalities)
    slope = load_task(_task(tmp_path, "ground: {planes: [{z: 0}, {x: 20 cm, pitch: -5 deg}],"
                                      " friction: 0.4}\n"))
    problem = compile_task(slope)
    assert _term(problem, ContactWrench).mu == pytest.approx(0.4)
    floor = _term(problem, Floor)
    assert len(floor.components) == 8  # four corners above each of two planes
    normal = floor.planes[1][1]
    assert normal[0] == pytest.approx(-np.sin(np.radians(5)))  # rises ahead: a slope up


def test_a_task_floor_replaces_the_default_for_its_foot(tmp_path) -> None:
    path = _task(tmp_path, replace=("  - {type: joint_velocity}\n",
                                    "  - {type: joint_velocity}\n"
                                    "  - {type: floor, foot: left, during: [0, 0.7]}\n"))
    floors = [t for t in load_task(path).inequalities if t.type == "floor"]
    assert len(floors) == 1 and floors[0].params["during"] == [0, 0.7]


@pytest.mark.parametrize("extra,field,words", [
    ("ground: flat\n", "ground", "'flat'"),
    ("ground: {friction: -1}\n", "ground", "friction"),
    ("ground: {planes: [{z: 1 kg}]}\n", "ground.planes[0].z", "kg"),
    ("ground: {planes: [{height: 0}]}\n", "ground", "height"),
])
def test_bad_ground_is_one_line_exit_2(tmp_path, extra, field, words) -> None:
    path = _task(tmp_path, extra)
    run = CliRunner().invoke(app, ["validate", str(path)])
    assert run.exit_code == 2, run.stdout
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and field in lines[0]
    assert words in lines[0]


@pytest.mark.parametrize("term,words", [
    ("{type: floor, foot: right}", "support foot"),
    ("{type: floor, foot: left, frame: L_SOLE}", "a foot or a frame"),
    ("{type: floor, foot: middle}", "not a foot"),
    ("{type: floor, frame: L_SOLE, points: [[0, 0, 0]], radius: -1 cm}", "minimum"),
])
def test_bad_floor_terms(tmp_path, term, words) -> None:
    path = _task(tmp_path, replace=("  - {type: joint_velocity}\n",
                                    f"  - {{type: joint_velocity}}\n  - {term}\n"))
    with pytest.raises(SpecError) as info:
        compile_task(load_task(path))
    assert words in str(info.value) and "\n" not in str(info.value)


def test_foot_on_floor_refuses_the_support_foot(tmp_path) -> None:
    path = _task(tmp_path, replace=("foot: left, at: 1.0}", "foot: right, at: 1.0}"))
    with pytest.raises(SpecError, match="support foot"):
        compile_task(load_task(path))


def test_robot_friction_must_be_positive(tmp_path) -> None:
    robot = tmp_path / "robot.yaml"
    robot.write_text(ROBOT.read_text(encoding="utf-8").replace("friction: 0.8",
                                                                "friction: -0.8").replace(
        "urdf: hoap3.urdf", f"urdf: {URDF.as_posix()}"), encoding="utf-8")
    run = CliRunner().invoke(app, ["validate", str(robot)])
    assert run.exit_code == 2
    line = run.stderr.strip()
    assert "\n" not in line and "friction" in line and str(robot) in line


def test_a_posture_that_cannot_stand_is_refused_before_solving(tmp_path, monkeypatch) -> None:
    import motionspec.sip.nlp as nlp

    def never(*_args, **_kwargs):
        raise AssertionError("the NLP was built")

    monkeypatch.setattr(nlp, "build_nlp", never, raising=False)
    path = _task(tmp_path, "posture: {start: rest}\n")
    for command in (["validate", str(path)], ["plan", str(path), "-o", str(tmp_path / "p.json")]):
        run = CliRunner().invoke(app, command)
        assert run.exit_code == 2, run.stdout
        # plan says what it builds first (progress lines); the error is one line
        lines = [x for x in run.stderr.strip().splitlines() if x.startswith("error")]
        assert len(lines) == 1 and run.stderr.strip().endswith(lines[0]), run.stderr
        line = lines[0]
        assert "solving" not in run.stderr
        assert f"{path}:" in line and "posture.start" in line and "centre of mass" in line
        assert "R_SOLE" in line and "use posture.start: free" in line
    assert not (tmp_path / "p.json").exists()
