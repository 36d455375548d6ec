"""An output folder replaces only what mesg wrote (``mesg.io.atomic.OutputFolder``).

``--out DIR`` once replaced any existing folder whole: ``mesg export --out $HOME`` left
a home folder holding four C files. Now every output folder carries a marker, and an
existing non-empty folder without one is refused, untouched, by every command that
writes a folder — before it computes anything."""

from __future__ import annotations

import pytest
from support.cli import assert_one_line, run

from mesg.errors import OutputError
from mesg.io.atomic import MARKER, OutputFolder


def _foreign(tmp_path):
    folder = tmp_path / "project"
    (folder / "src").mkdir(parents=True)
    (folder / "src" / "main.c").write_text("int main(void) { return 0; }\n")
    (folder / "Makefile").write_text("all:\n")
    return folder


def _contents(folder):
    return sorted((p.relative_to(folder).as_posix(), p.read_bytes() if p.is_file() else b"")
                  for p in folder.rglob("*"))


def test_a_foreign_folder_is_refused_and_kept(tmp_path):
    folder = _foreign(tmp_path)
    before = _contents(folder)
    with pytest.raises(OutputError, match="not empty and was not written by mesg"):
        OutputFolder(folder)
    assert _contents(folder) == before


def test_own_and_empty_folders_are_written(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    for target in (empty, tmp_path / "new"):
        with OutputFolder(target) as out:
            (out.path / "a.txt").write_text("1")
        assert sorted(p.name for p in target.iterdir()) == sorted([MARKER, "a.txt"])
        with OutputFolder(target) as out:  # its own folder: replaced whole
            (out.path / "b.txt").write_text("2")
        assert sorted(p.name for p in target.iterdir()) == sorted([MARKER, "b.txt"])


@pytest.mark.parametrize("command", [
    ("export", "--format", "c", "--precision", "float64"),
    ("quantize", "--words", "14:14"),
    ("sweep", "--test", "inner-verify", "--points", "2"),
])
def test_commands_refuse_a_foreign_out_before_computing(capsys, tmp_path, command):
    folder = _foreign(tmp_path)
    before = _contents(folder)
    code, out, err = run(capsys, *command, "--out", folder)
    assert code == 1 and out == ""
    assert_one_line(err, str(folder), "not written by mesg", MARKER)
    assert _contents(folder) == before
