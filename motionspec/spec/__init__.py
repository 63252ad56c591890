"""Task and robot files: safe YAML, JSON Schema validation, units, frozen specs.

``load_task`` and ``load_robot`` are the entry points; everything downstream reads the
frozen dataclasses re-exported here, never raw YAML.
"""

from __future__ import annotations

from motionspec.spec.loader import load_robot, load_task
from motionspec.spec.model import (
    BackendSpec,
    BasisSpec,
    DurationSpec,
    FootSpec,
    FrameSpec,
    RobotSpec,
    SolverSpec,
    TaskSpec,
    TermSpec,
)
from motionspec.spec.units import parse_quantity, parse_quantity_any
from motionspec.spec.yaml_io import LineMap, format_path, load_yaml_file

__all__ = [
    "BackendSpec",
    "BasisSpec",
    "DurationSpec",
    "FootSpec",
    "FrameSpec",
    "LineMap",
    "RobotSpec",
    "SolverSpec",
    "TaskSpec",
    "TermSpec",
    "format_path",
    "load_robot",
    "load_task",
    "load_yaml_file",
    "parse_quantity",
    "parse_quantity_any",
]
