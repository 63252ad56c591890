"""Safe YAML reading: hostile files are refused fast, in bounded memory, with file:line errors.

What is refused, and why:

* anything that is not a regular file (a FIFO would block ``open`` forever, ``/dev/zero``
  would never end) -- checked with ``os.stat`` *before* opening;
* files over a size limit (1 MiB by default), non UTF-8 bytes;
* anchors and aliases: an alias bomb is a few lines of text that expand to billions of nodes,
  and ``jsonschema`` walking it hangs even when PyYAML shares the objects;
* nesting deeper than 64 levels, checked while composing (before Python objects exist);
  the composer recurses, and PyYAML's C loader segfaults on deep input, so only the
  pure-Python :class:`yaml.SafeLoader` machinery is used;
* duplicate mapping keys (PyYAML silently keeps the last one), non-string keys, explicit tags,
  NaN and infinity, YAML 1.1 octal (``010``) and base-60 (``1:30``) numbers.

Numbers follow YAML 1.2 rather than PyYAML's YAML 1.1: ``1e-8`` is a float, not a string.

Besides the data, the loader returns a :class:`LineMap` from key paths (tuples of keys and
list indices, as in ``jsonschema``'s ``error.absolute_path``) to 1-based line numbers.
"""

from __future__ import annotations

import math
import os
import re
import stat
from collections.abc import Iterable
from typing import Any

import yaml
from yaml.events import (
    AliasEvent,
    DocumentStartEvent,
    MappingEndEvent,
    MappingStartEvent,
    ScalarEvent,
    SequenceEndEvent,
    SequenceStartEvent,
    StreamEndEvent,
)
from yaml.nodes import ScalarNode

from motionspec.errors import Origin, SpecError

__all__ = [
    "MAX_BYTES",
    "MAX_DEPTH",
    "MAX_NODES",
    "LineMap",
    "decode_utf8",
    "format_path",
    "load_yaml_file",
    "load_yaml_text",
    "read_regular_file",
]

MAX_BYTES = 1 << 20
MAX_DEPTH = 64
MAX_NODES = 100_000

Key = str | int
KeyPath = tuple[Key, ...]

_TAG = "tag:yaml.org,2002:"
# YAML 1.2 core schema floats; PyYAML (YAML 1.1) reads "1e-8" and "1.0e5" as strings.
_FLOAT_12 = re.compile(r"^[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?$")
_OCTAL_11 = re.compile(r"^[-+]?0[0-7_]+$")
_PLAIN_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
_ELIDED: Any = object()


class LineMap(dict[KeyPath, int]):
    """Key path -> 1-based line of that key (mapping) or item (sequence); ``()`` is the root."""

    def line_of(self, path: Iterable[Key]) -> int | None:
        """The line of ``path``, or of its nearest ancestor that has one."""
        path = tuple(path)
        while path:
            line = self.get(path)
            if line is not None:
                return line
            path = path[:-1]
        return self.get(())


def format_path(path: Iterable[Key]) -> str:
    """``("equalities", 1, "value", "x")`` -> ``"equalities[1].value.x"``.

    Keys that are not plain identifiers (``ball.x``) are bracketed so the path stays
    unambiguous: ``targets['ball.x']``.
    """
    path = tuple(path)
    if len(path) > 12:  # a path 64 levels deep would swamp the one-line message
        path = (*path[:4], _ELIDED, *path[-2:])
    out = ""
    for key in path:
        if key is _ELIDED:
            out += "..."
        elif isinstance(key, int):
            out += f"[{key}]"
        elif _PLAIN_KEY.match(key):
            out += f".{key}" if out and not out.endswith("...") else key
        else:
            out += f"[{key!r}]"
    return out


def _display(path: str | os.PathLike[str]) -> str:
    return os.fspath(path)


def read_regular_file(
    path: str | os.PathLike[str], *, what: str = "file", max_bytes: int = MAX_BYTES
) -> bytes:
    """The bytes of ``path``, refusing anything but an existing regular file of <= max_bytes.

    The type is checked with ``os.stat`` before opening, because opening a FIFO blocks until
    a writer appears; ``O_NONBLOCK`` and an ``fstat`` of the open descriptor cover a file
    swapped for a FIFO or device in between.
    """
    shown = Origin(_display(path))
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise SpecError(shown, f"{what} not found", "check the path") from None
    except NotADirectoryError:
        raise SpecError(
            shown, f"{what} not found (a parent is not a directory)", "check the path"
        ) from None
    except OSError as exc:
        raise SpecError(shown, f"cannot read {what}: {exc.strerror}", "check the path") from None
    _check_regular(info, shown, what, max_bytes)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    flags |= getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError as exc:
        raise SpecError(shown, f"cannot open {what}: {exc.strerror}", "check the path") from None
    try:
        _check_regular(os.fstat(fd), shown, what, max_bytes)
        chunks: list[bytes] = []
        left = max_bytes + 1  # one byte more than allowed tells "grew past the limit"
        while left > 0:
            chunk = os.read(fd, min(left, 1 << 16))
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as exc:
        raise SpecError(shown, f"cannot read {what}: {exc.strerror}", "check the file") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > max_bytes:
        raise SpecError(shown, f"{what} is larger than {_size(max_bytes)}", _size_fix(what))
    return data


