"""``mesg fit``: the real HP 35665A file, mesg's multi-path CSV, and the refusals (one
line, exit 2 for arguments, 1 for files and values)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from support.cli import assert_one_line, run

from mesg.ident.rational import evaluate_rational
from mesg.io import frf_to_csv
from mesg.response import FrequencyResponse

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "analyzer"
HP = DATA / "HP35665A_swept_sine_frf.DAT"
SPECTRUM = DATA / "ASCII3KH.TXT"

#: The residual of the order mesg fit --auto chooses for the HP file (order 5, measured:
#: magnitude rms 0.0130 / max 0.0349 dB, phase rms 0.098 / max 0.268 deg, relative rms
#: 0.00228 / max 0.00531); the bounds leave room for rounding across BLAS builds.
HP_BOUNDS = {"rms_db": 0.02, "max_db": 0.05, "rms_deg": 0.15, "max_deg": 0.4,
             "rms_relative": 3e-3, "max_relative": 7e-3}

RESIDUAL = re.compile(r"residual: magnitude rms (\S+) dB, max (\S+) dB; phase rms (\S+) deg, "
                      r"max (\S+) deg; relative complex error rms (\S+), max (\S+) "
                      r"\(largest at (\S+) Hz\)")


def test_the_hp_file_is_fitted_with_a_stated_residual(capsys, tmp_path):
    out, plot = tmp_path / "model.json", tmp_path / "fit.png"
    code, stdout, stderr = run(capsys, "fit", HP, "--auto", "--out", out, "--plot", plot)
    assert code == 0, stderr
    assert stderr == ""
    assert "ch1->ch2: 401 points 20-20000 Hz, relative weighting" in stdout
    assert "order 5: auto: the smallest order within 2x of the best" in stdout
    assert "stable: all 5 poles in the left half plane" in stdout
    assert "orders tried (weighted rms residual): 1: " in stdout
    printed = [float(v) for v in RESIDUAL.search(stdout).groups()]
    document = json.loads(out.read_text())
    residual = document["residual"]
    for value, name in zip(printed, ["rms_db", "max_db", "rms_deg", "max_deg",
                                     "rms_relative", "max_relative"], strict=False):
        assert value < HP_BOUNDS[name], (name, value)
        assert value == pytest.approx(residual[name], rel=2e-3)  # printed to 3 digits
    assert printed[6] == pytest.approx(residual["worst_hz"], rel=1e-5)
    assert document["order"] == 5 and document["stable"] is True
    assert document["source"] == str(HP)
    assert document["path"] == {"input": "ch1", "output": "ch2"}
    assert document["band"] == {"f_min_hz": 20.0, "f_max_hz": pytest.approx(20000.0),
                                "points": 401}
    # the JSON is the model: its residual against the file is the one stated
    from mesg.io.analyzer import read_measured

    measured = read_measured(HP)
    poles = [complex(*p) for p in document["poles_rad_s"]]
    assert all(p.real < 0 for p in poles) and len(poles) == 5
    model = evaluate_rational(poles, [complex(*r) for r in document["residues_rad_s"]],
                              document["d"], document["e_s"], measured.frequency_hz)
    h = measured.data[:, 0, 0]
    assert np.max(np.abs(model - h) / np.abs(h)) == pytest.approx(residual["max_relative"],
                                                                  rel=1e-9)
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {out}, {plot}" in stdout


def test_given_order_and_window(capsys):
    code, stdout, stderr = run(capsys, "fit", HP, "--order", "4", "--f-min", "100",
                               "--f-max", "5000", "--weight", "uniform")
    assert code == 0, stderr
    assert "uniform weighting" in stdout and "order 4: given (--order 4)" in stdout
    points = int(re.search(r"(\d+) points ", stdout).group(1))
    f = read_hp_frequencies()
    assert points == int(np.count_nonzero((f >= 100) & (f <= 5000)))
    assert "orders tried" not in stdout


def read_hp_frequencies():
    from mesg.io.analyzer import read_measured

    return read_measured(HP).frequency_hz


@pytest.fixture(scope="module")
def sweep_csv(tmp_path_factory):
    """A mesg FRF CSV with two paths: excite_x -> pos_x (two real poles, a pair) and
    excite_x -> pos_y (one pair)."""
    f = np.geomspace(1.0, 1e3, 120)
    two_pi = 2 * np.pi
    pos_x = evaluate_rational(two_pi * np.array([-3.0, -300.0, -2 + 40j, -2 - 40j]),
                              two_pi * np.array([10.0, 500.0, 5 + 1j, 5 - 1j]), 0.1, 0.0, f)
    pos_y = evaluate_rational(two_pi * np.array([-10 + 80j, -10 - 80j]),
                              two_pi * np.array([3j, -3j]), 0.0, 0.0, f)
    frf = FrequencyResponse(f, np.stack([pos_x, pos_y], axis=1)[:, :, None],
                            ("excite_x",), ("pos_x", "pos_y"))
    path = tmp_path_factory.mktemp("fit") / "frf.csv"
    path.write_text(frf_to_csv(frf))
    return path


def test_a_path_of_a_multi_path_file(capsys, sweep_csv):
    code, stdout, stderr = run(capsys, "fit", sweep_csv, "--path", "excite_x:pos_x",
                               "--auto")
    assert code == 0, stderr
    assert "order 4: auto: the smallest order at the numerical floor" in stdout
    assert "120 points" in stdout
    code, stdout, stderr = run(capsys, "fit", sweep_csv, "--path", "excite_x:pos_y",
                               "--order", "2")
    assert code == 0, stderr
    assert "excite_x->pos_y: 120 points" in stdout
    assert re.search(r"80\.6\d* Hz, damping ratio 0\.124", stdout)  # |p| = hypot(10, 80)


@pytest.mark.parametrize("args, fragments", [
    (["--order", "4"], ["holds 2 paths (excite_x:pos_x, excite_x:pos_y)",
                        "choose one with --path"]),
    (["--order", "4", "--path", "excite_x:rate_z"], ["--path 'excite_x:rate_z'",
                                                     "holds excite_x:pos_x, excite_x:pos_y"]),
    (["--order", "4", "--path", "excite_x"], ["expected INPUT:OUTPUT"]),
])
def test_paths_refused(capsys, sweep_csv, args, fragments):
    code, stdout, stderr = run(capsys, "fit", sweep_csv, *args)
    assert code == 2 and stdout == ""
    assert_one_line(stderr, "mesg fit", *fragments)


@pytest.mark.parametrize("args, fragments", [
    (["--order", "6", "--auto"], ["--auto: not allowed with argument --order"]),
    ([], ["one of the arguments --order --auto is required"]),
    (["--order", "0"], ["--order '0': expected a whole number >= 1"]),
    (["--order", "-3"], ["--order '-3': expected a whole number >= 1"]),
    (["--order", "2.5"], ["--order '2.5'"]),
    (["--order", "201"], ["--order '201': expected a whole number from 1 to 200"]),
    (["--order", "4", "--max-order", "8"], ["--max-order: it bounds the --auto search"]),
    (["--auto", "--plot", "fit.pdf"], ["--plot 'fit.pdf': expected a .png or .svg"]),
    (["--auto", "--f-min", "500", "--f-max", "100"], ["--f-min 500 Hz is not below"]),
    (["--auto", "--f-min", "30000"], ["no measured point", "inside the frequency window"]),
    (["--auto", "--weight", "log"], ["--weight: invalid choice: 'log'"]),
])
def test_bad_arguments_exit_2(capsys, args, fragments):
    code, stdout, stderr = run(capsys, "fit", HP, *args)
    assert code == 2 and stdout == ""
    assert_one_line(stderr, *fragments)


@pytest.mark.parametrize("args, fragments", [
    ([HP, "--order", "8", "--f-min", "100", "--f-max", "110"],
     ["5 frequency points for order 8", "needs at least 10 points"]),
    ([SPECTRUM, "--auto"], ["auto-power spectrum", "not a frequency response"]),
    ([DATA / "missing.DAT", "--auto"], ["missing.DAT"]),
])
def test_bad_files_and_values_exit_1(capsys, args, fragments):
    code, stdout, stderr = run(capsys, "fit", *args)
    assert code == 1 and stdout == ""
    assert_one_line(stderr, "mesg: error:", *fragments)


def test_unwritable_output_exit_1(capsys, tmp_path):
    code, stdout, stderr = run(capsys, "fit", HP, "--order", "2",
                               "--out", tmp_path / "no" / "model.json")
    assert code == 1
    assert_one_line(stderr, "mesg: error:", "does not exist")


@pytest.fixture(scope="module")
def sparse_sharp_csv(tmp_path_factory):
    """A real pole at 30 Hz and a pair at 590 Hz, damping 0.001 (1.18 Hz wide), measured
    at 21 log-spaced points 1-1000 Hz: the measured points around 590 Hz are 501.2 and
    707.9 Hz, 206.8 Hz apart, so none sits on the resonance."""
    f = np.geomspace(1.0, 1e3, 21)
    two_pi = 2 * np.pi
    wn, zeta = two_pi * 590.0, 0.001
    pair = complex(-zeta * wn, wn * np.sqrt(1 - zeta ** 2))
    h = evaluate_rational(np.array([-two_pi * 30.0, pair, pair.conjugate()]),
                          two_pi * np.array([30.0, 5j, -5j]), 0.2, 0.0, f)
    frf = FrequencyResponse(f, h[:, None, None], ("excite_x",), ("rate_out_x",))
    path = tmp_path_factory.mktemp("sharp") / "sharp.csv"
    path.write_text(frf_to_csv(frf))
    return path


def test_a_resonance_between_measured_points_is_a_warning(capsys, sparse_sharp_csv, tmp_path):
    out = tmp_path / "sharp.json"
    code, stdout, stderr = run(capsys, "fit", sparse_sharp_csv, "--auto", "--out", out)
    assert code == 0, stderr
    assert stderr == ""  # converged: the resonance is a warning of the report, not an error
    assert "order 3: auto: the smallest order at the numerical floor" in stdout
    assert ("  warning: the pair at 590 Hz, damping 0.001, is 1.2 Hz wide and falls between "
            "measured points 207 Hz apart: its height and damping are the model's, not the "
            "data's") in stdout
    between = json.loads(out.read_text())["resonances_between_points"]
    assert len(between) == 1
    assert between[0]["frequency_hz"] == pytest.approx(590.0, rel=1e-9)
    assert between[0]["damping_ratio"] == pytest.approx(0.001, rel=1e-6)
    assert between[0]["width_hz"] == pytest.approx(2 * 0.001 * 590.0, rel=1e-6)
    f = np.geomspace(1.0, 1e3, 21)
    assert between[0]["gap_hz"] == pytest.approx(f[19] - f[18], rel=1e-12)


def test_the_figure_title_marks_the_resonance_and_the_non_convergence(sparse_sharp_csv):
    from mesg.cli.fit import _figure_title
    from mesg.ident.rational import auto_fit, vector_fit
    from mesg.io.analyzer import read_measured

    measured = read_measured(sparse_sharp_csv)
    f, h = measured.frequency_hz, measured.data[:, 0, 0]
    title = _figure_title("sharp.csv", "excite_x", "rate_out_x", auto_fit(f, h))
    assert title == ("sharp.csv excite_x→rate_out_x: rational fit, order 3 (model = fit)\n"
                     "peak between measured points (the model's, not the data's) at 590 Hz")
    title = _figure_title("sharp.csv", "excite_x", "rate_out_x", vector_fit(f, h, 5))
    assert title.splitlines()[1].startswith("NOT converged; peak between measured points")
    clean = vector_fit(f, h, 1)  # a real pole only: nothing to mark
    assert clean.converged and not clean.between_points
    assert "\n" not in _figure_title("sharp.csv", "excite_x", "rate_out_x", clean)


def test_a_given_order_that_does_not_converge_warns_on_stderr(capsys, sparse_sharp_csv):
    code, stdout, stderr = run(capsys, "fit", sparse_sharp_csv, "--order", "5")
    assert code == 0
    warning = ("order 5: the pole relocation did not converge in 100 iterations (the poles "
               "still move): the model is the last iterate, not a fit of that order; try "
               "another --order or --auto")
    assert stderr == f"mesg: warning: fit sharp.csv excite_x->rate_out_x: {warning}\n"
    assert f"  warning: {warning}" in stdout
    assert "pole relocation NOT converged after 100 iterations" in stdout
    assert "warning: the pair at 590 Hz" in stdout
