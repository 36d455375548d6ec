"""Run the command line in-process, for the CLI tests."""

from __future__ import annotations

from mesg.cli import main


def run(capsys, *args) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``mesg ARGS`` (each argument as ``str``)."""
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err
