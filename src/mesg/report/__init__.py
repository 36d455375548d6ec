"""The reproduction report: figures, ``summary.json``, ``report.md``, ``report.html``.

:func:`write_report` renders a :class:`~mesg.reproduction.Reproduction` into a folder.
Every file is written atomically. The HTML is one self-contained file that opens
offline: interactive plots of every figure drawn by the embedded plotly.js
(:mod:`mesg.report.interactive`), the sortable claims table linked to the figures
(:mod:`mesg.report.page`), each figure's PNG as the static fallback, styles inline.
"""

from __future__ import annotations

__all__ = ["claims_markdown_table", "summary_document", "write_report"]


def __getattr__(name: str):
    # Imported on first use, so that mesg.report.workers starts a pool (mesg reproduce does
    # so first of all) without importing the writer, the figures and the analysis.
    if name in __all__:
        from mesg.report import writer

        return getattr(writer, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
