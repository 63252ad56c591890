"""What the cache folder can vouch for (issue 22 §6): only what this user's motionspec
computed for that very name.

A well-formed entry is not enough: a tape of another graph copied under this key, a
library swapped for another's, a re-check marker written by hand or copied from another
user's cache are rebuilt or replayed, never used; a folder copied from another user
(another key) vouches for nothing; ``verify`` never reads a marker at all.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import stat
from pathlib import Path

import casadi as ca
import pytest
from typer.testing import CliRunner

from motionspec import cache
from motionspec.cli import app
from motionspec.errors import NotCertifiedError
from motionspec.sip import kernels

needs_cc = pytest.mark.skipif(cache.compiler() is None, reason="no C compiler")


@pytest.fixture
def user(monkeypatch, tmp_path) -> Path:
    """A cache folder and a key file of this test's own (another user's, for the code)."""
    monkeypatch.setenv("MOTIONSPEC_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / "home" / "key"))
    return tmp_path / "cache"


def _switch_user(monkeypatch, tmp_path: Path, name: str) -> None:
    monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / name / "key"))


# ------------------------------------------------------------------ the key


def test_entries_are_signed_with_a_private_key_outside_the_folder(user, tmp_path) -> None:
    entry = user / "e.bin"
    cache.store(b"payload", entry)
    key = cache.key_file()
    assert key.is_file() and stat.S_IMODE(key.stat().st_mode) == 0o600
    assert stat.S_IMODE(key.parent.stat().st_mode) == 0o700
    assert not key.resolve().is_relative_to(user.resolve())
    assert cache.read(entry) == b"payload"
    size, mac = cache.signature_file(entry).read_text().split()
    assert size == "7" and len(mac) == 64  # an HMAC, not the SHA-256 of the bytes
    assert mac != hashlib.sha256(b"payload").hexdigest()


def test_an_entry_copied_under_another_name_is_not_read(user) -> None:
    cache.store(b"loose", user / "a.npz")
    for suffix in ("", ".sig"):
        shutil.copyfile(user / f"a.npz{suffix}", user / f"b.npz{suffix}")
    assert cache.read(user / "a.npz") == b"loose"
    assert cache.read(user / "b.npz") is None


def test_a_folder_copied_from_another_user_vouches_for_nothing(user, monkeypatch,
                                                              tmp_path) -> None:
    cache.store(b"theirs", user / "e.bin")
    _switch_user(monkeypatch, tmp_path, "me")
    assert cache.read(user / "e.bin") is None
    cache.store(b"mine", user / "e.bin")  # rebuilt and signed with this user's key
    assert cache.read(user / "e.bin") == b"mine"


@pytest.mark.parametrize("bad", ["readable by others", "inside the cache", "a folder"])
def test_an_unsafe_key_file_is_refused_and_nothing_is_trusted(user, monkeypatch, tmp_path,
                                                             bad) -> None:
    cache.store(b"x", user / "e.bin")
    if bad == "readable by others":
        os.chmod(cache.key_file(), 0o644)
    elif bad == "inside the cache":
        shutil.copyfile(cache.key_file(), user / "key")
        os.chmod(user / "key", 0o600)
        monkeypatch.setenv(cache.KEY_ENV, str(user / "key"))
    else:
        (tmp_path / "dir").mkdir()
        monkeypatch.setenv(cache.KEY_ENV, str(tmp_path / "dir"))
    # a fresh process's view: keys are read once per file and process
    monkeypatch.setattr(cache, "_keys", {})
    assert cache.key_problem() is not None and "\n" not in cache.key_problem()
    assert cache.read(user / "e.bin") is None
    with pytest.raises(OSError):
        cache.store(b"y", user / "f.bin")


# ------------------------------------------------------------------ libraries


def _fn(scale: float) -> ca.Function:
    z = ca.SX.sym("z", 4)
    return ca.Function("f", [z], [ca.vertcat(scale * ca.sin(z[0]) * z[1], z[2] ** 2),
                                  z[3] ** 2 + z[0]])


Z = [0.3, 2.0, 1.5, -1.0]


@needs_cc
def test_a_library_swapped_or_from_another_user_is_rebuilt(user, monkeypatch,
                                                           tmp_path) -> None:
    strict = kernels.build_kernels(_fn(1.0), "always")
    loose = kernels.build_kernels(_fn(100.0), "always")
    assert strict.compiled and loose.compiled
    (a, b) = sorted(user.glob("kernels_*.so"), key=lambda p: p.stat().st_mtime)
    # the loose task's library and its signature copied under the strict task's name
    for suffix in ("", ".sig"):
        shutil.copyfile(Path(f"{b}{suffix}"), Path(f"{a}{suffix}"))
    assert kernels.cached_value(_fn(1.0)) is None
    again = kernels.build_kernels(_fn(1.0), "always")
    assert again.compiled and not again.cached  # compiled anew, not loaded
    assert float(again.value(Z)[0][0]) == pytest.approx(math.sin(0.3) * 2.0)
    # another user's key: every library is rebuilt, none loaded
    _switch_user(monkeypatch, tmp_path, "other")
    assert cache.load_library(a, ca.external) is None
    theirs = kernels.build_kernels(_fn(1.0), "always")
    assert theirs.compiled and not theirs.cached


def test_a_library_is_loaded_from_a_private_copy_of_the_checked_bytes(user) -> None:
    cache.store(b"\x7fELF not really", user / "lib.so")
    opened: list[str] = []
    assert cache.load_library(user / "lib.so", lambda p: opened.append(p) or p) is not None
    (path,) = opened
    assert not Path(path).resolve().is_relative_to(user.resolve())
    assert Path(path).read_bytes() == b"\x7fELF not really"
    assert stat.S_IMODE(Path(path).parent.stat().st_mode) == 0o700


# ------------------------------------------------------------------ re-check markers


def _widened(doc: dict, factor: float) -> dict:
    import copy

    doc = copy.deepcopy(doc)
    params = doc["inflate"]["parameters"]
    for p in params:
        o = p["optimal"]
        p["lower"], p["upper"] = o - factor * (o - p["lower"]), o + factor * (p["upper"] - o)
    for p in doc["box"]["parameters"]:
        p["lower"], p["upper"] = params[p["tie"]]["lower"], params[p["tie"]]["upper"]
    return doc


def _marker_of(path: Path, monkeypatch, refused: bool) -> Path:
    """The marker path the re-check of box file ``path`` reads."""
    from motionspec.replan import Replanner

    seen: list[Path] = []
    read = cache.read

    def spy(p: Path) -> bytes | None:
        if p.parent.name == "rechecks":
            seen.append(p)
        return read(p)

    with monkeypatch.context() as m:
        m.setattr(cache, "read", spy)
        if refused:
            with pytest.raises(NotCertifiedError):
                Replanner.from_file(path)
        else:
            Replanner.from_file(path)
    (marker,) = seen
    return marker


def test_a_forged_or_copied_marker_does_not_make_replan_accept_a_widened_box(
        kick_box: Path, monkeypatch, tmp_path) -> None:
    """In the session's cache (its tapes are built: a fresh folder would rebuild them all),
    removing what it adds."""
    from motionspec.result import read_json

    genuine = _marker_of(kick_box, monkeypatch, refused=False)
    assert cache.read(genuine) is not None  # replayed (now or before) and signed
    # beside the original's folder, so that its relative paths still resolve
    wide = kick_box.parent.parent / f"tampered-trust-{tmp_path.name}" / "widened.json"
    wide.parent.mkdir()
    wide.write_text(json.dumps(_widened(read_json(kick_box), 10.0)), encoding="utf-8")
    # A replay here means the marker was not trusted: the stub stands for one that fails
    # (the real replay of this box fails too, test_false_certificates; it takes seconds).
    import motionspec.recheck

    def replayed(*_a, **_k):
        raise ValueError("replayed")

    monkeypatch.setattr(motionspec.recheck, "replay", replayed)
    marker = _marker_of(wide, monkeypatch, refused=True)
    try:
        _forge_and_check(marker, genuine, wide, monkeypatch, tmp_path)
    finally:
        for p in (marker, cache.signature_file(marker)):
            p.unlink(missing_ok=True)


def _forge_and_check(marker: Path, genuine: Path, wide: Path, monkeypatch,
                     tmp_path: Path) -> None:
    from motionspec.replan import Replanner

    claim = json.dumps({"pieces": 1, "seconds": 0.0, "largest_bound": -1.0}).encode()
    forgeries = {
        # well formed, with the old size + SHA-256 sidecar anyone can compute
        "checksummed": lambda: (marker.write_bytes(claim), cache.signature_file(marker)
                                .write_text(f"{len(claim)} {hashlib.sha256(claim).hexdigest()}")
                                ),
        # the genuine marker of the certified box, copied under the widened box's name
        "copied": lambda: [shutil.copyfile(Path(f"{genuine}{s}"), Path(f"{marker}{s}"))
                           for s in ("", ".sig")],
        # signed, but by another user (a cache folder copied or shared from elsewhere)
        "another user's": lambda: _signed_by_other(monkeypatch, tmp_path, claim, marker),
    }
    for forge in forgeries.values():
        forge()
        with pytest.raises(NotCertifiedError, match="replayed"):
            Replanner.from_file(wide)
    # the control: the same marker signed with this user's key is what replan trusts
    cache.store(claim, marker)
    assert Replanner.from_file(wide).recheck.cached

    # verify never reads a marker, not even a genuine one: it replays (the real replay),
    # and refuses
    reads: list[Path] = []
    read = cache.read
    monkeypatch.setattr(cache, "read", lambda p: reads.append(p) or read(p))
    run = CliRunner().invoke(app, ["verify", str(wide), "--box-motions", "2", "--samples",
                                   "2000"])
    assert run.exit_code == 1, run.stdout
    assert "certified: false" in run.stdout
    assert not [p for p in reads if p.parent.name == "rechecks"]


def _signed_by_other(monkeypatch, tmp_path: Path, data: bytes, marker: Path) -> None:
    with monkeypatch.context() as m:
        _switch_user(m, tmp_path, "other")
        cache.store(data, marker)
    assert cache.read(marker) is None
