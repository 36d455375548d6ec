"""Issue 9, "clean errors from the Python API": the public entry points check their
arguments' types (:class:`~mesg.errors.ArgumentTypeError`, a ``TypeError``) and values
(:class:`~mesg.errors.ConfigurationError`, a ``ValueError``), with exact messages, and
refuse a non-finite result (:class:`~mesg.errors.NonFiniteResultError`) instead of
returning it."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mesg
from mesg.bench.analyzer import SweepSettings, swept_sine
from mesg.bench.procedures import turntable, vibration_table
from mesg.digital import digital_frf
from mesg.digital.inputs import (
    Chirp,
    Constant,
    MultiSine,
    Sampled,
    Sine,
    SmoothStep,
    Step,
    check_stimuli,
    make_waveform,
)
from mesg.errors import (
    ArgumentTypeError,
    ConfigurationError,
    MesgError,
    NonFiniteResultError,
)
from mesg.finite import require_finite, require_finite_document


@pytest.fixture(scope="module")
def loop():
    return mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full", "rigid-body"))


def test_error_classes_subclass_the_builtins():
    assert issubclass(ArgumentTypeError, MesgError) and issubclass(ArgumentTypeError, TypeError)
    assert issubclass(NonFiniteResultError, MesgError)
    assert issubclass(NonFiniteResultError, ArithmeticError)


def test_closed_loop_frf_of_none():
    with pytest.raises(ArgumentTypeError, match=r"^closed_loop_frf: loop = None: expected a "
                       r"mesg\.Loop \(mesg\.Loop\.build\(params, options\)\)$"):
        mesg.closed_loop_frf(None, [1.0])


def test_digital_frf_of_none_and_bad_options(loop):
    with pytest.raises(ArgumentTypeError, match=r"^digital_frf: loop = None: expected"):
        digital_frf(None, [1.0])
    with pytest.raises(ArgumentTypeError, match=r"^digital_frf: options = 'tustin': expected "
                       r"a mesg\.digital\.DigitalOptions or None$"):
        digital_frf(loop, [1.0], "tustin")


@pytest.mark.parametrize("frequencies", [[1 + 1j], np.array([1.0 + 0j, 2.0])])
def test_complex_frequencies_are_a_type_error(loop, frequencies):
    for function in (mesg.closed_loop_frf, digital_frf):
        with pytest.raises(ArgumentTypeError, match="complex values; expected real numbers"):
            function(loop, frequencies)


@pytest.mark.parametrize("frequencies, fragment", [
    ([-1.0], r"frequency\[0\] = -1\.0: frequencies must be finite and > 0 Hz"),
    ([math.nan], r"frequency\[0\] = nan"), ([0.0], r"frequency\[0\] = 0\.0")])
def test_negative_zero_nan_frequencies_are_value_errors(loop, frequencies, fragment):
    with pytest.raises(ConfigurationError, match=fragment):
        mesg.closed_loop_frf(loop, frequencies)


def test_frf_at_1e300_hz_is_refused_not_nan(loop):
    with pytest.raises(NonFiniteResultError, match=r"^closed_loop_frf, rate_x -> pos_x, at "
                       r"1e\+300 Hz is nan"):
        mesg.closed_loop_frf(loop, [1.0, 1e300])


def test_frf_at_1e_308_hz_is_refused_not_a_zero_division(loop):
    with pytest.raises(NonFiniteResultError, match="1e-308 Hz is nan"):
        mesg.closed_loop_frf(loop, [1e-308])


def test_frf_at_1e308_hz_is_refused_before_overflow(loop):
    with pytest.raises(ConfigurationError, match=r"^frequency 1e\+308 Hz: s = j 2 pi f "
                       "overflows float64"):
        mesg.closed_loop_frf(loop, [1e308])


def test_finite_frf_is_returned(loop):
    response = mesg.closed_loop_frf(loop, [1.0, 10.0])
    assert np.isfinite(response.data).all()


@pytest.mark.parametrize("build, error, message", [
    (lambda: Sine(math.nan, 10), ConfigurationError,
     r"^Sine: amplitude = nan: expected a finite number$"),
    (lambda: Sine(1.0, -10), ConfigurationError,
     r"^Sine: frequency_hz = -10\.0 Hz: expected a value > 0$"),
    (lambda: Sine(1.0, 1 + 2j), ArgumentTypeError,
     r"^Sine: frequency_hz = \(1\+2j\): expected a real number$"),
    (lambda: Sine("1", 10), ArgumentTypeError, r"^Sine: amplitude = '1': expected a real"),
    (lambda: Chirp(1.0, 10, 10, 1.0), ConfigurationError,
     r"^Chirp: f0_hz = f1_hz = 10\.0 Hz: a chirp sweeps between two different frequencies"),
    (lambda: Chirp(1.0, 10, 20, 0.0), ConfigurationError,
     r"^Chirp: duration_s = 0\.0 s: expected a value > 0$"),
    (lambda: Constant(None), ArgumentTypeError, r"^Constant: amplitude = None"),
    (lambda: Step(1.0, math.inf), ConfigurationError, r"^Step: start_s = inf"),
    (lambda: SmoothStep(1.0, 0.0), ConfigurationError, r"^SmoothStep: rise_s = 0\.0 s"),
    (lambda: MultiSine((1.0,), (10.0, 20.0)), ConfigurationError,
     r"^MultiSine: 1 amplitudes, 2 frequencies"),
    (lambda: MultiSine((1.0,), (math.nan,)), ConfigurationError,
     r"^MultiSine: frequencies_hz\[0\] = nan"),
    (lambda: MultiSine((1.0, 1.0), (10.0, 10.0)), ConfigurationError,
     r"^MultiSine: frequencies_hz\[1\] = 10\.0 is given twice: expected distinct tones$"),
    (lambda: Sampled(np.array([0.0, 0.0]), np.array([1.0, 2.0])), ConfigurationError,
     r"time_s\[1\] = 0\.0 does not exceed"),
])
def test_waveforms_check_their_fields(build, error, message):
    with pytest.raises(error, match=message):
        build()


def test_make_waveform_chirp_to_itself():
    with pytest.raises(ConfigurationError, match="f0_hz = f1_hz"):
        make_waveform("chirp", amplitude=1.0, frequency_hz=(10.0, 10.0))


def test_check_stimuli():
    with pytest.raises(ArgumentTypeError, match=r"^simulate: stimuli\['rate_x'\] = 5: "
                       "expected a waveform"):
        check_stimuli({"rate_x": 5}, 20_000.0)
    with pytest.raises(ConfigurationError, match=r"^simulate: stimuli\['rate_x'\]: 15000 Hz: "
                       "must lie below the Nyquist frequency 10000 Hz"):
        check_stimuli({"rate_x": Sine(1.0, 15_000.0)}, 20_000.0)
    with pytest.raises(ArgumentTypeError, match="expected a mapping"):
        check_stimuli([Sine(1.0, 1.0)], 20_000.0)
    check_stimuli({"rate_x": Sine(1.0, 10.0)}, 20_000.0)


def test_simulate_with_a_number_for_a_waveform(loop):
    from mesg.digital.simulate import simulate

    with pytest.raises(ArgumentTypeError, match="expected a waveform"):
        simulate(loop, 0.01, {"rate_x": 5})


def test_simulate_sine_above_nyquist_and_nan_tilt(loop):
    from mesg.digital.simulate import simulate

    with pytest.raises(ConfigurationError):
        simulate(loop, 0.01, {"rate_x": Sine(1.0, 15_000.0)})
    with pytest.raises(ConfigurationError):
        simulate(loop, 0.01, {}, initial_tilt_rad=(math.nan, 0.0))


def test_bench_entry_points(loop):
    with pytest.raises(ArgumentTypeError, match=r"^turntable: loop = None"):
        turntable(None, [1, 2, 3])
    with pytest.raises(ConfigurationError, match=r"^turntable: rates_dps = \[0\.0, 0\.0, 0\.0\]"):
        turntable(loop, [0, 0, 0])
    with pytest.raises(ArgumentTypeError, match="turntable: rates_dps: complex"):
        turntable(loop, [1j, 2, 3])
    with pytest.raises(ConfigurationError, match=r"^vibration_table: misalignment_db = 1e\+308"):
        vibration_table(loop, [10.0], 10.0, misalignment_db=1e308)
    with pytest.raises(ConfigurationError, match=r"^vibration_table: frequency_hz\[0\] = nan"):
        vibration_table(loop, [math.nan], 10.0)
    with pytest.raises(ArgumentTypeError, match=r"^swept_sine: settings = 3"):
        swept_sine(loop, "excite_x", ("pos_x",), 3)
    with pytest.raises(ArgumentTypeError, match=r"^swept_sine: outputs = 'pos_x'"):
        swept_sine(loop, "excite_x", "pos_x")
    with pytest.raises(ConfigurationError, match="level_v = 1e-20"):
        SweepSettings(level_v=1e-20)


def test_require_finite_names_the_place():
    with pytest.raises(NonFiniteResultError, match=r"^x at 3 Hz is inf \(1 of 2 values\)"):
        require_finite("x", np.array([1.0, np.inf]), where=[1.0, 3.0], unit="Hz")
    with pytest.raises(NonFiniteResultError, match=r"^doc: a\.b\[1\] is nan"):
        require_finite_document("doc", {"a": {"b": [1.0, math.nan]}, "c": None})
    assert require_finite_document("doc", {"c": None, "d": [1, 2.0]}) == {"c": None,
                                                                          "d": [1, 2.0]}
