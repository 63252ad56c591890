"""The first run of ``motionspec plan`` against a warm and an interpreted one, per task.

Every run is a whole ``motionspec plan TASK -o OUT`` process, timed from start to exit:

- **cold**: ``MOTIONSPEC_CACHE`` set to a new empty folder: the kernels are missing, so the
  plan solves interpreted while a detached process compiles them (competing for the cores
  while the plan runs). When the plan has exited, that compile is stopped (its pid is in
  the plan's progress line) so that it does not slow the next measurement.
- **warm**: a cache holding the task's library: seeded from the default kernel cache when
  it has one, else filled by a first, untimed run and its background compile (whose time
  to the library is then printed).
- **interpreted**: a copy of the task with ``solver.compile: never``.

The three kinds run interleaved (warm, interpreted, cold, then again), so that a change of
the machine's load (other users) reaches all three alike; medians over ``--repeats``
rounds. The load average is printed before and after each task.

    .venv/bin/python benchmarks/bench_first_run.py [--repeats 3] [--tasks hoap3_kick,g1_kick]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import shutil
import signal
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


def _run(task: Path, cache: Path, out: Path) -> tuple[float, int | None]:
    """Wall time of one plan, and the pid of the background compile it started (if any)."""
    env = dict(os.environ, MOTIONSPEC_CACHE=str(cache))
    start = time.perf_counter()
    proc = subprocess.run([str(MOTIONSPEC), "plan", str(task), "-o", str(out)],
                          env=env, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"motionspec plan {task} failed ({proc.returncode}): "
                         f"{proc.stderr.strip()[-300:]}")
    found = re.search(r"in the background .*?pid\s+(\d+)", " ".join(proc.stderr.split()))
    return seconds, int(found.group(1)) if found else None


def _stop(pid: int | None) -> None:
    """Stop a background compile this script's plan started (it cleans up after itself)."""
    if pid is None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.2)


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


def _warm_cache(task: Path, folder: Path) -> tuple[Path, float | None]:
    """A cache holding the task's library, and how long its background compile took (None
    when the default cache already had it)."""
    from motionspec.sip.kernels import cache_dir

    cache = folder / "warm"
    cache.mkdir()
    for lib in cache_dir().glob("kernels_*.so"):
        digest = lib.with_name(lib.name + ".sha256")
        if digest.is_file():
            shutil.copy2(lib, cache / lib.name)
            shutil.copy2(digest, cache / digest.name)
    start = time.perf_counter()
    _, pid = _run(task, cache, folder / "plan.json")
    if pid is None:
        return cache, None
    return cache, _library_after(cache, start)


def bench(task: Path, repeats: int, folder: Path) -> dict[str, object]:
    """Cold, warm and interpreted whole-process times of one task (lists of seconds)."""
    out = folder / "plan.json"
    interp_task = _interpreted_copy(task, folder)
    warm_cache, library = _warm_cache(task, folder)
    cold, warm, interpreted = [], [], []
    for k in range(repeats):
        warm.append(_run(task, warm_cache, out)[0])
        interpreted.append(_run(interp_task, folder / "unused-cache", out)[0])
        cache = folder / f"cold{k}"
        cache.mkdir()
        seconds, pid = _run(task, cache, out)
        cold.append(seconds)
        _stop(pid)
    return {"cold": cold, "warm": warm, "interpreted": interpreted, "library": library}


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
        med = {k: statistics.median(v) for k, v in r.items() if k != "library"}
        rows.append((name, med, r["library"], _load()))
        print(f"{name}: cold {r['cold']}, warm {r['warm']}, interpreted {r['interpreted']}, "
              f"library after {r['library']}", flush=True)
    print()
    print("| task | cold (s) | warm (s) | interpreted (s) | cold / warm | interpreted / warm "
          "| background compile (s) | load average after |")
    print("|---|---|---|---|---|---|---|---|")
    for name, med, lib, load in rows:
        lib_s = "(default cache)" if lib is None else f"{lib:.0f}"
        print(f"| {name} | {med['cold']:.1f} | {med['warm']:.1f} | {med['interpreted']:.1f} "
              f"| {med['cold'] / med['warm']:.2f} | {med['interpreted'] / med['warm']:.2f} "
              f"| {lib_s} | {load} |")
    print(f"\nmedians of {args.repeats} whole-process runs; load average after: {_load()}")


if __name__ == "__main__":
    main()
