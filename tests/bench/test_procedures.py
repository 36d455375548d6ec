"""The seed's bench procedures (mesg.bench.procedures): the swept-sine presets, the
suspension stiffness from a stiffness sweep, the turntable and the vibration table.

Expected values come from independent arithmetic on seed Table 1 (scale factor H/Kv,
range Ka dac_limit Kv/H, DESIGN §1) or from other parts of mesg built differently (the
continuous controller for the stiffness, the z-domain FRF for the presets).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import (
    run_preset,
    suspension_stiffness_from_sweep,
    turntable,
    vibration_table,
)
from mesg.digital import digital_frf
from mesg.errors import ConfigurationError
from mesg.loop import Loop, LoopOptions
from mesg.reproduction import suspension_stiffness
from mesg.response import frf_errors

# Seed Table 1, for arithmetic independent of mesg.params.
JZ, RPM, KV, KA, DAC_LIMIT_V = 1.43e-12, 1.2e4, 1.94e-9, 2.54, 1.25
H = JZ * RPM * 2 * math.pi / 60
SCALE_MV_PER_DPS = H / KV * 1e3 * math.pi / 180
RANGE_DPS = math.degrees(KA * DAC_LIMIT_V * KV / H)


@pytest.fixture(scope="module")
def params(table1):
    return table1


@pytest.fixture(scope="module")
def loop(params):
    return Loop.build(params)


@pytest.fixture(scope="module")
def paper_full(loop):
    """The full loop on the paper formulation: its continuous coupling is at the
    numerical floor, the DSP's about -84 dB at 1 Hz."""
    return Loop.build(loop.plant, LoopOptions("full", "paper"), design=loop.design)


# --------------------------------------------------------------------------------------
# Swept-sine presets
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("name", "configuration"), [("outer-verify", "full"),
                                                     ("closed-loop", "stiffness")])
def test_presets_measure_the_digital_frf(loop, name, configuration):
    measured, result = run_preset(loop, name, SweepSettings(1, 200, points=4))
    assert measured.options.configuration.value == configuration
    model = digital_frf(measured, result.frf.frequency_hz)
    for output in result.frf.outputs:
        e_db, e_deg = frf_errors(result.frf.path("excite_x", output),
                                 model.path("excite_x", output))
        assert np.all(np.abs(e_db) < 0.05), (output, e_db)
        assert np.all(np.abs(e_deg) < 0.5), (output, e_deg)


def test_presets_keep_a_minimum_settle_time(loop):
    """At 200 Hz five cycles are 25 ms; the presets settle at least 0.2 s."""
    _, result = run_preset(loop, "closed-loop", SweepSettings(199, 200, points=1))
    assert result.simulated_s == pytest.approx(0.2 + 10 / 199, abs=1e-4)


# --------------------------------------------------------------------------------------
# Suspension stiffness (seed Fig. 11)
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def stiffness_sweeps(loop):
    sweeps = {}
    for k in (0.0, 0.5, 1.0):
        sweeps[k] = run_preset(loop, "stiffness", SweepSettings(10, 100, points=6),
                               stiffness_comp=k)
    return sweeps


@pytest.mark.parametrize("k", [0.0, 0.5, 1.0])
def test_stiffness_from_sweep_matches_the_continuous_formula(loop, params, stiffness_sweeps,
                                                             k):
    measured, result = stiffness_sweeps[k]
    assert measured.options.k == k
    f = result.frf.frequency_hz
    np.testing.assert_allclose(f, np.geomspace(10, 100, 6), rtol=1e-14)
    got = suspension_stiffness_from_sweep(measured, result)
    expected = suspension_stiffness(loop.design, params, k, f)
    assert got.shape == expected.shape == (6,)
    np.testing.assert_allclose(got, expected, rtol=5e-3)


def test_stiffness_depends_on_the_compensation_ratio(stiffness_sweeps, params):
    """Less compensation leaves part of the negative spring Kn: the stiffness drops."""
    s = {k: suspension_stiffness_from_sweep(*stiffness_sweeps[k]) for k in (0.0, 0.5, 1.0)}
    assert np.all(s[0.0] < s[0.5]) and np.all(s[0.5] < s[1.0])
    assert stiffness_sweeps[0.0][0].options.configuration.value == "plain"
    kn = params.electronics.Kn[0]
    assert np.all(s[1.0] - s[0.0] > 0.5 * kn)


