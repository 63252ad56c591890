"""What the floor and the contact wrench cone cost: the certified kick with them and without.

Run from anywhere::

    .venv/bin/python benchmarks/bench_floor.py [--repeats 3] [--task tasks/hoap3_kick.yaml]

Plans the task (certified, its own backend) and a copy of it with ``ground: none`` (the same
equalities and clearance, no ``floor`` and no ``contact_wrench`` terms), alternately, each
run a fresh ``motionspec plan`` process on a warm kernel cache (both tasks are planned once
first, with ``solver.compile: always``, so the timed runs load compiled kernels). Prints per
variant the median wall time of the whole command, IPOPT's solve time, the certificate's
time and intervals, IPOPT's iterations, cost and T, and the ratio with / without (target
<= 1.5).
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 1.5


def variant(task: Path, folder: Path, ground_none: bool) -> Path:
    """The task with its robot path made absolute, ``ground: none`` appended when asked."""
    text = task.read_text(encoding="utf-8")
    robot = re.search(r"^robot:\s*(\S+)", text, re.M)
    assert robot is not None, f"{task}: no robot line"
    text = text.replace(robot.group(0), f"robot: {(task.parent / robot.group(1)).resolve()}")
    text += "\nground: none\n" if ground_none else ""
    out = folder / (task.stem + ("_ground_none" if ground_none else "") + ".yaml")
    out.write_text(text, encoding="utf-8")
    return out


def run(task: Path, out: Path) -> dict:
    """One ``motionspec plan`` in a fresh process: wall time and the summary's figures."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "motionspec", "plan", str(task), "-o", str(out)],
                          capture_output=True, text=True, timeout=1800, check=False)
    wall = time.perf_counter() - start
    text = proc.stdout + proc.stderr
    if proc.returncode != 0:
        raise SystemExit(f"{task}: exit {proc.returncode}\n{text[-2000:]}")
    cost = re.search(r"cost ([0-9.eE+-]+), T = ([0-9.]+) s", text)
    iterations = re.search(r"in (\d+) iterations", text)
    solve = re.search(r"solve ([0-9.]+) s", text)
    cert = re.search(r"certificate \((\w+), (\d+) intervals, (\d+) round\(s\), ([0-9.]+) s\)",
                     text)
    assert cost and solve and cert and iterations, text[-2000:]
    return {"wall": wall, "cost": float(cost.group(1)), "T": float(cost.group(2)),
            "iterations": int(iterations.group(1)),
            "solve": float(solve.group(1)), "intervals": int(cert.group(2)),
            "rounds": int(cert.group(3)), "certify": float(cert.group(4))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--task", type=Path, default=ROOT / "tasks" / "hoap3_kick.yaml")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        tasks = {"with floor + contact wrench": variant(args.task, folder, False),
                 "ground: none": variant(args.task, folder, True)}
        for name, task in tasks.items():  # warm: compile each task's kernels in the foreground
            warm = folder / f"warm_{task.stem}.yaml"
            warm.write_text(task.read_text(encoding="utf-8").replace(
                "solver: {", "solver: {compile: always, ", 1), encoding="utf-8")
            print(f"warming {name} ...", flush=True)
            run(warm, folder / "warm.json")
        results: dict[str, list[dict]] = {name: [] for name in tasks}
        for k in range(args.repeats):
            for name, task in tasks.items():
                results[name].append(run(task, folder / "plan.json"))
                print(f"repeat {k + 1} {name}: {results[name][-1]}", flush=True)
    print(f"\n{'variant':30s} {'wall s':>8s} {'solve s':>8s} {'certify s':>9s} "
          f"{'intervals':>9s} {'rounds':>6s} {'iters':>5s} {'cost':>8s} {'T s':>7s}")
    medians = {}
    for name, rows in results.items():
        med = {key: statistics.median(r[key] for r in rows) for key in rows[0]}
        medians[name] = med
        print(f"{name:30s} {med['wall']:8.2f} {med['solve']:8.2f} {med['certify']:9.2f} "
              f"{med['intervals']:9.0f} {med['rounds']:6.0f} {med['iterations']:5.0f} "
              f"{med['cost']:8.4f} {med['T']:7.4f}")
    with_, without = medians.values()
    ratio = with_["wall"] / without["wall"]
    print(f"\nratio of median wall times: {ratio:.2f} (target <= {TARGET}): "
          f"{'met' if ratio <= TARGET else 'NOT met'}")


if __name__ == "__main__":
    main()
