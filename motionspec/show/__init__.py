"""``motionspec show``: figures (matplotlib, Agg) and a self-contained HTML report of a result.

>>> from motionspec.show import show
>>> show("plan.json", folder="figures", html="report.html")  # doctest: +SKIP

The report's 3D view is meshcat's static page (:mod:`motionspec.show.scene`);
:func:`serve_live` serves the same scene on meshcat's local server.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from motionspec.show.figures import close, figure_files, figures, load
from motionspec.show.report import report_html

__all__ = ["serve_live", "show"]


def show(result: str | Path, folder: str | Path | None = None, html: str | Path | None = None,
         reach: str | Path | None = None) -> list[Path]:
    """Write the figures of ``result`` into ``folder`` (PNG and SVG) and/or the report
    ``html``; returns the files written.

    Everything is rendered before anything is written, then written all or none
    (:func:`motionspec.result.atomic_write_files`): a failure leaves no partial figure set.
    """
    from motionspec.result import atomic_write_files

    data = load(result, reach)
    figs = figures(data)
    try:
        files: dict[Path, bytes] = {}
        if folder is not None:
            files |= figure_files(figs, Path(folder))
        if html is not None:
            files[Path(html)] = report_html(data).encode("utf-8")
        atomic_write_files(files, "figures and report")
        return list(files)
    finally:
        close(figs)


def serve_live(result: str | Path, reach: str | Path | None = None,
               say: Callable[[str], None] | None = None) -> None:
    """Serve the 3D view of ``result`` on meshcat's local server until Ctrl-C.

    meshcat's server listens on 127.0.0.1 only, on the first free ports from 7000 (web)
    and 6000 (ZMQ); it is a child process that meshcat ends when this process exits.
    """
    from motionspec.errors import SpecError
    from motionspec.show.scene import serve

    if Path(result).is_dir():
        raise SpecError(f"{result}", "--live draws one result file, not an atlas folder",
                        "pass one of the atlas's box files")
    data = load(result, reach)
    try:
        vis = serve(data)
    except (OSError, RuntimeError) as exc:
        raise SpecError("--live", f"meshcat's server did not start ({' '.join(str(exc).split())})",
                        "check that ports 6000 and 7000 onwards on 127.0.0.1 can be bound") from exc
    if say is not None:
        say(f"serving the 3D view at {vis.url()} (loopback only); Ctrl-C to stop")
    while True:
        time.sleep(3600)
