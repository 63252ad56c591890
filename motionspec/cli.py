"""The ``motionspec`` command line: parse, call the API, print.

Every expected failure is a :class:`MotionspecError`: it is printed as one line on stderr and
the process exits with the error's code (2 for bad input, 1 for a failed solve).
"""

from __future__ import annotations

import csv
import io
import json
import os
import sys
import warnings
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from motionspec.errors import MotionspecError, SpecError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    help="Plan humanoid motions certified safe over continuous time, and re-plan them fast.",
)

# soft_wrap: plain lines are never broken at the console width (tables still fit it), so a
# message stays one line and a path in it stays whole.
# No markup by default: joint and frame names such as tau[left_hip_yaw_joint] are printed as
# they are (rich would read the brackets as tags and drop them); styled lines opt in and escape.
# emoji=False: rich would render "task.yaml:100: ..." as "task.yaml💯 ..." (":100:" is an
# emoji code), which breaks the file:line of an error message.
_err = Console(stderr=True, highlight=False, soft_wrap=True, markup=False, emoji=False)
_out = Console(highlight=False, soft_wrap=True, markup=False, emoji=False)


def _fail(exc: MotionspecError) -> None:
    # Escaped: a message may quote text in brackets (a fix such as pip install
    # 'motionspec[robots]'), which rich would otherwise take for markup and drop.
    _err.print(f"[bold red]error:[/] {escape(str(exc))}", soft_wrap=True, markup=True)
    raise typer.Exit(exc.exit_code)


def _warn_line(message: Warning | str, category: type[Warning], filename: str, lineno: int,
               file: Any = None, line: str | None = None) -> None:
    """A warning as one line on stderr (Python's default adds the source line that raised it)."""
    _err.print(f"[yellow]warning:[/] {escape(' '.join(str(message).split()))}", soft_wrap=True,
               markup=True)


class _WithoutCasadi:
    """``sys.stderr`` less CasADi's own lines (``CasADi - <date> WARNING(...)``): CasADi
    writes its warnings (a NaN or inf met while evaluating a function, a solver that
    stopped) through Python's ``sys.stderr``, one line each, and every case they describe
    reaches the user as motionspec's own one-line message and exit code."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self._line = ""

    def write(self, text: str) -> int:
        self._line += text
        *lines, self._line = self._line.split("\n")
        for line in lines:
            if not line.startswith("CasADi - "):
                self._stream.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        if self._line and not "CasADi - ".startswith(self._line[:9]):
            self._stream.write(self._line)
            self._line = ""
        self._stream.flush()

    def finish(self) -> None:
        """Write what is left of an unfinished line, unless it is CasADi's."""
        if self._line and not self._line.startswith("CasADi - "):
            self._stream.write(self._line)
        self._line = ""
        self._stream.flush()

    def __getattr__(self, name: str) -> Any:  # isatty, fileno, encoding, ...
        return getattr(self._stream, name)


@contextmanager
def _errors():
    stderr = sys.stderr
    sys.stderr = filtered = _WithoutCasadi(stderr)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warn_line
            try:
                yield
            except MotionspecError as exc:
                _fail(exc)
    finally:
        filtered.finish()
        sys.stderr = stderr


@contextmanager
def _interruptible():
    """Ctrl-C (SIGINT) ends the block with KeyboardInterrupt (exit 130), whatever CasADi
    did with it: a solver can swallow the interrupt raised in its callbacks and report a
    failed solve, or go on. Yields ``stop()``, to call before writing anything: it raises
    if a SIGINT came, so nothing is written after one."""
    from motionspec.sip.ipopt import interrupts_seen

    with interrupts_seen() as seen:
        def stop() -> None:
            if seen:
                raise KeyboardInterrupt

        try:
            yield stop
        except Exception:
            if seen:  # the failure is the interrupt's doing, not the input's
                raise KeyboardInterrupt from None
            raise
        stop()


@contextmanager
def _progress(quiet: bool):
    """A spinner on stderr while long work runs; yields a ``say(message)`` callable."""
    if quiet or not _err.is_terminal:
        def say(msg: str) -> None:
            if not quiet:
                _err.print(f"[dim]{escape(msg)}...[/]", markup=True)
        yield say
        return
    with _err.status("starting") as status:
        yield lambda msg: status.update(f"{escape(msg)}...")