# --------------------------------------------------------------------------------------
# Turntable (DESIGN §1 scale factor and range)
# --------------------------------------------------------------------------------------

RATES_DPS = np.array([-250.0, -180.0, -120.0, -60.0, -20.0, 20.0, 60.0, 120.0, 180.0, 200.0])


@pytest.fixture(scope="module")
def table(loop):
    return turntable(loop, RATES_DPS)


def test_turntable_recovers_the_scale_factor(table):
    assert table.scale_factor_mv_per_dps == pytest.approx(SCALE_MV_PER_DPS, rel=1e-5)


def test_turntable_recovers_the_range(table):
    assert table.range_dps == pytest.approx(RANGE_DPS, rel=5e-3)


def test_rates_beyond_the_range_are_saturated(table):
    np.testing.assert_array_equal(table.saturated, np.abs(RATES_DPS) > RANGE_DPS)
    assert table.saturated.sum() == 2


def test_turntable_outputs_are_linear_within_the_range(table):
    ok = ~table.saturated
    np.testing.assert_allclose(table.outputs_v[ok],
                               1e-3 * SCALE_MV_PER_DPS * RATES_DPS[ok], rtol=1e-5)
    assert table.nonlinearity_pct_fs < 1e-3
    assert abs(table.asymmetry_pct) < 1e-3


@pytest.mark.parametrize("rates", [[10.0, 20.0], [10.0, math.nan, 30.0],
                                   [190.0, 250.0, 300.0, -300.0]])
def test_turntable_refuses_too_few_usable_rates(loop, rates):
    with pytest.raises(ConfigurationError, match="turntable"):
        turntable(loop, np.array(rates))


# --------------------------------------------------------------------------------------
# Vibration table: the installation misalignment hides the decoupling below ~-80 dB
# --------------------------------------------------------------------------------------

VIB_F = np.array([1.0, 100.0])


@pytest.fixture(scope="module")
def vibration(paper_full):
    return {mis: vibration_table(paper_full, VIB_F, 10.0, misalignment_db=mis)
            for mis in (-80.0, -200.0)}


def test_own_coupling_is_below_the_floor_at_1hz_and_far_above_at_100hz(vibration,
                                                                       paper_full):
    own = vibration[-80.0].loop_coupling_db
    assert own[0] < -82.0
    assert own[1] > -60.0
    # The table's "own" is the digital loop's coupling (z-domain FRF).
    model = digital_frf(paper_full, VIB_F)
    expected = 20 * np.log10(np.abs(model.path("rate_x", "rate_out_x")
                                    / model.path("rate_x", "rate_out_y")))
    np.testing.assert_allclose(own, expected, atol=0.1)


def test_misalignment_floor_hides_the_loop_at_1hz(vibration):
    result = vibration[-80.0]
    assert result.misalignment_db == -80.0
    assert abs(result.coupling_db[0] + 80.0) < 3.0, result.coupling_db
    assert not result.visible[0]


def test_large_coupling_is_visible_through_the_misalignment(vibration):
    result = vibration[-80.0]
    assert result.coupling_db[1] == pytest.approx(result.loop_coupling_db[1], abs=0.3)
    assert result.visible[1]
    assert not result.saturated.any()
    assert result.saturated.shape == VIB_F.shape


def test_negligible_misalignment_measures_the_loop_alone(vibration):
    result = vibration[-200.0]
    np.testing.assert_allclose(result.coupling_db, result.loop_coupling_db, atol=0.1)
    assert result.visible.all()


def test_no_misalignment_gives_one_saturation_flag_per_frequency(paper_full):
    try:
        result = vibration_table(paper_full, VIB_F, 10.0, misalignment_db=-math.inf)
    except ConfigurationError:
        return
    assert result.saturated.shape == VIB_F.shape


def test_vibration_table_refuses_a_bad_amplitude(paper_full):
    with pytest.raises(ConfigurationError, match="amplitude"):
        vibration_table(paper_full, VIB_F, 0.0)
