"""Re-check a box file's certificate before anything is re-planned from it.

A box file says ``certified: true``, but a file can be edited by hand or corrupted. Its
``inflate.certificate.tree`` records the pieces (time interval x sub-box of X) the
certificate proved; :func:`recheck_box` replays exactly those pieces through a verified
backend against the task's own limits (no new search: a fraction of the inflation's time)
and refuses the box unless every piece is proven. The box's bounds are the ones in the
file, so a widened box is re-proven as widened, and fails.

A replay that succeeded is remembered in the cache folder under a SHA-256 of the box
document, the problem's enclosure graph and hull rows, the backend and the motionspec
version: opening the same box again costs a hash, and the millisecond solve path stays
as it is. Any change of the file, the task, the robot or the URDF changes the key. The
marker is signed with this user's key for its name (:mod:`motionspec.cache`): anyone can
compute the name of a widened box's marker, but not its signature, so a marker written by
hand, copied under another name or from another user's cache is no proof and the box is
replayed. ``motionspec verify`` never reads markers: it always replays.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from motionspec import __version__, cache, registry
from motionspec.certification import Partition, replay
from motionspec.errors import NotCertifiedError, Origin
from motionspec.sip.problem import Problem


@dataclass(frozen=True)
class Recheck:
    """The outcome of re-checking a box: proven (always, else an error is raised)."""

    backend: str
    pieces: int
    seconds: float
    cached: bool
    largest_bound: float  # largest upper bound of value - limit over the pieces (<= 0)


def _refuse(where: str, field: str, problem: str) -> NotCertifiedError:
    name = Path(where).name
    return NotCertifiedError(Origin(where, None, field), f"{name} does not re-certify: "
                             f"{problem}", f"run motionspec verify {name}, or re-run "
                             "motionspec inflate")


def _key(problem: Problem, doc: dict[str, Any], backend: str) -> str:
    h = hashlib.sha256()
    h.update(json.dumps(doc, sort_keys=True, allow_nan=False).encode())
    fun, _ = problem.certificate_function
    h.update(fun.serialize().encode())
    for term in problem.linear:
        rows = term.linear_rows()
        for a in (rows.A, rows.lower, rows.upper):
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    h.update(f"{backend} {__version__}".encode())
    return h.hexdigest()


def recheck_box(problem: Problem, doc: dict[str, Any], x_lo: np.ndarray, x_hi: np.ndarray,
                where: str, use_cache: bool = True) -> Recheck:
    """Replay the box file's certificate over ``[x_lo, x_hi]``; raise
    :class:`NotCertifiedError` (exit 2) unless every piece is proven again."""
    cert_doc = (doc.get("inflate") or {}).get("certificate")
    if not isinstance(cert_doc, dict) or not isinstance(cert_doc.get("tree"), dict):
        raise _refuse(where, "inflate.certificate.tree", "it carries no replayable "
                      "certificate (written by an older motionspec, or edited)")
    name = cert_doc.get("backend")
    backends = registry.backends()
    if not isinstance(name, str) or name not in backends or not backends.get(name).verified:
        raise _refuse(where, "inflate.certificate.backend",
                      f"{name!r} is not a verified backend here")
    dur = problem.task.duration
    if not (dur.min <= x_lo[0] and x_hi[0] <= dur.max):
        raise _refuse(where, "inflate.parameters", "the duration leaves the task's bounds")
    key = _key(problem, doc, name)
    marker = cache.cache_dir() / "rechecks" / f"{key}.json"
    signed = cache.read(marker) if use_cache else None
    if signed is not None:
        try:
            seen = json.loads(signed)
            return Recheck(name, int(seen["pieces"]), float(seen["seconds"]), True,
                           float(seen["largest_bound"]))
        except (ValueError, KeyError, TypeError):
            pass  # a malformed marker is no proof: replay
    try:
        tree = Partition.from_dict(cert_doc["tree"])
        cert = replay(problem, x_lo, x_hi, backends.get(name)(problem,
                                                             problem.task.backend.options),
                      tree)
    except ValueError as exc:
        raise _refuse(where, "inflate.certificate.tree", str(exc)) from None
    bounds = cert.by_family()
    if not cert.certified:
        family, worst = max(bounds.items(), key=lambda kv: kv[1])
        raise _refuse(where, "inflate.certificate", f"{family} is not proven on its pieces "
                      f"(upper bound of value - limit {worst:+.3g})")
    result = Recheck(name, cert.enclosures, cert.seconds, False, max(bounds.values()))
    if use_cache:
        _remember(marker, result)
    return result


def _remember(marker: Path, result: Recheck) -> None:
    """Best effort: a cache that cannot be written only costs a replay next time."""
    text = json.dumps({"pieces": result.pieces, "seconds": result.seconds,
                       "largest_bound": result.largest_bound})
    with contextlib.suppress(OSError):
        cache.store(text.encode(), marker)
