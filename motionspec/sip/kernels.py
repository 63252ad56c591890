"""The per-instant kernels of the NLP, compiled to C and cached on disk.

Everything IPOPT evaluates is built from four functions of one instant's
``z = [q; dq/ds; d2q/ds2; T]``: the pointwise values with the cost integrand, the Jacobian
of the values, the gradient of the cost and the Hessian of ``lam . values + mu * cost``.
They are all the function evaluation there is (the rest is constant matrices), so they are
what gets compiled: C code from CasADi, built with the system compiler, kept under a hash
of the value function so a second run of the same task skips the symbolic derivatives, the
code generation and the compiler. Without a compiler the same functions run interpreted.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from motionspec.errors import SolveError

NAMES = ("pointwise", "pointwise_jac", "pointwise_grad", "pointwise_hess")
CFLAGS = ("-O1", "-fPIC", "-shared")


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


def cache_dir() -> Path:
    """Where compiled kernels are kept: ``$MOTIONSPEC_CACHE`` or the XDG cache folder."""
    env = os.environ.get("MOTIONSPEC_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motionspec"


def _derivatives(value: ca.Function) -> tuple[ca.Function, ca.Function, ca.Function]:
    z = ca.SX.sym("z", value.size1_in(0))
    values, cost = value(z)
    lam = ca.SX.sym("lam", values.numel())
    mu = ca.SX.sym("mu")
    jac = ca.Function(NAMES[1], [z], [ca.cse(ca.jacobian(values, z))])
    grad = ca.Function(NAMES[2], [z], [ca.cse(ca.gradient(cost, z))])
    hess = ca.hessian(ca.dot(lam, values) + mu * cost, z)[0]
    return jac, grad, ca.Function(NAMES[3], [z, lam, mu], [ca.cse(hess)])


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")


def _key(value: ca.Function) -> str:
    h = hashlib.sha256()
    h.update(value.serialize().encode())
    h.update(ca.__version__.encode())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()[:24]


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
    try:
        if not library.is_file():
            return False
        recorded = _digest_file(library).read_text(encoding="ascii").split()
        size = library.stat().st_size
        if len(recorded) != 2 or recorded[0] != str(size):
            return False  # cheap check first: no hashing of a file of the wrong size
        return _fingerprint(library.read_bytes()).split() == recorded
    except (OSError, UnicodeDecodeError):
        return False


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
    jac, grad, hess = _derivatives(value)
    return Kernels(value, jac, grad, hess, False, False, time.perf_counter() - start)


def build_kernels(value: ca.Function, mode: str = "auto") -> Kernels:
    """The kernels of ``value``: compiled (``auto``/``always``) or interpreted (``never``).

    A cached library is used only when its size and SHA-256 match the ones written beside
    it (else it is rebuilt). With ``auto``, a cache folder that cannot be written is a
    :class:`CacheWarning` and the kernels run interpreted; with ``always`` it is an error.
    """
    start = time.perf_counter()
    value = ca.Function(NAMES[0], [value.sx_in(0)], value.call([value.sx_in(0)]),
                        value.name_in(), value.name_out())
    compiler = _compiler() if mode in ("auto", "always") else None
    if compiler is None:
        if mode == "always":
            raise SolveError("solver.compile is 'always' but no C compiler was found; install "
                             "gcc (or set CC) or use solver.compile: auto")
        return _interpreted(value, start)

    folder = cache_dir()
    library = folder / f"kernels_{_key(value)}.so"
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

    jac, grad, hess = _derivatives(value)
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("kernels.c", {"with_header": False})
        for fun in (value, jac, grad, hess):
            gen.add(fun)
        source = Path(gen.generate(tmp + os.sep))
        built = Path(tmp) / library.name
        proc = subprocess.run([compiler, *CFLAGS, str(source), "-o", str(built), "-lm"],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            if mode == "always":
                raise SolveError(f"compiling the NLP kernels failed: {proc.stderr[-300:]}")
            return Kernels(value, jac, grad, hess, False, False, time.perf_counter() - start)
        data = built.read_bytes()
        try:
            # The library first, then its digest: a reader that finds a library without a
            # matching digest rebuilds it rather than trusting it.
            _publish(data, library)
            _publish(f"{_fingerprint(data)}\n".encode("ascii"), _digest_file(library))
        except OSError as exc:
            # The folder was writable a moment ago (disk full, removed): use this build once.
            warnings.warn(f"kernel cache {folder}: cannot store {library.name} "
                          f"({exc.strerror or exc}); it is compiled again next run",
                          CacheWarning, stacklevel=2)
            return Kernels(value, *_load(built)[1:], True, False, time.perf_counter() - start)
    return Kernels(value, *_load(library)[1:], True, False, time.perf_counter() - start)
