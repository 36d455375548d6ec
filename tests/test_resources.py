"""Bounded resources (issue 9, Resources): estimates before large jobs, refusals past
the limit, --max-memory, and a long CSV run streamed in bounded memory."""

from __future__ import annotations

import io
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import mesg.digital.simulate as simulation
from mesg.digital import DigitalOptions
from mesg.digital.inputs import Sine
from mesg.errors import ConfigurationError, MesgError, ResourceError
from mesg.io.atomic import atomic_stream
from mesg.io.run import COLUMNS, format_run_summary, stream_run_csv, write_run
from mesg.loop import Loop
from mesg.params import load_params
from mesg.resources import (
    GIB,
    MIB,
    MemoryEstimate,
    default_limit,
    estimate_frf,
    estimate_simulation,
    estimate_sweep,
    parse_size,
    require_within,
)
from tests.support.cli import assert_one_line, run

pytestmark = pytest.mark.xdist_group("resources")


# --------------------------------------------------------------------------------------
# the library
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("text, size", [("4G", 4 * GIB), ("512M", 512 * MIB),
                                        ("1.5GiB", 3 * GIB // 2), ("2048m", 2 * GIB),
                                        ("1073741824", GIB), ("1t", 1 << 40),
                                        (" 8 GB ", 8 * GIB)])
def test_parse_size(text, size):
    assert parse_size(text) == size


@pytest.mark.parametrize("text", ["", "G", "4X", "-1G", "1e400", "4 G B", "100K", "nan"])
def test_parse_size_refuses(text):
    with pytest.raises(ConfigurationError, match="--max-memory"):
        parse_size(text)


def test_require_within_names_the_estimate_and_the_limit():
    estimate = MemoryEstimate("a job", 10 * GIB, 3600.0, "do less")
    assert require_within(estimate, 11 * GIB) is estimate
    with pytest.raises(ResourceError) as caught:
        require_within(estimate, 4 * GIB)
    message = str(caught.value)
    assert "a job needs about 10 GiB of memory and about 1 h" in message
    assert "limit of 4 GiB" in message and "--max-memory 10G" in message
    assert "do less" in message and "\n" not in message
    assert isinstance(caught.value, MesgError) and isinstance(caught.value, MemoryError)
    assert caught.value.estimate is estimate and caught.value.limit == 4 * GIB


def test_default_limit_is_4_gib_or_half_the_memory():
    assert MIB < default_limit() <= 4 * GIB


def test_estimates_grow_with_the_job_and_streaming_does_not():
    assert estimate_simulation(50_000_000, output="npz").bytes > 10 * GIB
    streamed = estimate_simulation(50_000_000, output="csv", streamed=True).bytes
    assert streamed == estimate_simulation(1000, output="csv", streamed=True).bytes
    assert streamed < 512 * MIB
    assert estimate_frf(10_000_000).bytes > 20 * GIB
    assert estimate_frf(200).bytes < 512 * MIB
    sweep = estimate_sweep(np.geomspace(1e-6, 1e3, 101), 20e3, settle_cycles=5,
                           integrate_cycles=10, outputs=1)
    assert sweep.bytes > 1 << 40 and sweep.seconds > 86400


# --------------------------------------------------------------------------------------
# streaming: the chunks equal the run, the streamed CSV equals the in-memory one
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def loop():
    return Loop.build(load_params(None))


def _old_csv(result) -> bytes:
    """The CSV as write_run wrote it before streaming: one savetxt of the whole run."""
    arrays = {"time_s": result.time_s, **result.signals,
              "saturated": result.saturated.astype(float)}
    buffer = io.StringIO()
    buffer.write(",".join(COLUMNS) + "\n")
    np.savetxt(buffer, np.column_stack([arrays[n] for n in COLUMNS]), delimiter=",",
               fmt="%.17g")
    return buffer.getvalue().encode("utf-8")


def _table(data: bytes) -> bytes:
    """A run CSV without its ``#`` metadata block (the old format's bytes)."""
    return b"".join(line for line in data.splitlines(keepends=True)
                    if not line.startswith(b"#"))


def test_streamed_csv_equals_the_in_memory_one_bit_for_bit(loop, tmp_path):
    """Noise, quantisation, a rate (first-order hold: the next sample) and chunks of an
    odd size: the chunks continue exactly, the file is the same bytes."""
    options = DigitalOptions(noise_v_per_rthz=1e-6, adc_bits=16)
    stimuli = {"rate_x": Sine(math.radians(2.0), 30.0)}
    whole = simulation.simulate(loop, 0.4, stimuli, options=options,
                                rng=np.random.default_rng(3))
    chunks = list(simulation.simulate_chunks(loop, 0.4, stimuli, options=options,
                                             rng=np.random.default_rng(3), chunk_steps=777))
    assert len(chunks) == math.ceil(8000 / 777)
    for name, values in whole.signals.items():
        assert np.array_equal(np.concatenate([c.signals[name] for c in chunks]), values)
    memory, streamed = tmp_path / "memory.csv", tmp_path / "streamed.csv"
    write_run(whole, str(memory))
    steps, period = simulation.simulation_steps(loop, 0.4)
    digest = stream_run_csv(
        simulation.simulate_chunks(loop, 0.4, stimuli, options=options,
                                   rng=np.random.default_rng(3), chunk_steps=1000),
        str(streamed), steps=steps, period_s=period, waveform=stimuli["rate_x"])
    assert streamed.read_bytes() == memory.read_bytes()
    assert _table(memory.read_bytes()) == _old_csv(whole)
    args = ("rate_x", stimuli["rate_x"], math.radians(2.0))
    assert format_run_summary(digest, *args) == format_run_summary(whole, *args)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["memory.csv", "streamed.csv"]


def test_streamed_lost_rotor_matches(loop, tmp_path):
    """A run that loses the rotor: NaN outputs from there, in the chunks as in memory."""
    stimuli = {"rate_x": Sine(math.radians(2000.0), 5.0)}
    whole = simulation.simulate(loop, 0.3, stimuli)
    assert whole.lost_at_s is not None
    steps, period = simulation.simulation_steps(loop, 0.3)
    path = tmp_path / "lost.csv"
    digest = stream_run_csv(simulation.simulate_chunks(loop, 0.3, stimuli, chunk_steps=500),
                            str(path), steps=steps, period_s=period,
                            waveform=stimuli["rate_x"])
    assert _table(path.read_bytes()) == _old_csv(whole)
    assert digest.lost_at_s == whole.lost_at_s
    args = ("rate_x", stimuli["rate_x"], math.radians(2000.0))
    assert format_run_summary(digest, *args) == format_run_summary(whole, *args)


def test_atomic_stream_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.csv"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_stream(target) as stream:
        stream.write(b"new, part")
        raise RuntimeError("stop")
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]
    with atomic_stream(target) as stream:
        stream.write(b"new")
    assert target.read_bytes() == b"new"
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]


