"""Whole outputs under kills and concurrent writers (mesg.io.atomic).

Seeded random kill times. The mechanism is killed cheaply many times (writers forked
from one pre-imported process that rewrite a large file or a whole folder in a loop);
the real commands a few times (``mesg simulate --out``, ``mesg reproduce --out``), at
each of their stages, found by polling rather than by sleeping a guessed time. After
every kill the target is the old or the new one and whole; after the next write, no
temporary is left.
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
from mesg.io.atomic import MARKER, OutputFolder, write_atomic

# One process imports the writers once and forks a fresh writer for every kill: each
# kill then costs its random delay, not a Python start-up and an import of mesg. The
# forked child is the same writer a fresh process would be (the fork server installs
# no signal handler: SIGTERM and SIGKILL end it where it stands).
FORK_SERVER = textwrap.dedent("""
    import os, sys
    from mesg.io.atomic import OutputFolder, write_atomic

    def file_writer(target):
        versions = ("A", "B")
        for i in range(100_000):
            write_atomic(target, versions[i % 2] * 8_000_000)

    def folder_writer(target):
        for i in range(100_000):
            with OutputFolder(target) as folder:
                for k in range(12):
                    write_atomic(folder.path / f"f{k}.txt", f"{os.getpid()}.{i}\\n" * 200_000)

    WRITERS = {"file": file_writer, "folder": folder_writer}
    print("ready", flush=True)
    for line in sys.stdin:
        kind, target = line.split()
        pid = os.fork()
        if pid == 0:
            try:
                WRITERS[kind](target)
            finally:
                os._exit(3)  # the loop ran out: the parent sees a status, not a kill
        print(pid, flush=True)
        print(os.waitpid(pid, 0)[1], flush=True)
""")


class ForkServer:
    """Writers started on request in a pre-imported process (see FORK_SERVER)."""

    def __init__(self, cwd: Path) -> None:
        self.process = subprocess.Popen([sys.executable, "-c", FORK_SERVER], cwd=cwd,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        text=True)
        assert self.process.stdout.readline().strip() == "ready"

    def kill_after(self, kind: str, target: Path, delay: float, signum: int) -> None:
        """Start a ``kind`` writer of ``target``, send ``signum`` after ``delay`` s, and
        check that the signal is what ended it (the writer never finishes on its own)."""
        self.process.stdin.write(f"{kind} {target}\n")
        self.process.stdin.flush()
        pid = int(self.process.stdout.readline())
        time.sleep(delay)
        os.kill(pid, signum)
        status = int(self.process.stdout.readline())
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signum, status

    def close(self) -> None:
        self.process.stdin.close()
        self.process.stdout.close()
        self.process.wait(timeout=60)


@pytest.fixture(scope="module")
def fork_server(tmp_path_factory):
    server = ForkServer(tmp_path_factory.mktemp("fork-server"))
    yield server
    server.close()


def _temporaries(folder: Path, name: str) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(f".{name}.")
            and not p.name.endswith(".lock")]


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_file_writer_leaves_the_old_or_the_new_file_whole(tmp_path, fork_server,
                                                                   signum):
    rng = np.random.default_rng(1 if signum == signal.SIGKILL else 2)
    target = tmp_path / "run.csv"
    mid_write = 0
    for _ in range(30):  # a write takes ~25 ms: the delays fall all over its cycle
        fork_server.kill_after("file", target, float(rng.uniform(0.0, 0.15)), signum)
        mid_write += bool(_temporaries(tmp_path, "run.csv"))
        if target.exists():
            content = target.read_bytes()
            assert len(content) == 8_000_000 and content in (b"A" * 8_000_000,
                                                             b"B" * 8_000_000)
    assert mid_write > 0  # some kills fell inside a write, not only between two
    write_atomic(target, "next run")  # removes what the killed runs left behind
    assert _temporaries(tmp_path, "run.csv") == []
    assert target.read_text() == "next run"


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_folder_writer_leaves_the_old_or_the_new_folder_whole(tmp_path, fork_server,
                                                                       signum):
    rng = np.random.default_rng(3 if signum == signal.SIGKILL else 4)
    target = tmp_path / "report"
    mid_write = 0
    for _ in range(30):  # a folder takes ~15 ms: the delays fall all over its cycle
        fork_server.kill_after("folder", target, float(rng.uniform(0.0, 0.2)), signum)
        mid_write += bool(_temporaries(tmp_path, "report"))
        if target.exists():
            files = sorted(p.name for p in target.iterdir() if p.name != MARKER)
            assert files == sorted(f"f{k}.txt" for k in range(12))
            generations = {p.read_text().split("\n", 1)[0] for p in target.iterdir()
                           if p.name != MARKER}
            assert len(generations) == 1  # never files of two runs mixed
        else:  # killed before the first swap, or between its two renames
            aside = [p for p in tmp_path.iterdir() if p.name.endswith(".old")]
            assert len(aside) <= 1
    assert mid_write > 0  # some kills fell while a new folder was being staged
    with OutputFolder(target) as folder:  # the next run restores or removes the rest
        write_atomic(folder.path / "only.txt", "next run")
    assert sorted(p.name for p in target.iterdir()) == sorted([MARKER, "only.txt"])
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
    assert sorted(p.name for p in target.iterdir()) == sorted([MARKER, "old.txt"])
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


def _wait_for(condition, what: str, timeout: float = 300.0) -> None:
    """Poll ``condition`` every 2 ms (instead of sleeping a guessed time)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.002)


