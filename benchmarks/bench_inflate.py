"""Feasible-box inflation of the HOAP-3 kick: the seed's six parameters, and all 61.

Run:  .venv/bin/python benchmarks/bench_inflate.py [--repeats 3] [--all-seconds 900]
                                                   [--x-order 2]

Plans (and certifies) the kick once, then times `inflate` in-process for the task's six
parameters (median of the repeats) and once for every parameter of X (61: the duration and
the 60 B-spline coefficients), with a time budget. Prints delta, the certificate's status and
pieces, whether a box 5% larger is refuted or unproven, and seconds. ``--x-order`` sets the
taylor backend's ``x_order`` (1: first-order forms in X only; 2, the default: the
second-order form too).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import casadi
import numpy as np
from _machine import cpu_model  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from motionspec.inflation import inflate, inflate_spec  # noqa: E402
from motionspec.planning import plan  # noqa: E402
from motionspec.spec import load_task  # noqa: E402


def machine() -> str:
    cpu = cpu_model()
    return (f"{os.cpu_count()} cores, {cpu}; Python {platform.python_version()}, "
            f"CasADi {casadi.__version__}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--all-seconds", type=float, default=900.0,
                        help="time budget of the 61-parameter inflation")
    parser.add_argument("--x-order", type=int, choices=(1, 2), default=2,
                        help="order of the taylor backend's forms in X over a box")
    args = parser.parse_args()
    print(f"machine: {machine()}; x_order {args.x_order}")
    task = load_task(ROOT / "tasks" / "hoap3_kick.yaml")
    task = replace(task, backend=replace(
        task.backend, options={**task.backend.options, "x_order": args.x_order}))
    result = plan(task)
    problem, x_star = result.problem, result.x
    print(f"plan: certified={result.certified}, T = {x_star[0]:.4f} s")

    six = inflate_spec(problem)
    rows = []
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        box = inflate(problem, x_star, six)
        times.append(time.perf_counter() - start)
    rows.append(("6 (task's inflate:)", box, times))

    coefficients = [f"{j}[{i}]" for j in problem.joints for i in range(problem.basis.n_free)]
    every = replace(six, indices=tuple(range(problem.n_x)), labels=("T", *coefficients),
                    seconds=args.all_seconds)
    start = time.perf_counter()
    box61 = inflate(problem, x_star, every)
    rows.append(("61 (all of X)", box61, [time.perf_counter() - start]))

    print()
    header = (f"{'parameters':<22}{'delta':>10}{'status':>12}{'pieces':>9}{'5% larger':>14}"
              f"{'median s':>10}{'min s':>8}{'max s':>8}")
    print(header)
    print("-" * len(header))
    for name, b, ts in rows:
        print(f"{name:<22}{b.delta:>10.4g}{b.check.status:>12}{b.check.pieces:>9}"
              f"{b.larger['status']:>14}{statistics.median(ts):>10.1f}{min(ts):>8.1f}"
              f"{max(ts):>8.1f}")
    lo, hi = box.bounds()
    print("\nsix-parameter box (deg): parameter, optimal, lower, upper")
    for label, i in zip(six.labels, six.indices, strict=True):
        print(f"  {label:<24}{np.degrees(x_star[i]):>8.2f}{np.degrees(lo[i]):>8.2f}"
              f"{np.degrees(hi[i]):>8.2f}")


if __name__ == "__main__":
    main()
