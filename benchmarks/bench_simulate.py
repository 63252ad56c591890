"""Benchmark of ``motionspec simulate`` (issue 23): the bundled kick played in MuJoCo.

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_simulate.py [--plan plan.json] [--repeats 5]

Without ``--plan`` it first plans the bundled kick (``motionspec plan
tasks/hoap3_kick.yaml``) into a temporary folder (not timed).

What it measures, each the median [min-max] of ``--repeats`` runs in this process, wall
clock and CPU time:

* ``simulate()`` as the command runs it: read the result, build the MuJoCo model (URDF
  parse, locked joints, sole boxes, compile), the model transfer check (11 instants of
  ``mj_inverse``), settle 0.2 s, the motion, hold 1 s at dt 0.25 ms; the kick falls (its
  kicking sole starts 2 cm into the floor) and the run stops there;
* the same with the run taken to the end of the hold whatever happens (``stop_on_fall``
  off): the cost of a full-length simulation of that plan;
* its phases: the model build, the transfer check, and the run's time per simulated second;
* the ``motionspec simulate`` command end to end (a fresh process: imports included).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

from _machine import machine_info  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 5.0


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    return [str(script)] if script.exists() else [sys.executable, "-m", "motionspec"]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _timed(fun) -> tuple[float, float, object]:
    wall, cpu = time.perf_counter(), time.process_time()
    out = fun()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def _row(name: str, samples: list[tuple[float, float]], note: str = "") -> str:
    walls = [w for w, _ in samples]
    cpus = [c for _, c in samples]
    return (f"| {name} | {statistics.median(walls):.3f} [{min(walls):.3f}-{max(walls):.3f}] | "
            f"{statistics.median(cpus):.3f} | {note} |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plan", type=Path, help="a plan to simulate (default: plan the kick)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    from motionspec.motion import Motion
    from motionspec.result import extra_frames_of, urdf_of
    from motionspec.simulate import SimOptions, equalities_of, robot_file_of, simulate
    from motionspec.simulate.model import build_model, check_transfer
    from motionspec.simulate.run import run

    with tempfile.TemporaryDirectory() as tmp:
        plan = args.plan
        if plan is None:
            plan = Path(tmp) / "plan.json"
            subprocess.run([*_cli(), "plan", "tasks/hoap3_kick.yaml", "-o", str(plan)],
                           cwd=ROOT, check=True, capture_output=True)
        options = SimOptions()
        full = dataclasses.replace(options, stop_on_fall=False)
        simulate(plan, options)  # warm: imports, casadi maps
        whole, whole_full, build, transfer, runs, cli = [], [], [], [], [], []
        first = None
        for _ in range(args.repeats):
            w, c, sim = _timed(partial(simulate, plan, options))
            whole.append((w, c))
            first = first or sim
            w, c, _ = _timed(partial(simulate, plan, full))
            whole_full.append((w, c))
            motion = Motion.from_file(plan)
            doc = motion.doc
            _, spec, support = robot_file_of(doc, plan)
            eqs = equalities_of(doc)
            w, c, model = _timed(partial(
                build_model, urdf_of(doc, plan), motion.joints, doc["robot"]["locked"],
                extra_frames_of(doc), support, tuple(spec.feet.values()),
                [f for _, f, _ in eqs], options.model_options()))
            build.append((w, c))
            transfer.append(_timed(partial(check_transfer, model, motion))[:2])
            w, c, _ = _timed(partial(run, model, motion, full, eqs))
            runs.append((w, c))
            w0, c0 = time.perf_counter(), _children_cpu()
            subprocess.run([*_cli(), "simulate", str(plan), "-q"], cwd=ROOT,
                           capture_output=True, check=False)
            cli.append((time.perf_counter() - w0, _children_cpu() - c0))
        r = first.runs[0][1]
        span = options.settle + r.duration + options.hold
        info = machine_info()
        print(f"# bench_simulate: {info['date']}, {info['nproc']} cores ({info['cpu']}), "
              f"Python {info['python']}, load average {os.getloadavg()[0]:.2f}")
        print(f"plan: {plan.name if args.plan else 'tasks/hoap3_kick.yaml'}, T = "
              f"{r.duration:.3f} s; {first.options.controller}, dt "
              f"{1000 * options.dt:g} ms, settle {options.settle:g} s, hold "
              f"{options.hold:g} s ({span / options.dt:.0f} steps in full)")
        print(f"result: fell {r.fell} (t = {r.fell_at}), tilt max {r.tilt_max:.2f} deg, "
              f"CoP - ZMP max {1000 * r.cop_error_max:.1f} mm")
        print()
        print("| what | wall s, median [min-max] | CPU s | note |")
        print("|---|---|---|---|")
        print(_row("simulate() as the command runs it", whole,
                   f"target <= {TARGET_S:g} s; stops at the fall"))
        print(_row("simulate(), run to the end of the hold", whole_full,
                   f"{span:.2f} s simulated"))
        print(_row("  model build (URDF -> MjSpec -> compile)", build))
        print(_row("  transfer check (11 x mj_inverse)", transfer))
        steps = span / options.dt
        med = statistics.median(w for w, _ in runs)
        print(_row("  run, full length", runs,
                   f"{1e6 * med / steps:.0f} us per step, {med / span:.2f} s per simulated s"))
        print(_row("motionspec simulate (fresh process)", cli, "imports included"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
