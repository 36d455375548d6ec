"""The datasheet's figures of merit and the numbers under them.

* ``mesg.bench.procedures.scale_factor_fit`` on outputs with a KNOWN nonlinearity:
  k r (1 + a sign r) has asymmetry exactly 200 a %; k (r + c r^3) on symmetric rates has
  the nonlinearity of the least-squares line worked out by hand; a line through 0 has
  neither; all-zero outputs are refused.
* ``mesg.noise.analysis``: ``fit_curve`` recovers IEEE 952 coefficients from
  ``model_adev`` curves to 1e-9; ``analyse_noise`` without a record is fast; its exact
  Allan deviation carries the coefficients of the analytic rate PSD (N = sqrt(h0/2),
  B = sqrt(pi h_-1), K = sqrt(2 pi^2 h_-2) from the PSD's low-frequency power laws)
  within 1 % once fitted beyond the loop's dynamics, and so does ``analytic_fit``, which
  starts where the IEEE 952 model holds the exact curve within 0.1 % (128 ms on Table 1;
  from 10 / (the end of the flat band, 396.7 Hz), 25 ms, its N was 12.8 % high). A
  200 s record's 95 % bootstrap intervals hold the analytic B, and N or its bound; over
  100 s records (seeds 0..9) they held B in 95 % and N in 80 % of the axis records (the
  coverage test).
* ``mesg.noise.datasheet.datasheet``: the rows, keys and units; ARW = N/60 and
  RRW = 60 K of the run's fit with their intervals and the fit's coverage (95 %); the
  resolution is the record's Allan deviation at 1 s with its chi-square interval's
  (68.3 %); the response rows are ``rate_response``'s (the bandwidth, the peak, the
  nutation notch's centre, depth and width); the turntable rows
  equal ``turntable`` on the same rates (Table 1 and an anisotropic set, whose range
  uses the sensing axis y); an undithered 16-bit ADC and an unstable loop are noted.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import replace

import numpy as np
import pytest

import mesg
from mesg.bench.procedures import scale_factor_fit, turntable
from mesg.cli.noise import DEFAULT_SEED
from mesg.digital import DigitalOptions
from mesg.errors import NonFiniteResultError
from mesg.guard import UnstableLoopError
from mesg.loop import Loop, LoopOptions
from mesg.noise.allan import model_adev
from mesg.noise.analysis import (
    FIT_FROM_BANDWIDTHS,
    FIT_TERMS,
    analyse_noise,
    fit_curve,
    fit_start,
)
from mesg.noise.datasheet import TURNTABLE_RATES_FRACTION, datasheet
from mesg.noise.merit import PHASE_AT_HZ, rate_response
from mesg.noise.propagate import SENSING, propagate
from mesg.noise.sources import load_noise, noise_from_mapping
from mesg.params import params_from_mapping

RATES = np.array([-150.0, -100.0, -40.0, -10.0, 10.0, 40.0, 100.0, 150.0])
ANISOTROPIC = {"rotor": {"Je": [7.0e-13, 7.4e-13]}, "electronics": {"Kv": [1.9e-9, 2.0e-9]}}
RECORD_S = 200.0
N_BOOTSTRAP = 10


# --------------------------------------------------------------------------------------
# scale_factor_fit with known nonlinearities
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("a", [0.002, -0.01, 0.05])
def test_asymmetry_of_a_sign_dependent_scale_factor(a):
    """outputs = k r (1 + a sign r): SF+ = k (1 + a), SF- = k (1 - a), so
    (SF+ - SF-) / mean = 2 k a / k = 2 a, i.e. 200 a %."""
    k = 0.016
    outputs = k * RATES * (1 + a * np.sign(RATES))
    slope, _, asymmetry = scale_factor_fit(RATES, outputs)
    assert asymmetry == pytest.approx(200 * a, rel=1e-9)
    assert slope == pytest.approx(np.sum(RATES * outputs) / np.sum(RATES**2), rel=1e-9)


@pytest.mark.parametrize("c", [1e-6, -3e-6, 2e-5])
def test_nonlinearity_of_a_cubic_by_hand(c):
    """outputs = k (r + c r^3) on rates symmetric about 0: the least-squares line goes
    through 0 with slope s = k (1 + c sum r^4 / sum r^2); the residual k c (r^3 -
    (sum r^4/sum r^2) r) at its largest over the largest |output|, in %; the output is
    odd, so SF+ = SF- (no asymmetry)."""
    k = 0.016
    outputs = k * (RATES + c * RATES**3)
    ratio = sum(r**4 for r in RATES) / sum(r**2 for r in RATES)
    slope = k * (1 + c * ratio)
    residual = [k * c * (r**3 - ratio * r) for r in RATES]
    full_scale = max(abs(o) for o in outputs)
    expected = 100 * max(abs(e) for e in residual) / full_scale
    fitted, nonlinearity, asymmetry = scale_factor_fit(RATES, outputs)
    assert fitted == pytest.approx(slope, rel=1e-12)
    assert nonlinearity == pytest.approx(expected, rel=1e-7)
    assert nonlinearity > 1e-4
    assert asymmetry == pytest.approx(0.0, abs=1e-9)


def test_cubic_on_asymmetric_rates_against_a_hand_least_squares_line():
    """Rates not symmetric: the line has an offset; solve the 2 x 2 normal equations by
    hand."""
    rates = np.array([-120.0, -30.0, 5.0, 60.0, 90.0, 170.0])
    outputs = 0.016 * (rates + 4e-6 * rates**3)
    n, sx, sxx = len(rates), rates.sum(), (rates**2).sum()
    sy, sxy = outputs.sum(), (rates * outputs).sum()
    slope = (n * sxy - sx * sy) / (n * sxx - sx**2)
    offset = (sy - slope * sx) / n
    expected = 100 * np.max(np.abs(outputs - slope * rates - offset)) / np.max(np.abs(outputs))
    fitted, nonlinearity, _ = scale_factor_fit(rates, outputs)
    assert fitted == pytest.approx(slope, rel=1e-10)
    assert nonlinearity == pytest.approx(expected, rel=1e-7)


def test_a_line_through_zero_has_no_nonlinearity_and_no_asymmetry():
    slope, nonlinearity, asymmetry = scale_factor_fit(RATES, -0.0161 * RATES)
    assert slope == pytest.approx(-0.0161, rel=1e-12)
    assert nonlinearity == pytest.approx(0.0, abs=1e-10)
    assert asymmetry == pytest.approx(0.0, abs=1e-10)


def test_a_bias_is_not_an_asymmetry():
    """A perfectly linear gyro with a bias: outputs = k r + b. Its slopes over the
    positive and the negative rates are both k: asymmetry 0 (today: 200 b mean(1/r) / k
    %, about 1.1 % for a bias of 1 % of full scale)."""
    k = 0.016
    outputs = k * RATES + 0.01 * k * 150.0
    _, nonlinearity, asymmetry = scale_factor_fit(RATES, outputs)
    assert nonlinearity == pytest.approx(0.0, abs=1e-9)
    assert asymmetry == pytest.approx(0.0, abs=1e-6)


def test_one_sign_only_has_no_asymmetry_and_zero_outputs_raise():
    rates = np.array([10.0, 50.0, 100.0])
    _, _, asymmetry = scale_factor_fit(rates, 0.016 * rates)
    assert math.isnan(asymmetry)
    with pytest.raises(NonFiniteResultError, match="0 V"):
        scale_factor_fit(RATES, np.zeros_like(RATES))


# --------------------------------------------------------------------------------------
# analysis: fit_curve, analyse_noise
# --------------------------------------------------------------------------------------

TAU = 2.0 ** np.arange(-5, 12)  # 31 ms to 2048 s


@pytest.mark.parametrize("values", [
    {"Q": 0.02, "N": 0.2, "B": 1.0, "K": 0.1, "R": 1e-3},
    {"N": 0.05, "B": 0.3},
    {"Q": 1e-3, "K": 3.0},
])
def test_fit_curve_recovers_ieee952_coefficients(values):
    curve = model_adev(values, TAU)
    fit = fit_curve(TAU, curve, FIT_TERMS)
    for term, expected in values.items():
        assert fit[term] == pytest.approx(expected, rel=1e-9), term
    # the absent terms: nothing of the variance anywhere (a coefficient is the square
    # root of its variance share, so compare variances)
    absent = {t: fit[t] for t in FIT_TERMS if t not in values}
    if absent:
        assert np.all(model_adev(absent, TAU) ** 2 <= 1e-9 * curve**2), absent
    assert np.allclose(model_adev(fit, TAU), curve, rtol=1e-9)


def test_fit_curve_on_a_subset_of_terms():
    values = {"N": 0.2, "B": 1.0, "K": 0.1}
    fit = fit_curve(TAU, model_adev(values, TAU), ("N", "B", "K"))
    assert set(fit) == {"N", "B", "K"}
    assert all(fit[t] == pytest.approx(v, rel=1e-9) for t, v in values.items())


@pytest.fixture(scope="module")
def table1_loop() -> Loop:
    return Loop.build(mesg.load_params(), LoopOptions("full"))


@pytest.fixture(scope="module")
def spec():
    return load_noise()


@pytest.fixture(scope="module")
def analytic(table1_loop, spec):
    """(analysis without a record, its wall time)."""
    start = time.perf_counter()
    analysis = analyse_noise(table1_loop, spec, duration_s=None, rng=np.random.default_rng(0))
    return analysis, time.perf_counter() - start


@pytest.fixture(scope="module")
def psd_coefficients(table1_loop, spec):
    """N, B, K per axis from the digital total rate PSD's low-frequency power laws:
    S(f) = h0 + h_-1 / f + h_-2 / f^2 solved at 2 mHz, 20 mHz, 0.2 Hz (the loop is flat
    there to 1e-5), then IEEE 952's N^2 = h0/2, B^2 = pi h_-1, K^2 = 2 pi^2 h_-2."""
    f = np.array([2e-3, 2e-2, 0.2])
    f_low = 0.1 / (200.0 + 2.0)         # what analyse_noise uses without a record
    p = propagate(table1_loop, spec.noise, f, domain="digital", f_low_hz=f_low)
    out = []
    for axis in range(2):
        h0, h1, h2 = np.linalg.solve(np.column_stack([np.ones(3), 1 / f, 1 / f**2]),
                                     p.rate_asd_dph(p.total)[:, axis] ** 2)
        out.append({"N": math.sqrt(h0 / 2), "B": math.sqrt(math.pi * h1),
                    "K": math.sqrt(2 * math.pi**2 * h2)})
    return out


