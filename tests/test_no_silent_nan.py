"""Issue 9, "no silent wrong result": every case the issue lists, on the command line,
as a regression test, and a hypothesis test over the numeric arguments of frf,
simulate, sweep and turntable.

A refused case exits 1 or 2 with one line on stderr, prints nothing on stdout and
leaves no output file; an accepted one prints and writes no NaN or infinity (except
where a run or a sweep reports the rotor lost: the samples or points after it are NaN
by definition, and the summary says so). In-process through :func:`mesg.cli.main`;
``capfd`` where LAPACK could print on the file descriptor itself.
"""

from __future__ import annotations

import csv
import io
import math
import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.cli import assert_one_line, run

NON_FINITE = re.compile(r"\b(nan|inf|infinity|null)\b", re.IGNORECASE)


def refused(capture, tmp_path, code, *args, fragments=(), out=None):
    """Run ``mesg ARGS``; assert exit ``code``, one stderr line holding ``fragments``,
    nothing on stdout, and no ``out`` file (a name inside ``tmp_path``)."""
    got, stdout, stderr = run(capture, *args)
    assert got == code, (got, stdout, stderr)
    assert stdout == "", stdout
    assert_one_line(stderr, *fragments)
    assert "warning" not in stderr, stderr
    if out is not None:
        assert not (tmp_path / out).exists()
    return stderr


# --------------------------------------------------------------------------------------
# The cases
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["1e300", "1e-308", "5e-324"])
def test_frf_at_an_extreme_frequency_is_an_error_not_nan(capsys, tmp_path, value):
    err = refused(capsys, tmp_path, 1, "frf", "--freq-hz", value, "--out",
                  tmp_path / "f.csv", fragments=("Hz is nan", "overflowed"), out="f.csv")
    assert f"{float(value):g} Hz" in err


def test_frf_at_1e308_hz_is_refused_before_s_overflows(capsys, tmp_path):
    """2 pi 1e308 overflows: refused before, not with numpy's overflow warning."""
    refused(capsys, tmp_path, 1, "frf", "--freq-hz", "1e308", fragments=(
        "frequency 1e+308 Hz", "overflows"))


def test_frf_grid_up_to_1e300_hz_is_an_error(capsys, tmp_path):
    refused(capsys, tmp_path, 1, "frf", "--f-min", "1", "--f-max", "1e300", "--points", "5",
            fragments=("rate_x -> pos_x", "Hz is nan"))


def test_frf_of_an_overflowing_controller_is_refused(capsys, tmp_path):
    """A controller num = [1e300, 1] gave NaN with exit 0; the schema now refuses its
    coefficient (magnitudes 1e-30 to 1e30), naming it."""
    params = tmp_path / "c.toml"
    params.write_text("[controller]\nnum = [1e300, 1]\nden = [1, 100, 0]\n")
    code, out, err = run(capsys, "frf", "--freq-hz", "1,10", "--params", params)
    assert code == 1 and out == "", (code, out, err)
    assert "num[0] = 1e+300" in err.splitlines()[-1], err


def test_overflowing_controller_leaks_no_warning(capsys, tmp_path):
    params = tmp_path / "c.toml"
    params.write_text("[controller]\nnum = [1e300, 1]\nden = [1, 100, 0]\n")
    refused(capsys, tmp_path, 1, "frf", "--freq-hz", "1,10", "--params", params)


def test_chirp_from_a_frequency_to_itself_is_refused(capsys, tmp_path):
    refused(capsys, tmp_path, 2, "simulate", "--input", "rate_x", "--waveform", "chirp",
            "--freq-hz", "10,10", "--duration-s", "0.05", "--out", tmp_path / "r.csv",
            fragments=("f0_hz = f1_hz = 10.0 Hz",), out="r.csv")


@pytest.mark.parametrize("command", [
    ["simulate", "--input", "rate_x", "--freq-hz", "10", "--duration-s", "0.01"],
    ["sweep", "--test", "inner-verify", "--points", "2"],
    ["vibration-table", "--freq-hz", "10"]])
def test_negative_seed_is_a_usage_error(capsys, tmp_path, command):
    refused(capsys, tmp_path, 2, *command, "--noise", "1e-7", "--seed", "-1", "--out",
            tmp_path / "o.csv", fragments=("--seed -1", ">= 0"), out="o.csv")


