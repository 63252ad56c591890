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
miss starts a detached process that compiles the library into the cache (atomically, as
below) while this run solves with the interpreted kernels, which give the same X; the next
run loads the library. The background process ends by itself within :data:`COMPILE_SECONDS`.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from motionspec.errors import SolveError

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


def cache_dir() -> Path:
    """Where compiled kernels are kept: ``$MOTIONSPEC_CACHE`` or the XDG cache folder."""
    env = os.environ.get("MOTIONSPEC_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motionspec"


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


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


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
    value = _named(value)
    library = _library(cache_dir(), value)
    if not _intact(library):
        return None
    try:
        return _load(library)[0]
    except RuntimeError:
        return None


def _load(library: Path) -> tuple[ca.Function, ...]:
    return tuple(ca.external(name, str(library)) for name in NAMES)


class CacheWarning(UserWarning):
    """The kernel cache cannot be used; the kernels run interpreted (slower, same results)."""


def _digest_file(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def _fingerprint(data: bytes) -> str:
    """``"<size> <sha256>"`` of a library's bytes, as written beside it."""
    return f"{len(data)} {hashlib.sha256(data).hexdigest()}"


def _intact(library: Path) -> bool:
    """Whether ``library`` is a regular file whose size and hash are the ones recorded.

    A truncated library would be mapped by dlopen and kill the process with SIGBUS on first
    use, and an empty one makes CasADi raise: neither may reach :func:`ca.external`.
    """
    return _read_intact(library) is not None


def _read_intact(path: Path) -> bytes | None:
    """The bytes of ``path`` if it is a regular file whose size and hash are the ones
    recorded beside it, else None: the bytes checked are the bytes returned, so a caller
    that parses them cannot see a concurrent writer's file."""
    try:
        if not path.is_file():
            return None
        recorded = _digest_file(path).read_text(encoding="ascii").split()
        if len(recorded) != 2 or recorded[0] != str(path.stat().st_size):
            return None  # cheap check first: no hashing of a file of the wrong size
        data = path.read_bytes()
        return data if _fingerprint(data).split() == recorded else None
    except (OSError, UnicodeDecodeError):
        return None


def _writable(folder: Path) -> str | None:
    """None when files can be created in ``folder`` (made if missing), else why not.

    Probed by creating a file, not with os.access: root passes every access check, and a
    read-only mount is only seen by trying.
    """
    if folder.exists() and not folder.is_dir():
        return "it is not a folder"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe.", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def _publish(data: bytes, target: Path) -> None:
    """Write ``data`` to ``target`` through a temporary file and a rename, so that a
    concurrent reader sees either no file or all of it."""
    fd, staging = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(staging, target)
    except BaseException:
        Path(staging).unlink(missing_ok=True)
        raise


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
    # Its own process group, killed whole on the way out (timeout, Ctrl-C, SIGALRM): killing
    # only the driver would leave cc1 running, unbounded.
    proc = subprocess.Popen([compiler, *CFLAGS, str(source), "-o", str(built), "-lm"],
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, process_group=0)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"the compiler ran longer than {timeout:.0f} s"
    finally:
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    if proc.returncode != 0:
        return err[-300:]
    return built.read_bytes()


def _store(data: bytes, library: Path) -> None:
    """Publish a library, then its digest: a reader that finds a library without a matching
    digest rebuilds it rather than trusting it."""
    _publish(data, library)
    _publish(f"{_fingerprint(data)}\n".encode("ascii"), _digest_file(library))


def _lock_file(library: Path) -> Path:
    return library.with_name(library.name + ".building")


def _take_lock(library: Path) -> bool:
    """Claim the background compile of ``library``; False when another run holds a claim
    younger than :data:`COMPILE_SECONDS` (it is compiling the same library now)."""
    lock = _lock_file(library)
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            try:
                age = time.time() - lock.stat().st_mtime
            except FileNotFoundError:
                continue  # released meanwhile: try again
            if age < COMPILE_SECONDS + 60.0:
                return False
            # Its process was killed before it could clean up: the claim and its staging
            # folder are stale.
            for staging in library.parent.glob(f".{library.stem}.*"):
                if staging.is_dir():
                    shutil.rmtree(staging, ignore_errors=True)
            lock.unlink(missing_ok=True)
            continue
        os.close(fd)
        return True
    return False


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
        # Its own session and no inherited descriptors: a terminal's Ctrl-C, a test runner
        # or a pipe reader waiting for EOF never waits for it (it ends by itself).
        proc = subprocess.Popen(
            [sys.executable, "-m", "motionspec.sip.kernels", str(staging), str(library)],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            close_fds=True, start_new_session=True)
    except (OSError, RuntimeError):
        lock.unlink(missing_ok=True)
        return None
    # Reaped when it ends, so that a long-lived caller (a test session, the atlas) keeps no
    # zombie; a daemon thread, which never holds this process's exit.
    threading.Thread(target=proc.wait, name=f"reap-{proc.pid}", daemon=True).start()
    return proc.pid


def _background_main(staging: Path, library: Path) -> int:
    """The detached compile: derivatives, C, compiler, publish; always ends within
    :data:`COMPILE_SECONDS`, removing its staging folder and its claim."""
    deadline = time.monotonic() + COMPILE_SECONDS
    # Lowest priority (the compiler inherits it): the run that started it solves on the
    # same cores, and the library only matters for the next run. Its own session is its
    # own scheduler autogroup on Linux, where a process's nice value counts only inside
    # its group: the group's nice is set too.
    with contextlib.suppress(OSError):
        os.nice(19)
    with contextlib.suppress(OSError), open("/proc/self/autogroup", "w") as group:
        group.write("19")

    def _expire(_signum: int, _frame: object) -> None:
        raise TimeoutError

    signal.signal(signal.SIGALRM, _expire)
    signal.signal(signal.SIGTERM, _expire)  # a kill cleans up too (compiler, claim, staging)
    signal.alarm(int(COMPILE_SECONDS) + 30)  # a hang outside the compiler ends here too
    try:
        compiler = _compiler()
        if compiler is None or _intact(library):
            return 0
        value = ca.Function.load(str(staging / "value.casadi"))
        built = _compile((value, *_derivatives(value)), compiler, staging, library.name,
                         timeout=max(1.0, deadline - time.monotonic()))
        if isinstance(built, str):
            return 1
        _store(built, library)
        return 0
    except (OSError, RuntimeError, TimeoutError):
        return 1
    finally:
        signal.alarm(0)
        shutil.rmtree(staging, ignore_errors=True)
        _lock_file(library).unlink(missing_ok=True)


def build_kernels(value: ca.Function, mode: str = "auto", background: bool = False,
                  progress: Callable[[str], None] | None = None) -> Kernels:
    """The kernels of ``value``: compiled (``auto``/``always``) or interpreted (``never``).

    A cached library is used only when its size and SHA-256 match the ones written beside
    it (else it is rebuilt). With ``auto``, a cache folder that cannot be written is a
    :class:`CacheWarning` and the kernels run interpreted; with ``always`` it is an error.
    With ``auto`` and ``background``, a missing library is compiled by a detached process
    (see the module's docstring) and these kernels run interpreted; ``always`` compiles
    here and waits. ``progress`` hears what is compiled and about how long it takes.
    """
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    value = _named(value)
    compiler = _compiler() if mode in ("auto", "always") else None
    if compiler is None:
        if mode == "always":
            raise SolveError("solver.compile is 'always' but no C compiler was found; install "
                             "gcc (or set CC) or use solver.compile: auto")
        return _interpreted(value, start)

    folder = cache_dir()
    library = _library(folder, value)
    if _intact(library):
        try:
            return Kernels(value, *_load(library)[1:], True, True, time.perf_counter() - start)
        except RuntimeError:
            pass  # intact bytes CasADi still refuses (another platform's file): rebuild
    # Checked before the derivatives and the compiler, which take minutes on a large task.
    problem = _writable(folder)
    if problem is None and library.exists() and not library.is_file():
        problem = f"{library.name} is not a regular file"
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
            _store(built, library)
        except OSError as exc:
            # The folder was writable a moment ago (disk full, removed): use this build once.
            warnings.warn(f"kernel cache {folder}: cannot store {library.name} "
                          f"({exc.strerror or exc}); it is compiled again next run",
                          CacheWarning, stacklevel=2)
            once = Path(tmp) / library.name
            return Kernels(value, *_load(once)[1:], True, False, time.perf_counter() - start)
    return Kernels(value, *_load(library)[1:], True, False, time.perf_counter() - start)


if __name__ == "__main__":  # the detached compile of _start_background
    sys.exit(_background_main(Path(sys.argv[1]), Path(sys.argv[2])))
