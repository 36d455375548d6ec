"""Regenerate the README's reproduction figure and claims table from the code.

Run after a change that moves a claim: ``python docs/update_readme.py``. The test
``tests/test_readme.py`` fails while the README is out of date.
"""

from __future__ import annotations

import io
import re
import sys
from pathlib import Path

import mesg
from mesg.io import write_atomic
from mesg.plots import fig4_rate_coupling
from mesg.report import claims_markdown_table
from mesg.reproduction import reproduce

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
FIGURE = ROOT / "docs" / "fig4_rate_coupling.png"
START, END = "<!-- claims:start -->", "<!-- claims:end -->"


def claims_block(rep) -> str:
    """The text the README holds between the markers."""
    return f"{START}\n{claims_markdown_table(rep)}{END}"


def replace_block(text: str, block: str) -> str:
    """``text`` with the marked block replaced by ``block``."""
    pattern = re.compile(re.escape(START) + ".*?" + re.escape(END), re.S)
    if not pattern.search(text):
        raise SystemExit(f"{README}: markers {START} ... {END} not found")
    return pattern.sub(lambda _: block, text)


def main() -> int:
    rep = reproduce(mesg.load_params())
    write_atomic(README, replace_block(README.read_text(encoding="utf-8"), claims_block(rep)))
    buffer = io.BytesIO()
    fig4_rate_coupling(rep).savefig(buffer, format="png", dpi=90, metadata={"Software": None})
    write_atomic(FIGURE, buffer.getvalue())
    print(f"updated {README.name} and {FIGURE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
