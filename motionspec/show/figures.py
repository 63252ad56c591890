"""Matplotlib figures of a result file (plan, box or replan), drawn with the Agg backend.

Everything is computed from the result file alone through :class:`motionspec.motion.Motion`:
joint trajectories against ``limits.position``, the ZMP against ``limits.zmp`` (the seed's
figures 5 and 6), for a box the envelope of its motions from samples (figure 9) and of the
moving foot's x(t) (figure 10), the reachable outputs of a reach file (figure 11) and the
certificate's per-constraint largest upper bounds.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from motionspec.motion import Motion
from motionspec.show.checks import check_reach, check_result

SAMPLES = 300  # instants per motion for the curves
BOX_MOTIONS = 200  # random motions of a box for its envelope (plus its corners)
BOX_SAMPLES = 120  # instants per sampled motion of the box
GHOSTS = 8  # sampled motions of a box kept for the 3D view's ghosts


@dataclass
class Curves:
    """Joint positions, ZMP and the moving foot's position of one motion on ``SAMPLES``
    instants."""

    t: np.ndarray  # s
    q: np.ndarray  # (n_joints, n) rad
    zmp: np.ndarray  # (2, n) m
    foot: np.ndarray | None  # (3, n) m (x, y, z in the support sole frame), or None


@dataclass
class Envelope:
    """Pointwise min and max over sampled motions of a box, on normalised time ``s``."""

    s: np.ndarray
    q: tuple[np.ndarray, np.ndarray]
    zmp: tuple[np.ndarray, np.ndarray]
    foot: tuple[np.ndarray, np.ndarray] | None  # (3, n) each
    motions: int
    durations: tuple[float, float]
    # (T, control points) of the first sampled motions, drawn as ghosts in the 3D view.
    ghosts: list[tuple[float, np.ndarray]] = field(default_factory=list)


@dataclass
class ShowData:
    """What the figures and the report read."""

    path: Path
    motion: Motion
    curves: Curves
    moving_frame: str | None
    envelope: Envelope | None = None
    reach: dict[str, Any] | None = None
    sim: dict[str, Any] | None = None  # a motionspec simulate report of this result
    figures: dict[str, Figure] = field(default_factory=dict)

    @property
    def doc(self) -> dict[str, Any]:
        return self.motion.doc


def moving_frame(doc: dict[str, Any]) -> str | None:
    """The frame the task's equalities place (a kicking or swing foot), if any."""
    for eq in doc.get("task", {}).get("spec", {}).get("equalities", []) or []:
        if isinstance(eq, dict) and isinstance(eq.get("frame"), str):
            return eq["frame"]
    return None


def _curves(motion: Motion, frame: str | None, s: np.ndarray) -> Curves:
    q, qd, _ = motion.state(s)
    _, _, zmp = motion.dynamics_at(s)
    foot = None
    if frame is not None:
        fun = motion.dynamics.frame(frame).map(len(s))
        foot = np.asarray(fun(q, qd)[0])
    return Curves(s * motion.duration, q, zmp, foot)


def _envelope(motion: Motion, path: Path, frame: str | None, motions: int,
              seed: int = 0) -> Envelope:
    """Min/max over ``motions`` random motions of the box and all its corners (up to 2^10)."""
    from motionspec.verification import box_bounds, box_motions, decision_of

    problem = decision_of(motion, str(path))
    x_lo, x_hi = box_bounds(motion.doc, problem, str(path))
    xs = box_motions(problem.x, x_lo, x_hi, motions, seed)
    s = np.linspace(0.0, 1.0, BOX_SAMPLES)
    basis, n = problem.basis, len(problem.joints)
    q_lo = q_hi = z_lo = z_hi = f_lo = f_hi = None
    ghosts: list[tuple[float, np.ndarray]] = []
    for x in xs:
        ctrl = basis.to_control_points(x[1:].reshape(n, basis.n_free))
        if len(ghosts) < GHOSTS:
            ghosts.append((float(x[0]), ctrl))
        c = _curves(motion.with_trajectory(float(x[0]), ctrl), frame, s)
        if q_lo is None:
            q_lo, q_hi, z_lo, z_hi = c.q, c.q, c.zmp, c.zmp
            f_lo = f_hi = c.foot
            continue
        q_lo, q_hi = np.minimum(q_lo, c.q), np.maximum(q_hi, c.q)
        z_lo, z_hi = np.minimum(z_lo, c.zmp), np.maximum(z_hi, c.zmp)
        if c.foot is not None:
            f_lo, f_hi = np.minimum(f_lo, c.foot), np.maximum(f_hi, c.foot)
    durations = (float(min(x[0] for x in xs)), float(max(x[0] for x in xs)))
    return Envelope(s, (q_lo, q_hi), (z_lo, z_hi),
                    None if f_lo is None else (f_lo, f_hi), len(xs), durations, ghosts)


