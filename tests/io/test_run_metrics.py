"""mesg.digital.metrics and mesg.digital.tones: a run's step, ramp, constant,
multisine and chirp figures against closed forms (first- and second-order systems),
whole and in chunks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, signal

from mesg.digital.metrics import (
    STEP_BAND,
    RampAccumulator,
    StepAccumulator,
    ramp_metrics,
    steady_value,
    step_metrics,
)
from mesg.digital.tones import (
    ChirpAccumulator,
    ToneAccumulator,
    chirp_response,
    chirp_windows,
    multisine_response,
)
from mesg.errors import ConfigurationError

TAU = 0.01                        # s, first order
ZETA, WN = 0.3, 2 * math.pi * 50  # second order
WD = WN * math.sqrt(1 - ZETA**2)


def second_order_step(t: np.ndarray) -> np.ndarray:
    """Unit step response of wn^2/(s^2 + 2 zeta wn s + wn^2), t >= 0."""
    t = np.asarray(t, dtype=float)
    return 1 - np.exp(-ZETA * WN * t) * (np.cos(WD * t)
                                         + ZETA / math.sqrt(1 - ZETA**2) * np.sin(WD * t))


def _last_band_exit(y, band: float, t_max: float) -> float:
    """The settling time of the analytic response: the last root of |y - 1| = band,
    found between the envelope's bound and 0 by scanning then bisecting."""
    t = np.linspace(0, t_max, 200_001)
    d = np.abs(y(t) - 1) - band
    last = int(np.flatnonzero(d > 0)[-1])
    return optimize.brentq(lambda x: abs(y(x) - 1) - band, t[last], t[last + 1], xtol=1e-12)


# --------------------------------------------------------------------------------------
# Step
# --------------------------------------------------------------------------------------

def test_first_order_step_has_its_closed_form_figures():
    dt = TAU / 1000
    t = np.arange(0, 20 * TAU, dt)
    s = step_metrics(t, 2.5 * (1 - np.exp(-t / TAU)))
    assert s.responds
    assert s.initial == 0.0
    assert s.final == pytest.approx(2.5, rel=1e-7)
    assert s.rise_time_s == pytest.approx(TAU * math.log(9), rel=1e-4)
    assert s.overshoot_pct == pytest.approx(0.0, abs=1e-4)
    assert s.settling_time_s == pytest.approx(TAU * math.log(1 / STEP_BAND), rel=1e-4)
    assert s.resolution_s == pytest.approx(dt)
    # a 5 % band settles at tau ln 20
    assert step_metrics(t, 1 - np.exp(-t / TAU), band=0.05).settling_time_s == \
        pytest.approx(TAU * math.log(20), rel=1e-4)


def test_second_order_step_overshoots_by_its_closed_form():
    """A step at 0.1 s from -1 to 2 (change 3): overshoot exp(-pi zeta/sqrt(1 - zeta^2)),
    peak at pi/wd; rise and settling times against the analytic response's roots."""
    dt = 1e-5
    start = 0.1
    t = np.arange(0, 0.5, dt)
    y = np.where(t >= start, -1 + 3 * second_order_step(t - start), -1.0)
    s = step_metrics(t, y, start_s=start)
    assert s.initial == -1.0 and s.final == pytest.approx(2.0, abs=1e-6)
    assert s.overshoot_pct == pytest.approx(
        100 * math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2)), abs=1e-4)
    assert s.peak_time_s == pytest.approx(math.pi / WD, abs=dt)
    t10 = optimize.brentq(lambda x: second_order_step(x) - 0.1, 0, math.pi / WD)
    t90 = optimize.brentq(lambda x: second_order_step(x) - 0.9, 0, math.pi / WD)
    assert s.rise_time_s == pytest.approx(t90 - t10, abs=1e-7)
    assert s.settling_time_s == pytest.approx(
        _last_band_exit(second_order_step, STEP_BAND, 0.3), abs=1e-7)


def test_a_negative_step_mirrors_a_positive_one():
    t = np.arange(0, 0.3, 1e-5)
    up, down = step_metrics(t, second_order_step(t)), step_metrics(t, -2 * second_order_step(t))
    assert down.final == pytest.approx(-2.0, abs=1e-6)
    assert down.peak == pytest.approx(2 * -up.peak, rel=1e-9)
    for name in ("rise_time_s", "overshoot_pct", "settling_time_s", "peak_time_s"):
        assert getattr(down, name) == pytest.approx(getattr(up, name), rel=1e-6)


