"""What every command does at the terminal: one-line errors and warnings on stderr (CasADi's
own lines left out), a progress spinner, Ctrl-C that stops before anything is written."""

from __future__ import annotations

import sys
import warnings
from contextlib import contextmanager
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape

from motionspec.errors import MotionspecError

# soft_wrap: plain lines are never broken at the console width (tables still fit it), so a
# message stays one line and a path in it stays whole.
# No markup by default: joint and frame names such as tau[left_hip_yaw_joint] are printed as
# they are (rich would read the brackets as tags and drop them); styled lines opt in and escape.
# emoji=False: rich would render "task.yaml:100: ..." as "task.yaml💯 ..." (":100:" is an
# emoji code), which breaks the file:line of an error message.
_SETTINGS = {"highlight": False, "soft_wrap": True, "markup": False, "emoji": False}


class _Console:
    """A rich console made afresh on each use: a Console reads the terminal width
    (``COLUMNS``) when it is built, and one built at import would keep the width of
    whichever caller imported the CLI first (another test, a host program)."""

    def __init__(self, stderr: bool) -> None:
        self._stderr = stderr

    def __getattr__(self, name: str):
        return getattr(Console(stderr=self._stderr, **_SETTINGS), name)


_err = _Console(stderr=True)
_out = _Console(stderr=False)


def _fail(exc: MotionspecError) -> None:
    # Escaped: a message may quote text in brackets (a fix such as pip install
    # 'motionspec[robots]'), which rich would otherwise take for markup and drop.
    _err.print(f"[bold red]error:[/] {escape(str(exc))}", soft_wrap=True, markup=True)
    raise typer.Exit(exc.exit_code)


def _warn_line(message: Warning | str, category: type[Warning], filename: str, lineno: int,
               file: Any = None, line: str | None = None) -> None:
    """A warning as one line on stderr (Python's default adds the source line that raised it)."""
    _err.print(f"[yellow]warning:[/] {escape(' '.join(str(message).split()))}", soft_wrap=True,
               markup=True)


class _WithoutCasadi:
    """``sys.stderr`` less CasADi's own lines (``CasADi - <date> WARNING(...)``): CasADi
    writes its warnings (a NaN or inf met while evaluating a function, a solver that
    stopped) through Python's ``sys.stderr``, one line each, and every case they describe
    reaches the user as motionspec's own one-line message and exit code."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream
        self._line = ""

    def write(self, text: str) -> int:
        self._line += text
        *lines, self._line = self._line.split("\n")
        for line in lines:
            if not line.startswith("CasADi - "):
                self._stream.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        if self._line and not "CasADi - ".startswith(self._line[:9]):
            self._stream.write(self._line)
            self._line = ""
        self._stream.flush()

    def finish(self) -> None:
        """Write what is left of an unfinished line, unless it is CasADi's."""
        if self._line and not self._line.startswith("CasADi - "):
            self._stream.write(self._line)
        self._line = ""
        self._stream.flush()

    def __getattr__(self, name: str) -> Any:  # isatty, fileno, encoding, ...
        return getattr(self._stream, name)


@contextmanager
def _errors():
    stderr = sys.stderr
    sys.stderr = filtered = _WithoutCasadi(stderr)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warn_line
            try:
                yield
            except MotionspecError as exc:
                _fail(exc)
    finally:
        filtered.finish()
        sys.stderr = stderr


@contextmanager
def _interruptible():
    """Ctrl-C (SIGINT) ends the block with KeyboardInterrupt (exit 130), whatever CasADi
    did with it: a solver can swallow the interrupt raised in its callbacks and report a
    failed solve, or go on. Yields ``stop()``, to call before writing anything: it raises
    if a SIGINT came, so nothing is written after one."""
    from motionspec.sip.ipopt import interrupts_seen

    with interrupts_seen() as seen:
        def stop() -> None:
            if seen:
                raise KeyboardInterrupt

        try:
            yield stop
        except Exception:
            if seen:  # the failure is the interrupt's doing, not the input's
                raise KeyboardInterrupt from None
            raise
        stop()


@contextmanager
def _progress(quiet: bool):
    """A spinner on stderr while long work runs; yields a ``say(message)`` callable."""
    if quiet or not _err.is_terminal:
        def say(msg: str) -> None:
            if not quiet:
                _err.print(f"[dim]{escape(msg)}...[/]", markup=True)
        yield say
        return
    with _err.status("starting") as status:
        yield lambda msg: status.update(f"{escape(msg)}...")
