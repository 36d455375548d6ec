"""The bench commands of ``mesg`` (sweep, turntable, vibration-table, import, compare),
in-process through :func:`mesg.cli.main`: the documented files, strict JSON, one-line
errors with the documented exit status.
"""

from __future__ import annotations

import argparse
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


def table_rows(stream) -> list[list[str]]:
    """The CSV rows of ``stream`` without the metadata block's ``#`` lines."""
    return [row for row in csv.reader(stream) if not row[0].startswith("#")]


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
        rows = table_rows(stream)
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
    rows = table_rows(x_csv.open(newline=""))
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
    assert len([line for line in lines if not line.startswith("#")]) == 402
    # the analyzer file's header, kept as metadata; no loop (an analyzer names none)
    assert "# format = SDF" in lines and "# data_type = Frequency response" in lines
    assert not any(line.startswith("# configuration") for line in lines)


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


def _without_header(source: Path, target: Path) -> Path:
    """``source`` as an older mesg (or a spreadsheet) wrote it: no metadata block."""
    target.write_text("".join(line for line in source.read_text(encoding="utf-8")
                              .splitlines(keepends=True) if not line.startswith("#")),
                      encoding="utf-8")
    return target


def test_compare_a_dsp_sweep_with_the_continuous_model_hints_at_the_digital_one(
        sweep_dir, capsys, tmp_path):
    """The virtual bench measures the DSP: its inner-loop position coupling is the DSP's
    finite floor, which the continuous loop decouples exactly; the hint names the
    digital model's error and the option. (A file whose header names the digital loop
    is compared with it: the hint is for files that name none.)"""
    old = _without_header(sweep_dir[0] / "frf.csv", tmp_path / "old.csv")
    args = ("compare", old, "--loop", "inner", "--path", "excite_x:pos_y")
    code, out, err = run(capsys, *args)
    assert code == 0, err
    first, hint = out.splitlines()
    assert "(continuous)" in first
    error = float(re.search(r"magnitude error max (\S+) dB", first).group(1))
    assert error > 10.0
    assert hint.startswith("hint: against the 20 kHz DSP model the magnitude error is ")
    assert hint.endswith("compare with --domain digital")
    digital = float(re.search(r"error is (\S+) dB", hint).group(1))
    code, out, err = run(capsys, *args, "--domain", "digital")
    assert code == 0 and "hint" not in out
    assert float(re.search(r"magnitude error max (\S+) dB", out).group(1)) == digital
    assert digital < 0.01


# --------------------------------------------------------------------------------------
# the files say which loop they hold; compare, identify and fit read it
# --------------------------------------------------------------------------------------

def test_the_sweep_csv_header_names_the_loop_the_dsp_and_the_units(sweep_dir, inner_loop):
    from mesg.cli.common import loop_record
    from mesg.digital import DigitalOptions
    from mesg.io.analyzer import read_csv_header

    header = read_csv_header(sweep_dir[0] / "frf.csv")
    record = loop_record(inner_loop, DigitalOptions())
    assert header.kind == "sweep"
    meta = header.metadata
    assert meta["test"] == "inner-verify" and meta["loop"] == record["label"]
    for key in ("configuration", "model", "stiffness_comp", "inner", "outer",
                "outer_damping", "domain", "method", "parameters", "nominal",
                "sample_rate_hz", "compute_delay_samples"):
        assert meta[key] == record[key], key
    assert meta["prewarp_hz"] == pytest.approx(record["prewarp_hz"], rel=1e-15)
    assert (meta["domain"], meta["outer"], meta["level_v"], meta["adc_bits"]) == \
        ("digital", None, 0.005, None)
    assert meta["units"]["excite_x"] == "V" and meta["stability"]["verdict"] == "stable"
    assert header.column_units == ("Hz", *["V/V"] * 6, "V", "0/1")
    # the table reads as the module documents, the block skipped
    table = np.loadtxt(sweep_dir[0] / "frf.csv", delimiter=",", comments="#", skiprows=1)
    assert table.shape == (8, 9)


