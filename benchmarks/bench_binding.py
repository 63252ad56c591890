"""Benchmark of certified planning when torque and ZMP limits bind (issue 11).

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_binding.py [--repeats 3] [--methods restriction,exchange]
    .venv/bin/python benchmarks/bench_binding.py --binding my_task.yaml,other.yaml --no-others

For each binding task (default ``tasks/hoap3_kick_binding.yaml`` and
``tasks/hoap3_step_binding.yaml``; ``--binding`` takes any task files), in this one process,
after one uncounted grid plan that fills the kernel cache:

* the **grid plan** (the task with ``backend: grid``): wall and CPU time of
  :func:`motionspec.planning.plan` (medians of ``--repeats``), and its worst violation between
  grid points on 100,000 dense instants (torque, ZMP, ...);
* the **certified plan** with each ``solver.sip`` method of ``--methods``: wall and CPU time
  (medians) and their ratios to the grid plan's, rounds, price of safety (certified cost
  over the grid plan's, in %), certified, and the worst margin on 100,000 dense instants.

Then every other bundled task (``tasks/*.yaml`` but the binding ones; ``g1_kick`` only with
``motionspec[robots]`` installed) is planned certified with the default method, to check it
still certifies in one round. Targets (issue 11): certified, at most 3 rounds, at most 3x the
grid plan's wall time, price of safety under 1 %.

The runs are interleaved (grid, each method, grid, ...), and CPU time is given besides wall
time: on a machine shared with other work the wall times drift, the CPU times much less.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from _machine import machine_info  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
BINDING = ("tasks/hoap3_kick_binding.yaml", "tasks/hoap3_step_binding.yaml")
DENSE = 100_000


def _spec(path: Path, backend: str | None = None, method: str | None = None):
    from motionspec.spec import load_task

    spec = load_task(path)
    if backend is not None:
        spec = replace(spec, backend=replace(spec.backend, name=backend))
    if method is not None:
        spec = replace(spec, solver=replace(spec.solver, sip=method))
    return spec


def _timed(spec) -> tuple[float, float, object | None, str]:
    """Wall and CPU time of one ``plan(spec)``, its result (the uncertified one, with the
    error's text, when the plan is not certified; None when it fails)."""
    from motionspec.errors import SolveError
    from motionspec.planning import plan

    wall, cpu = time.perf_counter(), time.process_time()
    try:
        result, error = plan(spec), ""
    except SolveError as exc:
        result, error = getattr(exc, "result", None), str(exc)
    return time.perf_counter() - wall, time.process_time() - cpu, result, error


def _dense(result) -> dict[str, float]:
    """Worst margin per pointwise family (torque, zmp, ...) on DENSE instants."""
    from motionspec.evaluate import margins

    m = margins(result.problem, result.x, np.linspace(0.0, 1.0, DENSE))
    return {f: m.worst[f] for f in m.worst if f not in ("position", "velocity")}


def _binding_rows(path: Path, methods: list[str], repeats: int) -> list[dict]:
    """The grid plan and each method's certified plan, ``repeats`` times each, interleaved
    (grid, methods, grid, methods, ...) so that a change in the machine's load weighs on
    all alike; medians of wall and CPU time."""
    _timed(_spec(path, backend="grid"))  # kernels compiled and cached, not counted
    specs = {"grid": _spec(path, backend="grid")} | {m: _spec(path, method=m) for m in methods}
    runs: dict[str, list] = {name: [] for name in specs}
    for _ in range(repeats):
        for name, spec in specs.items():
            runs[name].append(_timed(spec))
    rows = []
    for name, rs in runs.items():
        wall = statistics.median(r[0] for r in rs)
        cpu = statistics.median(r[1] for r in rs)
        _, _, res, error = rs[-1]
        rows.append({"task": path.stem, "method": name, "wall_s": wall, "cpu_s": cpu,
                     "error": error, "result": res})
    grid = rows[0]
    for row in rows:
        res = row.pop("result")
        row |= {"ratio": row["wall_s"] / grid["wall_s"], "cpu_ratio": row["cpu_s"] / grid["cpu_s"]}
        if res is None:
            continue
        row |= {"cost": res.cost, "dense": _dense(res), "grid_points": len(res.samples)}
        if row["method"] != "grid":
            sip = res.certificate["sip"]
            row |= {"rounds": len(sip["rounds"]), "certified": res.certified,
                    "price_percent": sip["price_of_safety_percent"]}
    return rows


def _other_rows(skip: set[str]) -> list[dict]:
    from importlib import metadata

    try:
        metadata.distribution("example-robot-data")  # the G1's URDF
        g1 = True
    except metadata.PackageNotFoundError:
        g1 = False
    rows = []
    for path in sorted((ROOT / "tasks").glob("*.yaml")):
        if path.stem in skip or (path.stem.startswith("g1") and not g1):
            continue
        wall, _, res, error = _timed(_spec(path))
        rows.append({"task": path.stem, "wall_s": wall, "error": error,
                     "rounds": len(res.certificate["sip"]["rounds"]) if res else None,
                     "certified": bool(res and res.certified)})
    return rows


def _fmt_dense(d: dict[str, float]) -> str:
    units = {"torque": "N m", "zmp": "m", "clearance": "m"}
    return ", ".join(f"{f} {v:+.3g} {units.get(f, '')}".strip() for f, v in d.items())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--binding", default=",".join(BINDING),
                    help="comma-separated task files whose limits bind")
    ap.add_argument("--methods", default="restriction,exchange,tighten")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--no-others", action="store_true",
                    help="skip the non-binding bundled tasks")
    ap.add_argument("--json", type=Path, help="write the raw numbers here")
    args = ap.parse_args()
    methods = [m for m in args.methods.split(",") if m]
    paths = [Path(p) if Path(p).is_absolute() else ROOT / p for p in args.binding.split(",")]

    info = machine_info()
    print(f"{info['date']}: {info['nproc']} cores, {info['cpu']}, Python {info['python']}, "
          f"CasADi {info['casadi']}; median of {args.repeats} run(s), in one process")
    rows = [r for p in paths for r in _binding_rows(p, methods, args.repeats)]
    print()
    print("| task | method | wall s | x grid | CPU s | x grid (CPU) | rounds | "
          "price of safety | certified | grid points | worst margin on 100,000 instants |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        times = (f"{r['wall_s']:.2f} | {r['ratio']:.2f} | {r['cpu_s']:.2f} | "
                 f"{r['cpu_ratio']:.2f}")
        if r["method"] == "grid":
            print(f"| {r['task']} | grid plan | {times} | - | - | - | {r['grid_points']} | "
                  f"{_fmt_dense(r['dense'])} |")
        elif "rounds" in r:
            print(f"| {r['task']} | {r['method']} | {times} | {r['rounds']} | "
                  f"{r['price_percent']:.3f} % | {r['certified']} | {r['grid_points']} | "
                  f"{_fmt_dense(r['dense'])} |")
        else:
            print(f"| {r['task']} | {r['method']} | {times} | - | - | False | - | "
                  f"{r['error'][:80]} |")
    others = [] if args.no_others else _other_rows({p.stem for p in paths})
    if others:
        print()
        print("| non-binding task | wall s | rounds | certified |")
        print("|---|---|---|---|")
        for r in others:
            print(f"| {r['task']} | {r['wall_s']:.2f} | {r['rounds']} | {r['certified']} |")
    if args.json:
        args.json.write_text(json.dumps({"machine": info, "binding": rows, "others": others},
                                        indent=1, default=float) + "\n")


if __name__ == "__main__":
    sys.exit(main())
