"""The bench commands of ``mesg`` (sweep, turntable, vibration-table, import, compare),
in-process through :func:`mesg.cli.main`: the documented files, strict JSON, one-line
errors with the documented exit status.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from support.cli import run

from mesg.cli import main
from mesg.digital import digital_frf
from mesg.io.analyzer import read_sdf
from mesg.io.atomic import MARKER
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params
from mesg.response import frf_errors

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "analyzer"
SDF_FILE = DATA / "HP35665A_swept_sine_frf.DAT"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

# Seed Table 1, for arithmetic independent of mesg.params.
JZ, RPM, KV, KA, DAC_LIMIT_V = 1.43e-12, 1.2e4, 1.94e-9, 2.54, 1.25
H = JZ * RPM * 2 * math.pi / 60
SCALE_MV_PER_DPS = H / KV * 1e3 * math.pi / 180
RANGE_DPS = math.degrees(KA * DAC_LIMIT_V * KV / H)

SWEEP_ARGS = ["sweep", "--test", "inner-verify", "--f-min", "1", "--f-max", "100",
              "--points", "8", "--quiet"]


def _reject(name: str):
    raise ValueError(f"not strict JSON: {name}")


def strict_json(text: str):
    return json.loads(text, parse_constant=_reject)


def run_captured(*args: str) -> tuple[int, str, str]:
    """Like :func:`run`, for module-scoped fixtures (no capsys there)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


def assert_one_line(err: str, *fragments: str) -> None:
    assert err.endswith("\n"), repr(err)
    assert err.count("\n") == 1, repr(err)
    assert "Traceback" not in err
    assert "internal error" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


@pytest.fixture(scope="module")
def inner_loop():
    return Loop.build(load_params(), LoopOptions("inner"))


# --------------------------------------------------------------------------------------
# sweep
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "inner"
    code, stdout, stderr = run_captured(*SWEEP_ARGS, "--out", out)
    return out, code, stdout, stderr


def test_sweep_runs_and_reports(sweep_dir):
    out, code, stdout, stderr = sweep_dir
    assert code == 0, stderr
    assert stderr == ""
    lines = stdout.splitlines()
    assert lines[0].startswith("inner-verify: 8 points, 0 with the DAC saturated")
    assert "frf.csv, sweep.png, summary.json" in lines[0]
    assert len(lines) == 3
    assert any("excite_x -> pos_x: max |error| vs digital model" in line for line in lines)
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "frf.csv", "summary.json",
                                                            "sweep.png"])


def test_sweep_csv_has_the_documented_columns(sweep_dir, inner_loop):
    out = sweep_dir[0]
    with open(out / "frf.csv", newline="") as stream:
        rows = list(csv.reader(stream))
    assert rows[0] == ["frequency_hz",
                       "re(excite_x->pos_y)", "im(excite_x->pos_y)", "unc(excite_x->pos_y)",
                       "re(excite_x->pos_x)", "im(excite_x->pos_x)", "unc(excite_x->pos_x)",
                       "level_v", "saturated"]
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (8, 9)
    f = table[:, 0]
    np.testing.assert_allclose(f, np.geomspace(1, 100, 8), rtol=1e-14)
    np.testing.assert_array_equal(table[:, 7], 0.005)     # --level-mv 5 (default)
    np.testing.assert_array_equal(table[:, 8], 0)
    assert np.all(table[:, [3, 6]] >= 0)
    model = digital_frf(inner_loop, f)
    for output, (re_col, im_col) in (("pos_y", (1, 2)), ("pos_x", (4, 5))):
        e_db, e_deg = frf_errors(table[:, re_col] + 1j * table[:, im_col],
                                 model.path("excite_x", output))
        assert np.all(np.abs(e_db) < 0.05), (output, e_db)
        assert np.all(np.abs(e_deg) < 0.5), (output, e_deg)


def test_sweep_png_is_a_png(sweep_dir):
    data = (sweep_dir[0] / "sweep.png").read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert len(data) > 10_000