# --------------------------------------------------------------------------------------
# the command line: each case of the issue is refused, at once, with nothing written
# --------------------------------------------------------------------------------------

def _den_file(path, coefficients: int):
    path.write_text("[controller]\nnum = [1.0]\nden = [" + ", ".join(["1.0"] * coefficients)
                    + "]\n")
    return path


def _refused(capsys, tmp_path, args, status, *fragments, limit="4 GiB"):
    before = sorted(p.name for p in tmp_path.iterdir())
    code, out, err = run(capsys, *args)
    assert code == status, err
    assert out == ""
    assert_one_line(err, "needs about", "of memory", f"over the memory limit of {limit}",
                    "--max-memory", *fragments)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    return err


def test_refuses_a_long_run_held_in_memory(capsys, tmp_path):
    """2,500 s to NPZ (or with a plot) would hold 50 million samples: about 13 GiB."""
    for extra in (["--out", tmp_path / "d.npz"],
                  ["--out", tmp_path / "d.csv", "--plot", tmp_path / "d.png"]):
        _refused(capsys, tmp_path, ["simulate", "--input", "rate_x", "--freq-hz", "10",
                                    "--duration-s", "2500", "--max-memory", "4G", *extra],
                 2, "50000000 samples", "GiB", "CSV without --plot")