def test_compare_of_an_inner_sweep_without_loop_options_models_the_inner_loop(
        sweep_dir, capsys, tmp_path):
    """Was: the full continuous loop, silently (33 dB off on pos_y)."""
    code, out, err = run(capsys, "compare", sweep_dir[0] / "frf.csv", "--path",
                         "excite_x:pos_y")
    assert code == 0 and err == "", err
    assert "vs model excite_x->pos_y (digital)" in out
    assert "; the loop from the file's header: the inner loop (rigid-body, " \
           "stiffness-comp 1, inner damped)" in out
    assert float(re.search(r"magnitude error max (\S+) dB", out).group(1)) < 0.01
    assert float(re.search(r"phase error max (\S+) deg", out).group(1)) < 0.1
    # the same numbers without the header: today's default, said in the line
    old = _without_header(sweep_dir[0] / "frf.csv", tmp_path / "old.csv")
    code, out, err = run(capsys, "compare", old, "--path", "excite_x:pos_y")
    assert code == 0, err
    first = out.splitlines()[0]
    assert "(continuous)" in first and "; loop assumed: the full loop (rigid-body, " \
        "stiffness-comp 1, inner damped, outer paper), the default (the file names no " \
        "loop; give --loop)" in first
    assert float(re.search(r"magnitude error max (\S+) dB", first).group(1)) > 10


@pytest.mark.parametrize(("option", "entry"), [
    (["--loop", "full"], "configuration = inner"),
    (["--model", "paper"], "model = rigid-body"),
    (["--stiffness-comp", "0.5"], "stiffness_comp = 1"),
    (["--inner", "seed"], "inner = damped"),
    (["--domain", "continuous"], "domain = digital"),
    (["--method", "zoh"], "method = tustin"),
    (["--prewarp-hz", "100"], "prewarp_hz = 1401.7"),
])
def test_compare_refuses_an_option_the_files_header_contradicts(sweep_dir, capsys, option,
                                                                entry):
    target = sweep_dir[0] / "frf.csv"
    code, out, err = run(capsys, "compare", target, "--path", "excite_x:pos_y", *option)
    assert (code, out) == (2, "")
    assert_one_line(err, f"mesg compare: {' '.join(option)} contradicts {target}'s header "
                         f"({entry}", "drop " + option[0])


def test_compare_accepts_options_that_agree_with_the_header(sweep_dir, capsys):
    code, out, err = run(capsys, "compare", sweep_dir[0] / "frf.csv", "--path",
                         "excite_x:pos_x", "--loop", "inner", "--domain", "digital",
                         "--stiffness-comp", "1", "--model", "rigid-body")
    assert code == 0, err
    assert float(re.search(r"magnitude error max (\S+) dB", out).group(1)) < 0.05


def test_compare_of_an_analyzer_file_says_which_loop_it_assumed(capsys):
    code, out, err = run(capsys, "compare", SDF_FILE, "--path", "excite_x:pos_x")
    assert code == 0, err
    assert "(continuous)" in out and "; loop assumed: the full loop (rigid-body, " \
        "stiffness-comp 1, inner damped, outer paper), the default" in out


def test_compare_notes_parameter_sets_other_than_the_files(tmp_path, capsys):
    target = tmp_path / "frf.json"
    gyro = str(Path("tests/data/other_gyro.toml"))
    code, _, err = run(capsys, "frf", "--loop", "stiffness", "--params", gyro,
                       "--f-min", "1", "--f-max", "100", "--points", "5", "--out", target)
    assert code == 0, err
    code, out, err = run(capsys, "compare", target, "--path", "excite_x:pos_x")
    assert code == 0, err
    assert "the loop from the file's header: the stiffness loop (rigid-body, " \
           "stiffness-comp 1)" in out
    assert f"the file's header names the parameters {gyro}, the model's are default " \
           "(seed Table 1)" in out
    code, out, err = run(capsys, "compare", target, "--path", "excite_x:pos_x",
                         "--params", gyro)
    assert code == 0, err
    assert "magnitude error max 0 dB" in out and "names the parameters" not in out