def test_sweep_summary_is_strict_json(sweep_dir):
    summary = strict_json((sweep_dir[0] / "summary.json").read_text())
    assert summary["test"] == "inner-verify"
    assert summary["points"] == 8
    assert summary["saturated_points"] == 0
    assert summary["rotor_lost"] is False
    assert summary["simulated_s"] > 8 * 0.2
    errors = summary["error_vs_digital_model"]
    assert set(errors) == {"pos_x", "pos_y"}
    for e in errors.values():
        assert 0 <= e["max_abs_db"] < 0.05
        assert 0 <= e["max_abs_deg"] < 0.5


def test_stiffness_sweep_summary_holds_the_stiffness(tmp_path, capsys):
    code, _, err = run(capsys, "sweep", "--test", "stiffness", "--f-min", "10", "--f-max",
                       "100", "--points", "3", "--quiet", "--out", tmp_path / "s")
    assert code == 0, err
    summary = strict_json((tmp_path / "s" / "summary.json").read_text())
    stiffness = summary["suspension_stiffness_n_m_per_rad"]
    assert len(stiffness) == 3
    assert all(1e-5 < s < 2e-5 for s in stiffness)     # |Ks Ka Kv Gc| ~ 1.45e-5 N m/rad


@pytest.mark.parametrize(("extra", "status", "fragment"), [
    (["--f-min", "100", "--f-max", "10"], 2, "f_stop_hz"),
    (["--f-max", "20000"], 1, "Nyquist"),
    (["--level-mv", "6000"], 2, "level_v"),
    (["--test", "nope"], 2, "--test"),
    (["--noise", "-1"], 2, "--noise"),
])
def test_sweep_bad_arguments_are_one_line(tmp_path, capsys, extra, status, fragment):
    args = ["sweep", "--test", "closed-loop", "--points", "2", "--quiet",
            "--out", tmp_path / "o", *extra]
    code, out, err = run(capsys, *args)
    assert code == status, err
    assert out == ""
    assert_one_line(err, fragment)


@pytest.mark.parametrize("args", [
    ["sweep", "--test", "inner-verify", "--points", "2", "--f-min", "10", "--f-max", "20",
     "--level-mv", "4000", "--quiet", "--out", "{tmp}/lost"],
    ["turntable", "--rates-dps", "20,60,120,250", "--out", "{tmp}/t.json"],
    ["vibration-table", "--freq-hz", "10", "--amplitude-dps", "1000", "--out",
     "{tmp}/v.json"],
], ids=["sweep-lost", "turntable-beyond-range", "vibration-lost"])
def test_bench_json_stays_strict_when_values_are_undefined(tmp_path, capsys, args):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    code, _, err = run(capsys, *args)
    assert code == 0, err
    out = Path(args[-1])
    strict_json((out / "summary.json" if out.suffix == "" else out).read_text())


# --------------------------------------------------------------------------------------
# import and compare
# --------------------------------------------------------------------------------------

def test_import_then_compare(tmp_path, capsys):
    x_csv = tmp_path / "x.csv"
    code, out, err = run(capsys, "import", SDF_FILE, "--out", x_csv)
    assert code == 0, err
    assert out == ""
    assert_one_line(err, "401 points", "SDF", "Frequency response", "20 to 20000 Hz")
    rows = list(csv.reader(x_csv.open(newline="")))
    assert rows[0] == ["frequency_hz", "re(ch1->ch2)", "im(ch1->ch2)"]
    table = np.array(rows[1:], dtype=float)
    sdf = read_sdf(SDF_FILE)
    np.testing.assert_array_equal(table[:, 0], sdf.frequency_hz)
    np.testing.assert_array_equal(table[:, 1] + 1j * table[:, 2], sdf.path("ch1", "ch2"))

    code, out, err = run(capsys, "compare", x_csv, "--loop", "inner",
                         "--path", "excite_x:pos_x")
    assert code == 0, err
    assert err == ""
    assert out.count("\n") == 1
    assert re.search(r"vs model excite_x->pos_x \(continuous\), 401 points 20-20000 Hz: "
                     r"magnitude error max \S+ dB, rms \S+ dB; phase error max \S+ deg, "
                     r"rms \S+ deg$", out.strip()), out


def test_import_to_stdout_is_the_csv(capsys):
    code, out, err = run(capsys, "import", SDF_FILE)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0] == "frequency_hz,re(ch1->ch2),im(ch1->ch2)"
    assert len(lines) == 402


