"""Which equality components move with a box's parameters (and stay in the re-planning NLP),
and the refusal of a box with more moving components than parameters."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca
import numpy as np

from motionspec.errors import Origin, SpecError
from motionspec.replan.graph import Component

#: A Jacobian entry below this (in residual units per unit of scaled parameter) counts as a
#: numerical zero when deciding which equality components depend on the moving parameters.
JACOBIAN_ZERO = 1e-14


def row_dependence(h: ca.SX, u: ca.SX, p: ca.SX, u_lower: np.ndarray, u_upper: np.ndarray,
                   t0: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masks of the rows of the residual graph ``h`` (of the scaled moving parameters ``u``
    and the targets ``p``): ``structural``, a structural nonzero in their Jacobian in ``u``;
    ``moving``, that Jacobian also numerically nonzero at X* or at a few points of the box
    ``[u_lower, u_upper]`` (at the targets ``t0``): the rows the NLP keeps; ``depends_p``,
    a structural nonzero in their Jacobian in ``p``."""
    m = u.numel()
    jac_u = ca.jacobian(h, u)
    jac_p = ca.jacobian(h, p)
    structural = np.zeros(h.numel(), dtype=bool)
    r, _ = jac_u.sparsity().get_triplet()
    structural[np.asarray(r, dtype=int)] = True
    # Structural nonzeros that are numerically zero wherever we look are dropped too:
    # they would make the constraint Jacobian rank deficient; the full residual check
    # after every solve keeps this safe if a row only looked constant.
    jac_fun = ca.Function("jac_u", [u, p], [jac_u])
    rng = np.random.default_rng(0)
    probes = [np.zeros(m)] + [rng.uniform(u_lower, u_upper) for _ in range(4)]
    numeric = np.zeros(h.numel(), dtype=bool)
    for probe in probes:
        numeric |= (np.abs(np.asarray(jac_fun(probe, t0))) > JACOBIAN_ZERO).any(axis=1)
    moving = structural & numeric
    depends_p = np.zeros(h.numel(), dtype=bool)
    r, _ = jac_p.sparsity().get_triplet()
    depends_p[np.asarray(r, dtype=int)] = True
    return structural, moving, depends_p


def refuse_over_constrained(components: Sequence[Component], moving_rows: np.ndarray, m: int,
                            where: str) -> None:
    """More equality components move with the box than its ``m`` parameters: generically
    no new target is reachable, so say which equalities to keep instead of solving."""
    if len(moving_rows) <= m:
        return
    moving = [components[r] for r in moving_rows]
    labels = list(dict.fromkeys(c.equality for c in moving))
    with_targets = list(dict.fromkeys(c.equality for c in moving
                                      if isinstance(c.entry, str)))
    raise SpecError(Origin(where, None, "inflate.parameters"),
                    f"{len(moving)} equality components ({', '.join(labels)}) move with "
                    f"the box's {m} parameters: more equations than unknowns",
                    "keep fewer with --equalities NAMES, e.g. --equalities "
                    f"{','.join(with_targets or labels[:1])} (those whose targets change), "
                    "or inflate more parameters")