def test_a_header_no_loop_option_allows_is_one_line(sweep_dir, tmp_path, capsys):
    text = (sweep_dir[0] / "frf.csv").read_text(encoding="utf-8")
    bad = tmp_path / "bad.csv"
    bad.write_text(text.replace("# model = rigid-body", "# model = wobbly"),
                   encoding="utf-8")
    code, out, err = run(capsys, "compare", bad, "--path", "excite_x:pos_y")
    assert (code, out) == (1, "")
    assert_one_line(err, f"{bad}: header model = 'wobbly': expected one of rigid-body, paper")


def test_identify_refuses_a_test_or_option_the_header_contradicts(sweep_dir, capsys):
    target = sweep_dir[0] / "frf.csv"
    code, out, err = run(capsys, "identify", target, "--test", "closed-loop", "--quiet")
    assert (code, out) == (2, "")
    assert_one_line(err, f"mesg identify: --test closed-loop contradicts {target}'s header "
                         "(test = inner-verify)")
    code, out, err = run(capsys, "identify", target, "--test", "inner-verify", "--model",
                         "paper", "--quiet")
    assert (code, out) == (2, "")
    assert_one_line(err, f"--model paper contradicts {target}'s header (model = rigid-body)")
    code, out, err = run(capsys, "identify", target, "--test", "inner-verify", "--method",
                         "zoh", "--quiet")
    assert (code, out) == (2, "")
    assert_one_line(err, "--method zoh contradicts", "(method = tustin)")


def test_identify_models_the_loop_the_header_names(sweep_dir, capsys):
    """Without loop options, an inner sweep is fitted through the digital inner loop its
    header names (the start is the true set: the misfit is the analyzer's)."""
    target = sweep_dir[0] / "frf.csv"
    code, out, err = run(capsys, "identify", target, "--test", "inner-verify", "--fit",
                         "Je", "--starts", "0", "--delay", "held", "--quiet")
    assert code == 0, err
    assert out.splitlines()[-1] == (
        "  loop options from the files' headers: --model rigid-body, --inner damped, "
        f"--domain digital, --method tustin, --prewarp-hz 1401.73 ({target})")
    misfit = float(re.search(r"misfit (\S+) dB", out).group(1))
    assert misfit < 1e-3


def test_files_of_two_loops_are_refused_naming_both():
    from mesg.cli.bench_compare import loop_from_files
    from mesg.cli.common import UsageError

    files = [("a.csv", {"model": "paper"}), ("b.csv", {"inner": "damped"})]
    args = argparse.Namespace(model=None, inner="damped")
    taken = loop_from_files(args, "identify", files, ("model", "inner"))
    assert (args.model, taken) == ("paper", {"model": "a.csv"})
    args = argparse.Namespace(model=None, inner="damped")
    with pytest.raises(UsageError, match=r"^mesg identify: a.csv's header \(model = paper\) "
                                         r"contradicts c.csv's header \(model = rigid-body\): "
                                         "give files of one loop$"):
        loop_from_files(args, "identify", [*files, ("c.csv", {"model": "rigid-body"})],
                        ("model", "inner"))


def test_fit_says_which_loop_the_file_was_measured_on(sweep_dir, tmp_path, capsys):
    out = tmp_path / "fit.json"
    code, stdout, err = run(capsys, "fit", sweep_dir[0] / "frf.csv", "--path",
                            "excite_x:pos_x", "--order", "4", "--out", out)
    assert code == 0, err
    assert "; measured on the inner loop (rigid-body, digital tustin), test inner-verify " \
           "(the file's header)" in stdout.splitlines()[0]
    measured = json.loads(out.read_text())["measured_loop"]
    assert (measured["configuration"], measured["test"]) == ("inner", "inner-verify")


