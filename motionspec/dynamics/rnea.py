"""Inverse dynamics with the support sole as the fixed root, as CasADi SX expressions.

Recursive Newton-Euler on the re-rooted tree of :mod:`motionspec.dynamics.tree`, with
3-vectors rather than 6x6 spatial matrices so that the SX graph stays small (it is evaluated
by IPOPT at every grid point and by the interval engine over every time box). Motion vectors
are pairs (angular w, linear v) at a body's origin in the body's frame; force vectors are
pairs (force f, moment n) likewise.

The root does not move, so its acceleration is the opposite of gravity; the force the root
must receive from its fixed support is then exactly the ground wrench on the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from motionspec.dynamics.tree import Placement, Tree

GRAVITY = 9.81


def _rot(axis: np.ndarray, c: ca.SX, s: ca.SX) -> ca.SX:
    """Rodrigues' rotation about a unit ``axis`` given cos and sin of the angle."""
    x, y, z = (float(a) for a in axis)
    k = ca.SX(np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]))
    kk = ca.SX(np.outer(axis, axis) - np.eye(3))
    return ca.SX.eye(3) + s * k + (1 - c) * kk


def _compose(r1, p1, r2, p2):
    """(R1, p1) * (R2, p2)."""
    return ca.mtimes(r1, r2), p1 + ca.mtimes(r1, p2)


@dataclass(frozen=True)
class _Link:
    """What the forward pass leaves per body, all in the body's frame (except world pose)."""

    R: ca.SX  # parent_R_child
    p: ca.SX  # parent_p_child
    w: ca.SX
    v: ca.SX
    aw: ca.SX
    av: ca.SX
    world_R: ca.SX
    world_p: ca.SX


def _motion_subspace(edge) -> tuple[np.ndarray, np.ndarray]:
    """(angular, linear) parts of the joint's unit motion in the child frame (constant)."""
    rb, tb = edge.B.R, edge.B.p
    sw = rb.T @ edge.axis
    sv = rb.T @ np.cross(edge.axis, tb)
    return sw, sv


def forward_pass(tree: Tree, q: ca.SX, qd: ca.SX | None, qdd: ca.SX | None,
                 gravity: float = GRAVITY) -> list[_Link]:
    """Poses, velocities and accelerations of every body.

    With ``qd``/``qdd`` None only poses are computed (velocities and accelerations are 0).
    Accelerations include the fictitious upward acceleration ``gravity`` of the root.
    """
    zero = ca.SX.zeros(3, 1)
    root = tree.world_M_root
    grav = root.R.T @ np.array([0.0, 0.0, gravity])
    links = [_Link(ca.SX.eye(3), zero, zero, zero, zero, ca.SX(grav), ca.SX(root.R),
                   ca.SX(root.p))]
    for edge in tree.edges:
        angle = q[edge.q_index]
        rj = _rot(edge.axis, ca.cos(angle), ca.sin(angle))
        r, p = _compose(ca.SX(edge.A.R), ca.SX(edge.A.p), rj, ca.SX.zeros(3, 1))
        r, p = _compose(r, p, ca.SX(edge.B.R), ca.SX(edge.B.p))
        parent = links[edge.parent]
        world_r, world_p = _compose(parent.world_R, parent.world_p, r, p)
        rt = r.T
        # Parent motion carried to the child origin, in child coordinates.
        w = ca.mtimes(rt, parent.w)
        v = ca.mtimes(rt, parent.v + ca.cross(parent.w, p))
        aw = ca.mtimes(rt, parent.aw)
        av = ca.mtimes(rt, parent.av + ca.cross(parent.aw, p))
        if qd is not None:
            sw, sv = _motion_subspace(edge)
            dq, ddq = qd[edge.q_index], qdd[edge.q_index]
            jw, jv = ca.SX(sw) * dq, ca.SX(sv) * dq
            w_new, v_new = w + jw, v + jv
            # a = X a_parent + S qdd + v x (S qd), the motion cross product.
            aw = aw + ca.SX(sw) * ddq + ca.cross(w_new, jw)
            av = av + ca.SX(sv) * ddq + ca.cross(w_new, jv) + ca.cross(v_new, jw)
            w, v = w_new, v_new
        links.append(_Link(r, p, w, v, aw, av, world_r, world_p))
    return links


def inverse_dynamics(tree: Tree, q: ca.SX, qd: ca.SX, qdd: ca.SX,
                     gravity: float = GRAVITY) -> tuple[ca.SX, ca.SX]:
    """Joint torques (N m, in ``tree.joint_names`` order) and the ground wrench.

    The wrench ``[fx, fy, fz, nx, ny, nz]`` (N, N m) is what the ground applies to the robot,
    at the support sole origin, in the z-up support sole frame.
    """
    links = forward_pass(tree, q, qd, qdd, gravity)
    forces = []
    for body, link in zip(tree.bodies, links, strict=True):
        m = body.mass
        c = ca.SX(body.com)
        i_c = ca.SX(body.inertia)
        # Newton-Euler about the body origin: f = m (a + aw x c), n = I_o aw + c x f_lin ...
        acc_com = link.av + ca.cross(link.aw, c) + ca.cross(link.w, ca.cross(link.w, c))
        vel_cross = ca.cross(link.w, link.v)
        f = m * (acc_com + vel_cross)
        n = ca.mtimes(i_c, link.aw) + ca.cross(link.w, ca.mtimes(i_c, link.w)) + ca.cross(c, f)
        forces.append([f, n])
    tau = [None] * len(tree.joint_names)
    for edge in reversed(tree.edges):
        f, n = forces[edge.child]
        sw, sv = _motion_subspace(edge)
        tau[edge.q_index] = ca.dot(ca.SX(sv), f) + ca.dot(ca.SX(sw), n)
        link = links[edge.child]
        fp = ca.mtimes(link.R, f)
        np_ = ca.mtimes(link.R, n) + ca.cross(link.p, fp)
        forces[edge.parent][0] = forces[edge.parent][0] + fp
        forces[edge.parent][1] = forces[edge.parent][1] + np_
    f_root, n_root = forces[0]
    root: Placement = tree.world_M_root
    f_sole = ca.mtimes(ca.SX(root.R), f_root)
    n_sole = ca.mtimes(ca.SX(root.R), n_root) + ca.cross(ca.SX(root.p), f_sole)
    return ca.vertcat(*tau), ca.vertcat(f_sole, n_sole)


def zmp_from_wrench(wrench: ca.SX) -> ca.SX:
    """ZMP (m) in the sole plane, ``[x, y]``, from the ground wrench at the sole origin."""
    fz, nx, ny = wrench[2], wrench[3], wrench[4]
    return ca.vertcat(-ny / fz, nx / fz)
