"""Benchmark of the certified motion atlas of the HOAP-3 kick (issue 13).

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_atlas.py [--max-boxes 12] [--box-seconds 120]

What it measures (see benchmarks/README.md, "Atlas benchmark"), each build a fresh
``motionspec atlas`` process into a fresh folder:

* **coverage**: the kick atlas over ball.x in [-1, 1.7] cm and ball.height in [2.5, 3.5] cm,
  every equality kept (the kick speed too; ``--equalities ball_contact`` keeps only the
  contact, as the seed's re-planning does), ``--max-boxes`` seeds on a LocalCluster of
  ``--workers`` (2): build time, boxes, the atlas's own grid coverage; then, in this process,
  ``Atlas.from_dir`` and ``--targets`` (1,000) targets drawn uniformly in the range
  (seed 0, or ``--seed``): the share re-planned, and for each re-planned motion that it is
  in its box (whose certificate ``Replanner.from_file`` replayed) with every equality
  residual <= 1e-6; ``--verify`` of them are re-checked from scratch by ``motionspec verify``;
* **latency** of ``Atlas.solve`` from the loaded atlas, warm (every box's Replanner built,
  ``--warmup`` uncounted solves), over the re-planned targets and over all targets: wall
  time, and the calling thread's CPU time (what the wall time would be on an idle core);
  ``--atlas DIR`` measures re-planning (success, checks, latency) from an atlas already
  built (e.g. with ``--keep DIR``, or before and after a change of ``Atlas.solve``) and
  builds nothing;
* **scaling**: a smaller atlas (``--scale-boxes`` seeds, ``--batch`` 2 so that both builds
  seed the same targets) with 1 worker, then with 2;
* **fault**: the 2-worker small build again, one worker process killed (SIGKILL)
  ``--kill-after`` seconds in; the boxes (keys) and coverage are compared with the
  undisturbed 2-worker build.

The machine's load (``/proc/loadavg``) is printed before and after each build: the builds
are CPU-bound, so other processes' load shifts them.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import machine_info  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
TASK = "tasks/hoap3_kick_free_yaw.yaml"
RANGES = ["--range", "ball.x=-1cm..1.7cm", "--range", "ball.height=2.5cm..3.5cm"]
SCALE_RANGES = ["--range", "ball.x=0.6cm..1.4cm", "--range", "ball.height=2.8cm..3.2cm"]
TIMEOUT_S = 7200


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    return [str(script)] if script.exists() else [sys.executable, "-m", "motionspec"]


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def _children(pid: int) -> list[int]:
    """Every descendant process of ``pid`` (from /proc), depth first."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == pid:
                out += [int(entry.name), *_children(int(entry.name))]
    return out