def _same_file(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` name one file (links and relative paths resolved)."""
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


def _not_an_input(path: Path, flag: str, inputs: tuple[Path, ...]) -> None:
    """An output may not overwrite what the command reads (a file, or a file inside an
    input folder such as an atlas): the input would be gone, or half-replaced, when the
    command fails."""
    for given in inputs:
        if _same_file(path, given) or (given.is_dir() and _inside(path, given)):
            raise SpecError(str(path), f"{flag} names an input of the command ({given})",
                            "write the output to another file")


def _task_inputs(task: Any) -> tuple[Path, ...]:
    """The files a loaded task was read from: the task, its robot file, its URDF."""
    return (task.file, task.robot.file, task.robot.urdf)


def _output_path(path: Path, flag: str = "-o", inputs: tuple[Path, ...] = ()) -> Path:
    """Refuse an output path that cannot be written, or that names an input, before any
    work is done."""
    if path.is_dir():
        raise SpecError(str(path), f"{flag} names a directory", "give a file name")
    _not_an_input(path, flag, inputs)
    _writable_ancestor(path, path.parent, flag, "give a path inside a writable folder")
    return path


def _writable_ancestor(path: Path, folder: Path, flag: str, fix: str) -> None:
    """The nearest existing folder of ``folder`` (missing ones are created when written)
    must be a writable directory."""
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        raise SpecError(str(path), f"{flag}: {folder} is not a directory",
                        "give a path inside a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SpecError(str(path), f"{flag}: the folder {folder} is not writable", fix)


def _output_folder(path: Path, flag: str = "-o", inputs: tuple[Path, ...] = (),
                   writes: tuple[str, ...] = ()) -> Path:
    """Refuse a folder that cannot be written into (or made), or whose entries the command
    writes (``writes``, names in it) hold one of its ``inputs``, before any work is done."""
    if path.exists() and not path.is_dir():
        raise SpecError(str(path), f"{flag} names a file", "give a folder")
    for given in inputs:
        for name in writes:
            if _same_file(given, path / name) or _inside(given, path / name):
                raise SpecError(str(path), f"{flag}: the command writes {path / name}, "
                                f"which is its input {given}", "write into another folder")
    _writable_ancestor(path, path, flag, "give a writable folder")
    return path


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


@app.command()
def validate(task: Annotated[Path, typer.Argument(help="task (or robot) YAML file")]) -> None:
    """Check a task file: schema, units, names against the robot and its URDF.

    A robot file (recognised by its keys: urdf, feet, ...) is checked alone: its URDF, frames,
    feet, groups, posture and limits.
    """
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task
    from motionspec.spec.loader import is_robot_file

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


@app.command()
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


@app.command()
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


def _box_parameters(text: str) -> list[dict[str, Any]] | dict[str, Any]:
    """``--parameters``: ``auto:K``, or comma-separated ``NAME[i]`` (a planned joint or a
    robot group, coefficient i) and ``T`` items -> the task file's ``inflate.parameters``."""
    import re

    text = text.strip()
    auto = re.fullmatch(r"auto\s*:\s*(\d+)", text)
    if auto:
        return {"auto": int(auto.group(1))}
    items: list[dict[str, Any]] = []
    for part in (p.strip() for p in text.split(",")):
        if part == "T":
            items.append({"duration": True})
            continue
        item = re.fullmatch(r"([A-Za-z_][\w.-]*)\[(\d+)\]", part)
        if item is None:
            raise SpecError("--parameters", f"{part!r} is not NAME[i], T or auto:K",
                            "e.g. --parameters auto:8, or --parameters "
                            "L_LFE_L_KN_joint[2],L_LAA_L_LFE_joint[2],T")
        items.append({"joints": [item.group(1)], "index": int(item.group(2))})
    return items


@app.command()
def inflate(
    result: Annotated[Path, typer.Argument(help="plan result JSON")],
    output: Annotated[Path, typer.Option("-o", "--output", help="box JSON to write")] = Path(
        "box.json"),
    parameters: Annotated[str | None, typer.Option(
        "--parameters", help="the box's parameters instead of the task's inflate.parameters: "
        "auto:K (the K coefficients that move the targets most), or NAME[i],... (joint or "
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


@app.command()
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


@app.command()
def export(
    result: Annotated[Path, typer.Argument(help="result JSON (plan, box or replan)")],
    output: Annotated[Path, typer.Option("-o", "--output", help="CSV to write")] = Path(
        "traj.csv"),
    rate: Annotated[float, typer.Option(help="samples per second (Hz)", min=1.0,
                                        max=100000.0)] = 1000.0,
) -> None:
    """Write t, q, qd, qdd and torque per planned joint at a fixed rate, for a controller."""
    from motionspec.motion import Motion
    from motionspec.result import atomic_write_text

    with _errors():
        out = _output_path(output, inputs=(result,))
        motion = Motion.from_file(result)
        n = _samples_within(motion.duration, rate)
        if n > MAX_ROWS:
            raise SpecError(str(result), f"trajectory.duration: {motion.duration:g} s at "
                            f"{rate:g} Hz gives {n} rows, over {MAX_ROWS}", "lower --rate")
        t = np.arange(n) / rate
        if t[-1] < motion.duration:  # the last row is the motion's end, exactly
            t = np.append(t, motion.duration)
            n += 1
        s = np.minimum(t / motion.duration, 1.0)
        q, qd, qdd = motion.state(s)
        tau, _, _ = motion.dynamics_at(s)
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        header = ["t"]
        for kind in ("q", "qd", "qdd", "tau"):
            header += [f"{kind}[{j}]" for j in motion.joints]
        writer.writerow(header)
        table = np.vstack([t[None, :], q, qd, qdd, tau]).T
        # t at full precision (the last row is t = T exactly); the values to 9 digits.
        writer.writerows([[repr(float(row[0]))] + [f"{v:.9g}" for v in row[1:]]
                          for row in table])
        atomic_write_text(out, buf.getvalue(), "CSV file")
    _out.print(f"wrote {out}: {n} rows at {rate:g} Hz, {len(motion.joints)} joints "
               "(rad, rad/s, rad/s^2, N m)")


MAX_ROWS = 1_000_000  # export: 100 s at 10 kHz; a CSV of a few hundred MB


def _samples_within(duration: float, rate: float) -> int:
    """How many instants k / rate, k = 0, 1, ..., lie in [0, duration]: floor(T rate) + 1.

    The product is rounded, so it is nudged up (0.29 * 100 = 28.999999999999996, yet
    29 / 100 == 0.29) and then every kept instant is checked against the duration.
    """
    n = int(np.floor(duration * rate + 1e-9)) + 1
    while n > 1 and (n - 1) / rate > duration:
        n -= 1
    return n


_PLAIN_NUMBER = r"\s*[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][-+]?[0-9]+)?\s*"


def _target_value(name: str, text: str, kinds: dict[str, str], flag: str = "--set") -> float:
    """A target's new value from the command line: SI, or with a unit of the target's kind."""
    import re

    from motionspec.spec import parse_quantity, parse_quantity_any

    where = f"{flag} {name}"
    if re.fullmatch(_PLAIN_NUMBER, text):
        # parse_quantity refuses a unit-less *string* (a YAML "3" is a typo for 3 cm);
        # on the command line a bare number is SI, as the help says.
        return parse_quantity(float(text), kinds.get(name, "length"), where)
    if name in kinds:
        return parse_quantity(text, kinds[name], where)
    return parse_quantity_any(text, where)[0]


def _parse_sets(items: list[str], kinds: dict[str, str],
                valid: dict[str, float]) -> dict[str, float]:
    """``--set NAME=VALUE`` options -> {name: SI value}; names (of ``valid``, the task's
    targets) checked before values."""
    out: dict[str, float] = {}
    for item in items:
        name, eq, text = item.partition("=")
        name = name.strip()
        if not eq or not name or not text.strip():
            raise SpecError("--set", f"{item!r} is not NAME=VALUE",
                            "e.g. --set ball.x=1.5cm or --set ball.x=0.015")
        if name not in valid:
            raise SpecError("--set", f"unknown target {name!r}",
                            f"valid targets: {', '.join(sorted(valid))}")
        if name in out:
            raise SpecError("--set", f"{name} is set twice", "set each target once")
        out[name] = _target_value(name, text.strip(), kinds)
    return out


def _names(csv_names: str | None) -> list[str] | None:
    return [n.strip() for n in csv_names.split(",") if n.strip()] if csv_names else None


@app.command()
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


@app.command()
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


def _parse_range(item: str, kinds: dict[str, str], valid: dict[str, float]):
    """``--range NAME=LO..HI`` -> :class:`motionspec.atlas.TargetRange` (SI), names first."""
    import math

    from motionspec.atlas import TargetRange

    name, eq, text = item.partition("=")
    name = name.strip()
    lo_text, dots, hi_text = text.partition("..")
    if not eq or not name or not dots or not lo_text.strip() or not hi_text.strip():
        raise SpecError("--range", f"{item!r} is not NAME=LO..HI",
                        "e.g. --range ball.x=-1cm..1.7cm")
    if name not in valid:
        raise SpecError("--range", f"unknown target {name!r}",
                        f"valid targets: {', '.join(sorted(valid))}")
    lo, hi = (_target_value(name, t.strip(), kinds, "--range") for t in (lo_text, hi_text))
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise SpecError(f"--range {name}", "the bounds must be finite", "e.g. 1cm..2cm")
    if lo > hi:
        raise SpecError(f"--range {name}", f"LO {lo:g} is above HI {hi:g}",
                        "write LO..HI with LO <= HI")
    return TargetRange(name, lo, hi)


@app.command()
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
        "inflate.parameters, as for motionspec inflate: auto:K or NAME[i],...")] = None,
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


@app.command()
def simulate(
    result: Annotated[Path, typer.Argument(help="result JSON (plan, box or replan)")],
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="the simulation report (JSON) to write")] = None,
    controller: Annotated[str, typer.Option(
        help="feedforward (planned torque + joint PD), torque (planned torque only) or "
             "position (PD only)")] = "feedforward",
    kp: Annotated[str, typer.Option(help="PD stiffness, N m/rad")] = "100",
    kd: Annotated[str, typer.Option(help="PD damping, N m s/rad")] = "1",
    friction: Annotated[str, typer.Option(help="friction coefficient of soles and floor")] = "1",
    hold: Annotated[str, typer.Option(help="how long q(T) is held after the motion")] = "1 s",
    settle: Annotated[str, typer.Option(help="how long q(0) is held before it")] = "0.2 s",
    dt: Annotated[str, typer.Option(help="MuJoCo time step")] = "0.25 ms",
    samples: Annotated[str, typer.Option(
        help="a box result: also simulate this many motions drawn from the box")] = "0",
    robot: Annotated[Path | None, typer.Option(
        help="robot file (default: the one the result's task names)")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Play a result in MuJoCo on a floor: does the robot stand?

    Settles in q(0), runs the motion under a joint controller, holds q(T); reports whether it
    fell or rocked onto a sole edge, the CoP against the planned ZMP, slip, tilt, frame and
    torque errors. Exit 1 when it fell or rocked (or MuJoCo's model does not reproduce the
    plan's dynamics), 2 on bad input."""
    with _errors():
        from motionspec.simulate.command import parse_options, run_command

        options, n_samples = parse_options(controller, kp, kd, friction, hold, settle, dt,
                                           samples)
        out = _output_path(output) if output is not None else None
        with _progress(quiet) as say:
            sim, text = run_command(result, options, robot, n_samples, out, say)
    for item in text:
        _out.print(item)
    if not sim.ok:
        raise typer.Exit(1)


@app.command()
def show(
    result: Annotated[Path, typer.Argument(help="result JSON (plan, box or replan), or an "
                                                "atlas folder (its coverage map)")],
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="folder for the figures (PNG and SVG)")] = None,
    html: Annotated[Path | None, typer.Option(
        "--html", help="one self-contained HTML report to write")] = None,
    reach: Annotated[Path | None, typer.Option(
        "--reach", help="reach JSON (motionspec reach) for the reachable outputs map")] = None,
    sim: Annotated[Path | None, typer.Option(
        "--sim", help="simulation report (motionspec simulate -o) of RESULT: CoP against "
                      "the ZMP and the sole tilt")] = None,
    live: Annotated[bool, typer.Option(
        "--live", help="serve the 3D view on meshcat's local server (loopback) until Ctrl-C")
    ] = False,
    port: Annotated[int | None, typer.Option(
        help="--live: the web page's port (default: the first free one from 7000)",
        min=1, max=65535)] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q")] = False,
) -> None:
    """Draw a result: joint trajectories, ZMP, box envelopes, kicking foot, reachable
    outputs, certificate; as figures (-o DIR) and/or an HTML report with a 3D view
    (meshcat); --live serves the 3D view for interactive use."""
    from motionspec.show import show as run_show
    from motionspec.show import show_atlas

    with _errors():
        if output is None and html is None and not live:
            raise SpecError("show", "nothing to write",
                            "give -o DIR and/or --html FILE (or --live)")
        if output is not None:
            _output_folder(output)
        if html is not None:
            _output_path(html, "--html", tuple(p for p in (result, reach) if p))
        if result.is_dir():  # an atlas folder (motionspec atlas): its coverage map
            written = show_atlas(result, output, html)
        elif output is not None or html is not None:
            written = run_show(result, output, html, reach, sim)
        else:
            written = []  # --live alone
    if not quiet and written:
        _out.print(f"wrote {len(written)} files"
                   + (f" into {output}" if output is not None else "")
                   + (f"; report {html}" if html is not None else ""))
    if live:
        from motionspec.show import serve_live

        with _errors():
            serve_live(result, reach, port, say=None if quiet else _out.print)


@app.command()
def examples() -> None:
    """List the bundled tasks: ``motionspec plan NAME`` (or validate, atlas) takes a name."""
    from motionspec.bundled import bundled_tasks

    for name, path in bundled_tasks().items():
        _out.print(f"{name}  {path}")


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``python -m motionspec``; returns the exit code.

    Runs the app exactly as the ``motionspec`` script does (standalone mode: usage errors and
    ``--help`` handled by typer), and turns its ``SystemExit`` into a return value.
    """
    try:
        app(args=argv)
    except SystemExit as exc:
        code = exc.code
        if code is None:
            return 0
        return code if isinstance(code, int) else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
