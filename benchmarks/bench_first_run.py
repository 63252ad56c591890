"""The first run of ``motionspec plan`` against a warm and an interpreted one, per task.

Every run is a whole ``motionspec plan TASK -o OUT -q`` process, timed from start to exit:

- **cold**: ``MOTIONSPEC_CACHE`` set to a new empty folder: the kernels are missing, so the
  plan solves interpreted while a detached process compiles them. The script then waits for
  the library to appear (the background compile's own time, from the cold run's start) so
  that it never overlaps the next measurement.
- **warm**: the cache the cold runs filled (the library is loaded).
- **interpreted**: a copy of the task with ``solver.compile: never``.

Medians over ``--repeats`` runs; the ratios are cold / warm and interpreted / warm. The load
average (other users of the machine) is printed before and after.

    .venv/bin/python benchmarks/bench_first_run.py [--repeats 3] [--tasks hoap3_kick,g1_kick]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _machine import machine_info

ROOT = Path(__file__).resolve().parents[1]
MOTIONSPEC = Path(sys.executable).with_name("motionspec")
WAIT_SECONDS = 1900.0  # the longest a background compile is waited for (it ends by 1800 s)


def _run(task: Path, cache: Path, out: Path) -> float:
    env = dict(os.environ, MOTIONSPEC_CACHE=str(cache))
    start = time.perf_counter()
    proc = subprocess.run([str(MOTIONSPEC), "plan", str(task), "-o", str(out), "-q"],
                          env=env, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"motionspec plan {task} failed ({proc.returncode}): "
                         f"{proc.stderr.strip()[-300:]}")
    return seconds


def _library_after(cache: Path, start: float) -> float | None:
    """Seconds from ``start`` until the cache holds a library and no compile claim."""
    while time.perf_counter() - start < WAIT_SECONDS:
        if list(cache.glob("kernels_*.so.sha256")) and not list(cache.glob("*.building")):
            return time.perf_counter() - start
        time.sleep(0.5)
    return None


def _interpreted_copy(task: Path, folder: Path) -> Path:
    """The task with its robot path made absolute and ``solver.compile: never``."""
    doc = yaml.safe_load(task.read_text(encoding="utf-8"))
    doc["robot"] = str((task.parent / doc["robot"]).resolve())
    doc["solver"] = dict(doc.get("solver") or {}, compile="never")
    copy = folder / task.name
    copy.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return copy


def _load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"{one:.2f} {five:.2f} {fifteen:.2f}"


def bench(task: Path, repeats: int, folder: Path) -> dict[str, object]:
    """Cold, warm and interpreted whole-process times of one task (lists of seconds)."""
    out = folder / "plan.json"
    interp_task = _interpreted_copy(task, folder)
    scratch = folder / "unused-cache"
    interpreted = [_run(interp_task, scratch, out) for _ in range(repeats)]
    cold, background = [], []
    for k in range(repeats):
        cache = folder / f"cache{k}"
        cache.mkdir()
        start = time.perf_counter()
        cold.append(_run(task, cache, out))
        background.append(_library_after(cache, start))
    warm = [_run(task, folder / f"cache{repeats - 1}", out) for _ in range(repeats)]
    return {"cold": cold, "warm": warm, "interpreted": interpreted, "background": background}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tasks", default="hoap3_kick,g1_kick")
    args = parser.parse_args()
    info = machine_info()
    print(f"{info['date']}; {info['nproc']} cores ({info['cpu']}); Python {info['python']}, "
          f"CasADi {info['casadi']}; load average before: {_load()}")
    rows = []
    for name in args.tasks.split(","):
        with tempfile.TemporaryDirectory(prefix="bench_first_run.") as tmp:
            r = bench(ROOT / "tasks" / f"{name}.yaml", args.repeats, Path(tmp))
        med = {k: statistics.median(v) for k, v in r.items() if k != "background"}
        done = [b for b in r["background"] if b is not None]
        rows.append((name, med, statistics.median(done) if done else None, _load()))
        print(f"{name}: cold {r['cold']}, warm {r['warm']}, interpreted {r['interpreted']}, "
              f"library after {r['background']}", flush=True)
    print()
    print("| task | cold (s) | warm (s) | interpreted (s) | cold / warm | interpreted / warm "
          "| library in the cache after (s) | load average after |")
    print("|---|---|---|---|---|---|---|---|")
    for name, med, lib, load in rows:
        lib_s = "not within the bound" if lib is None else f"{lib:.0f}"
        print(f"| {name} | {med['cold']:.1f} | {med['warm']:.1f} | {med['interpreted']:.1f} "
              f"| {med['cold'] / med['warm']:.2f} | {med['interpreted'] / med['warm']:.2f} "
              f"| {lib_s} | {load} |")
    print(f"\nmedians of {args.repeats} whole-process runs; load average after: {_load()}")


if __name__ == "__main__":
    main()
