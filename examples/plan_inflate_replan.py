"""The whole pipeline from Python: plan and certify a kick, inflate a safe box, re-plan in it.

Run from the repository's top folder:  .venv/bin/python examples/plan_inflate_replan.py
(about a minute: the inflation is the slow step).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from motionspec.inflation import inflate
from motionspec.planning import plan
from motionspec.replan import Replanner
from motionspec.result import box_document, plan_document, write_json
from motionspec.spec import load_task

TASK = Path(__file__).resolve().parents[1] / "tasks" / "hoap3_kick.yaml"


def main() -> None:
    task = load_task(TASK)
    result = plan(task, progress=print)
    print(f"planned: cost {result.cost:.4f}, T = {result.duration:.3f} s, "
          f"certified {result.certified}")

    box = inflate(result.problem, result.x, progress=print)
    lo, hi = box.bounds()
    for label, i in zip(box.spec.labels, box.spec.indices, strict=True):
        print(f"  {label:<22} {np.degrees(result.x[i]):7.2f} deg in "
              f"[{np.degrees(lo[i]):7.2f}, {np.degrees(hi[i]):7.2f}]")

    with tempfile.TemporaryDirectory() as tmp:
        plan_path, box_path = Path(tmp) / "plan.json", Path(tmp) / "box.json"
        plan_doc = plan_document(result, plan_path)
        write_json(plan_doc, plan_path)
        write_json(box_document(plan_doc, box, result.problem, box_path, plan_path), box_path)
        # Built once; each solve then takes about a millisecond and needs no inequality:
        # every motion of the box is certified safe.
        replanner = Replanner.from_file(box_path, equalities=["ball_contact"])
        for x in (0.010, 0.0125, 0.015):
            sol = replanner.solve({"ball.x": x, "ball.height": 0.03})
            print(f"ball at x = {100 * x:.2f} cm: {sol.status} in {1e3 * sol.seconds:.2f} ms, "
                  f"residual {sol.residual:.1e}, inside the box {sol.in_box}")


if __name__ == "__main__":
    main()
