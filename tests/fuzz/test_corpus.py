"""Issue 9's fixed corpus: every bad input it lists, run as a real ``mesg`` process.

Each case is ``python -m mesg.cli ARGS`` in a fresh ``tmp_path`` as its working folder,
under bounded memory (``RLIMIT_AS``, :data:`MEMORY_LIMIT`) and a time limit
(:data:`TIME_LIMIT`; the whole process group is killed past it). Asserted for a refused
input: the exit status is 1 or 2, stderr is exactly one line starting ``mesg``, stdout is
empty (a real process: what a library prints on file descriptor 1, as LAPACK's
``** On entry to DLASCL`` did, is seen too), nothing in the folder is created or changed
(names, types, sizes, modification times; an ``--out`` target does not exist), and the
process ended within the limit. Inputs that the issue says are now accepted (UTF-8 BOM
files) exit 0 with their result on stdout and nothing written.

Parameter files go through ``mesg frf --freq-hz 1 --params p.toml --out o.csv``, the
cheapest command that loads the set, designs the controller and would write a file.

Why ``RLIMIT_AS`` rather than ``RLIMIT_DATA``: both were tried on this machine with the
commands below, including numba's LLVM compiling every kernel from a cold cache
(``NUMBA_CACHE_DIR`` empty) and its parallel (``prange``) kernels: everything runs under
``RLIMIT_AS`` even at 1 GiB (a mesg process's whole address space peaks near 0.5 GiB,
LLVM and the thread pool included). ``RLIMIT_AS`` is the stricter bound (every mapping
counts: heap, anonymous and file-backed ``mmap``, thread stacks), so it is the one used.
3 GiB is below mesg's default ``--max-memory`` of 4 GiB on purpose: a case that slipped
past the estimate and really allocated would fail here instead of passing quietly.
"""

from __future__ import annotations

import math
import os
import resource
import shlex
import signal
import stat
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

GIB = 1 << 30
MEMORY_LIMIT = 3 * GIB
TIME_LIMIT = 60.0  # s, per process
BOM = "\ufeff"


def _limit_memory() -> None:
    """In the child, before exec: bound its address space (never above the hard limit
    this process already has)."""
    _, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = MEMORY_LIMIT if hard == resource.RLIM_INFINITY else min(MEMORY_LIMIT, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env.pop("MESG_DEBUG", None)  # a traceback instead of one line is asked for by it
    return env


def _spawn(cwd: Path, args: list[str], **kwargs) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mesg.cli", *args], cwd=cwd,
                            env=_environment(), stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_limit_memory, start_new_session=True, **kwargs)


def _kill_group(process: subprocess.Popen) -> None:
    """End the process group this test started (its own session, by its id)."""
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


@dataclass
class Done:
    code: int
    out: str
    err: str
    seconds: float


def run_mesg(cwd: Path, args: list[str], timeout: float = TIME_LIMIT) -> Done:
    """``mesg ARGS`` as a real process in ``cwd``, under the memory and time limits."""
    start = time.monotonic()
    process = _spawn(cwd, args)
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(process)
        out, err = process.communicate()
        pytest.fail(f"mesg {shlex.join(args)} did not end within {timeout:g} s "
                    f"(killed); stderr {err[-500:]!r}")
    return Done(process.returncode, out, err, time.monotonic() - start)


def snapshot(folder: Path) -> dict[str, tuple]:
    """Every entry under ``folder`` (never following links, never opening a FIFO):
    its type, size and modification time."""
    entries = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            path = Path(root, name)
            info = path.lstat()
            entries[str(path.relative_to(folder))] = (stat.S_IFMT(info.st_mode),
                                                      info.st_size, info.st_mtime_ns)
    return entries


def assert_one_mesg_line(err: str) -> None:
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert err.startswith("mesg"), repr(err)
    assert "Traceback" not in err and "internal error" not in err, err


# --------------------------------------------------------------------------------------
# The corpus
# --------------------------------------------------------------------------------------

@dataclass
class Case:
    """``mesg ARGS`` in a folder holding ``files`` (name -> text; ``None``: a FIFO with
    no writer). ``accepted``: exit 0 with the result on stdout. ``fragments``: what the
    one line of a refusal names. ``outs``: output targets that must not exist after."""

    args: str
    files: dict[str, str | None] = field(default_factory=dict)
    fragments: tuple[str, ...] = ()
    outs: tuple[str, ...] = ()
    accepted: bool = False


FRF_WITH_PARAMS = "frf --freq-hz 1 --params p.toml --out o.csv"


def _params(toml: str, *fragments: str) -> Case:
    return Case(FRF_WITH_PARAMS, {"p.toml": toml}, fragments, ("o.csv",))


