"""The max-excitation analysis (mesg.digital.analyses.max_excitation): the DAC limit,
which of the two paths into the DAC sets it, the tilt it causes, and contact.

Independent routes: the continuous closed loop (closed_loop_frf) at low frequency,
where the 20 kHz DSP is nearly continuous; the digital drive output (drive = Ka ud,
an output of the Lur'e system the analysis does not read); time-domain runs at the
found amplitude; and arithmetic on seed Table 1 (c ~ Kc phi_e at 10 Hz).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from digital_support import DAC_LIMIT_V, KA, KN, KS, KV, table1_design, table1_loop

from mesg.digital import digital_frf
from mesg.digital.analyses import MaxExcitation, max_excitation, max_excitation_v
from mesg.digital.inputs import Sine, tone
from mesg.digital.simulate import simulate
from mesg.errors import ConfigurationError
from mesg.loop import Loop, closed_loop_frf
from mesg.params import params_from_mapping

KC = KN / (KS * KV * KA)  # 1.156 V/V, seed Table 1
F_HZ = np.array([1.0, 10.0, 100.0, 1000.0, 3000.0])


@pytest.fixture(scope="module")
def inner():
    return table1_loop("inner")


@pytest.fixture(scope="module")
def result(inner) -> MaxExcitation:
    return max_excitation(inner, F_HZ)


def with_geometry(loop: Loop, gap_m: float, radius_m: float = 1e-3) -> Loop:
    """``loop`` with a true rotor that has a gap and a radius (nothing else changes)."""
    plant = params_from_mapping({"rotor": {"gap_m": gap_m, "radius_m": radius_m}})
    return dataclasses.replace(loop, plant=plant)


def both_axes(frf, source: str, name: str) -> np.ndarray:
    return np.stack([frf.path(source, f"{name}_x"), frf.path(source, f"{name}_y")], axis=1)


# --------------------------------------------------------------------------------------
# The DAC limit and its two paths
# --------------------------------------------------------------------------------------

def test_max_excitation_v_is_the_dac_limited_amplitude(inner, result):
    np.testing.assert_array_equal(max_excitation_v(inner, F_HZ), result.dac_limited_v)
    np.testing.assert_array_equal(result.frequency_hz, F_HZ)
    assert result.stability.stable and result.stability.domain == "digital"


def test_table_1_at_10_hz_is_set_by_the_stiffness_path(result):
    """At 10 Hz the rotor follows the excitation (pos ~ phi_e) and the DAC command is
    c ~ Kc phi_e: the largest excitation is about dac_limit / Kc = 1.25 / 1.156 V."""
    i = 1
    assert result.dac_limited_v[i] == pytest.approx(DAC_LIMIT_V / KC, rel=2e-3)
    assert result.dac_limited_v[i] == pytest.approx(1.08, abs=5e-3)
    assert result.limiting_path[i] == "stiffness"
    assert result.stiffness_path_v[i] == pytest.approx(KC, rel=2e-3)
    assert result.controller_path_v[i] < 0.05 * result.stiffness_path_v[i]
    assert result.stiffness_share[i] > 0.99
    # tilt = |pos| / Ks with pos ~ phi_e: 1.08 V / 590 V/rad = 1.83 mrad
    assert result.tilt_at_limit_rad[i] == pytest.approx(DAC_LIMIT_V / KC / KS, rel=3e-3)


def test_well_above_the_crossover_the_controller_path_limits(result):
    i = list(F_HZ).index(3000.0)
    assert result.limiting_path[i] == "controller"
    assert result.stiffness_share[i] < 0.5
    assert result.controller_path_v[i] > 10 * result.stiffness_path_v[i]


@pytest.mark.parametrize("decoupler", ["seed", "damped"])
def test_scaling_the_controller_gain_does_not_move_the_10_hz_limit(decoupler):
    """The issue's observation: the 10 Hz limit is the stiffness term's, not Gc's."""
    base = table1_design()
    values = []
    for factor in (0.5, 1.0, 2.0):
        design = dataclasses.replace(base, controller=dataclasses.replace(
            base.controller, gain=factor * base.controller.gain))
        loop = dataclasses.replace(table1_loop("inner", inner=decoupler), design=design)
        got = max_excitation(loop, np.array([10.0]))
        assert got.stability.stable, factor
        assert got.limiting_path == ("stiffness",)
        values.append(got.dac_limited_v[0])
    assert max(values) / min(values) - 1 < 1e-3, values


def test_the_paths_match_the_continuous_loop_at_low_frequency(inner):
    """ud = drive / Ka and k Kc pos from the continuous closed loop at 1 Hz, where the
    DSP's delay (0.75 sample) is 0.014 degrees of phase."""
    f = np.array([1.0])
    got = max_excitation(inner, f)
    frf = closed_loop_frf(inner, f)
    ud = both_axes(frf, "excite_x", "drive") / KA
    stiffness = KC * both_axes(frf, "excite_x", "pos")
    command = ud + stiffness
    assert got.controller_path_v[0] == pytest.approx(np.max(np.abs(ud)), rel=1e-4)
    assert got.stiffness_path_v[0] == pytest.approx(np.max(np.abs(stiffness)), rel=1e-5)
    assert got.dac_limited_v[0] == pytest.approx(DAC_LIMIT_V / np.max(np.abs(command)),
                                                 rel=1e-5)
    assert got.tilt_at_limit_rad[0] == pytest.approx(
        got.dac_limited_v[0] * np.max(np.abs(both_axes(frf, "excite_x", "pos"))) / KS,
        rel=1e-5)


