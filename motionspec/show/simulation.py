"""The simulation figure of ``motionspec show RESULT --sim sim.json``: the simulated centre of
pressure against the planned ZMP (sagittal and frontal, the support sole's bounds dashed)
and the support sole's tilt, from a report of ``motionspec simulate -o``."""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from motionspec.errors import Origin, SpecError


def read_sim(path: str | Path, result: Path) -> dict[str, Any]:
    """The simulation report, checked to be of ``result`` (its SHA-256)."""
    from motionspec.simulate.report import read_report

    doc = read_report(path)
    if doc["result"]["sha256"] != hashlib.sha256(result.read_bytes()).hexdigest():
        raise SpecError(Origin(str(path), None, "result.sha256"),
                        f"a simulation of {doc['result']['file']}, not of {result}",
                        f"run motionspec simulate {result} -o {path}")
    return doc


def fig_simulation(sim: dict[str, Any]) -> Figure:
    """CoP (all soles in contact) against the planned ZMP, and the support sole's tilt."""
    from motionspec.simulate.report import series_arrays

    s = series_arrays(sim)
    run = sim["runs"][0]
    sole = sim["robot"]["sole"]
    t, T = s["t"], run["duration"]
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.6))
    # Shaded: the support sole on an edge (at most two corners loaded).
    edge = s.get("corners", np.full_like(t, 4.0)) <= 2
    for ax in axes:
        ax.axvspan(0.0, T, color="0.93", lw=0, zorder=0)
        if edge.any():
            ax.fill_between(t, 0, 1, where=edge, transform=ax.get_xaxis_transform(),
                            color="C3", alpha=0.15, lw=0, step="mid")
    for k, axis in enumerate(("x", "y")):
        ax = axes[k]
        ax.plot(t, 100 * s[f"zmp_{axis}"], color="C0", lw=1.5, label="planned ZMP")
        ax.plot(t, 100 * s[f"cop_{axis}"], color="C1", lw=1.0, label="simulated CoP")
        for v in sole[axis]:
            ax.axhline(100 * v, color="C3", ls="--", lw=1)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{axis} (cm)")
        ax.set_title(("sagittal" if axis == "x" else "frontal") +
                     f" ({sim['robot']['support_frame']} frame)")
    axes[0].legend(loc="best", fontsize=8)
    axes[2].plot(t, s["tilt"], color="C2", lw=1.2)
    axes[2].set_xlabel("t (s)")
    axes[2].set_ylabel("support sole tilt (deg)")
    verdict = ("fell" if run["fell"] else "rocked onto an edge" if run["edge_time"] > 0
               else "stood")
    axes[2].set_title(f"tilt: max {run['tilt_max']:.2f} deg ({verdict})")
    o = sim["options"]
    fig.suptitle(f"MuJoCo ({o['controller']}, Kp {o['kp']:g}, Kd {o['kd']:g}): CoP against "
                 f"the planned ZMP; grey: the motion, red: on an edge; CoP - ZMP max "
                 f"{_mm(run['cop_error_max'])}, rms {_mm(run['cop_error_rms'])}")
    fig.tight_layout()
    return fig


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{1000 * value:.1f} mm"