def test_refuses_a_huge_frf(capsys, tmp_path):
    err = _refused(capsys, tmp_path, ["frf", "--f-min", "1", "--f-max", "1000", "--points",
                                      "10000000", "--out", tmp_path / "big.csv",
                                      "--max-memory", "4G"], 2, "10000000 frequencies")
    assert "24.4 GiB" in err or "GiB" in err


def test_refuses_a_fast_sample_rate_long_run_exit_1(capsys, tmp_path):
    """The size comes from a parameter file: exit 1 (a bad input value)."""
    params = tmp_path / "fs.toml"
    params.write_text("[electronics]\nsample_rate_hz = 1e9\n")
    _refused(capsys, tmp_path, ["simulate", "--params", params, "--input", "rate_x",
                                "--freq-hz", "10", "--duration-s", "0.05", "--out",
                                tmp_path / "d.npz", "--max-memory", "4G"],
             1, "mesg: error: mesg simulate:", "50000000 samples")


def test_refuses_the_margins_of_a_400_coefficient_controller(capsys, tmp_path):
    params = _den_file(tmp_path / "den.toml", 400)
    _refused(capsys, tmp_path, ["stability", "--params", params, "--domain", "digital",
                                "--max-memory", "4G"], 1, "816 states", "and about")


@pytest.mark.parametrize("option", [["--f-min", "1e-6"], ["--settle-cycles", "1e8"]])
def test_refuses_an_endless_sweep(capsys, tmp_path, option):
    _refused(capsys, tmp_path, ["sweep", "--test", "closed-loop", *option, "--out",
                                tmp_path / "sw", "--max-memory", "4G"],
             2, "TiB", "days", "--f-min")


def test_max_memory_lets_a_moderate_job_through(capsys, tmp_path):
    """A 30 s run to NPZ (600,000 samples, about 350 MiB) is refused under 256M and
    runs under the default limit; a bad size is an argument error."""
    args = ["simulate", "--input", "rate_x", "--freq-hz", "10", "--duration-s", "30",
            "--out", tmp_path / "r.npz"]
    _refused(capsys, tmp_path, [*args, "--max-memory", "256M"], 2, "600000 samples",
             limit="256 MiB")
    code, out, err = run(capsys, *args)
    assert code == 0 and err == "", err
    assert (tmp_path / "r.npz").exists()
    code, out, err = run(capsys, *args, "--max-memory", "lots")
    assert code == 2
    assert_one_line(err, "--max-memory", "expected a size")


def test_a_long_csv_run_streams_under_a_limit_its_in_memory_run_exceeds(capsys, tmp_path):
    """The limit that refuses the run held in memory (NPZ) lets the same run to CSV
    through: it is streamed."""
    args = ["simulate", "--input", "rate_x", "--freq-hz", "10", "--duration-s", "30",
            "--max-memory", "250M"]
    _refused(capsys, tmp_path, [*args, "--out", tmp_path / "r.npz"], 2, "600000 samples",
             limit="250 MiB")
    code, out, err = run(capsys, *args, "--out", tmp_path / "r.csv")
    assert code == 0 and err == "", err
    assert len(_table((tmp_path / "r.csv").read_bytes()).splitlines()) == 600_001
    assert "DAC saturated: no (0 of 600000 samples)" in out


# --------------------------------------------------------------------------------------
# measured: peak RSS of a child (getrusage) against the estimates
# --------------------------------------------------------------------------------------