def test_an_output_the_step_only_disturbs_has_no_step_figures():
    t = np.arange(0, 0.2, 1e-5)
    pulse = 0.06 * (t / TAU) * np.exp(1 - t / TAU) + 1e-5   # peaks at tau, dies out
    s = step_metrics(t, pulse)
    assert not s.responds
    assert s.rise_time_s is None and s.overshoot_pct is None and s.settling_time_s is None
    assert s.peak == pytest.approx(0.06 + 1e-5, rel=1e-6)
    assert s.peak_time_s == pytest.approx(TAU, abs=1e-5)


def test_a_response_still_moving_at_the_end_has_not_settled():
    t = np.arange(0, 1.0, 1e-4)
    s = step_metrics(t, 1 + 0.1 * np.sin(2 * math.pi * 5 * t) * (t > 0.05))
    assert s.responds and s.settling_time_s is None
    slow = step_metrics(t, 1 - np.exp(-t / 0.5))          # tau 0.5 s in a 1 s run
    assert slow.rise_time_s is None or slow.settling_time_s is None


def test_step_in_chunks_with_blocks_brackets_the_whole_record():
    """Past ``keep`` samples only block extremes remain: the settling time is then
    known to a block, never earlier than the exact one; overshoot stays exact."""
    dt = 1e-5
    t = np.arange(0, 0.3, dt)
    y = second_order_step(t)
    exact = step_metrics(t, y)
    acc = StepAccumulator(0.0, t[-1], 1, keep=2000, block=100)
    for lo in range(0, t.size, 777):
        acc.add(t[lo:lo + 777], y[lo:lo + 777])
    (streamed,) = acc.result()
    assert streamed.rise_time_s == pytest.approx(exact.rise_time_s, rel=1e-12)
    assert streamed.overshoot_pct == pytest.approx(exact.overshoot_pct, rel=1e-12)
    assert streamed.resolution_s == pytest.approx(100 * dt)
    assert exact.settling_time_s <= streamed.settling_time_s \
        <= exact.settling_time_s + 100 * dt + 1e-12
    assert streamed.final == pytest.approx(exact.final, rel=1e-12)


def test_step_metrics_refuses_bad_arguments():
    t = np.arange(0, 1.0, 0.01)
    with pytest.raises(ConfigurationError, match="band"):
        step_metrics(t, t, band=1.5)
    with pytest.raises(ConfigurationError, match="ends at"):
        step_metrics(t, t, start_s=2.0)
    with pytest.raises(ConfigurationError, match="at least 2 samples"):
        step_metrics(t[:1], t[:1])


# --------------------------------------------------------------------------------------
# Ramp, constant
# --------------------------------------------------------------------------------------

def test_first_order_ramp_lags_by_tau():
    gain, slope = 2.0, 3.0
    t = np.arange(0, 1.0, 1e-4)
    y = gain * slope * (t - TAU + TAU * np.exp(-t / TAU))     # G/(tau s + 1), ramp in
    r = ramp_metrics(t, y, slope=slope)
    assert r.follows
    assert r.gain == pytest.approx(gain, rel=1e-9)
    assert r.lag_s == pytest.approx(TAU, rel=1e-6)
    assert r.tracking_error == pytest.approx(slope * TAU, rel=1e-6)


def test_second_order_ramp_lags_by_two_zeta_over_wn():
    t = np.arange(0, 1.0, 1e-5)
    start = 0.2
    u = 0.5 * np.maximum(t - start, 0.0)
    _, y, _ = signal.lsim(signal.lti([WN**2], [1, 2 * ZETA * WN, WN**2]), u, t)
    r = ramp_metrics(t, y + 0.25, slope=0.5, start_s=start)   # an offset before the ramp
    assert r.gain == pytest.approx(1.0, rel=1e-6)
    assert r.lag_s == pytest.approx(2 * ZETA / WN, rel=1e-3)


def test_an_output_that_settles_does_not_follow_the_ramp():
    t = np.arange(0, 1.0, 1e-4)
    r = ramp_metrics(t, 0.3 * (1 - np.exp(-t / TAU)), slope=1.0)   # a type-1 error
    assert not r.follows and r.lag_s is None and r.tracking_error is None
    assert r.value == pytest.approx(0.3, rel=1e-6)
    with pytest.raises(ConfigurationError, match="non-zero slope"):
        ramp_metrics(t, t, slope=0.0)


