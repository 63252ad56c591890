"""Run a motion in MuJoCo: settle in q(0), play the plan under a controller, hold q(T).

The controllers (per planned joint, ``q_ref``, ``qd_ref``, ``tau_ref`` the plan's):

- ``feedforward`` (default): ``tau_ref + Kp (q_ref - q) + Kd (qd_ref - qd)``;
- ``torque``: ``tau_ref`` alone (open loop);
- ``position``: ``Kp (q_ref - q) + Kd (qd_ref - qd)`` alone.

The PD part is MuJoCo position actuators (``ctrl = q_ref``, damping integrated implicitly)
plus ``Kd qd_ref`` and the feed-forward torque as applied joint forces: the same law.

Every step measures the support sole (tilt, slip, yaw), its corner contacts (how many carry
load; the centre of pressure in the sole frame), the other soles' load and the base height;
:class:`Run` holds the maxima, the time spent on an edge, the centre of pressure against
the planned ZMP, the frame errors at the task's equality instants, the torque tracking and
a decimated time series for figures.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from motionspec.errors import SpecError
from motionspec.simulate.model import ModelOptions, SimModel, standing_qpos

CONTROLLERS = ("feedforward", "torque", "position")
# A corner carries load when its normal force exceeds this fraction of the robot's weight:
# MuJoCo's soft contact keeps a corner in the contact list at zero force for a step or two
# as it lifts, which is not support.
CORNER_LOAD = 1e-4
MAX_STEPS = 1_000_000  # 250 s at 0.25 ms (~300 MB of records): a typo, not a simulation
CHUNK = 4096  # steps of raw contact records kept before they are reduced


@dataclass(frozen=True)
class SimOptions:
    """How to simulate: controller and gains, friction, phases (s) and the time step (s).

    ``settle`` holds q(0) before the motion starts (t < 0); ``hold`` holds q(T) after it.
    The robot fell when the support sole tilts more than ``tilt_limit`` (deg) or the base
    drops by more than ``drop_limit`` of its standing height.
    """

    controller: str = "feedforward"
    kp: float = 100.0
    kd: float = 1.0
    friction: float = 1.0
    hold: float = 1.0
    settle: float = 0.2
    dt: float = 0.00025
    record_rate: float = 500.0
    tilt_limit: float = 15.0
    drop_limit: float = 0.3
    stop_on_fall: bool = True  # False: run to the end of the hold anyway (benchmarks)

    def __post_init__(self) -> None:
        def bad(flag: str, value: float, fix: str) -> SpecError:
            return SpecError(flag, f"{value:g} is out of range", fix)

        if self.controller not in CONTROLLERS:
            raise SpecError("--controller", f"{self.controller!r} is not a controller",
                            f"use one of {', '.join(CONTROLLERS)}")
        for flag, value in (("--kp", self.kp), ("--kd", self.kd)):
            if not (math.isfinite(value) and value >= 0):
                raise bad(flag, value, "give a finite gain >= 0")
        if not (math.isfinite(self.friction) and self.friction > 0):
            raise bad("--friction", self.friction, "give a friction coefficient > 0")
        if not (math.isfinite(self.dt) and 1e-5 <= self.dt <= 0.01):
            raise bad("--dt", self.dt, "give a time step between 0.01 ms and 10 ms")
        for flag, value in (("--hold", self.hold), ("--settle", self.settle)):
            if not (math.isfinite(value) and 0 <= value <= 100):
                raise bad(flag, value, "give a duration between 0 and 100 s")
        if self.controller == "position" and self.kp == 0 and self.kd == 0:
            raise SpecError("--controller", "position with --kp 0 --kd 0 applies no torque",
                            "give the PD gains")

    def model_options(self) -> ModelOptions:
        """The physics options; PD actuators only for the controllers that use them."""
        pd = self.controller != "torque"
        return ModelOptions(friction=self.friction, dt=self.dt,
                            kp=self.kp if pd else 0.0, kd=self.kd if pd else 0.0)


@dataclass(frozen=True)
class FrameError:
    """A frame the task places at an instant: planned and simulated position (world = the
    support sole frame where the robot was placed)."""

    name: str
    frame: str
    at: float  # normalised instant
    planned: tuple[float, float, float]
    simulated: tuple[float, float, float] | None  # None: the run ended (fell) before it

    @property
    def error(self) -> float | None:
        if self.simulated is None:
            return None
        return float(np.linalg.norm(np.subtract(self.simulated, self.planned)))


@dataclass(frozen=True)
class Run:
    """What one simulated motion did; times in s from the motion's start (settle < 0)."""

    duration: float
    fell: bool
    fell_at: float | None
    fell_why: str | None
    tilt_max: float  # deg
    slip_max: float  # m, support sole origin's horizontal travel from where it was placed
    yaw_max: float  # deg
    edge_time: float  # s with at most two support corners loaded: rocking on an edge
    edge_first: float | None
    corner_time: float  # s with a support corner unloaded (three may still hold the sole)
    cop_margin_min: float  # m, CoP to the sole rectangle's boundary (negative: outside)
    cop_error_max: float  # m, |CoP of all soles - planned ZMP| over [0, T]
    cop_error_rms: float
    cop_error_hold: float  # m, largest over the hold, against q(T)'s static ZMP
    # The plan's dynamics put the whole ground reaction on the support sole; these compare
    # the CoP with the ZMP where the simulated robot stood on it alone, and give the time,
    # first instant, force and CoP error where another sole touched during [0, T].
    cop_error_single_max: float | None
    cop_error_single_rms: float | None
    touch_time: float
    touch_first: float | None
    touch_force_max: float
    cop_error_touch_max: float | None
    friction_used: float  # max |f_t| / f_n of the support sole
    other_contact_time: float  # s with another sole carrying load
    other_force_max: float  # N
    torque_error_max: float  # N m, |applied - planned| over [0, T]
    torque_error_rms: float
    torque_error_joint: str
    torque_over_limit: float  # N m, largest applied |torque| beyond its limit (0: within)
    frames: tuple[FrameError, ...]
    # Planned lowest corner of each other sole above the floor (m) and its instant s: a
    # negative height is a sole the plan drives into the floor.
    clearance: dict[str, tuple[float, float]] = field(default_factory=dict)
    series: dict[str, list] = field(default_factory=dict, repr=False)

    @property
    def edge(self) -> bool:
        return self.edge_time > 0.0

    @property
    def ok(self) -> bool:
        return not self.fell and not self.edge


