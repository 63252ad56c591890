"""One self-contained HTML report of a result: figures, tables and a 3D view of the motion.

Nothing is fetched when the page is opened: the figures are base64 PNG (matplotlib's SVG
names the W3C namespaces by URL), the style and script are inline, and the 3D view is
meshcat's static page of the scene (:mod:`motionspec.show.scene`: its viewer's JavaScript
and every mesh inline) in the ``srcdoc`` of a frame.
"""

from __future__ import annotations

import base64
import html
from typing import Any

import numpy as np

from motionspec.show.figures import ShowData, png_bytes
from motionspec.show.scene import static_html


def _table(rows: list[tuple[str, ...]], head: tuple[str, ...]) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in head) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>")
    return "\n".join(out) + "</table>"


def _tables(doc: dict[str, Any]) -> str:
    solver = doc.get("solver", {})
    parts = ["<h2>Solver</h2>", _table(
        [(k, v if not isinstance(v, dict) else ", ".join(f"{a} {b}" for a, b in v.items()))
         for k, v in solver.items()], ("field", "value"))]
    parts.append(_table([("duration T (s)", f"{doc['trajectory']['duration']:.4f}"),
                         ("certified", str(doc.get("certified"))),
                         ("targets", ", ".join(f"{k} = {v:g}" for k, v in
                                               doc.get("task", {}).get("targets", {}).items()))],
                        ("motion", "value")))
    for grid in ("grid", "dense"):
        m = doc.get("margins", {}).get(grid)
        if isinstance(m, dict):
            rows = [(f, f"{v['worst_margin']:+.4g}", v["component"], f"{v['s']:.4f}",
                     v["violations"]) for f, v in m.items() if isinstance(v, dict)]
            parts += [f"<h2>Margins ({grid}, {m.get('samples', '?')} samples)</h2>",
                      _table(rows, ("family", "worst margin", "where", "s", "violations"))]
    cert = doc.get("certificate")
    if cert:
        parts.append(f"<h2>Certificate ({html.escape(str(cert.get('backend')))}, "
                     f"{cert.get('intervals')} intervals, {cert.get('rounds')} round(s))</h2>")
        parts.append(_table([(f, f"{v:+.4g}") for f, v in cert.get("families", {}).items()],
                            ("family", "largest upper bound of value - limit")))
    if doc.get("kind") == "box" and "box" in doc:
        parts.append("<h2>Box</h2>")
        parts.append(_table([(p["joint"], p["index"], f"{np.degrees(p['lower']):.3f}",
                              f"{np.degrees(p['upper']):.3f}") for p in doc["box"]["parameters"]],
                            ("joint", "control point", "lower (deg)", "upper (deg)")))
    return "\n".join(parts)


_STYLE = """
body{font-family:sans-serif;margin:1.5em;max-width:1200px;color:#222}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;padding:2px 8px;
font-size:13px;text-align:right}th{background:#eee}img{max-width:100%;display:block;
margin:1em 0}iframe{border:1px solid #999}
"""

# The page reads the animation clock of the embedded viewer (a srcdoc frame shares the
# report's origin) into the caption, so that a reader (and the browser test) sees it run.
_SCRIPT = r"""
(function () {
  var frame = document.getElementById('scene'), label = document.getElementById('time');
  setInterval(function () {
    var w = frame.contentWindow;
    if (w && w.viewer && w.viewer.animator) {
      label.textContent = w.viewer.animator.time.toFixed(3);
    }
  }, 100);
})();
"""


def _sim_table(sim: dict[str, Any]) -> str:
    """The simulation report's verdict and maxima (``show --sim``)."""
    o, t = sim["options"], sim["transfer"]

    def mm(v: Any) -> str:
        return "-" if v is None else f"{1000 * v:.2f} mm"

    rows = []
    for r in sim["runs"]:
        rows.append((r["label"], "yes" if r["fell"] else "no", f"{r['tilt_max']:.2f} deg",
                     mm(r["slip_max"]), f"{1000 * r['edge_time']:.1f} ms",
                     f"{mm(r['cop_error_max'])} / {mm(r['cop_error_rms'])}",
                     mm(r.get("cop_error_single_max")),
                     f"{1000 * r.get('touch_time', 0.0):.0f} ms",
                     f"{r['friction_used']:.3f}"))
    return (f"<h2>Simulation (MuJoCo {html.escape(str(sim.get('mujoco_version', '')))}, "
            f"{html.escape(o['controller'])}, Kp {o['kp']:g}, Kd {o['kd']:g}, dt "
            f"{1000 * o['dt']:g} ms)</h2><p>model transfer: torque relative error "
            f"{t['torque_relative']:.2g}, ZMP {t['zmp_relative']:.2g}; "
            f"{'ok' if sim['ok'] else 'fell or rocked onto an edge'}.</p>"
            + _table(rows, ("motion", "fell", "tilt max", "slip max", "on an edge",
                            "CoP - ZMP max / rms", "on the support alone",
                            "other sole touching", "friction used")))


def report_html(data: ShowData) -> str:
    """The report as one HTML string (needs ``data.figures``)."""
    doc = data.doc
    title = f"motionspec {doc['kind']}: {doc.get('task', {}).get('name', '')}"
    view, info = static_html(data)
    what = ("the URDF's visual geometry" if info["geometry"] == "urdf" else
            "capsules and boxes fitted to each link (the URDF has no visuals)")
    imgs = []
    for name, fig in data.figures.items():
        b64 = base64.b64encode(png_bytes(fig, dpi=80)).decode("ascii")
        imgs.append(f'<h3>{html.escape(name)}</h3><img alt="{html.escape(name)}" '
                    f'src="data:image/png;base64,{b64}">')
    ghosts = (" Faint grey: sampled motions of the box (the moving frame's path, the body "
              "at the contact instant)." if data.envelope is not None else "")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{_STYLE}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{html.escape(str(data.path.name))}: robot {html.escape(doc['robot'].get('name', ''))},
support {html.escape(doc['robot']['support_frame'])}, {len(data.motion.joints)} planned joints,
T = {data.motion.duration:.4f} s, certified: {html.escape(str(doc.get('certified')))}.</p>
<h2>The motion</h2>
<iframe id="scene" title="3D view" width="800" height="560" srcdoc="{html.escape(view)}">
</iframe>
<p>meshcat: {html.escape(what)}, {info['frames']} frames at {info['fps']} per second of
motion (real timing, looping); t = <span id="time">0</span> s. Grey: the floor (the support
sole's plane). Blue: the support sole (the ZMP bounds), red line: the ZMP, red ball and
axes: the task's target at the contact instant.{html.escape(ghosts)} Drag to turn, scroll
to zoom; "Open Controls" pauses and scrubs the animation.</p>
<script>{_SCRIPT}</script>
{_tables(doc)}
{_sim_table(data.sim) if data.sim is not None else ""}
<h2>Figures</h2>
{''.join(imgs)}
</body></html>
"""
