"""Benchmark of a keep-out term: plan and certificate times with it and without it.

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_keepout.py [--task tasks/g1_step_over.yaml]
        [--term obstacle] [--repeats 3]

The task is planned as a user plans it (a fresh ``motionspec plan`` process, after one
uncounted run that fills the kernel cache), then a copy without the named inequality (its
``name:``) the same way. It prints whole-process wall times (median of ``--repeats``), the
certificate's seconds and rounds from the result file, the cost and the duration, and the
ratio of the two walls, with the machine it ran on.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from _machine import machine_info  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    return [str(script)] if script.exists() else [sys.executable, "-m", "motionspec"]


def _plan(task: Path, out: Path, repeats: int) -> dict:
    walls = []
    for k in range(repeats + 1):
        t = time.perf_counter()
        proc = subprocess.run([*_cli(), "plan", str(task), "-o", str(out), "-q"], cwd=ROOT,
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise SystemExit(f"motionspec plan {task} failed:\n{proc.stderr[-2000:]}")
        if k:  # the first run fills the kernel cache
            walls.append(time.perf_counter() - t)
    doc = json.loads(out.read_text())
    cert = doc.get("certificate") or {}
    return {"wall_s": statistics.median(walls), "walls": walls,
            "certify_s": cert.get("seconds"), "rounds": cert.get("rounds"),
            "cost": doc["solver"]["cost"], "T": doc["trajectory"]["duration"],
            "certified": doc["certified"]}


def _without(task: Path, term: str, folder: Path) -> Path:
    spec = yaml.safe_load(task.read_text(encoding="utf-8"))
    kept = [t for t in spec["inequalities"] if t.get("name") != term]
    if len(kept) == len(spec["inequalities"]):
        raise SystemExit(f"{task}: no inequality named {term!r}")
    spec["inequalities"] = kept
    spec["robot"] = str((task.parent / spec["robot"]).resolve())
    copy = folder / f"{task.stem}_without_{term}.yaml"
    copy.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    return copy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", type=Path, default=ROOT / "tasks" / "g1_step_over.yaml")
    parser.add_argument("--term", default="obstacle")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    info = machine_info()
    print(f"machine: {info['cpu']}, {info['nproc']} cores, Python {info['python']}, "
          f"CasADi {info['casadi']}, {info['date']}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows = {"with": _plan(args.task.resolve(), folder / "with.json", args.repeats),
                "without": _plan(_without(args.task.resolve(), args.term, folder),
                                 folder / "without.json", args.repeats)}
    print(f"{'task':<28} {'plan wall s':>12} {'certify s':>10} {'rounds':>7} {'cost':>10} "
          f"{'T s':>7} certified")
    for key, r in rows.items():
        label = f"{args.task.stem} {key} {args.term}"
        print(f"{label:<28} {r['wall_s']:>12.2f} {r['certify_s'] or 0:>10.2f} "
              f"{r['rounds'] or 0:>7} {r['cost']:>10.4g} {r['T']:>7.3f} {r['certified']}")
    print(f"ratio with / without: {rows['with']['wall_s'] / rows['without']['wall_s']:.2f}x "
          f"(median of {args.repeats} whole-process runs each)")


if __name__ == "__main__":
    main()