# --------------------------------------------------------------------------------------
# what lost the rotor
# --------------------------------------------------------------------------------------

def test_a_rotor_lost_to_the_adcs_quantisation_is_not_blamed_on_the_level(tmp_path, capsys):
    """Was: "lower --level-mv", which does nothing for a 4-bit ADC."""
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", "--points", "5",
                         "--adc-bits", "4", "--quiet", "--out", tmp_path / "q")
    assert code == 0, err
    first, *_, hint = out.splitlines()
    assert "ROTOR LOST at point 0 (1 Hz): the ADC's quantisation drives the DAC past its " \
           "limit; later points are not measured" in first
    assert hint.startswith("  hint: the DAC saturated at 1 of 5 points")
    assert "not the source level" in hint and "half its 1.25 V step (--adc-bits 4 over " \
        "+-10 V)" in hint and hint.endswith("raise --adc-bits to at least 10")
    assert "lower --level-mv" not in out
    summary = strict_json((tmp_path / "q" / "summary.json").read_text())
    assert summary["saturation_cause"] == "quantisation"
    # the bits it asks for hold the rotor, the DAC within its limit
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", "--points", "2",
                         "--f-min", "10", "--f-max", "20", "--adc-bits", "10", "--quiet",
                         "--out", tmp_path / "q10")
    assert code == 0, err
    assert out.startswith("inner-verify: 2 points, 0 with the DAC saturated, 0 with rotor "
                          "contact, 2.25 s simulated")
    assert "hint: the DAC saturated" not in out


def test_a_rotor_lost_to_the_level_is_told_to_lower_it_below_the_limit(tmp_path, capsys):
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", "--points", "2",
                         "--f-min", "10", "--f-max", "20", "--level-mv", "4000", "--quiet",
                         "--out", tmp_path / "l")
    assert code == 0, err
    assert "ROTOR LOST at point 0 (10 Hz): the source level drives the DAC past its limit" \
        in out
    hint = out.splitlines()[-1]
    limit = float(re.search(r"lower --level-mv below (\S+) \(now 4000\)$", hint).group(1))
    assert "the source level drives the DAC to" in hint
    assert 900 < limit < 4000
    summary = strict_json((tmp_path / "l" / "summary.json").read_text())
    assert summary["saturation_cause"] == "level"
    # below the level it names, the DAC stays within its limit
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", "--points", "2",
                         "--f-min", "10", "--f-max", "20", "--level-mv",
                         f"{0.9 * limit:g}", "--quiet", "--out", tmp_path / "l2")
    assert code == 0, err
    assert out.startswith("inner-verify: 2 points, 0 with the DAC saturated")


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

#: The lines before a vibration table's rows: the loop, the ratio and "visible".
VIBRATION_HEADER_LINES = 3


def _turntable_axis_lines(out: str, axis: str) -> str:
    """The lines of one axis of ``mesg turntable``'s output (after the loop line and the
    axis's own heading), unindented."""
    lines = out.splitlines()
    assert lines[0].startswith("turntable: the "), out
    heading = {"x": "rate about x (rate_x), read on drive_y:",
               "y": "rate about y (rate_y), read on drive_x:"}[axis]
    start = lines.index(heading) + 1
    block = []
    for line in lines[start:]:
        if not line.startswith("  "):
            break
        block.append(line[2:])
    return "".join(f"{line}\n" for line in block)


def test_turntable_with_too_few_rates_names_the_option(capsys):
    code, out, err = run(capsys, "turntable", "--rates-dps", "100,200")
    assert (code, out) == (2, "")
    assert_one_line(err, "mesg turntable: --rates-dps 100,200: 2 rate(s): give at least 3")


