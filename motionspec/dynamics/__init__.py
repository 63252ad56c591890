"""Dynamics of a robot standing on one sole: torques, ground wrench, ZMP, frame kinematics.

Everything is a CasADi SX function of the planned joints' ``(q, qd, qdd)`` in the order of
``Dynamics.joint_names``; the world frame is the z-up support sole frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import pinocchio as pin

from motionspec.dynamics.rnea import GRAVITY, forward_pass, inverse_dynamics, zmp_from_wrench
from motionspec.dynamics.tree import Tree, build_tree
from motionspec.errors import RobotError

__all__ = ["GRAVITY", "Dynamics", "Tree", "build_tree"]


@dataclass(frozen=True)
class Dynamics:
    """Inverse dynamics and kinematics on the tree re-rooted at ``support_frame``.

    ``inverse``: ``(q, qd, qdd) -> (tau [n], wrench [6], zmp [2])`` with torques in N m, the
    ground wrench ``[f; n]`` at the sole origin and the ZMP ``[x, y]`` in m, sole frame.
    """

    tree: Tree
    support_frame: str
    inverse: ca.Function
    _frames: dict[str, ca.Function] = field(default_factory=dict, repr=False)
    _com: list[ca.Function] = field(default_factory=list, repr=False)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.tree.joint_names

    @property
    def nq(self) -> int:
        return len(self.tree.joint_names)

    @staticmethod
    def build(model: pin.Model, support_frame: str, joint_order: Sequence[str],
              gravity: float = GRAVITY) -> Dynamics:
        """Re-root ``model`` (planned joints only) at ``support_frame`` and build the graphs."""
        tree = build_tree(model, support_frame, joint_order)
        n = len(joint_order)
        q, qd, qdd = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("qdd", n)
        tau, wrench = inverse_dynamics(tree, q, qd, qdd, gravity)
        zmp = zmp_from_wrench(wrench)
        inverse = ca.Function(
            "inverse_dynamics", [q, qd, qdd], [ca.cse(tau), ca.cse(wrench), ca.cse(zmp)],
            ["q", "qd", "qdd"], ["tau", "wrench", "zmp"],
        )
        return Dynamics(tree, support_frame, inverse)

    def frame(self, name: str) -> ca.Function:
        """``(q, qd) -> (p [3], v [3], R [3x3], w [3])``: position (m), linear velocity (m/s),
        rotation and angular velocity (rad/s) of frame ``name``, all in the support sole frame."""
        if name in self._frames:
            return self._frames[name]
        if name not in self.tree.frames:
            valid = ", ".join(sorted(self.tree.frames)[:12])
            raise RobotError(name, "unknown frame", f"name a URDF link, e.g. {valid}")
        body, placement = self.tree.frames[name]
        q, qd = ca.SX.sym("q", self.nq), ca.SX.sym("qd", self.nq)
        zeros = ca.SX.zeros(self.nq)
        link = forward_pass(self.tree, q, qd, zeros)[body]
        local_p = ca.SX(placement.p)
        p = link.world_p + ca.mtimes(link.world_R, local_p)
        v = ca.mtimes(link.world_R, link.v + ca.cross(link.w, local_p))
        rot = ca.mtimes(link.world_R, ca.SX(placement.R))
        w = ca.mtimes(link.world_R, link.w)
        fun = ca.Function(f"frame_{name}", [q, qd], [p, v, rot, w], ["q", "qd"],
                          ["p", "v", "R", "w"])
        self._frames[name] = fun
        return fun

    def center_of_mass(self) -> ca.Function:
        """``(q, qd) -> (c [3], cd [3])``: the whole robot's centre of mass (m) and its
        velocity (m/s) in the support sole frame (planned bodies and locked ones alike)."""
        if self._com:
            return self._com[0]
        q, qd = ca.SX.sym("q", self.nq), ca.SX.sym("qd", self.nq)
        links = forward_pass(self.tree, q, qd, ca.SX.zeros(self.nq))
        total = sum(body.mass for body in self.tree.bodies)
        moment, momentum = ca.SX.zeros(3), ca.SX.zeros(3)
        for body, link in zip(self.tree.bodies, links, strict=True):
            if body.mass == 0.0:
                continue
            c = ca.SX(body.com)
            moment += body.mass * (link.world_p + ca.mtimes(link.world_R, c))
            momentum += body.mass * ca.mtimes(link.world_R, link.v + ca.cross(link.w, c))
        fun = ca.Function("center_of_mass", [q, qd], [ca.cse(moment / total),
                                                      ca.cse(momentum / total)],
                          ["q", "qd"], ["c", "cd"])
        self._com.append(fun)
        return fun