def test_compare_a_virtual_measurement_with_its_model(tmp_path, capsys):
    """A closed-loop sweep's frf.csv (one path, with unc/level/saturated columns) read
    back by compare against the digital model: errors at the analyzer's accuracy."""
    code, _, err = run(capsys, "sweep", "--test", "closed-loop", "--f-min", "2", "--f-max",
                       "200", "--points", "4", "--quiet", "--out", tmp_path / "cl")
    assert code == 0, err
    plot = tmp_path / "cmp.png"
    code, out, err = run(capsys, "compare", tmp_path / "cl" / "frf.csv", "--loop",
                         "stiffness", "--domain", "digital", "--path", "excite_x:pos_x",
                         "--plot", plot)
    assert code == 0, err
    match = re.search(r"magnitude error max (\S+) dB.*phase error max (\S+) deg", out)
    assert match, out
    assert float(match.group(1)) < 0.05
    assert float(match.group(2)) < 0.5
    assert "4 points 2-200 Hz" in out
    assert plot.read_bytes().startswith(PNG_SIGNATURE)


def test_compare_frequency_window(capsys):
    code, out, err = run(capsys, "compare", SDF_FILE, "--loop", "inner", "--path",
                         "excite_x:pos_x", "--f-min", "100", "--f-max", "1000")
    assert code == 0, err
    sdf = read_sdf(SDF_FILE).frequency_hz
    n = int(np.sum((sdf >= 100) & (sdf <= 1000)))
    assert f" {n} points " in out


@pytest.mark.parametrize("name", ["ASCII3KH", "ASCII3KH.HDR"])
def test_import_power_spectrum_exits_1(capsys, name):
    code, out, err = run(capsys, "import", DATA / name)
    assert code == 1
    assert out == ""
    assert_one_line(err, "mesg: error:", "power spectrum", "not a frequency response")


def test_import_missing_file_exits_1(tmp_path, capsys):
    code, out, err = run(capsys, "import", tmp_path / "none.DAT")
    assert code == 1
    assert out == ""
    assert_one_line(err, "none.DAT", "no such")


@pytest.mark.parametrize("path", ["nope", "excite_x:pos_z", "excite_z:pos_x",
                                  "excite_x:pos_x:pos_y", "excite_x-pos_x"])
def test_compare_bad_path_exits_2(capsys, path):
    code, out, err = run(capsys, "compare", SDF_FILE, "--path", path)
    assert code == 2
    assert out == ""
    assert_one_line(err, "mesg compare: --path", repr(path))


def test_compare_picks_the_named_path_of_a_sweep(sweep_dir, capsys):
    # A sweep's frf.csv holds several paths; --path selects the one it names.
    code, out, err = run(capsys, "compare", sweep_dir[0] / "frf.csv", "--loop", "inner",
                         "--path", "excite_x:pos_x", "--domain", "digital")
    assert code == 0, err
    assert "magnitude error max" in out


def test_compare_a_path_the_file_does_not_hold_exits_2(sweep_dir, capsys):
    code, out, err = run(capsys, "compare", sweep_dir[0] / "frf.csv", "--loop", "inner",
                         "--path", "rate_x:drive_y")
    assert code == 2
    assert_one_line(err, "not rate_x -> drive_y")


def test_method_without_the_digital_domain_exits_2(capsys):
    code, _, err = run(capsys, "stability", "--loop", "inner", "--method", "zoh")
    assert code == 2
    assert_one_line(err, "--domain digital")


def test_compare_empty_window_exits_2(capsys):
    code, _, err = run(capsys, "compare", SDF_FILE, "--path", "excite_x:pos_x",
                       "--f-min", "1", "--f-max", "10")
    assert code == 2
    assert_one_line(err, "no measured point")


# --------------------------------------------------------------------------------------
# turntable and vibration-table
# --------------------------------------------------------------------------------------

