"""``motionspec show``: figures (matplotlib, Agg) and a self-contained HTML report of a result.

>>> from motionspec.show import show
>>> show("plan.json", folder="figures", html="report.html")  # doctest: +SKIP
"""

from __future__ import annotations

from pathlib import Path

from motionspec.show.figures import close, figures, load, write_figures
from motionspec.show.report import write_report

__all__ = ["show"]


def show(result: str | Path, folder: str | Path | None = None, html: str | Path | None = None,
         reach: str | Path | None = None) -> list[Path]:
    """Write the figures of ``result`` into ``folder`` (PNG and SVG) and/or the report
    ``html``; returns the files written."""
    data = load(result, reach)
    figs = figures(data)
    try:
        written: list[Path] = []
        if folder is not None:
            written += write_figures(figs, Path(folder))
        if html is not None:
            write_report(data, Path(html))
            written.append(Path(html))
        return written
    finally:
        close(figs)
