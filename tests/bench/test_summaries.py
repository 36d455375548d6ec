"""mesg.bench.summaries: the sweep, vibration-table and compare statistics the command
line prints, on results built by hand (known errors), and on one real sweep."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesg.bench.analyzer import SweepResult, SweepSettings
from mesg.bench.procedures import VibrationTableResult, run_preset
from mesg.bench.summaries import (
    LOW_SNR_RATIO,
    ErrorStatistics,
    Verdict,
    comparison_window,
    error_statistics,
    low_snr,
    summarize_sweep,
    vibration_verdicts,
)
from mesg.digital import DigitalOptions, digital_frf
from mesg.errors import ConfigurationError
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params
from mesg.response import FrequencyResponse

F = np.array([1.0, 10.0, 100.0, 1000.0])


def _model() -> FrequencyResponse:
    data = np.zeros((F.size, 2, 1), dtype=complex)
    data[:, 0, 0] = 1.0 / (1 + 1j * F / 100.0)           # pos_x
    data[:, 1, 0] = 0.1 * np.exp(-1j * F / 500.0)         # pos_y
    return FrequencyResponse(F, data, ("excite_x",), ("pos_x", "pos_y"))


def _sweep(gain: np.ndarray, phase_deg: np.ndarray, lost_from: int | None = None, *,
           saturated=(False, False, False, False), contact=(False, False, False, False),
           relative_uncertainty=None) -> SweepResult:
    """The model times known errors (per point, both outputs the same), NaN after a loss;
    the uncertainty a fraction of each value (0 by default)."""
    model = _model()
    error = (10 ** (gain / 20) * np.exp(1j * np.radians(phase_deg)))[:, None, None]
    data = model.data * error                                 # (n, out=2, in=1)
    if lost_from is not None:
        data[lost_from:] = np.nan
    frf = FrequencyResponse(F, data, ("excite_x",), ("pos_x", "pos_y"))
    u = np.zeros(data.shape) if relative_uncertainty is None else \
        np.abs(data) * np.asarray(relative_uncertainty, dtype=float)[:, None, None]
    return SweepResult(frf, u, np.array(saturated), lost_from is not None,
                       np.full(F.size, 5e-3), 1.25, np.array(contact))


def test_summarize_sweep_finds_the_largest_errors():
    gain = np.array([0.1, -0.4, 0.25, 0.0])
    phase = np.array([-2.0, 1.0, 3.5, -0.5])
    summary = summarize_sweep(_sweep(gain, phase), _model())
    assert summary.points == 4
    assert summary.saturated_points == 0 and summary.contact_points == 0
    assert summary.lost_index is None and summary.lost_hz is None
    assert [e.output for e in summary.errors] == ["pos_x", "pos_y"]
    for e in summary.errors:
        assert e.source == "excite_x"
        assert e.max_abs_db == pytest.approx(0.4, abs=1e-9)
        assert e.max_abs_deg == pytest.approx(3.5, abs=1e-9)
        assert (e.compared, e.left_out, e.worst_ratio) == (4, 0, None)
    document = summary.errors_dict()["pos_y"]
    assert document["max_abs_db"] == pytest.approx(0.4, abs=1e-9)
    assert document["max_abs_deg"] == pytest.approx(3.5, abs=1e-9)
    assert document["compared_points"] == 4
    assert document["left_out"] == {"low_snr": 0, "saturated": 0, "contact": 0}


def test_summarize_sweep_leaves_out_saturated_and_contact_points():
    """A saturated point measures the clipped, nonlinear loop and a point with contact a
    rotor at its stops: neither is compared with the linear model, both are counted."""
    gain = np.array([0.1, -9.0, 6.0, 0.0])        # the large errors at the flagged points
    phase = np.array([1.0, 90.0, -60.0, -0.5])
    summary = summarize_sweep(_sweep(gain, phase, saturated=(False, True, False, False),
                                     contact=(False, True, True, False)), _model())
    assert summary.saturated_points == 1 and summary.contact_points == 2
    for e in summary.errors:
        assert e.max_abs_db == pytest.approx(0.1, abs=1e-9)
        assert e.max_abs_deg == pytest.approx(1.0, abs=1e-9)
        # point 1 counts as saturated only; point 2 as contact
        assert (e.compared, e.saturated_points, e.contact_points) == (2, 1, 1)
        assert e.all_max_abs_db == pytest.approx(9.0, abs=1e-9)
        assert e.all_max_abs_deg == pytest.approx(90.0, abs=1e-9)


def test_summarize_sweep_leaves_out_points_below_the_noise():
    """A point whose 95 % half-width is at least half its value (SNR < 2) is left out of
    the largest error; the worst ratio is reported for the hint."""
    gain = np.array([0.2, 30.0, -0.3, 52.0])       # the noise "errors" at points 1 and 3
    phase = np.array([2.0, 170.0, -1.0, -150.0])
    ratios = np.array([0.01, 3.0, LOW_SNR_RATIO * 0.999, LOW_SNR_RATIO])
    summary = summarize_sweep(_sweep(gain, phase, relative_uncertainty=ratios), _model())
    for e in summary.errors:
        assert e.max_abs_db == pytest.approx(0.3, abs=1e-9)
        assert e.max_abs_deg == pytest.approx(2.0, abs=1e-9)
        assert (e.compared, e.low_snr_points, e.left_out) == (2, 2, 2)
        assert e.worst_ratio == pytest.approx(3.0, rel=1e-12)
        assert e.all_max_abs_db == pytest.approx(52.0, abs=1e-9)
    assert summary.worst_ratio == pytest.approx(3.0, rel=1e-12)
    everything = summarize_sweep(_sweep(gain, phase, relative_uncertainty=np.full(4, 2.0)),
                                 _model())
    assert all(e.max_abs_db is None and e.compared == 0 and e.low_snr_points == 4
               for e in everything.errors)


def test_low_snr_is_the_uncertainty_against_the_value():
    values = np.array([1.0, 1j, -2.0, np.nan, 0.0])
    u = np.array([0.49, 0.5, 0.1, 0.0, 0.0])
    np.testing.assert_array_equal(low_snr(values, u), [False, True, False, False, True])
    np.testing.assert_array_equal(low_snr(values, u, ratio=0.05), [True, True, True, False,
                                                                    True])


def test_summarize_sweep_leaves_out_the_points_after_a_lost_rotor():
    gain = np.array([0.1, -0.2, 9.0, 9.0])        # the large errors are after the loss
    phase = np.array([1.0, -1.5, 90.0, 90.0])
    summary = summarize_sweep(_sweep(gain, phase, lost_from=2), _model(), ("pos_x",))
    assert summary.lost_index == 2 and summary.lost_hz == 100.0
    (e,) = summary.errors
    assert e.max_abs_db == pytest.approx(0.2, abs=1e-9)
    assert e.max_abs_deg == pytest.approx(1.5, abs=1e-9)
    assert (e.compared, e.left_out) == (2, 0)      # not measured is not "left out"
    nothing = summarize_sweep(_sweep(gain, phase, lost_from=0), _model())
    assert nothing.lost_index == 0
    assert all(e.max_abs_db is None and e.max_abs_deg is None for e in nothing.errors)


def test_summarize_sweep_refuses_a_model_on_other_frequencies():
    model = _model()
    other = FrequencyResponse(F * 1.01, model.data, model.inputs, model.outputs)
    with pytest.raises(ConfigurationError, match="sweep's 4 frequencies"):
        summarize_sweep(_sweep(np.zeros(4), np.zeros(4)), other)


def test_a_real_sweep_agrees_with_its_digital_model():
    loop = Loop.build(load_params(), LoopOptions("inner"))
    settings = SweepSettings(20.0, 40.0, points=2, settle_cycles=2, integrate_cycles=4)
    options = DigitalOptions()
    measured, result = run_preset(loop, "inner-verify", settings, options=options,
                                  rng=np.random.default_rng(0))
    model = digital_frf(measured, result.frf.frequency_hz, options)
    summary = summarize_sweep(result, model)
    assert {e.output for e in summary.errors} == {"pos_x", "pos_y"}
    pos_x = next(e for e in summary.errors if e.output == "pos_x")
    # the direct path is measured to the model within a small fraction of a dB
    assert pos_x.max_abs_db < 0.05 and pos_x.max_abs_deg < 0.5


def _vibration(**changes) -> VibrationTableResult:
    fields = dict(frequency_hz=np.array([1.0, 3.0, 10.0, 30.0, 100.0]), amplitude_dps=10.0,
                  coupling_db=np.array([np.nan, -60.0, -70.0, -79.0, -79.5]),
                  loop_coupling_db=np.array([-50.0, -60.0, -70.0, -95.0, -100.0]),
                  misalignment_db=-80.0,
                  noise_db=np.array([-200.0, -200.0, -200.0, -200.0, -75.0]),
                  visible=np.array([False, True, True, False, False]),
                  saturated=np.array([False, False, False, False, False]),
                  contact=np.array([False, True, False, False, False]))
    return VibrationTableResult(**{**fields, **changes})


def test_vibration_verdicts_in_order_of_precedence():
    verdicts = vibration_verdicts(_vibration())
    assert [v.verdict for v in verdicts] == [
        Verdict.SATURATED,               # no finite coupling
        Verdict.CONTACT,                 # visible, but the rotor touched
        Verdict.VISIBLE,
        Verdict.HIDDEN_BY_MISALIGNMENT,  # noise -200 dB below the -80 dB misalignment
        Verdict.HIDDEN_BY_NOISE,         # noise -75 dB above it
    ]
    assert verdicts[2].frequency_hz == 10.0 and verdicts[2].coupling_db == -70.0
    assert verdicts[4].noise_db == -75.0 and verdicts[4].misalignment_db == -80.0
    assert Verdict.HIDDEN_BY_NOISE.text == "hidden by the pick-off noise"
    saturated = vibration_verdicts(_vibration(saturated=np.array([0, 0, 1, 0, 0], bool)))
    assert saturated[2].verdict is Verdict.SATURATED
    assert saturated[2].verdict.text.startswith("DAC saturated")


def test_error_statistics():
    f = np.array([1.0, 2.0, 4.0, 8.0])
    model = np.array([1.0, 1j, -2.0, 0.5 - 0.5j])
    gain_db = np.array([1.0, -1.0, 2.0, 0.0])
    phase_deg = np.array([10.0, -20.0, 0.0, 170.0])
    measured = model * 10 ** (gain_db / 20) * np.exp(1j * np.radians(phase_deg))
    stats = error_statistics(f, measured, model)
    assert isinstance(stats, ErrorStatistics)
    assert (stats.points, stats.f_min_hz, stats.f_max_hz) == (4, 1.0, 8.0)
    assert stats.max_abs_db == pytest.approx(2.0, abs=1e-9)
    assert stats.rms_db == pytest.approx(math.sqrt(6 / 4), abs=1e-9)
    assert stats.max_abs_deg == pytest.approx(170.0, abs=1e-9)
    assert stats.rms_deg == pytest.approx(math.sqrt((100 + 400 + 0 + 170**2) / 4), abs=1e-9)


def test_error_statistics_refuses_a_zero_model_and_bad_shapes():
    with pytest.raises(ConfigurationError, match="exactly 0"):
        error_statistics(np.array([1.0, 2.0]), np.array([1.0, 1.0]), np.array([1.0, 0.0]))
    with pytest.raises(ConfigurationError, match="same length"):
        error_statistics(np.array([1.0, 2.0]), np.array([1.0]), np.array([1.0, 2.0]))
    with pytest.raises(ConfigurationError, match="no point"):
        error_statistics(np.array([]), np.array([]), np.array([]))


def test_comparison_window():
    f = np.array([1.0, 10.0, 100.0, 9_000.0, 10_000.0, 20_000.0])
    keep, cut = comparison_window(f)
    assert keep.all() and not cut
    keep, cut = comparison_window(f, 10.0, 10_000.0)
    assert keep.tolist() == [False, True, True, True, True, False] and not cut
    keep, cut = comparison_window(f, 10.0, 10_000.0, nyquist_hz=10_000.0)
    assert keep.tolist() == [False, True, True, True, False, False] and cut
    keep, cut = comparison_window(f, f_max_hz=100.0, nyquist_hz=10_000.0)
    assert keep.tolist() == [True, True, True, False, False, False] and not cut


def test_a_measured_zero_is_refused_naming_its_frequency():
    """log|0| would make the dB error infinite (compare then blamed an overflow)."""
    from mesg.errors import MeasuredDataError

    f = np.array([1.0, 10.0, 100.0])
    model = np.array([1.0, 0.5, 0.1], dtype=complex)
    with pytest.raises(MeasuredDataError, match="exactly 0 at 10 Hz"):
        error_statistics(f, np.array([1.0, 0.0, 0.1], dtype=complex), model)
