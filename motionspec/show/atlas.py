"""The coverage map of an atlas folder (``motionspec show DIR``): figures and an HTML page."""

from __future__ import annotations

import base64
import math
from pathlib import Path
from typing import Any

import numpy as np

from motionspec.atlas import Atlas, cell_centres, probe_targets
from motionspec.show.figures import close, figure_files, png_bytes


def coverage_figure(atlas: Atlas) -> Any:
    """The coverage map over the first two ranges (the seed's figure 11, whole atlas):
    covered grid targets by box, holes, the cell centres and probes no box re-plans (the
    cracks), seeds and each box's re-plannable samples."""
    import matplotlib.pyplot as plt

    names = atlas.names
    two = len(names) > 1
    scale = [100.0 if atlas.task.target_kinds.get(n, "length") == "length" else
             (180 / math.pi if atlas.task.target_kinds.get(n) == "angle" else 1.0)
             for n in names]
    units = ["cm" if s == 100.0 else ("deg" if s != 1.0 else "SI") for s in scale]

    def xy(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        points = np.asarray(points, dtype=float).reshape(-1, len(names))
        return (scale[0] * points[:, 0],
                scale[1] * points[:, 1] if two else np.zeros(len(points)))

    fig, ax = plt.subplots(figsize=(7, 5))
    holes = np.asarray(atlas.doc["holes"], dtype=float)
    if holes.size:
        ax.scatter(*xy(holes), s=6, marker="x", color="0.6", label=f"holes: {len(holes)}")
    between = []  # the centres and probes no box re-plans
    for points, field_ in ((cell_centres(atlas.grid, atlas.points), "covered_centres"),
                           (probe_targets(atlas.ranges, int(atlas.doc["coverage"]["probes"])),
                            "covered_probes")):
        done = {i for b in atlas.boxes for i in b[field_]}
        between += [p for i, p in enumerate(points) if i not in done]
    if between:
        ax.scatter(*xy(np.array(between)), s=8, marker="+", color="red", lw=0.8,
                   label=f"centres and probes no box re-plans: {len(between)}")
    for k, b in enumerate(atlas.boxes):
        color = f"C{k % 10}"
        ax.scatter(*xy(atlas.reach_samples(b)), s=2, color=color, alpha=0.25)
        if b["covered"]:
            ax.scatter(*xy(atlas.grid[b["covered"]]), s=10, color=color,
                       label="covered grid targets (colour: box)" if k == 0 else None)
        ax.scatter(*xy(np.array([[b["seed"][n] for n in names]])), s=60, marker="*",
                   color=color, ec="k", lw=0.5, label="seeds" if k == 0 else None)
    cov = atlas.doc["coverage"]
    ax.set_title(f"atlas of {atlas.doc['task']['name']}: {len(atlas.boxes)} boxes, coverage "
                 f"{100 * cov['share']:.1f} % of {cov['grid_targets']} grid targets")
    ax.set_xlabel(f"{names[0]} ({units[0]})")
    ax.set_ylabel(f"{names[1]} ({units[1]})" if two else "")
    lo, hi = xy(np.array([[r.lower for r in atlas.ranges], [r.upper for r in atlas.ranges]]))
    ax.add_patch(plt.Rectangle((lo[0], hi[0]), lo[1] - lo[0], (hi[1] - hi[0]) if two else 0,
                               fill=False, ec="k", lw=0.8, label="range"))
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    return fig


def show_atlas(folder: str | Path, figures: str | Path | None = None,
               html: str | Path | None = None) -> list[Path]:
    """Draw the atlas's coverage map into ``figures`` (coverage.png, .svg) and/or a
    self-contained HTML page; written all or none, like :func:`motionspec.show.show`."""
    from motionspec.result import atomic_write_files

    atlas = Atlas.from_dir(folder)
    figs = {"coverage": coverage_figure(atlas)}
    try:
        files: dict[Path, bytes] = {}
        if figures is not None:
            files |= figure_files(figs, Path(figures))
        if html is not None:
            png = base64.b64encode(png_bytes(figs["coverage"])).decode()
            cov = atlas.doc["coverage"]
            rows = "".join(f"<tr><td>{b['key']}</td><td>{len(b['covered'])}</td>"
                           f"<td>{b['delta']:.4g}</td></tr>" for b in atlas.boxes)
            page = (f"<!doctype html><html><head><meta charset='utf-8'><title>atlas "
                    f"{atlas.doc['task']['name']}</title></head><body><h1>atlas of "
                    f"{atlas.doc['task']['name']}</h1><p>coverage {100 * cov['share']:.1f} % "
                    f"({cov['covered']} of {cov['grid_targets']} grid targets re-planned by "
                    f"a box whose certificate was replayed)</p><img alt='coverage' "
                    f"src='data:image/png;base64,{png}'><table><tr><th>box</th><th>grid "
                    f"targets covered</th><th>delta</th></tr>{rows}</table></body></html>\n")
            files[Path(html)] = page.encode("utf-8")
        atomic_write_files(files, "figures and report")
        return list(files)
    finally:
        close(figs)