@pytest.fixture(scope="module")
def white_n(table1_loop, spec):
    """N of the white sources alone (pick-off without its flicker, no bias or rrw
    torque): their one-sided rate density / sqrt(2), per axis."""
    white = replace(spec.noise, pickoff_corner_hz=0.0, bias_flicker_nm_per_rthz=0.0,
                    rrw_nm_per_rthz=0.0)
    p = propagate(table1_loop, white, np.array([0.01, 0.1]), domain="digital")
    asd = p.rate_asd_dph(p.total)
    assert np.allclose(asd[0], asd[1], rtol=1e-5)       # white there
    return asd[0] / math.sqrt(2)


def test_analytic_only_is_fast_and_has_no_record(analytic, table1_loop):
    analysis, seconds = analytic
    assert seconds < 8.0
    assert analysis.run is None and analysis.run_adev == () and analysis.run_fit == ()
    assert analysis.run_rate_psd is None
    # the taus reach a quarter of the default 200 s record, in octaves of 1 ms
    assert analysis.tau_s[0] == pytest.approx(1e-3) and analysis.tau_s[-1] <= 50.0
    assert np.allclose(np.diff(np.log2(analysis.tau_s)), 1.0)
    # the loop's dynamics start at the end of its flat band (the nutation notch's lower
    # edge, 396.7 Hz on Table 1), not at its bandwidth (2.84 kHz)
    flat_to = np.min(rate_response(table1_loop, "digital").flat_to_hz)
    assert flat_to == pytest.approx(396.7, abs=0.1)
    # the fit starts at the first octave >= 10 / flat_to where the model holds the
    # exact curve within 0.1 % (fit_start)
    start = int(np.flatnonzero(analysis.tau_s == analysis.fit_from_tau_s)[0])
    assert analysis.fit_from_tau_s >= FIT_FROM_BANDWIDTHS / flat_to
    assert fit_start(analysis.tau_s, analysis.analytic_adev,
                     FIT_FROM_BANDWIDTHS / flat_to) == (start, analysis.fit_residual)
    assert analysis.fit_residual <= 1e-3
    assert np.all(np.isfinite(analysis.analytic_adev) & (analysis.analytic_adev > 0))