def test_turntable_prints_and_writes_json(tmp_path, capsys):
    out_file = tmp_path / "turntable.json"
    code, out, err = run(capsys, "turntable", "--out", out_file)
    assert code == 0, err
    assert err == ""
    out = _turntable_axis_lines(out, "x")
    assert out.count("\n") == 2
    # the simulated loop is linear: its nonlinearity and asymmetry are rounding, named so
    rounding = r"< 1e-09 %s \(rounding: the loop is linear\)"
    match = re.fullmatch(r"scale factor (\S+) mV/\(deg/s\), nonlinearity "
                         + rounding % "% FS" + ", asymmetry " + rounding % "%"
                         + r", fitted over 8 of 8 rates \(-180 to 180 deg/s\)\n"
                         r"linear range \+-(\S+) deg/s \(the largest rate the DAC "
                         r"rebalances without saturating\)\n", out)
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
    assert _turntable_axis_lines(out, "x").startswith("scale factor ")
    assert list(tmp_path.iterdir()) == []


def test_turntable_accepts_a_rate_list_starting_negative(capsys):
    code, out, err = run(capsys, "turntable", "--rates-dps", "-60,20,60")
    assert code == 0, err
    assert _turntable_axis_lines(out, "x").startswith("scale factor ")


def test_turntable_bad_rates_exit_2(capsys):
    code, _, err = run(capsys, "turntable", "--rates-dps", "1,x,3")
    assert code == 2
    assert_one_line(err, "--rates-dps")


def test_vibration_table_prints_and_writes_json(tmp_path, capsys):
    out_file = tmp_path / "vib.json"
    code, out, err = run(capsys, "vibration-table", "--loop", "full", "--model", "paper",
                         "--freq-hz", "1,100", "--out", out_file)
    assert code == 0, err
    lines = out.splitlines()[VIBRATION_HEADER_LINES:]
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
    small, large, beyond = out.splitlines()[VIBRATION_HEADER_LINES:]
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


# --------------------------------------------------------------------------------------
# what a user sees (issue 10): import by content, refused extensions, saturated rates,
# points below the noise, the stiffness figure
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["x.txt", "x", "x.CSV.bak", "x.DAT"])
def test_import_refuses_an_out_extension_it_cannot_write(tmp_path, capsys, name):
    code, out, err = run(capsys, "import", SDF_FILE, "--out", tmp_path / name)
    assert (code, out) == (2, "")
    assert_one_line(err, "mesg import: --out", ".csv or .json")
    assert list(tmp_path.iterdir()) == []


def test_import_json_reads_back_the_sdf(tmp_path, capsys):
    out_file = tmp_path / "meas.JSON"
    code, _, err = run(capsys, "import", SDF_FILE, "--out", out_file)
    assert code == 0, err
    assert_one_line(err, "401 points", "(JSON)")
    document = strict_json(out_file.read_text())
    sdf = read_sdf(SDF_FILE)
    (response,) = document["responses"]
    np.testing.assert_array_equal(document["frequency_hz"], sdf.frequency_hz)
    np.testing.assert_array_equal(np.array(response["re"]) + 1j * np.array(response["im"]),
                                  sdf.path("ch1", "ch2"))


def test_import_tells_formats_apart_by_content(tmp_path, capsys):
    """A CSV named .txt was taken for a DSA ASCII set ("lacks x.HDR"); an SDF file named
    .csv for a CSV: each is read as what it holds."""
    code, csv_text, err = run(capsys, "import", SDF_FILE)
    assert code == 0, err
    (tmp_path / "meas.txt").write_text(csv_text, encoding="utf-8")
    code, again, err = run(capsys, "import", tmp_path / "meas.txt")
    assert code == 0, err

    def provenance(text: str) -> tuple[list[str], list[str]]:
        """The lines naming the file read, and the rest."""
        lines = text.splitlines()
        where = [line for line in lines if line.startswith(("# source = ", "# format = "))]
        return where, [line for line in lines if line not in where]

    assert provenance(again)[1] == provenance(csv_text)[1]
    assert provenance(again)[0] == [f"# source = {tmp_path / 'meas.txt'}", "# format = CSV"]
    (tmp_path / "sdf.csv").write_bytes(SDF_FILE.read_bytes())
    code, from_sdf, err = run(capsys, "import", tmp_path / "sdf.csv")
    assert code == 0, err
    assert provenance(from_sdf)[1] == provenance(csv_text)[1]
    assert provenance(from_sdf)[0] == [f"# source = {tmp_path / 'sdf.csv'}", "# format = SDF"]