@dataclass(frozen=True)
class _Contacts:
    """The sole contacts of every step, up to ``cap`` per step, recorded raw in the loop
    (copies of MuJoCo's contact arrays: per-step numpy work would cost more than the
    physics) and reduced once afterwards (:meth:`reduce`)."""

    box: np.ndarray  # (n, cap) sole box geom id of each contact, -1: none
    pos: np.ndarray  # (n, cap, 3) world
    frame: np.ndarray  # (n, cap, 9) contact frames (normal first)
    force: np.ndarray  # (n, cap, 3) contact-frame force (normal, tangent, tangent)

    @staticmethod
    def empty(n: int, cap: int) -> _Contacts:
        return _Contacts(np.full((n, cap), -1, dtype=int), np.zeros((n, cap, 3)),
                         np.zeros((n, cap, 9)), np.zeros((n, cap, 3)))

    def record(self, k: int, d: mujoco.MjData, floor: int) -> None:
        nc = min(d.ncon, self.box.shape[1])
        if nc == 0:
            return
        con = d.contact
        adr = con.efc_address[:nc]
        geom = con.geom[:nc]
        # Soles touch only the floor: the other geom of the pair is the sole's box.
        self.box[k, :nc] = np.where(adr >= 0, geom[:, 0] + geom[:, 1] - floor, -1)
        self.pos[k, :nc] = con.pos[:nc]
        self.frame[k, :nc] = con.frame[:nc]
        # Elliptic cones: a contact's rows hold its force in the contact frame, normal first.
        self.force[k, :nc] = d.efc_force[np.maximum(adr, 0)[:, None] + _ROWS]

    def reduce(self, support: int, sole: np.ndarray, load: float) -> np.ndarray:
        """Per step: support corners loaded, support CoP (x, y, sole frame), support normal
        force, its friction ratio, the other soles' normal force, the CoP of all soles."""
        n = len(sole)
        box, pos, force = self.box[:n], self.pos[:n], self.force[:n]
        rot = sole[:, 3:].reshape(n, 3, 3)
        local = np.einsum("kcj,kji->kci", pos - sole[:, None, :3], rot)  # R^T (p - o)
        fn = np.where(box >= 0, force[:, :, 0], 0.0)
        sup = box == support
        other = (box >= 0) & ~sup
        fn_sup = np.where(sup, fn, 0.0).sum(axis=1)
        fn_other = np.where(other, fn, 0.0).sum(axis=1)
        fn_all = fn_sup + fn_other
        with np.errstate(invalid="ignore", divide="ignore"):
            cop = np.einsum("kc,kci->ki", np.where(sup, fn, 0.0), local[:, :, :2]) / \
                fn_sup[:, None]
            cop_all = np.einsum("kc,kci->ki", fn, local[:, :, :2]) / fn_all[:, None]
            world = np.einsum("kcji,kcj->kci", self.frame[:n].reshape(n, -1, 3, 3), force)
            total = np.where(sup[:, :, None], world, 0.0).sum(axis=1)
            ratio = np.hypot(total[:, 0], total[:, 1]) / total[:, 2]
        cop[fn_sup <= load] = np.nan
        cop_all[fn_all <= load] = np.nan
        ratio[fn_sup <= load] = 0.0
        corners = np.count_nonzero(sup & (fn > load), axis=1)
        return np.column_stack([corners, cop, fn_sup, ratio, fn_other, cop_all])


