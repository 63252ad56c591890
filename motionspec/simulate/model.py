"""The MuJoCo model of a result's robot, built in memory from its URDF and robot file.

What is built (:func:`build_model`):

- the URDF, parsed by MuJoCo's own URDF reader with ``fusestatic=false`` (every link stays a
  body, so every frame the planner names is there), ``balanceinertia=false`` and
  ``inertiafromgeom=false`` (the URDF's masses and full inertias, nothing re-derived); its
  ``<visual>`` and ``<collision>`` elements are dropped before parsing, so a URDF with meshes
  (the G1) reads no file;
- every joint the result does not plan deleted and its body turned to the joint's locked
  angle (rigid, as ``pinocchio.buildReducedModel`` welds it for the planner);
- a free joint on the root link, a floor plane at z = 0, and a box under every sole frame of
  the robot file whose bottom face is the sole rectangle (MuJoCo's box-plane collision gives
  one contact per corner); the boxes are massless and the only geometry that collides, and
  only with the floor;
- stiff contact (``solref 0.005 1``, ``solimp 0.95 0.99 0.001``: a sole sinks a tenth of a
  millimetre rather than two), elliptic friction cones, ``implicitfast`` integration, and,
  for a PD controller, one position actuator per planned joint (its damping integrated
  implicitly, which an explicit PD on the light ankle links would not survive at these
  gains).

:func:`check_transfer` is the model transfer test every ``simulate`` runs: MuJoCo's inverse
dynamics with the support sole held still must give the planner's torques and ZMP.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from motionspec.errors import SpecError
from motionspec.spec.model import FootSpec, FrameSpec

SOLE_THICKNESS = 0.01  # m: the box under each sole; only its bottom face touches the floor
SOLREF = (0.005, 1.0)
SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
FLOOR_SIZE = 5.0  # m, half side of the floor plane (drawn only; a plane is infinite)
# contype / conaffinity bits: soles collide with the floor only, never with each other.
_SOLE_BITS, _FLOOR_BITS = 2, 1


@dataclass(frozen=True)
class ModelOptions:
    """What the physics needs beyond the robot: friction, time step and the PD gains."""

    friction: float = 1.0
    dt: float = 0.00025
    kp: float = 0.0  # N m/rad of the position actuators (0 with kd 0: no actuators)
    kd: float = 0.0  # N m s/rad


@dataclass(frozen=True, eq=False)
class SimModel:
    """A compiled MuJoCo model and the indices the simulation reads.

    ``joints`` are the planned joints in the result's order; ``qpos``, ``dofs`` and
    ``actuators`` index them in MuJoCo's vectors (``actuators`` empty without PD).
    ``soles`` maps each foot's sole frame to ``(site id, box geom id)``; ``frames`` maps the
    other frames simulate reads (the task's equality frames) to site ids.
    """

    model: mujoco.MjModel
    joints: tuple[str, ...]
    qpos: np.ndarray
    dofs: np.ndarray
    actuators: np.ndarray
    support: FootSpec
    feet: tuple[FootSpec, ...]
    soles: dict[str, tuple[int, int]]
    frames: dict[str, int]
    floor: int
    root: int
    mass: float

    @property
    def support_site(self) -> int:
        return self.soles[self.support.frame][0]

    @property
    def support_geom(self) -> int:
        return self.soles[self.support.frame][1]


def _rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF's fixed-axis roll, pitch, yaw: ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _quat(rot: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(rot, dtype=float).ravel())
    return out


def _rot(quat: Sequence[float]) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def urdf_without_geometry(urdf: Path) -> str:
    """The URDF's text without visual and collision elements, with MuJoCo compiler options.

    Meshes are never loaded (only the sole boxes collide); the compiler options keep every
    link a body and the URDF's inertias exactly as written.
    """
    root = ET.parse(urdf).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for element in root.findall("mujoco"):
        root.remove(element)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", fusestatic="false", balanceinertia="false",
                  inertiafromgeom="false", discardvisual="true", strippath="true")
    return ET.tostring(root, encoding="unicode")


def _lock(spec: mujoco.MjSpec, joint: mujoco.MjsJoint, angle: float) -> None:
    """Delete ``joint``, turning (or sliding) its body to ``angle`` about the joint's axis."""
    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float)
    axis /= np.linalg.norm(axis)
    rot_b, pos_b = _rot(body.quat), np.asarray(body.pos, dtype=float)
    if joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        body.pos = pos_b + rot_b @ (axis * angle)
    else:
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, angle)
        # About an axis through the joint's anchor p (body frame): x -> p + R (x - p).
        anchor = np.asarray(joint.pos, dtype=float)
        body.pos = pos_b + rot_b @ (anchor - _rot(turn) @ anchor)
        body.quat = _rot_quat_mul(np.asarray(body.quat, dtype=float), turn)
    spec.delete(joint)