def test_turntable_prints_and_writes_json(tmp_path, capsys):
    out_file = tmp_path / "turntable.json"
    code, out, err = run(capsys, "turntable", "--out", out_file)
    assert code == 0, err
    assert err == ""
    assert out.count("\n") == 1
    match = re.fullmatch(r"scale factor (\S+) mV/\(deg/s\), nonlinearity \S+ % FS, "
                         r"asymmetry \S+ %, range \+-(\S+) deg/s\n", out)
    assert match, out
    assert float(match.group(1)) == pytest.approx(SCALE_MV_PER_DPS, rel=1e-5)
    assert float(match.group(2)) == pytest.approx(RANGE_DPS, rel=5e-3)
    document = strict_json(out_file.read_text())
    assert document["rates_dps"] == [-180.0, -120.0, -60.0, -20.0, 20.0, 60.0, 120.0, 180.0]
    assert document["saturated"] == [False] * 8
    assert document["scale_factor_mv_per_dps"] == pytest.approx(SCALE_MV_PER_DPS, rel=1e-5)
    assert document["range_dps"] == pytest.approx(RANGE_DPS, rel=5e-3)
    np.testing.assert_allclose(document["drive_y_v"],
                               1e-3 * SCALE_MV_PER_DPS * np.array(document["rates_dps"]),
                               rtol=1e-5)


def test_turntable_prints_only_without_out(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "turntable", "--rates-dps=-60,20,60")
    assert code == 0, err
    assert out.startswith("scale factor ")
    assert list(tmp_path.iterdir()) == []


def test_turntable_accepts_a_rate_list_starting_negative(capsys):
    code, out, err = run(capsys, "turntable", "--rates-dps", "-60,20,60")
    assert code == 0, err
    assert out.startswith("scale factor ")


def test_turntable_bad_rates_exit_2(capsys):
    code, _, err = run(capsys, "turntable", "--rates-dps", "1,x,3")
    assert code == 2
    assert_one_line(err, "--rates-dps")


def test_vibration_table_prints_and_writes_json(tmp_path, capsys):
    out_file = tmp_path / "vib.json"
    code, out, err = run(capsys, "vibration-table", "--loop", "full", "--model", "paper",
                         "--freq-hz", "1,100", "--out", out_file)
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 2
    assert lines[0].split()[:4] == ["10", "deg/s", "1", "Hz:"]
    assert lines[0].endswith("hidden by the misalignment")
    assert lines[1].split()[:4] == ["10", "deg/s", "100", "Hz:"]
    assert lines[1].endswith("visible")
    document = strict_json(out_file.read_text())
    assert document["frequency_hz"] == [1.0, 100.0]
    assert document["misalignment_db"] == -80.0
    assert document["amplitude_dps"] == 10.0
    assert document["visible"] == [False, True]
    assert document["saturated"] == [False, False]
    assert document["noise_db"] == [None, None]  # no noise: -inf, written as null

    assert abs(document["coupling_db"][0] + 80.0) < 3.0
    assert document["coupling_db"][1] == pytest.approx(document["loop_coupling_db"][1],
                                                       abs=0.3)

def test_vibration_table_with_noise_and_amplitudes(capsys):
    # A small amplitude drowns the loop's coupling in pick-off noise; a large one does
    # not; beyond the range the DAC saturates.
    code, out, err = run(capsys, "vibration-table", "--loop", "full", "--model", "paper",
                         "--freq-hz", "100", "--amplitude-dps", "0.1,10,300",
                         "--noise", "1e-5")
    assert code == 0, err
    small, large, beyond = out.splitlines()
    assert small.endswith("hidden by the pick-off noise")
    assert large.endswith("visible")
    assert "DAC saturated or rotor lost" in beyond


def test_vibration_table_bad_frequency_exits_2(capsys):
    code, _, err = run(capsys, "vibration-table", "--freq-hz", "1,-3")
    assert code == 2
    assert_one_line(err, "--freq-hz")


def test_import_writes_json_for_a_json_out(capsys, tmp_path):
    """--out x.json wrote CSV into the .json file; now JSON, read back equal."""
    import json
    from pathlib import Path

    from support.cli import run as run_cli

    source = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "analyzer" \
        / "HP35665A_swept_sine_frf.DAT"
    out = tmp_path / "x.json"
    code, _, err = run_cli(capsys, "import", source, "--out", out)
    assert code == 0 and "(SDF, " in err and ", )" not in err, err
    document = json.loads(out.read_text())
    assert document["frequency_hz"][0] > 0 and len(document["frequency_hz"]) == 401
