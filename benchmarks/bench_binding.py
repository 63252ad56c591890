"""Benchmark of certified planning when torque and ZMP limits bind (issue 11).

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_binding.py [--repeats 1] [--methods restriction,exchange]
    .venv/bin/python benchmarks/bench_binding.py --binding my_task.yaml,other.yaml --no-others

For each binding task (default ``tasks/hoap3_kick_binding.yaml`` and
``tasks/hoap3_step_binding.yaml``; ``--binding`` takes any task files), in this one process,
after one uncounted grid plan that fills the kernel cache:

* the **grid plan** (the task with ``backend: grid``): wall time of :func:`motionspec.plan.plan`
  (median of ``--repeats``), its cost, and its worst violation between grid points on
  100,000 dense instants (torque and ZMP);
* the **certified plan** with each ``solver.sip`` method of ``--methods``: wall time (median),
  ratio to the grid plan's, rounds, price of safety (certified cost over the grid plan's, in
  %), certified, and the worst margin on 100,000 dense instants;

then every other bundled task (``tasks/*.yaml`` but the binding ones; ``g1_kick`` only with
``motionspec[robots]`` installed) is planned certified with the default method, to check it
still certifies in one round. Targets (issue 11): certified, at most 3 rounds, at most 3x the
grid plan's wall time, price of safety under 1 %.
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


def _timed(spec, repeats: int) -> tuple[float, object | None, str]:
    """Median wall time of ``plan(spec)`` over ``repeats``, the last result (None with the
    error's text when the plan is not certified or fails)."""
    from motionspec.errors import SolveError
    from motionspec.plan import plan

    walls, result, error = [], None, ""
    for _ in range(repeats):
        start = time.perf_counter()
        try:
            result = plan(spec)
        except SolveError as exc:
            result, error = getattr(exc, "result", None), str(exc)
        walls.append(time.perf_counter() - start)
    return statistics.median(walls), result, error


def _dense(result) -> dict[str, float]:
    """Worst margin per pointwise family (torque, zmp, ...) on DENSE instants."""
    from motionspec.evaluate import margins

    m = margins(result.problem, result.x, np.linspace(0.0, 1.0, DENSE))
    return {f: m.worst[f] for f in m.worst if f not in ("position", "velocity")}


def _binding_rows(path: Path, methods: list[str], repeats: int) -> list[dict]:
    _timed(_spec(path, backend="grid"), 1)  # kernels compiled and cached, not counted
    grid_s, grid, _ = _timed(_spec(path, backend="grid"), repeats)
    rows = [{"task": path.stem, "method": "grid", "wall_s": grid_s, "cost": grid.cost,
             "dense": _dense(grid)}]
    for method in methods:
        wall, res, error = _timed(_spec(path, method=method), repeats)
        row = {"task": path.stem, "method": method, "wall_s": wall, "ratio": wall / grid_s,
               "error": error}
        if res is not None:
            sip = res.certificate["sip"]
            row |= {"rounds": len(sip["rounds"]), "certified": res.certified,
                    "price_percent": 100.0 * (res.cost - grid.cost) / abs(grid.cost),
                    "cost": res.cost, "grid_points": len(res.samples), "dense": _dense(res)}
        rows.append(row)
    return rows


def _other_rows(skip: set[str], repeats: int) -> list[dict]:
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
        wall, res, error = _timed(_spec(path), repeats)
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
    print("| task | method | wall s | x grid | rounds | price of safety | certified | "
          "grid points | worst margin on 100,000 instants |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        if r["method"] == "grid":
            print(f"| {r['task']} | grid plan | {r['wall_s']:.2f} | 1 | - | - | - | - | "
                  f"{_fmt_dense(r['dense'])} |")
        elif "rounds" in r:
            print(f"| {r['task']} | {r['method']} | {r['wall_s']:.2f} | {r['ratio']:.2f} | "
                  f"{r['rounds']} | {r['price_percent']:.3f} % | {r['certified']} | "
                  f"{r['grid_points']} | {_fmt_dense(r['dense'])} |")
        else:
            print(f"| {r['task']} | {r['method']} | {r['wall_s']:.2f} | {r['ratio']:.2f} | "
                  f"- | - | False | - | {r['error'][:80]} |")
    others = [] if args.no_others else _other_rows({p.stem for p in paths}, args.repeats)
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
