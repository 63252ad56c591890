"""The task outputs (positions, ...) that the targets set, as functions of a box's motions."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from motionspec.errors import SpecError


class TaskOutputs:
    """:class:`~motionspec.replan.Replanner`'s task outputs."""

    def output_rows(self, names: Sequence[str]) -> list[int]:
        """For each target name, the first equality component whose value it sets."""
        rows = []
        for name in names:
            if name not in self.default_targets:
                raise SpecError("--outputs", f"unknown target {name!r}",
                                f"valid targets: {', '.join(sorted(self.default_targets))}")
            hits = [r for r, c in enumerate(self.components) if c.entry == name]
            if not hits:
                raise SpecError("--outputs", f"target {name!r} sets no equality",
                                "name a target an equality uses")
            rows.append(hits[0])
        return rows

    def output_expr(self, names: Sequence[str]) -> ca.SX:
        """SX of the task outputs the targets ``names`` set, as functions of ``u`` only.

        An equality component reads ``value - target``; adding the target back gives the
        value (the foot's position, ...), which must then not depend on any target.
        """
        rows = self.output_rows(names)
        out = ca.vertcat(*[self.h[r] + self.p[self.target_names.index(n)]
                           for r, n in zip(rows, names, strict=True)])
        if ca.depends_on(out, self.p):
            raise SpecError("--outputs", "an output depends on the targets",
                            "name targets that an equality sets as value = target")
        return ca.substitute(out, self.p, ca.DM.zeros(self.p.numel()))

    def outputs(self, x: np.ndarray, names: Sequence[str] | None = None) -> dict[str, float]:
        """The task outputs (positions, ...) each target sets, at the motion X."""
        names = tuple(names or self.target_names)
        fun = ca.Function("outputs", [self.u], [self.output_expr(names)])
        values = np.asarray(fun(self.to_u(x))).ravel()
        return dict(zip(names, values.tolist(), strict=True))
