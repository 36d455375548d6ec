"""``mesg simulate``'s summary: each waveform its own figures (mesg.io.run_summary), on
runs built by hand with known responses and on real runs of the loop, in memory and
streamed chunk by chunk (the same lines)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from support.cli import run

import mesg.digital.simulate as simulation
from mesg.digital.inputs import Chirp, Constant, MultiSine, Ramp, Step
from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import SimulationResult
from mesg.io.run import format_run_summary, stream_run_csv
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params

TAU = 2e-3
PERIOD = 5e-5


def _result(time_s, outputs: dict[str, np.ndarray], inputs: dict[str, np.ndarray],
            **fields) -> SimulationResult:
    signals = {name: np.zeros(time_s.size) for name in ("rate_x", "rate_y", "excite_x",
                                                         "excite_y", *Y_NAMES)}
    signals.update(inputs)
    signals.update(outputs)
    return SimulationResult(time_s, signals, np.zeros(time_s.size, bool), **fields)


def _line(text: str, name: str) -> str:
    (line,) = [ln for ln in text.splitlines() if ln.startswith(f"{name}:")]
    return line


def _number(pattern: str, text: str) -> float:
    match = re.search(pattern, text)
    assert match, (pattern, text)
    return float(match.group(1))


def test_step_summary_gives_rise_overshoot_and_settling():
    """drive_y a first-order step of 16 mV per deg/s (tau 2 ms); pos_x a pulse that dies
    out: the first gets tau ln 9, 0 % and tau ln 50, the second only its peak."""
    t = np.arange(0, 0.2, PERIOD)
    amplitude = math.radians(2.0)            # 2 deg/s
    gain = 0.016 * 2.0                       # V at 2 deg/s
    result = _result(t, {"drive_y": gain * (1 - np.exp(-t / TAU)),
                         "pos_x": 1e-3 * (t / TAU) * np.exp(1 - t / TAU)},
                     {"rate_x": np.full(t.size, amplitude)})
    text = format_run_summary(result, "rate_x", Step(amplitude), amplitude)
    assert text.splitlines()[0].startswith("step of 2 deg/s at t = 0 s")
    drive = _line(text, "drive_y")
    assert _number(r"step to (\S+) V per deg/s", drive) == pytest.approx(0.016, rel=1e-6)
    assert _number(r"rise (\S+) ms", drive) == pytest.approx(1e3 * TAU * math.log(9),
                                                             rel=2e-2)
    assert _number(r"overshoot (\S+) %", drive) == pytest.approx(0.0, abs=1e-3)
    assert _number(r"within 2 % in (\S+) ms", drive) == pytest.approx(
        1e3 * TAU * math.log(50), rel=5e-3)
    pulse = _line(text, "pos_x")
    assert "no rise, overshoot or settling figures" in pulse
    assert _number(r"peak of (\S+) V per deg/s", pulse) == pytest.approx(1e-3 / 2, rel=1e-3)
    assert text.endswith("DAC saturated: no (0 of 4000 samples)\n")


def test_step_that_has_not_settled_says_so():
    t = np.arange(0, 0.2, PERIOD)
    result = _result(t, {"pos_x": 1 - np.exp(-t / 0.1)}, {"excite_x": np.full(t.size, 5e-3)})
    text = format_run_summary(result, "excite_x", Step(5e-3), 5e-3)
    assert "not settled within 2 % by the end of the run (still drifting" in \
        _line(text, "pos_x")
    assert "lengthen --duration-s" in _line(text, "pos_x")


def test_ramp_summary_gives_the_slope_and_the_lag():
    t = np.arange(0, 0.5, PERIOD)
    slope = math.radians(10.0)               # 10 deg/s per s
    sf = 0.0162                              # V per deg/s
    y = sf * 10.0 * (t - TAU + TAU * np.exp(-t / TAU))
    result = _result(t, {"drive_y": y, "pos_x": 1e-6 * (1 - np.exp(-t / TAU))},
                     {"rate_x": slope * t})
    text = format_run_summary(result, "rate_x", Ramp(slope), slope)
    drive = _line(text, "drive_y")
    assert _number(r"follows the ramp with (\S+) V per deg/s", drive) == pytest.approx(
        sf, rel=1e-6)
    assert _number(r"(\S+) ms behind it", drive) == pytest.approx(1e3 * TAU, rel=1e-3)
    assert _number(r"tracking error (\S+) deg/s at 10 deg/s per s", drive) == \
        pytest.approx(10.0 * TAU, rel=1e-3)
    assert "does not follow the ramp" in _line(text, "pos_x")


def test_constant_multisine_and_chirp_summaries():
    t = np.arange(0, 1.0, PERIOD)
    a = 5e-3
    text = format_run_summary(_result(t, {"pos_x": 0.9 * a * (1 - np.exp(-t / TAU))},
                                      {"excite_x": np.full(t.size, a)}),
                              "excite_x", Constant(a), a)
    assert _number(r"steady (\S+) V/V", _line(text, "pos_x")) == pytest.approx(0.9, rel=1e-9)

    f = (5.0, 40.0)
    h = [0.5 * np.exp(-0.3j), 2.0 * np.exp(1.0j)]
    y = sum(a * abs(hk) * np.sin(2 * math.pi * fk * t + np.angle(hk))
            for fk, hk in zip(f, h, strict=True))
    text = format_run_summary(_result(t, {"pos_x": y}, {}), "excite_x",
                              MultiSine((a, a), f), a)
    line = _line(text, "pos_x")
    assert _number(r"5 Hz (\S+) V/V", line) == pytest.approx(0.5, rel=1e-6)
    assert _number(r"5 Hz \S+ V/V, (\S+) deg", line) == pytest.approx(
        math.degrees(-0.3), abs=0.01)
    assert _number(r"40 Hz (\S+) V/V", line) == pytest.approx(2.0, rel=1e-6)

    # a chirp whose low end is swept too fast: the reported frequencies and a note
    chirp = Chirp(a, 1.0, 200.0, 1.0)
    text = format_run_summary(_result(t, {"pos_x": chirp.values(t)}, {}), "excite_x",
                              chirp, a)
    line = _line(text, "pos_x")
    found = [float(v) for v in re.findall(r"(\S+) Hz 1 V/V, -?0.00 deg", line)]
    assert found and min(found) > 20
    assert re.search(r"chirp: below \S+ Hz it sweeps too fast to identify", text)


def test_an_input_of_zero_gives_values_in_volts_and_no_response():
    t = np.arange(0, 0.2, PERIOD)
    result = _result(t, {"pos_x": 0.03 * np.exp(-t / TAU) + 1e-4}, {})
    text = format_run_summary(result, "excite_x", Constant(0.0), 0.0)
    assert _number(r"steady (\S+) V ", _line(text, "pos_x")) == pytest.approx(1e-4, rel=1e-6)
    text = format_run_summary(result, "excite_x", Chirp(0.0, 1.0, 10.0, 0.2), 0.0)
    assert "the input is 0: no response to identify" in text
    assert "inf" not in text and "nan" not in text


@pytest.fixture(scope="module")
def loop():
    return Loop.build(load_params(None), LoopOptions("inner"))


@pytest.mark.parametrize(("input_name", "waveform", "amplitude"), [
    ("rate_x", Step(math.radians(1.0), 0.01), math.radians(1.0)),
    ("excite_x", Ramp(0.02, 0.0), 0.02),
    ("rate_x", Constant(math.radians(3.0)), math.radians(3.0)),
    ("excite_x", MultiSine((5e-3, 5e-3), (20.0, 130.0)), 5e-3),
    ("rate_x", Chirp(math.radians(1.0), 50.0, 400.0, 0.6), math.radians(1.0)),
])
def test_streamed_and_in_memory_runs_print_the_same_summary(loop, tmp_path, input_name,
                                                             waveform, amplitude):
    duration = 0.6
    stimuli = {input_name: waveform}
    whole = simulation.simulate(loop, duration, stimuli)
    steps, period = simulation.simulation_steps(loop, duration)
    digest = stream_run_csv(simulation.simulate_chunks(loop, duration, stimuli,
                                                       chunk_steps=997),
                            str(tmp_path / "run.csv"), steps=steps, period_s=period,
                            waveform=waveform)
    text = format_run_summary(whole, input_name, waveform, amplitude)
    assert format_run_summary(digest, input_name, waveform, amplitude) == text
    assert len(text.splitlines()) >= len(Y_NAMES) + 1 or "chirp" in text


def test_a_real_rate_step_settles_to_the_scale_factor(loop):
    """The inner loop's drive_y steps to H/Kv (16.17 mV per deg/s, seed Table 1) and
    settles; its cross-axis drive_x only has a transient."""
    amplitude = math.radians(1.0)
    run_ = simulation.simulate(loop, 0.4, {"rate_x": Step(amplitude)})
    text = format_run_summary(run_, "rate_x", Step(amplitude), amplitude)
    drive = _line(text, "drive_y")
    h = 1.43e-12 * 1.2e4 * 2 * math.pi / 60
    assert _number(r"step to (\S+) V per deg/s", drive) == pytest.approx(
        h / 1.94e-9 * math.pi / 180, rel=1e-3)
    assert _number(r"settles within 2 % in (\S+) ms", drive) < 50


def test_simulate_prints_the_step_figures(tmp_path, capsys):
    code, out, err = run(capsys, "simulate", "--loop", "inner", "--input", "excite_x",
                         "--waveform", "step", "--duration-s", "0.3",
                         "--out", tmp_path / "run.csv")
    assert code == 0, err
    pos = _line(out, "pos_x")
    assert _number(r"step to (\S+) V/V", pos) == pytest.approx(1.0, rel=1e-3)
    assert "10-90 % rise" in pos and "settles within 2 %" in pos
