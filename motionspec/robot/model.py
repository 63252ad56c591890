"""The robot model: a URDF loaded with pinocchio, checked against its robot file.

:func:`load_robot_model` turns a :class:`~motionspec.spec.model.RobotSpec` into an immutable
:class:`RobotModel`. It checks every name the robot file uses against the URDF and reports all
problems at once as one :class:`~motionspec.errors.RobotError`.

Requirements on the URDF:

- every movable joint has one degree of freedom (``revolute`` or ``prismatic``); ``continuous``,
  ``planar`` and ``floating`` joints are rejected;
- every foot's sole frame is a link, or a fixed frame the robot file adds (``frames:``, see
  :mod:`motionspec.robot.frames`), whose frame is **z-up** when the robot stands on that
  foot: x forward, y left, z up, origin on the sole. Downstream code (dynamics, ZMP, sole
  rectangles, gravity ``[0, 0, -9.81]``) is written in that frame. This is *not* checked here,
  because "up" depends on the posture; a robot's own tests should check it (HOAP-3's do).

Limits are merged once, at load time: the robot file's ``limits`` override the URDF's joint by
joint and the result is written into the pinocchio model's ``lowerPositionLimit``,
``upperPositionLimit``, ``velocityLimit`` and ``effortLimit``. Reduced models inherit them, so
every consumer sees the same numbers.

The model is fixed-base, rooted at the URDF's root link. Pinocchio keeps the mass of the root
link and of everything welded to it in ``model.inertias[0]`` (the universe), which
``pinocchio.computeTotalMass`` leaves out; sum over ``model.inertias`` for the robot's mass.
"""

from __future__ import annotations

import contextlib
import difflib
import math
import os
import sys
import tempfile
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio

from motionspec.errors import Origin, RobotError
from motionspec.robot.frames import add_fixed_frames, frame_problems
from motionspec.spec.model import RobotSpec

__all__ = ["RobotModel", "load_robot_model"]