def test_psd_coefficients_are_the_white_part(psd_coefficients, white_n):
    """The two independent routes to the white level agree (h0 of the total's power law
    and the white sources alone)."""
    assert np.allclose([c["N"] for c in psd_coefficients], white_n, rtol=2e-3)


def test_exact_allan_deviation_carries_the_psd_coefficients(analytic, psd_coefficients):
    """Fitted where the loop's dynamics have averaged out (tau >= 100 / bandwidth, 0.25 s
    to 50 s), the exact Allan deviation gives N, B, K of the PSD within 1 %."""
    analysis, _ = analytic
    keep = analysis.tau_s >= 10 * analysis.fit_from_tau_s
    for axis in range(2):
        fit = fit_curve(analysis.tau_s[keep], analysis.analytic_adev[keep, axis])
        for term in ("N", "B", "K"):
            assert fit[term] == pytest.approx(psd_coefficients[axis][term], rel=0.01), term


def test_analytic_fit_gives_the_psd_coefficients(analytic, psd_coefficients):
    analysis, _ = analytic
    for axis in range(2):
        for term in ("N", "B", "K"):
            assert analysis.analytic_fit[axis][term] == pytest.approx(
                psd_coefficients[axis][term], rel=0.02), term


def test_analytic_fit_n_is_the_white_density(analytic, white_n):
    """The fit starts where the model describes the exact curve (fit_start): N is the
    white sources' level within 1 % (an earlier start at 10 / bandwidth had it 12.8 %
    high, the loop's short-tau excess taken for N)."""
    analysis, _ = analytic
    assert analysis.fit_residual <= 1e-3
    for axis in range(2):
        assert analysis.analytic_fit[axis]["N"] / white_n[axis] == pytest.approx(1.0,
                                                                                 abs=0.01)


