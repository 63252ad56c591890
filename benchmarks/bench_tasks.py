"""Benchmark of the whole pipeline per task, and of how planning grows with the joints (issue 7).

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_tasks.py [--repeats 3] [--tasks hoap3_kick,hoap3_step,g1_kick]
    .venv/bin/python benchmarks/bench_tasks.py --no-scaling --markdown --json bench_tasks.json

For each task (``tasks/NAME.yaml``; ``g1_kick`` only when ``motionspec[robots]`` is
installed) every step runs as the user runs it, a fresh ``motionspec`` process each:

* ``plan`` (the task's backend, so the grid solution is then certified): whole-process wall
  time, median of ``--repeats`` after one uncounted run that fills the kernel cache; the
  phase times (build, IPOPT solve, certification) come from the result file;
* ``inflate`` on that plan: one run (they take from half a minute to two minutes), with the
  certified delta and the branch-and-bound pieces of the last box;
* ``replan``: ``Replanner.solve`` latency in this process over ``--targets`` targets drawn
  reachable inside the box (median, p99), and the CLI ``replan`` end to end (median of
  ``--repeats``) to the first of them.

The scaling table plans the HOAP-3 kick with more and more planned joints (legs, + waist,
+ one arm, + both arms: 12 to 23 joints, 61 to 116 parameters), the rest of the task
unchanged; each joint set compiles its own kernels on its first run (the ``cold s``
column), then ``--repeats`` warm runs are timed.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import machine_info  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 1800
SCALING = {  # planned joints of the kick: HOAP-3 robot-file groups
    "legs": "[legs]",
    "legs + waist": "[legs, waist]",
    "legs + waist + left arm": "[legs, waist, left_arm]",
    "legs + waist + arms": "[legs, waist, arms]",
}


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    return [str(script)] if script.exists() else [sys.executable, "-m", "motionspec"]


def _run(args: list[str]) -> float:
    """Wall time of one ``motionspec`` process; raises with its stderr if it fails."""
    t = time.perf_counter()
    proc = subprocess.run([*_cli(), *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=TIMEOUT_S, check=False)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(f"motionspec {' '.join(args)} failed ({proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    return wall


def _median(values: list[float]) -> float:
    return float(statistics.median(values))


def _plan(task: Path, out: Path, repeats: int) -> dict:
    cold = _run(["plan", str(task), "-o", str(out), "-q"])
    walls = [_run(["plan", str(task), "-o", str(out), "-q"]) for _ in range(repeats)]
    doc = json.loads(out.read_text())
    solver = doc["solver"]
    return {"first_s": cold, "wall_s": _median(walls), "walls": walls,
            "build_s": solver["times"].get("build"), "solve_s": solver["times"].get("solve"),
            "certify_s": solver["times"].get("certify"), "iterations": solver["iterations"],
            "cost": solver["cost"], "T": doc["trajectory"]["duration"],
            "parameters": len(doc["decision"]["x"]), "joints": len(doc["trajectory"]["joints"]),
            "certified": doc["certified"]}


def _replan(box: Path, out: Path, targets: int, repeats: int) -> dict:
    from motionspec.replan import Replanner, TargetUnreachable, sample_reachable

    replanner = Replanner.from_file(box)
    drawn = sample_reachable(replanner, targets + 10).targets
    for tg in drawn[:10]:  # warm-up
        replanner.solve(tg)
    fast, fallback, ok = [], [], 0
    for tg in drawn[10:]:
        t = time.perf_counter()
        sol = replanner.solve(tg)
        fast.append(1e3 * (time.perf_counter() - t))
        if sol.ok:
            ok += 1
            continue
        # What `motionspec replan` does next: least squares, then the SQP from its point.
        t = time.perf_counter()
        try:
            replanner.replan(tg)
        except TargetUnreachable:
            continue
        fallback.append(1e3 * (time.perf_counter() - t))
    first = drawn[10] if len(drawn) > 10 else drawn[0]
    sets = [a for name, value in first.items() for a in ("--set", f"{name}={value!r}")]
    walls = [_run(["replan", str(box), *sets, "-o", str(out), "-q"]) for _ in range(repeats)]
    return {"solve_ms_median": float(np.median(fast)),
            "solve_ms_p99": float(np.percentile(fast, 99)),
            "solves": len(fast), "fast_ok": ok, "fallback_ok": len(fallback),
            "fallback_ms_median": float(np.median(fallback)) if fallback else None,
            "cli_s": _median(walls)}


def _task_row(name: str, tmp: Path, args) -> dict:
    task = ROOT / "tasks" / f"{name}.yaml"
    plan_out, box_out = tmp / f"{name}_plan.json", tmp / f"{name}_box.json"
    row = {"task": name, "plan": _plan(task, plan_out, args.repeats)}
    if args.inflate:
        wall = _run(["inflate", str(plan_out), "-o", str(box_out), "-q"])
        inf = json.loads(box_out.read_text())["inflate"]
        last = [h for h in inf["history"] if h["status"] == "certified"]
        row["inflate"] = {"wall_s": wall, "delta": inf["delta"],
                          "parameters": len(inf["parameters"]),
                          "pieces": last[-1]["pieces"] if last else None}
        row["replan"] = _replan(box_out, tmp / f"{name}_replan.json", args.targets,
                                args.repeats)
    return row


def _scaling_row(index: int, label: str, joints: str, tmp: Path, repeats: int) -> dict:
    text = (ROOT / "tasks" / "hoap3_kick.yaml").read_text()
    robot = "robot: ../robots/hoap3/hoap3.yaml"
    text = text.replace(robot, f"robot: {(ROOT / 'robots/hoap3/hoap3.yaml').as_posix()}")
    lines = [ln for ln in text.splitlines() if ln.startswith("joints:")]
    assert len(lines) == 1
    text = text.replace(lines[0], f"joints: {joints}")
    task = tmp / f"kick_{index}.yaml"
    task.write_text(text)
    out = tmp / f"kick_{index}.json"
    return {"joints": label, "plan": _plan(task, out, repeats)}


def _have_g1() -> bool:
    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tasks", default="hoap3_kick,hoap3_step,g1_kick",
                    help="comma-separated task names under tasks/")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per command (3)")
    ap.add_argument("--targets", type=int, default=200, help="replan targets (200)")
    ap.add_argument("--no-inflate", dest="inflate", action="store_false",
                    help="skip inflate and replan")
    ap.add_argument("--no-scaling", dest="scaling", action="store_false",
                    help="skip the planned-joints scaling table")
    ap.add_argument("--markdown", action="store_true", help="print tables as Markdown")
    ap.add_argument("--json", type=Path, help="also write the raw measurements here")
    args = ap.parse_args(argv)

    from rich import box as rich_box
    from rich.console import Console
    from rich.table import Table

    con = Console(highlight=False, width=160)
    raw: dict = {"machine": machine_info(), "tasks": [], "scaling": []}
    m = raw["machine"]
    con.print(f"[bold]motionspec task benchmark[/] — {m['date']}; {m['nproc']} cores, "
              f"{m['cpu']}; python {m['python']}, casadi {m['casadi']}")
    names = [n for n in args.tasks.split(",") if n]
    if "g1_kick" in names and not _have_g1():
        con.print("[yellow]g1_kick skipped: pip install 'motionspec[robots]' for the G1[/]")
        names.remove("g1_kick")
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="motionspec-bench-tasks-") as tmp_name:
        tmp = Path(tmp_name)
        for name in names:
            con.print(f"[dim]{name}...[/]")
            raw["tasks"].append(_task_row(name, tmp, args))
        if args.scaling:
            for index, (label, joints) in enumerate(SCALING.items()):
                con.print(f"[dim]kick, planned joints: {label}...[/]")
                raw["scaling"].append(_scaling_row(index, label, joints, tmp, args.repeats))
    raw["total_s"] = time.perf_counter() - start

    style = rich_box.MARKDOWN if args.markdown else rich_box.SIMPLE_HEAD
    table = Table(title=f"Plan per task: medians of {args.repeats} fresh processes (s)",
                  box=style, title_justify="left")
    for col in ("task", "joints", "params", "plan s", "build s", "solve s", "certify s",
                "iters", "cost", "T s", "certified"):
        table.add_column(col, justify="left" if col == "task" else "right")
    for row in raw["tasks"]:
        p = row["plan"]
        table.add_row(row["task"], str(p["joints"]), str(p["parameters"]), f"{p['wall_s']:.2f}",
                      f"{p['build_s']:.2f}", f"{p['solve_s']:.2f}", f"{p['certify_s'] or 0:.2f}",
                      str(p["iterations"]), f"{p['cost']:.4g}", f"{p['T']:.3f}",
                      str(p["certified"]).lower())
    con.print(table)
    if any("inflate" in row for row in raw["tasks"]):
        table = Table(title="Inflate (one run, s) and replan (fast solves in this process; "
                      "CLI: median of fresh processes)", box=style, title_justify="left")
        for col in ("task", "inflate s", "box params", "delta", "pieces", "solve ms median",
                    "solve ms p99", "fast ok", "+ fallback ok", "fallback ms", "replan CLI s"):
            table.add_column(col, justify="left" if col == "task" else "right")
        for row in raw["tasks"]:
            inf, rp = row.get("inflate"), row.get("replan")
            if not inf:
                continue
            table.add_row(row["task"], f"{inf['wall_s']:.1f}", str(inf["parameters"]),
                          f"{inf['delta']:.4g}", str(inf["pieces"]),
                          f"{rp['solve_ms_median']:.2f}", f"{rp['solve_ms_p99']:.2f}",
                          f"{rp['fast_ok']}/{rp['solves']}", str(rp["fallback_ok"]),
                          f"{rp['fallback_ms_median']:.1f}" if rp["fallback_ms_median"] else "-",
                          f"{rp['cli_s']:.2f}")
        con.print(table)
    if raw["scaling"]:
        table = Table(title="HOAP-3 kick by planned joints: `motionspec plan` (s)", box=style,
                      title_justify="left")
        for col in ("planned", "joints", "params", "cold s", "plan s", "build s", "solve s",
                    "certify s", "iters", "cost", "certified"):
            table.add_column(col, justify="left" if col == "planned" else "right")
        for row in raw["scaling"]:
            p = row["plan"]
            table.add_row(row["joints"], str(p["joints"]), str(p["parameters"]),
                          f"{p['first_s']:.1f}", f"{p['wall_s']:.2f}", f"{p['build_s']:.2f}",
                          f"{p['solve_s']:.2f}", f"{p['certify_s'] or 0:.2f}",
                          str(p["iterations"]), f"{p['cost']:.4g}",
                          str(p["certified"]).lower())
        con.print(table)
    con.print(f"total {raw['total_s']:.0f} s")
    if args.json:
        args.json.write_text(json.dumps(raw, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