def _rot_quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _placement(spec: mujoco.MjSpec, name: str, extra: dict[str, FrameSpec],
               where: str) -> tuple[mujoco.MjsBody, np.ndarray, np.ndarray]:
    """Body, position and rotation (in the body) of a URDF link or an added frame."""
    if name in extra:
        frame = extra[name]
        body = spec.body(frame.parent)
        if body is None:
            raise SpecError(where, f"frame {name!r}: parent {frame.parent!r} is not a link "
                            "of the URDF", "regenerate the result")
        return body, np.asarray(frame.xyz, dtype=float), _rpy_matrix(frame.rpy)
    body = spec.body(name)
    if body is None:
        raise SpecError(where, f"frame {name!r} is neither a link of the URDF nor an added "
                        "frame", "name a URDF link or a frame of the robot file")
    return body, np.zeros(3), np.eye(3)


def build_model(urdf: Path, joints: Sequence[str], locked: dict[str, float],
                extra_frames: Sequence[FrameSpec], support: FootSpec,
                feet: Sequence[FootSpec], frames: Sequence[str], options: ModelOptions,
                where: str = "simulate") -> SimModel:
    """Build and compile the MuJoCo model (nothing written to disk); see the module text.

    ``joints`` are the planned joints; every other movable joint is locked at ``locked``'s
    angle (0 when absent). ``frames`` are extra frames to mark with sites.
    """
    spec = mujoco.MjSpec.from_string(urdf_without_geometry(urdf))
    names = {j.name for j in spec.joints}
    missing = [j for j in joints if j not in names]
    if missing:
        raise SpecError(where, f"trajectory.joints: {missing[0]!r} is not a joint of "
                        f"{urdf.name}", "simulate a result of this robot")
    for joint in list(spec.joints):
        if joint.name not in joints:
            _lock(spec, joint, float(locked.get(joint.name, 0.0)))
    for joint in spec.joints:
        # The planner's dynamics have no joint friction, damping, armature or limits.
        for attr in ("damping", "frictionloss", "armature", "stiffness"):
            value = getattr(joint, attr)
            setattr(joint, attr, np.zeros_like(value) if np.ndim(value) else 0.0)
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    root = spec.worldbody.first_body()
    root.add_freejoint(name="motionspec_base")

    opt = spec.option
    opt.timestep = options.dt
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    opt.gravity = [0.0, 0.0, -9.81]

    floor = spec.worldbody.add_geom(name="motionspec_floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                    size=[FLOOR_SIZE, FLOOR_SIZE, 0.1])
    floor.friction = [options.friction, 0.0, 0.0]
    floor.contype, floor.conaffinity = _FLOOR_BITS, _SOLE_BITS
    floor.solref, floor.solimp = list(SOLREF), list(SOLIMP)

    extra = {f.name: f for f in extra_frames}
    sole_names: dict[str, tuple[str, str]] = {}
    for foot in feet:
        body, pos, rot = _placement(spec, foot.frame, extra, where)
        site = body.add_site(name=f"motionspec_sole_{foot.frame}", pos=pos, quat=_quat(rot))
        (x0, x1), (y0, y1) = foot.x, foot.y
        # The bottom face is the sole rectangle at z = 0; the box rises into the foot.
        centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, SOLE_THICKNESS / 2])
        box = body.add_geom(name=f"motionspec_box_{foot.frame}", type=mujoco.mjtGeom.mjGEOM_BOX,
                            size=[(x1 - x0) / 2, (y1 - y0) / 2, SOLE_THICKNESS / 2],
                            pos=pos + rot @ centre, quat=_quat(rot))
        box.mass = 0.0  # inertiafromgeom=false: geoms add no mass; said twice for clarity
        box.friction = [options.friction, 0.0, 0.0]
        box.contype, box.conaffinity = _SOLE_BITS, _FLOOR_BITS
        box.solref, box.solimp = list(SOLREF), list(SOLIMP)
        box.condim = 3
        sole_names[foot.frame] = (site.name, box.name)
    frame_names: dict[str, str] = {}
    for name in frames:
        if name in frame_names:
            continue
        body, pos, rot = _placement(spec, name, extra, where)
        frame_names[name] = body.add_site(name=f"motionspec_frame_{name}", pos=pos,
                                          quat=_quat(rot)).name
    if options.kp > 0 or options.kd > 0:
        for name in joints:
            act = spec.add_actuator(name=f"motionspec_pd_{name}", target=name,
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=options.kp, kv=options.kd)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SpecError(where, f"MuJoCo cannot compile the robot: {' '.join(str(exc).split())}",
                        "give every moving link of the URDF a mass and an inertia") from None

    def jid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def sid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)

    def gid(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

    ids = [jid(j) for j in joints]
    actuators = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR,
                                            f"motionspec_pd_{j}") for j in joints]
                         if model.nu else [], dtype=int)
    return SimModel(
        model=model, joints=tuple(joints),
        qpos=np.array([model.jnt_qposadr[i] for i in ids], dtype=int),
        dofs=np.array([model.jnt_dofadr[i] for i in ids], dtype=int),
        actuators=actuators, support=support, feet=tuple(feet),
        soles={f: (sid(s), gid(g)) for f, (s, g) in sole_names.items()},
        frames={f: sid(s) for f, s in frame_names.items()},
        floor=gid("motionspec_floor"),
        root=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, root.name),
        mass=float(model.body_mass.sum()),
    )


