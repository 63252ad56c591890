"""The cache folder: where it is, how entries are stored, read back, signed and compiled.

Everything motionspec keeps between runs (the NLP kernel libraries of :mod:`motionspec.sip`,
the interval machine and the interval tapes of :mod:`motionspec.interval`, the replays of
box certificates of :mod:`motionspec.recheck`) goes through this module, which depends on
nothing else of motionspec but :mod:`motionspec.errors`: the interval engine can use it
without importing what sits above it.

Threat model, and why entries are signed
----------------------------------------
The cache folder is not trusted: it may be shared (a cluster's file system, a folder several
users point ``MOTIONSPEC_CACHE`` at), copied from another machine, or written by anyone who
can write there. A checksum beside an entry only detects damage: whoever writes a
well-formed tape of a looser problem, a marker saying a widened box replayed, or a library
that computes anything can write its checksum too. What an entry must prove is that *this
user's motionspec computed it for this name*. Two ways were weighed:

* content addressing (the name is a digest the entry must reproduce from its content)
  would mean rebuilding the content to check it: a tape's VM program from its graph, a
  library's machine code from its C source, a replay from the certificate. That is the work
  the cache exists to skip, and a compiled library cannot be reproduced bit for bit anyway;
* a per-user secret key signs every entry: an HMAC-SHA256 of the entry's file name and
  bytes, written beside it (``<entry>.sig``: size and HMAC). Checking costs one pass of
  SHA-256 over the bytes (as the checksum did) and vouches for content and name together,
  so an entry copied under another name, an entry from a cache signed with another key
  (another user, another machine, a folder copied from elsewhere) and an entry written by
  hand are all rebuilt, never used.

This module takes the second. The key (32 random bytes) lives *outside* the cache folder, in
``$MOTIONSPEC_KEY_FILE`` (default ``$XDG_CONFIG_HOME/motionspec/cache.key``, i.e.
``~/.config/motionspec/cache.key``), created on first use with mode 0600 in a 0700 folder;
a key file inside the cache folder, not a regular file, owned by another user or readable
by group or others is refused (as ssh refuses a private key), and without a usable key
nothing is read from or written to the cache: everything is rebuilt, as with an unwritable
folder. Out of scope: whoever can read the key file or run code as the user (they could
change motionspec itself).

Libraries are authenticated like every entry, and since a file that was checked can be
replaced before ``dlopen`` opens it by name, the checked bytes themselves are what is loaded:
:func:`load_library` writes them to a private copy (a 0700 folder of this process, removed
at exit) and opens that.

Processes on other machines (Dask workers of ``motionspec atlas`` with ``--scheduler``)
sharing one cache folder need the same key to reuse each other's entries: point
``MOTIONSPEC_KEY_FILE`` at a copy of it (mode 0600) on each machine. A worker with another
key is sound, only slower: it rebuilds what it cannot verify. The workers of a
``LocalCluster`` inherit the environment of the user who started it: the same key file.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import hmac
import os
import secrets
import shutil
import signal
import stat
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from motionspec.errors import CacheWarning

__all__ = [
    "KEY_ENV",
    "CacheWarning",
    "cache_dir",
    "claim",
    "compiler",
    "detached_main",
    "intact",
    "key_file",
    "key_problem",
    "load_library",
    "open_private",
    "publish",
    "read",
    "run_compiler",
    "signature_file",
    "spawn_detached",
    "store",
    "writable",
]

#: The environment variable naming the key file (default: see :func:`key_file`).
KEY_ENV = "MOTIONSPEC_KEY_FILE"
_KEY_BYTES = 32
# What the HMAC covers besides the entry: a version, so that a later layout cannot be
# confused with this one.
_DOMAIN = b"motionspec cache entry 1\0"

T = TypeVar("T")


def cache_dir() -> Path:
    """Where cached entries are kept: ``$MOTIONSPEC_CACHE`` or the XDG cache folder."""
    env = os.environ.get("MOTIONSPEC_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "motionspec"


def compiler() -> str | None:
    """The C compiler the cached libraries are built with: ``$CC`` when set (and nothing
    else: a user who names a compiler means that one), else ``cc`` or ``gcc``; None when
    there is none (the callers then run interpreted)."""
    named = os.environ.get("CC")
    if named:
        return shutil.which(named)
    return shutil.which("cc") or shutil.which("gcc")


# ------------------------------------------------------------------ the key


def key_file() -> Path:
    """Where the secret key that signs cache entries is kept: ``$MOTIONSPEC_KEY_FILE``, or
    ``cache.key`` in the XDG config folder (``~/.config/motionspec``)."""
    env = os.environ.get(KEY_ENV)
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or Path.home() / ".config"
    return Path(base) / "motionspec" / "cache.key"


# One read per key file and process: the key does not change under a running process (and
# reading it for every entry would cost a stat and a read each).
_keys: dict[str, bytes] = {}
_keys_lock = threading.Lock()


def _key() -> bytes | None:
    """This user's key, created on first use; None when it cannot be used, in which case
    nothing in the cache is trusted (:func:`key_problem` says why)."""
    return _load_key()[0]


def key_problem() -> str | None:
    """None when entries can be signed and checked, else why not (one line, with the fix)."""
    problem = _load_key()[1]
    if not problem:
        return None
    return f"cache key {key_file()} cannot be used ({problem}; set {KEY_ENV} to a file of " \
           "your own)"


def _load_key() -> tuple[bytes | None, str]:
    path = key_file()
    with _keys_lock:
        key = _keys.get(str(path))
        if key is not None:
            return key, ""
        key, problem = _read_or_create_key(path)
        if key is not None:
            _keys[str(path)] = key
        return key, problem


def _read_or_create_key(path: Path) -> tuple[bytes | None, str]:
    """(key, "") or (None, why not)."""
    try:
        resolved = path.resolve()
        if resolved.is_relative_to(cache_dir().resolve()):
            # Whoever can write the cache folder could then write the key too.
            return None, "it is inside the cache folder"
        if not path.exists():
            _create_key(path)
        fd = os.open(path, os.O_RDONLY)
        try:
            st = os.fstat(fd)
            if not stat.S_ISREG(st.st_mode):
                return None, "not a regular file"
            if hasattr(os, "getuid") and st.st_uid != os.getuid():
                return None, "owned by another user"
            if st.st_mode & 0o077:
                return None, f"mode {stat.S_IMODE(st.st_mode):o}: readable by others; " \
                             "chmod 600 it"
            text = os.read(fd, 4 * _KEY_BYTES + 2)
        finally:
            os.close(fd)
        key = bytes.fromhex(text.decode("ascii").strip())
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        return None, getattr(exc, "strerror", None) or str(exc)
    if len(key) < _KEY_BYTES:
        return None, "too short"
    return key, ""


def _create_key(path: Path) -> None:
    """Write a new key atomically (a link, which fails if another process won the race:
    then that key is the one read)."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    fd, staging = tempfile.mkstemp(prefix=".key.", dir=path.parent)  # mode 0600
    try:
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(secrets.token_hex(_KEY_BYTES) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        with contextlib.suppress(FileExistsError):
            os.link(staging, path)
    finally:
        Path(staging).unlink(missing_ok=True)


def _mac(key: bytes, name: str, data: bytes) -> str:
    return hmac.new(key, _DOMAIN + name.encode() + b"\0" + data, hashlib.sha256).hexdigest()


# ------------------------------------------------------------------ entries


def signature_file(path: Path) -> Path:
    """The sidecar of an entry: ``"<size> <HMAC-SHA256 of its name and bytes>"``."""
    return path.with_name(path.name + ".sig")


def read(path: Path) -> bytes | None:
    """The bytes of entry ``path`` if it is a regular file signed with this user's key for
    this name, else None (rebuild it). The bytes checked are the bytes returned, so a caller
    that parses them cannot see a concurrent writer's file."""
    try:
        if not path.is_file():
            return None
        recorded = signature_file(path).read_text(encoding="ascii").split()
        if len(recorded) != 2 or recorded[0] != str(path.stat().st_size):
            return None  # cheap check first: no hashing of a file of the wrong size
        key = _key()
        if key is None:
            return None
        data = path.read_bytes()
        if len(data) != int(recorded[0]):
            return None
        return data if hmac.compare_digest(_mac(key, path.name, data), recorded[1]) else None
    except (OSError, UnicodeDecodeError, ValueError):
        return None


def intact(path: Path) -> bool:
    """Whether :func:`read` would return the bytes of ``path``."""
    return read(path) is not None


def publish(data: bytes, target: Path) -> None:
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


def store(data: bytes, path: Path) -> None:
    """Publish an entry, then its signature: a reader that finds an entry without a
    matching signature rebuilds it rather than trusting it. Raises :class:`OSError` when it
    cannot be written, or when there is no usable key (an unsigned entry would be no use)."""
    key = _key()
    if key is None:
        raise OSError(f"no usable cache key ({key_file()})")
    path.parent.mkdir(parents=True, exist_ok=True)
    publish(data, path)
    publish(f"{len(data)} {_mac(key, path.name, data)}\n".encode("ascii"),
            signature_file(path))


def writable(folder: Path) -> str | None:
    """None when entries can be created in ``folder`` (made if missing), else why not.

    Probed by creating a file, not with os.access: root passes every access check, and a
    read-only mount is only seen by trying. (Whether entries can be signed is
    :func:`key_problem`.)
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


# ------------------------------------------------------------------ libraries

_private: dict[int, Path] = {}


def _private_dir() -> Path:
    """This process's folder of loaded libraries (0700, removed at exit). Per pid: a forked
    child (a Dask worker) makes its own, and never removes its parent's."""
    pid = os.getpid()
    if pid not in _private:
        folder = Path(tempfile.mkdtemp(prefix="motionspec-lib-"))
        _private[pid] = folder

        def remove() -> None:
            if os.getpid() == pid:
                shutil.rmtree(folder, ignore_errors=True)

        atexit.register(remove)
    return _private[pid]


def load_library(path: Path, open_: Callable[[str], T]) -> T | None:
    """``open_(private copy)`` of the signed library ``path``, or None when it is not
    signed (or ``open_`` raises OSError/RuntimeError: another platform's file).

    What is opened is a private copy of the bytes that were checked, so a library swapped
    in the cache folder after the check is never mapped; the copy stays for the process
    (a library is mapped from its file, and CasADi may open it again by name).
    """
    data = read(path)
    return None if data is None else open_private(data, path.name, open_)


def open_private(data: bytes, name: str, open_: Callable[[str], T]) -> T | None:
    """``open_(path)`` of a private copy of library bytes ``data`` (named after ``name``),
    kept for the process; None when ``open_`` raises OSError/RuntimeError."""
    stem, dot, suffix = name.rpartition(".")
    fd, copy = tempfile.mkstemp(prefix=(stem or name) + ".", suffix=dot + suffix if stem
                                else "", dir=_private_dir())
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return open_(copy)
    except (OSError, RuntimeError):
        Path(copy).unlink(missing_ok=True)
        return None


# ------------------------------------------------------------------ locks and background work


def claim(lock: Path, max_age: float, stale: Callable[[], None] | None = None) -> bool:
    """Create ``lock`` exclusively; False when another process holds a claim younger than
    ``max_age`` s. An older claim is a process killed before it could clean up: ``stale``
    (its leftovers' removal) runs, and the claim is taken over."""
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            try:
                age = time.time() - lock.stat().st_mtime
            except FileNotFoundError:
                continue  # released meanwhile: try again
            if age < max_age:
                return False
            if stale is not None:
                stale()
            lock.unlink(missing_ok=True)
            continue
        os.close(fd)
        return True
    return False


def spawn_detached(module: str, args: list[str]) -> int | None:
    """Start ``python -m module args`` detached: its own session and no inherited
    descriptors, so that a terminal's Ctrl-C, a test runner or a pipe reader waiting for EOF
    never waits for it. Its pid, or None when it cannot be started."""
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *args], stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, close_fds=True,
            start_new_session=True)
    except OSError:
        return None
    # Reaped when it ends, so that a long-lived caller (a test session, the atlas) keeps no
    # zombie; a daemon thread, which never holds this process's exit.
    threading.Thread(target=proc.wait, name=f"reap-{proc.pid}", daemon=True).start()
    return proc.pid


