"""One self-contained HTML report of a result: figures, tables and a 3D player of the motion.

Nothing is fetched when the page is opened: the figures are base64 PNG (matplotlib's SVG
names the W3C namespaces by URL), the style and the player's JavaScript are inline, and
the robot's world positions (support sole frame) are precomputed here and embedded as JSON.
"""

from __future__ import annotations

import base64
import html
import json
from typing import Any

import casadi as ca
import numpy as np

from motionspec.dynamics.rnea import forward_pass
from motionspec.show.figures import ShowData, png_bytes

FRAMES = 60


def _r(a: np.ndarray) -> list:
    return np.round(np.asarray(a, dtype=float), 4).tolist()


def animation_frames(data: ShowData, frames: int = FRAMES) -> dict[str, Any]:
    """World positions (m, support sole frame) of every body origin at ``frames`` instants,
    the segments to draw, both sole rectangles and the target point."""
    motion = data.motion
    tree = motion.dynamics.tree
    q_sym = ca.SX.sym("q", motion.dynamics.nq)
    links = forward_pass(tree, q_sym, None, None)
    # Link frames that hang off a body (torso, head, hands, soles): drawn from its origin.
    extra = [(name, b, pl) for name, (b, pl) in tree.frames.items()
             if not name.endswith("_joint") and np.linalg.norm(pl.p) > 1e-3]
    points = [link.world_p for link in links]
    points += [links[b].world_p + ca.mtimes(links[b].world_R, ca.SX(pl.p)) for _, b, pl in extra]
    fk = ca.Function("fk", [q_sym], [ca.horzcat(*points)])
    segments = [[e.parent, e.child] for e in tree.edges]
    segments += [[b, len(links) + k] for k, (_, b, _) in enumerate(extra)]
    s = np.linspace(0.0, 1.0, frames)
    q, qd, _ = motion.state(s)
    pos = [_r(np.asarray(fk(q[:, i])).T) for i in range(frames)]
    z = data.doc["limits"]["zmp"]
    (x0, x1), (y0, y1) = z["x"], z["y"]
    corners = np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], dtype=float)
    swing: list = []
    marker = None
    if data.moving_frame is not None:
        fun = motion.dynamics.frame(data.moving_frame)
        for i in range(frames):
            p, _, rot, _ = fun(q[:, i], qd[:, i])
            p, rot = np.asarray(p).ravel(), np.asarray(rot)
            swing.append(_r(p + corners @ rot.T))
        targets = data.doc.get("task", {}).get("targets", {})
        contact = next((eq for eq in data.doc["task"]["spec"].get("equalities", [])
                        if isinstance(eq.get("value"), dict)
                        and any(v in targets for v in eq["value"].values())), None)
        if contact is not None:
            at = float(contact.get("at", 0.5))
            qq, qqd, _ = motion.state(np.array([at]))
            p = np.asarray(fun(qq[:, 0], qqd[:, 0])[0]).ravel()
            radius = 0.02
            marker = {"center": _r(p + np.array([radius, 0.0, radius * 0.5])), "radius": radius,
                    "s": at}
    return {"t": _r(s * motion.duration), "positions": pos, "segments": segments,
            "support": _r(corners), "swing": swing, "marker": marker,
            "bodies": [b.name for b in tree.bodies] + [n for n, _, _ in extra]}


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
margin:1em 0}canvas{border:1px solid #999;background:#fbfbfb}
"""

_SCRIPT = r"""
(function () {
  var D = JSON.parse(document.getElementById('motion-data').textContent);
  var cv = document.getElementById('robot'), ctx = cv.getContext('2d');
  var slider = document.getElementById('slider'), btn = document.getElementById('play');
  var label = document.getElementById('frame'), tlabel = document.getElementById('time');
  var n = D.positions.length, frame = 0, playing = true, yaw = -0.9, pitch = 0.35;
  slider.max = n - 1;
  // Bounds of all points, for the camera target and scale.
  var lo = [1e9, 1e9, 1e9], hi = [-1e9, -1e9, -1e9];
  D.positions.forEach(function (f) {
    f.forEach(function (p) {
      for (var k = 0; k < 3; k++) { lo[k] = Math.min(lo[k], p[k]); hi[k] = Math.max(hi[k], p[k]); }
    });
  });
  var centre = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2];
  var size = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  var dist = 3.0 * size, focal = 1.3 * Math.min(cv.width, cv.height);

  // World (x forward, y left, z up) -> camera, then a perspective divide.
  function project(p) {
    var x = p[0] - centre[0], y = p[1] - centre[1], z = p[2] - centre[2];
    var cy = Math.cos(yaw), sy = Math.sin(yaw);
    var xr = cy * x - sy * y, yr = sy * x + cy * y;
    var cp = Math.cos(pitch), sp = Math.sin(pitch);
    var depth = dist + cp * xr + sp * z;
    var up = cp * z - sp * xr;
    var s = focal / depth;
    return [cv.width / 2 - s * yr, cv.height / 2 - s * up, s];
  }
  function line(a, b, width, color) {
    var pa = project(a), pb = project(b);
    ctx.strokeStyle = color; ctx.lineWidth = width; ctx.lineCap = 'round';
    ctx.beginPath(); ctx.moveTo(pa[0], pa[1]); ctx.lineTo(pb[0], pb[1]); ctx.stroke();
  }
  function polygon(pts, fill, stroke) {
    ctx.beginPath();
    pts.forEach(function (p, i) {
      var q = project(p);
      if (i === 0) { ctx.moveTo(q[0], q[1]); } else { ctx.lineTo(q[0], q[1]); }
    });
    ctx.closePath(); ctx.fillStyle = fill; ctx.fill();
    ctx.strokeStyle = stroke; ctx.lineWidth = 1.5; ctx.stroke();
  }
  function ground() {
    var g = 0.5 * size, step = g / 5;
    for (var v = -g; v <= g + 1e-9; v += step) {
      line([v, -g, 0], [v, g, 0], 1, '#e2e2e2');
      line([-g, v, 0], [g, v, 0], 1, '#e2e2e2');
    }
    line([0, 0, 0], [0.05, 0, 0], 2, '#d33');
    line([0, 0, 0], [0, 0.05, 0], 2, '#3a3');
  }
  function draw() {
    ctx.clearRect(0, 0, cv.width, cv.height);
    ground();
    polygon(D.support, 'rgba(60,120,220,0.35)', '#3c78dc');
    if (D.swing.length) { polygon(D.swing[frame], 'rgba(240,140,40,0.35)', '#f08c28'); }
    if (D.marker) {
      var c = project(D.marker.center);
      ctx.beginPath(); ctx.arc(c[0], c[1], Math.max(2, c[2] * D.marker.radius), 0, 2 * Math.PI);
      ctx.fillStyle = 'rgba(230,60,60,0.8)'; ctx.fill();
    }
    var P = D.positions[frame];
    D.segments.forEach(function (sg) { line(P[sg[0]], P[sg[1]], 6, '#444'); });
    P.forEach(function (p) {
      var q = project(p);
      ctx.beginPath(); ctx.arc(q[0], q[1], 3.5, 0, 2 * Math.PI);
      ctx.fillStyle = '#111'; ctx.fill();
    });
    slider.value = frame;
    label.textContent = String(frame);
    tlabel.textContent = D.t[frame].toFixed(3);
  }
  btn.addEventListener('click', function () {
    playing = !playing; btn.textContent = playing ? 'pause' : 'play';
  });
  slider.addEventListener('input', function () {
    frame = parseInt(slider.value, 10); playing = false; btn.textContent = 'play'; draw();
  });
  var dragging = null;
  cv.addEventListener('mousedown', function (e) { dragging = [e.clientX, e.clientY]; });
  window.addEventListener('mouseup', function () { dragging = null; });
  window.addEventListener('mousemove', function (e) {
    if (!dragging) { return; }
    yaw += 0.01 * (e.clientX - dragging[0]);
    pitch = Math.max(-1.4, Math.min(1.4, pitch + 0.01 * (e.clientY - dragging[1])));
    dragging = [e.clientX, e.clientY]; draw();
  });
  var period = 1000 * (D.t[n - 1] - D.t[0]) / Math.max(n - 1, 1);
  setInterval(function () {
    if (playing) { frame = (frame + 1) % n; draw(); }
  }, Math.max(16, Math.min(200, period)));
  draw();
})();
"""


def report_html(data: ShowData) -> str:
    """The report as one HTML string (needs ``data.figures``)."""
    doc = data.doc
    title = f"motionspec {doc['kind']}: {doc.get('task', {}).get('name', '')}"
    anim = animation_frames(data)
    payload = json.dumps(anim, separators=(",", ":")).replace("</", "<\\/")
    imgs = []
    for name, fig in data.figures.items():
        b64 = base64.b64encode(png_bytes(fig, dpi=80)).decode("ascii")
        imgs.append(f'<h3>{html.escape(name)}</h3><img alt="{html.escape(name)}" '
                    f'src="data:image/png;base64,{b64}">')
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{_STYLE}</style></head><body>
<h1>{html.escape(title)}</h1>
<p>{html.escape(str(data.path.name))}: robot {html.escape(doc['robot'].get('name', ''))},
support {html.escape(doc['robot']['support_frame'])}, {len(data.motion.joints)} planned joints,
T = {data.motion.duration:.4f} s, certified: {html.escape(str(doc.get('certified')))}.</p>
<h2>The motion</h2>
<canvas id="robot" width="640" height="480"></canvas>
<div><button id="play">pause</button>
<input id="slider" type="range" min="0" max="{FRAMES - 1}" value="0" style="width:400px">
frame <span id="frame">0</span> / {FRAMES - 1}, t = <span id="time">0</span> s
(drag the view to turn it)</div>
<script id="motion-data" type="application/json">{payload}</script>
<script>{_SCRIPT}</script>
{_tables(doc)}
<h2>Figures</h2>
{''.join(imgs)}
</body></html>
"""
