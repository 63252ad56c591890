"""Which CasADi operations the taylor backend's derivative-based forms may be used across.

Every ``casadi.OP_*`` code is classified here, explicitly, in exactly one of three tables
(``tests/test_false_certificates.py`` fails on a code that is in none, so an operation a
future CasADi adds is noticed; until it is classified it is treated as :data:`OTHER`):

- :data:`SAFE`: operations after which the forms stay valid wherever they are used. The
  argument, once for all of them: let ``B`` be a piece (time interval x box of X, convex).
  A node of the row's graph is *regular* on ``B`` when its operands are regular and their
  range on ``B`` lies where its operation is analytic; then the row is analytic near ``B``
  and CasADi's derivatives (the chain rule applied to the rules below) are its
  derivatives, so every form is Taylor's theorem with an enclosed remainder. When a node
  is not regular, each entry's reason says why a form cannot use it unnoticed: the
  derivative rule of the operation (which the first- and second-derivative tapes evaluate
  over ``B``, on an enclosure of the operand's range) is poisoned there, hence so is every
  derivative that depends on it, and the form is the whole line; or the operand lies
  wholly outside the domain, so every point value is poison, the centre's included, which
  every derivative-based form adds. Poison propagates through all of these operations
  (:mod:`motionspec.interval.arith`).
- :data:`BRANCH`: operations with a kink or a jump (CasADi differentiates ``fabs`` to
  ``sign``, a comparison or ``floor`` to 0, ``atan2`` by its formula, blind to the cut).
  On a piece where each one's branch is *decided* (its operands' enclosure over the piece
  keeps away from the kink, the step or the cut: :func:`decided`) the operation is, on the
  whole piece, one analytic function (``+a``, ``-a``, a constant, one operand, one branch of
  ``atan2``) whose derivative CasADi's rule gives exactly, so the argument above applies. On
  other pieces a row holding it gets the natural extension alone.
- :data:`OTHER`: everything else: operations the interval engine does not implement (a tape
  holding one is refused when built), and MX-only nodes that never appear in an SX tape.
  Never used with a derivative-based form.

A term's ``continuously_differentiable`` declaration enables nothing here: it cannot be
checked, and even when true it would not make the point-derivative forms valid (the
second-order forms take CasADi's derivative *at a point*, and ``x (x > 0) + x (x < 0)``,
which is ``x``, has CasADi derivative 0 at 0; a second derivative misses a kink's Dirac).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

_ENTIRE = "analytic on the whole line (overflow gives infinite bounds: the form is void)"

#: Operation code -> why the derivative-based forms are valid across it (module doc).
SAFE: dict[int, str] = {getattr(ca, f"OP_{k}"): v for k, v in {
    "CONST": "a constant", "INPUT": "an input", "OUTPUT": "the output",
    "PARAMETER": "a parameter",
    "ASSIGN": "the identity", "ADD": "a polynomial", "SUB": "a polynomial",
    "MUL": "a polynomial", "NEG": "a polynomial", "TWICE": "a polynomial",
    "SQ": "a polynomial",
    "EXP": _ENTIRE, "EXPM1": _ENTIRE, "SIN": _ENTIRE, "COS": _ENTIRE, "SINH": _ENTIRE,
    "COSH": _ENTIRE, "TANH": _ENTIRE, "ATAN": _ENTIRE,
    "INV": "analytic off 0, its pole; the rule -(1/x)/x divides by an enclosure holding 0",
    "DIV": "analytic off y = 0; the rules 1/y and -(x/y)/y divide by an enclosure holding 0",
    "SQRT": "analytic on x > 0; the rule 1/(2 sqrt(x)) is poisoned on an enclosure that "
            "reaches 0 or below (sqrt of negatives, or 1/[0, ...])",
    "LOG": "analytic on x > 0; the rule 1/x is poisoned on an enclosure holding 0, and an "
           "enclosure wholly below 0 (connected: the operand is regular) poisons every point",
    "LOG1P": "as LOG, at x = -1 (rule 1/(1 + x))",
    "TAN": "analytic off its poles; the rule 1/cos(x)^2 divides by an enclosure holding 0 on "
           "an interval that may hold a pole (tan itself is poisoned there too)",
    "ASIN": "analytic on (-1, 1); the rule 1/sqrt(1 - x^2) is poisoned on an enclosure "
            "reaching +-1 (sqrt of [<= 0, ...] then 1/[0, ...]); wholly outside: every point "
            "is poison",
    "ACOS": "as ASIN (rule -1/sqrt(1 - x^2))",
    "POW": "analytic for x > 0 (and for a point-integer exponent n: a polynomial, or analytic "
           "off 0 when n < 0); elsewhere x^y is C^k on x >= 0 for y > k only, and the k-th "
           "rule's factor pow(x, y - k) (or log(x) for a moving exponent) is poisoned on an "
           "enclosure holding 0 exactly when it is not; negative bases with a non-integer "
           "exponent are poisoned",
    "CONSTPOW": "as POW with a constant exponent (rule y pow(x, y - 1))",
    "HYPOT": "analytic off the origin; the rules x/h and y/h divide by an enclosure of h "
             "holding 0 on a box that touches it",
}.items()}

#: Operation code -> the kink, step or cut, and when a piece decides it (:func:`decided`).
BRANCH: dict[int, str] = {getattr(ca, f"OP_{k}"): v for k, v in {
    "FABS": "kink at 0 (derivative sign(0) = 0); decided when the operand excludes 0",
    "SIGN": "step at 0; decided when the operand excludes 0",
    "FMIN": "kink at a = b; decided when a - b excludes 0",
    "FMAX": "kink at a = b; decided when a - b excludes 0",
    "LT": "step at a = b; decided when a - b excludes 0",
    "LE": "step at a = b; decided when a - b excludes 0",
    "EQ": "step at a = b; decided when a - b excludes 0",
    "NE": "step at a = b; decided when a - b excludes 0",
    "FLOOR": "steps at the integers; decided when floor is one integer over the enclosure",
    "CEIL": "steps at the integers; decided when ceil is one integer over the enclosure",
    "NOT": "step at 0; decided when the operand excludes 0 or is exactly 0",
    "AND": "steps at 0; decided when both operands exclude 0 or are exactly 0",
    "OR": "steps at 0; decided when both operands exclude 0 or are exactly 0",
    "IF_ELSE_ZERO": "step where the condition changes; decided when it excludes 0 or is "
                    "exactly 0",
    "ATAN2": "jump of 2 pi across y = 0, x < 0, singular at the origin; decided when x > 0, "
             "y > 0 or y < 0 over the box (one branch, analytic there)",
}.items()}

_NOT_IN_ENGINE = "not implemented by the interval engine (a tape holding it is refused)"
_MX = "an MX node: never an instruction of an SX tape"

#: Operation code -> why it never gets a derivative-based form.
OTHER: dict[int, str] = {getattr(ca, f"OP_{k}"): v for k, v in {
    "FMOD": "jumps; " + _NOT_IN_ENGINE, "REMAINDER": "jumps; " + _NOT_IN_ENGINE,
    "COPYSIGN": "jumps; " + _NOT_IN_ENGINE,
    "ERF": _NOT_IN_ENGINE, "ERFINV": _NOT_IN_ENGINE, "ASINH": _NOT_IN_ENGINE,
    "ACOSH": _NOT_IN_ENGINE, "ATANH": _NOT_IN_ENGINE, "LOGSUMEXP": _NOT_IN_ENGINE,
    **{name: _MX for name in (
        "CALL", "FIND", "LOW", "MAP", "MTIMES", "SOLVE", "TRANSPOSE", "DETERMINANT",
        "INVERSE", "DOT", "BILIN", "RANK1", "HORZCAT", "VERTCAT", "DIAGCAT", "HORZSPLIT",
        "VERTSPLIT", "DIAGSPLIT", "RESHAPE", "SUBREF", "SUBASSIGN", "GETNONZEROS",
        "GETNONZEROS_PARAM", "ADDNONZEROS", "ADDNONZEROS_PARAM", "SETNONZEROS",
        "SETNONZEROS_PARAM", "PROJECT", "ASSERTION", "MONITOR", "NORM2", "NORM1", "NORMINF",
        "NORMF", "MMIN", "MMAX", "HORZREPMAT", "HORZREPSUM", "PRINTME", "LIFT", "EINSTEIN",
        "BSPLINE", "CONVEXIFY", "SPARSITY_CAST", "DUMP", "KRON", "KRON_CONTRACT")},
}.items() if hasattr(ca, f"OP_{k}")}


def unsafe_rows(fun: ca.Function) -> np.ndarray:
    """Which outputs of an SX function (one vector output) hold an operation not in
    :data:`SAFE`: those get the derivative-based forms only on pieces that decide every
    branch (:class:`Branches`), or never."""
    z = fun.sx_in(0)
    g = fun.call([z])[0]
    out = np.zeros(g.numel(), dtype=bool)
    for r in range(g.numel()):
        row = ca.Function("row", [z], [g[r]])
        out[r] = any(row.instruction_id(k) not in SAFE for k in range(row.n_instructions()))
    return out


# Kinds of decision: how a branch node's guard entries decide it (see decided()).
_NONZERO, _FLOOR, _CEIL, _TRUTH, _ATAN2 = range(5)
_KIND = {ca.OP_FABS: _NONZERO, ca.OP_SIGN: _NONZERO, ca.OP_FMIN: _NONZERO,
         ca.OP_FMAX: _NONZERO, ca.OP_LT: _NONZERO, ca.OP_LE: _NONZERO, ca.OP_EQ: _NONZERO,
         ca.OP_NE: _NONZERO, ca.OP_FLOOR: _FLOOR, ca.OP_CEIL: _CEIL, ca.OP_NOT: _TRUTH,
         ca.OP_AND: _TRUTH, ca.OP_OR: _TRUTH, ca.OP_IF_ELSE_ZERO: _TRUTH,
         ca.OP_ATAN2: _ATAN2}
assert set(_KIND) == set(BRANCH)


@dataclass(frozen=True)
class Branches:
    """The branch nodes of some rows of a graph and what decides them.

    ``guards`` are the expressions whose enclosure over a piece decides the nodes (one or
    two per node), ``nodes`` per node its kind and guard indices, ``uses[r, k]`` whether
    row ``rows[r]`` depends on node ``k``. A row holding an :data:`OTHER` operation is in
    ``never``: no piece decides it.
    """

    rows: np.ndarray  # indices of the rows that hold a non-SAFE operation
    never: np.ndarray  # (len(rows),) bool: holds an OTHER operation
    guards: list[ca.SX]
    nodes: list[tuple[int, tuple[int, ...]]]
    uses: np.ndarray  # (len(rows), len(nodes)) bool

    def rows_mask(self, n_rows: int) -> np.ndarray:
        """:attr:`rows` as a boolean mask over ``n_rows`` rows."""
        mask = np.zeros(n_rows, dtype=bool)
        mask[self.rows] = True
        return mask

    @staticmethod
    def of(values: ca.SX, rows: np.ndarray) -> Branches:
        """Walk each row's graph (iteratively: graphs are deep) for its branch nodes."""
        guards: list[ca.SX] = []
        nodes: list[tuple[int, tuple[int, ...]]] = []
        index: dict[int, int] = {}  # node hash -> node number
        per_row: list[set[int]] = []
        never = np.zeros(len(rows), dtype=bool)
        for k, r in enumerate(rows):
            seen: set[int] = set()
            mine: set[int] = set()
            stack = [values[int(r)]]
            while stack:
                e = stack.pop()
                h = e.element_hash()
                if h in seen or e.is_symbolic() or e.is_constant():
                    continue
                seen.add(h)
                op = e.op()
                deps = [e.dep(i) for i in range(e.n_dep())]
                stack += deps
                if op in SAFE:
                    continue
                if op not in BRANCH:
                    never[k] = True
                    continue
                if h not in index:
                    index[h] = len(nodes)
                    kind = _KIND[op]
                    if kind == _NONZERO and len(deps) == 2:
                        exprs = [deps[0] - deps[1]]
                    elif kind == _TRUTH and op == ca.OP_IF_ELSE_ZERO:
                        exprs = [deps[0]]
                    else:
                        exprs = deps
                    nodes.append((kind, tuple(range(len(guards), len(guards) + len(exprs)))))
                    guards += exprs
                mine.add(index[h])
            per_row.append(mine)
        uses = np.zeros((len(rows), len(nodes)), dtype=bool)
        for k, mine in enumerate(per_row):
            uses[k, list(mine)] = True
        return Branches(np.asarray(rows, dtype=int), never, guards, nodes, uses)


