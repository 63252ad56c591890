"""Fixed frames a robot file adds to its URDF's pinocchio model.

A URDF may lack a frame the planner needs, typically a z-up sole frame at the sole centre
(the Unitree G1's URDF ends its legs at the ankle roll links). The robot file then adds it
(``frames:``, a :class:`~motionspec.spec.model.FrameSpec` each) and :func:`add_fixed_frames`
writes it into the model as a pinocchio ``OP_FRAME`` on the parent link's joint, placed at the
link frame's placement times the frame's own ``xyz`` / ``rpy``. Every consumer then sees it
like a link: ``model.getFrameId``, ``buildReducedModel`` (which keeps every frame, re-attached
to the remaining joints), the re-rooted dynamics tree (which reads ``model.frames``).

Result files list these frames in ``robot.extra_frames`` so a motion can be rebuilt from the
URDF alone (:mod:`motionspec.motion` calls the same function).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from motionspec.spec.model import FrameSpec

__all__ = ["FrameProblem", "add_fixed_frames", "frame_placement", "frame_problems"]


@dataclass(frozen=True)
class FrameProblem:
    """Why frame ``index`` cannot be added: the offending ``field`` (name, parent, ...)."""

    index: int
    field: str
    problem: str
    fix: str


def frame_placement(frame: FrameSpec) -> pin.SE3:
    """``parent_link_M_frame`` from ``xyz`` and URDF ``rpy`` (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    rotation = pin.rpy.rpyToMatrix(*(float(a) for a in frame.rpy))
    return pin.SE3(rotation, np.array(frame.xyz, dtype=float))


def _link_id(model: pin.Model, name: str) -> int | None:
    if not model.existFrame(name, pin.FrameType.BODY):
        return None
    return int(model.getFrameId(name, pin.FrameType.BODY))


def frame_problems(model: pin.Model, frames: Sequence[FrameSpec]) -> list[FrameProblem]:
    """Every reason ``frames`` cannot be added to ``model`` (empty: they can)."""
    problems: list[FrameProblem] = []
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    seen: set[str] = set()
    for i, frame in enumerate(frames):
        if model.existFrame(frame.name) or frame.name in seen:
            problems.append(FrameProblem(i, "name", f"frame {frame.name!r} already exists "
                                         "(a URDF link, joint or an earlier frame)",
                                         "give the frame a name of its own"))
        seen.add(frame.name)
        if _link_id(model, frame.parent) is None:
            listed = ", ".join(links[:6]) + (f", ... ({len(links)} in all)" if len(links) > 6
                                             else "")
            problems.append(FrameProblem(i, "parent", f"{frame.parent!r} is not a URDF link",
                                         f"use a link: {listed}"))
        values = (*frame.xyz, *frame.rpy)
        if len(frame.xyz) != 3 or len(frame.rpy) != 3 or not np.all(np.isfinite(values)):
            problems.append(FrameProblem(i, "xyz", "xyz and rpy must be 3 finite numbers each",
                                         "write e.g. xyz: [0.0, 0.0, -0.03]"))
    return problems


def add_fixed_frames(model: pin.Model, frames: Sequence[FrameSpec]) -> None:
    """Add ``frames`` to ``model`` (in place) as fixed ``OP_FRAME`` frames on their links.

    Call :func:`frame_problems` first: a frame that cannot be added raises ``ValueError``.
    """
    problems = frame_problems(model, frames)
    if problems:
        first = problems[0]
        raise ValueError(f"frames[{first.index}].{first.field}: {first.problem}")
    for frame in frames:
        link_id = _link_id(model, frame.parent)
        assert link_id is not None  # checked by frame_problems
        link = model.frames[link_id]
        model.addFrame(pin.Frame(frame.name, link.parentJoint, link_id,
                                 link.placement * frame_placement(frame),
                                 pin.FrameType.OP_FRAME))
