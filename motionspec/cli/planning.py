"""The commands that make and check certified motions: ``plan``, ``inflate`` and ``verify``."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from motionspec.cli.paths import _not_an_input, _output_path, _task_inputs
from motionspec.cli.terminal import _errors, _out, _progress
from motionspec.cli.values import _box_parameters
from motionspec.errors import SpecError


def _margin_table(title: str, margins: dict[str, Any]) -> Table:
    table = Table(title=title, title_justify="left")
    for col in ("family", "worst margin", "where", "s", "violations"):
        # fold, not ellipsis: the component names its joint in full (q[WAIST_L_LR_joint])
        table.add_column(col, justify="right" if col != "family" else "left",
                         overflow="fold", min_width=len(col))
    for family, m in margins.items():
        if family == "samples":
            continue
        table.add_row(family, f"{m['worst_margin']:+.4g} {m.get('unit', '')}",
                      m["component"], f"{m['s']:.4f}", str(m["violations"]))
    return table


def plan(
    task: Annotated[Path, typer.Argument(help="task YAML file, or a bundled task's name "
                                          "(motionspec examples)")],
    output: Annotated[Path, typer.Option("-o", "--output", help="result JSON to write")] = Path(
        "plan.json"),
    points: Annotated[int | None, typer.Option(help="grid points (default: the task's)",
                                               min=2, max=100000)] = None,
    backend: Annotated[str | None, typer.Option(
        help="evaluation backend: grid, interval or taylor (default: the task's)")] = None,
    certify: Annotated[bool, typer.Option(
        "--certify", help="certify with the taylor backend (same as --backend taylor)")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="no progress, no table")] = False,
) -> None:
    """Plan the task's optimal motion and write it as a result file.

    With a verified backend (interval, taylor) the grid solution is certified over the whole
    time range and re-solved where needed; the result says certified: true|false.
    """
    from motionspec import registry
    from motionspec.planning import plan as run_plan
    from motionspec.result import plan_document, write_json
    from motionspec.spec import load_task

    with _errors():
        out = _output_path(output, inputs=(task,))
        if backend is not None and backend not in registry.backends():
            names = registry.backends().names()
            raise SpecError("--backend", f"unknown backend {backend!r}",
                            f"use one of: {', '.join(names)}")
        spec = load_task(task)
        _not_an_input(out, "-o", _task_inputs(spec))
        if certify or backend:
            spec = replace(spec, backend=replace(spec.backend, name=backend or "taylor"))
        with _progress(quiet) as say:
            result = run_plan(spec, progress=say, points=points)
        doc = plan_document(result, out)
        write_json(doc, out)
    if quiet:
        return
    st = result.stats
    _out.print(
        f"[bold]{escape(spec.name)}[/]: {st.status} ({st.ipopt_status}) in {st.iterations} "
        f"iterations; cost {result.cost:.6g}, T = {result.duration:.4f} s", markup=True
    )
    t = result.times
    _out.print(f"times: compile {t['compile']:.2f} s, build {t['build']:.2f} s "
               f"({'compiled C' if doc['solver']['compiled'] else 'interpreted'}), "
               f"solve {t['solve']:.2f} s")
    worst_eq = max((abs(r) for e in result.residuals for r in e["residual"]), default=0.0)
    _out.print(f"equalities: worst residual {worst_eq:.2e}")
    _out.print(_margin_table(f"margins on the {len(result.samples)}-point grid",
                             doc["margins"]["grid"]))
    _out.print(_margin_table(f"margins on {doc['margins']['dense']['samples']} dense samples "
                             "(between grid points: not guaranteed by a grid plan)",
                             doc["margins"]["dense"]))
    cert = doc.get("certificate")
    if cert:
        units = cert.get("units", {})
        fams = ", ".join(f"{f} {v:+.3g} {units.get(f, '')}".rstrip()
                         for f, v in cert["families"].items())
        _out.print(f"certificate ({cert['backend']}, {cert['intervals']} intervals, "
                   f"{cert['rounds']} round(s), {cert['seconds']:.2f} s): largest upper bound "
                   f"of value - limit per family: {fams}")
        sip = cert["sip"]
        for k, r in enumerate(sip["rounds"], 1):
            _out.print(f"round {k}: {r['added']} instant(s) added ({r['grid_points']} grid "
                       f"points), eps {r['eps']:.3g} of each span, worst excess ({r['by']}) "
                       f"{r['family']} {r['worst_excess']:+.3g} {r['unit']}")
        _out.print(f"price of safety ({sip['method']}): "
                   f"{sip['price_of_safety_percent']:.3f} % (plain grid cost "
                   f"{sip['grid_cost']:.6g}, certified cost {sip['cost']:.6g})")
    _out.print(f"certified: {doc['certified']}; wrote {out}")


def _task_of(doc: dict, path: Path):
    """The task a result was planned from, checked against the hash the result recorded."""
    from motionspec.result import task_of

    return task_of(doc, path)


def inflate(
    result: Annotated[Path, typer.Argument(help="plan result JSON")],
    output: Annotated[Path, typer.Option("-o", "--output", help="box JSON to write")] = Path(
        "box.json"),
    parameters: Annotated[str | None, typer.Option(
        "--parameters", help="the box's parameters instead of the task's inflate.parameters: "
        "auto:K (the K coefficients that move the targets most), or NAME\\[i],... (joint or "
        "group NAME, coefficient i; T for the duration)")] = None,
    max_pieces: Annotated[int | None, typer.Option(
        "--max-pieces", min=1, max=100_000_000,
        help="branch-and-bound pieces per box checked, instead of the task's "
             "inflate.max_pieces (default 4,000): a larger budget decides larger boxes, "
             "at more time per check")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Find the largest certified box of safe motions around the plan (task's inflate:)."""
    import math

    from motionspec.errors import NotCertifiedError, Origin
    from motionspec.inflation import inflate as run_inflate
    from motionspec.inflation import inflate_spec
    from motionspec.result import box_document, read_json, write_json
    from motionspec.sip.problem import compile_task

    with _errors():
        out = _output_path(output, inputs=(result,))
        doc = read_json(result)
        if doc["kind"] != "plan":
            raise SpecError(str(result), f"kind is {doc['kind']!r}", "inflate a plan result")
        if doc["certified"] is not True:
            raise NotCertifiedError(
                Origin(str(result), None, "certified"), "the plan is not certified, so no box "
                "around it can be", "plan with a verified backend (motionspec plan TASK "
                "--backend taylor) or check the plan with motionspec verify")
        override = None if parameters is None else _box_parameters(parameters)
        problem = compile_task(_task_of(doc, result))
        _not_an_input(out, "-o", _task_inputs(problem.task))
        x_star = np.asarray(doc["decision"]["x"], dtype=float)
        spec = inflate_spec(problem, x_star, override)
        if max_pieces is not None:
            spec = replace(spec, max_pieces=max_pieces)
        with _progress(quiet) as say:
            try:
                box = run_inflate(problem, x_star, spec, progress=say)
            except NotCertifiedError as exc:  # the motion is the plan file's: name it
                raise NotCertifiedError(Origin(str(result), None, "decision.x"), exc.problem,
                                        exc.fix) from None
        box_doc = box_document(doc, box, problem, out, result)
        write_json(box_doc, out)
    if quiet:
        return
    table = Table(title=f"feasible box: delta = {box.delta:.4g} ({box.check.status}, "
                  f"{box.check.pieces} pieces, {box.seconds:.1f} s)", title_justify="left")
    for col in ("parameter", "optimal", "lower", "upper"):
        table.add_column(col, justify="left" if col == "parameter" else "right")
    lo, hi = box.bounds()
    for label, i in zip(box.spec.labels, box.spec.indices, strict=True):
        f = (lambda v: f"{v:.4f} s") if i == 0 else (lambda v: f"{math.degrees(v):.2f} deg")
        table.add_row(label, f(x_star[i]), f(lo[i]), f(hi[i]))
    _out.print(table)
    larger = box.larger
    ce = larger.get("counterexample")
    why = ""
    if ce:
        why = f" ({ce['term'] + ': ' if ce.get('term') else ''}{ce['component']})"
    elif larger["status"] == "undecided":
        rows = larger.get("unproven") or []
        why = (f" (its budget ran out: {box.spec.max_pieces:,} pieces or inflate.seconds; "
               "--max-pieces raises the first"
               + (f"; not proven: {'; '.join(rows[:3])}" if rows else "") + ")")
    _out.print(f"a box 5% larger (delta {larger['delta']:.4g}): {larger['status']}{why}")
    _out.print(f"certified: {str(box_doc['certified']).lower()}; wrote {out}")
    if not box_doc["certified"]:
        raise typer.Exit(1)


