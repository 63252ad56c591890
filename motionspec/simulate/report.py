"""The simulation report: a JSON document (``schemas/simulation.schema.json``), the
terminal tables, and reading a report back (``motionspec show --sim``).

Fields (lengths in m, angles in deg, forces in N, torques in N m, times in s from the
motion's start; the settle phase has t < 0):

- ``result``: the simulated file (path as given, SHA-256, kind, task name);
- ``robot``: robot file, URDF, support frame, its sole rectangle, MuJoCo's total mass;
- ``options``: controller, gains, friction, dt, settle, hold, fall thresholds;
- ``transfer``: the model transfer check (``mj_inverse`` on a still support sole against
  the plan): instants, largest torque and ZMP errors (absolute and relative), ``ok``;
- ``runs``: one per motion (``X*``, then box samples), each with ``fell`` (``fell_at``,
  ``fell_why``), ``tilt_max``, ``slip_max``, ``yaw_max`` (support sole), ``edge_time``
  (time with at most two support corners loaded: rocking on an edge or a corner),
  ``edge_first``, ``corner_time`` (time with a corner unloaded: three still hold the sole),
  ``cop_margin_min`` (support CoP to the rectangle's boundary), ``cop_error_max`` /
  ``cop_error_rms`` (CoP of every sole in contact against the planned ZMP over [0, T]),
  ``cop_error_hold`` (against q(T)'s static ZMP during the hold), ``cop_error_single_max``
  / ``cop_error_single_rms`` (over the instants of [0, T] where the support sole alone
  touched the floor: the plan's contact model), ``touch_time``, ``touch_first``,
  ``touch_force_max`` and ``cop_error_touch_max`` (another sole touching during [0, T]:
  how long, the first instant of a landing in the second half, the largest force, the CoP
  error then), ``friction_used``
  (max |f_t| / f_n at the support sole), ``other_contact_time`` and ``other_force_max``
  (the other soles), ``torque_error_*`` (applied against planned torque over [0, T]),
  ``torque_over_limit``, ``clearance`` (per other sole, the plan's lowest corner height
  above the floor and its instant s: negative, the plan drives it into the floor),
  ``frames`` (planned and simulated position of each
  frame_position equality's frame at its instant, world = the support sole frame where the
  robot was placed); the first run also has ``series`` (decimated time series: t, cop_x/y,
  zmp_x/y, support_cop_x/y, tilt, slip, corners, support_force, other_force);
- ``ok`` and ``exit_code`` (0, or 1 when the transfer failed or a motion fell or rocked).
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from rich.table import Table

from motionspec import __version__
from motionspec.errors import Origin, SpecError
from motionspec.simulate import Simulation
from motionspec.simulate.run import Run

FORMAT = "motionspec-simulation/1"


def _num(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def run_document(run: Run, series: bool) -> dict[str, Any]:
    """One run's fields (see the module text)."""
    out: dict[str, Any] = {
        "duration": run.duration, "fell": run.fell, "fell_at": _num(run.fell_at),
        "fell_why": run.fell_why, "tilt_max": run.tilt_max, "slip_max": run.slip_max,
        "yaw_max": run.yaw_max, "edge_time": run.edge_time, "edge_first": _num(run.edge_first),
        "corner_time": run.corner_time,
        "cop_margin_min": run.cop_margin_min, "cop_error_max": _num(run.cop_error_max),
        "cop_error_rms": _num(run.cop_error_rms), "cop_error_hold": run.cop_error_hold,
        "cop_error_single_max": _num(run.cop_error_single_max),
        "cop_error_single_rms": _num(run.cop_error_single_rms),
        "touch_time": run.touch_time, "touch_first": _num(run.touch_first),
        "touch_force_max": run.touch_force_max,
        "cop_error_touch_max": _num(run.cop_error_touch_max),
        "friction_used": run.friction_used, "other_contact_time": run.other_contact_time,
        "other_force_max": run.other_force_max, "torque_error_max": run.torque_error_max,
        "torque_error_rms": run.torque_error_rms, "torque_error_joint": run.torque_error_joint,
        "torque_over_limit": run.torque_over_limit,
        "clearance": {frame: {"lowest": low, "s": at}
                      for frame, (low, at) in run.clearance.items()},
        "frames": [{"name": f.name, "frame": f.frame, "at": f.at, "planned": list(f.planned),
                    "simulated": None if f.simulated is None else list(f.simulated),
                    "error": _num(f.error)} for f in run.frames],
    }
    if series:
        out["series"] = run.series
    return out


