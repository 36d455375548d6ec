"""What the parameter fuzz (test_fuzz.py) found: each valid-looking input that reached
an internal error (or a silent inf/NaN) now either works or is refused with a
one-line MesgError naming the key, the value and what is allowed."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mesg.blocks.controller import design_controller
from mesg.errors import (
    ConfigurationError,
    DesignError,
    MeasuredDataError,
    MesgWarning,
    ParameterError,
)
from mesg.params import params_from_mapping
from mesg.response import check_frequency_axis, first_bad_frequency, frequency_axis_problem


def _design(controller: dict):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)  # phase-margin shortfalls are fine here
        return design_controller(params_from_mapping({"controller": controller}))


def test_lead_near_the_reference_no_longer_breaks_the_root_finder():
    # Was scipy's "f(a) and f(b) must have different signs" (exit 70): the nested root
    # finder tried crossovers where the specification cannot be met.
    design = _design({"stiffness_increase_pct": 500.0})
    assert design.stiffness_increase_pct == pytest.approx(500.0, rel=1e-9)
    assert 100.0 < design.crossover_hz < 1e4


@pytest.mark.parametrize(("spec", "fragments"), [
    ({"stiffness_increase_pct": 1000.0}, ["stiffness_increase_pct = 1000", "at most 8",
                                          "stiffness_ref_hz = 31.62"]),
    # found by the fuzz: the same scipy error, the 30.3 % spec at ten times the frequency
    ({"stiffness_ref_hz": 316.227766}, ["stiffness_increase_pct = 30.3", "at most 2",
                                        "stiffness_ref_hz = 316.2"]),
])
def test_unreachable_stiffness_increase_names_the_most_it_can_reach(spec, fragments):
    with pytest.raises(DesignError) as info:
        _design(spec)
    message = str(info.value)
    assert "\n" not in message
    for fragment in ("cannot reach it", "lead_ratio = 15", *fragments):
        assert fragment in message, message
    most = float(message.split("at most ")[1].split(" %")[0])
    assert _design({**spec, "stiffness_increase_pct": 0.95 * most}).stiffness_increase_pct \
        == pytest.approx(0.95 * most)
    with pytest.raises(DesignError, match="cannot reach it"):
        _design({**spec, "stiffness_increase_pct": most})


def test_the_default_design_is_unchanged():
    design = _design({})
    assert design.stiffness_increase_pct == pytest.approx(30.3, rel=1e-12)
    assert design.crossover_hz == pytest.approx(1401.7265, rel=1e-6)


@pytest.mark.parametrize(("mapping", "fragments"), [
    # NaN inside the crossover search (scipy: "The function value at x=nan is NaN")
    ({"controller": {"stiffness_ref_hz": 1e300}}, ["stiffness_ref_hz = 1e+300", "1e+30"]),
    ({"controller": {"stiffness_ref_hz": 1e29}},
     ["stiffness_ref_hz = 1e+29", "Nyquist frequency", "10000 Hz"]),
    ({"controller": {"lag_zero_hz": 2e4}}, ["lag_zero_hz = 20000", "Nyquist"]),
    ({"electronics": {"sample_rate_hz": 50.0}}, ["base [controller] stiffness_ref_hz",
                                                 "sample_rate_hz / 2 = 25 Hz"]),
    # sign error of the root finder / lead poles at 1e150 x the crossover
    ({"controller": {"lead_ratio": 1e300}}, ["lead_ratio = 1e+300", "> 1 and <= 10000"]),
    ({"controller": {"lag_ratio": 1e300}}, ["lag_ratio = 1e+300", "<= 1e+06"]),
    # NaN in the DSP model's matrix balancing (scipy "array must not contain infs")
    ({"rotor": {"Jz": 2.42e16}}, ["nutation", "1000 x sample_rate_hz", "[rotor] H"]),
    ({"rotor": {"H": 1.0}}, ["nutation", "Hz; expected at most"]),
    # an invalid cast in scipy's matrix_balance (denormal delay, derived H)
    ({"electronics": {"compute_delay_samples": 1e-300}},
     ["compute_delay_samples = 1e-300", "0 or from 1e-06 to 16"]),
    ({"rotor": {"spin_rpm": 1e-30}}, ["H = Jz x spin_rpm", "derived", "from 1e-30"]),
    # the magnitude window of every dimensional key
    ({"rotor": {"Je": 1e-31}}, ["Je = 1e-31", "from 1e-30 to 1e+30 (kg m^2)"]),
    ({"electronics": {"Kv": [1.94e-9, 1e31]}}, ["Kv[1] = 1e+31", "from 1e-30 to 1e+30"]),
    ({"rotor": {"C": 1e-300}}, ["C = 1e-300", ">= 0: 0 or from 1e-30 to 1e+30"]),
    ({"controller": {"min_phase_margin_deg": 200.0}}, ["min_phase_margin_deg = 200",
                                                       "<= 180"]),
    ({"controller": {"min_gain_margin_db": 1e300}}, ["min_gain_margin_db", "<= 100"]),
])
def test_refused_with_the_key_and_the_allowed_range(mapping, fragments):
    with pytest.raises(ParameterError) as info:
        params_from_mapping(mapping)
    message = str(info.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message


def test_zero_stays_legal_where_it_was():
    params = params_from_mapping({"rotor": {"C": 0.0}, "electronics": {
        "compute_delay_samples": 0.0}})
    assert params.rotor.C == (0.0, 0.0) and params.rotor.lam == (0.0, 0.0)


# ----------------------------------------------------------------------------------
# The one frequency-axis rule (mesg.response)
# ----------------------------------------------------------------------------------

@pytest.mark.parametrize(("f", "index", "fragment"), [
    ([1.0, 2.0, 3.0], None, None),
    ([0.0, 1.0], 0, "f[0] = 0.0: frequencies must be finite and > 0 Hz"),
    ([1.0, np.nan], 1, "f[1] = nan"),
    ([1.0, 2.0, 2.0], 2, "f[2] = 2.0 does not exceed f[1] = 2.0"),
    ([3.0, 2.0, -1.0], 1, "f[1] = 2.0 does not exceed f[0] = 3.0"),
])
def test_frequency_axis_problem(f, index, fragment):
    assert first_bad_frequency(np.array(f)) == index
    problem = frequency_axis_problem(f, "f")
    assert problem is None if fragment is None else fragment in problem


def test_frequency_axis_shape_and_error_class():
    assert "non-empty 1-D" in frequency_axis_problem([], "f")
    assert "non-empty 1-D" in frequency_axis_problem([[1.0, 2.0]], "f")
    with pytest.raises(ConfigurationError, match=r"frequency_hz\[0\] = -1.0"):
        check_frequency_axis([-1.0])
    with pytest.raises(MeasuredDataError, match="strictly increase"):
        check_frequency_axis([2.0, 1.0], error=MeasuredDataError)
    f = check_frequency_axis([1, 2])
    assert f.dtype == np.float64 and f.flags.c_contiguous
