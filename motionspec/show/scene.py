"""The report's 3D view: the robot in meshcat, playing the motion at its real timing.

The robot is drawn by pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` from the
URDF's visual geometry (meshes, ``package://`` paths resolved through the folders above
the URDF, which is where an installed distribution such as example-robot-data keeps its
packages; primitives as the URDF gives them). A URDF without visuals (the bundled HOAP-3)
gets capsules fitted to each link from its child-joint offsets and, for a link without
child joints (feet, hands, head), a box of the link's own inertia. Around it: the support
sole polygon, the ZMP trace, the task's target frame (the ball at the contact instant) and,
for a box, faint ghosts of sampled motions (the moving frame's path and the body origins at
the contact instant).

The scene is recorded without a server: :class:`Recorder` stands in for meshcat's ZMQ
window and keeps the scene tree exactly as ``meshcat.servers.zmqserver`` does, so that
``Visualizer.static_html()`` is meshcat's own self-contained page (its viewer's JavaScript
inline, every command embedded). ``motionspec show --live`` sends the same commands to
meshcat's server on the loopback interface instead (:func:`serve`,
:mod:`motionspec.show.live`).
"""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path
from typing import Any

import coal
import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin
import umsgpack
from meshcat.animation import Animation
from meshcat.servers import zmqserver
from meshcat.servers.tree import SceneTree, find_node, walk
from pinocchio.visualize import MeshcatVisualizer

from motionspec.result import extra_frames_of, urdf_of
from motionspec.robot.frames import add_fixed_frames
from motionspec.show.figures import GHOSTS, ShowData

FPS = 60  # animation frames per second of motion time (the motion plays at its real speed)
ROBOT = "robot"  # meshcat path of the robot's root node
FLOOR = 2.0  # m, side of the floor drawn at the support sole's plane
# The only URLs in meshcat's viewer script, neither of them fetched by the static page: the
# XHTML namespace (a name passed to document.createElementNS) and the default address of
# Viewer.connect(), the live server's websocket on the page's own host, which only a page
# served by meshcat's server calls.
INERT_URLS = ("http://www.w3.org/1999/xhtml", "ws://${location.host}`")


class Recorder:
    """A meshcat window that records the scene tree instead of talking to a server.

    :meth:`send` applies a command to the tree as the server's ``handle_zmq`` does, and
    :meth:`get_scene` packs it into the server's static page (its ``get_scene`` reply).
    """

    def __init__(self) -> None:
        self.tree = SceneTree()

    def send(self, command: Any) -> None:
        """Apply one meshcat command (set_object, set_transform, ...) to the tree."""
        data = command.lower()
        packed = umsgpack.packb(data)
        path = [p for p in data["path"].split("/") if p]
        kind = data["type"]
        if kind == "set_object":
            node = find_node(self.tree, path)
            node.object, node.properties = packed, []
        elif kind == "set_transform":
            find_node(self.tree, path).transform = packed
        elif kind == "set_property":
            find_node(self.tree, path).properties.append(packed)
        elif kind == "set_animation":
            find_node(self.tree, path).animation = packed
        elif kind == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                if path[-1] in parent:
                    del parent[path[-1]]
            else:
                self.tree = SceneTree()

    def get_scene(self) -> str:
        """The static HTML of the tree, built as meshcat's server builds it."""
        commands = ""
        for node in walk(self.tree):
            for blob in (node.object, *node.properties, node.transform, node.animation):
                if blob is not None:
                    commands += zmqserver.create_command(blob)
        script = (Path(zmqserver.VIEWER_ROOT) / "main.min.js").read_text(encoding="utf-8")
        return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>MeshCat</title></head><body>