def exit_code(sim: Simulation) -> int:
    """0 when the transfer holds and no motion fell or rocked onto an edge, else 1."""
    return 0 if sim.ok else 1


def document(sim: Simulation) -> dict[str, Any]:
    """The report of ``sim`` as a JSON-ready dict."""
    o, t, m = sim.options, sim.transfer, sim.model
    return {
        "format": FORMAT,
        "kind": "simulation",
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "motionspec_version": __version__,
        "mujoco_version": mujoco.__version__,
        "result": {"file": str(sim.path),
                   "sha256": __import__("hashlib").sha256(sim.path.read_bytes()).hexdigest(),
                   "kind": sim.doc.get("kind"), "task": sim.doc.get("task", {}).get("name")},
        "robot": {"name": sim.doc["robot"].get("name"), "robot_file": str(sim.robot_file),
                  "support_frame": m.support.frame, "sole": {"x": list(m.support.x),
                                                             "y": list(m.support.y)},
                  "mass": m.mass},
        "options": {"controller": o.controller, "kp": o.kp, "kd": o.kd, "friction": o.friction,
                    "dt": o.dt, "settle": o.settle, "hold": o.hold,
                    "tilt_limit": o.tilt_limit, "drop_limit": o.drop_limit},
        "transfer": {"instants": t.instants, "torque_error": t.torque_error,
                     "torque_relative": t.torque_relative, "zmp_error": t.zmp_error,
                     "zmp_relative": t.zmp_relative, "wrench_relative": t.wrench_relative,
                     "tolerance": t.tolerance, "ok": t.ok},
        "runs": [dict(run_document(r, k == 0), label=label)
                 for k, (label, r) in enumerate(sim.runs)],
        "ok": sim.ok,
        "exit_code": exit_code(sim),
    }


def to_json(doc: dict[str, Any]) -> str:
    """The report's text (validated against its schema first)."""
    validate(doc, "simulation report")
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def validate(doc: dict[str, Any], where: str) -> None:
    """Check ``doc`` against ``schemas/simulation.schema.json``; a SpecError names the field."""
    import jsonschema

    from motionspec.spec.schemas import load_schema

    error = jsonschema.exceptions.best_match(
        jsonschema.Draft202012Validator(load_schema("simulation")).iter_errors(doc))
    if error is not None:
        field = "/".join(str(p) for p in error.absolute_path) or "(top level)"
        raise SpecError(Origin(where, None, field), " ".join(error.message.split())[:160],
                        "regenerate it with motionspec simulate -o")


def read_report(path: str | Path) -> dict[str, Any]:
    """A simulation report read back and checked (one-line SpecError when it is not one)."""
    from motionspec.result import load_json_file

    doc = load_json_file(path, "simulation report", "give the -o file of motionspec simulate")
    if not isinstance(doc, dict) or doc.get("kind") != "simulation":
        raise SpecError(str(path), "not a simulation report (kind is not 'simulation')",
                        "give the -o file of motionspec simulate")
    validate(doc, str(path))
    if not doc["runs"] or "series" not in doc["runs"][0]:
        raise SpecError(Origin(str(path), None, "runs[0].series"), "no time series",
                        "regenerate it with motionspec simulate -o")
    return doc