def test_simulate_duration_1e308_is_a_usage_error(capsys, tmp_path):
    refused(capsys, tmp_path, 2, "simulate", "--input", "rate_x", "--freq-hz", "10",
            "--duration-s", "1e308", "--out", tmp_path / "r.csv",
            fragments=("--duration-s 1e+308", "at most"), out="r.csv")


@pytest.mark.parametrize("option", ["--amplitude-dps", "--amplitude-mv"])
def test_simulate_amplitude_1e308_is_a_usage_error(capsys, tmp_path, option):
    source = "rate_x" if option == "--amplitude-dps" else "excite_x"
    refused(capsys, tmp_path, 2, "simulate", "--input", source, "--freq-hz", "10",
            option, "1e308", "--duration-s", "0.01", "--out", tmp_path / "r.csv",
            fragments=(option,), out="r.csv")


def test_frf_stiffness_comp_1e308_is_a_clean_error(capsys, tmp_path):
    refused(capsys, tmp_path, 2, "frf", "--freq-hz", "10", "--stiffness-comp", "1e308")


def test_simulate_stiffness_comp_1e308_is_a_clean_error(capsys, tmp_path):
    refused(capsys, tmp_path, 2, "simulate", "--input", "rate_x", "--freq-hz", "10",
            "--duration-s", "0.01", "--stiffness-comp", "1e308", "--out", tmp_path / "r.csv")


@pytest.mark.parametrize("value, fragment", [("1e308", "expected <= 0 dB"),
                                             ("1e300", "expected <= 0 dB"),
                                             ("-1e308", "expected >= -300 dB")])
def test_vibration_misalignment_out_of_range(capsys, tmp_path, value, fragment):
    refused(capsys, tmp_path, 1, "vibration-table", "--freq-hz", "10", "--misalignment-db",
            value, "--out", tmp_path / "v.json", fragments=(fragment,), out="v.json")


@pytest.mark.parametrize("option, value, fragment", [
    ("--freq-hz", "1e-308", "cycles take longer"),
    ("--amplitude-dps", "1e308", "amplitude_dps = 1e+308"),
    ("--amplitude-dps", "5e-324", "amplitude_dps = 5e-324")])
def test_vibration_extremes_are_clean_errors(capsys, tmp_path, option, value, fragment):
    args = ["vibration-table", "--freq-hz", "10", option, value]
    refused(capsys, tmp_path, 1, *args, fragments=(fragment,))


def test_turntable_all_zero_rates_is_a_clean_error(capfd, tmp_path):
    """Was exit 70, with LAPACK's ``** On entry to DLASCL`` on stdout (capfd: the file
    descriptor itself)."""
    refused(capfd, tmp_path, 1, "turntable", "--rates-dps", "0,0,0", "--out",
            tmp_path / "t.json", fragments=("at least 2 different rates",), out="t.json")


def test_turntable_without_negative_rates_prints_no_nan(capsys, tmp_path):
    code, out, err = run(capsys, "turntable", "--rates-dps", "10,20,30", "--out",
                         tmp_path / "t.json")
    assert code == 0, err
    assert "asymmetry n/a" in out and not NON_FINITE.search(out), out
    assert '"asymmetry_pct": null' in (tmp_path / "t.json").read_text()


@pytest.mark.parametrize("args", [["--f-min", "1e-308"], ["--settle-cycles", "1e308"],
                                  ["--integrate-cycles", "1e300"]])
def test_sweep_extremes_are_clean_errors(capsys, tmp_path, args):
    """Refused by the memory estimate (exit 2) or by swept_sine's run-length check (1)."""
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", "--points", "2", *args,
                         "--out", tmp_path / "sw")
    assert code in (1, 2) and out == "", (code, out, err)
    assert_one_line(err)
    assert "warning" not in err and not (tmp_path / "sw").exists()


def test_swept_sine_refuses_a_point_longer_than_a_run():
    import mesg
    from mesg.bench.analyzer import SweepSettings, swept_sine
    from mesg.errors import ConfigurationError

    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("inner", "rigid-body"))
    settings = SweepSettings(1e-308, 10.0, points=2)
    with pytest.raises(ConfigurationError, match=r"^swept_sine: the point at 1e-308 Hz takes "
                       r"5 \+ 10 cycles = inf s, over the"):
        swept_sine(loop, "excite_x", ("pos_x",), settings)