<div id="meshcat-pane"></div>
<script>{script}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
{commands}
</script>
<style>body {{margin: 0;}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden;}}
</style>
</body></html>
"""


def _package_dirs(urdf: Path) -> list[str]:
    # package://NAME/... resolves to DIR/NAME/...: an installed distribution's URDF sits
    # below the folder that holds NAME (cmeel.prefix/share/example-robot-data/robots/...).
    return [str(p) for p in urdf.resolve().parents]


def _capsule(name: str, joint: int, start: np.ndarray, end: np.ndarray,
             radius: float) -> pin.GeometryObject:
    """A capsule from ``start`` to ``end`` in the frame of ``joint``."""
    axis = end - start
    length = float(np.linalg.norm(axis))
    z = axis / length
    # Any rotation taking the capsule's z axis onto the segment.
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    rot = np.column_stack([x, np.cross(z, x), z])
    placement = pin.SE3(rot, (start + end) / 2.0)
    obj = pin.GeometryObject(name, joint, placement, coal.Capsule(radius, length))
    obj.meshColor = np.array([0.55, 0.6, 0.68, 1.0])
    return obj


def _inertia_box(name: str, joint: int, inertia: pin.Inertia) -> pin.GeometryObject | None:
    """The uniform box with the link's mass and rotational inertia (principal axes)."""
    if inertia.mass <= 1e-6:
        return None
    moments, axes = np.linalg.eigh(inertia.inertia)
    total = moments.sum()
    # For a box of sides a, b, c: I_a = m (b^2 + c^2) / 12, hence a^2 = 6 (I_b + I_c - I_a) / m.
    sides = np.sqrt(np.maximum(6.0 * (total - 2.0 * moments) / inertia.mass, 1e-6))
    if np.linalg.det(axes) < 0:
        axes[:, 0] = -axes[:, 0]
    obj = pin.GeometryObject(name, joint, pin.SE3(axes, inertia.lever),
                             coal.Box(*np.maximum(sides, 0.01)))
    obj.meshColor = np.array([0.45, 0.5, 0.6, 1.0])
    return obj


def fitted_geometry(model: pin.Model) -> pin.GeometryModel:
    """Capsules along each link's child-joint offsets, boxes of inertia for end links.

    The radius grows with the link's mass as a solid of water density would, within 8 mm
    and 5 cm: the figure reads as a body without hiding the joint layout.
    """
    geom = pin.GeometryModel()
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(j)
    for j in range(model.njoints):
        mass = model.inertias[j].mass
        offsets = [model.jointPlacements[c].translation for c in children[j]]
        offsets = [p for p in offsets if np.linalg.norm(p) > 5e-3]
        for k, p in enumerate(offsets):
            length = float(np.linalg.norm(p))
            share = mass / max(len(offsets), 1)
            radius = min(0.03, max(0.008, math.sqrt(share / (1000.0 * math.pi * length))))
            geom.addGeometryObject(_capsule(f"{model.names[j]}_capsule_{k}", j,
                                            np.zeros(3), np.asarray(p), radius))
        if not offsets and j > 0:
            box = _inertia_box(f"{model.names[j]}_box", j, model.inertias[j])
            if box is not None:
                geom.addGeometryObject(box)
    return geom


def robot_model(urdf: Path, frames: Any = ()) -> tuple[pin.Model, pin.GeometryModel, bool]:
    """The URDF's full fixed-base model (with the robot file's ``frames``, as a result's
    ``extra_frames_of``), its visual geometry, and whether that geometry is the URDF's own
    (False: fitted primitives)."""
    model = pin.buildModelFromUrdf(str(urdf))
    add_fixed_frames(model, frames)
    visual = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL,
                                   package_dirs=_package_dirs(urdf))
    if visual.ngeoms > 0:
        return model, visual, True
    return model, fitted_geometry(model), False


def _configurations(model: pin.Model, data: ShowData, s: np.ndarray,
                    motion: Any = None) -> np.ndarray:
    """Full-model configurations (nq, len(s)): planned joints from the motion, the others at
    the result's locked values, else neutral."""
    motion = motion or data.motion
    q = np.tile(pin.neutral(model)[:, None], (1, len(s)))
    for name, value in data.doc["robot"]["locked"].items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    planned, _, _ = motion.state(s)
    for k, name in enumerate(motion.joints):
        q[model.joints[model.getJointId(name)].idx_q] = planned[k]
    return q