def _size(n: int) -> str:
    return f"{n // (1 << 20)} MiB" if n % (1 << 20) == 0 else f"{n} bytes"


def _size_fix(what: str) -> str:
    return f"check the path (a {what} is a few kB of text)"


def _check_regular(info: os.stat_result, shown: Origin, what: str, max_bytes: int) -> None:
    mode = info.st_mode
    if stat.S_ISDIR(mode):
        raise SpecError(
            shown, f"{what} is a directory", "give the path of a file inside it"
        )
    if not stat.S_ISREG(mode):
        kind = (
            "a FIFO" if stat.S_ISFIFO(mode)
            else "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode)
            else "a socket" if stat.S_ISSOCK(mode)
            else "an unusual file"
        )
        raise SpecError(shown, f"{what} is {kind}, not a regular file", "give a regular file")
    if info.st_size > max_bytes:
        raise SpecError(
            shown,
            f"{what} is {info.st_size} bytes, over the {_size(max_bytes)} limit",
            _size_fix(what),
        )


def decode_utf8(data: bytes, file: str, what: str = "file") -> str:
    """``data`` as text; a leading BOM is dropped. Errors name the line of the bad byte."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise SpecError(
            Origin(file, line),
            f"{what} is not UTF-8 text (byte 0x{data[exc.start]:02x})",
            "save the file as UTF-8",
        ) from None
    return text.removeprefix("\ufeff")


class _Builder:
    """Pulls parser events and builds plain Python data directly, one document only.

    Composition and construction are one pass so every check (depth, keys, tags, aliases)
    happens before any oversized or hostile structure exists in memory.
    """

    def __init__(
        self, text: str, file: str, *, max_depth: int, max_nodes: int, allow_nonfinite: bool
    ) -> None:
        self.file = file
        self.max_depth = max_depth
        self.max_nodes = max_nodes
        self.allow_nonfinite = allow_nonfinite
        self.nodes = 0
        self.lines = LineMap()
        self.path: list[Key] = []  # where the parser is, for errors raised inside PyYAML
        self.loader = yaml.SafeLoader(text)  # pure Python; never the C loader

    def fail(self, mark: Any, problem: str, fix: str) -> SpecError:
        line = None if mark is None else mark.line + 1
        return SpecError(Origin(self.file, line, format_path(self.path)), problem, fix)

    def build(self) -> Any:
        loader = self.loader
        try:
            loader.get_event()  # StreamStart
            if loader.check_event(StreamEndEvent):
                return None
            event = loader.get_event()
            assert isinstance(event, DocumentStartEvent)
            self.lines[()] = event.start_mark.line + 1
            data = self.node(depth=0)
            loader.get_event()  # DocumentEnd
            if not loader.check_event(StreamEndEvent):
                event = loader.peek_event()
                raise self.fail(
                    event.start_mark,
                    "a second YAML document ('---') is not allowed",
                    "keep one document per file",
                )
            return data
        finally:
            loader.dispose()

    def node(self, depth: int) -> Any:
        loader = self.loader
        event = loader.peek_event()
        self.nodes += 1
        if self.nodes > self.max_nodes:
            raise self.fail(
                event.start_mark,
                f"more than {self.max_nodes} YAML nodes",
                "this is not a spec file; check the path",
            )
        if isinstance(event, AliasEvent) or getattr(event, "anchor", None) is not None:
            raise self.fail(
                event.start_mark,
                "YAML anchors and aliases (&name, *name) are not allowed",
                "write the value out in full",
            )
        tag = getattr(event, "tag", None)
        if tag is not None and tag != "!":
            raise self.fail(
                event.start_mark,
                f"YAML tag {tag.replace(_TAG, '!!')!r} is not allowed",
                "remove the tag; quote the value if it must be a string",
            )
        if isinstance(event, ScalarEvent):
            loader.get_event()
            return self.scalar(event)
        if depth >= self.max_depth:
            raise self.fail(
                event.start_mark,
                f"nesting deeper than {self.max_depth} levels",
                "flatten the structure",
            )
        if isinstance(event, SequenceStartEvent):
            loader.get_event()
            items: list[Any] = []
            while not loader.check_event(SequenceEndEvent):
                index = len(items)
                self.path.append(index)
                self.lines[tuple(self.path)] = loader.peek_event().start_mark.line + 1
                items.append(self.node(depth + 1))
                self.path.pop()
            loader.get_event()
            return items
        if isinstance(event, MappingStartEvent):
            loader.get_event()
            mapping: dict[str, Any] = {}
            while not loader.check_event(MappingEndEvent):
                key_event = loader.peek_event()
                key = self.key()
                if key in mapping:
                    self.path.append(key)
                    raise self.fail(
                        key_event.start_mark,
                        f"duplicate key {key!r}",
                        "remove one of the two (YAML would silently keep the last)",
                    )
                self.path.append(key)
                self.lines[tuple(self.path)] = key_event.start_mark.line + 1
                mapping[key] = self.node(depth + 1)
                self.path.pop()
            loader.get_event()
            return mapping
        raise self.fail(event.start_mark, f"unexpected YAML event {event}", "check the syntax")

    def key(self) -> str:
        event = self.loader.peek_event()
        if not isinstance(event, ScalarEvent):
            raise self.fail(
                event.start_mark,
                "a mapping key must be a plain string, not a list or mapping",
                "use a string key",
            )
        key = self.node(depth=0)
        if not isinstance(key, str):
            shown = event.value or "(empty)"
            raise self.fail(
                event.start_mark,
                f"key {shown!r} is read as {_yaml_type(key)}, not a string",
                f"quote it: '{event.value}':",
            )
        return key

    def scalar(self, event: ScalarEvent) -> Any:
        value = event.value
        mark = event.start_mark
        if event.style is not None:  # quoted or block scalar: always a string
            return value
        tag = self.loader.resolve(ScalarNode, value, event.implicit)
        if tag == _TAG + "str" and _FLOAT_12.match(value):
            tag = _TAG + "float"
        numeric = tag in (_TAG + "int", _TAG + "float")
        if numeric and (":" in value or _OCTAL_11.match(value)):
            raise self.fail(
                mark,
                f"{value!r} is a YAML 1.1 octal or base-60 number",
                "write a plain decimal number, or quote it for a string",
            )
        node = ScalarNode(tag, value, mark, event.end_mark)
        constructor = self.loader.construct_yaml_float
        try:
            if tag == _TAG + "int":
                return self.loader.construct_yaml_int(node)
            if tag == _TAG + "float":
                number = constructor(node)
                if not self.allow_nonfinite and not math.isfinite(number):
                    raise self.fail(mark, f"{value!r} is not a finite number",
                                    "write a finite number")
                return number
        except ValueError:  # e.g. an integer with more digits than Python converts
            raise self.fail(mark, f"number {value[:20]!r}... is too long",
                            "write a shorter number") from None
        if tag == _TAG + "bool":
            return self.loader.construct_yaml_bool(node)
        if tag == _TAG + "null":
            return None
        # str, and timestamps/merge/value markers: kept as the text written, since spec
        # data is JSON-like and "<<" without anchors means nothing.
        return value


def _yaml_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    return "an integer" if isinstance(value, int) else "a number"


def load_yaml_text(
    text: str,
    file: str,
    *,
    max_depth: int = MAX_DEPTH,
    max_nodes: int = MAX_NODES,
    allow_nonfinite: bool = False,
) -> tuple[Any, LineMap]:
    """Parse one YAML (or JSON) document; ``file`` is only used in error messages."""
    # The YAML reader refuses these too, but with a character offset instead of a line.
    bad = yaml.reader.Reader.NON_PRINTABLE.search(text)
    if bad is not None:
        line = text[: bad.start()].count("\n") + 1
        raise SpecError(
            Origin(file, line),
            f"character U+{ord(bad.group()):04X} is not allowed in YAML",
            "remove control characters (is this a binary file?)",
        )
    builder = _Builder(
        text, file, max_depth=max_depth, max_nodes=max_nodes, allow_nonfinite=allow_nonfinite
    )
    try:
        data = builder.build()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "invalid YAML"
        problem = " ".join(problem.split())
        where = f" at column {mark.column + 1}" if mark is not None else ""
        raise builder.fail(
            mark,
            f"invalid YAML: {problem}",
            f"check the indentation, quoting and brackets{where}",
        ) from None
    except yaml.YAMLError as exc:
        raise SpecError(
            Origin(file, None, format_path(builder.path)),
            f"invalid YAML: {' '.join(str(exc).split())}",
            "check the syntax",
        ) from None
    except RecursionError:  # cannot happen below max_depth, but never crash on input
        raise SpecError(Origin(file), "nesting too deep", "flatten the structure") from None
    return data, builder.lines


def load_yaml_file(
    path: str | os.PathLike[str],
    what: str = "task file",
    *,
    max_bytes: int = MAX_BYTES,
    max_depth: int = MAX_DEPTH,
    max_nodes: int = MAX_NODES,
    allow_nonfinite: bool = False,
) -> tuple[Any, LineMap]:
    """Read and parse ``path`` safely: ``(data, lines)``; every problem is a SpecError.

    ``what`` names the file in messages ("task file", "robot file", "result file").
    """
    shown = _display(path)
    data = read_regular_file(path, what=what, max_bytes=max_bytes)
    text = decode_utf8(data, shown, what)
    return load_yaml_text(
        text, shown, max_depth=max_depth, max_nodes=max_nodes, allow_nonfinite=allow_nonfinite
    )