def load(path: str | Path, reach: str | Path | None = None,
         box_motions: int = BOX_MOTIONS, sim: str | Path | None = None) -> ShowData:
    """Rebuild the motion of a result file and sample what the figures need."""
    path = Path(path)
    motion = Motion.from_file(path)
    check_result(motion.doc, path)
    frame = moving_frame(motion.doc)
    if frame is not None and frame not in motion.dynamics.tree.frames:
        frame = None
    data = ShowData(path, motion, _curves(motion, frame, np.linspace(0, 1, SAMPLES)), frame)
    if motion.doc["kind"] == "box" and "box" in motion.doc:
        data.envelope = _envelope(motion, path, frame, box_motions)
    if reach is not None:
        data.reach = read_reach(reach)
    if sim is not None:
        from motionspec.show.simulation import read_sim

        data.sim = read_sim(sim, path)
    return data


def read_reach(path: str | Path) -> dict[str, Any]:
    """A reach.json document (``motionspec reach``), checked enough to be plotted."""
    from motionspec.result import load_json_file

    doc = load_json_file(path, "reach file", "pass a file written by motionspec reach")
    check_reach(doc, Path(path))
    return doc


# --------------------------------------------------------------------------------- figures


def _short(joint: str) -> str:
    return joint.removesuffix("_joint")


def fig_joints(data: ShowData) -> Figure:
    """Every planned joint's q(t) (deg) with its position limits (seed's figure 5)."""
    m, c = data.motion, data.curves
    limits = data.doc["limits"]["position"]
    n = len(m.joints)
    cols = 4
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(12, 2.3 * rows), sharex=True, squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= n:
            ax.set_visible(False)
            continue
        j = m.joints[k]
        ax.plot(c.t, np.degrees(c.q[k]), color="C0", lw=1.5)
        if j in limits:
            for v in limits[j]:
                ax.axhline(np.degrees(v), color="C3", ls="--", lw=1)
        ax.set_title(_short(j), fontsize=9)
        ax.tick_params(labelsize=8)
        if k % cols == 0:
            ax.set_ylabel("q (deg)", fontsize=8)
        if k >= n - cols:
            ax.set_xlabel("t (s)", fontsize=8)
    fig.suptitle(f"joint trajectories ({data.doc['kind']}), position limits dashed")
    fig.tight_layout()
    return fig


def fig_zmp(data: ShowData) -> Figure:
    """ZMP sagittal (x) and frontal (y) over time with the sole bounds (seed's figure 6)."""
    c, z = data.curves, data.doc["limits"]["zmp"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    for k, (ax, axis) in enumerate(zip(axes, ("x", "y"), strict=True)):
        ax.plot(c.t, 100 * c.zmp[k], color="C0", lw=1.5, label="ZMP")
        for v in z[axis]:
            ax.axhline(100 * v, color="C3", ls="--", lw=1)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"ZMP {axis} (cm)")
        ax.set_title(("sagittal" if axis == "x" else "frontal") + f" ({z['frame']} frame)")
    fig.suptitle("ZMP inside the support sole (bounds dashed)")
    fig.tight_layout()
    return fig


def _envelope_joint(data: ShowData) -> int:
    """The joint drawn in the envelope figure: the one whose envelope is widest."""
    env = data.envelope
    assert env is not None
    return int(np.argmax(np.max(env.q[1] - env.q[0], axis=1)))


