"""The virtual 35670A swept-sine analyzer (mesg.bench.analyzer).

The reference everywhere is the z-domain response of the same digital loop
(:func:`mesg.digital.digital_frf`): the analyzer runs that loop in the time domain and
correlates, so without noise it must reproduce the z-domain FRF, and with noise its
stated uncertainty must cover the difference at the stated confidence.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import t as student_t

from mesg.bench.analyzer import MAX_SOURCE_V, SweepSettings, swept_sine
from mesg.bench.procedures import PRESETS, preset_loop, run_preset
from mesg.digital import DigitalOptions, digital_frf
from mesg.digital.analyses import max_excitation_v
from mesg.errors import ConfigurationError
from mesg.loop import Loop, LoopOptions
from mesg.response import frf_errors

FS_HZ = 20_000.0          # Table 1 DSP sample rate
MAX_DB, MAX_DEG = 0.05, 0.5
NOISE_V_PER_RTHZ = 1e-5   # per-sample sigma 1 mV at the ADC against a 5 mV source


@pytest.fixture(scope="module")
def params(table1):
    return table1


@pytest.fixture(scope="module")
def loop(params):
    """The default loop (full, rigid body); the presets reconfigure it."""
    return Loop.build(params)


@pytest.fixture(scope="module")
def inner_loop(loop):
    return preset_loop(loop, PRESETS["inner-verify"])


@pytest.fixture(scope="module")
def inner_sweep(loop):
    return run_preset(loop, "inner-verify", SweepSettings(1, 200, points=15))


@pytest.fixture(scope="module")
def noisy_sweep(loop):
    options = DigitalOptions(noise_v_per_rthz=NOISE_V_PER_RTHZ)
    measured, result = run_preset(loop, "inner-verify", SweepSettings(1, 200, points=40),
                                  options=options, rng=np.random.default_rng(20240611))
    return measured, result, digital_frf(measured, result.frf.frequency_hz)


# --------------------------------------------------------------------------------------
# Noiseless: the measurement is the digital FRF
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("output", ["pos_x", "pos_y"])
def test_inner_verify_matches_digital_frf(inner_sweep, output):
    measured, result = inner_sweep
    f = result.frf.frequency_hz
    np.testing.assert_allclose(f, np.geomspace(1, 200, 15), rtol=1e-14)
    model = digital_frf(measured, f)
    e_db, e_deg = frf_errors(result.frf.path("excite_x", output),
                             model.path("excite_x", output))
    assert np.all(np.abs(e_db) < MAX_DB), e_db
    assert np.all(np.abs(e_deg) < MAX_DEG), e_deg


def test_inner_verify_measures_the_inner_loop_and_reports_the_sweep(inner_sweep):
    measured, result = inner_sweep
    assert measured.options.configuration.value == "inner"
    assert result.frf.inputs == ("excite_x",)
    assert result.frf.outputs == ("pos_y", "pos_x")
    assert result.frf.data.shape == (15, 2, 1)
    assert not result.lost
    assert not result.saturated.any()
    np.testing.assert_array_equal(result.level_v, np.full(15, 0.005))
    assert result.frf.metadata["source"] == "excite_x"
    assert result.frf.metadata["configuration"] == "inner"
    # The coupling path is tiny; it must still be far from the sensing path (the default
    # damped D trades a little of the seed D's position decoupling near its 240 Hz
    # corner, -30 dB at 200 Hz in the DSP against -43 dB, for a robust nutation mode).
    assert np.all(np.abs(result.frf.path("excite_x", "pos_y")) < 0.05)
    assert np.all(np.abs(result.frf.path("excite_x", "pos_x") - 1) < 0.1)


def test_noiseless_uncertainty_is_negligible(inner_sweep):
    _, result = inner_sweep
    relative = result.uncertainty[:, :, 0] / np.abs(result.frf.data[:, :, 0])
    assert np.all(np.isfinite(relative))
    assert np.all(relative >= 0)
    assert np.all(relative < 1e-3), relative


def test_simulated_time_is_settle_plus_integration_of_every_point(inner_sweep):
    """Presets settle max(5 cycles, 0.2 s) and integrate 10 cycles (at least 4 samples
    per block), one continuous run."""
    _, result = inner_sweep
    total = 0
    for f in np.geomspace(1, 200, 15):
        total += max(1, round(max(5 / f, 0.2) * FS_HZ)) + max(32, round(10 / f * FS_HZ))
    assert result.simulated_s == pytest.approx(total / FS_HZ, rel=1e-12)


def test_rate_source_matches_digital_frf(loop):
    """A rate table on the source: rate_x -> drive_y and rate_out_y of the full loop."""
    outputs = ["drive_y", "rate_out_y"]
    result = swept_sine(loop, "rate_x", outputs,
                        SweepSettings(2, 200, points=4, level_v=0.01, settle_min_s=0.2))
    model = digital_frf(loop, result.frf.frequency_hz)
    for output in outputs:
        e_db, e_deg = frf_errors(result.frf.path("rate_x", output),
                                 model.path("rate_x", output))
        assert np.all(np.abs(e_db) < MAX_DB), (output, e_db)
        assert np.all(np.abs(e_deg) < MAX_DEG), (output, e_deg)


def test_progress_reports_every_point(inner_loop):
    calls = []
    swept_sine(inner_loop, "excite_x", ["pos_x"], SweepSettings(10, 100, points=3),
               progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 3), (2, 3), (3, 3)]


# --------------------------------------------------------------------------------------
# Noise: the stated uncertainty covers the actual error
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("output", ["pos_x", "pos_y"])
def test_uncertainty_covers_the_error_at_the_stated_confidence(noisy_sweep, output):
    _, result, model = noisy_sweep
    row = result.frf.outputs.index(output)
    error = np.abs(result.frf.path("excite_x", output) - model.path("excite_x", output))
    bound = result.uncertainty[:, row, 0]
    assert error.size == 40
    assert np.all(np.isfinite(bound)) and np.all(bound > 0)
    covered = np.mean(error <= bound)
    assert covered >= 0.85, (covered, error / bound)
    # ... and is not absurdly conservative.
    assert np.median(error / bound) > 0.1, np.median(error / bound)


def test_noise_errors_are_clearly_nonzero(noisy_sweep, inner_sweep):
    """The noise test is not vacuous: the errors are orders above the noiseless ones."""
    _, result, model = noisy_sweep
    relative = np.abs(result.frf.path("excite_x", "pos_x") / model.path("excite_x", "pos_x")
                      - 1)
    assert np.median(relative) > 1e-4, np.median(relative)
    assert not result.saturated.any()
    assert not result.lost


def test_uncertainty_scales_with_students_t_of_the_confidence(inner_loop):
    """Same noise draw, two confidences: equal estimates, uncertainties in the ratio of
    the t quantiles for blocks - 1 degrees of freedom."""
    options = DigitalOptions(noise_v_per_rthz=NOISE_V_PER_RTHZ)
    runs = {}
    for confidence in (0.95, 0.99):
        settings = SweepSettings(5, 50, points=3, confidence=confidence)
        runs[confidence] = swept_sine(inner_loop, "excite_x", ["pos_x"], settings,
                                      options=options, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(runs[0.95].frf.data, runs[0.99].frf.data)
    expected = student_t.ppf(0.995, 7) / student_t.ppf(0.975, 7)
    np.testing.assert_allclose(runs[0.99].uncertainty / runs[0.95].uncertainty, expected,
                               rtol=1e-12)


def test_noise_without_a_generator_is_refused(inner_loop):
    with pytest.raises(ConfigurationError, match="Generator"):
        swept_sine(inner_loop, "excite_x", ["pos_x"], SweepSettings(10, 100, points=2),
                   options=DigitalOptions(noise_v_per_rthz=1e-6))


# --------------------------------------------------------------------------------------
# Saturation (seed §3.2: the excitation must stay below the DAC's limit)
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("f_hz", [30.0, 100.0])
def test_excitation_above_the_no_saturation_level_is_flagged(loop, inner_loop, f_hz):
    level = float(max_excitation_v(inner_loop, np.array([f_hz]))[0])
    assert 0.01 < level < MAX_SOURCE_V / 1.5
    single = SweepSettings(f_hz, 2 * f_hz, points=1, level_v=1.5 * level)
    _, high = run_preset(loop, "inner-verify", single)
    assert high.saturated.tolist() == [True]


@pytest.mark.parametrize("f_hz", [30.0, 100.0])
def test_excitation_below_the_no_saturation_level_is_not_flagged(loop, inner_loop, f_hz):
    level = float(max_excitation_v(inner_loop, np.array([f_hz]))[0])
    single = SweepSettings(f_hz, 2 * f_hz, points=1, level_v=0.5 * level)
    measured, low = run_preset(loop, "inner-verify", single)
    assert low.saturated.tolist() == [False]
    assert not low.lost
    # Unsaturated, the loop is linear: the large excitation measures the same FRF.
    model = digital_frf(measured, low.frf.frequency_hz)
    e_db, _ = frf_errors(low.frf.path("excite_x", "pos_x"), model.path("excite_x", "pos_x"))
    assert abs(e_db[0]) < MAX_DB


def test_sweep_below_the_no_saturation_level_flags_no_point(loop, inner_loop):
    f = np.geomspace(10, 100, 4)
    level = 0.5 * float(np.min(max_excitation_v(inner_loop, f)))
    _, result = run_preset(loop, "inner-verify", SweepSettings(10, 100, points=4,
                                                               level_v=level))
    assert not result.lost
    assert result.saturated.tolist() == [False] * 4


def test_sweep_above_the_no_saturation_level_is_flagged(loop, inner_loop):
    f = np.geomspace(10, 100, 4)
    level = 1.5 * float(np.max(max_excitation_v(inner_loop, f)))
    _, result = run_preset(loop, "inner-verify", SweepSettings(10, 100, points=4,
                                                               level_v=level))
    # The first point clips; if the rotor is then lost, the points after it are not
    # measured (NaN) rather than flagged.
    assert result.saturated[0]
    if result.lost:
        assert np.all(np.isnan(result.frf.data[1:]))
    else:
        assert result.saturated.all()


# --------------------------------------------------------------------------------------
# Auto-level and argument checks
# --------------------------------------------------------------------------------------

def test_auto_level_brings_the_reference_channel_to_its_target(inner_loop):
    settings = SweepSettings(1, 100, points=4, level_v=1e-3, auto_level=True,
                             auto_level_target_v=0.02, auto_level_tolerance_db=1.0)
    result = swept_sine(inner_loop, "excite_x", ["pos_x"], settings, reference="pos_x")
    assert not result.saturated.any()
    got = result.level_v * np.abs(result.frf.path("excite_x", "pos_x"))
    assert np.all(np.abs(20 * np.log10(got / 0.02)) <= 1.0), got
    assert np.all(result.level_v > 1.5e-2)


def test_auto_level_needs_a_reference_channel(inner_loop):
    settings = SweepSettings(1, 100, points=2, auto_level=True)
    with pytest.raises(ConfigurationError, match="reference"):
        swept_sine(inner_loop, "excite_x", ["pos_x"], settings)


@pytest.mark.parametrize(("source", "outputs", "fragment"), [
    ("excite_z", ["pos_x"], "source 'excite_z'"),
    ("excite_x", ["pos_z"], "output 'pos_z'"),
])
def test_unknown_signals_are_refused(inner_loop, source, outputs, fragment):
    with pytest.raises(ConfigurationError, match=fragment):
        swept_sine(inner_loop, source, outputs, SweepSettings(1, 10, points=2))


def test_sweep_to_nyquist_is_refused(inner_loop):
    with pytest.raises(ConfigurationError, match="Nyquist"):
        swept_sine(inner_loop, "excite_x", ["pos_x"],
                   SweepSettings(100, FS_HZ / 2, points=2))


def test_unknown_preset_is_refused(loop):
    with pytest.raises(ConfigurationError, match="test 'sweepy'.*inner-verify"):
        run_preset(loop, "sweepy")


# --------------------------------------------------------------------------------------
# SweepSettings
# --------------------------------------------------------------------------------------

BAD_SETTINGS = [
    ({"f_start_hz": 0.0}, "f_start_hz"),
    ({"f_start_hz": -1.0}, "f_start_hz"),
    ({"f_start_hz": math.nan}, "f_start_hz"),
    ({"f_stop_hz": math.inf}, "f_stop_hz"),
    ({"f_start_hz": 10.0, "f_stop_hz": 10.0}, "f_stop_hz"),
    ({"f_start_hz": 10.0, "f_stop_hz": 5.0}, "f_stop_hz"),
    ({"points": 0}, "points"),
    ({"points": 2.5}, "points"),
    ({"points": 100_001}, "points"),
    ({"points_per_decade": 0.0}, "points_per_decade"),
    ({"points_per_decade": -3.0}, "points_per_decade"),
    ({"spacing": "lin"}, "spacing"),
    ({"settle_cycles": 0.0}, "settle_cycles"),
    ({"integrate_cycles": math.nan}, "integrate_cycles"),
    ({"integrate_cycles": True}, "integrate_cycles"),
    ({"settle_min_s": -0.1}, "settle_min_s"),
    ({"integrate_min_s": math.inf}, "integrate_min_s"),
    ({"level_v": 0.0}, "level_v"),
    ({"level_v": 5.5}, "level_v"),
    ({"auto_level_target_v": -1.0}, "auto_level_target_v"),
    ({"auto_level_tolerance_db": 0.0}, "auto_level_tolerance_db"),
    ({"blocks": 1}, "blocks"),
    ({"blocks": 65}, "blocks"),
    ({"blocks": 8.0}, "blocks"),
    ({"confidence": 0.0}, "confidence"),
    ({"confidence": 1.0}, "confidence"),
    ({"confidence": math.nan}, "confidence"),
]


@pytest.mark.parametrize(("changes", "field"), BAD_SETTINGS,
                         ids=[f"{next(iter(c))}={next(iter(c.values()))!r}"
                              for c, _ in BAD_SETTINGS])
def test_bad_settings_name_the_field(changes, field):
    with pytest.raises(ConfigurationError) as info:
        SweepSettings(**changes)
    assert str(info.value).startswith(f"{field} = "), str(info.value)
    assert isinstance(info.value, ValueError)


def test_default_settings_are_valid_and_follow_the_seed():
    s = SweepSettings()
    assert s.level_v < 0.010          # seed §3.2: excitation below 10 mV
    assert (s.settle_cycles, s.integrate_cycles) == (5.0, 10.0)
    assert s.frequencies().size == 101


def test_log_frequencies():
    f = SweepSettings(1, 1000, points=4).frequencies()
    np.testing.assert_allclose(f, [1, 10, 100, 1000], rtol=1e-13)
    assert f[0] == 1 and f[-1] == 1000


def test_linear_frequencies():
    f = SweepSettings(10, 50, points=5, spacing="linear").frequencies()
    np.testing.assert_allclose(f, [10, 20, 30, 40, 50], rtol=1e-14)


def test_points_per_decade_overrides_points():
    f = SweepSettings(1, 1000, points=7, points_per_decade=10).frequencies()
    assert f.size == 31
    np.testing.assert_allclose(f, 10 ** (np.arange(31) / 10), rtol=1e-12)
    ratios = f[1:] / f[:-1]
    np.testing.assert_allclose(ratios, 10 ** 0.1, rtol=1e-12)


def test_points_per_decade_gives_at_least_the_two_ends():
    f = SweepSettings(10, 11, points_per_decade=1).frequencies()
    np.testing.assert_allclose(f, [10, 11], rtol=1e-14)


def test_one_point_is_the_start_frequency():
    np.testing.assert_array_equal(SweepSettings(3, 30, points=1).frequencies(), [3.0])


def test_loop_options_of_presets(loop):
    assert preset_loop(loop, PRESETS["outer-verify"]).options.configuration.value == "full"
    plain = preset_loop(loop, PRESETS["stiffness"], stiffness_comp=0)
    assert plain.options.configuration.value == "plain"
    half = preset_loop(loop, PRESETS["closed-loop"], stiffness_comp=0.5)
    assert (half.options.configuration.value, half.options.k) == ("stiffness", 0.5)
    paper = Loop.build(loop.plant, LoopOptions("full", "paper"), design=loop.design)
    assert preset_loop(paper, PRESETS["inner-verify"]).options.formulation.value == "paper"
