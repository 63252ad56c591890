"""Compiled evaluation of :class:`~motionspec.interval.IntervalFunction` tapes.

``native.c`` is a small, generic interval virtual machine: a loop over instructions and,
inside each, over a chunk of boxes (contiguous rows, so the compiler vectorises the exact
operations). It is compiled once per machine, not per tape: a tape becomes a *program*
(int32 op codes and rows, float64 constants) that :func:`build_program` derives from the
single-assignment values of the numpy engine, and :class:`NativeEngine` passes it to the
library with ctypes. ctypes releases the GIL during the call, so large batches are split
over threads (all cores).

Why hand-written
----------------
No library evaluates a CasADi SX tape in rigorous interval arithmetic in compiled code
(CasADi has no interval type; Codac, mpmath.iv and arb are either tree-walkers, scalar, or
change the process's rounding mode: see :mod:`motionspec.interval.tape`). The numpy engine's
rules in :mod:`motionspec.interval.arith` are the specification, and the VM's per-operation
code mirrors them expression by expression.

Why sound
---------
* Every operation computes the same floats as its arith.py function: the same outward steps
  ``|x| * 2**-52 + 2**-900`` in the same order (no FMA contraction, no reassociation: see the
  build flags in ``native.c``), the same NaN-propagating min/max, the same poison masks
  (division by an interval containing 0, ``0 * inf``, an overflowed lower bound, domain
  violations), the same critical-point test of sin/cos/tan in turns with the same margins.
  The exact operations (``+ - * /``, sq, neg, twice, ...) are tested to give numpy's bits.
* The transcendental functions call the C library (glibc: at most 1-2 ulp on x86-64, its
  published tables) instead of numpy's kernels; both are widened by the same 16-ulp libm
  slack, and the tests check the results against mpmath.
* Operations without a C implementation (pow, atan2, hypot, comparisons, if_else_zero) make
  :func:`build_program` return None: that tape runs on the numpy engine. So does every tape
  when there is no compiler, the compile fails, or the cached library is not intact.
* The library is keyed by a hash of the source, the flags and the compiler, published
  atomically and signed (:mod:`motionspec.cache`), and checked before a private copy of
  the checked bytes is loaded; concurrent first uses each compile privately and publish
  whole files.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import math
import os
import platform
import subprocess
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from motionspec import cache
from motionspec.interval import arith

__all__ = ["CFLAGS", "NativeEngine", "Program", "build_program", "library", "valid_program"]

SOURCE = Path(__file__).with_name("native.c")
#: -O2 plus the cost model that lets GCC vectorise loops with an epilogue (GCC 12's -O2
#: model vectorises almost nothing here); the semantic flags are explained in native.c.
CFLAGS = ("-O2", "-fvect-cost-model=dynamic", "-fno-fast-math", "-ffp-contract=off",
          "-fPIC", "-shared")
#: The same without the GCC-only cost-model flag, for compilers that refuse it.
_PLAIN_CFLAGS = tuple(f for f in CFLAGS if not f.startswith("-fvect"))
_ABI = 1
_COMPILE_SECONDS = 60.0

# VM op codes (native.c's enum) of the arith.py handlers the tape compiler produces.
_OPS: dict[Any, int] = {
    fn: code
    for code, fn in enumerate(
        (
            arith.identity, arith.neg, arith.twice, arith.sq, arith.inv, arith.sqrt,
            arith.exp, arith.expm1, arith.log, arith.log1p, arith.sin, arith.cos, arith.tan,
            arith.asin, arith.acos, arith.atan, arith.sinh, arith.cosh, arith.tanh,
            arith.fabs, arith.floor, arith.ceil, arith.sign, arith.add, arith.sub, arith.mul,
            arith.div, arith.fmin, arith.fmax, arith.mul_const, arith.div_const,
        )
    )
}
_STORE = len(_OPS)
# arith.py's float constants, passed to the VM so that both engines use the same bits:
# 1/(2 pi), 1/pi, the float above pi/2, the float above pi.
_K = np.array([arith._INV_2PI, arith._INV_PI, arith._HALF_PI_HI, arith._PI_HI])

_i64, _ptr = ctypes.c_int64, ctypes.c_void_p
_ARGTYPES = [_i64, _ptr, _ptr, _i64, _ptr, _ptr, _ptr, _i64, _ptr, _ptr, _ptr, _ptr, _ptr,
             _ptr, _ptr, _i64, _i64, _i64, _i64, _ptr, _ptr, _ptr]


def _build(source: bytes, compiler: str, folder: Path) -> Path | None:
    """Compile ``source`` in ``folder`` (a relative file name: the same bytes in every
    folder); the library's path, or None when the compiler fails."""
    (folder / "native.c").write_bytes(source)
    for flags in (CFLAGS, _PLAIN_CFLAGS):
        try:
            done = subprocess.run(
                [compiler, *flags, "native.c", "-o", "native.so", "-lm"], cwd=folder,
                stdin=subprocess.DEVNULL, capture_output=True, timeout=_COMPILE_SECONDS,
                check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        if done.returncode == 0:
            return folder / "native.so"
    return None


def _open(path: Path) -> ctypes.CDLL | None:
    """Load a library and check that it is this VM; None if it is not."""
    try:
        lib = ctypes.CDLL(str(path))
        lib.ivm_abi.restype = ctypes.c_int
        if lib.ivm_abi() != _ABI:
            return None
        lib.ivm_run.argtypes = _ARGTYPES
        lib.ivm_run.restype = ctypes.c_int
    except (OSError, AttributeError):
        return None
    return lib


@functools.cache
def library() -> ctypes.CDLL | None:
    """The compiled VM, from the cache or built now (well under a second); None when there
    is no compiler or the build fails (callers then use the numpy engine).

    Cached per process; on disk under :func:`motionspec.cache.cache_dir`, keyed by the
    source, flags, compiler and machine, signed, and loaded from a private copy of the
    bytes checked (:func:`motionspec.cache.load_library`).
    """
    compiler = cache.compiler()
    if compiler is None:
        return None
    try:
        source = SOURCE.read_bytes()
    except OSError:
        return None
    key = hashlib.sha256(
        b"\0".join([source, " ".join(CFLAGS).encode(), compiler.encode(),
                    platform.machine().encode()])).hexdigest()[:24]
    target = cache.cache_dir() / f"interval_vm_{key}.so"
    if (lib := cache.load_library(target, _open)) is not None:
        return lib
    with tempfile.TemporaryDirectory(prefix="motionspec-ivm-") as tmp:
        built = _build(source, compiler, Path(tmp))
        if built is None:
            return None
        try:
            data = built.read_bytes()
        except OSError:
            return None
    # Loaded from a private copy of this build: a concurrent process replacing the cached
    # file cannot affect it.
    lib = cache.open_private(data, target.name, _open)
    if lib is not None:
        # Best effort: an unwritable cache only means compiling again next process.
        with contextlib.suppress(OSError):
            cache.store(data, target)
    return lib


class Program(NamedTuple):
    """A tape as VM instructions (see ``ivm_run`` in native.c)."""

    code: npt.NDArray[np.int32]  # (n, 4): op, dst row, operand rows a, b (STORE: out row, row)
    param: npt.NDArray[np.float64]  # (n,): constant of MULC / DIVC
    n_rows: int
    const_row: npt.NDArray[np.int32]
    const_lo: npt.NDArray[np.float64]
    const_hi: npt.NDArray[np.float64]
    load_row: npt.NDArray[np.int32]
    load_input: npt.NDArray[np.intp]  # function input of each load
    load_nz: npt.NDArray[np.int64]  # its nonzero
    n_out_rows: int  # sum of the outputs' nonzeros: rows of the flat output array


def build_program(
    values: Sequence[Any],
    consts: dict[int, tuple[float, float]],
    inputs: Sequence[tuple[int, int, int]],
    outputs: dict[tuple[int, int], int],
    nnz_out: Sequence[int],
) -> Program | None:
    """The VM program of a tape compiled by :class:`IntervalFunction` (its SSA ``values``,
    constants, inputs ``(value, input, nonzero)`` and outputs ``(output, nonzero) ->
    value``), or None if it uses an operation the VM does not implement.

    Dead values are dropped. Rows are allocated in tape order and recycled last-freed first
    (still in cache); a result's row is taken before its operands' rows are freed, so a
    result never aliases an operand (native.c relies on it). Constants keep their rows (they
    are filled once per call); outputs are stored as soon as they are computed.
    """
    for v in values:
        if v.fn is not None and v.fn not in _OPS:
            return None
    live = [False] * len(values)
    for vid in outputs.values():
        live[vid] = True
    for vid in range(len(values) - 1, -1, -1):
        if live[vid]:
            for a in values[vid].args:
                live[a] = True
    last_use: dict[int, int] = {}
    for vid, v in enumerate(values):
        if live[vid]:
            for a in v.args:
                last_use[a] = vid
    offsets = np.concatenate([[0], np.cumsum(nnz_out)]).astype(int)
    stores: dict[int, list[int]] = {}
    for (o, nz), vid in outputs.items():
        stores.setdefault(vid, []).append(int(offsets[o]) + nz)
        last_use[vid] = max(last_use.get(vid, vid), vid)

    row: dict[int, int] = {}
    free: list[int] = []
    n_rows = 0

    def alloc() -> int:
        nonlocal n_rows
        if free:
            return free.pop()
        n_rows += 1
        return n_rows - 1

    for vid, _, _ in inputs:
        if live[vid]:
            row[vid] = alloc()
    for vid in consts:
        if live[vid]:
            row[vid] = alloc()
    code: list[tuple[int, int, int, int]] = []
    param: list[float] = []
    pinned = set(consts)

    def release(vid: int, at: int) -> None:
        if last_use.get(vid) == at and vid not in pinned:
            free.append(row[vid])

    # inputs and constants that are outputs are stored first; their rows then free up
    early = [vid for vid, _, _ in inputs if live[vid]] + [v for v in consts if live[v]]
    for vid in early:
        for dst in stores.get(vid, ()):
            code.append((_STORE, dst, row[vid], row[vid]))
            param.append(0.0)
    for vid in early:
        if last_use[vid] == vid and vid not in pinned:
            free.append(row[vid])  # read by nothing but its own stores
    for vid, v in enumerate(values):
        if v.fn is None or not live[vid]:
            continue
        row[vid] = alloc()
        a = row[v.args[0]]
        b = row[v.args[1]] if len(v.args) > 1 else a
        code.append((_OPS[v.fn], row[vid], a, b))
        param.append(0.0 if v.param is None else float(v.param))
        for dst in stores.get(vid, ()):
            code.append((_STORE, dst, row[vid], row[vid]))
            param.append(0.0)
        for arg in set(v.args):
            release(arg, vid)
        release(vid, vid)  # an output nothing else reads
    const_ids = [vid for vid in consts if live[vid]]
    load_ids = [(vid, i, nz) for vid, i, nz in inputs if live[vid]]
    return Program(
        code=np.asarray(code, dtype=np.int32).reshape(-1, 4),
        param=np.asarray(param, dtype=np.float64),
        n_rows=max(n_rows, 1),
        const_row=np.asarray([row[v] for v in const_ids], dtype=np.int32),
        const_lo=np.asarray([consts[v][0] for v in const_ids], dtype=np.float64),
        const_hi=np.asarray([consts[v][1] for v in const_ids], dtype=np.float64),
        load_row=np.asarray([row[v] for v, _, _ in load_ids], dtype=np.int32),
        load_input=np.asarray([i for _, i, _ in load_ids], dtype=np.intp),
        load_nz=np.asarray([nz for _, _, nz in load_ids], dtype=np.int64),
        n_out_rows=int(offsets[-1]),
    )


def valid_program(program: Program, nnz_in: Sequence[int], n_out_rows: int) -> bool:
    """Whether ``program`` (read back from a file) is one the VM can run safely.

    ``ivm_run`` trusts its program: a row, an output or an input nonzero out of range would
    read or write outside its arrays. A program :func:`build_program` made always passes;
    this checks the types, shapes, op codes, every index and the aliasing rules for one that
    was stored (the tape cache), against the function's inputs ``nnz_in`` and its
    ``n_out_rows``. It cannot tell a different but well-formed program: the cache's keys
    and signatures (:mod:`motionspec.cache`) guard that.
    """
    kinds = {"code": np.int32, "param": np.float64, "const_row": np.int32,
             "const_lo": np.float64, "const_hi": np.float64, "load_row": np.int32,
             "load_input": np.intp, "load_nz": np.int64}
    for name, dtype in kinds.items():
        arr = getattr(program, name)
        if not isinstance(arr, np.ndarray) or arr.dtype != dtype or not arr.flags.c_contiguous:
            return False
    code, n_rows = program.code, program.n_rows
    n = len(program.param)
    if (code.shape != (n, 4) or program.param.ndim != 1 or n_rows < 1
            or program.n_out_rows != n_out_rows):
        return False
    n_const, n_load = len(program.const_row), len(program.load_row)
    if (program.const_row.shape != (n_const,) or program.const_lo.shape != (n_const,)
            or program.const_hi.shape != (n_const,) or program.load_row.shape != (n_load,)
            or program.load_input.shape != (n_load,) or program.load_nz.shape != (n_load,)):
        return False
    op, dst, a, b = code.T
    store = op == _STORE
    # destinations: a work row, or for STORE an output row; operands: work rows
    if ((op < 0) | (op > _STORE)).any() or ((a < 0) | (a >= n_rows) | (b < 0)
                                            | (b >= n_rows)).any():
        return False
    if ((dst < 0) | (dst >= np.where(store, n_out_rows, n_rows))).any():
        return False
    # what ivm_run relies on: a result never aliases an operand, constants are never written
    compute = ~store
    if ((dst == a) & compute).any() or ((dst == b) & compute).any():
        return False
    if np.isin(dst[compute], program.const_row).any():
        return False
    for rows in (program.const_row, program.load_row):
        if ((rows < 0) | (rows >= n_rows)).any():
            return False
    inputs = np.asarray(list(nnz_in) or [0], dtype=np.int64)
    if ((program.load_input < 0) | (program.load_input >= len(nnz_in))).any():
        return False
    return bool(((program.load_nz >= 0)
                 & (program.load_nz < inputs[program.load_input])).all())


class NativeEngine:
    """Runs a :class:`Program` on the compiled VM over many boxes, on several threads.

    Args:
        program: from :func:`build_program`.
        chunk: boxes per VM pass (the rows of the work arrays).
        threads: most threads per call (default ``os.cpu_count()``); a call uses one thread
            per ``min_boxes`` boxes at most, as a thread costs ~0.1 ms to start.
    """

    def __init__(self, program: Program, chunk: int = 128, threads: int | None = None,
                 min_boxes: int = 256) -> None:
        self.program = program
        self.chunk = int(chunk)
        self.threads = max(1, int(threads or os.cpu_count() or 1))
        self.min_boxes = int(min_boxes)
        self._pool: list[tuple[np.ndarray, np.ndarray]] = []
        self._lock = threading.Lock()

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_pool"], state["_lock"]  # work arrays and a lock: not state
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._pool = []
        self._lock = threading.Lock()

    def _take(self) -> tuple[np.ndarray, np.ndarray]:
        """Work arrays, reused between calls: fresh ones cost page faults every call."""
        with self._lock:
            if self._pool:
                return self._pool.pop()
        size = self.program.n_rows * self.chunk
        return np.empty(size), np.empty(size)

    def _give(self, bufs: tuple[np.ndarray, np.ndarray]) -> None:
        with self._lock:
            if len(self._pool) < self.threads:
                self._pool.append(bufs)

    def evaluate(self, lib: ctypes.CDLL, ins_lo: Sequence[np.ndarray],
                 ins_hi: Sequence[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of every output nonzero (rows, concatenated over the outputs) for every box
        (columns), poison already resolved to ``[-inf, inf]``. ``ins_lo``/``ins_hi``: per
        input, (nnz, 1 or n) float64 arrays as :meth:`IntervalFunction._prepare` returns."""
        p = self.program
        flat_lo = np.concatenate([np.ravel(a) for a in ins_lo]) if ins_lo else np.zeros(1)
        flat_hi = np.concatenate([np.ravel(a) for a in ins_hi]) if ins_hi else np.zeros(1)
        starts = np.concatenate([[0], np.cumsum([a.size for a in ins_lo])]).astype(np.int64)
        cols = np.asarray([a.shape[1] for a in ins_lo] or [1], dtype=np.int64)
        # a load reads its nonzero's row of the input; a broadcast input (one box) step 0
        step = np.ascontiguousarray(cols[p.load_input] != 1, dtype=np.int64)
        src = np.ascontiguousarray(starts[p.load_input] + p.load_nz * cols[p.load_input],
                                   dtype=np.int64)
        # rows that no instruction stores (structural zeros) stay 0
        out_lo = np.zeros((p.n_out_rows, n))
        out_hi = np.zeros((p.n_out_rows, n))
        arrays = (p.code, p.param, p.const_row, p.const_lo, p.const_hi, p.load_row, src, step,
                  flat_lo, flat_hi, out_lo, out_hi, _K)
        (code, prm, crow, clo, chi, lrow, lsrc, lstep, ilo, ihi, olo, ohi, k) = (
            a.ctypes.data for a in arrays)
        errors: list[int] = []

        def run(start: int, stop: int) -> None:
            bufs = self._take()
            try:
                rc = lib.ivm_run(len(p.code), code, prm, len(p.const_row), crow, clo, chi,
                                 len(p.load_row), lrow, lsrc, lstep, ilo, ihi, olo, ohi, n,
                                 start, stop, self.chunk, bufs[0].ctypes.data,
                                 bufs[1].ctypes.data, k)
            finally:
                self._give(bufs)
            if rc != 0:
                errors.append(rc)

        n_threads = max(1, min(self.threads, n // max(self.min_boxes, 1)))
        if n_threads == 1:
            run(0, n)
        else:
            per = math.ceil(math.ceil(n / n_threads) / self.chunk) * self.chunk
            bounds = [(s, min(n, s + per)) for s in range(0, n, per)]
            workers = [threading.Thread(target=run, args=b) for b in bounds[1:]]
            for w in workers:
                w.start()
            try:
                run(*bounds[0])
            finally:
                for w in workers:
                    w.join()
        if errors:
            raise RuntimeError(f"interval VM rejected its program (code {errors[0]})")
        return out_lo, out_hi