def fig_envelope(data: ShowData) -> Figure:
    """Envelope of the box's motions for one joint and the ZMP (seed's figure 9)."""
    env = data.envelope
    assert env is not None
    m, c, doc = data.motion, data.curves, data.doc
    k = _envelope_joint(data)
    j = m.joints[k]
    s_plan = c.t / m.duration
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    ax = axes[0]
    ax.fill_between(env.s, np.degrees(env.q[0][k]), np.degrees(env.q[1][k]), color="C0",
                    alpha=0.3, label="box envelope")
    ax.plot(s_plan, np.degrees(c.q[k]), color="C0", lw=1.5, label="box centre")
    lo, hi = np.degrees(env.q[0][k].min()), np.degrees(env.q[1][k].max())
    pad = 0.15 * max(hi - lo, 1e-3)
    for i_v, v in enumerate(doc["limits"]["position"].get(j, [])):
        ax.axhline(np.degrees(v), color="C3", ls="--", lw=1,
                   label="position limit" if i_v == 0 else None)
        lo, hi = (min(lo, np.degrees(v)), max(hi, np.degrees(v))) if abs(
            np.degrees(v) - np.clip(np.degrees(v), lo, hi)) < 3 * pad else (lo, hi)
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_title(f"{_short(j)} (widest envelope)")
    ax.set_xlabel("s = t / T")
    ax.set_ylabel("q (deg)")
    ax.legend(fontsize=8)
    z = doc["limits"]["zmp"]
    for i, axis in enumerate(("x", "y")):
        ax = axes[1 + i]
        ax.fill_between(env.s, 100 * env.zmp[0][i], 100 * env.zmp[1][i], color="C2", alpha=0.3,
                        label="box envelope")
        ax.plot(s_plan, 100 * c.zmp[i], color="C2", lw=1.5, label="box centre")
        for v in z[axis]:
            ax.axhline(100 * v, color="C3", ls="--", lw=1)
        ax.set_title(f"ZMP {axis}")
        ax.set_xlabel("s = t / T")
        ax.set_ylabel(f"ZMP {axis} (cm)")
        ax.legend(fontsize=8)
    fig.suptitle(f"envelope of {env.motions} motions of the box (random + corners; from "
                 "samples, not a bound)")
    fig.tight_layout()
    return fig


def _axis_targets(doc: dict[str, Any], frame: str | None) -> dict[str, dict[str, float]]:
    """Per axis, the named targets that set ``frame``'s position along it in the task (a
    ball, a landing)."""
    targets = doc.get("task", {}).get("targets", {})
    out: dict[str, dict[str, float]] = {a: {} for a in "xyz"}
    for eq in doc.get("task", {}).get("spec", {}).get("equalities", []) or []:
        if isinstance(eq, dict) and eq.get("type") == "frame_position" \
                and eq.get("frame") == frame and isinstance(eq.get("value"), dict):
            for axis in "xyz":
                name = eq["value"].get(axis)
                if isinstance(name, str) and name in targets:
                    out[axis][name] = float(targets[name])
    return out


def fig_foot(data: ShowData) -> Figure:
    """The moving foot's x, y and z over time and, for a box, their envelopes (x: the seed's
    figure 10; y and z show a side kick's sweep and a step's height)."""
    c, m = data.curves, data.motion
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    s_plan = c.t / m.duration
    targets = _axis_targets(data.doc, data.moving_frame)
    env = data.envelope.foot if data.envelope is not None else None
    for k, (ax, axis) in enumerate(zip(axes, "xyz", strict=True)):
        if env is not None:
            ax.fill_between(data.envelope.s, 100 * env[0][k], 100 * env[1][k], color="C1",
                            alpha=0.3, label=f"envelope of {data.envelope.motions} motions "
                                             "of the box")
        ax.plot(s_plan, 100 * c.foot[k], color="C1", lw=1.5, label=data.doc["kind"])
        for name, value in targets[axis].items():
            ax.axhline(100 * value, color="k", ls=":", lw=1, label=name)
        ax.set_ylabel(f"{axis} (cm)")
        ax.legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("s = t / T")
    axes[0].set_title(f"moving foot {data.moving_frame}: position in the support sole frame")
    fig.tight_layout()
    return fig


