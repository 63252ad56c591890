"""Files inside installed Python distributions: robot data published as pip packages.

Some robot descriptions are pip packages that hold data only: ``example-robot-data`` installs
its URDFs and meshes under a ``cmeel.prefix/share/...`` folder of site-packages and has no
importable module. A robot file names such a file by distribution and path, and the file is
found through the distribution's own record of what it installed
(:func:`importlib.metadata.distribution`, its ``files`` and ``locate_file``), never by
guessing where site-packages is. ``path`` is matched against the *end* of each recorded path,
so a robot file need not spell out the packager's prefix (which cmeel has changed before).

Nothing here reads YAML or raises spec errors: callers turn a :class:`PackagedFileError` into
a one-line message that names their own file and field.
"""

from __future__ import annotations

import difflib
import hashlib
import importlib.metadata as metadata
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from motionspec.errors import PackagedFileError

__all__ = ["PackagedFile", "PackagedFileError", "sha256_of"]

#: How many candidate files an error message lists.
_LISTED = 4


@dataclass(frozen=True)
class PackagedFile:
    """A file shipped by an installed Python distribution.

    ``distribution`` is the name pip installs (``example-robot-data``); ``path`` the file's
    path inside what the distribution installed, written with ``/`` and matched against the
    end of the recorded paths; ``extra`` the motionspec extra that installs the distribution
    (``robots``), so the error for a missing distribution can say which command fixes it.
    """

    distribution: str
    path: str
    extra: str | None = None

    @property
    def install_command(self) -> str:
        """The pip command that installs the distribution (through the extra when known)."""
        if self.extra:
            return f"pip install 'motionspec[{self.extra}]'"
        return f"pip install '{self.distribution}'"

    def version(self) -> str | None:
        """The installed distribution's version, or None when it is not installed."""
        try:
            return metadata.version(self.distribution)
        except metadata.PackageNotFoundError:
            return None

    def locate(self) -> Path:
        """The absolute path of the file; :class:`PackagedFileError` when it is not there."""
        try:
            dist = metadata.distribution(self.distribution)
        except metadata.PackageNotFoundError:
            raise PackagedFileError(
                f"the Python distribution {self.distribution!r} that holds it is not installed",
                self.install_command,
            ) from None
        recorded = dist.files
        if recorded is None:  # installed without a RECORD: nothing says where its files are
            raise PackagedFileError(
                f"{self.distribution} {dist.version} does not record its installed files",
                f"reinstall it: pip install --force-reinstall '{self.distribution}'",
            )
        want = PurePosixPath(self.path).parts
        found = [f for f in recorded if f.parts[-len(want):] == want]
        if len(found) > 1:
            shown = ", ".join(str(f) for f in found[:_LISTED])
            raise PackagedFileError(
                f"{self.path!r} matches {len(found)} files of {self.distribution}: {shown}",
                "give more of the path",
            )
        if not found:
            raise PackagedFileError(
                f"{self.distribution} {dist.version} has no file {self.path!r}",
                f"fix the path{_closest(self.path, recorded)}",
            )
        path = Path(dist.locate_file(found[0])).resolve()
        if not path.is_file():
            raise PackagedFileError(
                f"{self.distribution} {dist.version} records {found[0]} but it is missing "
                f"({path})",
                f"reinstall it: pip install --force-reinstall '{self.distribution}'",
            )
        return path


def _closest(path: str, recorded: list[PurePosixPath]) -> str:
    """``"; closest: a, b"``: the recorded files most like ``path`` ("" if none is), each
    written as a robot file would (as many trailing parts as ``path`` has).

    Only files of the same suffix are compared when there are any.
    """
    want = PurePosixPath(path)
    suffix = want.suffix
    pool = [f for f in recorded if suffix and f.suffix == suffix] or list(recorded)
    depth = len(want.parts)
    tails = sorted({"/".join(f.parts[-depth:]) for f in pool})
    close = difflib.get_close_matches(want.as_posix(), tails, n=_LISTED, cutoff=0.4)
    if not close:
        return ""
    return f"; closest: {', '.join(close)} (of {len(pool)} {suffix or ''} files)".replace(
        "  ", " ")


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file's bytes (result files record the URDF they were planned with)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
