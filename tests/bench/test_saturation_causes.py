"""mesg.bench.summaries.saturation_causes: what saturated a sweep's DAC or lost its rotor.

Each candidate's figure is checked against a time run of the same loop (the DAC's
amplitude under the source, its spread under the pick-off noise), the ADC bits it asks
for against the step they give, and the verdict against sweeps that a coarse ADC, a
large level and loud noise lose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesg.bench.analyzer import SweepResult, SweepSettings
from mesg.bench.procedures import run_preset
from mesg.bench.summaries import SaturationCauses, saturation_causes
from mesg.digital import DigitalOptions
from mesg.digital.inputs import Constant, Sine, tone
from mesg.digital.simulate import simulate
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params
from mesg.response import FrequencyResponse

OTHER_GYRO = "tests/data/other_gyro.toml"


@pytest.fixture(scope="module")
def loop():
    """The inner loop of an anisotropic gyro (what inner-verify sweeps)."""
    return Loop.build(load_params(OTHER_GYRO), LoopOptions("inner"))


def _result(f_hz: float, level_v: float, *, saturated: bool = True,
            lost: bool = False) -> SweepResult:
    """A one-point sweep of excite_x (its values do not matter to the causes)."""
    data = np.full((1, 2, 1), np.nan + 0j) if lost else np.ones((1, 2, 1), complex)
    frf = FrequencyResponse(np.array([f_hz]), data, ("excite_x",), ("pos_y", "pos_x"))
    return SweepResult(frf, np.zeros((1, 2, 1)), np.array([saturated]), lost,
                       np.array([level_v]), 1.0, np.zeros(1, bool))


def test_nothing_to_explain_without_saturation_or_a_loss(loop):
    assert saturation_causes(loop, _result(30.0, 5e-3, saturated=False)) is None


def test_the_level_at_the_dac_is_what_a_time_run_gives(loop):
    level, f_hz = 0.05, 30.0
    causes = saturation_causes(loop, _result(f_hz, level))
    run = simulate(loop, 1.0, {"excite_x": Sine(level, f_hz)})
    peak = max(abs(tone(run.time_s, run.signals[name], f_hz)) for name in ("dac_x", "dac_y"))
    assert causes.level_dac_v == pytest.approx(peak, rel=1e-4)
    pos = max(abs(tone(run.time_s, run.signals[name], f_hz)) for name in ("pos_x", "pos_y"))
    assert causes.level_pos_v == pytest.approx(pos, rel=1e-4)
    # the largest level within the limit scales the same way
    assert causes.level_dac_limit_v == pytest.approx(
        level * causes.dac_limit_v / causes.level_dac_v, rel=1e-12)
    assert causes.dac_limit_v == loop.plant.electronics.dac_limit_v
    assert causes.cause == "unknown"      # 0.05 V saturates nothing: no candidate alone


def test_the_noise_at_the_dac_is_three_sigma_of_a_noisy_run(loop):
    options = DigitalOptions(noise_v_per_rthz=2e-6)
    causes = saturation_causes(loop, _result(30.0, 5e-3), options)
    run = simulate(loop, 4.0, {"excite_x": Constant(0.0)}, options=options,
                   rng=np.random.default_rng(3))
    settled = run.time_s > 0.5
    sigma = max(np.std(run.signals[name][settled]) for name in ("dac_x", "dac_y"))
    assert causes.noise_dac_v == pytest.approx(3 * sigma, rel=0.03)
    assert causes.noise_limit_v_per_rthz == pytest.approx(
        2e-6 * causes.dac_limit_v / causes.noise_dac_v, rel=1e-12)


def test_the_adc_bits_asked_for_are_the_fewest_that_keep_the_dac_within_its_limit(loop):
    result = _result(30.0, 5e-3)
    coarse = saturation_causes(loop, result, DigitalOptions(adc_bits=4))
    assert coarse.adc_step_v == pytest.approx(20.0 / 16)
    assert coarse.quantisation_dac_v > coarse.dac_limit_v
    needed = coarse.adc_bits_needed
    enough = saturation_causes(loop, result, DigitalOptions(adc_bits=needed))
    short = saturation_causes(loop, result, DigitalOptions(adc_bits=needed - 1))
    assert enough.quantisation_dac_v <= enough.dac_limit_v < short.quantisation_dac_v
    assert enough.adc_bits_needed == needed
    # halving the range is worth one bit
    narrow = saturation_causes(loop, result, DigitalOptions(adc_bits=4, adc_range_v=5.0))
    assert narrow.adc_bits_needed == needed - 1
    assert narrow.quantisation_dac_v == pytest.approx(coarse.quantisation_dac_v / 2)


def _causes(**changes) -> SaturationCauses:
    values = dict(dac_limit_v=1.0, level_dac_v=0.1, level_dac_limit_v=1.0, level_pos_v=0.1,
                  adc_range_v=10.0, level_pos_limit_v=1.0, adc_step_v=0.0,
                  quantisation_dac_v=0.0, adc_bits_needed=None, noise_dac_v=0.0,
                  noise_limit_v_per_rthz=math.inf, unstable=False)
    return SaturationCauses(**{**values, **changes})


@pytest.mark.parametrize(("changes", "cause"), [
    ({}, "unknown"),
    ({"level_dac_v": 2.0}, "level"),
    ({"level_pos_v": 12.0}, "range"),
    ({"quantisation_dac_v": 3.0, "level_dac_v": 2.0}, "quantisation"),
    ({"noise_dac_v": 1.5}, "noise"),
    ({"noise_dac_v": 1.5, "unstable": True}, "unstable"),
])
def test_the_cause_is_the_candidate_that_reaches_its_limit_furthest(changes, cause):
    assert _causes(**changes).cause == cause


@pytest.mark.parametrize(("options", "level_v", "f_min", "cause"), [
    (DigitalOptions(adc_bits=4), 5e-3, 10.0, "quantisation"),
    (DigitalOptions(), 5.0, 500.0, "level"),
    (DigitalOptions(noise_v_per_rthz=1e-3), 5e-3, 10.0, "noise"),
])
def test_lost_sweeps_are_told_apart(loop, options, level_v, f_min, cause):
    """The sweeps that lose the rotor at their first point, each for its own reason."""
    settings = SweepSettings(f_min, 2 * f_min, points=2, level_v=level_v)
    measured, result = run_preset(loop, "inner-verify", settings, options=options,
                                  rng=np.random.default_rng(0))
    assert result.lost and np.isnan(result.frf.data[0, 0, 0])
    assert result.level_v[0] == level_v          # the level that lost it is kept
    assert saturation_causes(measured, result, options).cause == cause