def _to_sole(model: pin.Model, pdata: pin.Data, q: np.ndarray, sole: int) -> np.ndarray:
    """The transform that puts the support sole at the world origin (z-up, as the planner)."""
    pin.framesForwardKinematics(model, pdata, q)
    return pdata.oMf[sole].inverse().homogeneous


def _contact(data: ShowData) -> float | None:
    """Normalised instant of the equality that places the moving frame at a target."""
    doc = data.doc
    targets = doc.get("task", {}).get("targets", {})
    for eq in doc.get("task", {}).get("spec", {}).get("equalities", []) or []:
        value = eq.get("value") if isinstance(eq, dict) else None
        if isinstance(value, dict) and any(v in targets for v in value.values()):
            return float(eq.get("at", 0.5))
    return None


def _line(points: np.ndarray, color: int, opacity: float = 1.0,
          segments: bool = False) -> g.Object:
    material = g.LineBasicMaterial(color=color, linewidth=2, transparent=opacity < 1.0,
                                   opacity=opacity)
    geometry = g.PointsGeometry(np.asarray(points, dtype=np.float32).T)
    return (g.LineSegments if segments else g.Line)(geometry, material)


def _surroundings(vis: meshcat.Visualizer, data: ShowData) -> None:
    """Support sole, ZMP trace, target frame and ball, and a box's ghosts."""
    z = data.doc["limits"]["zmp"]
    (x0, x1), (y0, y1) = z["x"], z["y"]
    sole = vis["task/support_sole"]
    sole.set_object(g.Box([x1 - x0, y1 - y0, 0.002]),
                    g.MeshLambertMaterial(color=0x3C78DC, opacity=0.45, transparent=True))
    sole.set_transform(tf.translation_matrix([(x0 + x1) / 2, (y0 + y1) / 2, -0.001]))
    # The floor: the support sole's plane (z = 0), drawn just below the sole's plate.
    vis["task/floor"].set_object(g.Box([FLOOR, FLOOR, 0.002]),
                                 g.MeshLambertMaterial(color=0x9A9A9A, opacity=0.5,
                                                       transparent=True))
    vis["task/floor"].set_transform(tf.translation_matrix([0.0, 0.0, -0.003]))
    zmp = data.curves.zmp
    trace = np.vstack([zmp, np.full(zmp.shape[1], 0.002)])
    vis["task/zmp"].set_object(_line(trace, 0xD62728))
    at = _contact(data)
    if data.moving_frame is not None and at is not None:
        fun = data.motion.dynamics.frame(data.moving_frame)
        q, qd, _ = data.motion.state(np.array([at]))
        p, _, rot, _ = fun(q[:, 0], qd[:, 0])
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = np.asarray(rot), np.asarray(p).ravel()
        vis["task/target_frame"].set_object(g.triad(0.05))
        vis["task/target_frame"].set_transform(pose)
        radius = 0.02
        vis["task/ball"].set_object(g.Sphere(radius),
                                    g.MeshLambertMaterial(color=0xE63C3C, opacity=0.8,
                                                          transparent=True))
        vis["task/ball"].set_transform(tf.translation_matrix(
            np.asarray(p).ravel() + np.array([radius, 0.0, radius * 0.5])))