def verify(
    result: Annotated[Path, typer.Argument(help="result JSON (plan, box or replan)")],
    backend: Annotated[str, typer.Option(help="verified backend: taylor or interval")] = "taylor",
    samples: Annotated[int, typer.Option(help="dense samples for the sampling report",
                                         min=2, max=10_000_000)] = 100_000,
    intervals: Annotated[int, typer.Option(help="initial time intervals", min=1,
                                           max=100_000)] = 100,
    box_motions: Annotated[int, typer.Option(
        help="for a box: random motions of the box to sample densely (plus its corners)",
        min=0, max=100_000)] = 200,
    task: Annotated[Path | None, typer.Option(
        help="check the motion against another task file's inequalities (same robot, "
             "joints and basis) instead of its own")] = None,
    accept_versions: Annotated[bool, typer.Option(
        "--accept-versions", help="accept terms provided by another version of their "
        "distribution than the result recorded (said, not failed)")] = False,
) -> None:
    """Re-derive every inequality from the result's task, recompute the certificate (for a
    box: replay its pieces), check the file's limits, and sample the motion densely.

    Exit code 0 when certified, 1 when not (naming the terms not proven, the first contract
    field the task does not give, a dense sample past a limit, or a term of another
    distribution version), 2 on bad input.
    """
    from motionspec.verification import verify as run_verify

    with _errors(), _progress(False) as say:
        say(f"re-deriving {result}'s inequalities and certifying with the {backend} backend")
        check = run_verify(result, backend, samples, intervals, motions=box_motions,
                           task=task, accept_versions=accept_versions)
    cert, dense = check.certificate, check.dense
    table = Table(title=f"{result}: {cert.backend} certificate over {len(cert.leaves)} "
                  f"intervals, {dense.samples} dense samples", title_justify="left")
    for col in ("family", "largest upper bound", "dense worst margin", "where (t s)",
                "violating samples"):
        table.add_column(col, justify="left" if col == "family" else "right",
                         overflow="fold")
    bounds = cert.by_family()
    # Values in their terms' units; a family no term owns (the ZMP's contact force row) in
    # its certificate rows' unit.
    value_units = {**cert.units, **check.units}
    for family in list(bounds) + [f for f in dense.worst if f not in bounds]:
        bound = (f"{bounds[family]:+.4g} {cert.units.get(family, '')}" if family in bounds
                 else "-")
        if family in dense.worst:
            comp, t = dense.where[family]
            worst, where = f"{dense.worst[family]:+.4g} {value_units.get(family, '')}", \
                f"{comp} ({t:.4f})"
        else:  # no term of the family is sampled (none holds a window sample)
            worst, where = "-", "-"
        table.add_row(family, bound, worst, where, str(dense.violations.get(family, 0)))
    _out.print(table)
    _out.print(f"checked against: {check.task}")
    _out.print(f"re-checked terms ({len(check.terms)}): {', '.join(check.terms)}")
    if check.contract is not None:
        _out.print(f"contract differs from the task: {check.contract}")
    if check.unproven:
        _out.print(f"not proven: {', '.join(check.unproven)}")
    for line in check.limits[:5]:
        _out.print(f"limits differ from the task: {line}")
    bad = dense.first_violation()
    if bad is not None:
        family, term, comp, t, excess = bad
        count = sum(dense.violations.values())
        _out.print(f"dense samples past a limit: {count}; worst {comp} of {term} at t = "
                   f"{t:.6g} s, by {excess:.4g} {value_units.get(family, '')}".rstrip())
    for line in check.versions:
        _out.print(f"{'accepted' if accept_versions else 'another version'}: {line}"
                   + ("" if accept_versions else " (--accept-versions accepts it)"))
    for s_, c, v, _ in cert.violations[:5]:
        _out.print(f"violation: {cert.components[c]} exceeds its limit by {v:.3g} at s = {s_:.5f}")
    _out.print(f"certified: {str(check.certified).lower()}")
    if not check.certified:
        raise typer.Exit(1)
