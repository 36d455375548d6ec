"""Run the command line in-process, for the CLI tests."""

from __future__ import annotations

from mesg.cli import main


def run(capsys, *args) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``mesg ARGS`` (each argument as ``str``)."""
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line(err: str, *fragments: str) -> None:
    """``err`` is one line, without a traceback or "internal error", and holds every
    fragment (the check re-declared in test_cli, test_cli_bench, test_cli_design and
    test_cli_guard: one home for them to import)."""
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err and "internal error" not in err, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