def standing_qpos(sim: SimModel, q: np.ndarray, data: mujoco.MjData | None = None) -> np.ndarray:
    """``qpos`` with the planned joints at ``q`` and the base placed so that the support
    sole frame is the world frame (flat on the floor plane, origin at z = 0)."""
    m = sim.model
    d = data if data is not None else mujoco.MjData(m)
    qpos = np.zeros(m.nq)
    qpos[3] = 1.0
    qpos[sim.qpos] = q
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    rot = d.site_xmat[sim.support_site].reshape(3, 3)
    pos = d.site_xpos[sim.support_site]
    # The base was at the identity, so the sole's pose is base -> sole; invert it.
    qpos[:3] = -rot.T @ pos
    qpos[3:7] = _quat(rot.T)
    return qpos


@dataclass(frozen=True)
class SoleState:
    """Base velocity and acceleration that hold the support sole still, with the
    support sole's Jacobian (6 x nv: linear then angular, world axes) at that state."""

    qvel: np.ndarray
    qacc: np.ndarray
    jacobian: np.ndarray


def hold_sole_still(sim: SimModel, d: mujoco.MjData, qpos: np.ndarray, qd: np.ndarray,
                    qdd: np.ndarray) -> SoleState:
    """The free joint's velocity and acceleration for which the support sole neither moves
    nor accelerates while the planned joints move at ``qd``, ``qdd``."""
    m = sim.model
    site, body = sim.support_site, int(m.site_bodyid[sim.support_site])
    d.qpos[:] = qpos
    d.qvel[:] = 0.0
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    jac = np.zeros((6, m.nv))
    mujoco.mj_jacSite(m, d, jac[:3], jac[3:], site)
    base = np.arange(6)
    qvel = np.zeros(m.nv)
    qvel[sim.dofs] = qd
    qvel[base] = -np.linalg.solve(jac[:, base], jac[:, sim.dofs] @ qd)
    d.qvel[:] = qvel
    mujoco.mj_comVel(m, d)
    jdot = np.zeros((6, m.nv))
    mujoco.mj_jacDot(m, d, jdot[:3], jdot[3:], d.site_xpos[site], body)
    qacc = np.zeros(m.nv)
    qacc[sim.dofs] = qdd
    qacc[base] = -np.linalg.solve(jac[:, base], jac[:, sim.dofs] @ qdd + jdot @ qvel)
    return SoleState(qvel, qacc, jac)