def detached_main(work: Callable[[float], int], seconds: float, cleanup: Callable[[], None]
                  ) -> int:
    """Run ``work(deadline)`` as a detached background process: lowest priority, ended by
    SIGALRM after ``seconds`` (+30) and by SIGTERM, ``cleanup`` always run; its exit code
    (1 when it was ended or failed)."""
    deadline = time.monotonic() + seconds
    # Lowest priority (a compiler it starts inherits it): the run that started it works on
    # the same cores, and what it builds only matters later. Its own session is its own
    # scheduler autogroup on Linux, where a process's nice value counts only inside its
    # group: the group's nice is set too.
    with contextlib.suppress(OSError):
        os.nice(19)
    with contextlib.suppress(OSError), open("/proc/self/autogroup", "w") as group:
        group.write("19")

    def _expire(_signum: int, _frame: object) -> None:
        raise TimeoutError

    signal.signal(signal.SIGALRM, _expire)
    signal.signal(signal.SIGTERM, _expire)  # a kill cleans up too
    signal.alarm(int(seconds) + 30)  # a hang outside the work's own timeouts ends here too
    try:
        return work(deadline)
    except (OSError, RuntimeError, TimeoutError):
        return 1
    finally:
        signal.alarm(0)
        cleanup()


def run_compiler(argv: list[str], timeout: float | None, cwd: Path | None = None
                 ) -> tuple[int | None, str]:
    """Run a compiler command in its own process group, killed whole on the way out
    (timeout, Ctrl-C, SIGALRM): killing only the driver would leave cc1 running, unbounded.
    (return code, or None on timeout; the end of its error output)."""
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, process_group=0, cwd=cwd)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, f"the compiler ran longer than {timeout:.0f} s"
    finally:
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return proc.returncode, err[-300:]