def fig_reach(data: ShowData) -> Figure:
    """Sampled reachable outputs and the guaranteed outer enclosure (seed's figure 11)."""
    r = data.reach
    assert r is not None
    names = r["outputs"]
    fig, ax = plt.subplots(figsize=(7, 5))
    for key, color, label in (("image", "C0", "image (box motions)"),
                              ("replannable", "C3", "re-plannable")):
        part = r.get(key) or {}
        pts = np.asarray(part.get("samples") or [], dtype=float).reshape(-1, len(names))
        if len(pts):
            ax.scatter(100 * pts[:, 0], 100 * pts[:, 1], s=4, color=color, alpha=0.5,
                       label=f"{label}: {len(pts)} samples")
        hull = part.get("enclosure_hull")
        if hull:
            (x0, y0), (x1, y1) = hull["lower"][:2], hull["upper"][:2]
            ax.add_patch(plt.Rectangle((100 * x0, 100 * y0), 100 * (x1 - x0), 100 * (y1 - y0),
                                       fill=False, ec=color, ls="--",
                                       label=f"{label}: guaranteed outer"))
    ax.autoscale_view()
    ax.set_xlabel(f"{names[0]} (cm)")
    ax.set_ylabel(f"{names[1]} (cm)")
    ax.set_title("reachable outputs of the certified box")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def fig_certificate(data: ShowData) -> Figure:
    """Per-constraint largest upper bound of value - limit against zero (bars)."""
    cert = data.doc.get("certificate") or {}
    rows = cert.get("constraints") or []
    fig, ax = plt.subplots(figsize=(8, max(3.0, 0.22 * len(rows) + 1.2)))
    if rows:
        fams = sorted({r["family"] for r in rows})
        colors = {f: f"C{i}" for i, f in enumerate(fams)}
        y = np.arange(len(rows))
        vals = np.array([r["max_upper_bound"] for r in rows], dtype=float)
        ax.barh(y, vals, color=[colors[r["family"]] for r in rows])
        ax.set_yticks(y, [r["component"] for r in rows], fontsize=6)
        ax.set_xscale("symlog", linthresh=1e-3)
        from matplotlib.patches import Patch

        ax.legend(handles=[Patch(color=colors[f], label=f) for f in fams], fontsize=7,
                  loc="lower left")
        ax.invert_yaxis()
    else:
        ax.text(0.5, 0.5, "no certificate in this result", ha="center", va="center",
                transform=ax.transAxes)
    ax.axvline(0.0, color="k", lw=1)
    ax.set_xlabel("largest upper bound of value - limit (< 0: certified)")
    n = len(cert.get("partition") or [])
    ax.set_title(f"certificate ({cert.get('backend', '-')}, {n} intervals): per-constraint "
                 "maxima over all intervals\n(the result holds no per-interval bounds)",
                 fontsize=9)
    fig.tight_layout()
    return fig


BINDING_SAMPLES = 4001  # instants for the binding-rows figure: finer than any plan's grid
BINDING_NEAR = 0.01  # a row "binds" when it comes within this fraction of its span


def _term_rows(data: ShowData, s: np.ndarray) -> list[tuple[str, np.ndarray, float, float]]:
    """(label, values, lower, upper) of the pointwise components of every term of the
    result's task other than torque and ZMP (clearances, regions, plugins: through the
    task's own terms), each active in its window only; none when the task cannot be rebuilt
    as it was planned (torque and ZMP come from the file alone)."""
    from motionspec.errors import SpecError
    from motionspec.evaluate import state_values
    from motionspec.verification import decision_of, problem_of

    try:
        problem, _ = problem_of(data.doc, data.path)
    except SpecError:  # the task changed or is gone: show draws from the file alone
        return []
    values = state_values(problem, decision_of(data.motion, str(data.path)).x, s)
    rows = []
    for term in problem.pointwise:
        if term.family in ("torque", "zmp"):
            continue
        v = values[term.label]
        active = term.active(s)
        for c, name in enumerate(term.components):
            col = np.where(active, v[:, c], np.nan)
            rows.append((f"{name} ({term.unit})", col, term.lower[c], term.upper[c]))
    return rows


