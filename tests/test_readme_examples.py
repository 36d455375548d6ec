"""Every ``mesg`` command in the README and in docs/ is one the program takes as written.

* Each command line of a ``bash`` block (continuation lines joined, comments dropped) names
  a real subcommand, and each ``--option`` in it is one of that subcommand's options; a
  ``{a,b,...}`` after an option lists only values the option accepts.
* A command with no placeholder (no ``[...]``, ``{...}``, ``...``, ``|`` or ``FILE``-like
  word) parses as it stands, values and all.
* The README's "Try it" block (between ``<!-- examples:start -->`` and
  ``<!-- examples:end -->``) runs, line by line, as a user would paste it: in a scratch
  copy of the repository's layout (with ``../shared`` beside it), each line exiting 0.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shlex
from pathlib import Path

import pytest

from mesg.cli import build_parser, main

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
START, END = "<!-- examples:start -->", "<!-- examples:end -->"
# a synopsis' parts: [optional], {a,b}, ..., a|b, and FILE-like words (not a file name's
# own capitals: HP35665A_swept_sine_frf.DAT)
PLACEHOLDER = re.compile(r"\[|\{|\.\.\.|\||(?<![\w./-])[A-Z][A-Z0-9_]{2,}\b(?![\w./-])")


def _commands(text: str) -> list[str]:
    """The ``mesg`` command lines of the ``bash`` blocks of ``text``."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line.startswith("mesg "):
                commands.append(line)
    return commands


ALL = [(path.relative_to(ROOT).as_posix(), command) for path in DOCUMENTS
       for command in _commands(path.read_text(encoding="utf-8"))]


def _subparsers() -> dict:
    parser = build_parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return action.choices


SUBPARSERS = _subparsers()


def test_the_documents_have_commands():
    assert len(ALL) >= 30
    assert sum(not PLACEHOLDER.search(c) for _, c in ALL) >= 5


@pytest.mark.parametrize(("where", "command"), ALL, ids=[f"{w}:{c[:60]}" for w, c in ALL])
def test_each_option_exists_with_the_values_shown(where, command):
    words = command.split()
    name = words[1]
    if name.startswith("--"):  # mesg --help, mesg --version
        assert name in ("--help", "--version"), (where, command)
        return
    assert name in SUBPARSERS, f"{where}: {command}: no command {name!r}"
    options = SUBPARSERS[name]._option_string_actions
    for index, word in enumerate(words):
        for option in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", word):
            assert option in options, f"{where}: {command}: {name} has no {option}"
            shown = words[index + 1] if index + 1 < len(words) else ""
            choices = options[option].choices
            if choices and shown.startswith("{"):
                values = set(shown.strip("{}[]").split(","))
                assert values <= set(choices), (where, command, option, values, choices)


CONCRETE = [(w, c) for w, c in ALL if not PLACEHOLDER.search(c)]


@pytest.mark.parametrize(("where", "command"), CONCRETE,
                         ids=[f"{w}:{c[:60]}" for w, c in CONCRETE])
def test_a_concrete_command_parses_as_written(where, command):
    try:
        build_parser().parse_args(shlex.split(command)[1:])
    except SystemExit as exit_:
        pytest.fail(f"{where}: {command}: refused by the parser ({exit_.code})")


def _examples() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert START in text and END in text, "README: the examples block is missing"
    return _commands(text.split(START, 1)[1].split(END, 1)[0])


def test_the_examples_block_is_concrete():
    examples = _examples()
    assert len(examples) >= 6
    assert [c for c in examples if PLACEHOLDER.search(c)] == []


@pytest.mark.slow
def test_the_readme_examples_run_as_written(tmp_path):
    """Each line of the block, in order (later lines read what earlier ones wrote)."""
    repo = tmp_path / "repo"
    repo.mkdir()
    (tmp_path / "shared").symlink_to(SHARED)
    for folder in ("examples", "tests"):
        (repo / folder).symlink_to(ROOT / folder)
    here = os.getcwd()
    os.chdir(repo)
    try:
        for command in _examples():
            out, err = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                status = main(shlex.split(command)[1:])
            assert status == 0, f"README example failed: {command}\n{err.getvalue()}"
            words = shlex.split(command)
            for option in ("--out", "--plot"):  # what it wrote, where it said
                if option in words:
                    assert Path(words[words.index(option) + 1]).exists(), (command, option)
            assert out.getvalue() or err.getvalue() or "--out" in words, \
                f"{command}: printed nothing"
    finally:
        os.chdir(here)