def test_steady_value_is_the_tail_mean_and_ripple():
    t = np.arange(0, 1.0, 1e-4)
    y = 1.5 * (1 - np.exp(-t / TAU)) + 0.01 * np.sin(2 * math.pi * 100 * t)
    v = steady_value(t, y)
    assert v.value == pytest.approx(1.5, abs=1e-4)      # whole periods of 100 Hz in 0.1 s
    assert v.ripple == pytest.approx(0.02, rel=1e-3)
    assert v.tail_s == pytest.approx(0.1 * t[-1])
    both = steady_value(t, np.column_stack([y, -y]))
    assert [b.value for b in both] == pytest.approx([1.5, -1.5], abs=1e-4)


def test_ramp_accumulator_in_chunks_equals_whole():
    t = np.arange(0, 1.0, 1e-4)
    y = 2 * (t - TAU + TAU * np.exp(-t / TAU))
    acc = RampAccumulator(1.0, 0.0, t[-1], 1)
    for lo in range(0, t.size, 333):
        acc.add(t[lo:lo + 333], y[lo:lo + 333])
    (chunked,) = acc.result()
    assert chunked.lag_s == pytest.approx(ramp_metrics(t, y, slope=1.0).lag_s, rel=1e-10)


# --------------------------------------------------------------------------------------
# Multisine, chirp
# --------------------------------------------------------------------------------------

def _first_order(f_hz):
    return 1 / (1 + 1j * np.asarray(f_hz) / 20.0)


def test_multisine_response_is_the_first_order_frf_at_each_tone():
    f = np.array([5.0, 20.0, 80.0])
    a = np.array([1.0, 0.5, 0.25])
    t = np.arange(0, 1.0, 1e-4)
    h = _first_order(f)
    # steady state plus a decaying transient (the first half is left to it)
    y = sum(ak * abs(hk) * np.sin(2 * math.pi * fk * t + np.angle(hk))
            for ak, fk, hk in zip(a, f, h, strict=True)) + 0.3 * np.exp(-t / 0.02)
    found = multisine_response(t, y, f)
    np.testing.assert_allclose(found / a, h, rtol=1e-8, atol=1e-9)
    acc = ToneAccumulator(f, 0.5 * t[-1], 1)
    for lo in range(0, t.size, 1000):
        acc.add(t[lo:lo + 1000], y[lo:lo + 1000])
    np.testing.assert_allclose(acc.result()[:, 0], found, rtol=1e-10)
    with pytest.raises(ConfigurationError, match="shorter than a period"):
        multisine_response(t[:100], y[:100], [1.0])


def test_chirp_response_follows_a_first_order_system():
    """A slow log chirp 1 -> 200 Hz over 20 s through 1/(1 + s/(2 pi 20)) (scipy's lsim):
    the quasi-static response at each reported frequency within 0.5 % and 0.5 deg."""
    amplitude, f0, f1, duration = 0.5, 1.0, 200.0, 20.0
    t = np.arange(0, duration, 1 / 5000)
    k = math.log(f1 / f0) / duration
    u = amplitude * np.sin(2 * math.pi * f0 * np.expm1(k * t) / k)
    _, y, _ = signal.lsim(signal.lti([1], [1 / (2 * math.pi * 20.0), 1]), u, t)
    points = chirp_response(t, y, amplitude=amplitude, f0_hz=f0, f1_hz=f1,
                            duration_s=duration)
    assert len(points) >= 4
    for p in points:
        h = complex(_first_order(p.frequency_hz))
        assert abs(p.response[0]) == pytest.approx(abs(h), rel=5e-3), p.frequency_hz
        assert math.degrees(np.angle(p.response[0] / h)) == pytest.approx(0.0, abs=0.5)
        assert p.cycles >= 3


def test_a_chirp_too_fast_to_identify_gives_no_point():
    windows, fewest = chirp_windows(1.0, 100.0, 0.5, 0.5)
    assert windows == []
    # cycles in a third octave centred on f: f (2^(1/6) - 2^(-1/6)) / k
    k = math.log(100.0) / 0.5
    lowest = 2 ** (1 / 6)
    assert fewest == pytest.approx(lowest * (2 ** (1 / 6) - 2 ** (-1 / 6)) / k, rel=1e-9)
    acc = ChirpAccumulator(1.0, 1.0, 100.0, 0.5, 0.5, 2)
    acc.add(np.arange(0, 0.5, 1e-4), np.zeros((5000, 2)))
    assert acc.result() == []
