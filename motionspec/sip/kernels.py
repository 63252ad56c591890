"""The per-instant kernels of the NLP, compiled to C and cached on disk.

Everything IPOPT evaluates is built from four functions of one instant's
``z = [q; dq/ds; d2q/ds2; T]``: the pointwise values with the cost integrand, the Jacobian
of the values, the gradient of the cost and the Hessian of ``lam . values + mu * cost``.
They are all the function evaluation there is (the rest is constant matrices), so they are
what gets compiled: C code from CasADi, built with the system compiler, kept under a hash
of the value function so a second run of the same task skips the symbolic derivatives, the
code generation and the compiler. Without a compiler the same functions run interpreted.

The first run of a task need not wait for the compiler (a minute or more for a large task,
against a few seconds for the whole plan once compiled): with ``background=True`` a cache
miss starts a detached process that compiles the library into the cache (atomically and
signed: :mod:`motionspec.cache`) while this run solves with the interpreted kernels, which
give the same X; the next run loads the library. The background process ends by itself
within :data:`COMPILE_SECONDS`.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from motionspec import cache
from motionspec.cache import CacheWarning, cache_dir
from motionspec.errors import SolveError

# cache_dir and CacheWarning live in motionspec.cache; re-exported for existing callers.
__all__ = ["NAMES", "CacheWarning", "Kernels", "build_kernels", "cache_dir", "cached_value",
           "estimate_seconds"]

NAMES = ("pointwise", "pointwise_jac", "pointwise_grad", "pointwise_hess")
CFLAGS = ("-O1", "-fPIC", "-shared")
# A background compile kills its compiler and ends after this long (a compile that takes
# longer on a loaded machine is abandoned: the next run starts another), so nothing it
# leaves running (CI, a test suite) outlives it by more than this.
COMPILE_SECONDS = 1800.0
# Code generation and gcc -O1 throughput, SX instructions per second on one core (the HOAP-3
# kick: about 250,000 instructions in 60-90 s on an idle 2-core machine); only for the
# "about N s" of the progress line.
INSTRUCTIONS_PER_SECOND = 3500.0


@dataclass(frozen=True)
class Kernels:
    """The four per-instant functions and how they were obtained."""

    # z -> (values, cost); kept as SX even when compiled, so that CasADi can still
    # differentiate g and f where IPOPT's interface asks for it (final multipliers).
    value: ca.Function
    jac: ca.Function  # z -> d values / d z
    grad: ca.Function  # z -> d cost / d z
    hess: ca.Function  # (z, lam, mu) -> d2 (lam . values + mu cost) / d z2
    compiled: bool
    cached: bool
    seconds: float
    # Pid of the detached process compiling the library while these (interpreted) kernels
    # run, when this call started one; the next run loads what it publishes.
    background: int | None = None


def _derivatives(value: ca.Function, cse: bool = True
                 ) -> tuple[ca.Function, ca.Function, ca.Function]:
    """Jacobian, cost gradient and Hessian of ``value``.

    ``cse=False`` for interpreted kernels: on the HOAP-3 kick common subexpression
    elimination removes only 3-5 % of the instructions but takes 90 % of the derivatives'
    time (about 8 of 9 s), which an interpreted first run would wait for.
    """
    same = ca.cse if cse else (lambda e: e)
    z = ca.SX.sym("z", value.size1_in(0))
    values, cost = value(z)
    lam = ca.SX.sym("lam", values.numel())
    mu = ca.SX.sym("mu")
    jac = ca.Function(NAMES[1], [z], [same(ca.jacobian(values, z))])
    grad = ca.Function(NAMES[2], [z], [same(ca.gradient(cost, z))])
    hess = ca.hessian(ca.dot(lam, values) + mu * cost, z)[0]
    return jac, grad, ca.Function(NAMES[3], [z, lam, mu], [same(hess)])


def estimate_seconds(functions: tuple[ca.Function, ...]) -> float:
    """Roughly how long generating and compiling ``functions`` takes on one idle core."""
    return sum(f.n_instructions() for f in functions) / INSTRUCTIONS_PER_SECOND


def _key(value: ca.Function) -> str:
    h = hashlib.sha256()
    h.update(value.serialize().encode())
    h.update(ca.__version__.encode())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:24]


def _library(folder: Path, value: ca.Function) -> Path:
    """Where the library of ``value`` (as :func:`_named` gives it) is cached in ``folder``."""
    return folder / f"kernels_{_key(value)}.so"


def _named(value: ca.Function) -> ca.Function:
    """``value`` under the library's first name: the key and the C are made from this."""
    return ca.Function(NAMES[0], [value.sx_in(0)], value.call([value.sx_in(0)]),
                       value.name_in(), value.name_out())


