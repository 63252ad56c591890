"""The kinematic tree re-rooted at the support sole.

A pinocchio model is rooted at the URDF's base link. During single support the support foot
is the body that does not move, so the inverse dynamics is written with that foot as the fixed
root: the chain from the foot up to the base is walked backwards (each of its joints
*reversed*), the rest of the tree forwards. Every joint becomes an edge

    parent_M_child(q) = A * Rot(axis, q) * B

with constant placements ``A``, ``B``: a forward joint has ``A`` = its placement and
``B`` = identity; a reversed joint has ``A`` = identity, the axis negated and
``B`` = placement^-1. Its motion subspace is then constant in the child frame, which keeps
the recursive Newton-Euler algorithm in :mod:`motionspec.dynamics.rnea` simple.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from motionspec.errors import RobotError

_CLEAN = 1e-14


def _clean(values: np.ndarray) -> np.ndarray:
    """Snap entries within 1e-14 of 0 or +-1 to the exact value.

    URDF ``rpy`` of pi/2 leaves 6e-17 where a 0 is meant; as SX constants these would keep
    products alive that CasADi otherwise folds away, and the graph would grow for nothing.
    """
    out = np.array(values, dtype=float, copy=True)
    for exact in (0.0, 1.0, -1.0):
        out[np.abs(out - exact) < _CLEAN] = exact
    return out


@dataclass(frozen=True)
class Placement:
    """A rigid transform ``parent_M_child``: rotation ``R`` (3x3) and translation ``p`` (m)."""

    R: np.ndarray
    p: np.ndarray

    @staticmethod
    def identity() -> Placement:
        return Placement(np.eye(3), np.zeros(3))

    @staticmethod
    def from_se3(m: pin.SE3) -> Placement:
        return Placement(_clean(m.rotation), _clean(m.translation))

    def inverse(self) -> Placement:
        return Placement(self.R.T.copy(), _clean(-self.R.T @ self.p))

    def is_identity(self) -> bool:
        return bool(np.array_equal(self.R, np.eye(3)) and not np.any(self.p))


@dataclass(frozen=True)
class Body:
    """A rigid body of the re-rooted tree: mass (kg), CoM (m) and inertia about the CoM (kg m^2),
    all in the body frame."""

    name: str
    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Edge:
    """The joint that carries body ``child`` on body ``parent`` (indices into ``Tree.bodies``).

    ``q_index`` is the joint's index in the planned joint vector; ``reversed`` says the joint is
    walked from its URDF child to its URDF parent. ``axis`` is the rotation axis in the frame
    after ``A`` (sign already flipped for a reversed joint).
    """

    joint: str
    parent: int
    child: int
    A: Placement
    axis: np.ndarray
    B: Placement
    q_index: int
    reversed: bool


@dataclass(frozen=True)
class Tree:
    """Bodies in topological order from the root (index 0, the support body) and the edges
    that connect them (``edges[k].child == k + 1``).

    ``world_M_root`` places the root body in the z-up support sole frame, which is the world:
    gravity is ``[0, 0, -g]`` in it.
    """

    bodies: tuple[Body, ...]
    edges: tuple[Edge, ...]
    world_M_root: Placement
    joint_names: tuple[str, ...]
    frames: dict[str, tuple[int, Placement]]


def _revolute_axis(model: pin.Model, joint_id: int) -> np.ndarray:
    """Rotation axis of a 1-DoF revolute joint, read off its motion subspace."""
    jmodel = model.joints[joint_id]
    name = model.names[joint_id]
    if jmodel.nq != 1 or jmodel.nv != 1:
        raise RobotError(
            name, f"joint type {jmodel.shortname()} is not supported", "use revolute joints"
        )
    jdata = jmodel.createData()
    jmodel.calc(jdata, np.zeros(1))
    S = np.asarray(jdata.S).reshape(6)
    if np.linalg.norm(S[:3]) > 1e-12 or abs(np.linalg.norm(S[3:]) - 1.0) > 1e-9:
        raise RobotError(
            name, f"joint type {jmodel.shortname()} is not revolute", "use revolute joints"
        )
    return _clean(S[3:])


def build_tree(model: pin.Model, support_frame: str, joint_order: Sequence[str]) -> Tree:
    """Re-root a fixed-base pinocchio ``model`` at the body that carries ``support_frame``.

    ``model`` must hold exactly the planned joints (locked ones already removed, e.g. by
    ``pinocchio.buildReducedModel``); ``joint_order`` gives their order in the q vector.
    """
    if not model.existFrame(support_frame):
        raise RobotError(support_frame, "support frame is not a frame of the model",
                         "name a link of the URDF")
    names = [model.names[j] for j in range(1, model.njoints)]
    if sorted(names) != sorted(joint_order):
        raise RobotError(
            "joints", f"model joints {names} differ from the planned joints {list(joint_order)}",
            "plan every non-locked joint",
        )
    sole = model.frames[model.getFrameId(support_frame)]
    root_joint = sole.parentJoint

    # Path from the support body up to the universe: these joints are walked backwards.
    up_path = []
    j = root_joint
    while j != 0:
        up_path.append(j)
        j = model.parents[j]
    on_path = set(up_path)

    def body_of(joint_id: int) -> Body:
        inertia = model.inertias[joint_id]
        return Body(
            name=model.names[joint_id] if joint_id else "universe",
            mass=float(inertia.mass),
            com=_clean(inertia.lever),
            inertia=_clean(inertia.inertia),
        )

    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(1, model.njoints):
        children[model.parents[j]].append(j)

    bodies: list[Body] = [body_of(root_joint)]
    edges: list[Edge] = []
    index_of_body = {root_joint: 0}  # pinocchio joint id of a body -> index in `bodies`

    def add(joint_body: int, parent_body: int, edge_joint: int, reverse: bool) -> None:
        placement = Placement.from_se3(model.jointPlacements[edge_joint])
        axis = _revolute_axis(model, edge_joint)
        if reverse:
            a, axis, b = Placement.identity(), -axis, placement.inverse()
        else:
            a, b = placement, Placement.identity()
        index_of_body[joint_body] = len(bodies)
        bodies.append(body_of(joint_body))
        edges.append(
            Edge(
                joint=model.names[edge_joint],
                parent=index_of_body[parent_body],
                child=len(bodies) - 1,
                A=a,
                axis=axis,
                B=b,
                q_index=list(joint_order).index(model.names[edge_joint]),
                reversed=reverse,
            )
        )

    # Depth-first from the root: upward along the path, then every other branch downward.
    stack: list[tuple[int, int, int, bool]] = []  # (body joint id, parent body, edge joint, rev)

    def push_neighbours(body: int, came_from: int | None) -> None:
        if body in on_path:
            up = model.parents[body]
            if up != came_from:
                stack.append((up, body, body, True))
        for c in children[body]:
            if c != came_from:
                stack.append((c, body, c, False))

    push_neighbours(root_joint, None)
    visited = {root_joint}
    while stack:
        body, parent, edge_joint, reverse = stack.pop()
        if body in visited:
            continue
        visited.add(body)
        add(body, parent, edge_joint, reverse)
        push_neighbours(body, parent)

    frames: dict[str, tuple[int, Placement]] = {}
    for frame in model.frames:
        if frame.parentJoint in index_of_body:
            frames[frame.name] = (index_of_body[frame.parentJoint],
                                  Placement.from_se3(frame.placement))

    world_M_root = Placement.from_se3(sole.placement.inverse())
    return Tree(tuple(bodies), tuple(edges), world_M_root, tuple(joint_order), frames)
