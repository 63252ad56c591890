"""Interval evaluation of a CasADi SX ``Function`` by interpreting its instruction tape.

:class:`IntervalFunction` compiles the tape of an SX function once (``n_instructions``,
``instruction_id``, ``instruction_input``, ``instruction_output``, ``instruction_constant``;
the tape reuses its ``sz_w`` work slots, so it is first renamed into single-assignment
values) and then evaluates it over MANY boxes per call: every value is a row of two work
arrays (lower and upper bounds, one column per box). The values are scheduled by level (the
longest path from the inputs), and the instructions of one level that share an operation run
as one numpy call on a (members x boxes) block, so the Python overhead is per (level,
operation), not per instruction or per box: a 6-link planar RNEA torque-plus-Jacobian tape of
1,600 instructions runs in ~125 numpy batches.

By default the same single-assignment values run on a compiled interval virtual machine
instead (:mod:`motionspec.interval.native`: one C library for all tapes, the same rules
operation by operation, several threads per call), 3-20x faster; tapes with an operation it
does not implement, and machines without a C compiler, use the numpy engine.

Why hand-written
----------------
* Codac 2 evaluates a CasADi graph's shared sub-expressions as a tree (a 6-DOF torque took
  ~10 s per box: the cost grows exponentially with the depth of sharing), and importing it
  switches the whole process to upward rounding, which changes numpy and CasADi results.
* mpmath.iv and python-flint (arb) are rigorous but ~20x slower, and scalar: they are the test
  oracles, not the engine.
* CasADi has no interval type. Its tape, however, is exactly the DAG with sharing preserved,
  in evaluation order, with the work-slot reuse already done: interpreting it costs one
  interval operation per instruction.

Why sound
---------
* Every inexact result is rounded outward by ``|x| * 2**-52 + 2**-900``, which is at least
  one ulp in any rounding mode; numpy's transcendental functions get 16 ulps of slack, as they
  are not correctly rounded (the tests check the real error stays below half of that).
* Functions are evaluated at end points only where monotone; sin/cos test for interior
  extrema in turns (``x / 2 pi``, where the critical phases are exact) with a margin far
  above the rounding error, so an interval near a critical point includes the extremum.
* NaN is never a bound. A NaN bound marks a value as undefined ("poison"): NaN inputs,
  domain violations (sqrt/log/pow of bad arguments, tan poles), division by an interval
  containing 0, ``0 * inf`` and overflow of a lower bound all poison, poison propagates
  through every operation, and poisoned outputs are returned as ``[-inf, inf]``.
  Structurally zero outputs are exactly 0.
* Unknown operations raise :class:`NotImplementedError` when the tape is compiled, never
  at evaluation time and never silently.

See :mod:`motionspec.interval.arith` for the rules of each operation.

Usage notes for callers
-----------------------
* CasADi does no common-subexpression elimination by default; apply it before building the
  function (fewer instructions, and a product of two copies of one sub-expression becomes a
  square, which encloses tighter)::

      outs = casadi.cse(outs)
      F = IntervalFunction(casadi.Function("g", ins, outs))

* MX functions must be expanded first (``f.expand()``); ``casadi.if_else`` becomes a pair of
  ``if_else_zero`` that encloses poorly when the condition is undecided: split the domain
  where the condition changes instead.
* The engine evaluates the natural interval extension; mean-value and Taylor forms are built
  by calling it on Jacobian functions (``casadi.jacobian``, ``casadi.jtimes``), which are SX
  functions like any other.
* Batch many boxes per call (hundreds to thousands): the overhead is per batch of
  instructions, not per box. Not for point evaluation: CasADi does that.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import heapq
import io
import math
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import Any, NamedTuple

import casadi
import numpy as np
import numpy.typing as npt

from motionspec import __version__, cache
from motionspec.interval import arith, native
from motionspec.interval.arith import Array, Interval

__all__ = ["Bounds", "IntervalFunction", "TraceStep", "op_name", "supported_operations"]

#: Input bounds: one array per function input (or a single array for a one-input function).
Bounds = npt.ArrayLike | Sequence[npt.ArrayLike]

#: CasADi operation code -> name (``casadi.OP_ADD`` -> ``"OP_ADD"``).
_OP_NAMES: MappingProxyType[int, str] = MappingProxyType(
    {
        int(getattr(casadi, name)): name
        for name in dir(casadi)
        if name.startswith("OP_") and isinstance(getattr(casadi, name), int)
    }
)

_UNARY: MappingProxyType[int, Callable[[Array, Array], Interval]] = MappingProxyType(
    {
        casadi.OP_ASSIGN: arith.identity,
        casadi.OP_NEG: arith.neg,
        casadi.OP_TWICE: arith.twice,
        casadi.OP_SQ: arith.sq,
        casadi.OP_INV: arith.inv,
        casadi.OP_SQRT: arith.sqrt,
        casadi.OP_EXP: arith.exp,
        casadi.OP_EXPM1: arith.expm1,
        casadi.OP_LOG: arith.log,
        casadi.OP_LOG1P: arith.log1p,
        casadi.OP_SIN: arith.sin,
        casadi.OP_COS: arith.cos,
        casadi.OP_TAN: arith.tan,
        casadi.OP_ASIN: arith.asin,
        casadi.OP_ACOS: arith.acos,
        casadi.OP_ATAN: arith.atan,
        casadi.OP_SINH: arith.sinh,
        casadi.OP_COSH: arith.cosh,
        casadi.OP_TANH: arith.tanh,
        casadi.OP_FABS: arith.fabs,
        casadi.OP_FLOOR: arith.floor,
        casadi.OP_CEIL: arith.ceil,
        casadi.OP_SIGN: arith.sign,
        casadi.OP_NOT: arith.logic_not,
    }
)

_BINARY: MappingProxyType[int, Callable[[Array, Array, Array, Array], Interval]] = (
    MappingProxyType(
        {
            casadi.OP_ADD: arith.add,
            casadi.OP_SUB: arith.sub,
            casadi.OP_MUL: arith.mul,
            casadi.OP_DIV: arith.div,
            casadi.OP_POW: arith.pow,
            casadi.OP_CONSTPOW: arith.pow,
            casadi.OP_FMIN: arith.fmin,
            casadi.OP_FMAX: arith.fmax,
            casadi.OP_ATAN2: arith.atan2,
            casadi.OP_HYPOT: arith.hypot,
            casadi.OP_LT: arith.lt,
            casadi.OP_LE: arith.le,
            casadi.OP_EQ: arith.eq,
            casadi.OP_NE: arith.ne,
            casadi.OP_AND: arith.logic_and,
            casadi.OP_OR: arith.logic_or,
            casadi.OP_IF_ELSE_ZERO: arith.if_else_zero,
        }
    )
)

#: Version of the tape cache's entry layout (:meth:`IntervalFunction.cached`).
_CACHE_FORMAT = 1
#: The :class:`native.Program` fields stored as arrays in a cache entry.
_PROGRAM_ARRAYS = ("code", "param", "const_row", "const_lo", "const_hi", "load_row",
                   "load_input", "load_nz")


@functools.cache
def _code_digest() -> bytes:
    """SHA-256 of the modules that turn a function into a tape and a VM program: a cached
    tape is only used by the code that would build the same one."""
    here = Path(__file__).parent
    h = hashlib.sha256()
    for name in ("tape.py", "native.py", "arith.py", "native.c"):
        h.update((here / name).read_bytes())
    return h.digest()


def _entry_key(key: str) -> str:
    """The cache file name of a caller's ``key``: with the format, versions and code."""
    h = hashlib.sha256(key.encode())
    h.update(f" {_CACHE_FORMAT} {__version__} {casadi.__version__} ".encode())
    h.update(_code_digest())
    return h.hexdigest()[:32]