def cached_value(value: ca.Function) -> ca.Function | None:
    """The compiled ``value`` from an intact cached library, or None (nothing is built).

    Sampling a motion at hundreds of instants (margins, the weights of a box) runs the same
    C as the NLP, about 5x faster than CasADi's interpreter and with the same values.
    """
    loaded = _load(_library(cache.cache_dir(), _named(value)))
    return None if loaded is None else loaded[0]


def _load(library: Path) -> tuple[ca.Function, ...] | None:
    """The four functions of a signed library (from a private copy of the checked bytes:
    :func:`motionspec.cache.load_library`), or None."""
    return cache.load_library(library, _external)


def _external(path: str) -> tuple[ca.Function, ...]:
    return tuple(ca.external(name, path) for name in NAMES)


def _interpreted(value: ca.Function, start: float, why: str | None = None) -> Kernels:
    if why is not None:
        warnings.warn(f"{why}; the NLP kernels run interpreted (slower, same results)",
                      CacheWarning, stacklevel=3)
    jac, grad, hess = _derivatives(value, cse=False)
    return Kernels(value, jac, grad, hess, False, False, time.perf_counter() - start)


def _compile(functions: tuple[ca.Function, ...], compiler: str, folder: Path, name: str,
             timeout: float | None = None) -> bytes | str:
    """The shared library of ``functions`` built in ``folder``, or the compiler's error."""
    gen = ca.CodeGenerator("kernels.c", {"with_header": False})
    for fun in functions:
        gen.add(fun)
    source = Path(gen.generate(str(folder) + os.sep))
    built = folder / name
    code, err = cache.run_compiler([compiler, *CFLAGS, str(source), "-o", str(built), "-lm"],
                                   timeout)
    if code != 0:
        return err
    return built.read_bytes()


def _lock_file(library: Path) -> Path:
    return library.with_name(library.name + ".building")


def _take_lock(library: Path) -> bool:
    """Claim the background compile of ``library``; False when another run holds a claim
    younger than :data:`COMPILE_SECONDS` (it is compiling the same library now)."""
    def stale() -> None:  # its process was killed before it could clean up
        for staging in library.parent.glob(f".{library.stem}.*"):
            if staging.is_dir():
                shutil.rmtree(staging, ignore_errors=True)

    return cache.claim(_lock_file(library), COMPILE_SECONDS + 60.0, stale)


def _start_background(value: ca.Function, library: Path) -> int | None:
    """Start the detached compile of ``value``'s kernels into ``library``; its pid, or None
    when another run is already compiling it or the process cannot be started."""
    if not _take_lock(library):
        return None
    lock = _lock_file(library)
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{library.stem}.", dir=library.parent))
        # Only the value function travels (a fraction of a second to save); the child takes
        # the derivatives itself, exactly as a foreground build does, so that both give
        # the same library.
        value.save(str(staging / "value.casadi"))
    except (OSError, RuntimeError):
        lock.unlink(missing_ok=True)
        return None
    pid = cache.spawn_detached("motionspec.sip.kernels", [str(staging), str(library)])
    if pid is None:
        shutil.rmtree(staging, ignore_errors=True)
        lock.unlink(missing_ok=True)
    return pid


def _background_main(staging: Path, library: Path) -> int:
    """The detached compile: derivatives, C, compiler, publish; always ends within
    :data:`COMPILE_SECONDS`, removing its staging folder and its claim."""
    def work(deadline: float) -> int:
        compiler = cache.compiler()
        if compiler is None or cache.intact(library):
            return 0
        value = ca.Function.load(str(staging / "value.casadi"))
        built = _compile((value, *_derivatives(value)), compiler, staging, library.name,
                         timeout=max(1.0, deadline - time.monotonic()))
        if isinstance(built, str):
            return 1
        cache.store(built, library)
        return 0

    def cleanup() -> None:
        shutil.rmtree(staging, ignore_errors=True)
        _lock_file(library).unlink(missing_ok=True)

    return cache.detached_main(work, COMPILE_SECONDS, cleanup)


