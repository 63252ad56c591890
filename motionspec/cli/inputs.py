"""The commands about inputs: ``validate`` (a task or robot file), ``terms`` (the terms a task
may use) and ``examples`` (the bundled tasks)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from motionspec.cli.terminal import _errors, _out


def _validate_robot(path: Path) -> None:
    """Check a robot file alone: schema, its URDF (with pinocchio), frames, groups, limits."""
    from motionspec.robot.model import load_robot_model
    from motionspec.spec import load_robot

    spec = load_robot(path)
    model = load_robot_model(spec)
    feet = ", ".join(f"{name} ({foot.frame})" for name, foot in spec.feet.items())
    _out.print(f"{path}: ok — robot {spec.name}, URDF {spec.urdf.name}, "
               f"{len(model.joint_names)} joints, feet {feet}, {len(spec.groups)} groups, "
               f"{len(spec.frames)} added frames")


def validate(task: Annotated[Path, typer.Argument(help="task (or robot) YAML file")]) -> None:
    """Check a task file: schema, units, names against the robot and its URDF.

    A robot file (recognised by its keys: urdf, feet, ...) is checked alone: its URDF, frames,
    feet, groups, posture and limits.
    """
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task
    from motionspec.spec.robot_file import is_robot_file

    if is_robot_file(task):
        with _errors():
            _validate_robot(task)
        return
    with _errors():
        spec = load_task(task)
        problem = compile_task(spec)
    n_pointwise = sum(len(t.components) for t in problem.pointwise)
    _out.print(
        f"{task}: ok — robot {spec.robot.name}, support {spec.support} "
        f"({problem.ctx.support_foot.frame}), {len(spec.joints)} planned joints, "
        f"{problem.n_x} parameters, {len(problem.equalities)} equalities, "
        f"{len(problem.inequalities)} inequalities ({n_pointwise} pointwise components)"
    )


def terms(
    name: Annotated[str | None, typer.Argument(help="one term's type name")] = None,
    markdown: Annotated[bool, typer.Option(help="print Markdown (docs/terms.md is "
                                           "`motionspec terms --markdown --builtin`)")] = False,
    builtin: Annotated[bool, typer.Option(help="motionspec's own terms only")] = False,
) -> None:
    """List the built-in and installed plugin terms with their keys, units and defaults."""
    from motionspec.catalog import catalog
    from motionspec.catalog import markdown as as_markdown

    with _errors():
        docs = catalog(name=name, builtin=builtin)
    if markdown:
        sys.stdout.write(as_markdown(docs) + "\n")
        return
    for doc in docs:
        what = f"{doc.kind}" + (f", {doc.family} ({doc.unit})" if doc.family else "")
        table = Table(title=f"{doc.name}: {what} — {doc.summary}", title_justify="left")
        for col in ("key", "type", "unit", "default", "description"):
            table.add_column(col, overflow="fold")
        for key in doc.keys:
            default = "required" if key.required else (
                "" if key.default is None else json.dumps(key.default))
            table.add_row(key.name, key.type, key.unit or "", default, key.description)
        _out.print(table)
        _out.print(f"  from {doc.source}")


def examples() -> None:
    """List the bundled tasks: ``motionspec plan NAME`` (or validate, atlas) takes a name."""
    from motionspec.bundled import bundled_tasks

    for name, path in bundled_tasks().items():
        _out.print(f"{name}  {path}")