def _peak_mib(*args: str, cwd) -> float:
    """Peak RSS (MiB) of ``python -m mesg.cli ARGS`` run in a fresh child process."""
    code = textwrap.dedent(f"""
        import resource, subprocess, sys
        p = subprocess.run([sys.executable, "-m", "mesg.cli", *{list(args)!r}],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=cwd, timeout=600)
    assert done.returncode == 0, done.stderr
    return float(done.stdout)


@pytest.mark.slow
def test_streamed_csv_runs_in_bounded_memory(tmp_path):
    """60 s to CSV (1.2 million samples): held in memory it would need about 530 MiB
    (and the old writer, with the whole text, about 900 MiB); streamed, its peak is
    that of a 1 s run, within 64 MiB."""
    base = ["simulate", "--input", "rate_x", "--freq-hz", "10", "--out", "r.csv"]
    short = _peak_mib(*base, "--duration-s", "1", cwd=tmp_path)
    long = _peak_mib(*base, "--duration-s", "60", cwd=tmp_path)
    held = estimate_simulation(1_200_000, output="csv").bytes / MIB
    assert long < short + 64, (short, long)
    assert long < held - 200, (long, held)
    assert len(_table((tmp_path / "r.csv").read_bytes()).splitlines()) == 1_200_001


@pytest.mark.slow
@pytest.mark.parametrize("args, estimate", [
    (["simulate", "--input", "rate_x", "--freq-hz", "10", "--duration-s", "40", "--out",
      "r.npz"], lambda: estimate_simulation(800_000, output="npz")),
    (["frf", "--f-min", "1", "--f-max", "1000", "--points", "200000", "--out", "f.csv"],
     lambda: estimate_frf(200_000, fmt="csv")),
])
def test_estimates_within_a_factor_2_of_the_measured_peak(tmp_path, args, estimate):
    measured = _peak_mib(*args, cwd=tmp_path)
    estimated = estimate().bytes / MIB
    assert 0.5 < estimated / measured < 2.0, (estimated, measured)


@pytest.mark.slow
def test_under_rlimit_as_the_streamed_run_finishes_where_the_held_one_fails(tmp_path):
    """RLIMIT_AS at 200 MiB above a warmed-up process: a 40 s run (800,000 samples)
    held in memory and written as one text (the unstreamed way: about 500 MB) fails
    with MemoryError; the same run streamed to CSV finishes, the same bytes."""
    code = textwrap.dedent("""
        import io, math, resource, sys
        import numpy as np
        from mesg.params import load_params
        from mesg.loop import Loop
        from mesg.digital.inputs import Sine
        import mesg.digital.simulate as S
        from mesg.io.run import COLUMNS, stream_run_csv
        loop = Loop.build(load_params(None))
        stimuli = {"rate_x": Sine(math.radians(1.0), 10.0)}
        steps, period = S.simulation_steps(loop, 40.0)
        S.simulate(loop, 0.01, stimuli)                   # compile first
        used = int(open("/proc/self/statm").read().split()[0]) * resource.getpagesize()
        resource.setrlimit(resource.RLIMIT_AS, (used + 200 * 2**20,
                                                resource.getrlimit(resource.RLIMIT_AS)[1]))
        if sys.argv[1] == "memory":
            try:
                r = S.simulate(loop, 40.0, stimuli)
                arrays = {"time_s": r.time_s, **r.signals,
                          "saturated": r.saturated.astype(float)}
                text = io.StringIO()
                np.savetxt(text, np.column_stack([arrays[n] for n in COLUMNS]),
                           delimiter=",", fmt="%.17g")
                open("r.csv", "w").write(text.getvalue())
            except MemoryError:
                print("MemoryError")
                sys.exit(0)
            print("held")
        else:
            stream_run_csv(S.simulate_chunks(loop, 40.0, stimuli), "r.csv", steps=steps,
                           period_s=period, waveform=stimuli["rate_x"])
            print("streamed")
    """)
    for mode, expected in (("memory", "MemoryError"), ("stream", "streamed")):
        done = subprocess.run([sys.executable, "-c", code, mode], capture_output=True,
                              text=True, cwd=tmp_path, timeout=600)
        assert done.stdout.strip() == expected, (mode, done.stdout, done.stderr[-2000:])
    assert len(_table((tmp_path / "r.csv").read_bytes()).splitlines()) == 800_001