def _in_main(process: subprocess.Popen) -> bool:
    """The command's ``main`` runs: its SIGTERM handler is installed (Linux: SigCgt)."""
    try:
        status = Path(f"/proc/{process.pid}/status").read_text()
    except OSError:
        return False
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) & (1 << (signal.SIGTERM - 1)))


def _staging(folder: Path, name: str, pid: int) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(f".{name}.{pid}.")
            and p.name.endswith(".tmp")]


@pytest.mark.slow
def test_simulate_killed_by_sigterm_removes_its_temporary(tmp_path):
    """The real command: SIGTERM in each stage of `mesg simulate --out` -- at a seeded
    moment of the start-up, at seeded moments inside the command (build, simulation,
    writing), and while the CSV's temporary is seen on disk; the CSV is the old one or
    the new one, whole, and no temporary is left. The stages are timed on a whole run
    first (polling, not guessed sleeps), so they hold on a fast or a loaded machine."""
    rng = np.random.default_rng(5)
    target = tmp_path / "run.csv"
    args = ("simulate", "--input", "rate_x", "--freq-hz", "10", "--duration-s", "2", "--out",
            str(target))
    begin = time.monotonic()
    process = _mesg(*args, cwd=tmp_path)
    _wait_for(lambda: _in_main(process) or process.poll() is not None, "start-up")
    startup = time.monotonic() - begin
    _, err = process.communicate(timeout=300)
    command = time.monotonic() - begin - startup
    assert process.returncode == 0, err
    whole = target.read_bytes()
    # the column names and 40 000 samples (the metadata block's "#" lines aside)
    assert len([line for line in whole.splitlines() if not line.startswith(b"#")]) == 40_001

    def stop(process: subprocess.Popen) -> None:
        """SIGTERM: before mesg's handler (start-up) or after main restored it (exit) the
        default action ends the process (-15); in between mesg unwinds (143, with its
        message); or the run was already done (0)."""
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=300)
        assert process.returncode in (-signal.SIGTERM, 143, 0), (process.returncode, err)
        assert "Traceback" not in err, err
        if process.returncode == 143:
            assert "mesg: terminated" in err, err
        assert _temporaries(tmp_path, "run.csv") == []
        assert target.read_bytes() == whole  # the old run or the new one, every row

    process = _mesg(*args, cwd=tmp_path)  # start-up: before mesg's handler, or just in
    time.sleep(float(rng.uniform(0.0, startup)))
    stop(process)
    for _ in range(2):  # inside the command
        process = _mesg(*args, cwd=tmp_path)
        _wait_for(lambda p=process: _in_main(p) or p.poll() is not None, "start-up")
        time.sleep(float(rng.uniform(0.0, command)))
        stop(process)
    process = _mesg(*args, cwd=tmp_path)  # while the CSV is written
    _wait_for(lambda: _temporaries(tmp_path, "run.csv") or process.poll() is not None,
              "the CSV's temporary")
    stop(process)


@pytest.mark.slow
def test_reproduce_holds_its_folder_and_a_kill_while_replacing_keeps_the_old_report(
        tmp_path):
    """`mesg reproduce --out rep` over an existing report, with the real commands: while
    it runs, a second `mesg reproduce --out rep` (on another parameter file) fails at once
    with one line and leaves no trace; SIGKILL of the first while it writes the new
    report's files leaves the old report whole, and the next run removes the staging
    folder. (A reproduction that runs to its end writes its folder whole: the report
    tests check every file of it.)"""
    other = tmp_path / "other.toml"
    other.write_text("[rotor]\nspin_rpm = 13000\n")
    old = tmp_path / "rep"
    with OutputFolder(old) as folder:
        for k in range(15):
            write_atomic(folder.path / f"old{k}.txt", "old")
    first = _mesg("reproduce", "--out", "rep", "--quiet", cwd=tmp_path)
    _wait_for(lambda: _staging(tmp_path, "rep", first.pid) or first.poll() is not None,
              "the first run to take the folder")
    second = subprocess.Popen([sys.executable, "-m", "mesg.cli", "reproduce", "--out", "rep",
                               "--params", str(other), "--quiet"], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, err = second.communicate(timeout=300)
    assert second.returncode == 1
    assert err.count("\n") == 1 and "another mesg run is writing" in err
    assert first.poll() is None  # it failed while the first held the folder
    assert [p for p in tmp_path.iterdir() if f".{second.pid}." in p.name] == []
    # The first run's staging folder fills with figures only after the analysis.
    _wait_for(lambda: any(any(s.iterdir()) for s in _staging(tmp_path, "rep", first.pid))
              or first.poll() is not None, "the first run to write its files")
    first.kill()
    first.communicate(timeout=60)
    assert first.returncode == -signal.SIGKILL  # killed, not finished
    names = sorted(p.name for p in old.iterdir() if p.name != MARKER)
    assert names == sorted(f"old{k}.txt" for k in range(15))
    assert all(p.read_text() == "old" for p in old.iterdir() if p.name != MARKER)
    assert _staging(tmp_path, "rep", first.pid)  # what the kill left ...
    with OutputFolder(old) as folder:
        write_atomic(folder.path / "x.txt", "x")
    assert _temporaries(tmp_path, "rep") == []  # ... the next run removes