_ROWS = np.arange(3)


def planned_clearance(sim: SimModel, motion, samples: int = 401
                      ) -> dict[str, tuple[float, float]]:
    """The lowest planned corner height of every sole but the support's (support sole
    frame = the floor) and its normalised instant, from the plan's kinematics."""
    s = np.linspace(0.0, 1.0, samples)
    q, qd, _ = motion.state(s)
    out: dict[str, tuple[float, float]] = {}
    for foot in sim.feet:
        if foot.frame == sim.support.frame or foot.frame not in motion.dynamics.tree.frames:
            continue
        p, _, rot, _ = motion.dynamics.frame(foot.frame).map(samples)(q, qd)
        # The mapped rotation is 3 x (3 samples): the third row of sample k's R is
        # rot[2, 3k:3k+3]; a corner's height is p_z + R[2, 0] x + R[2, 1] y.
        p, row = np.asarray(p), np.asarray(rot)[2].reshape(samples, 3)
        low = np.full(samples, np.inf)
        for x in foot.x:
            for y in foot.y:
                low = np.minimum(low, p[2] + row[:, 0] * x + row[:, 1] * y)
        k = int(np.argmin(low))
        out[foot.frame] = (float(low[k]), float(s[k]))
    return out


def run(sim: SimModel, motion, options: SimOptions,
        equalities: Sequence[tuple[str, str, float]] = (),
        say: Callable[[str], None] | None = None) -> Run:
    """Simulate ``motion`` (a :class:`motionspec.motion.Motion`) on ``sim``.

    ``equalities`` are ``(name, frame, at)`` of the task's frame_position equalities; their
    frames must have sites in ``sim`` (or be soles). The maxima, edge time, CoP and torque
    errors are taken over t >= 0 (the motion and the hold); a fall counts from the settle on.
    """
    m, dt = sim.model, options.dt
    d = mujoco.MjData(m)
    T = motion.duration
    n_settle = round(options.settle / dt)
    n_motion = max(1, math.ceil(T / dt))
    n_hold = round(options.hold / dt)
    n = n_settle + n_motion + n_hold
    if n > MAX_STEPS:
        raise SpecError("simulate", f"{n} steps (settle + T + hold at dt {dt:g} s) is over "
                        f"{MAX_STEPS}", "shorten --hold or raise --dt")
    nj = len(sim.joints)
    # The reference of every step: q(0) while settling, the plan, then q(T) held.
    s_ref = np.concatenate([[0.0], np.arange(n_motion) * dt / T, [1.0]])
    q_r, qd_r, _ = motion.state(s_ref)
    tau_r, _, zmp_r = motion.dynamics_at(s_ref)
    row = np.concatenate([np.zeros(n_settle, dtype=int), 1 + np.arange(n_motion),
                          np.full(n_hold, n_motion + 1)])
    qd_r[:, [0, -1]] = 0.0  # held postures: no velocity
    use_pd = sim.actuators.size > 0
    use_ff = options.controller != "position"
    ff = (tau_r if use_ff else np.zeros_like(tau_r)) + (options.kd * qd_r if use_pd else 0.0)
    q_r, ff = np.ascontiguousarray(q_r.T), np.ascontiguousarray(ff.T)

    d.qpos[:] = standing_qpos(sim, q_r[0])
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    contacts = _Contacts.empty(CHUNK, 4 * len(sim.soles) + 4)
    load = CORNER_LOAD * sim.mass * 9.81
    base_z0 = float(d.xpos[sim.root][2])
    tilt_cos = math.cos(math.radians(options.tilt_limit))
    floor_z = (1.0 - options.drop_limit) * base_z0
    eq_steps = {n_settle + min(n_motion - 1, round(at * T / dt)): e
                for e, (_, _, at) in enumerate(equalities)}
    eq_sim: dict[int, tuple[float, float, float]] = {}
    frame_site = {f: sim.frames.get(f, sim.soles.get(f, (-1, -1))[0]) for _, f, _ in equalities}

    # Per step: sole position (3) and rotation (9), contacts (reduced per chunk of steps),
    # applied torque.
    sole = np.full((n, 12), np.nan)
    meas = np.full((n, 8), np.nan)
    applied = np.full((n, nj), np.nan)
    site, root, dofs, acts = sim.support_site, sim.root, sim.dofs, sim.actuators
    fell_at: float | None = None
    fell_why: str | None = None
    report_every = max(1, n // 10)
    last = n - 1
    for k in range(n):
        r = row[k]
        mujoco.mj_step1(m, d)
        if use_pd:
            d.ctrl[acts] = q_r[r]
        d.qfrc_applied[dofs] = ff[r]
        mujoco.mj_step2(m, d)  # what is read below is the state step1 saw
        rot = d.site_xmat[site].reshape(3, 3)
        pos = d.site_xpos[site]
        sole[k, :3], sole[k, 3:] = pos, d.site_xmat[site]
        contacts.record(k % CHUNK, d, sim.floor)
        applied[k] = ff[r] + (d.qfrc_actuator[dofs] if use_pd else 0.0)
        if k in eq_steps:
            e = eq_steps[k]
            eq_sim[e] = tuple(float(v) for v in d.site_xpos[frame_site[equalities[e][1]]])
        t = (k - n_settle) * dt
        if fell_at is not None:
            pass
        elif rot[2, 2] < tilt_cos:
            fell_at = t
            fell_why = f"support sole tilted {math.degrees(math.acos(max(-1, rot[2, 2]))):.1f} deg"
        elif d.xpos[root][2] < floor_z:
            fell_at = t
            fell_why = (f"base dropped {1000 * (base_z0 - d.xpos[root][2]):.0f} mm "
                        f"(of {1000 * base_z0:.0f} mm)")
        stop = fell_at is not None and options.stop_on_fall
        if stop or k % CHUNK == CHUNK - 1 or k == n - 1:
            k0 = k - k % CHUNK
            meas[k0:k + 1] = contacts.reduce(sim.support_geom, sole[k0:k + 1], load)
            contacts.box[:] = -1
        if stop:
            last = k
            break
        if say is not None and k and k % report_every == 0:
            say(f"simulated {k * dt:.2f} of {n * dt:.2f} s")
    return _summarise(sim, motion, options, equalities, eq_sim, n_settle, n_motion,
                      sole[:last + 1], meas[:last + 1], applied[:last + 1],
                      zmp_r[:, row[:last + 1]], tau_r[:, row[:last + 1]], fell_at, fell_why)


def _summarise(sim: SimModel, motion, options: SimOptions,
               equalities: Sequence[tuple[str, str, float]],
               eq_sim: dict[int, tuple[float, float, float]], n_settle: int, n_motion: int,
               sole: np.ndarray, meas: np.ndarray, applied: np.ndarray, zmp: np.ndarray,
               tau: np.ndarray, fell_at: float | None, fell_why: str | None) -> Run:
    """The maxima and errors of a run from its per-step measurements."""
    dt, T = options.dt, motion.duration
    load = CORNER_LOAD * sim.mass * 9.81
    steps = len(sole)
    t = (np.arange(steps) - n_settle) * dt
    after = t >= -0.5 * dt
    in_motion = after & (t < T - 0.5 * dt)
    hold = after & ~in_motion
    tilt = np.degrees(np.arccos(np.clip(sole[:, 11], -1.0, 1.0)))
    slip = np.hypot(sole[:, 0], sole[:, 1])
    yaw = np.abs(np.degrees(np.arctan2(sole[:, 6], sole[:, 3])))
    corners, cop, fn_sup, ratio, fn_other, cop_all = (meas[:, 0], meas[:, 1:3], meas[:, 3],
                                                       meas[:, 4], meas[:, 5], meas[:, 6:8])
    # Three loaded corners hold a rigid sole statically (the CoP inside their triangle); on
    # two or fewer it turns about an edge (or a diagonal) or a corner: the CoP is on a line.
    edge = after & (corners <= 2)
    lifted = after & (corners < 4)
    (x0, x1), (y0, y1) = sim.support.x, sim.support.y
    loaded = after & (fn_sup > load)
    margin = np.min(np.stack([cop[:, 0] - x0, x1 - cop[:, 0], cop[:, 1] - y0,
                              y1 - cop[:, 1]]), axis=0)
    # The ZMP of the whole ground reaction is the CoP of every sole in contact.
    err = np.linalg.norm(cop_all - zmp.T, axis=1)
    err_m = err[in_motion & np.isfinite(err)]
    touch = in_motion & (fn_other > load)
    err_s = err[in_motion & ~touch & np.isfinite(err)]
    err_t = err[touch & np.isfinite(err)]
    touch_at = np.flatnonzero(touch & (t > 0.5 * T))  # a landing, not the lift-off's release
    err_h = err[hold & np.isfinite(err)]
    diff = np.abs(applied - tau.T)[in_motion]
    worst = int(np.argmax(diff.max(axis=0))) if diff.size else 0
    limits = motion.doc.get("limits", {}).get("torque", {})
    tau_limit = np.array([limits.get(j, [-np.inf, np.inf])[1] for j in sim.joints])
    over = np.abs(applied[in_motion]) - tau_limit
    planned = []
    for _, frame, at in equalities:
        q, qd, _ = motion.state(np.array([at]))
        p = np.asarray(motion.dynamics.frame(frame)(q[:, 0], qd[:, 0])[0]).ravel()
        planned.append(tuple(float(v) for v in p))
    frames = tuple(FrameError(name, frame, float(at), planned[e], eq_sim.get(e))
                   for e, (name, frame, at) in enumerate(equalities))
    stride = max(1, round(1.0 / (options.record_rate * dt)))
    pick = np.arange(0, steps, stride)
    columns = {"t": t, "cop_x": cop_all[:, 0], "cop_y": cop_all[:, 1], "zmp_x": zmp[0],
               "zmp_y": zmp[1], "support_cop_x": cop[:, 0], "support_cop_y": cop[:, 1],
               "tilt": tilt, "slip": slip, "corners": corners, "support_force": fn_sup,
               "other_force": fn_other}
    series = {k: [None if not np.isfinite(v) else round(float(v), 7) for v in c[pick]]
              for k, c in columns.items()}

    def peak(values: np.ndarray, mask: np.ndarray) -> float:
        picked = values[mask & np.isfinite(values)]
        return float(picked.max()) if picked.size else 0.0

    first = np.flatnonzero(edge)
    return Run(
        duration=T, fell=fell_at is not None, fell_at=fell_at, fell_why=fell_why,
        tilt_max=peak(tilt, after | (fell_at is not None)), slip_max=peak(slip, after),
        yaw_max=peak(yaw, after), edge_time=float(np.count_nonzero(edge) * dt),
        edge_first=float(t[first[0]]) if first.size else None,
        corner_time=float(np.count_nonzero(lifted) * dt),
        cop_margin_min=float(np.min(margin[loaded])) if np.any(loaded) else 0.0,
        cop_error_max=float(err_m.max()) if err_m.size else math.nan,
        cop_error_rms=float(np.sqrt(np.mean(err_m**2))) if err_m.size else math.nan,
        cop_error_hold=float(err_h.max()) if err_h.size else 0.0,
        cop_error_single_max=float(err_s.max()) if err_s.size else None,
        cop_error_single_rms=float(np.sqrt(np.mean(err_s**2))) if err_s.size else None,
        touch_time=float(np.count_nonzero(touch) * dt),
        touch_first=float(t[touch_at[0]]) if touch_at.size else None,
        touch_force_max=peak(fn_other, touch),
        cop_error_touch_max=float(err_t.max()) if err_t.size else None,
        friction_used=peak(ratio, loaded & (fn_sup > 0.05 * sim.mass * 9.81)),
        other_contact_time=float(np.count_nonzero(after & (fn_other > load)) * dt),
        other_force_max=peak(fn_other, after),
        torque_error_max=float(diff.max()) if diff.size else 0.0,
        torque_error_rms=float(np.sqrt(np.mean(diff**2))) if diff.size else 0.0,
        torque_error_joint=sim.joints[worst],
        torque_over_limit=float(max(0.0, over.max())) if over.size else 0.0,
        frames=frames, clearance=planned_clearance(sim, motion), series=series)
