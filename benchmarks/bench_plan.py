"""Benchmark of the grid planner on the HOAP-3 kick: build, solve, margins, CLI wall time.

Run from anywhere::

    .venv/bin/python benchmarks/bench_plan.py [--repeats 5] [--points 25,50,100,200]

What it measures (see benchmarks/README.md for the columns):

* for each grid size N, ``--repeats`` runs, each in a fresh Python process (so nothing is
  shared between repeats but the on-disk kernel cache, which is warmed first): build time
  (compile_task + build_kernels + build_nlp + IpoptSolver.build), IPOPT's solve time,
  iterations, cost and duration T; medians and min/max of wall-clock times;
* the margins of the first repeat's solution per constraint family, at the N grid points
  and at 20,000 dense samples (motionspec.evaluate.margins);
* one cold build (N = 50) into an empty temporary MOTIONSPEC_CACHE, which compiles the C
  kernels;
* the end-to-end wall time of ``motionspec plan tasks/hoap3_kick.yaml -o <tmp>`` (the task's
  own N = 50 grid, warm cache) as documented, and with ``--backend grid`` when the task names
  a certifying backend: the issue's "N = 50 grid plan in < 5 s median, build included".

CPU times sit next to the wall times, and each phase reports how many cores other processes
kept busy meanwhile (``others``), so a run disturbed by other work shows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

from _machine import cpu_model  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tasks" / "hoap3_kick.yaml"
TASK_ARG = "tasks/hoap3_kick.yaml"  # as the README's command writes it, run from ROOT
FAMILIES = ("position", "velocity", "torque", "zmp")
UNITS = {"position": "rad", "velocity": "rad/s", "torque": "N m", "zmp": "m"}
TARGET_S = 5.0
TIMEOUT_S = 900


# --------------------------------------------------------------------------- worker


def worker(n: int, dense: int, with_margins: bool) -> dict:
    """One plan of the kick on an N-point grid, timed stage by stage, in this process."""
    t0 = time.perf_counter()
    import numpy as np

    from motionspec.evaluate import margins, state_values
    from motionspec.planning import grid_samples
    from motionspec.sip.ipopt import IpoptSolver
    from motionspec.sip.kernels import build_kernels
    from motionspec.sip.nlp import build_nlp, pointwise_function
    from motionspec.sip.problem import compile_task
    from motionspec.spec import load_task

    out: dict = {"n": n, "import": time.perf_counter() - t0}
    t = time.perf_counter()
    spec = load_task(TASK)
    out["load_task"] = time.perf_counter() - t
    out["task_points"] = spec.backend.points
    out["task_backend"] = spec.backend.name

    t, cpu = time.perf_counter(), time.process_time()
    problem = compile_task(spec)
    out["compile_task"] = time.perf_counter() - t
    t = time.perf_counter()
    # Problem.point_function (cached) where it exists, as plan() uses it; else the function.
    point = problem.point_function if hasattr(type(problem), "point_function") \
        else pointwise_function(problem)
    kernels = build_kernels(point, spec.solver.compile)
    out["build_kernels"] = time.perf_counter() - t
    samples = grid_samples(n)
    t = time.perf_counter()
    nlp = build_nlp(problem, samples, kernels)
    out["build_nlp"] = time.perf_counter() - t
    t = time.perf_counter()
    solver = IpoptSolver.build(nlp, spec.solver)
    out["ipopt_build"] = time.perf_counter() - t
    out["build"] = sum(out[k] for k in ("compile_task", "build_kernels", "build_nlp",
                                        "ipopt_build"))
    out["build_cpu"] = time.process_time() - cpu
    out["compiled"], out["cached"] = kernels.compiled, kernels.cached

    cpu = time.process_time()
    x, cost, stats = solver.solve(problem.initial_guess(), problem.targets().values)
    out["solve_cpu"] = time.process_time() - cpu
    calls = solver.solver.stats()
    out["callbacks"] = {k[len("t_wall_nlp_"):]: float(v) for k, v in calls.items()
                        if k.startswith("t_wall_nlp_")}
    out["rows"] = int(nlp.g.numel())
    out |= {"solve": stats.solve_time, "status": stats.status, "ipopt_status": stats.ipopt_status,
            "iterations": stats.iterations, "cost": cost, "T": float(x[0]), "x": x.tolist()}

    if with_margins:
        out["margins"] = {}
        for label, s in (("grid", samples), ("dense", np.linspace(0.0, 1.0, dense))):
            t = time.perf_counter()
            m = margins(problem, x, s)
            values = state_values(problem, x, s)
            bad = {}  # family -> per-instant "some component violated"
            for term in problem.inequalities:
                v = values[term.label]
                hit = np.any(np.minimum(term.upper - v, v - term.lower) < 0, axis=1)
                bad[term.family] = bad.get(term.family, np.zeros(len(s), bool)) | hit
            out["margins"][label] = {
                fam: {"worst": m.worst[fam], "component": m.where[fam][0],
                      "s": m.where[fam][1], "pairs": m.violations[fam],
                      "samples": int(bad[fam].sum())}
                for fam in m.worst
            } | {"n": len(s), "seconds": time.perf_counter() - t}
    return out


# --------------------------------------------------------------------------- driver


def _run_worker(n: int, dense: int, with_margins: bool, env: dict | None = None) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(n),
           "--dense", str(dense)] + (["--margins"] if with_margins else [])
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT_S, check=False)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(f"worker N={n} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    result["process_wall"] = wall
    return result


def _cli_command() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "motionspec"]


def _children_cpu() -> float:
    use = resource.getrusage(resource.RUSAGE_CHILDREN)
    return use.ru_utime + use.ru_stime


def _run_cli(tmp: Path, k: int, extra: list[str]) -> tuple[float, float]:
    out = tmp / f"plan_{k}.json"
    cmd = [*_cli_command(), "plan", TASK_ARG, "-o", str(out), *extra]
    t, cpu = time.perf_counter(), _children_cpu()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S,
                          check=False)
    wall, cpu = time.perf_counter() - t, _children_cpu() - cpu
    if proc.returncode != 0 or not out.exists():
        raise RuntimeError(f"CLI failed ({proc.returncode}): {proc.stderr[-2000:]}")
    return wall, cpu


def machine() -> dict:
    cpu = cpu_model()
    try:
        import casadi

        casadi_version = casadi.__version__
    except ImportError:
        casadi_version = "missing"
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    cc_version = "none"
    if cc:
        proc = subprocess.run([cc, "--version"], capture_output=True, text=True, check=False)
        cc_version = (proc.stdout.splitlines() or ["?"])[0]
    return {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "nproc": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "casadi": casadi_version,
        "cc": cc_version,
        "platform": platform.platform(),
    }


def _stat(values: list[float], fmt: str = "{:.2f}") -> str:
    med = statistics.median(values)
    if len(values) == 1:
        return fmt.format(med)
    return f"{fmt.format(med)} [{fmt.format(min(values))}-{fmt.format(max(values))}]"


def _system_cpu() -> float | None:
    """CPU seconds all processes have used since boot (busy jiffies of /proc/stat)."""
    try:
        f = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except (OSError, ValueError):
        return None
    # user nice system idle iowait irq softirq steal (guest time is already in user)
    return (f[0] + f[1] + f[2] + f[5] + f[6] + f[7]) / os.sysconf("SC_CLK_TCK")


def _own_cpu() -> float:
    """CPU seconds of this process and of its waited-for children."""
    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        use = resource.getrusage(who)
        total += use.ru_utime + use.ru_stime
    return total


class Others:
    """How many cores *other* processes kept busy, on average, during a ``with`` block."""

    cores: float | None = None

    def __enter__(self) -> Others:
        self.sys0, self.own0, self.t0 = _system_cpu(), _own_cpu(), time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        sys1, own1 = _system_cpu(), _own_cpu()
        wall = max(time.perf_counter() - self.t0, 1e-9)
        if self.sys0 is not None and sys1 is not None:
            self.cores = max((sys1 - self.sys0) - (own1 - self.own0), 0.0) / wall


def _cores(value: float | None) -> str:
    return "?" if value is None else f"{value:.2f}"


def _busy(seconds: float = 1.0) -> float | None:
    """Fraction of all cores busy over ``seconds`` (from /proc/stat), None if unknown."""
    def sample() -> tuple[int, int]:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
        return sum(fields), fields[3] + fields[4]  # total, idle + iowait

    try:
        total0, idle0 = sample()
        time.sleep(seconds)
        total1, idle1 = sample()
    except (OSError, ValueError, IndexError):
        return None
    return 1.0 - (idle1 - idle0) / max(total1 - total0, 1)


def _load() -> str:
    try:
        return " / ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs per grid size (default 5)")
    ap.add_argument("--points", default="25,50,100,200",
                    help="comma-separated grid sizes (default 25,50,100,200)")
    ap.add_argument("--dense", type=int, default=20000,
                    help="dense samples for the between-grid margins (default 20000)")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold-cache build")
    ap.add_argument("--no-cli", action="store_true", help="skip the CLI end-to-end timing")
    ap.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    ap.add_argument("--json", type=Path, help="also write the raw measurements here")
    ap.add_argument("--worker", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--margins", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)

    if args.worker is not None:
        print(json.dumps(worker(args.worker, args.dense, args.margins)))
        return 0

    points = [int(p) for p in args.points.split(",") if p.strip()]
    if args.repeats < 1 or not points or min(points) < 2:
        ap.error("--repeats must be >= 1 and every --points >= 2")

    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    con = Console(highlight=False)
    con = Console(highlight=False, width=max(con.width, 150))
    style = box.MARKDOWN if args.markdown else box.HEAVY_HEAD

    def row(tab: Table, *cells: str) -> None:
        tab.add_row(*(escape(c) for c in cells))

    def table(title: str, *cols: str) -> Table:
        con.print()
        con.print(f"[bold]{escape(title)}[/]")
        tab = Table(box=style)
        for i, c in enumerate(cols):
            tab.add_column(c, justify="left" if i == 0 else "right")
        return tab

    info = machine()
    con.print(f"[bold]motionspec plan benchmark[/] — {info['date']}")
    con.print(f"machine: {info['nproc']} cores, {info['cpu']}; {info['platform']}")
    con.print(f"python {info['python']}, casadi {info['casadi']}, C compiler: {info['cc']}")
    con.print(f"task: {TASK_ARG}; {args.repeats} repeats per N, each in a fresh process; "
              f"load average at start {_load()}")
    busy = _busy()
    if busy is not None:
        con.print(f"CPU busy before the run (other processes): {100 * busy:.0f} % of "
                  f"{info['nproc']} cores over 1 s")
        if busy > 0.15:
            con.print("[bold yellow]warning:[/] the machine is busy: wall times will be "
                      "inflated; compare the CPU columns, or re-run when it is idle")
    raw: dict = {"machine": info, "repeats": args.repeats, "points": points,
                 "dense": args.dense, "load_start": _load(), "busy_start": busy}
    started = time.perf_counter()

    # Warm the user's kernel cache (compiles C only if it is cold); not counted.
    warm = _run_worker(points[0], args.dense, False)
    how = "from the cache" if warm["cached"] else "compiled now"
    con.print(f"warm-up (not counted): kernels {how} ({warm['build_kernels']:.2f} s), "
              f"status {warm['status']}")

    runs: dict[int, list[dict]] = {}
    others: dict[str, float | None] = {}  # phase -> cores kept busy by other processes
    for n in points:
        runs[n] = []
        with Others() as meter:
            for k in range(args.repeats):
                runs[n].append(_run_worker(n, args.dense, with_margins=(k == 0)))
                con.print(f"[dim]N={n} repeat {k + 1}/{args.repeats}: build "
                          f"{runs[n][-1]['build']:.2f} s, solve {runs[n][-1]['solve']:.2f} s[/]")
        others[f"N={n}"] = meter.cores
    raw["runs"] = {str(n): [{k: v for k, v in r.items() if k != "x"} for r in rs]
                   for n, rs in runs.items()}

    cold = None
    if not args.no_cold:
        with tempfile.TemporaryDirectory(prefix="motionspec-cold-") as cache:
            env = dict(os.environ, MOTIONSPEC_CACHE=cache)
            with Others() as meter:
                cold = _run_worker(50, args.dense, False, env)
            others["cold"] = meter.cores
        raw["cold"] = {k: v for k, v in cold.items() if k != "x"}

    # The command as documented (the task's own backend and grid), and, when the task
    # names a verified backend (which then certifies after the grid solve), the pure grid
    # plan with --backend grid, which is what the "< 5 s" target is about.
    variants = [("as documented", [])]
    if warm["task_backend"] != "grid":
        variants.append(("--backend grid", ["--backend", "grid"]))
    cli: dict[str, tuple[list[float], list[float]]] = {}
    if not args.no_cli:
        with tempfile.TemporaryDirectory(prefix="motionspec-bench-") as tmp:
            for name, extra in variants:
                cli[name] = ([], [])
                with Others() as meter:
                    for k in range(args.repeats):
                        wall, cpu = _run_cli(Path(tmp), k, extra)
                        cli[name][0].append(wall)
                        cli[name][1].append(cpu)
                others[f"cli {name}"] = meter.cores
        raw["cli"] = {name: {"wall": w, "cpu": c} for name, (w, c) in cli.items()}
    raw["others"] = others
    raw["load_end"] = _load()
    raw["total_seconds"] = time.perf_counter() - started

    # ----------------------------------------------------------------- tables
    con.print()
    tab = table(f"Grid plan of the kick, warm kernel cache: median [min-max] of {args.repeats} "
                "fresh-process runs (wall clock, s)",
                "N", "build s", "solve s", "build CPU s", "solve CPU s", "iterations", "cost",
                "T s", "status", "max ΔX", "others")
    for n, rs in runs.items():
        x0 = rs[0]["x"]
        dx = max(max(abs(a - b) for a, b in zip(r["x"], x0, strict=True)) for r in rs)
        statuses = sorted({r["status"] for r in rs})
        row(tab, str(n), _stat([r["build"] for r in rs]), _stat([r["solve"] for r in rs]),
            f"{statistics.median(r['build_cpu'] for r in rs):.2f}",
            f"{statistics.median(r['solve_cpu'] for r in rs):.2f}",
            _stat([r["iterations"] for r in rs], "{:.0f}"),
            f"{statistics.median(r['cost'] for r in rs):.6g}",
            f"{statistics.median(r['T'] for r in rs):.4f}", ",".join(statuses), f"{dx:.1e}",
            _cores(others[f"N={n}"]))
    con.print(tab)
    ref = next(iter(runs.values()))[0]
    across = {n: max(abs(a - b) for a, b in zip(rs[0]["x"], ref["x"], strict=True))
              for n, rs in runs.items()}
    same = max(across.values()) < 1e-6
    con.print(f"solutions across N: max |X_N - X_{ref['n']}| = "
              + ", ".join(f"{v:.1e} (N={n})" for n, v in across.items())
              + ("; the same X for every N: no grid torque/ZMP row is active at the optimum"
                 if same else "; different X: grid rows active, or different local optima "
                 "(compare the cost and the margins)"))
    raw["across_n"] = {str(n): v for n, v in across.items()}

    tab = table("Build breakdown, warm cache (medians, s); load_task and imports are outside "
                "'build'", "N", "compile_task", "build_kernels", "build_nlp",
                "IpoptSolver.build", "build", "load_task", "imports")
    for n, rs in runs.items():
        row(tab, str(n), *(f"{statistics.median(r[k] for r in rs):.3f}" for k in (
            "compile_task", "build_kernels", "build_nlp", "ipopt_build", "build",
            "load_task", "import")))
    con.print(tab)

    tab = table("Where the solve time goes, warm cache (medians, s): CasADi callback wall "
                "times; 'IPOPT' = solve minus callbacks (linear algebra, MUMPS)",
                "N", "NLP rows", "hess_lag", "jac_g", "g, f, grad_f", "IPOPT", "solve",
                "ms/iteration")
    for n, rs in runs.items():
        cb = [r["callbacks"] for r in rs]
        hess = [c.get("hess_l", 0.0) for c in cb]
        jac = [c.get("jac_g", 0.0) for c in cb]
        rest = [sum(v for k, v in c.items() if k not in ("hess_l", "jac_g")) for c in cb]
        ipopt = [r["solve"] - sum(c.values()) for r, c in zip(rs, cb, strict=True)]
        per_it = [1e3 * r["solve"] / max(r["iterations"], 1) for r in rs]
        row(tab, str(n), str(rs[0]["rows"]), *(f"{statistics.median(v):.3f}" for v in (
            hess, jac, rest, ipopt, [r["solve"] for r in rs])), f"{statistics.median(per_it):.1f}")
    con.print(tab)

    if cold is not None:
        tab = table("Cold kernel cache (one run, N = 50, empty temporary MOTIONSPEC_CACHE): "
                    "build_kernels derives, generates and compiles C", "N", "build_kernels",
                    "build s", "solve s", "iterations", "compiled", "cached", "others")
        row(tab, "50", f"{cold['build_kernels']:.2f}", f"{cold['build']:.2f}",
            f"{cold['solve']:.2f}", str(cold["iterations"]), str(cold["compiled"]),
            str(cold["cached"]), _cores(others["cold"]))
        con.print(tab)

    first = {n: rs[0]["margins"] for n, rs in runs.items()}
    dense_n = next(iter(first.values()))["dense"]["n"]
    tab = table(f"Worst margin per family (negative = violation) at the N grid points and at "
                f"{dense_n:,} dense samples; 'bad' = violating samples (instants)",
                "N", "family", "grid worst", "grid bad", "dense worst", "dense bad",
                "dense worst at (component, s)")
    for n, m in first.items():
        for fam in FAMILIES:
            if fam not in m["dense"]:
                continue
            g, d = m["grid"][fam], m["dense"][fam]
            row(tab, str(n), f"{fam} ({UNITS[fam]})", f"{g['worst']:+.3e}",
                        f"{g['samples']}/{m['grid']['n']}", f"{d['worst']:+.3e}",
                        f"{d['samples']}/{m['dense']['n']}", f"{d['component']}, {d['s']:.4f}")
        if n != list(first)[-1]:
            tab.add_section()
    con.print(tab)

    if cli:
        tab = table(f"End-to-end CLI: motionspec plan {TASK_ARG} -o <tmp> [options] (the task's "
                    f"grid, N = {warm['task_points']}; task backend: {warm['task_backend']}; warm "
                    f"cache; {args.repeats} runs each; wall clock incl. interpreter start-up)",
                    "command", "median s", "min s", "max s", "CPU s (median)",
                    f"grid plan < {TARGET_S:g} s", "others")
        for name, (wall, cpu) in cli.items():
            med = statistics.median(wall)
            grid = name != "as documented" or warm["task_backend"] == "grid"
            verdict = ("met" if med < TARGET_S else "NOT met") if grid else \
                f"n/a ({warm['task_backend']} certifies)"
            row(tab, name, f"{med:.2f}", f"{min(wall):.2f}", f"{max(wall):.2f}",
                f"{statistics.median(cpu):.2f}", verdict, _cores(others[f"cli {name}"]))
        con.print(tab)

    worst = max((v for v in others.values() if v is not None), default=None)
    con.print(f"'others' = cores kept busy by other processes during that phase, on average "
              f"(all CPU time of /proc/stat minus this script's); worst {_cores(worst)} of "
              f"{info['nproc']}. Load average at end {raw['load_end']}; total "
              f"{raw['total_seconds']:.0f} s")
    if worst is not None and worst > 0.15:
        con.print("[bold yellow]warning:[/] other processes competed for the CPU during part of "
                  "the run: those phases' wall times are inflated")
    if args.json:
        args.json.write_text(json.dumps(raw, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