def test_import_of_an_unknown_file_is_one_line(tmp_path, capsys):
    lone = tmp_path / "lone.TXT"
    lone.write_text("2.2e-03\n2.1e-03\n", encoding="utf-8")
    code, out, err = run(capsys, "import", lone)
    assert (code, out) == (1, "")
    assert_one_line(err, str(lone), "without its DSA ASCII header lone.HDR", "'2.2e-03'")
    junk = tmp_path / "junk.dat"
    junk.write_bytes(b"\x01\x02binary")
    code, out, err = run(capsys, "import", junk)
    assert (code, out) == (1, "")
    assert_one_line(err, str(junk), "not an FRF file mesg reads", "binary data",
                    "SDF binary", "DSA ASCII", "CSV")


def test_turntable_names_the_saturated_rates(tmp_path, capsys):
    out_file = tmp_path / "t.json"
    code, out, err = run(capsys, "turntable", "--rates-dps", "-300,-100,0,100,300",
                         "--out", out_file)
    assert code == 0, err
    lines = _turntable_axis_lines(out, "x").splitlines()
    assert "fitted over 3 of 5 rates (-100 to 100 deg/s)" in lines[0]
    match = re.fullmatch(r"linear range \+-(\S+) deg/s .*", lines[1])
    assert match and float(match.group(1)) == pytest.approx(RANGE_DPS, rel=5e-3)
    assert lines[2].startswith("saturated, left out of the fit: -300, 300 deg/s (beyond "
                               "the range")
    document = strict_json(out_file.read_text())
    assert document["saturated_rates_dps"] == [-300.0, 300.0]
    assert document["fitted_rates_dps"] == [-100.0, 0.0, 100.0]
    # the same line without the saturated rates: it differs now
    code, quiet, _ = run(capsys, "turntable", "--rates-dps", "-100,0,100")
    quiet = _turntable_axis_lines(quiet, "x")
    assert quiet.splitlines()[0] != lines[0] and len(quiet.splitlines()) == 2


def test_sweep_leaves_out_points_below_the_noise_and_says_what_to_change(tmp_path, capsys):
    """The decoupled path pos_y sits below the pick-off noise at low frequency: its
    points are left out of the largest error (was: "72.5 dB, 171 deg"), counted, and
    the hint names the options to change."""
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", "--f-min", "2",
                         "--f-max", "20", "--points", "3", "--noise", "1e-5", "--quiet",
                         "--out", tmp_path / "n")
    assert code == 0, err
    pos_y = next(line for line in out.splitlines() if "-> pos_y" in line)
    assert "no point to compare with the digital model: 3 with SNR too low" in pos_y
    pos_x = next(line for line in out.splitlines() if "-> pos_x" in line)
    assert float(re.search(r"model (\S+) dB", pos_x).group(1)) < 1.0
    hint = out.splitlines()[-1]
    assert hint.startswith("  hint: points below the noise floor: raise --level-mv (now 5)")
    assert "--integrate-cycles (now 10)" in hint
    summary = strict_json((tmp_path / "n" / "summary.json").read_text())
    error = summary["error_vs_digital_model"]["pos_y"]
    assert error["max_abs_db"] is None and error["left_out"]["low_snr"] == 3
    assert error["max_abs_db_all_points"] > 10


