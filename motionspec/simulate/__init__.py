"""``motionspec simulate``: a result played in MuJoCo on a floor, under a joint controller.

>>> from motionspec.simulate import SimOptions, simulate
>>> sim = simulate("plan.json", SimOptions(hold=0.5))  # doctest: +SKIP
>>> sim.ok, sim.runs[0][1].cop_error_max  # doctest: +SKIP

:mod:`~motionspec.simulate.model` builds the MuJoCo model from the result's URDF and robot
file and checks the model transfer (``mj_inverse`` against the planner's dynamics);
:mod:`~motionspec.simulate.run` settles, plays and holds the motion and measures it;
:mod:`~motionspec.simulate.report` writes the report (``schemas/simulation.schema.json``)
and reads it back for ``show --sim``.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from motionspec.errors import Origin, SpecError, TransferError
from motionspec.simulate.model import SimModel, Transfer, build_model, check_transfer
from motionspec.simulate.run import CONTROLLERS, Run, SimOptions, run

__all__ = ["CONTROLLERS", "SimOptions", "Simulation", "TransferError", "equalities_of",
           "robot_file_of", "simulate"]


@dataclass(frozen=True)
class Simulation:
    """A simulated result: the model transfer check and one run per motion (X* first, then
    the box samples), with the robot file and options used."""

    path: Path
    doc: dict[str, Any]
    robot_file: Path
    options: SimOptions
    transfer: Transfer
    runs: tuple[tuple[str, Run], ...]
    model: SimModel

    @property
    def fell(self) -> bool:
        return any(r.fell for _, r in self.runs)

    @property
    def edge(self) -> bool:
        return any(r.edge for _, r in self.runs)

    @property
    def ok(self) -> bool:
        """Transfer reproduced, and no motion fell or rocked onto an edge."""
        return self.transfer.ok and not self.fell and not self.edge


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def robot_file_of(doc: dict[str, Any], path: str | Path, robot: str | Path | None = None):
    """The robot file of a result (``robot`` if given, else the one its task names),
    loaded and checked to be the result's robot: its URDF must be the result's (SHA-256)
    and it must give the support sole's rectangle. Returns ``(file, RobotSpec, support)``."""
    from motionspec.result import urdf_of
    from motionspec.spec import load_robot

    path = Path(path)
    if robot is None:
        task_file = Path(doc["task"]["file"])
        if not task_file.is_absolute():
            task_file = path.resolve().parent / task_file
        spec_robot = doc["task"].get("spec", {}).get("robot")
        if not isinstance(spec_robot, str):
            raise SpecError(Origin(str(path), None, "task.spec.robot"),
                            "the result names no robot file", "give --robot ROBOT.yaml")
        robot = Path(spec_robot) if Path(spec_robot).is_absolute() else \
            task_file.parent / spec_robot
    robot = Path(robot)
    if not robot.is_file():
        raise SpecError(str(robot), "robot file not found",
                        "keep the task's robot file in place or give --robot ROBOT.yaml")
    spec = load_robot(robot)
    urdf = urdf_of(doc, path)
    if not urdf.is_file():
        raise SpecError(Origin(str(path), None, "robot.urdf"), f"{urdf} not found",
                        "keep the URDF next to the result or fix the path")
    name = doc["robot"].get("name")
    if (name is not None and name != spec.name) or _sha256(Path(spec.urdf)) != _sha256(urdf):
        raise SpecError(str(path), f"a result of robot {name!r} ({urdf.name}), not of "
                        f"{robot.name} (robot {spec.name!r}, {Path(spec.urdf).name})",
                        "simulate it with its own robot file")
    frame = doc["robot"]["support_frame"]
    support = next((f for f in spec.feet.values() if f.frame == frame), None)
    if support is None:
        raise SpecError(str(robot), f"no sole rectangle for the support frame {frame!r} "
                        f"(feet: {', '.join(f.frame for f in spec.feet.values()) or 'none'})",
                        f"add a foot with frame {frame} and its x, y bounds to feet:")
    return robot, spec, support


def equalities_of(doc: dict[str, Any]) -> list[tuple[str, str, float]]:
    """``(name, frame, at)`` of the task's frame_position equalities."""
    out = []
    for k, eq in enumerate(doc.get("task", {}).get("spec", {}).get("equalities", []) or []):
        if isinstance(eq, dict) and eq.get("type") == "frame_position" and \
                isinstance(eq.get("frame"), str):
            out.append((str(eq.get("name", f"equalities[{k}]")), eq["frame"],
                        float(eq.get("at", 0.0))))
    return out


def simulate(result: str | Path, options: SimOptions | None = None,
             robot: str | Path | None = None, samples: int = 0, seed: int = 0,
             say: Callable[[str], None] | None = None) -> Simulation:
    """Check the model transfer, then simulate the result's motion (a box: X*, then
    ``samples`` motions drawn uniformly from the box). Bad input is a SpecError (exit 2)."""
    from motionspec.motion import Motion
    from motionspec.result import extra_frames_of, urdf_of

    options = options or SimOptions()
    path = Path(result)
    motion = Motion.from_file(path)
    doc = motion.doc
    if samples < 0:
        raise SpecError("--samples", f"{samples} is negative", "give 0 or more motions")
    if samples and doc.get("kind") != "box":
        raise SpecError(str(path), f"--samples {samples}: a {doc.get('kind')} result has no "
                        "box to sample", "give a box result (motionspec inflate)")
    robot_file, spec, support = robot_file_of(doc, path, robot)
    equalities = equalities_of(doc)
    if say is not None:
        say("building the MuJoCo model")
    extra = tuple(extra_frames_of(doc)) + tuple(
        f for f in spec.frames if f.name not in {e.name for e in extra_frames_of(doc)})
    sim = build_model(urdf_of(doc, path), motion.joints, doc["robot"]["locked"], extra,
                      support, tuple(spec.feet.values()),
                      [f for _, f, _ in equalities], options.model_options(), str(path))
    transfer = check_transfer(sim, motion)
    if not transfer.ok:
        raise TransferError(
            f"{path}: MuJoCo's model does not reproduce the plan (mj_inverse on a still "
            f"support sole: torque relative error {transfer.torque_relative:.3g}, ZMP "
            f"{transfer.zmp_relative:.3g}, ground wrench {transfer.wrench_relative:.3g}; "
            f"tolerance {transfer.tolerance:g}); the URDF or robot file is not the planned one")
    runs: list[tuple[str, Run]] = []
    motions = [("X*", motion)]
    if samples:
        from motionspec.verification import box_bounds, box_motions, decision_of

        decision = decision_of(motion, str(path))
        lo, hi = box_bounds(doc, decision, str(path))
        basis, n = decision.basis, len(decision.joints)
        for k, x in enumerate(box_motions(decision.x, lo, hi, samples, seed)[:samples]):
            ctrl = basis.to_control_points(x[1:].reshape(n, basis.n_free))
            motions.append((f"sample {k + 1}", motion.with_trajectory(float(x[0]), ctrl)))
    for label, m in motions:
        if say is not None:
            say(f"simulating {label}")
        runs.append((label, run(sim, m, options, equalities,
                                say if label == "X*" else None)))
    return Simulation(path, doc, robot_file, options, transfer, tuple(runs), sim)
