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


def build_kernels(value: ca.Function, mode: str = "auto") -> Kernels:
    """The kernels of ``value``: compiled (``auto``/``always``) or interpreted (``never``)."""
    start = time.perf_counter()
    value = ca.Function(NAMES[0], [value.sx_in(0)], value.call([value.sx_in(0)]),
                        value.name_in(), value.name_out())
    compiler = _compiler() if mode in ("auto", "always") else None
    if compiler is None:
        if mode == "always":
            raise SolveError("solver.compile is 'always' but no C compiler was found; install "
                             "gcc (or set CC) or use solver.compile: auto")
        jac, grad, hess = _derivatives(value)
        return Kernels(value, jac, grad, hess, False, False, time.perf_counter() - start)

    library = cache_dir() / f"kernels_{_key(value)}.so"
    if library.exists():
        return Kernels(value, *_load(library)[1:], True, True, time.perf_counter() - start)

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
        library.parent.mkdir(parents=True, exist_ok=True)
        # Copy next to the target, then rename: a concurrent reader never sees half a file.
        staging = library.with_name(f".{library.name}.{os.getpid()}")
        shutil.copyfile(built, staging)
        os.replace(staging, library)
    return Kernels(value, *_load(library)[1:], True, False, time.perf_counter() - start)
