"""The ``simulate`` subcommand and the ``--domain digital`` options of ``frf`` and
``stability``, in-process through ``mesg.cli.main``."""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
from digital_support import table1_loop
from support.cli import run

from mesg import __version__
from mesg.digital import DigitalOptions, digital_frf
from mesg.digital.inputs import Sine
from mesg.digital.simulate import simulate

HEADER = ["time_s", "rate_x", "rate_y", "excite_x", "excite_y", "pos_x", "pos_y", "drive_x",
          "drive_y", "rate_out_x", "rate_out_y", "dac_x", "dac_y", "saturated"]
FS = 20_000


def assert_one_line(err: str, *fragments: str) -> None:
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err and "internal error" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def _summary(out: str, name: str) -> tuple[float, float]:
    match = re.search(rf"^{name}: (\S+) V per deg/s, phase (\S+) deg at 30 Hz$", out, re.M)
    assert match, out
    return float(match.group(1)), float(match.group(2))


def test_simulate_writes_csv_plot_and_summary(tmp_path, capsys):
    """A 30 Hz, 2 deg/s rate sine for 2 s, to CSV and PNG."""
    csv_path, png_path = tmp_path / "run.csv", tmp_path / "run.png"
    code, out, err = run(capsys, "simulate", "--input", "rate_x", "--waveform", "sine",
                         "--freq-hz", "30", "--amplitude-dps", "2", "--duration-s", "2",
                         "--out", str(csv_path), "--plot", str(png_path))
    assert code == 0, err
    assert err == ""
    with open(csv_path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == HEADER
    # the metadata block (mesg.io.csv_header) right after the names: the units
    block = [row for row in rows if row[0].startswith("#")]
    assert block[0] == [f"# mesg {__version__} simulation run"]
    assert ["# units.rate_x = rad/s"] in block
    rows = [row for row in rows if not row[0].startswith("#")]
    assert len(rows) - 1 == 2 * FS
    data = np.array(rows[1:], dtype=float)
    assert np.allclose(np.diff(data[:, 0]), 1.0 / FS, rtol=1e-9, atol=0)
    assert np.allclose(data[:, 1], math.radians(2.0) * np.sin(2 * math.pi * 30 * data[:, 0]),
                       rtol=0, atol=1e-15)
    assert np.all(data[:, -1] == 0.0)          # never saturated
    # the same numbers as the library, to the 17 digits written
    library = simulate(table1_loop("full", inner="damped"), 2.0,
                       {"rate_x": Sine(math.radians(2.0), 30.0)})
    assert np.array_equal(data[:, HEADER.index("drive_y")], library.signals["drive_y"])
    # the plot is a PNG
    assert png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png_path.stat().st_size > 10_000
    # summary: drive_y per deg/s equals the digital FRF
    amplitude, phase = _summary(out, "drive_y")
    h = digital_frf(table1_loop("full", inner="damped"), np.array([30.0])).path(
        "rate_x", "drive_y")[0]
    h = h * math.radians(1.0)
    assert abs(amplitude / abs(h) - 1.0) < 1e-5
    assert abs(phase - math.degrees(np.angle(h))) < 1e-3
    assert "DAC saturated: no (0 of 40000 samples)" in out


def test_simulate_writes_npz(tmp_path, capsys):
    path = tmp_path / "run.npz"
    code, out, err = run(capsys, "simulate", "--input", "excite_y", "--freq-hz", "100",
                         "--amplitude-mv", "4", "--duration-s", "0.25", "--loop", "inner",
                         "--out", str(path))
    assert code == 0, err
    with np.load(path) as npz:
        assert set(npz.files) == set(HEADER) | {"lost_at_s"}
        assert np.isnan(npz["lost_at_s"])
        assert npz["time_s"].shape == (FS // 4,)
        library = simulate(table1_loop("inner", inner="damped"), 0.25,
                           {"excite_y": Sine(4e-3, 100.0)})
        for name in ("pos_x", "pos_y", "drive_x", "dac_y"):
            assert np.array_equal(npz[name], library.signals[name])
    assert "pos_y:" in out and "V/V" in out


@pytest.mark.parametrize("args, fragment", [
    (["--input", "rate_x", "--freq-hz", "30", "--out", "run.txt"], "--out"),
    (["--input", "rate_x", "--freq-hz", "30", "--amplitude-mv", "5", "--out", "run.csv"],
     "--amplitude-mv"),
    (["--input", "excite_x", "--freq-hz", "30", "--amplitude-dps", "5", "--out", "run.csv"],
     "--amplitude-dps"),
    (["--input", "rate_x", "--waveform", "sine", "--out", "run.csv"], "--freq-hz"),
    (["--input", "rate_x", "--waveform", "chirp", "--freq-hz", "3", "--out", "run.csv"],
     "F0,F1"),
    (["--input", "rate_x", "--waveform", "csv", "--out", "run.csv"], "--profile"),
    (["--input", "rate_x", "--freq-hz", "30", "--method", "euler", "--out", "run.csv"],
     "--method"),
])
def test_simulate_bad_arguments_exit_2(tmp_path, capsys, monkeypatch, args, fragment):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "simulate", *args)
    assert code == 2
    assert out == ""
    assert_one_line(err, fragment)
    assert list(tmp_path.iterdir()) == []            # nothing written


@pytest.mark.parametrize("text, fragment", [
    ("time_s,rate_x\n0,0.1\n", "at least 2 rows"),                     # one row
    ("time_s,rate_x\n0,0.1\n0.5,0.2\n0.4,0.3\n", "line 4"),            # not increasing
    ("time_s,rate_y\n0,0.1\n1,0.2\n", "no column 'rate_x'"),           # missing column
    ("time_s,rate_x\n0,0.1\n0.05,0.2\n", "covers 0 to 0.05 s"),        # too short in time
])
def test_simulate_bad_profiles_exit_1(tmp_path, capsys, text, fragment):
    """A bad profile file is a bad input file: exit 1 and one line (the CLI's stated
    convention: 2 for bad arguments, 1 for bad input files or values)."""
    profile = tmp_path / "profile.csv"
    profile.write_text(text, encoding="utf-8")
    out_path = tmp_path / "run.csv"
    code, out, err = run(capsys, "simulate", "--input", "rate_x", "--waveform", "csv",
                         "--profile", str(profile), "--duration-s", "0.1",
                         "--out", str(out_path))
    assert code == 1
    assert out == ""
    assert_one_line(err, "mesg: error:", fragment)
    assert not out_path.exists()


def test_simulate_good_profile(tmp_path, capsys):
    profile = tmp_path / "profile.csv"
    profile.write_text("time_s,rate_x\n0,0\n0.1,0.05\n0.2,0.05\n", encoding="utf-8")
    out_path = tmp_path / "run.npz"
    code, out, err = run(capsys, "simulate", "--input", "rate_x", "--waveform", "csv",
                         "--profile", str(profile), "--duration-s", "0.2",
                         "--out", str(out_path))
    assert code == 0, err
    with np.load(out_path) as npz:
        t, rate = npz["time_s"], npz["rate_x"]
    assert np.allclose(rate, np.interp(t, [0, 0.1, 0.2], [0, 0.05, 0.05]), rtol=0, atol=1e-15)


@pytest.mark.parametrize("freq", ["10000", "10,12000"])
def test_digital_frf_at_or_above_nyquist_exits_1(capsys, freq):
    code, out, err = run(capsys, "frf", "--domain", "digital", "--freq-hz", freq)
    assert code == 1
    assert out == ""
    assert_one_line(err, "Nyquist", "10000 Hz")


def test_digital_frf_csv_matches_library(capsys):
    code, out, err = run(capsys, "frf", "--domain", "digital", "--method", "zoh",
                         "--loop", "stiffness", "--freq-hz", "10,1000,9999")
    assert code == 0, err
    rows = [row for row in csv.reader(out.splitlines()) if not row[0].startswith("#")]
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert data[:, 0].tolist() == [10.0, 1000.0, 9999.0]
    frf = digital_frf(table1_loop("stiffness"), np.array([10.0, 1000.0, 9999.0]),
                      DigitalOptions(method="zoh"))
    column = header.index("re(excite_x->drive_y)")
    assert header[column + 1] == "im(excite_x->drive_y)"
    h = frf.path("excite_x", "drive_y")
    assert np.allclose(data[:, column] + 1j * data[:, column + 1], h, rtol=1e-15, atol=0)


def test_digital_stability_json(capsys):
    code, out, err = run(capsys, "stability", "--domain", "digital", "--format", "json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["domain"] == "digital"
    assert summary["verdict"] == "stable"
    assert summary["method"] == "tustin"
    assert summary["sample_rate_hz"] == 20_000.0
    assert 0.99 < summary["max_abs_z"] < 1.0
    assert max(math.hypot(p["z_re"], p["z_im"]) for p in summary["poles"]) < 1.0
    for axis in summary["margins"]["axes"]:
        assert axis["digital"]["phase_margin_deg"] >= 30.0


def test_digital_stability_json_reports_the_zoh_instability(capsys):
    code, out, err = run(capsys, "stability", "--domain", "digital", "--method", "zoh",
                         "--loop", "inner", "--inner", "seed", "--format", "json")
    assert code == 3, err                # unstable: exit status 3, report printed in full
    summary = json.loads(out)
    assert summary["verdict"] == "unstable"
    assert 1.004 < summary["max_abs_z"] < 1.008


def test_damped_decoupler_survives_zero_order_hold(capsys):
    """The seed's D discretised with ZOH leaves its zeros off the nutation poles and the
    hidden mode grows (above); the damped D's loop damps that mode, so ZOH stays stable."""
    code, out, err = run(capsys, "stability", "--domain", "digital", "--method", "zoh",
                         "--loop", "inner", "--format", "json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["verdict"] == "stable" and summary["max_abs_z"] < 1.0
