"""The reproduction report: figures, ``summary.json``, ``report.md``, ``report.html``.

:func:`write_report` renders a :class:`~mesg.reproduction.Reproduction` into a folder.
Every file is written atomically. The HTML is one self-contained file (figures as
base64 PNG, styles inline) that opens offline.
"""

from mesg.report.writer import (
    claims_markdown_table,
    summary_document,
    write_report,
)

__all__ = ["claims_markdown_table", "summary_document", "write_report"]