def build(folder: Path, ranges: list[str], args: list[str],
          kill_after: float | None = None, task: str = TASK) -> dict:
    """One ``motionspec atlas`` run: wall time, its atlas.json, load before and after;
    with ``kill_after``, one worker process is killed that many seconds in."""
    load0 = _load()
    start = time.perf_counter()
    proc = subprocess.Popen([*_cli(), "atlas", task, *ranges, *args, "-o", str(folder), "-q"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    killed = None
    if kill_after is not None:
        time.sleep(kill_after)
        # The LocalCluster's worker processes: the CLI's children spawned by multiprocessing
        # (not its resource tracker).
        workers = [p for p in _children(proc.pid)
                   if b"spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes()]
        if workers:
            killed = workers[0]
            os.kill(killed, signal.SIGKILL)
    _, err = proc.communicate(timeout=TIMEOUT_S)
    seconds = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"motionspec atlas failed ({proc.returncode}):\n{err[-3000:]}")
    doc = json.loads((folder / "atlas.json").read_text())
    return {"seconds": seconds, "doc": doc, "load_before": load0, "load_after": _load(),
            "killed": killed}


def report_replan(rep: dict) -> None:
    """Print the re-planning share, checks and latency of :func:`replan_targets`."""
    print(f"re-planned {rep['replanned']} of {rep['targets']} uniform targets "
          f"({100 * rep['replanned'] / rep['targets']:.1f} %); not certified: "
          f"{rep['not_certified']}; motionspec verify exit codes {rep['verified']}")
    for key, label in (("ms_ok", "re-planned targets"), ("ms_all", "all targets")):
        m, c = rep[key], rep[f"cpu_{key}"]
        if m:
            print(f"latency over {label} ({m['n']}): median {m['median']:.3f} ms, "
                  f"p99 {m['p99']:.3f} ms, max {m['max']:.3f} ms; CPU time of the "
                  f"thread: median {c['median']:.3f} ms, p99 {c['p99']:.3f} ms")
    if rep["first_box"] is not None:
        print(f"re-planned by the first box tried: {100 * rep['first_box']:.0f} %; "
              f"median SQP iterations {rep['iterations_median']:.0f}")
    print(f"atlas load (every Replanner built, certificates replayed): "
          f"{rep['atlas_load_s']:.1f} s; load {_load()}")


def replan_targets(folder: Path, n: int, warmup: int, verify: int, seed: int = 0) -> dict:
    """Success, certification checks and warm latency of ``Atlas.solve`` at ``n`` uniform
    targets of the range (drawn with ``seed``)."""
    from motionspec.atlas import Atlas
    from motionspec.replan import RESIDUAL_TOL

    t0 = time.perf_counter()
    atlas = Atlas.from_dir(folder)
    for k in range(len(atlas.boxes)):
        atlas.replanner(k)  # warm: every box's certificate replayed, solver built
    load_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    lo = np.array([r.lower for r in atlas.ranges])
    hi = np.array([r.upper for r in atlas.ranges])
    targets = rng.uniform(lo, hi, size=(n, len(lo)))
    for t in targets[:warmup]:
        _solve(atlas, t)
    times, ok_times, ok, bad, tried, iters = [], [], [], 0, [], []
    cpu, ok_cpu = [], []
    for t in targets:
        start, start_cpu = time.perf_counter(), time.thread_time()
        found = _solve(atlas, t)
        dt, dt_cpu = time.perf_counter() - start, time.thread_time() - start_cpu
        times.append(dt)
        cpu.append(dt_cpu)
        if found is None:
            continue
        ok_times.append(dt)
        ok_cpu.append(dt_cpu)
        sol, rp = found.solution, found.replanner
        tried.append(found.tried)
        iters.append(sol.iterations)
        certified = (rp.recheck is not None and rp.in_box(sol.x)
                     and sol.residual <= RESIDUAL_TOL)
        bad += not certified
        ok.append((t, found))
    verified = _verify(ok[:verify]) if verify else []
    return {"atlas_load_s": load_s, "targets": n, "replanned": len(ok), "not_certified": bad,
            "verified": verified, "ms_all": _pct(times), "ms_ok": _pct(ok_times),
            "cpu_ms_all": _pct(cpu), "cpu_ms_ok": _pct(ok_cpu),
            "first_box": float(np.mean(np.equal(tried, 1))) if tried else None,
            "iterations_median": float(np.median(iters)) if iters else None}


def _solve(atlas, t):
    from motionspec.atlas import AtlasUnreachable

    try:
        return atlas.solve(dict(zip(atlas.names, t.tolist(), strict=True)))
    except AtlasUnreachable:
        return None


def _pct(times: list[float]) -> dict:
    if not times:
        return {}
    ms = np.asarray(times) * 1e3
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max()), "n": len(ms)}


def _verify(found: list) -> list[int]:
    """``motionspec verify`` exit codes of replan results written from the atlas."""
    from motionspec.result import replan_document, write_json

    codes = []
    with tempfile.TemporaryDirectory(prefix="bench-atlas-verify-") as tmp:
        for k, (_, f) in enumerate(found):
            out = Path(tmp) / f"r{k}.json"
            doc = replan_document(f.replanner.doc, f.replanner, f.solution, out, f.box_file)
            write_json(doc, out)
            run = subprocess.run([*_cli(), "verify", str(out)], cwd=ROOT, capture_output=True,
                                 text=True, timeout=900, check=False)
            codes.append(run.returncode)
    return codes