DEEP = "x = " + "[" * 5000 + "]" * 5000 + "\n"  # 5,000 nested arrays (was RecursionError)
DB_1E5 = "frequency_hz,magnitude_db,phase_deg\n1,0,0\n2,1e5,10\n"
DUPLICATE = "frequency_hz,re,im,re\n1,1,0,2\n2,1,0,2\n"
CSV_FRF = "frequency_hz,re,im\n1,1,0\n2,0.5,-0.5\n"

PARAMETER_FILES = [
    pytest.param(_params(f"[electronics]\n{key} = {value}\n", f"[electronics] {key}",
                         shown, "out of range"), id=f"{key}={value}")
    for key in ("Kv", "Ka", "Ks")
    for value, shown in (("1e-300", "1e-300"), ("1e300", "1e+300"))
] + [
    pytest.param(_params("[rotor]\nspin_rpm = 5e-324\n", "[rotor] spin_rpm", "5e-324"),
                 id="spin_rpm=5e-324"),
    pytest.param(_params("[controller]\nstiffness_increase_pct = 1e6\n",
                         "stiffness_increase_pct"), id="stiffness_increase_pct=1e6"),
    pytest.param(_params("[controller]\nlead_ratio = 1e6\n", "[controller] lead_ratio"),
                 id="lead_ratio=1e6"),
    pytest.param(_params("[electronics]\nsample_rate_hz = 100\n", "Nyquist"),
                 id="sample_rate_hz=100"),
    pytest.param(_params("[controller]\nstiffness_ref_hz = 15000\n",
                         "[controller] stiffness_ref_hz", "15000"),
                 id="stiffness_ref_hz=15000"),
    pytest.param(_params("[rotor]\nC = 1e300\n", "[rotor] C", "1e+300"), id="C=1e300"),
    pytest.param(_params(DEEP, "p.toml", "nested deeper"), id="5000-deep-array"),
    pytest.param(Case("frf --freq-hz 1 --params /dev/zero --out o.csv", {},
                      ("/dev/zero", "not a regular file"), ("o.csv",)), id="params=/dev/zero"),
    pytest.param(Case("frf --freq-hz 1 --params fifo --out o.csv", {"fifo": None},
                      ("fifo", "not a regular file"), ("o.csv",)), id="params=fifo-no-writer"),
    # A UTF-8 BOM is dropped: the file is read (the key after it is the one named).
    pytest.param(_params(BOM + "[rotor]\nC = 1e300\n", "p.toml (line 2)", "[rotor] C"),
                 id="params-bom-read-through"),
    pytest.param(Case("frf --freq-hz 1 --params p.toml",
                      {"p.toml": BOM + "# Table 1 as it is\n[rotor]\nC = 4.21e-11\n"},
                      accepted=True), id="params-bom-accepted"),
]

ARGUMENTS = [
    pytest.param(Case("frf --freq-hz 1e-308 --out o.csv", {}, ("1e-308 Hz",), ("o.csv",)),
                 id="freq-hz=1e-308"),
    pytest.param(Case("frf --freq-hz 1e300 --out o.csv", {}, ("1e+300 Hz",), ("o.csv",)),
                 id="freq-hz=1e300"),
    pytest.param(Case("simulate --input rate_x --freq-hz 10 --noise 1e-6 --seed -1 "
                      "--out s.csv", {}, ("--seed", "-1"), ("s.csv",)), id="seed=-1"),
    pytest.param(Case("simulate --input rate_x --freq-hz 10 --duration-s 1e308 --out s.csv",
                      {}, ("--duration-s", "1e+308"), ("s.csv",)), id="duration-s=1e308"),
    pytest.param(Case("frf --freq-hz 1 --stiffness-comp 1e308 --out o.csv", {},
                      ("stiffness_comp", "1e+308"), ("o.csv",)), id="stiffness-comp=1e308"),
    pytest.param(Case("vibration-table --misalignment-db 1e308 --out v.json", {},
                      ("misalignment_db", "1e+308"), ("v.json",)), id="misalignment-db=1e308"),
    pytest.param(Case("import '' --out i.csv", {}, ("empty file name",), ("i.csv",)),
                 id="import-empty-name"),
    pytest.param(Case("turntable --rates-dps 0,0,0", {}, ("rates_dps",)),
                 id="turntable-rates-0,0,0"),
    pytest.param(Case("simulate --input rate_x --waveform chirp --freq-hz 10,10 --out s.csv",
                      {}, ("Chirp", "10"), ("s.csv",)), id="chirp-10,10"),
    # The memory estimate refuses these before anything is computed (exit 2).
    pytest.param(Case("sweep --test closed-loop --f-min 1e-6 --out sw", {},
                      ("memory limit", "--max-memory"), ("sw",)), id="sweep-f-min=1e-6"),
    pytest.param(Case("sweep --test closed-loop --settle-cycles 1e8 --out sw", {},
                      ("memory limit", "--max-memory"), ("sw",)), id="sweep-settle-cycles=1e8"),
    pytest.param(Case("frf --f-min 1 --f-max 1000 --points 10000000 --out big.csv", {},
                      ("10000000 frequencies", "memory limit", "--max-memory"), ("big.csv",)),
                 id="frf-points=1e7"),
]

