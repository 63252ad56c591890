"""The support sole's contact wrench stays in the contact wrench cone of its rectangle.

The inverse dynamics take the support sole as fixed; that holds only while the ground can
apply the wrench they compute. For a rectangular sole of half-sizes ``X`` (along x) and
``Y`` (along y) whose four corners each push within a Coulomb pyramid of friction ``mu``,
Caron, Pham and Nakamura ("Stability of surface contacts for humanoid robots: closed-form
formulae of the contact wrench cone for rectangular support areas", ICRA 2015) give the
cone of the wrench ``(f, tau)`` at the rectangle's centre, in the sole frame, in closed form:

- ``|f_x| <= mu f_z``, ``|f_y| <= mu f_z`` (no slip),
- ``|tau_x| <= Y f_z``, ``|tau_y| <= X f_z`` (no tilt: the centre of pressure in the sole),
- ``tau_min <= tau_z <= tau_max`` (no yaw slip) with
  ``tau_min = -mu (X + Y) f_z + |Y f_x - mu tau_x| + |X f_y - mu tau_y|`` and
  ``tau_max = +mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|``.

``tests/test_contact_wrench.py`` checks these rows against the definition (a linear
program over the four corner forces) and the wrench against pinocchio's RNEA. Each
absolute value is split into its two linear rows (``|a| + |b| <= c`` is the four rows
``+-a +-b <= c``), so every certificate row is linear in the wrench: smooth, with no
``fabs`` for the enclosures to lose derivatives on.
"""

from __future__ import annotations

from typing import ClassVar

import casadi as ca
import numpy as np

from motionspec.constraints.base import Inequality, State
from motionspec.errors import SpecError

#: Friction coefficient when neither the task (``ground: {friction}``) nor the robot file
#: (``friction:``) gives one: a rubber sole on a hard floor is 0.6-1.0; 0.5 is on the safe
#: side of both.
DEFAULT_FRICTION = 0.5


def cwc_rows(wrench: ca.SX, half_x: float, half_y: float, mu: float
             ) -> tuple[list[ca.SX], list[str], list[str]]:
    """``(rows, labels, kinds)``: the contact wrench cone as rows ``g <= 0`` on ``wrench =
    [f; tau]`` at the rectangle's centre; ``kinds`` is friction, tilt or yaw per row."""
    fx, fy, fz, tx, ty, tz = (wrench[k] for k in range(6))
    rows: list[ca.SX] = []
    labels: list[str] = []
    kinds: list[str] = []

    def add(row: ca.SX, label: str, kind: str) -> None:
        rows.append(row)
        labels.append(label)
        kinds.append(kind)

    for sign in (1.0, -1.0):
        s = "+" if sign > 0 else "-"
        add(sign * fx - mu * fz, f"{s}fx - mu fz", "friction")
        add(sign * fy - mu * fz, f"{s}fy - mu fz", "friction")
        add(sign * tx - half_y * fz, f"{s}tau_x - Y fz", "tilt")
        add(sign * ty - half_x * fz, f"{s}tau_y - X fz", "tilt")
    reach = mu * (half_x + half_y) * fz
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            tag = f"[{'+' if s1 > 0 else '-'}{'+' if s2 > 0 else '-'}]"
            # tau_z >= tau_min: s1 (Y fx - mu tx) + s2 (X fy - mu ty) - mu (X + Y) fz <= tau_z
            add(s1 * (half_y * fx - mu * tx) + s2 * (half_x * fy - mu * ty) - reach - tz,
                f"tau_min - tau_z {tag}", "yaw")
            # tau_z <= tau_max: tau_z + s1 (Y fx + mu tx) + s2 (X fy + mu ty) <= mu (X + Y) fz
            add(tz + s1 * (half_y * fx + mu * tx) + s2 * (half_x * fy + mu * ty) - reach,
                f"tau_z - tau_max {tag}", "yaw")
    return rows, labels, kinds


class ContactWrench(Inequality):
    """The support sole's ground wrench inside its contact wrench cone, for every t.

    The sole is the support foot's rectangle in the robot file; ``friction`` defaults to the
    task's ``ground: {friction}``, else the robot file's ``friction:``, else
    :data:`DEFAULT_FRICTION`. Values are the cone's rows ``g`` (N or N m), each ``<= 0``.
    Added by default to every task whose ``ground`` is not ``none``.
    """

    type: ClassVar[str] = "contact_wrench"
    family: ClassVar[str] = "contact"
    unit: ClassVar[str] = "N"
    continuously_differentiable: ClassVar[bool] = True
    params_schema: ClassVar[dict] = {
        "type": "object",
        "properties": {
            "friction": {"type": "number", "exclusiveMinimum": 0, "maximum": 10,
                         "description": "Coulomb friction coefficient mu of the sole"},
            "rows": {"type": "array", "items": {"enum": ["friction", "tilt", "yaw"]},
                     "minItems": 1, "uniqueItems": True,
                     "description": "which rows of the cone (default all)"},
        },
        "additionalProperties": False,
    }

    def __init__(self, spec, ctx) -> None:
        super().__init__(spec, ctx)
        if "during" in spec.params:
            raise SpecError(spec.origin, "during: the support sole bears the robot all along",
                            "remove 'during' from contact_wrench")
        foot = ctx.support_foot
        self.mu = float(spec.params.get("friction", friction_of(ctx.task)))
        self.half = (0.5 * (foot.x[1] - foot.x[0]), 0.5 * (foot.y[1] - foot.y[0]))
        self.centre = (0.5 * (foot.x[0] + foot.x[1]), 0.5 * (foot.y[0] + foot.y[1]))
        self.kinds = tuple(spec.params.get("rows", ("friction", "tilt", "yaw")))
        _, labels, kinds = cwc_rows(ca.SX.sym("w", 6), *self.half, self.mu)
        self._keep = [k for k, kind in enumerate(kinds) if kind in self.kinds]
        self.components = tuple(labels[k] for k in self._keep)
        n = len(self.components)
        self.lower, self.upper = np.full(n, -np.inf), np.zeros(n)

    def centre_wrench(self, state: State) -> ca.SX:
        """The ground wrench moved from the sole origin to the rectangle's centre ``c``:
        the same force, the moment ``tau - c x f``."""
        w = state.wrench
        f, tau = w[0:3], w[3:6]
        c = ca.DM([self.centre[0], self.centre[1], 0.0])
        return ca.vertcat(f, tau - ca.cross(c, f))

    def state_values(self, state: State) -> ca.SX:
        rows, _, _ = cwc_rows(self.centre_wrench(state), *self.half, self.mu)
        return ca.vertcat(*[rows[k] for k in self._keep])


def friction_of(task) -> float:
    """The task's friction: ``ground: {friction}``, else the robot file's, else the default."""
    ground = getattr(task, "ground", None)
    if ground is not None and ground.friction is not None:
        return float(ground.friction)
    robot = getattr(task.robot, "friction", None)
    return float(robot) if robot is not None else DEFAULT_FRICTION