def _row(name: str, r: dict) -> str:
    d = r["doc"]
    return (f"| {name} | {r['seconds']:.0f} | {len(d['boxes'])} | {len(d['failed'])} | "
            f"{100 * d['coverage']['share']:.1f} % of {d['coverage']['grid_targets']} | "
            f"{r['load_before']} / {r['load_after']} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-boxes", type=int, default=12)
    ap.add_argument("--box-seconds", type=float, default=120.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--warmup", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0,
                    help="random seed of the uniform re-planning targets")
    ap.add_argument("--verify", type=int, default=2)
    ap.add_argument("--scale-boxes", type=int, default=4)
    ap.add_argument("--kill-after", type=float, default=45.0)
    ap.add_argument("--skip", default="", help="comma-separated: coverage, scaling, fault")
    ap.add_argument("--task", default=TASK, help="coverage atlas: task file (a kick)")
    ap.add_argument("--equalities", default=None,
                    help="coverage atlas: equalities re-planning keeps (default: all)")
    ap.add_argument("--keep", type=Path, help="build the coverage atlas here (kept)")
    ap.add_argument("--atlas", type=Path,
                    help="only re-plan (latency, checks) from this atlas folder; no build")
    ap.add_argument("--json", type=Path, help="write the raw numbers here")
    args = ap.parse_args()
    if args.atlas is not None:
        rep = replan_targets(args.atlas, args.targets, args.warmup, args.verify, args.seed)
        report_replan(rep)
        if args.json:
            args.json.write_text(json.dumps({"replan": rep}, indent=1, default=str) + "\n")
        return
    skip = set(filter(None, args.skip.split(",")))
    info = machine_info()
    print(f"# bench_atlas {info['date']}: {info['nproc']} cores, {info['cpu']}, Python "
          f"{info['python']}, CasADi {info['casadi']}")
    raw: dict = {"machine": info}
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-atlas-") as tmp:
        base = ["--box-seconds", str(args.box_seconds)]
        if "coverage" not in skip:
            folder = args.keep or Path(tmp) / "kick"
            keep = ["--equalities", args.equalities] if args.equalities else []
            r = build(folder, RANGES, [*base, "--max-boxes", str(args.max_boxes),
                                       "--workers", str(args.workers), *keep],
                      task=args.task)
            rows.append(_row(f"{Path(args.task).stem} atlas, {args.workers} workers"
                             + (f", keeping {args.equalities}" if keep else ""), r))
            rep = replan_targets(folder, args.targets, args.warmup, args.verify, args.seed)
            raw["coverage"] = {"build": {k: v for k, v in r.items() if k != "doc"},
                               "atlas": r["doc"]["coverage"], "replan": rep}
            report_replan(rep)
        small = [*base, "--max-boxes", str(args.scale_boxes), "--batch", "2"]
        undisturbed = None
        if "scaling" not in skip:
            one = build(Path(tmp) / "w1", SCALE_RANGES, [*small, "--workers", "1"])
            two = build(Path(tmp) / "w2", SCALE_RANGES, [*small, "--workers", "2"])
            undisturbed = two
            rows += [_row("small, 1 worker", one), _row("small, 2 workers", two)]
            ratio = two["seconds"] / one["seconds"]
            print(f"build 2 workers / 1 worker: {ratio:.2f}")
            raw["scaling"] = {"1": one["seconds"], "2": two["seconds"], "ratio": ratio}
        if "fault" not in skip:
            hit = build(Path(tmp) / "fault", SCALE_RANGES, [*small, "--workers", "2"],
                        kill_after=args.kill_after)
            rows.append(_row(f"small, 2 workers, worker {hit['killed']} killed", hit))
            if undisturbed is not None:
                same = ([(b["key"], b["covered"]) for b in hit["doc"]["boxes"]] ==
                        [(b["key"], b["covered"]) for b in undisturbed["doc"]["boxes"]])
                print(f"fault build: worker killed {hit['killed'] is not None}; same boxes "
                      f"and coverage as undisturbed: {same}")
                raw["fault"] = {"killed": hit["killed"], "same": same,
                                "seconds": hit["seconds"]}
    print()
    print("| build | wall s | boxes | failed seeds | grid coverage | load before / after |")
    print("|---|---|---|---|---|---|")
    print("\n".join(rows))
    if args.json:
        args.json.write_text(json.dumps(raw, indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