def test_sweep_level_1e308_below_is_refused(capsys, tmp_path):
    refused(capsys, tmp_path, 2, "sweep", "--test", "inner-verify", "--points", "2",
            "--level-mv", "1e-308", "--out", tmp_path / "sw", fragments=("level_v",),
            out="sw")


# --------------------------------------------------------------------------------------
# Hypothesis: numeric arguments of frf, simulate, sweep, turntable
# --------------------------------------------------------------------------------------

EXTREMES = ["0", "-1", "1e-308", "5e-324", "1e308", "-1e308", "1e300", "nan", "inf", "-inf",
            "1", "10", "100"]


def numbers():
    return st.one_of(st.sampled_from(EXTREMES),
                     st.floats(allow_nan=True, allow_infinity=True).map(repr))


def check_accepted(code, out, err, files):
    """Exit in 0..4; a non-zero exit: one line on stderr, nothing on stdout; exit 0: no
    NaN or infinity printed or written, except the samples or points after a rotor the
    output reports lost."""
    assert code in (0, 1, 2, 3, 4), (code, err)
    if code != 0:
        assert out == "", out
        assert_one_line(err)
        return
    lost = "rotor lost" in out.lower()
    for line in out.splitlines():
        if not line.startswith("#"):
            assert lost or not NON_FINITE.search(line), line
    for path in files:
        if not path.exists() or path.suffix not in (".csv", ".json"):
            continue
        text = path.read_text()
        if path.suffix == ".json":
            # null marks what does not apply (outer/inner of a loop without them)
            assert lost or not re.search(r"\b(NaN|Infinity)\b", text), path
            continue
        rows = list(csv.reader(io.StringIO("\n".join(
            line for line in text.splitlines() if not line.startswith("#")))))
        seen_nan = False
        for row in rows[1:]:
            bad = any(not math.isfinite(float(v)) for v in row)
            if bad:
                assert lost, (path.name, row)
                seen_nan = True
            else:
                assert not seen_nan or path.name == "frf.csv", (path.name, row)


HYPOTHESIS = settings(max_examples=12, deadline=None, derandomize=True,
                      suppress_health_check=[HealthCheck.function_scoped_fixture,
                                             HealthCheck.too_slow])


@HYPOTHESIS
@given(freq=numbers(), k=numbers())
def test_frf_numeric_arguments(capsys, tmp_path, freq, k):
    out_file = tmp_path / "f.csv"
    out_file.unlink(missing_ok=True)
    code, out, err = run(capsys, "frf", "--freq-hz", freq, "--stiffness-comp", k,
                         "--out", out_file)
    check_accepted(code, out, err, [out_file])


@HYPOTHESIS
@given(freq=numbers(), amplitude=numbers(), duration=st.sampled_from(
    ["0", "-1", "1e-308", "5e-324", "1e308", "nan", "inf", "0.005", "0.02"]))
def test_simulate_numeric_arguments(capsys, tmp_path, freq, amplitude, duration):
    out_file = tmp_path / "r.csv"
    out_file.unlink(missing_ok=True)
    code, out, err = run(capsys, "simulate", "--input", "rate_x", "--freq-hz", freq,
                         "--amplitude-dps", amplitude, "--duration-s", duration, "--out",
                         out_file)
    check_accepted(code, out, err, [out_file])


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(f_min=numbers(), level=numbers(), settle=numbers())
def test_sweep_numeric_arguments(capsys, tmp_path, f_min, level, settle):
    folder = tmp_path / "sw"
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", "--points", "2",
                         "--f-min", f_min, "--f-max", "300", "--level-mv", level,
                         "--settle-cycles", settle, "--integrate-cycles", "4", "--out",
                         folder, "--quiet")
    check_accepted(code, out, err, [folder / "frf.csv", folder / "summary.json"])
    if code != 0:
        assert not folder.exists()
    else:
        import shutil

        shutil.rmtree(folder)


@settings(max_examples=5, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(rates=st.lists(numbers(), min_size=1, max_size=4))
def test_turntable_numeric_arguments(capfd, tmp_path, rates):
    out_file = tmp_path / "t.json"
    out_file.unlink(missing_ok=True)
    code, out, err = run(capfd, "turntable", "--rates-dps", ",".join(rates), "--out",
                         out_file)
    check_accepted(code, out, err, [out_file])