def test_the_controller_path_is_the_digital_drive_over_ka(inner, result):
    """ud is taken as dac - k Kc m; the DSP's drive output is Ka ud, read separately."""
    frf = digital_frf(inner, F_HZ)
    ud = both_axes(frf, "excite_x", "drive") / KA
    np.testing.assert_allclose(result.controller_path_v, np.max(np.abs(ud), axis=1),
                               rtol=1e-9)
    pos = both_axes(frf, "excite_x", "pos")
    np.testing.assert_allclose(result.stiffness_path_v, KC * np.max(np.abs(pos), axis=1),
                               rtol=1e-9)


def test_without_stiffness_compensation_only_the_controller_path_is_left():
    got = max_excitation(table1_loop("plain"), np.array([10.0]))
    assert got.stiffness_path_v[0] == 0.0
    assert got.stiffness_share[0] == 0.0
    assert got.limiting_path == ("controller",)
    assert got.controller_path_v[0] == pytest.approx(DAC_LIMIT_V / got.dac_limited_v[0],
                                                     rel=1e-12)


# --------------------------------------------------------------------------------------
# Time domain: at the found amplitude the DAC just reaches its limit
# --------------------------------------------------------------------------------------

def test_the_dac_just_reaches_its_limit_in_a_run(inner, result):
    amplitude = result.dac_limited_v[1]
    run = simulate(inner, 2.0, {"excite_x": Sine(amplitude, 10.0)})
    tail = run.time_s >= 1.0
    steady = max(abs(tone(run.time_s[tail], run.signals[f"dac_{a}"][tail], 10.0))
                 for a in "xy")
    assert steady == pytest.approx(DAC_LIMIT_V, rel=1e-6)
    tilt = max(abs(tone(run.time_s[tail], run.signals[f"pos_{a}"][tail], 10.0))
               for a in "xy") / KS
    assert tilt == pytest.approx(result.tilt_at_limit_rad[1], rel=1e-6)
    below = simulate(inner, 1.0, {"excite_x": Sine(0.98 * amplitude, 10.0)})
    above = simulate(inner, 1.0, {"excite_x": Sine(1.02 * amplitude, 10.0)})
    assert not below.any_saturated
    # 2 % above, the first peaks clip (and the clipped loop then loses the rotor).
    assert above.any_saturated


# --------------------------------------------------------------------------------------
# Contact: radius * |theta| >= gap
# --------------------------------------------------------------------------------------

def test_without_geometry_there_is_no_contact_limit(result):
    assert result.contact_limited_v is None
    assert result.limit == ("dac",) * F_HZ.size
    np.testing.assert_array_equal(result.amplitude_v, result.dac_limited_v)


def test_contact_limit_is_gap_over_radius_times_tilt_per_volt(inner, result):
    gap, radius = 1.0e-6, 1.0e-3  # contact at 1 mrad, below the DAC's 1.8 mrad at 10 Hz
    got = max_excitation(with_geometry(inner, gap, radius), F_HZ)
    frf = digital_frf(inner, F_HZ)
    tilt_per_v = np.max(np.abs(both_axes(frf, "excite_x", "pos")), axis=1) / KS
    expected = gap / (radius * tilt_per_v)
    np.testing.assert_allclose(got.contact_limited_v, expected, rtol=1e-9)
    np.testing.assert_allclose(got.amplitude_v, np.minimum(expected, got.dac_limited_v),
                               rtol=1e-12)
    # The DAC numbers do not depend on the geometry.
    np.testing.assert_array_equal(got.dac_limited_v, result.dac_limited_v)
    expected_limit = tuple("contact" if c < d else "dac"
                           for c, d in zip(expected, result.dac_limited_v, strict=True))
    assert got.limit == expected_limit
    assert got.limit[1] == "contact" and got.limit[-1] == "dac"


def test_a_wide_gap_leaves_the_dac_binding(inner):
    got = max_excitation(with_geometry(inner, 5e-6), F_HZ)  # contact at 5 mrad
    assert got.limit == ("dac",) * F_HZ.size
    assert np.all(got.contact_limited_v > got.dac_limited_v)
    np.testing.assert_array_equal(got.amplitude_v, got.dac_limited_v)


def test_the_contact_limited_excitation_touches_in_a_run(inner):
    """A run at the contact-limited amplitude reaches the gap in steady state: 1 %
    above it touches, 1 % below it does not."""
    loop = with_geometry(inner, 1.0e-6)
    amplitude = max_excitation(loop, np.array([10.0])).contact_limited_v[0]
    above = simulate(loop, 1.0, {"excite_x": Sine(1.01 * amplitude, 10.0)})
    below = simulate(loop, 1.0, {"excite_x": Sine(0.99 * amplitude, 10.0)})
    assert above.contact and not below.contact


@pytest.mark.parametrize("f_hz", [0.0, -1.0, 10000.0, 12000.0, float("nan")])
def test_frequencies_outside_the_band_are_refused(inner, f_hz):
    with pytest.raises(ConfigurationError, match="Nyquist"):
        max_excitation(inner, np.array([10.0, f_hz]))
