"""The reproduction report: figures, ``summary.json``, ``report.md``, ``report.html``.

:func:`write_report` renders a :class:`~mesg.reproduction.Reproduction` into a folder.
Every file is written atomically. The HTML is one self-contained file that opens
offline: interactive plots of every figure drawn by the embedded plotly.js
(:mod:`mesg.report.interactive`), the sortable claims table linked to the figures
(:mod:`mesg.report.page`), each figure's PNG as the static fallback, styles inline.
"""

from mesg.report.writer import (
    claims_markdown_table,
    summary_document,
    write_report,
)

__all__ = ["claims_markdown_table", "summary_document", "write_report"]