ANALYZER_CSV = [
    pytest.param(Case("import db.csv --out i.csv", {"db.csv": DB_1E5},
                      ("db.csv (line 3)", "magnitude_db"), ("i.csv",)), id="import-db=1e5"),
    pytest.param(Case("compare db.csv --path rate_x:pos_x", {"db.csv": DB_1E5},
                      ("db.csv (line 3)", "magnitude_db")), id="compare-db=1e5"),
    pytest.param(Case("import dup.csv --out i.csv", {"dup.csv": DUPLICATE},
                      ("dup.csv", "'re' appears twice"), ("i.csv",)), id="import-duplicate-column"),
    pytest.param(Case("import bom.csv", {"bom.csv": BOM + CSV_FRF}, accepted=True),
                 id="import-bom-accepted"),
]


def _prepare(folder: Path, files: dict[str, str | None]) -> None:
    for name, text in files.items():
        if text is None:
            os.mkfifo(folder / name)
        else:
            (folder / name).write_text(text, encoding="utf-8")


@pytest.mark.parametrize("case", PARAMETER_FILES + ARGUMENTS + ANALYZER_CSV)
def test_corpus_case(tmp_path, case):
    _prepare(tmp_path, case.files)
    before = snapshot(tmp_path)
    done = run_mesg(tmp_path, shlex.split(case.args))
    assert done.seconds < TIME_LIMIT
    assert snapshot(tmp_path) == before, "the working folder changed"
    for out in case.outs:
        assert not os.path.lexists(tmp_path / out), out
    if case.accepted:
        assert done.code == 0, (done.code, done.err)
        assert done.err == ""
        lines = done.out.splitlines()
        assert len(lines) >= 2 and lines[0].startswith("frequency_hz,"), done.out[:500]
        for line in lines[1:]:
            if line.startswith("#"):  # the metadata block after the names
                continue
            assert all(math.isfinite(float(v)) for v in line.split(",")), line
        return
    assert done.code in (1, 2), (done.code, done.out[-500:], done.err[-2000:])
    assert done.out == ""
    assert_one_mesg_line(done.err)
    for fragment in case.fragments:
        assert fragment in done.err, (fragment, done.err)


# --------------------------------------------------------------------------------------
# simulate --duration-s 2500 --out d.csv: accepted (2500 s is the documented maximum),
# streamed to disk in chunks; about 20 min of work, so watched for a few seconds.
# --------------------------------------------------------------------------------------

WATCH_S = 6.0          # s of a running job watched
STARTUP_LIMIT_S = 30.0  # s for the first chunk to reach the disk
STREAM_RSS_LIMIT = 1 * GIB


def _status_kib(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    raise AssertionError(f"no {key} in /proc/{pid}/status")


def test_a_2500_s_simulation_to_csv_streams_in_bounded_memory(tmp_path):
    """The longest run mesg accepts (the documented ``--duration-s`` maximum, 50 million
    samples, about 11 GB of CSV) is not refused: it is written in chunks to a hidden
    temporary beside the target. Under the 3 GiB address-space limit it keeps running
    with its peak resident memory near the interpreter's (no growth with the samples
    written); SIGTERM then ends it within seconds with one line, the temporary removed
    and ``d.csv`` never created."""
    process = _spawn(tmp_path, ["simulate", "--input", "rate_x", "--freq-hz", "10",
                                "--duration-s", "2500", "--out", "d.csv"])
    try:
        start = time.monotonic()
        temporaries: list[str] = []
        while not temporaries:
            assert process.poll() is None, ("ended early", process.returncode,
                                            process.communicate())
            assert time.monotonic() - start < STARTUP_LIMIT_S, "no chunk written"
            temporaries = [n for n in os.listdir(tmp_path)
                           if n.startswith(".d.csv.") and n.endswith(".tmp")]
            time.sleep(0.2)
        sizes = []
        for _ in range(int(WATCH_S / 0.5)):
            time.sleep(0.5)
            assert process.poll() is None, ("ended early", process.returncode,
                                            process.communicate())
            sizes.append((tmp_path / temporaries[0]).stat().st_size)
            assert _status_kib(process.pid, "VmHWM") * 1024 < STREAM_RSS_LIMIT
        assert sizes[-1] > sizes[0] > 0, sizes  # it is writing
        assert os.listdir(tmp_path) == temporaries  # d.csv appears only when whole
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            _kill_group(process)
            process.communicate()
    assert process.returncode == 128 + signal.SIGTERM, (process.returncode, err)
    assert out == ""
    assert_one_mesg_line(err)
    assert os.listdir(tmp_path) == []
