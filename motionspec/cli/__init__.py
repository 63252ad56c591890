"""The ``motionspec`` command line: parse, call the API, print.

Every expected failure is a :class:`MotionspecError`: it is printed as one line on stderr and
the process exits with the error's code (2 for bad input, 1 for a failed solve).

This module holds the typer app and :func:`main`; the commands are in one module per group
(:mod:`~motionspec.cli.inputs`, :mod:`~motionspec.cli.planning`,
:mod:`~motionspec.cli.replanning`, :mod:`~motionspec.cli.results`), the helpers they share in
:mod:`~motionspec.cli.terminal`, :mod:`~motionspec.cli.paths` and :mod:`~motionspec.cli.values`.
"""

from __future__ import annotations

import typer

from motionspec.cli.inputs import examples, terms, validate
from motionspec.cli.planning import inflate, plan, verify
from motionspec.cli.replanning import atlas, reach, replan
from motionspec.cli.results import export, show, simulate

__all__ = ["app", "main"]

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
    help="Plan humanoid motions certified safe over continuous time, and re-plan them fast.",
)

# Registered here, in the order ``motionspec --help`` lists them.
for command in (validate, terms, plan, inflate, verify, export, replan, reach, atlas, simulate,
                show, examples):
    app.command()(command)


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``python -m motionspec``; returns the exit code.

    Runs the app exactly as the ``motionspec`` script does (standalone mode: usage errors and
    ``--help`` handled by typer), and turns its ``SystemExit`` into a return value.
    """
    try:
        app(args=argv)
    except SystemExit as exc:
        code = exc.code
        if code is None:
            return 0
        return code if isinstance(code, int) else 1
    return 0