def test_stiffness_sweep_draws_the_stiffness(tmp_path, capsys):
    code, out, err = run(capsys, "sweep", "--test", "stiffness", "--f-min", "10",
                         "--f-max", "100", "--points", "3", "--quiet", "--out",
                         tmp_path / "s")
    assert code == 0, err
    assert "wrote frf.csv, sweep.png, stiffness.png, summary.json" in out
    line = next(ln for ln in out.splitlines() if "suspension stiffness" in ln)
    low, high = (float(v) for v in re.search(r"stiffness (\S+) to (\S+) N m/rad",
                                             line).groups())
    assert 1e-5 < low <= high < 2e-5
    assert (tmp_path / "s" / "stiffness.png").read_bytes().startswith(PNG_SIGNATURE)
    summary = strict_json((tmp_path / "s" / "summary.json").read_text())
    np.testing.assert_allclose(summary["suspension_stiffness_n_m_per_rad"],
                               summary["model_suspension_stiffness_n_m_per_rad"], rtol=1e-3)
    assert all(u < 1e-3 * s for u, s in zip(
        summary["suspension_stiffness_uncertainty_n_m_per_rad"],
        summary["suspension_stiffness_n_m_per_rad"], strict=True))


def test_compare_leaves_out_a_sweeps_noisy_points(tmp_path, capsys):
    code, _, err = run(capsys, "sweep", "--test", "inner-verify", "--f-min", "2",
                       "--f-max", "400", "--points", "4", "--noise", "1e-5", "--quiet",
                       "--out", tmp_path / "n")
    assert code == 0, err
    code, out, err = run(capsys, "compare", tmp_path / "n" / "frf.csv", "--loop", "inner",
                         "--domain", "digital", "--path", "excite_x:pos_y")
    assert code == 0, err
    # the default noise seed (0) makes it the same 3 points each time
    assert "1 point at 400 Hz" in out
    assert "; 3 of 4 points left out: 3 with SNR too low (95 % uncertainty >= 50 % of " \
           "the value)" in out, out
    assert float(re.search(r"magnitude error max (\S+) dB", out).group(1)) < 3


@pytest.mark.parametrize("name", ["cmp.pdf", "cmp", "cmp.jpg"])
def test_compare_refuses_a_plot_it_cannot_write(tmp_path, capsys, name):
    code, out, err = run(capsys, "compare", SDF_FILE, "--loop", "inner", "--path",
                         "excite_x:pos_x", "--plot", tmp_path / name)
    assert (code, out) == (2, "")
    assert_one_line(err, "mesg compare: --plot", ".png or .svg")
    assert list(tmp_path.iterdir()) == []


def test_compare_svg_plot_is_the_same_bytes_twice(tmp_path, capsys):
    for name in ("a.svg", "b.svg"):
        code, _, err = run(capsys, "compare", SDF_FILE, "--loop", "inner", "--path",
                           "excite_x:pos_x", "--plot", tmp_path / name)
        assert code == 0, err
    data = (tmp_path / "a.svg").read_bytes()
    assert data.startswith(b"<?xml") and data == (tmp_path / "b.svg").read_bytes()


# --------------------------------------------------------------------------------------
# turntable per axis, vibration-table headers (an anisotropic rotor)
# --------------------------------------------------------------------------------------

#: An anisotropic 18,000 rpm MESG: Kv_x 2.1e-9 and Kv_y 1.95e-9 give the two axes
#: different scale factors (H/Kv of the torquer that holds each) and ranges.
GYRO_18K = Path(__file__).resolve().parent / "data" / "gyro_18k.toml"
H_18K = 2.0e-12 * 18000.0 * 2 * math.pi / 60
KV_18K = (2.1e-9, 1.95e-9)


@pytest.fixture(scope="module")
def gyro_18k():
    return GYRO_18K


