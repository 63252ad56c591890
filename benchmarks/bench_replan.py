"""Benchmark of re-planning inside the certified box of the HOAP-3 kick (issue 5).

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_replan.py [--box box.json] [--targets 200]

Without ``--box`` it first runs ``motionspec plan`` and ``motionspec inflate`` on the bundled
kick into a temporary folder (about 1.5 minutes; not timed).

What it measures (see benchmarks/README.md, "Re-planning benchmark"):

* ``Replanner.from_file`` (read the box, re-load and compile the task, replay the box's
  certificate, build the SX graph and the sqpmethod solver), in this process; the replay of
  the certificate alone without the cache, and ``from_file`` again with the replay cached;
* the latency of ``Replanner.solve`` over ``--targets`` random REACHABLE targets after
  ``--warmup`` uncounted solves: each target is the contact point (ball.x, ball.height) of a
  motion drawn uniformly in the box and projected onto the kick-speed equality (a uniform
  motion of the box alone does not keep the foot's speed, so its contact point would not be
  a reachable target); median, p95, p99, max, and the success rate (residual <= 1e-6, X in
  the box); the garbage collector stays on, as in a real controller loop;
* the latency of an unreachable target: the failing fast solve, and ``replan(closest=True)``
  (least squares for the closest reachable target, then the fast solve);
* the end-to-end wall time of ``motionspec replan box.json --set ... -o <tmp>`` (a fresh
  process: imports, task compile, solver build, solve, margins, result file), median of
  ``--repeats``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import machine_info  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
TASK_ARG = "tasks/hoap3_kick.yaml"
TARGET_MEDIAN_MS = 2.0
TARGET_P99_MS = 10.0
TIMEOUT_S = 900


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    return [str(script)] if script.exists() else [sys.executable, "-m", "motionspec"]


def _run(args: list[str]) -> subprocess.CompletedProcess:
    proc = subprocess.run([*_cli(), *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=TIMEOUT_S, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"motionspec {' '.join(args)} failed ({proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    return proc


def _load() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def _pct(values_ms: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(values_ms)), "p95": float(np.percentile(values_ms, 95)),
            "p99": float(np.percentile(values_ms, 99)), "max": float(values_ms.max()),
            "min": float(values_ms.min())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--box", type=Path, help="a box file (default: plan + inflate the kick)")
    ap.add_argument("--targets", type=int, default=200, help="reachable targets (200)")
    ap.add_argument("--warmup", type=int, default=20, help="uncounted solves first (20)")
    ap.add_argument("--rounds", type=int, default=5,
                    help="passes over the targets (5): the pooled p99 is less at the mercy "
                         "of one preemption by another process than that of 200 solves")
    ap.add_argument("--unreachable", type=int, default=20,
                    help="unreachable targets for the failure path (20)")
    ap.add_argument("--repeats", type=int, default=5, help="CLI runs (5)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    ap.add_argument("--json", type=Path, help="also write the raw measurements here")
    args = ap.parse_args(argv)

    from rich import box as rich_box
    from rich.console import Console
    from rich.table import Table

    con = Console(highlight=False, width=150)
    raw: dict = {"machine": machine_info(),
        "load_start": _load()}
    m = raw["machine"]
    con.print(f"[bold]motionspec replan benchmark[/] — {m['date']}")
    con.print(f"machine: {m['nproc']} cores, {m['cpu']}; python {m['python']}, "
              f"casadi {m['casadi']}; load average at start {raw['load_start']}")

    with tempfile.TemporaryDirectory(prefix="motionspec-bench-replan-") as tmp_name:
        tmp = Path(tmp_name)
        box_path = args.box
        if box_path is None:
            con.print("[dim]planning and inflating the kick (not timed, ~1.5 min)...[/]")
            _run(["plan", TASK_ARG, "-o", str(tmp / "plan.json"), "-q"])
            _run(["inflate", str(tmp / "plan.json"), "-o", str(tmp / "box.json"), "-q"])
            box_path = tmp / "box.json"

        from motionspec.recheck import recheck_box
        from motionspec.replan import RESIDUAL_TOL, Replanner, sample_reachable

        t = time.perf_counter()
        replanner = Replanner.from_file(box_path)
        build = time.perf_counter() - t
        # The box's certificate replayed without the cache (what a new or edited box file
        # costs), then from_file again with the cache warm (what every later replan costs).
        t = time.perf_counter()
        replay = recheck_box(replanner.problem, replanner.doc, *replanner.box_bounds(),
                             str(box_path), use_cache=False)
        replay_s = time.perf_counter() - t
        t = time.perf_counter()
        Replanner.from_file(box_path)
        cached_s = time.perf_counter() - t
        t = time.perf_counter()
        samples = sample_reachable(replanner, args.targets + args.warmup, seed=args.seed)
        sampling = time.perf_counter() - t
        targets = samples.targets
        if len(targets) < args.targets + args.warmup:
            con.print(f"[red]only {len(targets)} reachable targets could be drawn[/]")
        for tg in targets[:args.warmup]:
            replanner.solve(tg)
        lat, cpu, ok, optimal, iters, round_p99 = [], [], 0, 0, [], []
        for _ in range(args.rounds):
            this = []
            for tg in targets[args.warmup:]:
                t, c = time.perf_counter(), time.process_time()
                sol = replanner.solve(tg)
                this.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
                good = sol.ok and sol.in_box and sol.residual <= RESIDUAL_TOL \
                    and replanner.in_box(sol.x)
                ok += good
                optimal += sol.status == "optimal"
                iters.append(sol.iterations)
            lat += this
            round_p99.append(float(np.percentile(np.array(this) * 1e3, 99)))
        lat_ms = np.array(lat) * 1e3
        cpu_ms = np.array(cpu) * 1e3
        n = len(lat_ms)

        # The failure path: ball.x far ahead of anything the box reaches.
        rng = np.random.default_rng(args.seed)
        bad = [{"ball.x": float(rng.uniform(0.03, 0.1)),
                "ball.height": float(rng.uniform(0.0, 0.06))} for _ in range(args.unreachable)]
        fail_ms, closest_ms, closest_ok = [], [], 0
        for tg in bad:
            t = time.perf_counter()
            sol = replanner.solve(tg)
            fail_ms.append((time.perf_counter() - t) * 1e3)
            t = time.perf_counter()
            sol = replanner.replan(tg, closest=True)
            closest_ms.append((time.perf_counter() - t) * 1e3)
            closest_ok += sol.ok and replanner.in_box(sol.x)

        cli_wall = []
        first = targets[args.warmup] if len(targets) > args.warmup else targets[0]
        sets = [a for name, v in first.items() for a in ("--set", f"{name}={v!r}")]
        for k in range(args.repeats):
            t = time.perf_counter()
            _run(["replan", str(box_path), *sets, "-o", str(tmp / f"replanned_{k}.json"),
                  "-q"])
            cli_wall.append(time.perf_counter() - t)

    raw.update({
        "box": str(args.box or "(planned and inflated in a temporary folder)"),
        "build_seconds": build, "sampling_seconds": sampling,
        "recheck": {"replay_seconds": replay_s, "pieces": replay.pieces,
                    "from_file_cached_seconds": cached_s},
        "targets": len(targets) - args.warmup, "rounds": args.rounds, "solves": n,
        "latency_ms": _pct(lat_ms), "cpu_ms": _pct(cpu_ms), "p99_per_round_ms": round_p99,
        "success": ok, "optimal": optimal,
        "iterations": {str(k): int(v) for k, v in zip(*np.unique(iters, return_counts=True),
                                                       strict=True)},
        "unreachable": {"targets": len(bad), "solve_ms": _pct(np.array(fail_ms)),
                        "replan_closest_ms": _pct(np.array(closest_ms)),
                        "closest_ok": closest_ok},
        "cli_wall_s": cli_wall, "load_end": _load(),
    })
    lat = raw["latency_ms"]
    style = rich_box.MARKDOWN if args.markdown else rich_box.HEAVY_HEAD
    tab = Table(box=style, title=f"Replanner.solve: {raw['targets']} random reachable targets "
                f"x {args.rounds} passes = {n} solves after {args.warmup} warm-up solves (ms)",
                title_justify="left")
    for col in ("what", "median", "p95", "p99", "max", "target", "verdict"):
        tab.add_column(col, justify="left" if col in ("what", "verdict") else "right")
    verdict = "PASS" if lat["median"] < TARGET_MEDIAN_MS and lat["p99"] < TARGET_P99_MS \
        else "FAIL"
    tab.add_row("solve, reachable (wall)", f"{lat['median']:.3f}", f"{lat['p95']:.3f}",
                f"{lat['p99']:.3f}", f"{lat['max']:.3f}",
                f"median < {TARGET_MEDIAN_MS:g}, p99 < {TARGET_P99_MS:g}", verdict)
    c = raw["cpu_ms"]
    tab.add_row("solve, reachable (CPU)", f"{c['median']:.3f}", f"{c['p95']:.3f}",
                f"{c['p99']:.3f}", f"{c['max']:.3f}", "-", "-")
    un = raw["unreachable"]
    for label, key in (("solve, unreachable (fails)", "solve_ms"),
                       ("replan --closest, unreachable", "replan_closest_ms")):
        st = un[key]
        tab.add_row(label, f"{st['median']:.3f}", f"{st['p95']:.3f}", f"{st['p99']:.3f}",
                    f"{st['max']:.3f}", "-", "-")
    con.print(tab)
    con.print("p99 of each pass of " + str(raw["targets"]) + " targets (wall, ms): "
              + ", ".join(f"{v:.3f}" for v in round_p99))
    con.print(f"success: {ok}/{n} reachable solves (residual <= {RESIDUAL_TOL:g}, X in "
              f"the box; {optimal} converged, {ok - optimal} feasible without the dual "
              f"tolerance); iterations {raw['iterations']}")
    con.print(f"unreachable: {closest_ok}/{len(bad)} re-planned to their closest reachable "
              "target")
    con.print(f"Replanner.from_file: {build * 1e3:.0f} ms (first in this process); "
              f"drawing the targets: {sampling:.2f} s")
    rc = raw["recheck"]
    con.print(f"box re-check: replay of its {rc['pieces']} certificate pieces "
              f"{rc['replay_seconds']:.2f} s uncached; Replanner.from_file with the replay "
              f"cached {rc['from_file_cached_seconds'] * 1e3:.0f} ms")
    con.print(f"CLI `motionspec replan box.json --set ... -o ...`: median "
              f"{statistics.median(cli_wall):.2f} s [{min(cli_wall):.2f}-{max(cli_wall):.2f}] "
              f"over {len(cli_wall)} fresh processes")
    con.print(f"load average at end {raw['load_end']}")
    if args.json:
        args.json.write_text(json.dumps(raw, indent=1) + "\n", encoding="utf-8")
    return 0 if verdict == "PASS" and ok == n else 1


if __name__ == "__main__":
    sys.exit(main())