@pytest.fixture(scope="module")
def recorded(table1_loop, spec):
    """A 200 s record at the command line's default seed (not chosen by this test)."""
    return analyse_noise(table1_loop, spec, duration_s=RECORD_S,
                         rng=np.random.default_rng(DEFAULT_SEED), n_bootstrap=N_BOOTSTRAP)


def test_record_intervals_hold_the_analytic_b(recorded):
    """At the command line's default seed: B is determined on both axes, within 25 % of
    the analytic value; every determined term lies inside its own interval, and an
    undetermined one has lower 0. (Whether the 95 % intervals hold the analytic values is
    a matter of coverage over seeds, measured below, not of one seed.)"""
    for axis in range(2):
        value, lower, upper, determined = recorded.run_fit[axis].value("B")
        analytic = recorded.analytic_fit[axis]["B"]
        assert determined and value == pytest.approx(analytic, rel=0.25), (axis, value)
        for term in recorded.run_fit[axis].terms:
            value, lower, upper, determined = recorded.run_fit[axis].value(term)
            if determined:
                assert lower <= value <= upper, (axis, term)
            else:
                assert lower == 0.0 and upper > 0.0, (axis, term)


@pytest.mark.slow
def test_record_interval_coverage(table1_loop, spec):
    """The 95 % bootstrap intervals of 60 s records, seeds 0..3, both axes, against the
    analytic N and B. Measured: B 95 % (19/20 over seeds 0..9), N 80 % (16/20): the
    bootstrap regenerates IEEE 952 series, whose short-tau structure (white angle noise
    for Q) is not the loop's (the rate output's 10 Hz wide peak at the nutation), so N's
    interval, which trades off against Q there, is too narrow. The bounds below are what
    that coverage allows with 8 records (N misses more than 3 times with probability
    6 %), not 95 %'s."""
    hits = {"N": 0, "B": 0}
    for seed in range(4):
        a = analyse_noise(table1_loop, spec, duration_s=60.0,
                          rng=np.random.default_rng(seed), n_bootstrap=N_BOOTSTRAP)
        for axis in range(2):
            for term in hits:
                _, lower, upper, _ = a.run_fit[axis].value(term)
                hits[term] += bool(lower <= a.analytic_fit[axis][term] <= upper)
    assert hits["N"] >= 5 and hits["B"] >= 7, hits


