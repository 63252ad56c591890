"""``motionspec show``: figures (matplotlib, Agg) and a self-contained HTML report of a result.

>>> from motionspec.show import show
>>> show("plan.json", folder="figures", html="report.html")  # doctest: +SKIP

The report's 3D view is meshcat's static page (:mod:`motionspec.show.scene`);
:func:`serve_live` serves the same scene on meshcat's local server. :func:`show_atlas`
draws an atlas folder's coverage map (:mod:`motionspec.show.atlas`).
"""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

from motionspec.show.atlas import show_atlas
from motionspec.show.figures import close, figure_files, figures, load
from motionspec.show.report import report_html

__all__ = ["serve_live", "show", "show_atlas"]


def show(result: str | Path, folder: str | Path | None = None, html: str | Path | None = None,
         reach: str | Path | None = None, sim: str | Path | None = None) -> list[Path]:
    """Write the figures of ``result`` into ``folder`` (PNG and SVG) and/or the report
    ``html``; returns the files written. ``sim``: a ``motionspec simulate -o`` report of
    ``result``, drawn as the ``simulation`` figure (CoP against the ZMP, sole tilt).

    Everything is rendered before anything is written, then written all or none
    (:func:`motionspec.result.atomic_write_files`): a failure leaves no partial figure set.
    """
    from motionspec.result import atomic_write_files

    data = load(result, reach, sim=sim)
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


def serve_live(result: str | Path, reach: str | Path | None = None, port: int | None = None,
               say: Callable[[str], None] | None = None) -> None:
    """Serve the 3D view of ``result`` on meshcat's server until interrupted (Ctrl-C).

    The server (:mod:`motionspec.show.live`, a child process ended on the way out) listens
    on 127.0.0.1 only: its web page on ``port`` (default: the first free port from 7000; a
    port in use is a one-line :class:`SpecError`), its ZMQ socket from 6000.
    """
    from motionspec.errors import SpecError
    from motionspec.show.scene import serve

    if Path(result).is_dir():
        raise SpecError(f"{result}", "--live draws one result file, not an atlas folder",
                        "pass one of the atlas's box files")
    data = load(result, reach)
    server = subprocess.Popen([sys.executable, "-m", "motionspec.show.live",
                               "" if port is None else str(port)],
                              stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True)
    try:
        urls: dict[str, str] = {}
        assert server.stdout is not None
        for line in server.stdout:
            key, _, value = line.strip().partition("=")
            urls[key] = value
            if key == "error" or "web_url" in urls:
                break
        if "web_url" not in urls:
            where = f"port {port}" if port is not None else "a port from 7000"
            raise SpecError("--port", f"meshcat's server cannot listen on 127.0.0.1 {where} "
                            f"({urls.get('error', 'it exited')})",
                            "pick a free port with --port, or leave it out")
        serve(data, urls["zmq_url"])
        if say is not None:
            say(f"serving the 3D view at {urls['web_url']} (127.0.0.1 only); Ctrl-C to stop")
        # A plain kill (SIGTERM) ends the server too: through the finally clause below.
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
        server.wait()
    finally:
        if server.poll() is None:
            server.terminate()
            server.wait(timeout=10)
