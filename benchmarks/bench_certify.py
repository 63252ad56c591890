"""Benchmark of the certification backends on the HOAP-3 kick: speed, tightness, soundness.

Run from the repository's top folder (any folder works)::

    .venv/bin/python benchmarks/bench_certify.py [--repeats 3] [--markdown] [--json out.json]

What it measures (see the "Certification benchmark" section of benchmarks/README.md):

1. The kick is planned once in this process (``motionspec.planning.plan`` on the task, which
   certifies with its taylor backend). On that X, for each backend (grid, interval, taylor)
   and K initial intervals (``motionspec.backends.spans.partition``):

   * the one-time build of the backend's span functions, and the median time of one
     certification pass, ``backend.enclose(x, x, intervals)`` on the K intervals;
   * how many intervals the enclosure leaves uncertified (some certificate row ``g <= 0``
     not proven) without bisection;
   * the excess of each row's upper bound over its true maximum, from ``--per-interval``
     samples of each interval, relative to the span (upper - lower) of the limit the row
     guards: median and max over intervals and rows (torque, ZMP, contact, all). A torque
     has two rows (``tau - hi`` and ``lo - tau``), so this covers both the upper bound vs the
     true maximum and the lower bound vs the true minimum. The grid backend samples, so its
     "excess" can be negative;
   * ``motionspec.certification.certify`` with bisection at that K (interval, taylor).

   Every verified enclosure ``[lower, upper]`` is checked against every sample on the way
   (and against ``--dense`` samples of the whole motion, and each certificate's leaves at
   the task's K against their own samples): a sample outside an enclosure by more than the
   float error of the sample itself aborts the run with a reproducer (exit code 3). Samples
   come from the global B-spline basis (as ``motionspec.evaluate.state_values`` builds the
   state), not from the per-span polynomials the backends enclose, and the torque rows are
   cross-checked against ``state_values``.
2. End-to-end wall time of ``motionspec plan`` (subprocess, warm kernel cache) with
   ``--backend grid`` and with the task's own (certifying, taylor) backend.
3. ``--dense`` samples of the grid-only plan and of the certified plan: worst margin per
   family and number of violating samples.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from _machine import cpu_model  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tasks" / "hoap3_kick.yaml"
TASK_ARG = "tasks/hoap3_kick.yaml"  # as the README's command writes it, run from ROOT
BACKENDS = ("grid", "interval", "taylor")
VERIFIED = ("interval", "taylor")
# The span functions each backend evaluates for a point X (built once, lazily).
FUNCTIONS = {"grid": ("point",), "interval": ("value",), "taylor": ("value", "d1", "d2")}
FAMILIES = ("position", "velocity", "torque", "zmp", "contact")
UNITS = {"position": "rad", "velocity": "rad/s", "torque": "N m", "zmp": "m", "contact": "N"}
# Excess columns: (title, row group, side) with side True = rows bounding a value from above.
COLUMNS = (("torque <=", "torque", True), ("torque >=", "torque", False),
           ("zmp <=", "zmp", True), ("zmp >=", "zmp", False), ("contact fz >=", "contact", False),
           ("all rows", "all", None))
# A sample may lie outside a rigorous enclosure only by the float error of the sample itself
# (the global basis and the span polynomials are two float evaluations of the same function:
# they differ by ~2e-14 of the span here). Anything beyond this fraction of the span is a bug.
SOUND_TOL = 1e-11
TARGET_RATIO, TARGET_CERT_S, TARGET_EXCESS = 3.0, 30.0, 0.01
TIMEOUT_S = 900


# --------------------------------------------------------------------------- measuring


class Unsound(Exception):
    """A sampled value outside a rigorous enclosure."""


def clock() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def since(start: tuple[float, float]) -> tuple[float, float]:
    """(wall, cpu / wall) since ``start``."""
    wall, cpu = time.perf_counter() - start[0], time.process_time() - start[1]
    return wall, (cpu / wall if wall > 0 else 1.0)


def load() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return [float("nan")] * 3


def certificate_values(problem, x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The certificate rows ``g`` (len(s), n_rows) at instants ``s``, from the global B-spline
    basis (the state as ``motionspec.evaluate.state_values`` builds it), not from the span
    polynomials the backends use."""
    duration, p_free = problem.split(x)
    b = [problem.basis.basis_matrix(s, k) for k in range(3)]
    z = np.hstack([b[0] @ p_free.T, b[1] @ p_free.T, b[2] @ p_free.T,
                   np.full((len(s), 1), duration)]).T
    g_fun = problem.certificate_function[0]
    return np.asarray(g_fun.map(len(s))(z)).T