# --------------------------------------------------------------------------------------
# datasheet
# --------------------------------------------------------------------------------------

UNITS = {"arw": "deg/sqrt(h)", "bias_instability": "deg/h", "rrw": "deg/h/sqrt(h)",
         "noise_density_1hz": "deg/h/sqrt(Hz)", "resolution": "deg/h",
         "scale_factor": "mV/(deg/s)", "bandwidth": "Hz", "peak": "dB",
         "peak_frequency": "Hz", "notch_1": "Hz", "notch_1_depth": "dB",
         "notch_1_width": "Hz", "phase_10hz": "deg", "phase_50hz": "deg",
         "phase_100hz": "deg"}
GLOBAL_UNITS = {"cross_axis_coupling": "dB", "nonlinearity": "% FS", "asymmetry": "%",
                "range": "deg/s"}


@pytest.fixture(scope="module")
def sheet(table1_loop, recorded):
    return datasheet(table1_loop, recorded)


def _turntable_options(noise) -> DigitalOptions:
    """The DSP the datasheet's turntable runs: the default method with the noise model's
    ADC and DAC (their quantisation is the loop's only nonlinearity below saturation)."""
    return DigitalOptions(adc_bits=noise.adc_bits or None, adc_range_v=noise.adc_range_v,
                          dac_bits=noise.dac_bits or None)


def _turntable_rates(loop: Loop) -> np.ndarray:
    """90 % of the static range of the sensing axis y: Ka_y dac_limit Kv_y / H."""
    e = loop.plant.electronics
    static = math.degrees(e.Ka[1] * e.dac_limit_v * e.Kv[1] / loop.plant.rotor.H)
    return 0.9 * static * np.array(TURNTABLE_RATES_FRACTION)


def test_rows_keys_and_units(sheet):
    expected = {f"{stem}_{axis}": unit for stem, unit in UNITS.items() for axis in "xy"}
    expected.update(GLOBAL_UNITS)
    keys = [row.key for row in sheet.rows]
    assert len(keys) == len(set(keys))
    assert set(keys) == set(expected)
    for key, unit in expected.items():
        row = sheet.row(key)
        assert row.unit == unit, key
        assert row.label and row.source in ("simulation", "analytic", "frf", "turntable")
    # every interval says its coverage; a row without one claims none
    for row in sheet.rows:
        if row.upper is None:
            assert row.lower is None and row.coverage is None, row.key
        else:
            assert 0 < row.coverage < 1, row.key
    assert {row.coverage for row in sheet.rows if row.upper is not None} == {0.95, 0.683}
    with pytest.raises(KeyError):
        sheet.row("no_such_row")
    assert sheet.notes == ()              # the default model is dithered, the loop stable


def test_noise_rows_are_the_runs_fit_converted(sheet, recorded):
    """Axis x is the rate about x, read on rate_out_y: the run's channel SENSING["x"]."""
    for axis in "xy":
        a = SENSING[axis]
        fit = recorded.run_fit[a]
        for key, term, scale in (("arw", "N", 1 / 60), ("bias_instability", "B", 1.0),
                                 ("rrw", "K", 60.0)):
            row = sheet.row(f"{key}_{axis}")
            value, lower, upper, determined = fit.value(term)
            assert row.source == "simulation"
            assert row.analytic == pytest.approx(recorded.analytic_fit[a][term] * scale,
                                                 rel=1e-12)
            assert row.upper == pytest.approx(upper * scale, rel=1e-12)
            assert row.lower == pytest.approx(lower * scale, rel=1e-12, abs=0.0)
            assert row.coverage == fit.confidence == 0.95
            if determined:
                assert row.value == pytest.approx(value * scale, rel=1e-12)
            else:
                assert row.value is None and "not determined" in row.note
    # ARW in deg/sqrt(h) is N / 60 (1 h = 3600 s); the analytic N is 0.199 deg/h sqrt(s)
    arw = sheet.row("arw_x")
    assert arw.analytic == pytest.approx(recorded.analytic_fit[SENSING["x"]]["N"] / 60.0,
                                         rel=1e-12)
    assert 3e-3 < arw.analytic < 4e-3


