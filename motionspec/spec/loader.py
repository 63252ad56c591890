"""Task and robot files -> frozen :class:`TaskSpec` / :class:`RobotSpec`: the public entry.

Every failure is one :class:`SpecError` whose message is ``file:line: field.path: problem;
fix``; schema failures also carry every schema error found on ``.errors``. The work is
done by the modules of :mod:`motionspec.spec`, one per part of the files:

- :mod:`.task_file`: :func:`load_task`, the order of its checks, the task's own sections;
- :mod:`.robot_file`: :func:`load_robot`, the robot file's sections;
- :mod:`.urdf_names`: the URDF's joint and link names, joint and group names checked;
- :mod:`.terms`: each term against its plugin's ``params_schema`` and the names it uses;
- :mod:`.quantities`: ``x-unit`` and ``x-target`` fields converted to SI;
- :mod:`.ground`, :mod:`.inflate_section`: the ``ground:`` and ``inflate:`` sections;
- :mod:`.schema_errors`, :mod:`.messages`: JSON Schema errors and how messages are worded.
"""

from __future__ import annotations

from motionspec.spec.inflate_section import ErrorAt, inflate_schema, resolve_inflate
from motionspec.spec.robot_file import is_robot_file, load_robot
from motionspec.spec.schema_errors import rephrase_schema_error
from motionspec.spec.task_file import DERIVATIVES, load_task
from motionspec.spec.urdf_names import MOVABLE_JOINT_TYPES

__all__ = ["DERIVATIVES", "MOVABLE_JOINT_TYPES", "ErrorAt", "inflate_schema", "is_robot_file",
           "load_robot", "load_task", "rephrase_schema_error", "resolve_inflate"]