def _mm(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{1000 * value:.2f} mm"


def _touch(r: Run) -> str:
    if r.touch_time == 0.0:
        return "no"
    early = "" if r.touch_first is None else \
        f", landed {1000 * (r.duration - r.touch_first):.0f} ms before T"
    return f"{1000 * r.touch_time:.0f} ms, up to {r.touch_force_max:.1f} N{early}"


def _cells(r: Run) -> list[str]:
    fell = f"yes, t {r.fell_at:.3f} s" if r.fell and r.fell_at is not None else "no"
    edge = "0" if not r.edge else f"{1000 * r.edge_time:.1f} ms, from {r.edge_first:.3f} s"
    errs = [f.error for f in r.frames if f.error is not None]
    return [f"{r.duration:.3f} s", fell, f"{r.tilt_max:.2f} deg", _mm(r.slip_max), edge,
            f"{1000 * r.corner_time:.1f} ms", _mm(r.cop_margin_min),
            f"{_mm(r.cop_error_max)} / {_mm(r.cop_error_rms)}",
            f"{_mm(r.cop_error_single_max)} / {_mm(r.cop_error_single_rms)}",
            _touch(r), _mm(r.cop_error_touch_max), _mm(r.cop_error_hold),
            f"{r.friction_used:.3f}",
            f"{1000 * r.other_contact_time:.0f} ms, {r.other_force_max:.1f} N",
            f"{r.torque_error_max:.3g} / {r.torque_error_rms:.3g} N m", r.torque_error_joint,
            f"{r.torque_over_limit:.3g} N m",
            _mm(max(errs)) if errs else ("fell before" if r.frames else "-"),
            ", ".join(f"{f} {_mm(low)} (s {at:.2f})" for f, (low, at) in r.clearance.items())
            or "-"]


_ROWS = ("T", "fell", "sole tilt, max", "sole slip, max", "on an edge (<= 2 corners)",
         "one corner unloaded", "CoP to the sole edge, min", "CoP - ZMP, max / rms",
         "  on the support alone", "other sole touching in [0, T]", "  CoP - ZMP then, max",
         "CoP - ZMP(T) in the hold", "friction used, max", "other sole on the floor",
         "torque error, max / rms", "  worst joint", "torque over its limit",
         "frame error (equalities)", "other sole lowest (plan)")
_COLUMNS = 3  # motions shown side by side; more samples: the worst of the rest


def tables(sim: Simulation) -> list[Table]:
    """The terminal tables: one column per motion (X*, samples), then X*'s frames."""
    runs = Table(title=f"simulated in MuJoCo {mujoco.__version__} ({sim.options.controller}, "
                 f"Kp {sim.options.kp:g}, Kd {sim.options.kd:g}, friction "
                 f"{sim.options.friction:g}, dt {1000 * sim.options.dt:g} ms, hold "
                 f"{sim.options.hold:g} s)", title_justify="left")
    shown = list(sim.runs[:_COLUMNS])
    rest = list(sim.runs[_COLUMNS:])
    if rest:  # the worst of the other samples: the one that fell first, else most on edge
        worst = min(rest, key=lambda lr: (not lr[1].fell, -lr[1].edge_time,
                                          -(lr[1].cop_error_max or 0.0)))
        shown.append((f"worst of {len(rest)} more ({worst[0]})", worst[1]))
    runs.add_column("", justify="left", no_wrap=True)
    for label, _ in shown:
        runs.add_column(label, justify="right")
    cells = [_cells(r) for _, r in shown]
    for k, name in enumerate(_ROWS):
        runs.add_row(name, *(c[k] for c in cells))
    out = [runs]
    if sim.runs and sim.runs[0][1].frames:
        frames = Table(title="frames at the task's equality instants (X*)", title_justify="left")
        for col in ("equality", "frame", "s", "planned (mm)", "simulated (mm)", "error"):
            frames.add_column(col, justify="left" if col in ("equality", "frame") else "right")
        for f in sim.runs[0][1].frames:
            sim_xyz = "fell before" if f.simulated is None else \
                " ".join(f"{1000 * v:.1f}" for v in f.simulated)
            frames.add_row(f.name, f.frame, f"{f.at:g}",
                           " ".join(f"{1000 * v:.1f}" for v in f.planned), sim_xyz, _mm(f.error))
        out.append(frames)
    return out


def summary(sim: Simulation) -> list[str]:
    """The lines printed under the tables: transfer check and verdict."""
    t = sim.transfer
    lines = [f"model transfer (mj_inverse, support sole held still, {t.instants} instants): "
             f"torque {t.torque_error:.2g} N m (relative {t.torque_relative:.2g}), ZMP "
             f"{t.zmp_error:.2g} m (relative {t.zmp_relative:.2g}); mass {t.mass:.4f} kg"]
    for label, r in sim.runs:
        if r.fell:
            lines.append(f"{label}: fell at t = {r.fell_at:.3f} s: {r.fell_why}")
        elif r.edge:
            lines.append(f"{label}: rocked onto an edge for {1000 * r.edge_time:.1f} ms "
                         f"(first at t = {r.edge_first:.3f} s)")
    bad = sum(1 for _, r in sim.runs if not r.ok)
    lines.append("simulation: ok" if sim.ok else
                 f"simulation: {bad} of {len(sim.runs)} motion(s) fell or rocked onto an edge")
    return lines


def series_arrays(doc: dict[str, Any]) -> dict[str, np.ndarray]:
    """The first run's series as float arrays (None -> NaN)."""
    return {k: np.array([np.nan if v is None else v for v in vals], dtype=float)
            for k, vals in doc["runs"][0]["series"].items()}