def test_resolution_is_the_allan_deviation_at_1s(sheet, recorded):
    for axis in "xy":
        a = SENSING[axis]
        adev = recorded.run_adev[a]
        i = int(np.argmin(np.abs(adev.tau_s - 1.0)))
        assert adev.tau_s[i] == pytest.approx(1.024)
        row = sheet.row(f"resolution_{axis}")
        assert (row.value, row.lower, row.upper) == pytest.approx(
            (adev.adev[i], adev.lower[i], adev.upper[i]), rel=1e-12)
        # the Allan deviation's bars are 1-sigma chi-square intervals, not the fit's 95 %
        assert row.coverage == adev.confidence == 0.683
        assert row.analytic == pytest.approx(recorded.analytic_adev[i, a], rel=1e-12)


def test_noise_density_row_is_the_analytic_density_near_1hz(sheet, recorded, table1_loop, spec):
    d = recorded.digital
    i = int(np.argmin(np.abs(np.log(d.frequency_hz))))
    f = d.frequency_hz[i]
    assert abs(math.log(f)) < 0.02
    again = propagate(table1_loop, spec.noise, np.array([f]), domain="digital",
                      f_low_hz=0.1 / (RECORD_S + 2.0))
    for a, axis in enumerate("xy"):
        row = sheet.row(f"noise_density_1hz_{axis}")
        assert row.source == "analytic"
        assert row.value == pytest.approx(again.rate_asd_dph(again.total)[0, a], rel=1e-9)
        assert 0.3 < row.value < 3.0


def test_response_rows_are_the_digital_rate_response(sheet, table1_loop):
    r = rate_response(table1_loop, "digital")
    for a, axis in enumerate("xy"):
        assert sheet.row(f"scale_factor_{axis}").value == pytest.approx(
            r.scale_factor_mv_per_dps[a], rel=1e-12)
        assert sheet.row(f"bandwidth_{axis}").value == pytest.approx(r.bandwidth_hz[a],
                                                                      rel=1e-12)
        assert sheet.row(f"peak_{axis}").value == pytest.approx(r.peak_db[a], rel=1e-12)
        assert sheet.row(f"peak_frequency_{axis}").value == pytest.approx(r.peak_hz[a],
                                                                           rel=1e-12)
        (notch,) = r.notches[a]
        assert sheet.row(f"notch_1_{axis}").value == pytest.approx(notch.centre_hz,
                                                                    rel=1e-12)
        assert sheet.row(f"notch_1_depth_{axis}").value == pytest.approx(notch.depth_db,
                                                                          rel=1e-12)
        assert sheet.row(f"notch_1_width_{axis}").value == pytest.approx(notch.width_hz,
                                                                          rel=1e-12)
        assert sheet.row(f"notch_1_{axis}").label == f"notch (the nutation), {axis}"
        # the datasheet's bandwidth is not the notch's lower edge
        assert sheet.row(f"bandwidth_{axis}").value > 5 * notch.upper_hz
        for f in PHASE_AT_HZ:
            assert sheet.row(f"phase_{f:g}hz_{axis}").value == pytest.approx(
                r.phase_deg[f][a], abs=1e-12)
    assert sheet.row("cross_axis_coupling").value == pytest.approx(r.coupling_db, abs=1e-12)
    assert sheet.response.domain == "digital"


