"""``motionspec show``: figures (matplotlib, Agg) and a self-contained HTML report of a result.

>>> from motionspec.show import show
>>> show("plan.json", folder="figures", html="report.html")  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

from motionspec.show.figures import close, figure_files, figures, load
from motionspec.show.report import report_html

__all__ = ["show"]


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