@dataclass(frozen=True)
class Transfer:
    """The model transfer check: MuJoCo's inverse dynamics against the plan's."""

    instants: int
    torque_error: float  # N m, largest |difference|
    torque_relative: float  # that over the largest planned |torque|
    zmp_error: float  # m
    zmp_relative: float  # that over max(largest planned |zmp|, 1 mm)
    wrench_relative: float
    mass: float  # kg, MuJoCo's total
    tolerance: float

    @property
    def ok(self) -> bool:
        return max(self.torque_relative, self.zmp_relative, self.wrench_relative) <= \
            self.tolerance


def inverse_on_sole(sim: SimModel, d: mujoco.MjData, q: np.ndarray, qd: np.ndarray,
                    qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint torques and the ground wrench ``[f; n]`` at the support sole (sole axes) that
    MuJoCo's ``mj_inverse`` needs for the planned joints' ``(q, qd, qdd)`` on a still sole."""
    m = sim.model
    qpos = standing_qpos(sim, q, d)
    state = hold_sole_still(sim, d, qpos, qd, qdd)
    d.qpos[:], d.qvel[:], d.qacc[:] = qpos, state.qvel, state.qacc
    saved = m.opt.disableflags
    m.opt.disableflags = saved | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT
    try:
        mujoco.mj_inverse(m, d)
    finally:
        m.opt.disableflags = saved
    force = d.qfrc_inverse.copy()
    jac = state.jacobian
    # M qacc + c = [0; tau] + J_sole^T w: the base rows give the wrench w, then the torques.
    wrench = np.linalg.solve(jac[:, :6].T, force[:6])
    tau = force[sim.dofs] - jac[:, sim.dofs].T @ wrench
    rot = d.site_xmat[sim.support_site].reshape(3, 3)
    return tau, np.concatenate([rot.T @ wrench[:3], rot.T @ wrench[3:]])


def check_transfer(sim: SimModel, motion, instants: int = 11,
                   tolerance: float = 1e-9) -> Transfer:
    """Compare MuJoCo's inverse dynamics with the motion's at ``instants`` instants."""
    d = mujoco.MjData(sim.model)
    s = np.linspace(0.0, 1.0, instants)
    q, qd, qdd = motion.state(s)
    tau_p, wrench_p, zmp_p = motion.dynamics_at(s)
    tau_err = zmp_err = 0.0
    wrench_rel = 0.0
    for k in range(instants):
        tau, wrench = inverse_on_sole(sim, d, q[:, k], qd[:, k], qdd[:, k])
        zmp = np.array([-wrench[4] / wrench[2], wrench[3] / wrench[2]])
        tau_err = max(tau_err, float(np.max(np.abs(tau - tau_p[:, k]))))
        zmp_err = max(zmp_err, float(np.max(np.abs(zmp - zmp_p[:, k]))))
        wrench_rel = max(wrench_rel, float(np.max(np.abs(wrench - wrench_p[:, k]))
                                           / max(np.max(np.abs(wrench_p[:, k])), 1e-9)))
    tau_scale = max(float(np.max(np.abs(tau_p))), 1e-9)
    zmp_scale = max(float(np.max(np.abs(zmp_p))), 1e-3)
    return Transfer(instants, tau_err, tau_err / tau_scale, zmp_err, zmp_err / zmp_scale,
                    wrench_rel, sim.mass, tolerance)