def decided(branches: Branches, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per piece (rows of ``lo``/``hi``: the guards' enclosures over it) and row of
    ``branches.rows``: whether every branch of the row is decided on the whole piece.

    Enclosures contain the true range, so a decision on them holds for every point; a
    poisoned guard is the whole line and decides nothing.
    """
    nonzero = (lo > 0) | (hi < 0)
    node_ok = np.ones((len(lo), len(branches.nodes)), dtype=bool)
    for k, (kind, g) in enumerate(branches.nodes):
        if kind == _NONZERO:
            ok = nonzero[:, g[0]]
        elif kind == _FLOOR:
            ok = np.floor(lo[:, g[0]]) == np.floor(hi[:, g[0]])
        elif kind == _CEIL:
            ok = np.ceil(lo[:, g[0]]) == np.ceil(hi[:, g[0]])
        elif kind == _TRUTH:
            ok = np.all(nonzero[:, g] | ((lo[:, g] == 0) & (hi[:, g] == 0)), axis=1)
        else:  # atan2(y, x): away from the cut and the origin
            y, x = g
            ok = (lo[:, x] > 0) | (lo[:, y] > 0) | (hi[:, y] < 0)
        node_ok[:, k] = ok
    undecided = (~node_ok).astype(np.int64) @ branches.uses.T.astype(np.int64)
    return (undecided == 0) & ~branches.never[None, :]
