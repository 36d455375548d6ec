"""``python -m mesg.cli``."""

from mesg.cli import entry

entry()
