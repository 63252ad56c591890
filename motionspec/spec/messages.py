"""How a spec file's problems are located and worded.

:class:`FileContext` turns a key path into ``file:line: field.path``; the helpers quote
values, list choices and suggest the closest name so that every message stays one line.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from motionspec.errors import Origin, SpecError
from motionspec.spec.yaml_io import LineMap, format_path

__all__ = ["FileContext", "article", "did_you_mean", "listing", "short", "type_name"]


@dataclass
class FileContext:
    """One file being loaded: how it is shown in messages and where its keys are."""

    file: str
    lines: LineMap
    error: type[SpecError] = SpecError

    def origin(self, path: Iterable[Any]) -> Origin:
        path = tuple(path)
        return Origin(self.file, self.lines.line_of(path), format_path(path))

    def fail(self, path: Iterable[Any], problem: str, fix: str) -> SpecError:
        return self.error(self.origin(path), problem, fix)


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


def listing(choices: Iterable[str], limit: int = 12) -> str:
    items = list(choices)
    shown = ", ".join(items[:limit])
    return shown + (f", ... ({len(items)} in all)" if len(items) > limit else "") or "none"


def short(value: Any, limit: int = 40) -> str:
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


#: In this order: a bool is an int too.
_TYPE_NAMES = ((type(None), "null"), (bool, "a boolean"), (int, "an integer"),
               (float, "a number"), (str, "a string"), (list, "a list"), (dict, "a mapping"))


def type_name(value: Any) -> str:
    return next((name for kind, name in _TYPE_NAMES if isinstance(value, kind)),
                f"a {type(value).__name__}")


def article(kind: str) -> str:
    return f"an {kind}" if kind[:1] in "aeiou" else f"a {kind}"
