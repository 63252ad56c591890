"""Every bundled task, and the plugin example's, planned and played in MuJoCo: the table of
the README's "Simulate" section and the issue's pass marks for each.

Run from the repository's top folder (plans with cached kernels take 10-100 s each)::

    .venv/bin/python benchmarks/sim_bundled.py [--plans DIR] [--tasks NAME ...]

``--plans DIR`` keeps the plans (and reuses the ones already there); without it they go to
a temporary folder. Each plan is simulated with ``motionspec simulate``'s defaults
(feedforward, Kp 100, Kd 1, friction 1, dt 0.25 ms, hold 1 s). The pass marks: no fall and
no edge, support sole tilt <= 0.5 deg, slip <= 1 mm, CoP within 5 mm of the planned ZMP
while the support sole alone touches the floor (the plan's contact model), and every
frame_position equality's frame within 2 mm at its instant.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

from _machine import machine_info  # benchmarks/ is on sys.path when a script runs

ROOT = Path(__file__).resolve().parents[1]
TASKS = {p.stem: p for p in sorted((ROOT / "tasks").glob("*.yaml"))}
TASKS.update({p.stem: p for p in sorted((ROOT / "examples" / "plugin" / "tasks").glob("*.yaml"))})


def _cli() -> list[str]:
    script = Path(sys.executable).with_name("motionspec")
    return [str(script)] if script.exists() else [sys.executable, "-m", "motionspec"]


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{1000 * value:.1f} mm"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=Path, default=None)
    parser.add_argument("--tasks", nargs="*", default=list(TASKS))
    args = parser.parse_args()
    from motionspec.simulate import SimOptions, simulate

    folder = args.plans or Path(tempfile.mkdtemp())
    folder.mkdir(parents=True, exist_ok=True)
    print(machine_info())
    print("| task | T | fell / edge | tilt max | slip max | CoP - ZMP, support alone (max) "
          "| landing: other sole | frames max | pass |")
    print("|---|---|---|---|---|---|---|---|---|")
    failed = 0
    for name in args.tasks:
        plan = folder / f"{name}.json"
        if not plan.exists():
            run = subprocess.run([*_cli(), "plan", str(TASKS[name]), "-o", str(plan), "-q"],
                                 capture_output=True, text=True)
            if run.returncode != 0:
                print(f"| `{name}` | plan failed: {run.stderr.strip()[:200]} |")
                failed += 1
                continue
        r = simulate(plan, SimOptions()).runs[0][1]
        frames = max((f.error for f in r.frames if f.error is not None), default=None)
        ok = (r.ok and r.tilt_max <= 0.5 and r.slip_max <= 1e-3 and frames is not None
              and frames <= 2e-3 and (r.cop_error_single_max or 0.0) <= 5e-3)
        failed += not ok
        fell = "fell" if r.fell else f"edge {1000 * r.edge_time:.0f} ms" if r.edge else "no"
        touch = "none" if r.touch_first is None else \
            f"{1000 * (r.duration - r.touch_first):.0f} ms before T, up to " \
            f"{r.touch_force_max:.0f} N (CoP - ZMP {_mm(r.cop_error_touch_max)})"
        print(f"| `{name}` | {r.duration:.3f} s | {fell} | {r.tilt_max:.2f} deg | "
              f"{_mm(r.slip_max)} | {_mm(r.cop_error_single_max)} | {touch} | {_mm(frames)} | "
              f"{'yes' if ok else 'NO'} |")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
