"""The figures of ``mesg simulate --plot``, ``mesg sweep`` and ``mesg compare``, tested
through their Figure objects (panels, error bars, scales, markers) and their bytes
(deterministic)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.container import ErrorbarContainer
from matplotlib.text import Text

from mesg.bench.analyzer import SweepResult
from mesg.bench.summaries import StiffnessEstimate
from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import SimulationResult
from mesg.io.bode_figure import (
    ComparedPath,
    comparison_figure,
    model_branch_phase_deg,
    stiffness_figure,
    wrap_deg,
)
from mesg.io.run import write_run_plot
from mesg.io.run_plot import blow_up, run_figure, to_png
from mesg.io.sweep import sweep_figure
from mesg.response import FrequencyResponse

PERIOD = 5e-5


def _run(lost_at: float | None = 0.1, saturate_from: float | None = 0.09) -> SimulationResult:
    """A sine drive whose loop goes unstable: the outputs grow slowly, then the DAC
    saturates and the drive runs away to +-400 V until the rotor is lost."""
    t = np.arange(0, 0.2, PERIOD)
    signals = {name: np.zeros(t.size) for name in ("rate_x", "rate_y", "excite_x",
                                                    "excite_y", *Y_NAMES)}
    signals["rate_x"] = math.radians(2.0) * np.sin(2 * math.pi * 10 * t)
    growth = 0.01 * np.sin(2 * math.pi * 400 * t) * np.exp(t / 0.03)
    for name in Y_NAMES:
        signals[name] = growth.copy()
    saturated = np.zeros(t.size, bool)
    if saturate_from is not None:
        run_up = t >= saturate_from
        saturated[run_up] = True
        signals["drive_x"][run_up] = 400.0 * np.sin(2 * math.pi * 400 * t[run_up])
        signals["dac_x"][run_up] = 1.25
    if lost_at is not None:
        for name in Y_NAMES:
            signals[name][t >= lost_at] = np.nan
    return SimulationResult(t, signals, saturated, lost_at_s=lost_at)


def _vlines_at(ax, x: float) -> bool:
    return any(len(line.get_xdata()) == 2 and np.allclose(line.get_xdata(), x)
               and line.get_xdata()[0] == line.get_xdata()[1] for line in ax.lines)


def test_the_run_figure_shows_the_input_and_marks_the_loss():
    result = _run()
    figure = run_figure(result, "test", input_name="rate_x")
    axes = figure.axes
    assert len(axes) == 5
    assert axes[0].get_ylabel() == "input (deg/s)"
    (drawn,) = [line for line in axes[0].lines if line.get_label() == "rate_x"]
    assert np.nanmax(drawn.get_ydata()) == pytest.approx(2.0, rel=1e-3)   # deg/s, not rad/s
    for ax in axes:
        assert _vlines_at(ax, 0.1), ax.get_ylabel()
    assert "rotor lost at 0.1 s" in axes[0].get_title()
    # the time axis ends shortly after the loss, not at the 0.2 s the run was asked for
    assert 0.1 < axes[-1].get_xlim()[1] < 0.11


def test_the_blow_up_is_clipped_and_says_how_far_it_went():
    result = _run()
    up = blow_up(result)
    assert up is not None
    assert up.onset_s == pytest.approx(0.09) and up.lost_s == 0.1
    figure = run_figure(result, "test")
    drive = figure.axes[2]
    lo, hi = drive.get_ylim()
    before = np.abs(result.signals["drive_x"][:up.onset_index]).max()
    assert hi < 2 * before + 1e-9 and lo > -2 * before - 1e-9       # not the 400 V
    texts = [t.get_text() for t in drive.texts if isinstance(t, Text)]
    (note,) = [t for t in texts if t.startswith("clipped: drive reaches")]
    assert 390 <= abs(float(note.split()[3])) <= 400, note      # the 400 V sine, sampled
    # the position did not run away: its panel is not clipped
    assert not figure.axes[1].texts


def test_a_run_without_a_loss_keeps_its_whole_scale():
    result = _run(lost_at=None, saturate_from=None)
    assert blow_up(result) is None
    figure = run_figure(result, "test")
    drive = figure.axes[2]
    assert drive.get_ylim()[1] >= np.max(result.signals["drive_x"])
    assert not any(_vlines_at(ax, 0.1) for ax in figure.axes)
    assert figure.axes[0].get_title() == ""


def test_a_saturation_from_the_start_is_no_blow_up_to_clip():
    result = _run(saturate_from=0.0)
    assert blow_up(result) is None
    episodes = _run(saturate_from=0.095)
    episodes.saturated[int(0.05 / PERIOD):int(0.06 / PERIOD)] = True   # an earlier burst
    assert blow_up(episodes).onset_s == pytest.approx(0.095)          # 35 ms apart: its own


def test_contact_is_marked():
    result = _run(lost_at=None, saturate_from=None)
    touched = SimulationResult(result.time_s, result.signals, result.saturated,
                               contact_at_s=0.05, contact_tilt_rad=1e-3, max_tilt_rad=1e-3)
    figure = run_figure(touched, "test")
    assert all(_vlines_at(ax, 0.05) for ax in figure.axes)
    assert "rotor contact at 0.05 s" in figure.axes[0].get_title()


def test_the_run_png_is_the_same_bytes_each_time(tmp_path):
    result = _run()
    write_run_plot(result, str(tmp_path / "a.png"), "same")
    write_run_plot(result, str(tmp_path / "b.png"), "same")
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    assert b"Software" not in (tmp_path / "a.png").read_bytes()[:200]


def _decoupled_run() -> SimulationResult:
    """A 30 Hz excitation of a decoupled loop: pos_y and dac_y 95 dB below pos_x and
    dac_x (the cross-axis outputs), drive_y comparable to drive_x."""
    t = np.arange(0, 0.2, PERIOD)
    signals = {name: np.zeros(t.size) for name in ("rate_x", "rate_y", "excite_x",
                                                    "excite_y", *Y_NAMES)}
    tone = np.sin(2 * math.pi * 30 * t)
    cross = 10 ** (-95 / 20)
    signals["excite_x"] = 5e-3 * tone
    signals["pos_x"] = 5e-3 * tone
    signals["pos_y"] = 5e-3 * cross * np.sin(2 * math.pi * 30 * t + 1.0)
    signals["drive_x"], signals["drive_y"] = 0.04 * tone, 0.01 * np.cos(2 * math.pi * 30 * t)
    signals["rate_out_x"], signals["rate_out_y"] = signals["drive_x"], signals["drive_y"]
    signals["dac_x"], signals["dac_y"] = 1.0 * tone, 1.0 * cross * tone
    return SimulationResult(t, signals, np.zeros(t.size, bool))


def _line(axes, label: str):
    (line,) = [ln for ax in axes for ln in ax.lines if ln.get_label() == label]
    return line


def _fills_its_scale(line) -> float:
    """The span of a line's data over the span of its axis' limits."""
    data = line.get_ydata()
    lo, hi = line.axes.get_ylim()
    assert lo <= np.min(data) and np.max(data) <= hi, (line.get_label(), lo, hi)
    return float((np.max(data) - np.min(data)) / (hi - lo))


def test_a_cross_axis_output_far_below_the_direct_one_gets_its_own_scale():
    result = _decoupled_run()
    figure = run_figure(result, "decoupled", input_name="excite_x", dac_limit_v=1.25)
    axes = figure.axes
    assert len(axes) == 7          # five panels, and a right-hand scale for pos and dac
    pos, dac = axes[1], axes[4]
    assert pos.get_ylabel() == "pos_x (V)" and dac.get_ylabel() == "dac_x (V)"
    for name in ("pos_x", "pos_y", "dac_x", "dac_y", "drive_x"):
        assert _fills_its_scale(_line(axes, name)) > 0.5, name  # dac_x: and its limit
    # a quarter of drive_x: comparable, on the same scale, and readable there
    assert 0.2 < _fills_its_scale(_line(axes, "drive_y")) < 0.5
    pos_y, dac_y = _line(axes, "pos_y"), _line(axes, "dac_y")
    assert pos_y.axes is not pos and pos_y.axes.get_ylabel() == "pos_y (V)"
    assert pos_y.axes.get_shared_x_axes().joined(pos_y.axes, pos)
    assert dac_y.axes is not dac
    # on the x signal's scale it would be the flat line the user saw: 1e-5 of the panel
    lo, hi = pos.get_ylim()
    assert np.ptp(pos_y.get_ydata()) / (hi - lo) < 1e-4
    # the comparable drive signals keep one scale
    assert _line(axes, "drive_x").axes is _line(axes, "drive_y").axes is axes[2]
    # one legend names both scales' signals
    assert [t.get_text() for t in pos.get_legend().get_texts()] == ["pos_x", "pos_y"]
    # the DAC's limit is drawn where a signal comes near it: dac_x's scale, not dac_y's
    limits = [ln for ln in dac.lines if ln.get_linestyle() == "--"]
    assert sorted(ln.get_ydata()[0] for ln in limits) == [-1.25, 1.25]
    assert not [ln for ln in dac_y.axes.lines if ln.get_linestyle() == "--"]


def test_own_scales_only_when_one_signal_is_far_below_the_other():
    from mesg.io.run_plot import OWN_SCALE_RATIO, own_scales

    x = np.sin(np.linspace(0, 6, 50))
    assert not own_scales(x, x / OWN_SCALE_RATIO * 1.01)
    assert own_scales(x, x / OWN_SCALE_RATIO * 0.99)
    assert own_scales(x / OWN_SCALE_RATIO * 0.99, x)     # whichever is the small one
    assert not own_scales(x, np.zeros(50))               # nothing to show on its own
    assert not own_scales(x, np.full(50, np.nan))        # not measured (lost rotor)


# --------------------------------------------------------------------------------------
# Measured against model
# --------------------------------------------------------------------------------------

def test_wrap_and_model_branch():
    np.testing.assert_allclose(wrap_deg([190.0, -190.0, 180.0, 540.0, 0.0]),
                               [-170.0, 170.0, 180.0, 180.0, 0.0])
    # a pure delay: the model's phase falls past -720 deg; the measurement, 3 deg off,
    # is drawn on the same branch
    f = np.geomspace(10, 1000, 40)
    dense = np.geomspace(10, 1000, 800)
    delay = 2.5e-3
    model = np.exp(-2j * np.pi * dense * delay)
    at = np.exp(-2j * np.pi * f * delay)
    measured = at * np.exp(1j * np.radians(3.0))
    model_phase, measured_phase = model_branch_phase_deg(f, measured, at, dense, model)
    np.testing.assert_allclose(model_phase, -360 * f * delay, atol=1e-9)
    np.testing.assert_allclose(measured_phase - model_phase, 3.0, atol=1e-9)


def _sweep():
    """A two-path sweep: pos_x measured well, pos_y at the noise at its first 5 points
    (uncertainty 3 times the value, 'errors' of 40 dB), one point saturated."""
    f = np.geomspace(1, 1000, 12)
    h_x = 1 / (1 + 1j * f / 300)
    h_y = 1e-3 * (1j * f / 10) / (1 + 1j * f / 100)
    measured_y = h_y * (1 + 0.02 * np.exp(1j * f))
    measured_y[:5] = 100 * h_y[:5]
    data = np.stack([h_x * 1.001, measured_y], axis=1)[:, :, None]
    u = np.stack([1e-3 * np.abs(h_x), np.where(np.arange(12) < 5, 3 * np.abs(measured_y),
                                               1e-2 * np.abs(measured_y))], axis=1)[:, :, None]
    frf = FrequencyResponse(f, data, ("excite_x",), ("pos_x", "pos_y"))
    saturated = np.zeros(12, bool)
    saturated[8] = True
    result = SweepResult(frf, u, saturated, False, np.full(12, 5e-3), 1.0, np.zeros(12, bool))
    dense_f = np.geomspace(1, 1000, 300)
    model_data = np.stack([1 / (1 + 1j * dense_f / 300),
                           1e-3 * (1j * dense_f / 10) / (1 + 1j * dense_f / 100)],
                          axis=1)[:, :, None]
    dense = FrequencyResponse(dense_f, model_data, ("excite_x",), ("pos_x", "pos_y"))
    points = FrequencyResponse(f, np.stack([h_x, h_y], axis=1)[:, :, None], ("excite_x",),
                               ("pos_x", "pos_y"))
    return result, points, dense


def test_the_sweep_figure_has_error_bars_error_panels_and_hollow_noise():
    result, points, dense = _sweep()
    figure = sweep_figure(result, points, dense, ("pos_x", "pos_y"), "sweep")
    mag, phase, err_db, err_deg = figure.axes
    assert len(figure.axes) == 4
    bars = [c for c in mag.containers if isinstance(c, ErrorbarContainer)]
    assert bars and all(c.has_yerr for c in bars)
    # measured and model never share a colour: the model lines are black
    models = [line for line in mag.lines if line.get_label().startswith("model")]
    assert len(models) == 2 and all(line.get_color() == "k" for line in models)
    measured = [c for c in bars if c.get_label().startswith("measured")]
    assert all(c.lines[0].get_color() != "k" for c in measured)
    # the noisy points are their own, hollow, set
    (noisy,) = [c for c in measured if "SNR too low" in c.get_label()]
    assert noisy.lines[0].get_markerfacecolor() == "white"
    assert len(noisy.lines[0].get_xdata()) == 5
    # the error panels are scaled to the compared points: not to the noise's 40 dB
    lo, hi = err_db.get_ylim()
    assert hi < 5 and lo > -5 and lo <= 0 <= hi
    assert err_deg.get_ylim()[1] < 10
    # the saturated point is crossed on the magnitude panel
    assert any(line.get_marker() == "x" and line.get_label().startswith("DAC saturated")
               for line in mag.lines)
    # the phase is unwrapped: the model's curve is continuous
    curve = [line for line in phase.lines if line.get_color() == "k"][0].get_ydata()
    assert np.max(np.abs(np.diff(curve))) < 10


def test_a_comparison_without_uncertainty_has_no_error_bars():
    f = np.geomspace(10, 1000, 50)
    h = 1 / (1 + 1j * f / 100)
    figure = comparison_figure([ComparedPath("ch1→ch2", f, h * 1.1, h, f, h)], "compare")
    assert len(figure.axes) == 4
    containers = [c for c in figure.axes[0].containers if isinstance(c, ErrorbarContainer)]
    assert containers and not any(c.has_yerr for c in containers)
    e_db = [c for c in figure.axes[2].containers if isinstance(c, ErrorbarContainer)][0]
    np.testing.assert_allclose(e_db.lines[0].get_ydata(), 20 * math.log10(1.1), rtol=1e-12)


def test_the_stiffness_figure_has_the_measurement_and_the_model():
    f = np.geomspace(10, 100, 6)
    s = np.full(6, 1.45e-5)
    estimate = StiffnessEstimate(f, s, np.array([1e-7, 1e-7, 1e-6, np.inf, 1e-7, 1e-7]),
                                 np.array([False, False, False, True, False, False]),
                                 np.full(20, 1.44e-5), np.geomspace(10, 100, 20))
    figure = stiffness_figure(estimate, "stiffness")
    (ax,) = figure.axes
    bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(bars) == 2 and all(c.has_yerr for c in bars)
    assert [len(c.lines[0].get_xdata()) for c in bars] == [5, 1]
    assert any(line.get_label() == "digital model" for line in ax.lines)
    assert ax.get_yscale() == "log"


def test_the_sweep_png_is_the_same_bytes_each_time():
    result, points, dense = _sweep()
    one = to_png(sweep_figure(result, points, dense, ("pos_x", "pos_y"), "s"))
    two = to_png(sweep_figure(result, points, dense, ("pos_x", "pos_y"), "s"))
    assert one == two and one.startswith(b"\x89PNG")


def test_the_sweep_figure_marks_where_the_rotor_was_lost():
    result, points, dense = _sweep()
    data = result.frf.data.copy()
    data[7:] = np.nan
    lost = SweepResult(FrequencyResponse(result.frf.frequency_hz, data, result.frf.inputs,
                                         result.frf.outputs), result.uncertainty,
                       result.saturated, True, result.level_v, 1.0, result.contact)
    figure = sweep_figure(lost, points, dense, ("pos_x", "pos_y"), "lost")
    f_lost = result.frf.frequency_hz[7]
    assert all(_vlines_at(ax, f_lost) for ax in figure.axes)
    assert not any(_vlines_at(ax, f_lost) for ax in
                   sweep_figure(result, points, dense, ("pos_x",), "held").axes)


def test_a_measurement_far_from_the_model_keeps_its_own_smooth_phase():
    """A measured phase that wanders 200° and more from the model's (another system:
    the HP 35665A file against a gyro path) is not folded onto the model's branch, which
    would draw 360° steps where the error crosses ±180°; it is unwrapped along itself."""
    from mesg.io.bode_figure import model_branch_phase_deg

    f = np.geomspace(20.0, 2e4, 400)
    s = 2j * np.pi * f
    model = 1e3 / (s + 2e3) ** 2 * np.exp(-s * 1e-4)  # down to about -460°
    measured = 3e3 / (s + 3e2)  # a first-order lag: 0 to -90°
    _, phase = model_branch_phase_deg(f, measured, model, f, model)
    assert np.max(np.abs(np.diff(phase))) < 5.0  # smooth: no 360° step
    expected = np.degrees(np.angle(measured))
    shift = np.round((phase - expected) / 360.0)
    assert np.ptp(shift) == 0  # one branch throughout
    assert np.allclose(phase - 360.0 * shift, expected)
    # near the model, the measured point stays on the model's branch
    _, near = model_branch_phase_deg(f, model * np.exp(0.1j), model, f, model)
    _, exact = model_branch_phase_deg(f, model, model, f, model)
    assert np.allclose(near - exact, np.degrees(0.1))
