"""Benchmark of the interval engine (motionspec.interval): speed and soundness on many boxes.

Run from the repository's top folder::

    .venv/bin/python benchmarks/bench_interval.py [--boxes 1,100,1000,10000]
        [--check-boxes 1000] [--points-per-box 1000] [--repeats 7] [--json out.json]

For each graph it prints the tape size, the numpy batches per call (instructions of one
level with the same operation run as one numpy call), and, per number of boxes, the best
wall time of one call over ``--repeats`` calls and the box-instructions per second. It then
checks soundness: ``--check-boxes`` random boxes (half-widths 1e-6 to 0.3), ``--points-per-box``
random points in each (the two extreme corners included); CasADi's float value of every
output at every point must lie inside the box's enclosure. It prints the points, the output
values checked (points x outputs) and the values outside (must be 0; the script exits with
code 3 otherwise). CasADi evaluates the points with ``Function.map`` on all cores.

Graphs:

* ``random DAG``: a random expression graph over 6 inputs with shared sub-expressions
  (add, sub, mul, constant scaling, sq, sin, cos, tanh, neg), 30 outputs, cse'd;
* ``RNEA 6-link``: inverse dynamics (recursive Newton-Euler) of a 6-link planar chain with
  sin/cos of the accumulated joint angles: 6 torques from q, qd, qdd;
* ``RNEA 6-link + J``: the torques and their full Jacobian with respect to (q, qd, qdd), the
  kind of function the mean-value forms evaluate.

These run on the default engine (the compiled VM, :mod:`motionspec.interval.native`, when a
C compiler is available). A second table compares the two engines, native against numpy, on
the HOAP-3 kick's certificate tapes (``SpanFunctions``: ``value``, ``d1`` and ``jac_x``) at
``--kick-boxes`` boxes (time intervals of 1/100 of a span, X within 1e-3 of the initial
guess): the median of ``--kick-repeats`` calls, boxes per second and the speed-up (numpy
calls over ``--numpy-seconds`` are timed once). ``--no-kick`` skips it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from motionspec.interval import IntervalFunction


def random_dag(n_in: int, n_ops: int, n_out: int, seed: int) -> ca.Function:
    """A random expression DAG: each operation reads recent values (deep, shared graphs)."""
    rng = np.random.default_rng(seed)
    x = ca.SX.sym("x", n_in)
    nodes = [x[i] for i in range(n_in)]
    unary: list[Callable[[Any], Any]] = [ca.sin, ca.cos, ca.tanh, lambda u: u**2, lambda u: -u]
    binary: list[Callable[[Any, Any], Any]] = [
        lambda u, v: u + v,
        lambda u, v: u - v,
        lambda u, v: u * v,
    ]
    for _ in range(n_ops):
        def pick() -> Any:
            lo = max(0, len(nodes) - 40)
            return nodes[int(rng.integers(lo, len(nodes)))]

        r = rng.random()
        if r < 0.2:
            nodes.append(unary[int(rng.integers(len(unary)))](pick()))
        elif r < 0.35:
            nodes.append(float(rng.uniform(-2, 2)) * pick())
        else:
            # keep values O(1): a product of two O(1) values, damped by tanh now and then
            v = binary[int(rng.integers(len(binary)))](pick(), pick())
            nodes.append(ca.tanh(v) if rng.random() < 0.1 else v)
    outs = ca.vertcat(*nodes[-n_out:])
    return ca.Function("random_dag", [x], [ca.cse(outs)])


def planar_rnea(n: int) -> tuple[Any, Any, Any, Any]:
    """Inverse dynamics of an n-link planar chain (recursive Newton-Euler) in SX."""
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    length = [0.3 - 0.02 * i for i in range(n)]
    mass = [2.0 - 0.2 * i for i in range(n)]
    inertia = [m * ell**2 / 12 for m, ell in zip(mass, length, strict=True)]
    theta, w, al, acc = 0, 0, 0, ca.vertcat(0, 9.81)  # gravity as a base acceleration
    frames = []
    for i in range(n):
        theta, w, al = theta + q[i], w + qd[i], al + qdd[i]
        r = length[i] * ca.vertcat(ca.cos(theta), ca.sin(theta))
        rc = 0.5 * r
        a_c = acc + al * ca.vertcat(-rc[1], rc[0]) - w**2 * rc
        acc = acc + al * ca.vertcat(-r[1], r[0]) - w**2 * r
        frames.append((r, rc, a_c, al))
    force, torque, taus = ca.vertcat(0, 0), 0, [None] * n

    def cross(u: Any, v: Any) -> Any:
        return u[0] * v[1] - u[1] * v[0]

    for i in reversed(range(n)):
        r, rc, a_c, al = frames[i]
        f_i = mass[i] * a_c
        torque = torque + inertia[i] * al + cross(rc, f_i) + cross(r, force)
        force = f_i + force
        taus[i] = torque
    return q, qd, qdd, ca.vertcat(*taus)


def graphs() -> list[tuple[str, ca.Function]]:
    q, qd, qdd, tau = planar_rnea(6)
    x = ca.vertcat(q, qd, qdd)
    jac = ca.jacobian(tau, x)
    return [
        ("random DAG", random_dag(6, 3000, 30, seed=1)),
        ("RNEA 6-link", ca.Function("rnea", [x], [ca.cse(tau)])),
        ("RNEA 6-link + J", ca.Function("rnea_jac", [x], [ca.cse(ca.vertcat(tau, ca.vec(jac)))])),
    ]


def random_boxes(n_box: int, n_in: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    mid = rng.uniform(-1.5, 1.5, (n_box, n_in))
    rad = 10.0 ** rng.uniform(-6, np.log10(0.3), (n_box, 1)) * rng.uniform(0.2, 1, (n_box, n_in))
    return mid - rad, mid + rad


def time_calls(F: IntervalFunction, n_box: int, n_in: int, repeats: int) -> float:
    lo, hi = random_boxes(n_box, n_in, seed=n_box)
    F(lo, hi)  # warm-up: work arrays
    best = math.inf
    for _ in range(repeats):
        t = time.perf_counter()
        F(lo, hi)
        best = min(best, time.perf_counter() - t)
    return best


def check_points(
    f: ca.Function, F: IntervalFunction, n_box: int, per_box: int, seed: int
) -> tuple[int, int, int, float]:
    """(points, output values checked, values outside, seconds): CasADi's value of every
    output at every point must lie inside the box's enclosure."""
    t0 = time.perf_counter()
    n_in = f.nnz_in(0)
    lo, hi = random_boxes(n_box, n_in, seed)
    elo, ehi = (a[0] for a in F(lo, hi))
    rng = np.random.default_rng(seed)
    n_points = checked = outside = 0
    boxes_per_batch = max(1, 200_000 // per_box)
    fmap = None
    for s in range(0, n_box, boxes_per_batch):
        e = min(n_box, s + boxes_per_batch)
        m = e - s
        t = rng.uniform(0, 1, (m, per_box, n_in))
        t[:, 0], t[:, 1] = 0.0, 1.0  # the two extreme corners
        pts = lo[s:e, None, :] + t * (hi - lo)[s:e, None, :]
        pts = np.minimum(np.maximum(pts, lo[s:e, None, :]), hi[s:e, None, :])
        cols = pts.reshape(-1, n_in).T
        if fmap is None or fmap.size2_in(0) != cols.shape[1]:
            fmap = f.map(cols.shape[1], "thread", os.cpu_count() or 1)
        vals = np.asarray(fmap(cols)).T.reshape(m, per_box, -1)
        bad = (vals < elo[s:e, None, :]) | (vals > ehi[s:e, None, :])
        n_points += m * per_box
        checked += vals.size
        outside += int(bad.sum())
    return n_points, checked, outside, time.perf_counter() - t0


def kick_comparison(box_counts: list[int], repeats: int, numpy_seconds: float
                    ) -> list[dict[str, Any]]:
    """Native against numpy on the kick's value, d1 and jac_x tapes; prints a table."""
    from motionspec.backends.spans import SpanFunctions, span_coefficients
    from motionspec.sip.problem import compile_task
    from motionspec.spec.loader import load_task

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    problem = compile_task(load_task(os.path.join(root, "tasks", "hoap3_kick.yaml")))
    spans = SpanFunctions(problem)
    x0 = np.asarray(problem.initial_guess(), dtype=float)
    poly = span_coefficients(problem, 0)[None, :]
    header = (f"{'kick tape':<10}{'instr.':>8}{'boxes':>8}{'native ms':>11}{'numpy ms':>11}"
              f"{'native boxes/s':>16}{'numpy boxes/s':>15}{'ratio':>8}")
    print()
    print(header)
    print("-" * len(header))
    rows: list[dict[str, Any]] = []

    def median_call(F: IntervalFunction, lo: list[np.ndarray], hi: list[np.ndarray]) -> float:
        t = time.perf_counter()
        F(lo, hi)  # warm-up (work arrays); also the first timing of a slow call
        first = time.perf_counter() - t
        if first > numpy_seconds:
            return first
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            F(lo, hi)
            times.append(time.perf_counter() - t)
        return float(np.median(times))

    for name in ("value", "d1", "jac_x"):
        fast = getattr(spans, name)
        slow = IntervalFunction(fast.function, engine="numpy")
        for n in box_counts:
            rng = np.random.default_rng(n)
            u_lo = rng.uniform(0, 0.99, (n, 1))
            x = x0 + rng.uniform(-1e-3, 1e-3, (n, problem.n_x))
            lo, hi = [u_lo, x - 1e-4, poly], [u_lo + 0.01, x + 1e-4, poly]
            t_native = median_call(fast, lo, hi)
            t_numpy = median_call(slow, lo, hi)
            print(f"{name if n == box_counts[0] else '':<10}"
                  f"{fast.n_instructions if n == box_counts[0] else '':>8}{n:>8}"
                  f"{t_native * 1e3:>11.2f}{t_numpy * 1e3:>11.1f}{n / t_native:>16,.0f}"
                  f"{n / t_numpy:>15,.0f}{t_numpy / t_native:>8.1f}")
            rows.append({"kick_tape": name, "instructions": fast.n_instructions, "boxes": n,
                         "engine": fast.engine, "native_seconds": t_native,
                         "numpy_seconds": t_numpy})
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--boxes", default="1,100,1000,10000", help="box counts to time")
    parser.add_argument("--repeats", type=int, default=7, help="calls per timing (best kept)")
    parser.add_argument("--check-boxes", type=int, default=1000)
    parser.add_argument("--points-per-box", type=int, default=1000)
    parser.add_argument("--json", default=None, help="also write the numbers to this file")
    parser.add_argument("--kick-boxes", default="100,1000,10000",
                        help="box counts of the native-vs-numpy table")
    parser.add_argument("--kick-repeats", type=int, default=5, help="calls per timing (median)")
    parser.add_argument("--numpy-seconds", type=float, default=5.0,
                        help="a call slower than this is timed once")
    parser.add_argument("--no-kick", action="store_true", help="skip the kick's engines table")
    args = parser.parse_args(argv)
    box_counts = [int(b) for b in args.boxes.split(",")]

    print(
        f"bench_interval: {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, python "
        f"{platform.python_version()}, numpy {np.__version__}, casadi {ca.__version__}"
    )
    rows: list[dict[str, Any]] = []
    header = (
        f"{'graph':<18}{'instr.':>8}{'batches':>9}{'boxes':>8}{'ms/call':>10}"
        f"{'box-instr/s':>13}{'points':>11}{'values checked':>16}{'outside':>9}"
    )
    print(header)
    print("-" * len(header))
    worst_outside = 0
    for name, f in graphs():
        t_build = time.perf_counter()
        F = IntervalFunction(f)
        t_build = time.perf_counter() - t_build
        if name == "random DAG":
            print(f"(engine: {F.engine})")
        n_points, checked, outside, t_check = check_points(
            f, F, args.check_boxes, args.points_per_box, seed=42
        )
        worst_outside = max(worst_outside, outside)
        for i, n_box in enumerate(box_counts):
            dt = time_calls(F, n_box, f.nnz_in(0), args.repeats)
            rate = F.n_instructions * n_box / dt
            extra = f"{n_points:>11,}{checked:>16,}{outside:>9}" if i == 0 else ""
            print(
                f"{name if i == 0 else '':<18}{F.n_instructions if i == 0 else '':>8}"
                f"{F.n_batches if i == 0 else '':>9}{n_box:>8}{dt * 1e3:>10.2f}{rate:>13.3g}{extra}"
            )
            rows.append(
                {
                    "graph": name,
                    "instructions": F.n_instructions,
                    "batches": F.n_batches,
                    "boxes": n_box,
                    "seconds_per_call": dt,
                    "box_instructions_per_second": rate,
                }
            )
        print(
            f"{'':<18}(compile {t_build * 1e3:.0f} ms; {args.check_boxes} boxes x "
            f"{args.points_per_box} points checked in {t_check:.1f} s)"
        )
        rows.append(
            {
                "graph": name,
                "points": n_points,
                "values_checked": checked,
                "values_outside": outside,
            }
        )
    if not args.no_kick:
        rows += kick_comparison([int(b) for b in args.kick_boxes.split(",")],
                                args.kick_repeats, args.numpy_seconds)
    print(f"load at end {os.getloadavg()[0]:.2f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)
    if worst_outside:
        print("UNSOUND: some CasADi values lie outside their enclosure", file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    sys.exit(main())
