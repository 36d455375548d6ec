"""Misalignment and residual coupling separated from angular-vibration-table runs
(mesg.ident.vibration, ``mesg vibration-table --identify/--from-csv``).

The gyro is not Table 1 (15,000 rpm, Je 8e-13); its true plant is off from the nominal
set (which built Gc, Kc, D and O) by a few per cent in H, Je, lambda and C. The tones of
the virtual table agree with the z-domain FRF to about 1e-12 after the 1 s settle
(measured: eps recovered to 2.5e-13 with the reversal, 3e-11 with one mounting), so the
noiseless tolerances below (1e-9, 1e-7) leave two orders of margin.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from support.cli import assert_one_line, run

import mesg
from mesg.digital.model import DigitalOptions
from mesg.errors import MeasuredDataError
from mesg.ident.parameters import apply
from mesg.ident.vibration import (
    IdentificationError,
    VibrationData,
    identify_vibration,
    loop_ratios,
    read_vibration_csv,
    run_vibration_table,
)
from mesg.loop import Loop

NAMES = ("H", "Je", "lam", "C")
TRUE_ERRORS = np.array([0.03, -0.02, 0.04, -0.05])  # plant / nominal - 1
F_HZ = np.array([2.0, 5.0, 20.0, 60.0])
EPS = 1e-4  # -80 dB


@pytest.fixture(scope="module")
def nominal():
    p = mesg.load_params()
    r = p.rotor
    return replace(p, rotor=replace(r, spin_rpm=15000.0, Je=(8.0e-13, 8.0e-13), H=r.H * 1.25,
                                    lam=(r.lam[0] * 1.25, r.lam[1] * 1.25)))


@pytest.fixture(scope="module")
def loop(nominal):
    return Loop.build(apply(nominal, NAMES, np.log1p(TRUE_ERRORS)), nominal=nominal)


@pytest.fixture(scope="module")
def data(loop):
    return run_vibration_table(loop, F_HZ, 10.0, misalignment_db=-80.0)


@pytest.fixture(scope="module")
def own(loop):
    return loop_ratios(loop, F_HZ)[0]


def _normal_only(data):
    sig = (None, None) if data.cross_sigma is None else (data.cross_sigma[:1],
                                                         data.sensing_sigma[:1])
    return replace(data, mountings=(1,), cross=data.cross[:1], sensing=data.sensing[:1],
                   cross_sigma=sig[0], sensing_sigma=sig[1])


def test_ratio_is_coupling_plus_misalignment_term(loop, data, own):
    """The physics the estimator rests on: r = c + s eps (g - r h), exactly."""
    c, g, h = loop_ratios(loop, F_HZ)
    for row, s in enumerate(data.mountings):
        r = data.ratio[row]
        assert np.all(np.abs(r - (c + s * EPS * (g - r * h))) <= 1e-12 * np.abs(c))
    np.testing.assert_allclose(g, -1.0, atol=1e-12)  # isotropic: the misalignment is -eps


def test_reversal_separates_noiseless(data, loop, own):
    ident = identify_vibration(loop, data)
    assert ident.method == "reversal" and "model-free" in ident.verdict
    assert abs(ident.misalignment - EPS) <= 1e-9 * EPS
    assert ident.misalignment_db_interval[0] <= -80.0 <= ident.misalignment_db_interval[1]
    np.testing.assert_allclose(ident.coupling, own, rtol=1e-9)
    # the fit frees Kn too (DEFAULT_PARAMETERS), whose true error here is 0
    np.testing.assert_allclose(ident.parameter_errors, np.append(TRUE_ERRORS, 0.0), atol=1e-5)
    assert ident.unseparated == ()


def test_one_mounting_separates_through_the_model(data, loop, own):
    """With a stated resolution (1e-10 of the sensing tone): eps and the coupling curve
    within their intervals, the verdict naming the separation model-based."""
    one = _normal_only(data)
    resolution = 1e-10 * np.abs(one.sensing)
    ident = identify_vibration(loop, replace(one, cross_sigma=resolution,
                                             sensing_sigma=resolution))
    assert ident.method == "model" and "model's shapes only" in ident.verdict
    assert abs(ident.misalignment - EPS) <= 1e-7 * EPS
    assert abs(ident.misalignment.real - EPS) <= ident.misalignment_halfwidth[0]
    error = ident.coupling - own
    assert np.all(np.abs(error) <= ident.coupling_halfwidth)
    assert np.all((ident.coupling_db_interval[:, 0] <= 20 * np.log10(abs(own)))
                  & (20 * np.log10(abs(own)) <= ident.coupling_db_interval[:, 1]))


def test_noisy_true_misalignment_inside_interval(loop):
    data = run_vibration_table(loop, F_HZ, 10.0, misalignment_db=-80.0,
                               options=DigitalOptions(noise_v_per_rthz=1e-6),
                               rng=np.random.default_rng(7))
    assert data.cross_sigma is not None
    ident = identify_vibration(loop, data)
    assert ident.sigma_from == "uncertainties"
    assert abs(ident.misalignment.real - EPS) <= ident.misalignment_halfwidth[0]
    assert abs(ident.misalignment.imag) <= ident.misalignment_halfwidth[1]
    low, high = ident.misalignment_db_interval
    assert low <= -80.0 <= high and high - low < 3.0
    # lambda and C move the coupling by about -100 dB per unit: the noise hides them
    assert ident.unseparated and all("lam" in u or "C" in u for u in ident.unseparated)
    assert np.isnan(ident.parameter_errors[2:4]).all()
    low, high = ident.parameter_intervals[4]  # Kn, whose true error is 0, is determined
    assert low <= 0.0 <= high


def test_unmodelled_error_biases_one_mounting_not_the_reversal(nominal):
    """Kn off by 3 % outside the fitted parameters: the reversal stays exact (model-free),
    one mounting reads part of it as misalignment."""
    plant = apply(nominal, ("Kn",), np.log1p(np.array([0.03])))
    loop = Loop.build(plant, nominal=nominal)
    data = run_vibration_table(loop, F_HZ[:3], 10.0, misalignment_db=-80.0)
    assert abs(identify_vibration(loop, data).misalignment - EPS) <= 1e-9 * EPS
    biased = identify_vibration(loop, _normal_only(data), parameters=("H", "Je"))
    assert abs(biased.misalignment - EPS) > 1e-3 * EPS


def test_one_frequency_one_mounting_refused(data, loop):
    one = _normal_only(data)
    single = VibrationData(F_HZ[:1], (1,), one.cross[:, :1], one.sensing[:, :1])
    with pytest.raises(IdentificationError, match="2 real data for 7 unknowns.*cannot be "
                                                  "separated"):
        identify_vibration(loop, single)
    with pytest.raises(IdentificationError, match="no degrees of freedom"):
        identify_vibration(loop, single, parameters=())


def _write_csv(path, data) -> None:
    rows = ["frequency_hz,cross_re,cross_im,sensing_re,sensing_im,reversed_cross_re,"
            "reversed_cross_im,reversed_sensing_re,reversed_sensing_im"]
    for k, f in enumerate(data.frequency_hz):
        cells = [f]
        for j in range(2):
            cells += [data.cross[j, k].real, data.cross[j, k].imag,
                      data.sensing[j, k].real, data.sensing[j, k].imag]
        rows.append(",".join(repr(float(v)) for v in cells))
    path.write_text("\n".join(rows) + "\n")


def test_csv_round_trip(tmp_path, data):
    path = tmp_path / "table.csv"
    _write_csv(path, data)
    read = read_vibration_csv(path)
    assert read.mountings == (1, -1)
    np.testing.assert_array_equal(read.ratio, data.ratio)


@pytest.mark.parametrize("text, fragment", [
    ("frequency_hz,cross_re,cross_im,sensing_re\n1,0,0,1\n", "'sensing_im' missing"),
    ("frequency_hz,cross_re,cross_im,sensing_re,sensing_im\n1,0,x,1,0\n",
     "(line 2): '1,0,x,1,0': expected numbers"),
    ("frequency_hz,cross_re,cross_im,sensing_re,sensing_im\n2,0,0,1,0\n1,0,0,1,0\n",
     "(line 3): frequency_hz = 1"),
    ("frequency_hz,cross_re,cross_im,sensing_re,sensing_im\n1,0,0,0,0\n", "no sensing tone"),
    ("frequency_hz,cross_re,cross_im,sensing_re,sensing_im,cross_sigma,sensing_sigma\n"
     "1,0,0,1,0,0,1\n", "cross_sigma = 0"),
    ("frequency_hz,cross_re,cross_im,sensing_re,sensing_im,phase\n1,0,0,1,0,0\n",
     "unknown column 'phase'"),
    ("frequency_hz,cross_re,cross_im,sensing_re,sensing_im\n", "at least one data row"),
])
def test_bad_csv_one_line(tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(MeasuredDataError) as info:
        read_vibration_csv(path)
    message = str(info.value)
    assert "\n" not in message and fragment in message and "bad.csv" in message


def test_cli_identify_prints_estimate_next_to_table(tmp_path, capsys):
    nominal = tmp_path / "nominal.toml"
    nominal.write_text("[rotor]\nJe = 7.3e-13\nC = 4.0e-11\n")
    out = tmp_path / "v.json"
    code, text, err = run(capsys, "vibration-table", "--freq-hz", "5,20,60", "--identify",
                          "--nominal", nominal, "--out", out)
    assert code == 0, err
    lines = text.splitlines()
    assert len([x for x in lines if x.endswith("visible")]) == 3  # the table's lines stay
    assert "identified misalignment -80.000 dB" in text and "(table given -80 dB" in text
    rows = [x for x in lines if x.startswith(" ")]  # the header lines define the terms
    assert sum("own coupling" in x for x in rows) == 3
    assert sum(x.count("loop alone") for x in rows) == 6
    assert "Je -1.78 %" in text and "separated by reversal" in text
    document = json.loads(out.read_text())
    ident = document["identification"]
    assert ident["method"] == "reversal" and ident["table_misalignment_db"] == -80.0
    assert abs(ident["misalignment_db"] + 80.0) < 1e-6


def test_cli_from_csv_and_refusals(tmp_path, capsys, data):
    path = tmp_path / "table.csv"
    _write_csv(path, data)
    code, text, err = run(capsys, "vibration-table", "--from-csv", path)
    assert code == 0, err
    assert "identified misalignment" in text and "table given" not in text
    code, _, err = run(capsys, "vibration-table", "--from-csv", path, "--freq-hz", "3")
    assert code == 2
    assert_one_line(err, "--freq-hz", "--from-csv")
    code, _, err = run(capsys, "vibration-table", "--single-mounting")
    assert code == 2
    assert_one_line(err, "--single-mounting", "only with --identify")
    bad = tmp_path / "bad.csv"
    bad.write_text("frequency_hz,cross_re\n1,0\n")
    code, _, err = run(capsys, "vibration-table", "--from-csv", bad)
    assert code == 1
    assert_one_line(err, "bad.csv", "cross_im")