#: How many valid names a message lists before it says "... (N in all)".
_LISTED = 6


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A robot as the planner sees it: the robot file and its URDF's pinocchio model.

    ``model`` is the full fixed-base model, with the robot file's limit overrides already
    written into it. It is shared, not copied: treat it as read-only and keep per-evaluation
    work in a ``pinocchio.Data`` from :meth:`create_data`. (``eq=False``: two loads of one file
    are different objects; pinocchio models are not meant to be hashed.)

    ``joint_names`` are the movable joints in pinocchio order (``model.names[1:]``);
    ``frame_names`` the URDF links (pinocchio ``BODY`` frames) in pinocchio frame order, then
    the frames the robot file adds (``OP_FRAME``, in the robot file's order).
    """

    spec: RobotSpec
    model: pinocchio.Model
    joint_names: tuple[str, ...]
    frame_names: tuple[str, ...]

    @property
    def urdf_path(self) -> Path:
        """The URDF file, resolved against the robot file's folder."""
        return _urdf_path(self.spec)

    def create_data(self) -> pinocchio.Data:
        """A fresh pinocchio workspace for :attr:`model`."""
        return self.model.createData()

    def position_limits(self, joint: str) -> tuple[float, float]:
        """``(lower, upper)`` position limits of ``joint`` (rad or m): URDF, overridden by spec."""
        idx_q = self.model.idx_qs[self._joint_id(joint)]
        return (
            float(self.model.lowerPositionLimit[idx_q]),
            float(self.model.upperPositionLimit[idx_q]),
        )

    def velocity_limit(self, joint: str) -> float:
        """Velocity limit magnitude of ``joint`` (rad/s or m/s): URDF, overridden by spec."""
        return float(self.model.velocityLimit[self.model.idx_vs[self._joint_id(joint)]])

    def torque_limit(self, joint: str) -> float:
        """Torque (force) limit magnitude of ``joint`` (N m or N): URDF, overridden by spec."""
        return float(self.model.effortLimit[self.model.idx_vs[self._joint_id(joint)]])

    def neutral_posture(self) -> dict[str, float]:
        """The rest posture of every movable joint (rad), in pinocchio order.

        The robot file's ``posture``; joints it does not name rest at 0.
        """
        return {name: float(self.spec.posture.get(name, 0.0)) for name in self.joint_names}

    def configuration(self, angles: Mapping[str, float] | None = None) -> np.ndarray:
        """Configuration vector (size ``model.nq``) at the rest posture, with ``angles`` set.

        ``angles`` maps joint names to values (rad or m) that replace the rest posture.
        """
        values = self.neutral_posture()
        for name, value in (angles or {}).items():
            self._joint_id(name)  # raises, listing valid names
            values[name] = float(value)
        q = pinocchio.neutral(self.model)
        for name, value in values.items():
            q[self.model.idx_qs[self.model.getJointId(name)]] = value
        return q

    def reduced(self, planned: Sequence[str]) -> pinocchio.Model:
        """A new model whose joints are exactly ``planned``; every other joint locked at rest.

        Locked joints are frozen at :meth:`neutral_posture` by ``pinocchio.buildReducedModel``,
        which welds their bodies' inertias onto the nearest remaining parent (the universe for
        bodies welded to the root), so the total mass is kept and every URDF frame survives.
        The returned model's joints come in **pinocchio order**, whatever the order of
        ``planned``: map by name (``reduced.names``), not by position in ``planned``.
        Limits are the merged ones (see the module docstring).
        """
        planned_set = set(planned)
        problems = [
            _Problem(
                Origin(str(self.spec.file)),
                f"planned joint {name!r} is not a movable joint of {self.urdf_path.name}",
                _valid("joints", name, self.joint_names),
            )
            for name in planned
            if name not in self.joint_names
        ]
        duplicates = sorted(name for name, count in Counter(planned).items() if count > 1)
        if duplicates:
            problems.append(
                _Problem(
                    Origin(str(self.spec.file)),
                    f"planned joints named more than once: {', '.join(duplicates)}",
                    "name each joint once",
                )
            )
        _raise(problems, self.spec)
        locked = [
            self.model.getJointId(name) for name in self.joint_names if name not in planned_set
        ]
        return pinocchio.buildReducedModel(self.model, locked, self.configuration())

    def _joint_id(self, joint: str) -> int:
        if joint not in self.joint_names:
            raise RobotError(
                Origin(str(self.spec.file)),
                f"unknown joint {joint!r}: not a movable joint of {self.urdf_path.name}",
                _valid("joints", joint, self.joint_names),
            )
        return int(self.model.getJointId(joint))


def load_robot_model(spec: RobotSpec) -> RobotModel:
    """Load ``spec``'s URDF with pinocchio and check the robot file against it.

    The robot file's ``frames`` are added to the model first, so sole frames may be among them.
    Raises :class:`~motionspec.errors.RobotError` naming the robot file, the field and a fix
    when the URDF is missing or unreadable, has a joint that is not one degree of freedom, or
    when an added frame, a foot frame, group, posture or limit names something the URDF does
    not have or clashes with it (valid
    names are listed), or when a value is out of range (a limit interval upside down, a
    non-positive velocity or torque limit, a rest angle outside the position limits, an empty
    sole rectangle). Nothing is printed: what the URDF parser writes to stderr is captured and
    quoted in the error.
    """
    origin_file = str(spec.file)
    urdf = _urdf_path(spec)
    where = f"{spec.urdf}" if str(spec.urdf) == str(urdf) else f"{spec.urdf} (resolved: {urdf})"
    if not urdf.is_file():
        raise RobotError(
            Origin(origin_file, path="urdf"),
            f"URDF file not found: {where}",
            "give the path of an existing URDF file, relative to the robot file",
        )
    model, parser_output = read_urdf(urdf)
    if model is None:
        detail = f" (parser: {parser_output})" if parser_output else ""
        raise RobotError(
            Origin(origin_file, path="urdf"),
            f"pinocchio cannot read the URDF {where}{detail}",
            "fix the URDF so that it is valid (check_urdf from urdfdom shows the same errors)",
        )

    problems: list[_Problem] = []
    for joint_id in range(1, model.njoints):
        joint = model.joints[joint_id]
        if joint.nq != 1 or joint.nv != 1:
            problems.append(
                _Problem(
                    Origin(origin_file, path="urdf"),
                    f"joint {model.names[joint_id]!r} of {urdf.name} is a "
                    f"{joint.shortname()} ({joint.nq} configuration and {joint.nv} velocity "
                    "variables)",
                    "use revolute or prismatic joints (write a continuous joint as a revolute"
                    " one with position limits)",
                )
            )
    _raise(problems, spec)

    joint_names = tuple(model.names[1:])
    problems += [
        _Problem(Origin(origin_file, path=f"frames[{p.index}].{p.field}"), p.problem, p.fix)
        for p in frame_problems(model, spec.frames)
    ]
    _raise(problems, spec)
    add_fixed_frames(model, spec.frames)
    frame_names = tuple(
        frame.name for frame in model.frames if frame.type == pinocchio.FrameType.BODY
    ) + tuple(frame.name for frame in spec.frames)
    problems += _check_names(spec, urdf.name, joint_names, frame_names)
    _raise(problems, spec)

    _merge_limits(model, spec)
    problems += _check_values(spec, model)
    _raise(problems, spec)
    return RobotModel(spec=spec, model=model, joint_names=joint_names, frame_names=frame_names)


# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Problem:
    origin: Origin
    problem: str
    fix: str = ""


def _urdf_path(spec: RobotSpec) -> Path:
    # The robot file says where the URDF is relative to itself, not to the working directory.
    urdf = Path(spec.urdf)
    return urdf if urdf.is_absolute() else Path(spec.file).parent / urdf


@contextlib.contextmanager
def _captured_stderr() -> Iterator[list[str]]:
    """Redirect file descriptor 2 while the block runs; yield a list that receives the text.

    urdfdom reports parse errors with console_bridge straight to the C stderr, which Python's
    ``sys.stderr`` cannot catch; loading a robot must not print, and the text is the best
    explanation of what is wrong, so it goes into the error message instead. The redirection
    is process-wide: another thread writing to stderr meanwhile is captured too.
    """
    captured: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            captured.append(sink.read().decode("utf-8", errors="replace"))


def read_urdf(urdf: Path) -> tuple[pinocchio.Model | None, str]:
    """pinocchio's fixed-base model of ``urdf`` (None if unreadable) and the parser's messages."""
    model: pinocchio.Model | None = None
    with _captured_stderr() as captured:
        try:
            model = pinocchio.buildModelFromUrdf(str(urdf))
        except (ValueError, RuntimeError):
            model = None
    return model, _parser_messages(captured[0] if captured else "")


def _parser_messages(text: str) -> str:
    # Keep urdfdom's "Error: ..." lines; drop its "at line N in <its source file>" lines.
    lines = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("at line"):
            continue
        lines.append(line.removeprefix("Error:").strip())
    return "; ".join(lines)


def _valid(kind: str, name: str, choices: Sequence[str]) -> str:
    """``did you mean 'x'? valid joints: a, b, c, ... (26 in all)``."""
    close = difflib.get_close_matches(name, choices, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    listed = ", ".join(choices[:_LISTED])
    if len(choices) > _LISTED:
        listed += f", ... ({len(choices)} in all)"
    return f"{hint}valid {kind}: {listed or 'none'}"


def _check_names(
    spec: RobotSpec, urdf_name: str, joints: Sequence[str], links: Sequence[str]
) -> list[_Problem]:
    file = str(spec.file)
    problems: list[_Problem] = []
    joint_set, link_set = set(joints), set(links)

    def unknown_joints(path: str, names: Iterable[str], what: str) -> None:
        for name in names:
            if name not in joint_set:
                problems.append(
                    _Problem(
                        Origin(file, path=path),
                        f"{what} {name!r} is not a movable joint of {urdf_name}",
                        _valid("joints", name, joints),
                    )
                )

    for foot_name, foot in spec.feet.items():
        if foot.frame not in link_set:
            problems.append(
                _Problem(
                    Origin(file, path=f"feet.{foot_name}.frame"),
                    f"sole frame {foot.frame!r} is not a link of {urdf_name}"
                    + (" nor a frame of the robot file" if spec.frames else ""),
                    _valid("frames" if spec.frames else "links", foot.frame, links),
                )
            )
    for group, members in spec.groups.items():
        unknown_joints(f"groups.{group}", members, "joint")
    for name in spec.posture:
        unknown_joints(f"posture.{name}", [name], "joint")
    for field_name, limits in (
        ("position", spec.position_limits),
        ("velocity", spec.velocity_limits),
        ("torque", spec.torque_limits),
    ):
        for name in limits:
            unknown_joints(f"limits.{field_name}.{name}", [name], "joint")
    return problems


def _merge_limits(model: pinocchio.Model, spec: RobotSpec) -> None:
    # Written into the freshly parsed model, before it is shared: one place holds the limits.
    for name, (lower, upper) in spec.position_limits.items():
        idx_q = model.idx_qs[model.getJointId(name)]
        model.lowerPositionLimit[idx_q] = float(lower)
        model.upperPositionLimit[idx_q] = float(upper)
    for name, limit in spec.velocity_limits.items():
        model.velocityLimit[model.idx_vs[model.getJointId(name)]] = float(limit)
    for name, limit in spec.torque_limits.items():
        model.effortLimit[model.idx_vs[model.getJointId(name)]] = float(limit)


def _check_values(spec: RobotSpec, model: pinocchio.Model) -> list[_Problem]:
    file = str(spec.file)
    problems: list[_Problem] = []
    for foot_name, foot in spec.feet.items():
        for axis, (low, high) in (("x", foot.x), ("y", foot.y)):
            if not low < high:
                problems.append(
                    _Problem(
                        Origin(file, path=f"feet.{foot_name}.{axis}"),
                        f"sole bounds [{low}, {high}] are empty",
                        "give [lower, upper] with lower < upper (m, in the sole frame)",
                    )
                )
    for name, (lower, upper) in spec.position_limits.items():
        if not lower < upper:
            problems.append(
                _Problem(
                    Origin(file, path=f"limits.position.{name}"),
                    f"position limits [{lower}, {upper}] are empty",
                    "give [lower, upper] with lower < upper (rad)",
                )
            )
    for field_name, limits, unit in (
        ("velocity", spec.velocity_limits, "rad/s"),
        ("torque", spec.torque_limits, "N m"),
    ):
        for name, limit in limits.items():
            if not limit > 0:
                problems.append(
                    _Problem(
                        Origin(file, path=f"limits.{field_name}.{name}"),
                        f"{field_name} limit {limit} is not positive",
                        f"give the limit's magnitude in {unit}, > 0",
                    )
                )
    for name, angle in spec.posture.items():
        idx_q = model.idx_qs[model.getJointId(name)]
        lower, upper = model.lowerPositionLimit[idx_q], model.upperPositionLimit[idx_q]
        if not (math.isfinite(angle) and lower <= angle <= upper):
            problems.append(
                _Problem(
                    Origin(file, path=f"posture.{name}"),
                    f"rest angle {angle} is outside the position limits [{lower}, {upper}]",
                    "move the rest angle inside the limits or widen limits.position",
                )
            )
    return problems


def _raise(problems: Sequence[_Problem], spec: RobotSpec) -> None:
    """Raise one RobotError for all ``problems`` (none: return)."""
    if not problems:
        return
    if len(problems) == 1:
        only = problems[0]
        raise RobotError(only.origin, only.problem, only.fix)
    parts = []
    for item in problems:
        text = f"{item.origin.path}: {item.problem}" if item.origin.path else item.problem
        parts.append(f"{text} ({item.fix})" if item.fix else text)
    raise RobotError(
        Origin(str(spec.file)),
        f"{len(problems)} problems: " + " | ".join(parts),
        "fix each, then load again",
    )