def op_name(code: int) -> str:
    """The ``casadi.OP_*`` name of an operation code (``"OP_<code>"`` if unknown)."""
    return _OP_NAMES.get(int(code), f"OP_{int(code)}")


def supported_operations() -> frozenset[str]:
    """Names of the ``casadi.OP_*`` codes the interpreter can compile."""
    structural = {casadi.OP_INPUT, casadi.OP_OUTPUT, casadi.OP_CONST, casadi.OP_PARAMETER}
    return frozenset(op_name(c) for c in (*_UNARY, *_BINARY, *structural))


class TraceStep(NamedTuple):
    """One executed instruction, as returned by :meth:`IntervalFunction.trace`."""

    instruction: int
    op: str
    args: tuple[Interval, ...]
    result: Interval



class _Group(NamedTuple):
    """Instructions of one tape level that share a handler: one numpy batch per call."""

    fn: Callable[..., Interval]
    args: tuple[slice | npt.NDArray[np.intp], ...]  # work rows of each operand, per member
    out: slice | npt.NDArray[np.intp]  # work rows of the results
    param: Array | None  # per-member constant, shape (k, 1), for mul_const / div_const


class _Plan(NamedTuple):
    """Where every value lives in the work arrays, and the batches of one call."""

    n_rows: int
    input_loads: list[tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]]  # (rows, nonzeros)
    const_rows: npt.NDArray[np.intp]
    const_lo: Array
    const_hi: Array
    groups: list[_Group]
    output_loads: list[tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]]  # (rows, nonzeros)
    row: dict[int, int]  # value -> row


class _Value(NamedTuple):
    """One SSA value of the tape (a work slot between two writes)."""

    instruction: int
    level: int
    key: Any  # group key: equal keys at the same level run as one batch
    fn: Callable[..., Interval] | None  # None for inputs and constants
    args: tuple[int, ...]  # value ids fed to fn
    param: float | None  # per-member constant of a vectorised-constant handler
    operands: tuple[int, ...]  # value ids of the original instruction (for trace)


def _const_interval(c: float) -> tuple[float, float]:
    """A CasADi constant as a point interval.

    ``+inf`` stands for "a number above MAX" ([MAX, inf]), ``-inf`` likewise; NaN is poison.
    """
    if math.isnan(c):
        return math.nan, math.nan
    if c == math.inf:
        return arith.MAX, math.inf
    if c == -math.inf:
        return -math.inf, -arith.MAX
    return c, c


def _rows(ids: Sequence[int]) -> slice | npt.NDArray[np.intp]:
    """Row selector: a slice (a view, no copy) when the rows are consecutive."""
    first = ids[0]
    if all(r == first + i for i, r in enumerate(ids)):
        return slice(first, first + len(ids))
    return np.asarray(ids, dtype=np.intp)