def sample_rows(problem, x: np.ndarray, s: np.ndarray, chunk: int = 25_000) -> dict:
    """Certificate rows and every inequality's values (``state_values``) at ``s``.

    The torque rows are also derived from ``state_values`` (value - limit): the two float
    paths must agree, which checks the sampling itself.
    """
    from motionspec.evaluate import state_values

    g_parts, v_parts = [], []
    for i in range(0, len(s), chunk):
        g_parts.append(certificate_values(problem, x, s[i:i + chunk]))
        v_parts.append(state_values(problem, x, s[i:i + chunk]))
    g = np.vstack(g_parts)
    values = {k: np.vstack([p[k] for p in v_parts]) for k in v_parts[0]}
    meta = problem.certificate_function[1]
    pointwise = np.hstack([values[t.label] for t in problem.pointwise])
    lower = np.concatenate([t.lower for t in problem.pointwise])
    upper = np.concatenate([t.upper for t in problem.pointwise])
    for r, (label, fam) in enumerate(zip(meta.labels, meta.families, strict=True)):
        if fam != "torque":
            continue
        c = meta.component[r]
        ref = pointwise[:, c] - upper[c] if " <= " in label else lower[c] - pointwise[:, c]
        gap = float(np.max(np.abs(ref - g[:, r])))
        if gap > 1e-9:
            raise RuntimeError(f"sampling paths disagree on {label}: {gap:.3e} N m")
    fam_values: dict[str, list] = {}
    for term in problem.inequalities:
        fam_values.setdefault(term.family, []).append((term, values[term.label]))
    return {"g": g, "families": fam_values}


def interval_samples(intervals: np.ndarray, n: int) -> np.ndarray:
    """(K, n) instants per interval, both ends exact, never outside the interval."""
    a, b = intervals[:, 0:1], intervals[:, 1:2]
    s = np.linspace(intervals[:, 0], intervals[:, 1], n, axis=1)
    return np.clip(s, a, b)


def check_sound(name: str, k: int, intervals, lower_b, upper_b, s_min, s_max, where_min,
                where_max, norm, labels, x, what: str) -> dict:
    """Compare a rigorous enclosure with the sampled range of each (interval, row).

    Returns the number of pairs checked, of strict misses (within SOUND_TOL: float error of
    the sample) and the largest miss; raises :class:`Unsound` beyond SOUND_TOL.
    """
    miss_hi = (s_max - upper_b) / norm
    miss_lo = (lower_b - s_min) / norm
    with np.errstate(invalid="ignore"):
        miss = np.fmax(miss_hi, miss_lo)
    bad_nan = np.isnan(lower_b) | np.isnan(upper_b)
    if bad_nan.any():
        r, c = np.argwhere(bad_nan)[0]
        raise Unsound(f"{name} K={k} ({what}): NaN bound on interval {intervals[r].tolist()} "
                      f"row {labels[c]}")
    worst = float(np.nanmax(miss)) if miss.size else -np.inf
    if worst > SOUND_TOL:
        r, c = np.unravel_index(int(np.nanargmax(miss)), miss.shape)
        up = miss_hi[r, c] >= miss_lo[r, c]
        info = {
            "backend": name, "K": k, "check": what, "interval": intervals[r].tolist(),
            "row": labels[c], "side": "upper" if up else "lower",
            "s": float(where_max[r, c] if up else where_min[r, c]),
            "sampled": float(s_max[r, c] if up else s_min[r, c]),
            "bound": float(upper_b[r, c] if up else lower_b[r, c]),
            "miss_over_norm": float(miss[r, c]), "x": np.asarray(x).tolist(),
        }
        raise Unsound(json.dumps(info))
    return {"pairs": int(miss.size), "strict_misses": int(np.sum(miss > 0)),
            "worst_miss": worst}


def sampled_range(values: np.ndarray, s: np.ndarray):
    """values (K, n, c), s (K, n) -> min, max (K, c) and the instants where they occur."""
    i_min, i_max = values.argmin(axis=1), values.argmax(axis=1)
    rows = np.arange(values.shape[0])[:, None]
    return (np.take_along_axis(values, i_min[:, None, :], 1)[:, 0],
            np.take_along_axis(values, i_max[:, None, :], 1)[:, 0],
            s[rows, i_min], s[rows, i_max])


def dense_range(intervals: np.ndarray, s: np.ndarray, values: np.ndarray):
    """Sampled min/max per interval of a partition, from sorted samples ``s`` (n,) with
    values (n, c); an instant on an inner edge counts for both intervals."""
    k, c = len(intervals), values.shape[1]
    s_min, s_max = np.full((k, c), np.inf), np.full((k, c), -np.inf)
    w_min, w_max = np.zeros((k, c)), np.zeros((k, c))
    lo = np.searchsorted(s, intervals[:, 0], side="left")
    hi = np.searchsorted(s, intervals[:, 1], side="right")
    cols = np.arange(c)
    for r in range(k):
        if hi[r] <= lo[r]:
            continue
        v = values[lo[r]:hi[r]]
        a, b = v.argmin(axis=0), v.argmax(axis=0)
        s_min[r], s_max[r] = v[a, cols], v[b, cols]
        w_min[r], w_max[r] = s[lo[r] + a], s[lo[r] + b]
    return s_min, s_max, w_min, w_max, int(np.sum(hi - lo))