def _ghosts(vis: meshcat.Visualizer, data: ShowData, model: pin.Model, sole: int) -> None:
    """Faint copies of sampled box motions: the moving frame's path and the body origins
    (joint to parent joint) at the contact instant."""
    env = data.envelope
    if env is None or not env.ghosts:
        return
    pdata = model.createData()
    at = _contact(data) or 0.5
    s = np.linspace(0.0, 1.0, 60)
    for k, (duration, ctrl) in enumerate(env.ghosts[:GHOSTS]):
        motion = data.motion.with_trajectory(duration, ctrl)
        if data.moving_frame is not None:
            q, qd, _ = motion.state(s)
            fun = motion.dynamics.frame(data.moving_frame).map(len(s))
            path = np.asarray(fun(q, qd)[0])
            vis[f"ghosts/path_{k}"].set_object(_line(path, 0x7F7F7F, 0.35))
        q_full = _configurations(model, data, np.array([at]), motion)[:, 0]
        world = _to_sole(model, pdata, q_full, sole)
        pin.forwardKinematics(model, pdata, q_full)
        ends = []
        for j in range(2, model.njoints):
            for i in (model.parents[j], j):
                ends.append(world[:3, :3] @ pdata.oMi[i].translation + world[:3, 3])
        vis[f"ghosts/body_{k}"].set_object(_line(np.array(ends).T, 0x7F7F7F, 0.3, True))


def build(vis: meshcat.Visualizer, data: ShowData, fps: int = FPS) -> dict[str, Any]:
    """Draw the result's scene into ``vis`` and set the motion as its animation; returns
    what was drawn (for the report's caption and the tests)."""
    model, geometry, own = robot_model(urdf_of(data.doc, data.path), extra_frames_of(data.doc))
    viz = MeshcatVisualizer(model, None, geometry)  # visuals only: one copy of each mesh
    viz.initViewer(viewer=vis)
    viz.loadViewerModel(rootNodeName=ROBOT)
    sole = model.getFrameId(data.doc["robot"]["support_frame"])
    pdata = model.createData()
    T = data.motion.duration
    frames = max(2, math.ceil(T * fps) + 1)
    s = np.minimum(np.arange(frames) / (fps * T), 1.0)
    qs = _configurations(model, data, s)
    anim = Animation(default_framerate=fps)
    for i in range(frames):
        with anim.at_frame(vis, i) as frame:
            viz.viewer = frame
            viz.display(qs[:, i])
            frame[ROBOT].set_transform(_to_sole(model, pdata, qs[:, i], sole))
    viz.viewer = vis
    viz.display(qs[:, 0])
    vis[ROBOT].set_transform(_to_sole(model, pdata, qs[:, 0], sole))
    _surroundings(vis, data)
    _ghosts(vis, data, model, sole)
    # A camera in front and to the left (the "rotated" node is y-up: local (a, b, c) is
    # world (a, -c, b)), at a distance that fits the robot's height.
    height = max(0.3, _height(model, qs[:, 0], sole))
    vis["/Cameras/default"].set_transform(tf.translation_matrix([0.0, 0.0, height / 2]))
    vis["/Cameras/default/rotated/<object>"].set_property(
        "position", [1.1 * height, 1.0 * height, -0.9 * height])
    vis["/Grid"].set_property("visible", True)
    vis.set_animation(anim, play=True, repetitions=100000)
    return {"geometry": "urdf" if own else "fitted", "objects": geometry.ngeoms,
            "frames": frames, "fps": fps, "duration": T}


def _height(model: pin.Model, q: np.ndarray, sole: int) -> float:
    pdata = model.createData()
    world = _to_sole(model, pdata, q, sole)
    pin.forwardKinematics(model, pdata, q)
    return max(float((world[:3, :3] @ m.translation + world[:3, 3])[2]) for m in pdata.oMi)


def static_html(data: ShowData) -> tuple[str, dict[str, Any]]:
    """meshcat's self-contained page of the scene (no network: every asset inline)."""
    vis = meshcat.Visualizer(window=Recorder())
    info = build(vis, data)
    return vis.static_html(), info


def serve(data: ShowData, zmq_url: str) -> meshcat.Visualizer:
    """The same scene sent to the meshcat server at ``zmq_url`` (:mod:`motionspec.show.live`)."""
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; the caller says it
        vis = meshcat.Visualizer(zmq_url=zmq_url)
    build(vis, data)
    return vis