class IntervalFunction:
    """A CasADi SX function evaluated in interval arithmetic over many boxes at once.

    Compiled once from ``f``; each call evaluates the natural interval extension of every
    output over every box. The tape is turned into single-assignment form and scheduled by
    level: the instructions of one level that use the same operation run as one numpy call
    over a (members x boxes) array, so the Python overhead is per (level, operation), not per
    instruction. A value's work row is recycled once its last reader has run. Soundness does
    not depend on the grouping: every operation is elementwise, and every batch reads only
    values of lower levels. See the module docstring for why the enclosures are sound.

    Args:
        f: an SX function (``f.is_a("SXFunction")``); expand MX functions first.
        chunk: boxes evaluated together; larger batches run in chunks of this many boxes
            (~1,000 was fastest on a 2-core machine), fewer if the work arrays would exceed
            ``max_work_bytes``.
        max_work_bytes: memory budget of the work arrays (2 x 8 bytes per box and per value
            alive at once; rows are recycled when their value is dead). They are kept per
            thread between calls.
        batch_elements: largest (members x boxes) block one numpy call works on; bigger
            same-level groups are split (their temporaries stay in cache).
        engine: ``"auto"`` evaluates with the compiled interval VM
            (:mod:`motionspec.interval.native`, same rules, same bounds up to the libm
            slack) when the tape's operations all have a C implementation and a C compiler
            is available, else with numpy; ``"numpy"`` always uses numpy; ``"native"``
            requires the VM (RuntimeError at the first call if it cannot be built).
            :meth:`trace` always runs on numpy.
        threads: most threads a native call uses (default ``os.cpu_count()``).

    Raises:
        TypeError: ``f`` is not an SX function.
        NotImplementedError: the tape uses an operation without an interval extension (the
            message names the ``casadi.OP_*`` operation).
    """

    def __init__(
        self,
        f: casadi.Function,
        chunk: int = 1024,
        max_work_bytes: int = 32 * 2**20,
        batch_elements: int = 2**15,
        engine: str = "auto",
        threads: int | None = None,
    ) -> None:
        if not isinstance(f, casadi.Function) or not f.is_a("SXFunction"):
            kind = f.class_name() if isinstance(f, casadi.Function) else type(f).__name__
            raise TypeError(
                f"IntervalFunction needs a casadi SX Function, got {kind}; "
                "for an MX function pass f.expand()"
            )
        self._configure(chunk, max_work_bytes, batch_elements, engine)
        self._f: casadi.Function | None = f
        self._f_text: str | None = None
        self._nnz_in = tuple(int(f.nnz_in(i)) for i in range(f.n_in()))
        self._numel_in = tuple(int(f.numel_in(i)) for i in range(f.n_in()))
        self._nnz_out = tuple(int(f.nnz_out(i)) for i in range(f.n_out()))
        self._numel_out = tuple(int(f.numel_out(i)) for i in range(f.n_out()))
        # column-major dense index of each nonzero, for the dense call layout
        self._find_in = tuple(
            np.asarray(f.sparsity_in(i).find(), dtype=np.intp) for i in range(f.n_in())
        )
        self._find_out = tuple(
            np.asarray(f.sparsity_out(i).find(), dtype=np.intp) for i in range(f.n_out())
        )
        self._n_instructions = int(f.n_instructions())
        self._compile(f)
        self._compiled = True
        self._native: native.NativeEngine | None = None
        if engine != "numpy":
            program = native.build_program(
                self._values, self._consts, self._inputs, self._outputs, self._nnz_out)
            if program is None and engine == "native":
                raise NotImplementedError(
                    f"function {f.name()!r} uses an operation the native engine does not "
                    "implement; use engine='auto' or 'numpy'")
            if program is not None:
                self._native = native.NativeEngine(program, threads=threads)

    def _configure(self, chunk: int, max_work_bytes: int, batch_elements: int,
                   engine: str) -> None:
        """The evaluation options (see the class docstring), checked."""
        if chunk < 1:
            raise ValueError(f"chunk must be >= 1, got {chunk}")
        if engine not in ("auto", "native", "numpy"):
            raise ValueError(f"engine must be 'auto', 'native' or 'numpy', got {engine!r}")
        self._chunk = int(chunk)
        self._max_work_bytes = int(max_work_bytes)
        self._batch_elements = int(batch_elements)
        self._engine = engine
        self._local = threading.local()
        self._lock = threading.Lock()

    # ------------------------------------------------------------------ disk cache

    @classmethod
    def cached(
        cls,
        key: str,
        build: Callable[[], casadi.Function],
        folder: Path | None = None,
        threads: int | None = None,
    ) -> IntervalFunction:
        """``IntervalFunction(build(), threads=threads)``, from the disk cache when it holds
        this ``key``'s tape intact, else built now and stored (best effort).

        ``key`` must name the function's graph exactly (the caller hashes what ``build``
        builds from, e.g. a serialized parent graph and which derivative): this adds the
        tape format, the motionspec and CasADi versions and the source of the compiler
        modules. What is stored is what :func:`native.build_program` made of ``build()``
        (the VM program, the input/output layout, the serialized function); a loaded tape
        runs exactly that program. Entries are published atomically and signed with this
        user's key for their name (:mod:`motionspec.cache`), and checked, then checked for
        structure, before use: a missing, truncated, corrupt or malformed entry, one copied
        under another key (another graph's tape) and one signed with another user's key are
        rebuilt, never trusted. An unwritable cache only
        means building in memory. Tapes the VM cannot run are not cached (the numpy engine
        needs the whole compilation anyway). The numpy engine, :meth:`trace` and
        :attr:`function` compile or deserialize on first use.

        Args:
            key: hex digest naming the graph of ``build()`` (file name safe).
            build: the SX function, called only on a cache miss.
            folder: cache folder (default ``motionspec.cache.cache_dir() / "tapes"``).
            threads: as for the constructor.
        """
        path = (folder if folder is not None else cache.cache_dir() / "tapes") / (
            f"{_entry_key(key)}.npz")
        loaded = cls._load(path, threads)
        if loaded is not None:
            return loaded
        fun = cls(build(), threads=threads)
        if fun._native is not None:
            # Best effort: an unwritable cache only means building again next process.
            with contextlib.suppress(OSError):
                cache.store(fun._entry(), path)
        return fun

    def _entry(self) -> bytes:
        """This tape as a cache entry: an ``.npz`` of plain arrays (no pickles)."""
        assert self._native is not None
        program = self._native.program
        arrays: dict[str, np.ndarray] = {
            "format": np.asarray([_CACHE_FORMAT], dtype=np.int64),
            "function": np.frombuffer(self.function.serialize().encode("ascii"),
                                      dtype=np.uint8),
            "n_instructions": np.asarray([self._n_instructions], dtype=np.int64),
            "nnz_in": np.asarray(self._nnz_in, dtype=np.int64),
            "numel_in": np.asarray(self._numel_in, dtype=np.int64),
            "nnz_out": np.asarray(self._nnz_out, dtype=np.int64),
            "numel_out": np.asarray(self._numel_out, dtype=np.int64),
            "n_rows": np.asarray([program.n_rows], dtype=np.int64),
            "n_out_rows": np.asarray([program.n_out_rows], dtype=np.int64),
        }
        for name in _PROGRAM_ARRAYS:
            arrays[f"program_{name}"] = getattr(program, name)
        for i, find in enumerate(self._find_in):
            arrays[f"find_in_{i}"] = find
        for i, find in enumerate(self._find_out):
            arrays[f"find_out_{i}"] = find
        out = io.BytesIO()
        np.savez(out, **arrays)
        return out.getvalue()

    @classmethod
    def _load(cls, path: Path, threads: int | None) -> IntervalFunction | None:
        """The tape stored at ``path`` if it is intact and well formed, else None."""
        data = cache.read(path)
        if data is None:
            return None
        try:
            with np.load(io.BytesIO(data), allow_pickle=False) as npz:
                arrays = {name: npz[name] for name in npz.files}
            return cls._from_arrays(arrays, threads)
        except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
            return None

    @classmethod
    def _from_arrays(cls, a: dict[str, np.ndarray], threads: int | None) -> IntervalFunction:
        """Rebuild a tape from :meth:`_entry`'s arrays; ValueError if they are malformed."""
        def ints(name: str) -> tuple[int, ...]:
            arr = a[name]
            if arr.dtype != np.int64 or arr.ndim != 1 or (arr < 0).any():
                raise ValueError(f"cache entry: bad {name}")
            return tuple(int(v) for v in arr)

        if ints("format") != (_CACHE_FORMAT,):
            raise ValueError("cache entry: another format")
        nnz_in, numel_in = ints("nnz_in"), ints("numel_in")
        nnz_out, numel_out = ints("nnz_out"), ints("numel_out")
        if len(nnz_in) != len(numel_in) or len(nnz_out) != len(numel_out):
            raise ValueError("cache entry: inconsistent signature")
        finds = []
        for kind, nnz, numel in (("in", nnz_in, numel_in), ("out", nnz_out, numel_out)):
            found = []
            for i, (k, m) in enumerate(zip(nnz, numel, strict=True)):
                find = a[f"find_{kind}_{i}"].astype(np.intp, casting="same_kind")
                if find.shape != (k,) or (find < 0).any() or (find >= m).any():
                    raise ValueError(f"cache entry: bad find_{kind}_{i}")
                found.append(find)
            finds.append(tuple(found))
        program = native.Program(
            **{name: a[f"program_{name}"] for name in _PROGRAM_ARRAYS},
            n_rows=ints("n_rows")[0], n_out_rows=ints("n_out_rows")[0])
        if not native.valid_program(program, nnz_in, sum(nnz_out)):
            raise ValueError("cache entry: malformed program")
        text = a["function"]
        if text.dtype != np.uint8 or text.ndim != 1:
            raise ValueError("cache entry: bad function")
        fun = cls.__new__(cls)
        fun._configure(1024, 32 * 2**20, 2**15, "auto")
        fun._f = None
        fun._f_text = text.tobytes().decode("ascii")
        fun._nnz_in, fun._numel_in = nnz_in, numel_in
        fun._nnz_out, fun._numel_out = nnz_out, numel_out
        fun._find_in, fun._find_out = finds
        fun._n_instructions = ints("n_instructions")[0]
        fun._compiled = False
        fun._native = native.NativeEngine(program, threads=threads)
        return fun

    def _ensure_compiled(self) -> None:
        """The numpy engine's plan, compiled on first use by a tape loaded from the cache."""
        with self._lock:
            if not self._compiled:
                self._compile(self._function_locked())
                self._compiled = True

    def _function_locked(self) -> casadi.Function:
        if self._f is None:
            assert self._f_text is not None
            self._f = casadi.Function.deserialize(self._f_text)
        return self._f

    # ------------------------------------------------------------------ compilation

    def _compile(self, f: casadi.Function) -> None:
        """Read the tape once: SSA values, levels, groups, rows; raise on unknown ops."""
        values: list[_Value] = []
        inputs: list[tuple[int, int, int]] = []  # (value, input, nonzero)
        consts: dict[int, tuple[float, float]] = {}  # value -> (lo, hi)
        finite: dict[int, float] = {}  # value -> finite constant (for specialisation)
        outputs: dict[tuple[int, int], int] = {}  # (output, nonzero) -> value
        slot: dict[int, int] = {}  # work slot -> value currently in it
        partials: dict[tuple[Any, ...], Callable[..., Interval]] = {}
        counts: Counter[str] = Counter()

        for k in range(f.n_instructions()):
            op = int(f.instruction_id(k))
            ins = [int(i) for i in f.instruction_input(k)]
            outs = [int(i) for i in f.instruction_output(k)]
            counts[op_name(op)] += 1
            if op == casadi.OP_OUTPUT:
                # instruction_input: [work slot]; instruction_output: [output, nonzero]
                outputs[(outs[0], outs[1])] = slot[ins[0]]
                continue
            vid = len(values)
            if op == casadi.OP_INPUT:
                # instruction_input: [input, nonzero]; instruction_output: [work slot]
                inputs.append((vid, ins[0], ins[1]))
                values.append(_Value(k, 0, None, None, (), None, ()))
            elif op in (casadi.OP_CONST, casadi.OP_PARAMETER):
                if op == casadi.OP_CONST:
                    c = float(f.instruction_constant(k))
                    consts[vid] = _const_interval(c)
                    if math.isfinite(c):
                        finite[vid] = c
                else:
                    # a free variable: CasADi refuses to evaluate it; any real is possible
                    consts[vid] = (-math.inf, math.inf)
                values.append(_Value(k, 0, None, None, (), None, ()))
            elif op in _UNARY or op in _BINARY:
                operands = tuple(slot[i] for i in ins[: 1 if op in _UNARY else 2])
                fn, args, param, key = self._specialise(op, operands, finite, partials)
                level = 1 + max(values[a].level for a in args) if args else 0
                values.append(_Value(k, level, key, fn, args, param, operands))
            else:
                raise NotImplementedError(
                    f"interval evaluation of CasADi operation {op_name(op)} (code {op}) is "
                    f"not supported (function {f.name()!r}, instruction {k}); supported: "
                    + ", ".join(sorted(supported_operations()))
                )
            slot[outs[0]] = vid

        # groups in level order; within a level, in order of first appearance
        by_group: dict[tuple[int, Any], list[int]] = {}
        for vid, v in enumerate(values):
            if v.fn is not None:
                by_group.setdefault((v.level, v.key), []).append(vid)
        self._levels = [by_group[key] for key in sorted(by_group, key=lambda g: g[0])]
        self._inputs = inputs
        self._consts = consts
        self._outputs = outputs
        self._values = values
        # Boxes per chunk: as asked, unless the work arrays would exceed the memory budget;
        # the batches are then split to the chunk (the row count barely depends on the split).
        self._plan = self._layout(reuse=True)
        per_box = 16 * max(self._plan.n_rows, 1)
        chunk = max(1, min(self._chunk, self._max_work_bytes // per_box))
        if chunk != self._chunk:
            self._chunk = chunk
            self._plan = self._layout(reuse=True)
            per_box = 16 * max(self._plan.n_rows, 1)
            self._chunk = max(1, min(chunk, self._max_work_bytes // per_box))
        self._full_plan: _Plan | None = None  # one row per value, for trace(); built on demand
        self._op_counts = counts

    def _layout(self, reuse: bool) -> _Plan:
        """Assign work rows to the values and build the per-call plan.

        With ``reuse``, a row is recycled once the last batch that reads its value has run
        (outputs live to the end): the work arrays then hold the largest set of values alive
        at once instead of the whole tape (a Jacobian tape of 134,000 instructions needs
        ~1/20 of the rows), which bounds memory and keeps the rows in cache.
        """
        values = self._values
        # Split big batches: a batch's temporaries are (members x boxes) arrays, and past a
        # few hundred kB they fall out of cache and cost page faults (measured: a 900-member
        # product batch over 1,000 boxes ran at 190 ns per box-instruction).
        per_batch = max(1, self._batch_elements // self._chunk)
        groups = [
            members[i : i + per_batch]
            for members in self._levels
            for i in range(0, len(members), per_batch)
        ]
        n_groups = len(groups)
        last_use: dict[int, int] = {}
        for g, members in enumerate(groups):
            for m in members:
                for a in values[m].args:
                    last_use[a] = g
        for vid in self._outputs.values():
            last_use[vid] = n_groups
        dying: dict[int, list[int]] = {}
        for vid, g in last_use.items():
            dying.setdefault(g, []).append(vid)

        row: dict[int, int] = {}
        free: list[int] = []  # heap of recycled rows
        n_rows = 0

        def alloc() -> int:
            nonlocal n_rows
            if free:
                return heapq.heappop(free)
            n_rows += 1
            return n_rows - 1

        for vid, _, _ in self._inputs:
            row[vid] = alloc()
        for vid in self._consts:
            row[vid] = alloc()
        plan_groups: list[_Group] = []
        for g, members in enumerate(groups):
            first = values[members[0]]
            args = tuple(
                _rows([row[values[m].args[p]] for m in members]) for p in range(len(first.args))
            )
            # operands are freed only after the batch: outputs never alias its operands
            for m in members:
                row[m] = alloc()
            out = _rows([row[m] for m in members])
            param = None
            if first.param is not None:
                param = np.asarray([[values[m].param] for m in members], dtype=np.float64)
            plan_groups.append(_Group(first.fn, args, out, param))
            if reuse:
                for vid in dying.get(g, ()):
                    heapq.heappush(free, row[vid])
                for m in members:
                    if m not in last_use:  # computed but never read (dead code)
                        heapq.heappush(free, row[m])

        input_loads = []
        for i in range(self.n_in):
            members_in = [(row[vid], nz) for vid, inp, nz in self._inputs if inp == i]
            input_loads.append(
                (
                    np.asarray([r for r, _ in members_in], dtype=np.intp),
                    np.asarray([nz for _, nz in members_in], dtype=np.intp),
                )
            )
        output_loads = []
        for o in range(self.n_out):
            nzs = sorted(nz for (oo, nz) in self._outputs if oo == o)
            output_loads.append(
                (
                    np.asarray([row[self._outputs[(o, nz)]] for nz in nzs], dtype=np.intp),
                    np.asarray(nzs, dtype=np.intp),
                )
            )
        return _Plan(
            n_rows=n_rows,
            input_loads=input_loads,
            const_rows=np.asarray([row[v] for v in self._consts], dtype=np.intp),
            const_lo=np.asarray([lo for lo, _ in self._consts.values()], dtype=np.float64),
            const_hi=np.asarray([hi for _, hi in self._consts.values()], dtype=np.float64),
            groups=plan_groups,
            output_loads=output_loads,
            row=row,
        )

    @staticmethod
    def _specialise(
        op: int,
        operands: tuple[int, ...],
        finite: dict[int, float],
        partials: dict[tuple[Any, ...], Callable[..., Interval]],
    ) -> tuple[Callable[..., Interval], tuple[int, ...], float | None, Any]:
        """Handler, operand values, per-member constant and group key of one operation.

        Specialises where an operand is a known constant, and where both operands are the
        same value (which also tightens the enclosure: x*x is x**2, x+x is 2*x).
        """
        if op in _UNARY:
            fn = _UNARY[op]
            return fn, operands, None, fn
        a, b = operands
        if op == casadi.OP_MUL:
            if a == b:
                return arith.sq, (a,), None, arith.sq
            if b in finite:
                return arith.mul_const, (a,), finite[b], arith.mul_const
            if a in finite:
                return arith.mul_const, (b,), finite[a], arith.mul_const
        elif op == casadi.OP_ADD and a == b:
            return arith.twice, (a,), None, arith.twice
        elif op == casadi.OP_DIV and b in finite:
            return arith.div_const, (a,), finite[b], arith.div_const
        elif op in (casadi.OP_POW, casadi.OP_CONSTPOW) and b in finite:
            p = finite[b]
            if p.is_integer():  # every float beyond 2**53 is an even integer
                n = int(p)
                if n == 1:
                    return arith.identity, (a,), None, arith.identity
                if n == 2:
                    return arith.sq, (a,), None, arith.sq
                key: tuple[Any, ...] = ("pow_int", n)
                fn = partials.setdefault(key, functools.partial(arith.pow_int, n=n))
            else:
                key = ("pow_real", p)
                fn = partials.setdefault(key, functools.partial(arith.pow_real, p=p))
            return fn, (a,), None, key
        fn = _BINARY[op]
        return fn, operands, None, fn

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_local"]  # per-thread work arrays: not state, and not picklable
        del state["_lock"]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._local = threading.local()
        self._lock = threading.Lock()
        # the compiled VM is loaded (or built) by the receiving process at its first call

    # ------------------------------------------------------------------ properties

    @property
    def function(self) -> casadi.Function:
        """The CasADi function this was compiled from (deserialized on first use by a tape
        loaded from the cache)."""
        with self._lock:
            return self._function_locked()

    @property
    def n_in(self) -> int:
        """Number of function inputs."""
        return len(self._nnz_in)

    @property
    def n_out(self) -> int:
        """Number of function outputs."""
        return len(self._nnz_out)

    @property
    def n_instructions(self) -> int:
        """Number of tape instructions (including inputs, constants and outputs)."""
        return self._n_instructions

    @property
    def n_batches(self) -> int:
        """Number of numpy operation batches per call (groups of same-level instructions)."""
        self._ensure_compiled()
        return len(self._plan.groups)

    @property
    def n_work_rows(self) -> int:
        """Rows of the work arrays: the most tape values alive at once (rows are recycled)."""
        self._ensure_compiled()
        return self._plan.n_rows

    @property
    def engine(self) -> str:
        """The engine the next call uses: ``"native"`` or ``"numpy"`` (``"auto"`` resolved;
        builds or loads the compiled VM on first use)."""
        return "native" if self._native_library() is not None else "numpy"

    def _native_library(self) -> ctypes.CDLL | None:
        """The VM library for this tape, or None to use numpy."""
        if self._native is None:
            return None
        lib = native.library()
        if lib is None and self._engine == "native":
            raise RuntimeError(
                "engine='native' but the interval VM cannot be compiled (no C compiler: set "
                "CC) or loaded")
        return lib

    @property
    def chunk(self) -> int:
        """Boxes evaluated together by the numpy engine (as asked, or fewer to fit
        ``max_work_bytes``)."""
        self._ensure_compiled()
        return self._chunk

    @property
    def op_counts(self) -> dict[str, int]:
        """How many instructions of each ``casadi.OP_*`` kind the tape has."""
        self._ensure_compiled()
        return dict(self._op_counts)

    def __repr__(self) -> str:
        return (
            f"IntervalFunction({self.function.name()!r}, n_in={self.n_in}, n_out={self.n_out}, "
            f"instructions={self.n_instructions}, batches={self.n_batches})"
        )

    # ------------------------------------------------------------------ evaluation

    def __call__(self, lo: Bounds, hi: Bounds) -> tuple[list[Array], list[Array]]:
        """Enclose every output over every box; dense layout.

        Args:
            lo, hi: lower and upper bounds of the inputs: one array of shape
                ``(n_boxes, numel)`` per function input (a list of them, or a single array
                if the function has one input). Matrix inputs are flattened column-major, as
                CasADi does; entries at structural zeros are ignored. A row count of 1 (or a
                1-D array) is broadcast to all boxes. NaN bounds mean "unknown".

        Returns:
            ``(lo_outs, hi_outs)``: lists with one array of shape ``(n_boxes, numel)`` per
            output. Structural zeros are exactly 0; outputs that are undefined somewhere in
            a box (see the module docstring) are ``[-inf, inf]`` there.

        Raises:
            ValueError: bad shapes, or a lower bound above its upper bound.
        """
        return self._evaluate(lo, hi, dense=True)

    def call_nonzeros(self, lo: Bounds, hi: Bounds) -> tuple[list[Array], list[Array]]:
        """Like :meth:`__call__`, but inputs and outputs hold nonzeros only:
        shape ``(n_boxes, nnz)`` in CasADi's nonzero order."""
        return self._evaluate(lo, hi, dense=False)

    def trace(self, lo: Bounds, hi: Bounds) -> list[TraceStep]:
        """Evaluate like :meth:`__call__` (same code path, all boxes in one chunk) and return
        every instruction's operands and result, poison still as NaN, in tape order: for
        finding which instruction widens an enclosure, and for checking each operation
        against an oracle."""
        ins_lo, ins_hi, n = self._prepare(lo, hi, dense=True)
        self._ensure_compiled()
        if self._full_plan is None:
            self._full_plan = self._layout(reuse=False)
        plan = self._full_plan
        w_lo, w_hi = np.empty((plan.n_rows, n)), np.empty((plan.n_rows, n))
        self._run(plan, ins_lo, ins_hi, 0, n, w_lo, w_hi)
        steps: list[TraceStep] = []
        for vid, v in enumerate(self._values):
            r = plan.row[vid]
            args = tuple((w_lo[plan.row[a]], w_hi[plan.row[a]]) for a in v.operands)
            name = op_name(int(self.function.instruction_id(v.instruction)))
            steps.append(TraceStep(v.instruction, name, args, (w_lo[r], w_hi[r])))
        return steps

    def _buffers(self, m: int) -> tuple[Array, Array]:
        """Work arrays for ``m <= chunk`` boxes, kept per thread and reused: fresh
        multi-megabyte arrays cost page faults on every call (measured: 40% of the time at
        1,000 boxes). Their size is bounded by ``max_work_bytes``."""
        bufs = getattr(self._local, "buffers", None)
        if bufs is None:
            shape = (self._plan.n_rows, self._chunk)
            bufs = (np.empty(shape), np.empty(shape))
            self._local.buffers = bufs
        return bufs[0][:, :m], bufs[1][:, :m]

    @staticmethod
    def _run(
        plan: _Plan,
        ins_lo: list[Array],
        ins_hi: list[Array],
        s: int,
        e: int,
        w_lo: Array,
        w_hi: Array,
    ) -> None:
        """Evaluate the boxes ``s:e`` into the work arrays (rows x boxes) of ``plan``."""
        for (rows, nzs), il, ih in zip(plan.input_loads, ins_lo, ins_hi, strict=True):
            if il.shape[1] != 1:
                il, ih = il[:, s:e], ih[:, s:e]
            w_lo[rows] = il[nzs]
            w_hi[rows] = ih[nzs]
        w_lo[plan.const_rows] = plan.const_lo[:, None]
        w_hi[plan.const_rows] = plan.const_hi[:, None]
        with np.errstate(all="ignore"):
            for fn, args, out, param in plan.groups:
                if len(args) == 2:
                    a, b = args
                    r_lo, r_hi = fn(w_lo[a], w_hi[a], w_lo[b], w_hi[b])
                elif param is None:
                    (a,) = args
                    r_lo, r_hi = fn(w_lo[a], w_hi[a])
                else:
                    (a,) = args
                    r_lo, r_hi = fn(w_lo[a], w_hi[a], param)
                w_lo[out] = r_lo
                w_hi[out] = r_hi

    def _evaluate(self, lo: Bounds, hi: Bounds, dense: bool) -> tuple[list[Array], list[Array]]:
        ins_lo, ins_hi, n = self._prepare(lo, hi, dense)
        lib = self._native_library()
        if lib is not None and self._native is not None:
            # poison is resolved by the VM
            flat_lo, flat_hi = self._native.evaluate(lib, ins_lo, ins_hi, n)
            cuts = np.cumsum(self._nnz_out)[:-1]
            outs_lo, outs_hi = np.split(flat_lo, cuts), np.split(flat_hi, cuts)
        else:
            outs_lo, outs_hi = self._evaluate_numpy(ins_lo, ins_hi, n)
        res_lo: list[Array] = []
        res_hi: list[Array] = []
        for i, (olo, ohi) in enumerate(zip(outs_lo, outs_hi, strict=True)):
            if dense and self._numel_out[i] != self._nnz_out[i]:
                dlo = np.zeros((n, self._numel_out[i]))
                dhi = np.zeros((n, self._numel_out[i]))
                dlo[:, self._find_out[i]] = olo.T
                dhi[:, self._find_out[i]] = ohi.T
            else:
                dlo = np.ascontiguousarray(olo.T)
                dhi = np.ascontiguousarray(ohi.T)
            res_lo.append(dlo)
            res_hi.append(dhi)
        return res_lo, res_hi

    def _evaluate_numpy(
        self, ins_lo: list[Array], ins_hi: list[Array], n: int
    ) -> tuple[list[Array], list[Array]]:
        """Output nonzeros (nnz, n) per output on the numpy engine, poison resolved."""
        self._ensure_compiled()
        outs_lo = [np.zeros((m, n)) for m in self._nnz_out]
        outs_hi = [np.zeros((m, n)) for m in self._nnz_out]
        plan = self._plan
        for s in range(0, n, self._chunk):
            e = min(n, s + self._chunk)
            w_lo, w_hi = self._buffers(e - s)
            self._run(plan, ins_lo, ins_hi, s, e, w_lo, w_hi)
            for (rows, nzs), olo, ohi in zip(plan.output_loads, outs_lo, outs_hi, strict=True):
                olo[nzs, s:e] = w_lo[rows]
                ohi[nzs, s:e] = w_hi[rows]
        for olo, ohi in zip(outs_lo, outs_hi, strict=True):
            bad = np.isnan(olo) | np.isnan(ohi)
            olo[bad] = -math.inf
            ohi[bad] = math.inf
        return outs_lo, outs_hi

    def _prepare(self, lo: Bounds, hi: Bounds, dense: bool) -> tuple[list[Array], list[Array], int]:
        """Validate the inputs; return them as (nnz, rows) arrays (rows 1 or n) and n."""
        lo_list = self._as_list(lo, "lo")
        hi_list = self._as_list(hi, "hi")
        widths = self._numel_in if dense else self._nnz_in
        ins_lo: list[Array] = []
        ins_hi: list[Array] = []
        rows: list[int] = []
        for i, (l_raw, h_raw) in enumerate(zip(lo_list, hi_list, strict=True)):
            l_arr = self._as_2d(l_raw, widths[i], i, "lo")
            h_arr = self._as_2d(h_raw, widths[i], i, "hi")
            if l_arr.shape[0] != h_arr.shape[0]:
                raise ValueError(
                    f"input {i}: lo has {l_arr.shape[0]} rows but hi has {h_arr.shape[0]}"
                )
            if np.any(l_arr > h_arr):
                raise ValueError(f"input {i}: a lower bound is above its upper bound")
            if dense and self._numel_in[i] != self._nnz_in[i]:
                l_arr = l_arr[:, self._find_in[i]]
                h_arr = h_arr[:, self._find_in[i]]
            l_t = np.array(l_arr.T, dtype=np.float64, order="C")
            h_t = np.array(h_arr.T, dtype=np.float64, order="C")
            # [inf, inf] and [-inf, -inf] are not intervals of reals: unknown, like NaN
            bad = np.isnan(l_t) | np.isnan(h_t) | (l_t == math.inf) | (h_t == -math.inf)
            if bad.any():
                l_t[bad] = math.nan
                h_t[bad] = math.nan
            ins_lo.append(l_t)
            ins_hi.append(h_t)
            rows.append(l_arr.shape[0])
        n = max(rows, default=1)
        for i, r in enumerate(rows):
            if r not in (1, n):
                raise ValueError(
                    f"input {i} has {r} boxes but another input has {n} (use 1 to broadcast)"
                )
        return ins_lo, ins_hi, n

    def _as_list(self, x: Bounds, what: str) -> list[Any]:
        if isinstance(x, np.ndarray):
            if self.n_in != 1:
                raise ValueError(
                    f"{what}: the function has {self.n_in} inputs; pass a list of {self.n_in} "
                    "arrays"
                )
            return [x]
        items = list(x)  # type: ignore[arg-type]
        if len(items) != self.n_in:
            raise ValueError(
                f"{what}: the function has {self.n_in} input(s), got {len(items)} arrays"
            )
        return items

    @staticmethod
    def _as_2d(x: Any, width: int, i: int, what: str) -> Array:
        arr = np.asarray(x, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr.reshape(1, -1)
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ValueError(
                f"input {i} {what}: expected shape (n_boxes, {width}), got {np.shape(x)}"
            )
        return arr
