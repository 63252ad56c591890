"""Can a fixed posture stand? Its centre of mass over the support sole, with pinocchio.

A task that fixes its start or end posture (``posture:``) puts the robot there at rest:
the ground wrench is then the weight alone, and the ZMP is the centre of mass's ground
projection. Outside the support sole no motion can start or end there, and IPOPT would
spend its whole budget failing to find one; ``validate`` and ``plan`` refuse it first.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pinocchio

from motionspec.robot.model import RobotModel


def com_in_sole(robot: RobotModel, angles: Mapping[str, float], sole_frame: str) -> np.ndarray:
    """The centre of mass (m) in the z-up frame ``sole_frame``, at the rest posture with
    ``angles`` set: the same fixed-base model the dynamics re-root, so the same masses."""
    model = robot.model
    data = model.createData()
    q = robot.configuration(angles)
    com = pinocchio.centerOfMass(model, data, q)  # also runs the forward kinematics
    pinocchio.updateFramePlacements(model, data)
    sole = data.oMf[model.getFrameId(sole_frame)]
    return np.asarray(sole.actInv(com), dtype=float)


def standing_problem(robot: RobotModel, angles: Mapping[str, float], foot) -> str | None:
    """Why the robot cannot stand still at ``angles`` on ``foot`` (its centre of mass
    projects outside the sole rectangle along the sole's z, which the dynamics take as the
    vertical), or None if it can."""
    com = com_in_sole(robot, angles, foot.frame)
    (x0, x1), (y0, y1) = foot.x, foot.y
    if x0 <= com[0] <= x1 and y0 <= com[1] <= y1:
        return None
    return (f"its centre of mass is at x = {com[0] * 100:.2f} cm, y = {com[1] * 100:.2f} cm in "
            f"{foot.frame}, outside the support sole (x in [{x0 * 100:.2f}, {x1 * 100:.2f}] "
            f"cm, y in [{y0 * 100:.2f}, {y1 * 100:.2f}] cm)")
