"""The commands that re-plan from certified boxes: ``replan`` (from a box or an atlas),
``reach`` (what a box reaches) and ``atlas`` (boxes over a range of targets)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from rich.table import Table

from motionspec.cli.paths import _not_an_input, _output_folder, _output_path, _task_inputs
from motionspec.cli.terminal import _err, _errors, _interruptible, _out, _progress
from motionspec.cli.values import (
    _box_parameters,
    _names,
    _parse_range,
    _parse_sets,
    _target_value,
)
from motionspec.errors import SpecError


def replan(
    box: Annotated[Path, typer.Argument(help="certified box JSON (motionspec inflate), or an "
                                             "atlas folder (motionspec atlas)")],
    sets: Annotated[list[str] | None, typer.Option(
        "--set", help="NAME=VALUE: a target's new value, SI or with a unit (1.5cm); "
                      "repeat for several")] = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="result JSON to write")] = Path(
        "replanned.json"),
    closest: Annotated[bool, typer.Option(
        "--closest", help="if the targets are unreachable, re-plan to the closest reachable "
                          "ones instead of failing (exit 3)")] = False,
    equalities: Annotated[str | None, typer.Option(
        help="comma-separated task equalities to keep (default: all); the seed's re-planning "
             "keeps only those whose targets change, e.g. --equalities ball_contact")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Re-plan the box's motion to new targets, inside the certified box (milliseconds).

    The motion stays certified safe for all t (every motion of the box is), so no
    inequality is evaluated. Exit code 3 when the box cannot reach the targets: the message
    gives the closest reachable ones.
    """
    import math
    import time

    from motionspec.replan import Replanner
    from motionspec.result import read_json, replan_document, write_json

    with _errors(), _interruptible() as stop:
        out = _output_path(output, inputs=(box,))
        if box.is_dir():  # an atlas: re-planned in the box that reaches the targets
            replanner, sol, requested, build = _replan_atlas(box, sets or [], closest,
                                                             _names(equalities), quiet)
            doc, box = replanner.doc, replanner.source
        else:
            doc = read_json(box)
            start = time.perf_counter()
            replanner = Replanner.from_document(doc, box, equalities=_names(equalities))
            build = time.perf_counter() - start
            requested = _parse_sets(sets or [], replanner.problem.task.target_kinds,
                                    replanner.default_targets)
            sol = replanner.replan(requested, closest=closest)
        _not_an_input(out, "-o", _task_inputs(replanner.problem.task))
        if not sol.ok:
            from motionspec.errors import SolveError

            raise SolveError(f"{box}: re-planning failed ({sol.solver_status}); worst "
                             f"residual {sol.residual:.2g}")
        new_doc = replan_document(doc, replanner, sol, out, box)
        new_doc["solver"]["build_seconds"] = round(build, 4)
        stop()
        write_json(new_doc, out)
    if quiet:
        return
    kinds = replanner.problem.task.target_kinds
    from motionspec.spec.units import si_unit

    said = ", ".join(f"{n} = {sol.targets[n]:.4g} {si_unit(kinds.get(n))}".rstrip()
                     for n in replanner.problem.task.targets)
    moved = [n for n, v in requested.items() if abs(sol.targets[n] - v) > 1e-12]
    if moved:
        _out.print(f"not reachable: {', '.join(f'{n} = {requested[n]!r}' for n in moved)}; "
                   "re-planned to the closest reachable targets: "
                   + ", ".join(f"{n} = {sol.targets[n]!r}" for n in moved))
    _out.print(f"[bold]replanned[/] to {escape(said)}: {sol.status} ({sol.solver_status}) in "
               f"{sol.iterations} iterations, {sol.seconds * 1e3:.3g} ms (build "
               f"{build * 1e3:.0f} ms); worst equality residual {sol.residual:.2g}; "
               f"J' = {sol.cost:.4g}", markup=True)
    table = Table(title="moving parameters", title_justify="left")
    for col in ("parameter", "optimal", "replanned", "box lower", "box upper"):
        table.add_column(col, justify="left" if col == "parameter" else "right")
    for p in replanner.parameters:
        f = (lambda v: f"{v:.4f} s") if p.x_index == 0 else (
            lambda v: f"{math.degrees(v):.3f} deg")
        table.add_row(p.label, f(p.optimal), f(sol.x[p.x_index]), f(p.lower), f(p.upper))
    _out.print(table)
    _out.print(f"certified: true (inside the box certified at delta "
               f"{doc['inflate']['delta']:.4g}); wrote {out}")