def excess_stats(rel: np.ndarray, masks: dict[str, np.ndarray]) -> dict:
    out = {}
    for g, m in masks.items():
        v = rel[:, m].ravel()
        if not v.size:
            continue
        out[g] = {"median": float(np.median(v)), "max": float(np.max(v)),
                  "min": float(np.min(v)), "nonfinite": int(np.sum(~np.isfinite(v))),
                  "n": int(v.size)}
    return out


def family_margins(fam_values: dict, g: np.ndarray, meta, s: np.ndarray) -> dict:
    """Worst margin per family, where, violating instants and (instant, component) pairs;
    'contact' (the ZMP's fz >= min_normal_force rows) from the certificate rows."""
    out = {}
    for fam in FAMILIES:
        if fam == "contact":
            rows = [r for r, f in enumerate(meta.families) if f == "contact"]
            if not rows:
                continue
            m = -g[:, rows]
            i, c = np.unravel_index(int(np.argmin(m)), m.shape)
            out[fam] = {"worst": float(m[i, c]), "component": meta.labels[rows[c]],
                        "s": float(s[i]), "samples": int((m < 0).any(axis=1).sum()),
                        "pairs": int(np.sum(m < 0))}
            continue
        if fam not in fam_values:
            continue
        worst, comp, at = np.inf, "", 0.0
        bad = np.zeros(len(s), dtype=bool)
        pairs = 0
        for term, v in fam_values[fam]:
            m = np.minimum(term.upper - v, v - term.lower)
            i, c = np.unravel_index(int(np.argmin(m)), m.shape)
            if m[i, c] < worst:
                worst, comp, at = float(m[i, c]), term.components[c], float(s[i])
            bad |= (m < 0).any(axis=1)
            pairs += int(np.sum(m < 0))
        out[fam] = {"worst": worst, "component": comp, "s": at, "samples": int(bad.sum()),
                    "pairs": pairs}
    return out