def build_kernels(value: ca.Function, mode: str = "auto", background: bool = False,
                  progress: Callable[[str], None] | None = None) -> Kernels:
    """The kernels of ``value``: compiled (``auto``/``always``) or interpreted (``never``).

    A cached library is used only when it is signed with this user's key for its name
    (:mod:`motionspec.cache`; else it is rebuilt), and is loaded from a private copy of the
    bytes checked. With ``auto``, a cache folder that cannot be written is a
    :class:`CacheWarning` and the kernels run interpreted; with ``always`` it is an error.
    With ``auto`` and ``background``, a missing library is compiled by a detached process
    (see the module's docstring) and these kernels run interpreted; ``always`` compiles
    here and waits. ``progress`` hears what is compiled and about how long it takes.
    """
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    value = _named(value)
    compiler = cache.compiler() if mode in ("auto", "always") else None
    if compiler is None:
        if mode == "always":
            raise SolveError("solver.compile is 'always' but no C compiler was found; install "
                             "gcc (or set CC) or use solver.compile: auto")
        return _interpreted(value, start)

    folder = cache.cache_dir()
    library = _library(folder, value)
    # None also for signed bytes CasADi still refuses (another platform's file): rebuild
    if (loaded := _load(library)) is not None:
        return Kernels(value, *loaded[1:], True, True, time.perf_counter() - start)
    # Checked before the derivatives and the compiler, which take minutes on a large task.
    problem = cache.writable(folder)
    if problem is None and library.exists() and not library.is_file():
        problem = f"{library.name} is not a regular file"
    if problem is None and (unsigned := cache.key_problem()) is not None:
        problem = unsigned
    if problem is not None:
        why = f"kernel cache {folder} cannot be written ({problem})"
        if mode == "always":
            raise SolveError(f"solver.compile is 'always' but the {why}; set MOTIONSPEC_CACHE "
                             "to a writable folder")
        return _interpreted(value, start, f"{why}; set MOTIONSPEC_CACHE to a writable folder")

    if background and mode == "auto":
        jac, grad, hess = _derivatives(value, cse=False)
        eta = estimate_seconds((value, jac, grad, hess))
        pid = _start_background(value, library)
        if pid is None:
            say(f"another run is compiling these kernels into {folder}; this one runs them "
                "interpreted (same results)")
        else:
            say(f"compiling the kernels in the background into {folder} (about {eta:.0f} s "
                f"on an idle core, pid {pid}); this run solves with interpreted kernels "
                "(same results), the next loads the compiled ones")
        return Kernels(value, jac, grad, hess, False, False, time.perf_counter() - start, pid)

    jac, grad, hess = _derivatives(value)
    say(f"compiling the kernels into {folder}: first run of this task, about "
        f"{estimate_seconds((value, jac, grad, hess)):.0f} s on an idle core")
    with tempfile.TemporaryDirectory() as tmp:
        built = _compile((value, jac, grad, hess), compiler, Path(tmp), library.name)
        if isinstance(built, str):
            if mode == "always":
                raise SolveError(f"compiling the NLP kernels failed: {built}")
            return Kernels(value, jac, grad, hess, False, False, time.perf_counter() - start)
        try:
            cache.store(built, library)
        except OSError as exc:
            # The folder was writable a moment ago (disk full, removed): use this build once.
            warnings.warn(f"kernel cache {folder}: cannot store {library.name} "
                          f"({exc.strerror or exc}); it is compiled again next run",
                          CacheWarning, stacklevel=2)
    # The bytes just compiled are the bytes run (a private copy: whatever happens to the
    # cache folder meanwhile).
    own = cache.open_private(built, library.name, _external)
    if own is None:
        raise SolveError(f"the compiled NLP kernels {library.name} cannot be loaded")
    return Kernels(value, *own[1:], True, False, time.perf_counter() - start)


if __name__ == "__main__":  # the detached compile of _start_background
    sys.exit(_background_main(Path(sys.argv[1]), Path(sys.argv[2])))
