"""Whole outputs under kills and concurrent writers (mesg.io.atomic).

Seeded random kill times. The mechanism is killed cheaply many times (a small script
that rewrites a large file or a whole folder in a loop); the real commands a few times
(``mesg simulate --out``, ``mesg reproduce --out``), since each costs a start-up and,
for the report, seconds of analysis. After every kill the target is the old or the new
one and whole; after the next write, no temporary is left.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mesg.errors import OutputError
from mesg.io.atomic import OutputFolder, write_atomic

FILE_WRITER = textwrap.dedent("""
    import sys
    from mesg.io.atomic import write_atomic
    target, versions = sys.argv[1], ("A", "B")
    print("ready", flush=True)
    for i in range(10_000):
        write_atomic(target, versions[i % 2] * 8_000_000)
""")

FOLDER_WRITER = textwrap.dedent("""
    import sys
    from mesg.io.atomic import OutputFolder, write_atomic
    target = sys.argv[1]
    print("ready", flush=True)
    for i in range(10_000):
        with OutputFolder(target) as folder:
            for k in range(12):
                write_atomic(folder.path / f"f{k}.txt", f"{i}\\n" * 200_000)
""")


def _spawn(script: str, *args: str, cwd: Path) -> subprocess.Popen:
    process = subprocess.Popen([sys.executable, "-c", script, *args], cwd=cwd,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert process.stdout.readline().strip() == "ready"
    return process


def _kill_after(process: subprocess.Popen, delay: float, signum: int) -> None:
    time.sleep(delay)
    process.send_signal(signum)
    process.wait(timeout=60)
    process.stdout.close()
    process.stderr.close()


def _temporaries(folder: Path, name: str) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(f".{name}.")
            and not p.name.endswith(".lock")]


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_file_writer_leaves_the_old_or_the_new_file_whole(tmp_path, signum):
    rng = np.random.default_rng(1 if signum == signal.SIGKILL else 2)
    target = tmp_path / "run.csv"
    for _ in range(20):
        process = _spawn(FILE_WRITER, str(target), cwd=tmp_path)
        _kill_after(process, float(rng.uniform(0.0, 0.4)), signum)
        if target.exists():
            content = target.read_bytes()
            assert len(content) == 8_000_000 and content in (b"A" * 8_000_000,
                                                             b"B" * 8_000_000)
    write_atomic(target, "next run")  # removes what the killed runs left behind
    assert _temporaries(tmp_path, "run.csv") == []
    assert target.read_text() == "next run"


@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_folder_writer_leaves_the_old_or_the_new_folder_whole(tmp_path, signum):
    rng = np.random.default_rng(3 if signum == signal.SIGKILL else 4)
    target = tmp_path / "report"
    for _ in range(20):
        process = _spawn(FOLDER_WRITER, str(target), cwd=tmp_path)
        _kill_after(process, float(rng.uniform(0.0, 0.6)), signum)
        if target.exists():
            files = sorted(p.name for p in target.iterdir())
            assert files == sorted(f"f{k}.txt" for k in range(12))
            generations = {p.read_text().split("\n", 1)[0] for p in target.iterdir()}
            assert len(generations) == 1  # never files of two runs mixed
        else:  # killed before the first swap, or between its two renames
            aside = [p for p in tmp_path.iterdir() if p.name.endswith(".old")]
            assert len(aside) <= 1
    with OutputFolder(target) as folder:  # the next run restores or removes the rest
        write_atomic(folder.path / "only.txt", "next run")
    assert sorted(p.name for p in target.iterdir()) == ["only.txt"]
    assert _temporaries(tmp_path, "report") == []


def test_a_second_writer_of_the_same_folder_fails_at_once(tmp_path):
    target = tmp_path / "report"
    with OutputFolder(target) as first:
        write_atomic(first.path / "a.txt", "first")
        with pytest.raises(OutputError, match="another mesg run is writing"):
            OutputFolder(target).__enter__()
    assert (target / "a.txt").read_text() == "first"


def test_an_exception_leaves_the_old_folder_untouched(tmp_path):
    target = tmp_path / "report"
    with OutputFolder(target) as folder:
        write_atomic(folder.path / "old.txt", "old")
    with pytest.raises(RuntimeError), OutputFolder(target) as folder:
        write_atomic(folder.path / "new.txt", "new")
        raise RuntimeError("analysis failed")
    assert sorted(p.name for p in target.iterdir()) == ["old.txt"]
    assert _temporaries(tmp_path, "report") == []


@pytest.mark.parametrize("bad", ["", ".", ".."])
def test_the_current_folder_is_never_a_report_target(tmp_path, bad, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError):
        OutputFolder(bad)


def test_writes_go_through_a_symlink_and_refuse_other_kinds(tmp_path):
    real = tmp_path / "real.csv"
    link = tmp_path / "link.csv"
    link.symlink_to(real)
    write_atomic(link, "through")
    assert link.is_symlink() and real.read_text() == "through"
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="is a FIFO"):
        write_atomic(fifo, "x")
    with pytest.raises(OutputError, match="is a character device"):
        write_atomic("/dev/null", "x")
    assert Path("/dev/null").is_char_device()
    with pytest.raises(OutputError, match="is a folder"):
        write_atomic(tmp_path, "x")


def _mesg(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mesg.cli", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_simulate_killed_by_sigterm_removes_its_temporary(tmp_path):
    """The real command: SIGTERM at seeded moments of `mesg simulate --out` (start-up,
    simulation, writing); the CSV is absent or whole and no temporary is left."""
    rng = np.random.default_rng(5)
    target = tmp_path / "run.csv"
    args = ("simulate", "--input", "rate_x", "--freq-hz", "10", "--duration-s", "2", "--out",
            str(target))
    whole = None
    for _ in range(6):
        process = _mesg(*args, cwd=tmp_path)
        time.sleep(float(rng.uniform(0.5, 4.0)))
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=120)
        assert "Traceback" not in err
        if process.returncode == 143:
            assert "mesg: terminated" in err
        assert _temporaries(tmp_path, "run.csv") == []
        if target.exists():
            lines = target.read_text().splitlines()
            whole = whole or len(lines)
            assert len(lines) == whole  # every completed write has every row
    assert subprocess.run([sys.executable, "-m", "mesg.cli", *args], cwd=tmp_path,
                          capture_output=True).returncode == 0
    assert len(target.read_text().splitlines()) == 40_001


def test_concurrent_reproduce_into_one_folder_one_wins_whole(tmp_path):
    """Two `mesg reproduce --out same/` (one on another parameter file): the one that
    takes the folder's lock writes it whole, the other fails at once with one line."""
    other = tmp_path / "other.toml"
    other.write_text("[rotor]\nspin_rpm = 13000\n")
    first = _mesg("reproduce", "--out", "same", "--quiet", cwd=tmp_path)
    time.sleep(3.0)  # past start-up: it holds the lock during its analysis
    second = subprocess.run([sys.executable, "-m", "mesg.cli", "reproduce", "--out", "same",
                             "--params", str(other), "--quiet"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err
    assert second.returncode == 1
    assert second.stderr.count("\n") == 1 and "another mesg run is writing" in second.stderr
    summary = (tmp_path / "same" / "summary.json").read_text()
    assert "other.toml" not in summary
    assert _temporaries(tmp_path, "same") == []


def test_reproduce_killed_while_replacing_an_old_report_keeps_it_whole(tmp_path):
    """SIGKILL during `mesg reproduce` over an existing report: the old report stays,
    whole, and no staging folder survives the next run."""
    old = tmp_path / "rep"
    with OutputFolder(old) as folder:
        for k in range(15):
            write_atomic(folder.path / f"old{k}.txt", "old")
    process = _mesg("reproduce", "--out", "rep", "--quiet", cwd=tmp_path)
    time.sleep(6.0)  # inside the analysis or the figures
    process.kill()
    process.communicate(timeout=60)
    names = sorted(p.name for p in old.iterdir())
    assert names == sorted(f"old{k}.txt" for k in range(15)) or "report.html" in names
    with OutputFolder(old) as folder:
        write_atomic(folder.path / "x.txt", "x")
    assert _temporaries(tmp_path, "rep") == []
