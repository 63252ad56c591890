"""Typed, frozen specifications: what a task file and a robot file say, in SI units.

The loader (:mod:`motionspec.spec.loader`) builds these from YAML after JSON Schema
validation; everything downstream reads only these objects, never raw YAML.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from motionspec.errors import Origin
from motionspec.spec.packaged import PackagedFile


@dataclass(frozen=True)
class FootSpec:
    """A foot that can support the robot: its z-up sole frame and its sole rectangle.

    ``x`` and ``y`` are the sole polygon's bounds (m) in the sole frame (x forward, y left).
    """

    name: str
    frame: str
    x: tuple[float, float]
    y: tuple[float, float]


@dataclass(frozen=True)
class FrameSpec:
    """A fixed frame the robot file adds to its URDF, welded to the URDF link ``parent``.

    ``xyz`` (m) and ``rpy`` (rad) place it in the parent link's frame, as a URDF joint
    ``<origin>`` would: rotation ``Rz(yaw) Ry(pitch) Rx(roll)``. Once added, the frame is
    used like a link (sole frames, task frames).
    """

    name: str
    parent: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RobotSpec:
    """A robot file: the URDF it names plus what the URDF does not say.

    ``urdf`` is the URDF's absolute path; when the robot file names a file of an installed
    distribution, ``urdf_package`` says which (``urdf`` is then where it was found).
    ``frames`` are the fixed frames the robot file adds to the URDF.
    ``groups`` are flattened to URDF joint names. ``posture`` gives the angle (rad) of every
    joint that a task may lock; joints missing from it lock at 0. Limit dictionaries override
    the URDF's limits joint by joint: ``position`` as (lower, upper) rad, ``velocity`` in rad/s
    and ``torque`` in N m as symmetric magnitudes.
    """

    name: str
    file: Path
    urdf: Path
    feet: dict[str, FootSpec]
    groups: dict[str, tuple[str, ...]]
    posture: dict[str, float]
    position_limits: dict[str, tuple[float, float]] = field(default_factory=dict)
    velocity_limits: dict[str, float] = field(default_factory=dict)
    torque_limits: dict[str, float] = field(default_factory=dict)
    frames: tuple[FrameSpec, ...] = ()
    urdf_package: PackagedFile | None = None
    #: Coulomb friction coefficient of the soles on the ground (``friction:``), or None.
    friction: float | None = None


@dataclass(frozen=True)
class BasisSpec:
    """B-spline basis per planned joint.

    ``start_zero`` / ``end_zero`` are the derivative orders (1 = velocity, 2 = acceleration)
    that vanish at s = 0 / s = 1, enforced by repeating control points.
    """

    degree: int = 5
    coefficients: int = 5
    start_zero: tuple[int, ...] = (1, 2)
    end_zero: tuple[int, ...] = (1, 2)


@dataclass(frozen=True)
class DurationSpec:
    """Motion duration T (s): initial guess and bounds."""

    initial: float
    min: float
    max: float


@dataclass(frozen=True)
class PostureSpec:
    """The task's ``posture:``: joint angles (rad) the motion must start and end at exactly,
    by joint (the joints not named are free there), or None where that end is free."""

    start: dict[str, float] | None = None
    end: dict[str, float] | None = None


@dataclass(frozen=True)
class GroundSpec:
    """The task's ``ground:``: the planes whose upper envelope is the floor (dicts of
    ``x, y, z`` in m and ``pitch, roll`` in rad, the support sole frame; default the support
    sole's plane) and the friction coefficient that overrides the robot file's (or None).

    A task has no GroundSpec (``TaskSpec.ground`` is None) when it says ``ground: none``.
    """

    planes: tuple[dict[str, float], ...] = ({},)
    friction: float | None = None


@dataclass(frozen=True)
class TermSpec:
    """One cost, equality or inequality term as written in the task file.

    ``params`` are the term's keys other than ``type`` and ``name``, already validated against
    the plugin's own schema, with quantities converted to SI floats.
    """

    type: str
    params: dict[str, Any]
    origin: Origin
    name: str | None = None


@dataclass(frozen=True)
class BackendSpec:
    """How inequalities are evaluated: ``grid`` samples, ``interval`` or ``taylor`` enclosures.

    ``points`` is the number of grid samples; ``intervals`` the initial number of time
    intervals of a certificate; ``options`` backend-specific extras.
    """

    name: str = "grid"
    points: int = 50
    intervals: int = 100
    options: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SolverSpec:
    """IPOPT settings and the semi-infinite method's.

    ``compile``: ``auto`` (C code when a compiler exists), ``always`` or ``never``.
    ``sip``: how a certified plan re-solves where its certificate fails (``restriction``,
    ``exchange`` or ``tighten``, see :mod:`motionspec.sip.semi_infinite`); ``sip_rounds``
    and ``sip_seconds`` bound the certificate rounds and their time; ``sip_eps`` is the
    restriction, a fraction of each pointwise bound's span.
    """

    max_iter: int = 1000
    tol: float = 1e-8
    print_level: int = 0
    compile: str = "auto"
    options: dict[str, Any] = field(default_factory=dict)
    sip: str = "restriction"
    sip_rounds: int = 5
    sip_seconds: float = 120.0
    sip_eps: float = 1e-3


@dataclass(frozen=True)
class TaskSpec:
    """A whole task file, resolved: robot loaded, groups expanded, units converted.

    ``targets`` are named equality targets (SI floats) that later commands may change;
    ``target_kinds`` the quantity kind of each (``length``, ``velocity``, ... as in
    :mod:`motionspec.spec.units`), known when the target is used or given with a unit, so a
    new value such as ``"2 cm"`` can be converted and checked. A term parameter that refers
    to a target holds the target's name (a ``str``) instead of a float.
    ``raw`` is the parsed YAML mapping, kept for result files.
    """

    name: str
    file: Path
    sha256: str
    robot: RobotSpec
    support: str
    joints: tuple[str, ...]
    basis: BasisSpec
    duration: DurationSpec
    targets: dict[str, float]
    costs: tuple[TermSpec, ...]
    equalities: tuple[TermSpec, ...]
    inequalities: tuple[TermSpec, ...]
    backend: BackendSpec
    solver: SolverSpec
    raw: dict[str, Any] = field(default_factory=dict)
    target_kinds: dict[str, str] = field(default_factory=dict)
    #: The constraint and cost registries the terms were resolved with (``load_task``'s
    #: arguments): compile_task builds the terms from the same ones, so a plugin registered
    #: by hand reaches planning. None: the installed plugins (entry points).
    registries: Any = field(default=None, compare=False, repr=False)
    posture: PostureSpec = field(default_factory=PostureSpec)
    #: The floor and the contact wrench cone (``ground:``); None for ``ground: none``.
    ground: GroundSpec | None = field(default_factory=GroundSpec)