def test_turntable_rows_equal_the_turntable(sheet, table1_loop, spec):
    rates = _turntable_rates(table1_loop)
    assert rates[-1] == pytest.approx(0.9 * 196.06, rel=2e-3)   # DESIGN §1's range
    result = turntable(table1_loop, rates, options=_turntable_options(spec.noise))
    assert sheet.row("nonlinearity").value == pytest.approx(result.nonlinearity_pct_fs,
                                                            rel=1e-9, abs=1e-15)
    assert sheet.row("asymmetry").value == pytest.approx(result.asymmetry_pct, abs=1e-12)
    assert sheet.row("range").value == pytest.approx(result.range_dps, rel=1e-12)
    assert sheet.row("range").value == pytest.approx(196.06, rel=0.01)
    # the linear loop below saturation: the 24-bit ADC's and 20-bit DAC's rounding only
    assert 0 < sheet.row("nonlinearity").value < 1e-3
    ideal = turntable(table1_loop, rates)
    assert ideal.nonlinearity_pct_fs < 1e-10


@pytest.fixture(scope="module")
def anisotropic():
    """The anisotropic set, analytic only, with its datasheet (turntable included)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        loop = Loop.build(params_from_mapping(ANISOTROPIC), LoopOptions("full"))
    analysis = analyse_noise(loop, load_noise(), duration_s=None, rng=np.random.default_rng(1))
    return loop, analysis, datasheet(loop, analysis)


def test_anisotropic_datasheet(anisotropic):
    loop, analysis, sheet = anisotropic
    keys = {row.key for row in sheet.rows}
    assert "resolution_x" not in keys            # no record: no resolution
    assert sheet.row("arw_x").source == "analytic"
    # axis x is the rate about x (rate_out_y): the same axis as scale_factor_x
    assert sheet.row("arw_x").value == pytest.approx(
        analysis.analytic_fit[SENSING["x"]]["N"] / 60, rel=1e-12)
    assert sheet.row("rrw_y").value == pytest.approx(analysis.analytic_fit[SENSING["y"]]["K"] * 60,
                                                     rel=1e-12)
    sf_x, sf_y = sheet.row("scale_factor_x").value, sheet.row("scale_factor_y").value
    kv_x, kv_y = loop.plant.electronics.Kv
    assert sf_y / sf_x == pytest.approx(kv_y / kv_x, rel=1e-4)
    assert sheet.row("bandwidth_x").value != pytest.approx(sheet.row("bandwidth_y").value,
                                                           rel=1e-4)
    result = turntable(loop, _turntable_rates(loop), options=_turntable_options(
        analysis.spec.noise))
    assert sheet.row("nonlinearity").value == pytest.approx(result.nonlinearity_pct_fs,
                                                            rel=1e-9, abs=1e-15)
    assert sheet.row("range").value == pytest.approx(result.range_dps, rel=1e-12)
    # the range is the y torquer's: Ka_y dac_limit Kv_y / H
    e = loop.plant.electronics
    static = math.degrees(e.Ka[1] * e.dac_limit_v * e.Kv[1] / loop.plant.rotor.H)
    assert sheet.row("range").value == pytest.approx(static, rel=0.01)


def test_undithered_adc_is_noted(table1_loop):
    spec16 = noise_from_mapping({"noise": {"adc_bits": 16}})
    analysis = analyse_noise(table1_loop, spec16, duration_s=None,
                             rng=np.random.default_rng(0))
    assert analysis.dither["adc"] < 1.0 <= analysis.dither["dac"]
    sheet = datasheet(table1_loop, analysis, turntable=False)
    assert "nonlinearity" not in {row.key for row in sheet.rows}
    assert len(sheet.notes) == 1
    assert "ADC" in sheet.notes[0] and "not dithered" in sheet.notes[0]
    assert f"{analysis.dither['adc']:.2g} steps" in sheet.notes[0]


def test_unstable_loop_is_noted():
    loop = Loop.build(mesg.load_params(), LoopOptions("inner", stiffness_comp=0.0,
                                                      inner="seed"))
    with pytest.raises(UnstableLoopError):   # refused unless asked for
        analyse_noise(loop, load_noise(), duration_s=None, rng=np.random.default_rng(0))
    analysis = analyse_noise(loop, load_noise(), duration_s=None, rng=np.random.default_rng(0),
                             allow_unstable=True)
    sheet = datasheet(loop, analysis, turntable=False)
    assert not sheet.response.stability.stable
    assert any("unstable" in note for note in sheet.notes), sheet.notes
