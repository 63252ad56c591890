"""A motion rebuilt from a result file alone: URDF, extra frames, locked posture, support
frame, B-spline.

Used by ``export`` and ``verify``: nothing here reads the task file or motionspec's own
basis code, so a result can be re-checked independently of how it was planned. The
trajectory is evaluated with scipy's B-splines from the stored knots and control points.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.interpolate import BSpline

from motionspec.dynamics import Dynamics
from motionspec.errors import RobotError, SpecError
from motionspec.result import extra_frames_of, read_json, urdf_of
from motionspec.robot.frames import add_fixed_frames, frame_problems


def _load_urdf(urdf: Path, path: str | Path) -> pin.Model:
    """The URDF's pinocchio model; what urdfdom prints on fd 2 goes into the message."""
    from motionspec.robot.model import read_urdf

    model, parser = read_urdf(urdf)
    if model is None:
        detail = f" ({' '.join(parser.split())[:160]})" if parser else ""
        raise SpecError(f"{path}", f"robot.urdf: pinocchio cannot read {urdf}{detail}",
                        "keep a valid URDF at that path")
    return model


@dataclass(frozen=True)
class Motion:
    """Joint trajectories and the dynamics of the robot on its support sole."""

    doc: dict[str, Any]
    joints: tuple[str, ...]
    duration: float
    splines: tuple[BSpline, ...]
    dynamics: Dynamics

    @staticmethod
    def from_file(path: str | Path) -> Motion:
        """Read, validate and rebuild the motion of a result file."""
        doc = read_json(path)
        return Motion.from_document(doc, path)

    @staticmethod
    def from_document(doc: dict[str, Any], path: str | Path) -> Motion:
        """Rebuild the motion; a result that cannot describe one is a one-line SpecError."""
        robot, traj = doc["robot"], doc["trajectory"]
        urdf = urdf_of(doc, path)
        if not urdf.is_file():
            raise SpecError(f"{path}", f"robot.urdf: {urdf} not found",
                            "keep the URDF next to the result or fix the path")
        model = _load_urdf(urdf, path)
        # Frames the robot file added (sole frames the URDF lacks) before any name lookup.
        frames = extra_frames_of(doc)
        problems = frame_problems(model, frames)
        if problems:
            first = problems[0]
            raise RobotError(f"{path}", f"robot.extra_frames[{first.index}].{first.field}: "
                             f"{first.problem}", "regenerate the result")
        add_fixed_frames(model, frames)
        joints = tuple(traj["joints"])
        q_ref = pin.neutral(model)
        for name, value in robot["locked"].items():
            if not model.existJointName(name):
                raise RobotError(f"{path}", f"robot.locked: {name!r} is not a URDF joint",
                                 "regenerate the result")
            q_ref[model.joints[model.getJointId(name)].idx_q] = value
        missing = [j for j in joints if not model.existJointName(j)]
        if missing:
            raise RobotError(f"{path}", f"trajectory.joints: {missing[0]!r} is not a URDF joint",
                             "regenerate the result")
        twice = [j for i, j in enumerate(joints) if j in joints[:i]]
        if twice:
            raise SpecError(f"{path}", f"trajectory.joints: {twice[0]!r} is listed twice",
                            "regenerate the result")
        frame = robot["support_frame"]
        if not model.existFrame(frame):
            raise RobotError(f"{path}", f"robot.support_frame: {frame!r} is not a frame of "
                             f"{urdf.name}", "name a link of the URDF or of extra_frames")
        knots = np.asarray(traj["knots"], dtype=float)
        degree = int(traj["degree"])
        if np.any(np.diff(knots) < 0) or len(knots) < 2 * (degree + 1):
            raise SpecError(f"{path}", f"trajectory.knots: not a non-decreasing vector of at "
                            f"least {2 * (degree + 1)} knots (degree {degree})",
                            "regenerate the result")
        rows = traj["control_points"]
        if len(rows) != len(joints) or any(len(r) != len(knots) - degree - 1 for r in rows):
            raise SpecError(f"{path}", "trajectory.control_points: shape does not match "
                            "joints x (len(knots) - degree - 1)", "regenerate the result")
        ctrl = np.asarray(rows, dtype=float)
        lock = [model.getJointId(n) for n in model.names[1:] if n not in joints]
        reduced = pin.buildReducedModel(model, lock, q_ref)
        dynamics = Dynamics.build(reduced, frame, joints)
        splines = tuple(BSpline(knots, row, degree) for row in ctrl)
        return Motion(doc, joints, float(traj["duration"]), splines, dynamics)

    def with_trajectory(self, duration: float, control_points: np.ndarray) -> Motion:
        """The same robot playing other control points (same knots and degree)."""
        traj = self.doc["trajectory"]
        knots = np.asarray(traj["knots"], dtype=float)
        splines = tuple(BSpline(knots, row, int(traj["degree"]))
                        for row in np.asarray(control_points, dtype=float))
        doc = dict(self.doc, trajectory=dict(traj, duration=float(duration),
                                             control_points=np.asarray(control_points).tolist()))
        return replace(self, doc=doc, duration=float(duration), splines=splines)

    def state(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(q, qd, qdd)`` (rad, rad/s, rad/s^2), each (n_joints, len(s)), at s = t / T."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        T = self.duration
        q = np.array([b(s) for b in self.splines])
        qd = np.array([b.derivative(1)(s) for b in self.splines]) / T
        qdd = np.array([b.derivative(2)(s) for b in self.splines]) / T**2
        return q, qd, qdd

    def dynamics_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Torques (n, len(s)), ground wrenches (6, len(s)) and ZMPs (2, len(s))."""
        q, qd, qdd = self.state(s)
        fun = self.dynamics.inverse.map(q.shape[1])
        tau, wrench, zmp = fun(q, qd, qdd)
        return np.asarray(tau), np.asarray(wrench), np.asarray(zmp)