def test_turntable_measures_both_axes_of_an_anisotropic_rotor(gyro_18k, tmp_path, capsys):
    """Rate about x is held by the y torquer (drive_y = H/Kv_y rate), rate about y by
    the x torquer (drive_x = -H/Kv_x rate); each range is that torquer's static limit
    Ka dac_limit Kv / H."""
    out_file = tmp_path / "t.json"
    code, out, err = run(capsys, "turntable", "--params", gyro_18k, "--rates-dps",
                         "-150,-50,-10,10,50,150", "--out", out_file)
    assert code == 0, err
    assert out.startswith("turntable: the full loop (rigid-body")
    assert f"parameters: {gyro_18k}" in out.splitlines()[0]
    document = strict_json(out_file.read_text())
    for axis, sign, torquer in (("x", 1.0, 1), ("y", -1.0, 0)):
        lines = _turntable_axis_lines(out, axis).splitlines()
        scale = float(re.match(r"scale factor (\S+) mV", lines[0]).group(1))
        closed = sign * 1e3 * H_18K / KV_18K[torquer] * math.radians(1.0)
        assert scale == pytest.approx(closed, rel=1e-5)
        limit = math.degrees(2.54 * 1.25 * KV_18K[torquer] / H_18K)
        span = float(re.match(r"linear range \+-(\S+) deg/s", lines[1]).group(1))
        assert span == pytest.approx(limit, rel=2e-3)
        block = document["axes"][axis]
        assert (block["input"], block["output"]) == (f"rate_{axis}",
                                                     f"drive_{'y' if axis == 'x' else 'x'}")
        assert block["scale_factor_mv_per_dps"] == pytest.approx(closed, rel=1e-5)
        assert block["range_dps"] == pytest.approx(span, rel=1e-4)
        assert block["saturated_rates_dps"] == [-150.0, 150.0]
    assert document["axes"]["y"]["range_dps"] > document["axes"]["x"]["range_dps"] + 5


def test_turntable_axis_y_alone_and_x_alone_on_an_anisotropic_rotor(gyro_18k, capsys):
    code, out, err = run(capsys, "turntable", "--params", gyro_18k, "--rates-dps",
                         "-50,10,50", "--axis", "y")
    assert code == 0, err
    assert "rate about x" not in out
    scale = float(re.match(r"scale factor (\S+) mV", _turntable_axis_lines(out, "y")).group(1))
    assert scale == pytest.approx(-1e3 * H_18K / KV_18K[0] * math.radians(1.0), rel=1e-5)
    code, out, err = run(capsys, "turntable", "--params", gyro_18k, "--rates-dps",
                         "-50,10,50", "--axis", "x")
    assert code == 0, err
    assert "rate about y" not in out and "the rotor is anisotropic" in out


def test_turntable_of_an_isotropic_rotor_rates_about_x_and_names_it(capsys):
    code, out, err = run(capsys, "turntable", "--rates-dps", "-60,20,60")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("turntable: the full loop") and "parameters:" in lines[0]
    assert lines[1] == "rate about x (rate_x), read on drive_y:"
    assert "rate about y" not in out


def test_vibration_table_names_its_loop_ratio_units_and_visible(capsys, tmp_path):
    out_file = tmp_path / "v.json"
    code, out, err = run(capsys, "vibration-table", "--freq-hz", "1,100", "--identify",
                         "--out", out_file)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("vibration-table: the full loop")
    assert "coupling = |rate_out_x| / |rate_out_y| at the table frequency" in lines[1]
    assert "eps = 0.0001 rad" in lines[1]  # -80 dB
    assert lines[2].startswith("visible: the loop's own coupling is at least 6 dB above "
                               "both the misalignment and the pick-off noise floor")
    assert lines[3].startswith("identified: eps, the misalignment angle in rad")
    identified = next(line for line in lines if "identified misalignment" in line)
    eps = float(re.search(r"eps = (\S+) rad", identified).group(1))
    assert eps == pytest.approx(1e-4, rel=1e-6)
    # "visible" as defined in the header: the JSON's verdicts follow it
    document = strict_json(out_file.read_text())
    own = np.array(document["loop_coupling_db"])
    expected = (own >= document["misalignment_db"] + 6.0) & ~np.array(document["saturated"])
    assert document["visible"] == expected.tolist()
    rows = lines[4:6]
    assert [row.endswith(": visible") for row in rows] == document["visible"]