def row_scales(problem) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Per certificate row: the normaliser of an excess (the guarded limit's span upper -
    lower in the row's unit; the robot's weight for the contact row), whether it bounds its
    value from above, and masks of the row groups."""
    from motionspec.dynamics import GRAVITY

    meta = problem.certificate_function[1]
    lower = np.concatenate([t.lower for t in problem.pointwise])
    upper = np.concatenate([t.upper for t in problem.pointwise])
    weight = sum(b.mass for b in problem.dynamics.tree.bodies) * GRAVITY
    norm = np.empty(len(meta.labels))
    for r, (c, sc, fam) in enumerate(zip(meta.component, meta.scale, meta.families,
                                         strict=True)):
        span = upper[c] - lower[c]
        norm[r] = weight if fam == "contact" or sc == 0 else span / sc
    is_upper = np.array([" <= " in lab for lab in meta.labels])
    fams = np.asarray(meta.families)
    masks = {f: fams == f for f in ("torque", "zmp", "contact") if np.any(fams == f)}
    masks["all"] = np.ones(len(fams), dtype=bool)
    return norm, is_upper, masks


# --------------------------------------------------------------------------- CLI runs


def _cli_command() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    return [str(script)] if script.exists() else [sys.executable, "-m", "motionspec"]


def run_cli(out: Path, backend: str | None) -> dict:
    cmd = [*_cli_command(), "plan", TASK_ARG, "-o", str(out)]
    if backend:
        cmd += ["--backend", backend]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT_S,
                          check=False)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0 or not out.exists():
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n"
                           f"{proc.stderr[-2000:]}")
    doc = json.loads(out.read_text())
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    cert = doc.get("certificate") or {}
    return {"wall": wall, "cpu": cpu, "cpu_ratio": cpu / wall, "certified": doc["certified"],
            "rounds": cert.get("rounds", 0), "times": doc["solver"]["times"],
            "x": doc["decision"]["x"]}


# --------------------------------------------------------------------------- machine


def machine() -> dict:
    cpu = cpu_model()
    import casadi

    git = "unknown"
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=False).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True, check=False).stdout
        n_dirty = len(dirty.splitlines())
        git = f"{head or '?'}" + (f" + {n_dirty} modified files" if n_dirty else "")
    except OSError:
        pass
    return {
        "git": git,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "nproc": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "numpy": np.__version__,
        "platform": platform.platform(),
    }


# --------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3,
                    help="timed certify() calls per (backend, K) and CLI runs per backend "
                         "(default 3)")
    ap.add_argument("--passes", type=int, default=None,
                    help="timed enclose() passes per (backend, K) (default max(repeats, 7))")
    ap.add_argument("--ks", default="25,50,100,200",
                    help="comma-separated numbers of initial intervals (default 25,50,100,200)")
    ap.add_argument("--per-interval", type=int, default=201,
                    help="samples per interval for the true range (default 201: odd, so "
                         "they include the grid backend's three)")
    ap.add_argument("--dense", type=int, default=100_000,
                    help="dense samples of each plan (default 100000)")
    ap.add_argument("--leaf-samples", type=int, default=50_000,
                    help="total samples over a certificate's leaves at the task's K "
                         "(default 50000; 0 skips)")
    ap.add_argument("--timing-only", action="store_true",
                    help="only the timings (enclose, certify, CLI): to re-run them when the "
                         "machine was busy")
    ap.add_argument("--no-cli", action="store_true", help="skip the CLI wall-time runs")
    ap.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    ap.add_argument("--json", type=Path, help="also write the raw measurements here")
    args = ap.parse_args(argv)
    ks = [int(k) for k in args.ks.split(",") if k.strip()]
    passes = args.passes or max(args.repeats, 7)
    if args.repeats < 1 or passes < 1 or not ks or min(ks) < 1 or args.per_interval < 2 \
            or args.dense < 2:
        ap.error("--repeats, --passes, --ks must be >= 1; --per-interval, --dense >= 2")

    from rich import box
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from motionspec import registry
    from motionspec.backends.spans import partition
    from motionspec.certification import certify
    from motionspec.planning import plan
    from motionspec.spec import load_task

    con = Console(highlight=False)
    con = Console(highlight=False, width=max(con.width, 250 if args.markdown else 160))
    style = box.MARKDOWN if args.markdown else box.HEAVY_HEAD

    def say(msg: str) -> None:
        con.print(f"[dim]{escape(msg)}[/]")

    def table(title: str, *cols: str) -> Table:
        con.print()
        con.print(f"[bold]{escape(title)}[/]")
        tab = Table(box=style)
        for i, c in enumerate(cols):
            tab.add_column(c, justify="left" if i < 2 else "right", no_wrap=True)
        return tab

    def row(tab: Table, *cells: str) -> None:
        tab.add_row(*(escape(c) for c in cells))

    def pct(v: float | None) -> str:
        if v is None:
            return "-"
        return f"{100 * v:.3g}" if np.isfinite(v) else ("inf" if v > 0 else "-inf")

    info = machine()
    started = time.perf_counter()
    raw: dict = {"machine": info, "repeats": args.repeats, "passes": passes, "ks": ks,
                 "per_interval": args.per_interval, "dense": args.dense, "load": {}}
    raw["load"]["start"] = load()
    con.print(f"[bold]motionspec certification benchmark[/] — {info['date']}")
    con.print(f"machine: nproc {info['nproc']}, {info['cpu']}; {info['platform']}")
    con.print(f"python {info['python']}, casadi {info['casadi']}, numpy {info['numpy']}; "
              f"code: {info['git']}")
    con.print(f"task: {TASK_ARG}; K = {ks}; {passes} enclose passes, {args.repeats} certify "
              f"calls and {args.repeats} CLI runs per case; load average at start "
              f"{raw['load']['start']}")

    # ----------------------------------------------------------------- plans
    spec = load_task(TASK)
    t0 = clock()
    res = plan(spec)
    plan_s, _ = since(t0)
    problem, x = res.problem, np.asarray(res.x, dtype=float)
    rounds = (res.certificate or {}).get("rounds")
    say(f"planned (task backend {spec.backend.name}): certified {res.certified}, "
        f"rounds {rounds}, {plan_s:.2f} s in-process, T = {res.duration:.4f} s")
    grid_spec = replace(spec, backend=replace(spec.backend, name="grid"))
    t0 = clock()
    res_grid = plan(grid_spec)
    grid_s, _ = since(t0)
    x_grid = np.asarray(res_grid.x, dtype=float)
    say(f"grid-only plan: {grid_s:.2f} s in-process; max |X_cert - X_grid| = "
        f"{np.max(np.abs(x - x_grid)):.3e}")
    raw["plans"] = {"certified": {"seconds": plan_s, "x": x.tolist(), "rounds": rounds,
                                  "certified": res.certified},
                    "grid": {"seconds": grid_s, "x": x_grid.tolist()}}

    meta = problem.certificate_function[1]
    labels = meta.labels
    norm, is_upper, masks = row_scales(problem)
    classes = registry.backends()
    options = spec.backend.options
    partitions = {k: partition(problem, k) for k in ks}

    # ----------------------------------------------------------------- 1a: enclose timing
    say("timing enclose() passes")
    raw["load"]["enclose"] = load()
    backends, build, enc, timing = {}, {}, {}, {}
    for name in BACKENDS:
        b = classes.get(name)(problem, options)
        t0 = clock()
        for f in FUNCTIONS[name]:
            getattr(b.functions, f)
        build[name] = since(t0)[0]
        backends[name] = b
        for k in ks:
            iv = partitions[k]
            t0 = clock()
            enc[name, k] = b.enclose(x, x, iv)  # warm-up: work buffers for this K
            first = since(t0)[0]
            walls, ratios = [], []
            for _ in range(passes):
                t0 = clock()
                e = b.enclose(x, x, iv)
                w, r = since(t0)
                walls.append(w)
                ratios.append(r)
            if not (np.array_equal(e.lower, enc[name, k].lower)
                    and np.array_equal(e.upper, enc[name, k].upper)):
                raise RuntimeError(f"{name} K={k}: enclose() is not deterministic")
            unc = ~(enc[name, k].upper <= 0)  # NaN counts as uncertified
            timing[name, k] = {
                "intervals": len(iv), "first": first, "median": statistics.median(walls),
                "min": min(walls), "max": max(walls), "cpu_ratio": statistics.median(ratios),
                "cpu": statistics.median(w * r for w, r in zip(walls, ratios, strict=True)),
                "uncertified": int(unc.any(axis=1).sum()),
                "uncertified_pairs": int(unc.sum()),
                "by": {g: int(unc[:, m].any(axis=1).sum()) for g, m in masks.items()},
                "nonfinite": int(np.sum(~np.isfinite(enc[name, k].lower)
                                        | ~np.isfinite(enc[name, k].upper))),
            }
    raw["build"] = build
    raw["enclose"] = {f"{n}/{k}": v for (n, k), v in timing.items()}

    # ----------------------------------------------------------------- 1c: certify timing
    say("timing certify() with bisection")
    raw["load"]["certify"] = load()
    certs, cert_t = {}, {}
    for name in VERIFIED:
        b = backends[name]
        t0 = clock()
        certify(problem, x, x, b, intervals=ks[0])  # warm-up: buffers for the leaf counts
        first = since(t0)[0]
        for k in ks:
            walls, ratios = [], []
            for _ in range(args.repeats):
                t0 = clock()
                c = certify(problem, x, x, b, intervals=k)
                w, r = since(t0)
                walls.append(w)
                ratios.append(r)
            certs[name, k] = c
            cert_t[name, k] = {
                "certified": c.certified, "leaves": len(c.leaves), "enclosures": c.enclosures,
                "median": statistics.median(walls), "min": min(walls), "max": max(walls),
                "cpu_ratio": statistics.median(ratios), "first_call": first,
                "cpu": statistics.median(w * r for w, r in zip(walls, ratios, strict=True)),
                "violations": len(c.violations), "overestimated": len(c.overestimated),
                "families": c.by_family(),
            }
    raw["certify"] = {f"{n}/{k}": v for (n, k), v in cert_t.items()}

    # ----------------------------------------------------------------- 2: CLI
    cli: dict[str, list[dict]] = {"grid": [], "taylor": []}
    if not args.no_cli:
        say("timing the CLI (one warm-up run per backend, not counted)")
        raw["load"]["cli"] = load()
        with tempfile.TemporaryDirectory(prefix="motionspec-bench-") as tmp:
            for label, flag in (("grid", "grid"), ("taylor", None)):
                run_cli(Path(tmp) / f"warm_{label}.json", flag)
            for i in range(args.repeats):
                for label, flag in (("grid", "grid"), ("taylor", None)):
                    cli[label].append(run_cli(Path(tmp) / f"{label}_{i}.json", flag))
                    say(f"CLI {label} run {i + 1}/{args.repeats}: "
                        f"{cli[label][-1]['wall']:.2f} s")
        raw["cli"] = {k: [{kk: vv for kk, vv in r.items() if kk != "x"} for r in v]
                      for k, v in cli.items()}
    raw["load"]["timing_end"] = load()

    # ----------------------------------------------------------------- 1b, 3: accuracy
    accuracy, sound, dense = {}, [], {}
    if not args.timing_only:
        try:
            say(f"sampling {args.per_interval} instants per interval and checking enclosures")
            for k in ks:
                iv = partitions[k]
                s = interval_samples(iv, args.per_interval)
                g = sample_rows(problem, x, s.ravel())["g"]
                g_min, g_max, w_min, w_max = sampled_range(
                    g.reshape(len(iv), args.per_interval, -1), s)
                for name in BACKENDS:
                    e = enc[name, k]
                    up = (e.upper - g_max) / norm  # what certify() uses: the upper bound
                    lo = (g_min - e.lower) / norm
                    short = np.fmin(up, lo)  # < 0: a sample past the bound
                    accuracy[name, k] = {
                        "excess": {title: excess_stats(up, {"x": masks[grp] & (
                            is_upper == side if side is not None else True)}).get("x")
                            for title, grp, side in COLUMNS if grp in masks},
                        "lower_side": excess_stats(lo, masks),
                        "under": {grp: int(np.sum(short[:, m] < -SOUND_TOL))
                                  for grp, m in masks.items()},
                        "worst_under": {grp: float(short[:, m].min())
                                        for grp, m in masks.items()},
                    }
                    if name in VERIFIED:
                        chk = check_sound(name, k, iv, e.lower, e.upper, g_min, g_max, w_min,
                                          w_max, norm, labels, x, "per-interval samples")
                        sound.append({"check": "per-interval", "backend": name, "K": k,
                                      "samples": args.per_interval, **chk})
            task_k = spec.backend.intervals
            if args.leaf_samples and any(kk == task_k for (_n, kk) in certs):
                for name in VERIFIED:
                    leaves = certs[name, task_k].leaves
                    n = int(np.clip(args.leaf_samples // len(leaves), 9, args.per_interval))
                    say(f"checking the {len(leaves)} leaves of the {name} certificate at "
                        f"K={task_k} with {n} samples each")
                    e = backends[name].enclose(x, x, leaves)
                    s = interval_samples(leaves, n)
                    g = sample_rows(problem, x, s.ravel())["g"]
                    g_min, g_max, w_min, w_max = sampled_range(g.reshape(len(leaves), n, -1), s)
                    chk = check_sound(name, task_k, leaves, e.lower, e.upper, g_min, g_max,
                                      w_min, w_max, norm, labels, x, "certificate leaves")
                    sound.append({"check": "leaves", "backend": name, "K": task_k,
                                  "samples": n, **chk})
            for label, xx in (("certified", x), ("grid", x_grid)):
                say(f"dense sampling of the {label} plan ({args.dense:,} instants)")
                s = np.linspace(0.0, 1.0, args.dense)
                smp = sample_rows(problem, xx, s)
                dense[label] = family_margins(smp["families"], smp["g"], meta, s)
                if label != "certified":
                    continue
                for k in ks:
                    g_min, g_max, w_min, w_max, n_in = dense_range(partitions[k], s, smp["g"])
                    for name in VERIFIED:
                        e = enc[name, k]
                        chk = check_sound(name, k, partitions[k], e.lower, e.upper, g_min,
                                          g_max, w_min, w_max, norm, labels, x,
                                          "dense samples")
                        sound.append({"check": "dense", "backend": name, "K": k,
                                      "samples": round(n_in / len(partitions[k])), **chk})
        except Unsound as exc:
            path = Path(tempfile.mkdtemp(prefix="motionspec-unsound-")) / "unsound.json"
            path.write_text(str(exc))
            con.print("[bold red]UNSOUND ENCLOSURE: a sampled value lies outside a rigorous "
                      "enclosure[/]")
            con.print(escape(str(exc)[:2000]), soft_wrap=True)
            con.print(f"details and X written to {path}; reproduce with "
                      "backend.enclose(x, x, [interval]) against the certificate rows at s")
            return 3
    raw["accuracy"] = {f"{n}/{k}": v for (n, k), v in accuracy.items()}
    raw["soundness"] = sound
    raw["dense_margins"] = dense
    raw["load"]["end"] = load()
    raw["total_seconds"] = time.perf_counter() - started

    # ----------------------------------------------------------------- tables
    groups = [g for g in ("torque", "zmp", "contact") if g in masks]
    con.print()
    tab = table(f"1a. One certification pass, backend.enclose(x, x, intervals) on the planned "
                f"X: median [min-max] of {passes} passes after a warm-up; 'uncertified' = "
                "intervals where some row's upper bound is > 0 (no bisection), then by row "
                "family; 'non-finite' = (interval, row) enclosures with an infinite bound",
                "backend", "K", "intervals", "build s", "first pass s", "pass ms", "cpu ms",
                "cpu/wall", "uncertified", *(f"by {g}" for g in groups), "non-finite")
    for name in BACKENDS:
        for k in ks:
            t = timing[name, k]
            row(tab, name, str(k), str(t["intervals"]),
                f"{build[name]:.3f}" if k == ks[0] else "", f"{t['first']:.3f}",
                f"{1e3 * t['median']:.2f} [{1e3 * t['min']:.2f}-{1e3 * t['max']:.2f}]",
                f"{1e3 * t['cpu']:.2f}", f"{t['cpu_ratio']:.2f}",
                f"{t['uncertified']}/{t['intervals']}", *(str(t["by"][g]) for g in groups),
                str(t["nonfinite"]))
        if name != BACKENDS[-1]:
            tab.add_section()
    con.print(tab)

    if accuracy:
        cols = [c for c in COLUMNS if c[1] in masks]
        tab = table(f"1b. Excess of the upper bound of each certificate row g over its sampled "
                    f"max ({args.per_interval} samples per interval), in % of the guarded "
                    "limit's span (upper - lower; ZMP moment rows converted to m; contact "
                    "row: % of the robot's weight): median / max over intervals x rows. "
                    "'<=' rows bound the value's maximum, '>=' rows its minimum. Grid: a "
                    "negative excess = the grid misses the true extreme",
                    "backend", "K", *(c[0] for c in cols))
        for name in BACKENDS:
            for k in ks:
                ex = accuracy[name, k]["excess"]
                row(tab, name, str(k), *(
                    f"{pct(ex[c[0]]['median'])} / {pct(ex[c[0]]['max'])}" if ex.get(c[0])
                    else "-" for c in cols))
            if name != BACKENDS[-1]:
                tab.add_section()
        con.print(tab)
        tab = table(f"1b'. Grid: (interval, row) pairs where a sample goes past the grid's "
                    f"bounds by more than {SOUND_TOL:g} of the span (the grid "
                    "under-estimates the range there), and the worst shortfall in % of the "
                    "span", "backend", "K", *(f"{g} pairs" for g in groups),
                    *(f"{g} worst %" for g in groups))
        for k in ks:
            a = accuracy["grid", k]
            n_k = len(partitions[k])
            row(tab, "grid", str(k),
                *(f"{a['under'][g]}/{int(masks[g].sum()) * n_k}" for g in groups),
                *(pct(a["worst_under"][g]) for g in groups))
        con.print(tab)

    fam_cols = [f for f in ("torque", "zmp", "contact") if f in masks]
    unit_of = {"torque": "N m", "zmp": "N m", "contact": "N"}
    tab = table(f"1c. certify() with bisection (max depth 10) on the planned X: median "
                f"[min-max] of {args.repeats} calls; 'largest bound' = max over leaves of the "
                "upper bound of g (<= 0 when proven; zmp rows are moments, N m)",
                "backend", "K", "certified", "leaves", "enclosures", "seconds", "cpu s",
                "cpu/wall", *(f"{f} largest bound" for f in fam_cols))
    for name in VERIFIED:
        for k in ks:
            c = cert_t[name, k]
            row(tab, name, str(k), str(c["certified"]), str(c["leaves"]),
                str(c["enclosures"]), f"{c['median']:.3f} [{c['min']:.3f}-{c['max']:.3f}]",
                f"{c['cpu']:.3f}", f"{c['cpu_ratio']:.2f}",
                *(f"{c['families'].get(f, float('nan')):+.3g} {unit_of[f]}" for f in fam_cols))
        if name != VERIFIED[-1]:
            tab.add_section()
    con.print(tab)
    con.print("first certify() call per backend (K = "
              f"{ks[0]}, warm functions, not counted): "
              + ", ".join(f"{n} {cert_t[n, ks[0]]['first_call']:.3f} s" for n in VERIFIED))

    verdicts = []
    if cli["grid"]:
        g_med = statistics.median(r["wall"] for r in cli["grid"])
        c_med = statistics.median(r["wall"] for r in cli["taylor"])
        ratio = c_med / g_med
        tab = table(f"2. motionspec plan {TASK_ARG} -o <tmp>: wall clock (s) incl. interpreter "
                    f"start-up, warm kernel cache, median [min-max] of {args.repeats} "
                    "interleaved runs; plan-internal times are medians from the result file",
                    "backend", "wall s", "cpu s", "cpu/wall", "solve s", "certify s",
                    "rounds", "certified", "max abs(X - X in-process)")
        for label, ref in (("grid", x_grid), ("taylor", x)):
            rs = cli[label]
            walls = [r["wall"] for r in rs]
            dx = max(float(np.max(np.abs(np.asarray(r["x"]) - ref))) for r in rs)
            row(tab, "--backend grid" if label == "grid" else "task default (taylor)",
                f"{statistics.median(walls):.2f} [{min(walls):.2f}-{max(walls):.2f}]",
                f"{statistics.median(r['cpu'] for r in rs):.2f}",
                f"{statistics.median(r['cpu_ratio'] for r in rs):.2f}",
                f"{statistics.median(r['times'].get('solve', 0) for r in rs):.2f}",
                f"{statistics.median(r['times'].get('certify', 0) for r in rs):.2f}",
                ",".join(sorted({str(r['rounds']) for r in rs})),
                ",".join(sorted({str(r['certified']) for r in rs})), f"{dx:.1e}")
        con.print(tab)
        ok = ratio <= TARGET_RATIO and c_med < TARGET_CERT_S
        verdicts.append(f"certified / grid wall time = {c_med:.2f} / {g_med:.2f} s = "
                        f"{ratio:.2f}x (target <= {TARGET_RATIO:g}x and < {TARGET_CERT_S:g} s)"
                        f": {'met' if ok else 'NOT met'}")
        g_cpu = statistics.median(r["cpu"] for r in cli["grid"])
        c_cpu = statistics.median(r["cpu"] for r in cli["taylor"])
        verdicts.append(f"same in CPU time (less sensitive to other load): {c_cpu:.2f} / "
                        f"{g_cpu:.2f} s = {c_cpu / g_cpu:.2f}x")
        raw["cli_summary"] = {"grid": g_med, "taylor": c_med, "ratio": ratio, "met": ok,
                              "grid_cpu": g_cpu, "taylor_cpu": c_cpu}

    k_t = 100 if 100 in ks else ks[len(ks) // 2]
    if accuracy:
        ex = accuracy["taylor", k_t]["excess"]
        a = ex["all rows"]
        parts = ", ".join(f"{c[0]} {pct(ex[c[0]]['median'])}% / {pct(ex[c[0]]['max'])}%"
                          for c in COLUMNS[:-1] if ex.get(c[0]))
        verdicts.append(
            f"taylor excess at K={k_t}, all rows: median {pct(a['median'])}% of the span "
            f"(target <= {100 * TARGET_EXCESS:g}%): "
            f"{'met' if a['median'] <= TARGET_EXCESS else 'NOT met'}; max {pct(a['max'])}%; "
            f"{a['nonfinite']} of {a['n']} bounds infinite. Median / max per row group: "
            f"{parts}")

    if dense:
        tab = table(f"3. {args.dense:,} dense samples of each plan (motionspec.evaluate."
                    "state_values; contact from the certificate rows): worst margin per "
                    "family (negative = violation), violating samples (instants) and "
                    "(instant, component) pairs",
                    "plan", "family", "worst margin", "at (component, s)", "violating samples",
                    "violating pairs")
        for label in ("grid", "certified"):
            for fam, m in dense[label].items():
                row(tab, "grid-only" if label == "grid" else "certified (taylor)",
                    f"{fam} ({UNITS[fam]})", f"{m['worst']:+.4e}",
                    f"{m['component']}, {m['s']:.5f}", f"{m['samples']}/{args.dense}",
                    str(m["pairs"]))
            if label == "grid":
                tab.add_section()
        con.print(tab)
        con.print(f"max |X_certified - X_grid| = {np.max(np.abs(x - x_grid)):.3e} (the task's "
                  f"plan took {rounds} certification round(s))")

    if sound:
        tab = table("Soundness: every rigorous (interval, row) enclosure [lower, upper] of g "
                    "against its samples; a miss beyond "
                    f"{SOUND_TOL:g} of the span would have aborted the run",
                    "check", "backend", "K", "samples/interval", "pairs checked",
                    "misses <= tol", "worst (sample - bound)/span")
        for c in sound:
            row(tab, c["check"], c["backend"], str(c["K"]), str(c["samples"]), str(c["pairs"]),
                str(c["strict_misses"]), f"{c['worst_miss']:+.2e}")
        con.print(tab)
        total = sum(c["pairs"] for c in sound)
        comparisons = 2 * sum(c["pairs"] * c["samples"] for c in sound)
        con.print(f"checked {total:,} (interval, row) enclosures against samples "
                  f"(~{comparisons:,} sample-to-bound comparisons), all sound")
        raw["soundness_total"] = {"pairs": total, "comparisons": comparisons}

    # ----------------------------------------------------------------- load / verdicts
    n = info["nproc"] or 1
    ratios = [t["cpu_ratio"] for t in timing.values()] + [
        c["cpu_ratio"] for c in cert_t.values()]
    # The load average lags and counts this process (and the CLI's threads): the CPU share
    # each timed section actually got is the better sign of competing work.
    cli_ratios = [r["cpu_ratio"] for rs in cli.values() for r in rs]
    disturbed = min(ratios) < 0.85 or (bool(cli_ratios) and min(cli_ratios) < 0.85)
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    raw["peak_rss_mb"] = rss_mb
    con.print()
    for v in verdicts:
        con.print(f"[bold]target:[/] {escape(v)}")
    con.print(f"load average (1/5/15 min) at start {raw['load']['start']}, before enclose "
              f"{raw['load']['enclose']}, certify {raw['load']['certify']}, CLI "
              f"{raw['load'].get('cli', '-')}, end {raw['load']['end']}; lowest in-process "
              f"cpu/wall {min(ratios):.2f}; peak RSS {rss_mb:.0f} MB; total "
              f"{raw['total_seconds']:.0f} s")
    if disturbed:
        con.print("[bold yellow]timings look disturbed[/] (a timed section got less than "
                  f"0.85 of a core's time, on {n} cores): re-run with --timing-only when the "
                  "machine is quiet")
    raw["disturbed"] = disturbed
    if args.json:
        args.json.write_text(json.dumps(raw, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
