"""A :class:`~motionspec.replan.Replanner` built from a box file: the file's fields checked
against its task, its certificate replayed."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Self

import numpy as np

from motionspec.boxdoc import box_parameters
from motionspec.errors import NotCertifiedError, Origin, SpecError
from motionspec.recheck import recheck_box


def _planned_targets(task: Any, doc: dict[str, Any], where: str) -> Any:
    """``task`` with the targets the box's plan was solved for (the file's
    ``task.targets``): X* meets those, which are not the task file's when the plan set
    others (an atlas seed's box). Re-planning changes targets from there."""
    planned = doc["task"].get("targets") or {}
    for name, value in planned.items():
        if name not in task.targets:
            raise SpecError(Origin(where, None, f"task.targets.{name}"),
                            "is not a target of the task", "regenerate the box file")
        if not math.isfinite(float(value)):
            raise SpecError(Origin(where, None, f"task.targets.{name}"),
                            f"{value!r} is not a finite number", "regenerate the box file")
    return replace(task, targets={**task.targets,
                                  **{k: float(v) for k, v in planned.items()}})


class FromBoxFile:
    """The constructors of :class:`~motionspec.replan.Replanner` from a box file."""

    @classmethod
    def from_file(cls, path: str | Path, weights: np.ndarray | None = None,
                  equalities: Sequence[str] | None = None, task: Any = None) -> Self:
        """Read a box file, re-load and re-compile its task, replay the box's certificate
        (:func:`motionspec.recheck.recheck_box`, cached), build the NLP once.

        ``equalities`` names the task equalities to keep (default: all of them); ``task``
        (see :meth:`from_document`) the task the box must belong to.
        """
        from motionspec.result import read_json

        path = Path(path)
        return cls.from_document(read_json(path), path, weights, equalities, task)

    @classmethod
    def from_document(cls, doc: dict[str, Any], path: str | Path,
                      weights: np.ndarray | None = None,
                      equalities: Sequence[str] | None = None,
                      task: Any = None) -> Self:
        """Like :meth:`from_file` from an already read box document (``path``: its file).

        ``task`` (a loaded task, e.g. an atlas's): the box must be one of that task (its
        recorded task SHA-256 and every contract field), else it is refused; default: the
        task the box file names."""
        from motionspec.contract import contract_mismatch
        from motionspec.result import task_of
        from motionspec.sip.problem import compile_task

        path = Path(path)
        where = str(path)
        if doc.get("kind") != "box" or "inflate" not in doc or "box" not in doc:
            raise SpecError(Origin(where, None, "kind"),
                            f"is {doc.get('kind')!r}, not a certified box",
                            "run motionspec inflate PLAN -o box.json and re-plan from its box")
        if not doc.get("certified"):
            raise SpecError(Origin(where, None, "certified"), "the box is not certified",
                            "re-run motionspec inflate (a larger time budget)")
        if task is not None and doc["task"]["sha256"] != task.sha256:
            raise NotCertifiedError(Origin(where, None, "task.sha256"),
                                    f"a box of another task than {task.file} (sha256 "
                                    f"{doc['task']['sha256'][:12]}... vs {task.sha256[:12]}...)",
                                    "re-plan only with the boxes the atlas built for its task")
        problem = compile_task(_planned_targets(task if task is not None
                                                else task_of(doc, path), doc, where))
        if "decision" not in doc:
            raise SpecError(Origin(where, None, "decision"), "missing: X* is needed",
                            "regenerate the box file")
        x_star = np.asarray(doc["decision"]["x"], dtype=float)
        if x_star.shape != (problem.n_x,):
            raise SpecError(Origin(where, None, "decision.x"),
                            f"has {x_star.size} entries, the task has {problem.n_x}",
                            "re-run motionspec plan and inflate")
        # Every field a reader of the box (or of a motion re-planned from it) takes from the
        # file must be the task's: the certificate below is proven for the task's problem.
        differs = contract_mismatch(doc, path, problem)
        if differs is not None:
            raise NotCertifiedError(Origin(where, None, differs.split(":", 1)[0]),
                                    f"not the task's contract: {differs.split(':', 1)[1].strip()}",
                                    "regenerate the box file from its task")
        dur = problem.task.duration
        params = box_parameters(doc, x_star, problem.joints, problem.basis, where,
                                (dur.min, dur.max))
        replanner = cls(problem, x_star, params, weights, source=path, doc=doc,
                        equalities=equalities)
        # The file's "certified" is a claim: replay its certificate over these very bounds.
        replanner.recheck = recheck_box(problem, doc, *replanner.box_bounds(), where)
        return replanner