def reach(
    box: Annotated[Path, typer.Argument(help="certified box JSON (motionspec inflate)")],
    outputs: Annotated[str | None, typer.Option(
        help="comma-separated targets whose values are mapped (default: every target, in "
             "task order); the range of the first is computed at --level of the last")] = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="reach JSON to write")] = Path(
        "reach.json"),
    level: Annotated[str | None, typer.Option(
        "--level", "--height", help="value of the last output for the range of the first "
                                    "(SI or with a unit; default: its task value)")] = None,
    samples: Annotated[int, typer.Option(help="random motions of the box", min=1,
                                         max=1_000_000)] = 2000,
    replan_samples: Annotated[int, typer.Option(
        help="random motions projected onto the other equalities", min=0,
        max=100_000)] = 500,
    splits: Annotated[int, typer.Option(help="2^splits sub-boxes for the enclosure", min=0,
                                        max=18)] = 12,
    seed: Annotated[int, typer.Option(help="random seed")] = 0,
    equalities: Annotated[str | None, typer.Option(
        help="comma-separated task equalities to keep (default: all); the seed's re-planning "
             "keeps only those whose targets change, e.g. --equalities ball_contact")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Map the task outputs (contact point, ...) the certified box can reach: samples, a
    guaranteed outer enclosure, and the range of one output at a level of another."""
    import json

    from motionspec.reach import reach as run_reach
    from motionspec.replan import Replanner
    from motionspec.result import atomic_write_text, read_json
    from motionspec.spec.units import si_unit

    with _errors(), _interruptible() as stop:
        out = _output_path(output, inputs=(box,))
        doc = read_json(box)
        replanner = Replanner.from_document(doc, box, equalities=_names(equalities))
        task = replanner.problem.task
        _not_an_input(out, "-o", _task_inputs(task))
        names = tuple(n.strip() for n in outputs.split(",")) if outputs else tuple(task.targets)
        for n in names:
            if n not in replanner.default_targets:
                raise SpecError("--outputs", f"unknown target {n!r}",
                                f"valid targets: {', '.join(sorted(replanner.default_targets))}")
        value = None
        if level is not None:
            value = _target_value(names[-1], level.strip(), task.target_kinds)
        with _progress(quiet) as say:
            say("sampling the box, enclosing its outputs and solving for the range")
            result = run_reach(replanner, names, value, samples=samples,
                               replan_samples=replan_samples, splits=splits, seed=seed)
        from motionspec.result import relative_path

        text = json.dumps(result.as_dict(relative_path(box, out.parent)), allow_nan=False) + "\n"
        stop()
        atomic_write_text(out, text, "reach file")
    if quiet:
        return
    unit = {n: si_unit(task.target_kinds.get(n)) for n in names}

    def span(lo: float, hi: float, name: str) -> str:
        return f"[{lo:.4g}, {hi:.4g}] {unit[name]}".rstrip()

    def spans(lo, hi) -> str:
        return ", ".join(f"{n} {span(lo[k], hi[k], n)}" for k, n in enumerate(names))

    enc = result.enclosure
    _out.print(f"[bold]{escape(str(box))}[/]: what the certified box reaches", markup=True)
    for label, pts, mask, what in (
        ("image", result.image_samples, None,
         "every motion of the box, the other equalities ignored"),
        ("replannable", result.replan_samples, enc.replannable,
         f"keeping {', '.join(result.held) or 'nothing else'}: what motionspec replan reaches"),
    ):
        _out.print(f"  {label} ({what})")
        if len(pts):
            _out.print(f"    {len(pts)} samples: {spans(pts.min(axis=0), pts.max(axis=0))}")
        hull = enc.hull(mask)
        count = len(enc.lower) if mask is None else int(mask.sum())
        _out.print(f"    guaranteed outer ({count}/{len(enc.lower)} sub-boxes): "
                   + (spans(*hull) if hull else "empty"))
    if result.level is not None:
        first, last = names[0], names[-1]
        _out.print(f"{first} at {last} = {result.level:.4g} {unit[last]}:".replace(" :", ":"))
        for label, r in (("image", result.image_range), ("replannable", result.replan_range)):
            nlp = span(*r.nlp, first) if r.nlp else "none found"
            smp = (f"{r.n_samples} samples within ±{r.band:.2g} {unit[last]}: "
                   f"{span(*r.samples, first)}"
                   if r.samples else f"no sample within ±{r.band:.2g} {unit[last]}")
            outer = span(*r.outer, first) if r.outer else "empty"
            _out.print(f"  {label:<12} NLP ends (witness motions) {nlp}; {smp}; "
                       f"guaranteed outer {outer}")
    _out.print(f"wrote {out}")


def atlas(
    task: Annotated[Path, typer.Argument(help="task YAML file (with an inflate: section)")],
    ranges: Annotated[list[str], typer.Option(
        "--range", help="NAME=LO..HI: a target's range, SI or with units (ball.x=-1cm..1.7cm); "
                        "repeat for several")],
    output: Annotated[Path, typer.Option("-o", "--output", help="atlas folder to write "
                                         "(re-running the same command resumes it)")],
    max_boxes: Annotated[int, typer.Option(help="most seeds (boxes) in the atlas", min=1,
                                           max=100_000)] = 20,
    seconds: Annotated[float | None, typer.Option(
        help="time budget: no new round of seeds after this many seconds", min=1.0)] = None,
    box_seconds: Annotated[float, typer.Option(
        help="each box's inflation budget (the task's inflate: seconds)", min=1.0)] = 60.0,
    workers: Annotated[int | None, typer.Option(
        help="worker processes of the local Dask cluster (default: one per core)", min=1,
        max=1024)] = None,
    scheduler: Annotated[str | None, typer.Option(
        help="address of an existing Dask scheduler (tcp://HOST:PORT) instead of a local "
             "cluster")] = None,
    grid: Annotated[int | None, typer.Option(
        help="grid targets per range for the coverage (default: about 1,000 in all)", min=2,
        max=10_000)] = None,
    batch: Annotated[int | None, typer.Option(
        help="seeds per round (default: the number of workers)", min=1, max=10_000)] = None,
    equalities: Annotated[str | None, typer.Option(
        help="comma-separated task equalities re-planning keeps (default: all), e.g. "
             "--equalities ball_contact (the seed's re-planning)")] = None,
    parameters: Annotated[str | None, typer.Option(
        "--parameters", help="each box's parameters instead of the task's "
        "inflate.parameters, as for motionspec inflate: auto:K or NAME\\[i],...")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Cover a range of targets with certified boxes (plan, certify, inflate, reach per
    seed, as Dask tasks), adding seeds where holes remain; writes DIR/atlas.json.

    The coverage is the share of a grid of targets over the ranges that some box's
    re-planner (its certificate replayed) re-plans: each such motion is certified. Once
    every grid target is covered, seeds go to the centres of grid cells, then to the
    probes (a Halton sequence over the ranges), that no box re-plans (cracks between the
    boxes' patches of targets).
    """
    from motionspec.atlas import build_atlas, check_ranges
    from motionspec.spec import load_task

    with _errors():
        folder = _output_folder(output, inputs=(task,), writes=("atlas.json", "boxes"))
        spec = load_task(task)
        parsed = [_parse_range(item, spec.target_kinds, spec.targets) for item in ranges]
        check_ranges(parsed, spec.targets)
        box_parameters = None if parameters is None else _box_parameters(parameters)
        n_workers = workers or os.cpu_count() or 1
        points = None
        if grid is not None:
            points = [grid if r.upper > r.lower else 1 for r in parsed]
        with _progress(quiet) as say:
            doc = build_atlas(task, parsed, folder, workers=n_workers, scheduler=scheduler,
                              max_boxes=max_boxes, seconds=seconds, box_seconds=box_seconds,
                              points=points, batch=batch,
                              equalities=_names(equalities),
                              parameters=box_parameters, progress=say)
        if not doc["boxes"]:
            from motionspec.errors import SolveError

            first = doc["failed"][0]["reason"] if doc["failed"] else "none tried"
            raise SolveError(f"{task}: no seed gave a certified box "
                             f"({len(doc['failed'])} failed; first: {first})")
    if quiet:
        return
    cov = doc["coverage"]
    resumed = sum(b["resumed"] for b in doc["boxes"])
    _out.print(f"[bold]atlas[/] of {escape(doc['task']['name'])}: {len(doc['boxes'])} boxes "
               f"({resumed} resumed), {len(doc['failed'])} failed seeds, "
               f"{doc['build']['rounds']} rounds, {doc['build']['elapsed']:.1f} s", markup=True)
    _out.print(f"coverage: {100 * cov['share']:.1f} % ({cov['covered']} of "
               f"{cov['grid_targets']} grid targets re-planned by a box whose certificate "
               f"was replayed); {len(doc['holes'])} holes; {cov['centres_covered']} of "
               f"{cov['cells']} grid cells' centres and {cov['probes_covered']} of "
               f"{cov['probes']} probes re-planned")
    for hole in doc["holes"][:5]:
        _out.print("  hole: " + ", ".join(f"{r['name']} = {v:.4g}"
                                          for r, v in zip(doc["ranges"], hole, strict=True)))
    _out.print(f"wrote {folder / 'atlas.json'}")


def _replan_atlas(folder: Path, items: list[str], closest: bool,
                  equalities: list[str] | None, quiet: bool):
    """Re-plan from an atlas folder: ``(replanner, solution, requested, build seconds)``."""
    import time

    from motionspec.atlas import Atlas, AtlasUnreachable

    start = time.perf_counter()
    atlas = Atlas.from_dir(folder, equalities)
    requested = _parse_sets(items, atlas.task.target_kinds, atlas.default_targets)
    try:
        found = atlas.solve(requested)
    except AtlasUnreachable as exc:
        if not closest or exc.nearest is None:
            raise
        found = atlas.solve(exc.nearest)
    if not quiet:
        _err.print(f"atlas {folder}: box {found.key} ({found.box_file.name}) re-plans the "
                   f"targets; {found.tried} box(es) tried")
    return (found.replanner, found.solution, requested,
            time.perf_counter() - start - found.solution.seconds)