def _binding_rows(data: ShowData) -> list[tuple[str, np.ndarray, float, float]]:
    """(label, value - nearest limit on BINDING_SAMPLES instants, limit, span) of the
    pointwise components (torque and ZMP from the motion's own dynamics, every other term
    of the task through its terms) that come within BINDING_NEAR of their span to a limit
    (else the three closest), closest first, at most six. A one-sided bound's span is its
    magnitude (at least 1 unit)."""
    s = np.linspace(0.0, 1.0, BINDING_SAMPLES)
    tau, _, zmp = data.motion.dynamics_at(s)
    limits = data.doc["limits"]
    rows = []
    for j, joint in enumerate(data.motion.joints):
        if joint in limits["torque"]:
            rows.append((f"tau[{joint}] (N m)", tau[j], *limits["torque"][joint]))
    for k, axis in enumerate(("x", "y")):
        rows.append((f"zmp.{axis} (m)", zmp[k], *limits["zmp"][axis]))
    rows += _term_rows(data, s)
    out = []
    for label, v, lo, hi in rows:
        # The distance to the nearer limit, as value - limit (> 0: past it).
        with np.errstate(invalid="ignore"):
            upper_side = np.nanmax(v - hi) >= np.nanmax(lo - v)
        d = v - hi if upper_side else lo - v
        limit = hi if upper_side else lo
        span = hi - lo if np.isfinite(hi - lo) else max(abs(limit), 1.0)
        out.append((float(np.nanmax(d)) / span, label, d, limit, span))
    out.sort(key=lambda r: -r[0])
    near = [r for r in out if r[0] > -BINDING_NEAR] or out[:3]
    return [(label, d, limit, span) for _, label, d, limit, span in near[:6]]


def fig_binding(data: ShowData) -> Figure:
    """The binding rows (torque, ZMP, every other pointwise term of the task): value - limit
    over t on a dense grid, zoomed on the limit, with the plan's grid instants marked (a grid
    plan meets its limits there only)."""
    rows = _binding_rows(data)
    fig, axes = plt.subplots(len(rows), 1, figsize=(8, 1.9 * len(rows) + 0.8), sharex=True,
                             squeeze=False)
    t = np.linspace(0.0, 1.0, BINDING_SAMPLES) * data.motion.duration
    grid = np.asarray(data.doc["backend"].get("samples") or [], dtype=float)
    for ax, (label, d, limit, span) in zip(axes[:, 0], rows, strict=True):
        ax.plot(t, d, color="C0", lw=1.2, label="value - limit")
        ax.plot(grid * data.motion.duration, np.interp(grid, t / data.motion.duration, d),
                "o", ms=3, color="C1", label="grid instants")
        ax.axhline(0.0, color="C3", ls="--", lw=1)
        top = max(float(np.nanmax(d)), 0.0)  # nan: outside the term's window
        ax.set_ylim(-max(0.02 * span, 4 * top), max(2 * top, 0.002 * span))
        ax.set_ylabel("value - limit", fontsize=8)
        ax.set_title(f"{label}: limit {limit:+.4g}, largest value - limit {np.nanmax(d):+.3g}",
                     fontsize=9)
    axes[0, 0].legend(fontsize=7, loc="lower right")
    axes[-1, 0].set_xlabel("t (s)")
    cert = data.doc.get("certificate") or {}
    fig.suptitle("binding rows against their limits (> 0: violated); certified: "
                 f"{data.doc.get('certified')} ({cert.get('backend', 'no certificate')})",
                 fontsize=10)
    fig.tight_layout()
    return fig


def figures(data: ShowData) -> dict[str, Figure]:
    """Every figure the data supports, by file stem."""
    out = {"joints": fig_joints(data), "zmp": fig_zmp(data)}
    if data.envelope is not None:
        out["envelope"] = fig_envelope(data)
    if data.moving_frame is not None:
        out["foot"] = fig_foot(data)
    if data.reach is not None:
        out["reach"] = fig_reach(data)
    if data.sim is not None:
        from motionspec.show.simulation import fig_simulation

        out["simulation"] = fig_simulation(data.sim)
    out["certificate"] = fig_certificate(data)
    out["binding"] = fig_binding(data)
    data.figures = out
    return out


def png_bytes(fig: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def figure_files(figs: dict[str, Figure], folder: Path) -> dict[Path, bytes]:
    """Each figure rendered as ``folder/NAME.png`` and ``folder/NAME.svg`` (nothing written)."""
    files: dict[Path, bytes] = {}
    for name, fig in figs.items():
        files[folder / f"{name}.png"] = png_bytes(fig)
        buf = io.BytesIO()
        fig.savefig(buf, format="svg")
        files[folder / f"{name}.svg"] = buf.getvalue()
    return files


def close(figs: dict[str, Figure]) -> None:
    """Release the figures' memory."""
    for fig in figs.values():
        plt.close(fig)
