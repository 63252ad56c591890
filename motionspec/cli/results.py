"""The commands that use a result file: ``export`` (a CSV for a controller), ``simulate``
(MuJoCo) and ``show`` (figures and an HTML report)."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from motionspec.cli.paths import _output_folder, _output_path
from motionspec.cli.terminal import _errors, _out, _progress
from motionspec.errors import SpecError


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
