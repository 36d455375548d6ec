"""Rotor contact on the virtual bench: per-point flags of the swept-sine analyzer, the
turntable and the vibration table (radius |theta| >= gap, theta = pos / Ks).

Which points should touch is worked out from the loop's steady state (the digital
FRF) or from the linear scaling of one separate run, with the gap set well between
the points' tilts, so the flags cannot pass by accident.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesg.bench.analyzer import SweepSettings, swept_sine
from mesg.bench.procedures import turntable, vibration_table
from mesg.digital import digital_frf
from mesg.digital.inputs import Sine, SmoothStep
from mesg.digital.simulate import simulate
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params, params_from_mapping

KS, RADIUS_M = 590.0, 1.0e-3
JZ, RPM, KV = 1.43e-12, 1.2e4, 1.94e-9
SCALE_MV_PER_DPS = JZ * RPM * 2 * math.pi / 60 / KV * 1e3 * math.pi / 180


def geometry(max_tilt_rad: float | None):
    if max_tilt_rad is None:
        return load_params()
    return params_from_mapping({"rotor": {"gap_m": RADIUS_M * max_tilt_rad,
                                          "radius_m": RADIUS_M}})


def build(design, configuration: str, formulation: str = "rigid-body",
          max_tilt_rad: float | None = None) -> Loop:
    return Loop.build(geometry(max_tilt_rad), LoopOptions(configuration, formulation),
                      nominal=load_params(), design=design)


# --------------------------------------------------------------------------------------
# Swept sine
# --------------------------------------------------------------------------------------

SWEEP = SweepSettings(10.0, 1000.0, points=3, settle_min_s=0.2)  # 10, 100, 1000 Hz


def steady_tilt(loop: Loop, level_v: float) -> np.ndarray:
    frf = digital_frf(loop, SWEEP.frequencies())
    pos = np.maximum(np.abs(frf.path("excite_x", "pos_x")), np.abs(frf.path("excite_x", "pos_y")))
    return level_v * pos / KS


def test_sweep_flags_the_points_that_touch(design):
    tilt = steady_tilt(build(design, "inner"), SWEEP.level_v)
    # 1000 Hz tilts the rotor about 1.4x more than 10 and 100 Hz: put the gap between.
    assert tilt[2] > 1.3 * tilt[:2].max()
    max_tilt = math.sqrt(tilt[2] * tilt[:2].max())
    loop = build(design, "inner", max_tilt_rad=max_tilt)
    result = swept_sine(loop, "excite_x", ("pos_x", "pos_y"), SWEEP)
    np.testing.assert_array_equal(result.contact, tilt >= max_tilt)
    np.testing.assert_array_equal(result.contact, [False, False, True])
    assert result.contact.dtype == bool and result.contact.shape == result.saturated.shape
    assert not result.saturated.any() and not result.lost
    # Contact is flagged, the measurement is kept (as for saturation).
    assert np.all(np.isfinite(result.frf.data))


def test_sweep_without_geometry_never_touches(design):
    result = swept_sine(build(design, "inner"), "excite_x", ("pos_x",), SWEEP)
    assert result.contact.shape == (3,) and not result.contact.any()


def test_a_larger_excitation_touches_everywhere(design):
    """50 mV tilts the rotor about 85 urad at every point: a contact tilt of half the
    smallest steady tilt is reached at all three."""
    settings = SweepSettings(10.0, 1000.0, points=3, settle_min_s=0.2, level_v=0.05)
    max_tilt = 0.5 * steady_tilt(build(design, "inner"), settings.level_v).min()
    result = swept_sine(build(design, "inner", max_tilt_rad=max_tilt), "excite_x",
                        ("pos_x",), settings)
    assert result.contact.all() and not result.saturated.any()


# --------------------------------------------------------------------------------------
# Turntable
# --------------------------------------------------------------------------------------

RATES_DPS = np.array([-60.0, -20.0, 20.0, 40.0, 60.0, 120.0])


@pytest.fixture(scope="module")
def tilt_per_dps(design):
    """Largest tilt of a 1 deg/s turntable run (it peaks during the rise)."""
    run = simulate(build(design, "full"), 0.8, {"rate_x": SmoothStep(math.radians(1.0), 0.5)})
    pos = np.abs(np.column_stack([run.signals["pos_x"], run.signals["pos_y"]]))
    return float(pos.max()) / KS


def test_turntable_flags_and_leaves_out_the_rates_that_touch(design, tilt_per_dps):
    max_tilt = 50.0 * tilt_per_dps  # between 40 and 60 deg/s
    result = turntable(build(design, "full", max_tilt_rad=max_tilt), RATES_DPS)
    np.testing.assert_array_equal(result.contact, np.abs(RATES_DPS) * tilt_per_dps >= max_tilt)
    np.testing.assert_array_equal(result.contact, [True, False, False, False, True, True])
    assert not result.saturated.any()
    # The fit uses the three rates that did not touch, and still finds H / Kv.
    assert result.scale_factor_mv_per_dps == pytest.approx(SCALE_MV_PER_DPS, rel=1e-5)


def test_turntable_without_geometry_never_touches(design):
    result = turntable(build(design, "full"), np.array([-20.0, 20.0, 60.0]))
    assert result.contact.shape == (3,) and not result.contact.any()


# --------------------------------------------------------------------------------------
# Vibration table
# --------------------------------------------------------------------------------------

VIB_F = np.array([1.0, 100.0])
VIB_DPS = 10.0


def test_vibration_table_flags_contact_and_hides_the_point(design):
    loop = build(design, "full", "paper")
    tilts = []
    for f_hz in VIB_F:  # the misaligned run's largest tilt, separately
        run = simulate(loop, 0.3 + 10 / f_hz, {"rate_x": Sine(math.radians(VIB_DPS), f_hz),
                                                "rate_y": Sine(1e-4 * math.radians(VIB_DPS),
                                                               f_hz)})
        tilts.append(np.abs(np.column_stack([run.signals["pos_x"],
                                             run.signals["pos_y"]])).max() / KS)
    assert tilts[1] > 10 * tilts[0]
    max_tilt = math.sqrt(tilts[0] * tilts[1])
    free = vibration_table(loop, VIB_F, VIB_DPS)
    touched = vibration_table(build(design, "full", "paper", max_tilt_rad=max_tilt), VIB_F,
                              VIB_DPS)
    np.testing.assert_array_equal(free.contact, [False, False])
    np.testing.assert_array_equal(touched.contact, [False, True])
    # The coupling is measured all the same, but a touching rotor shows nothing.
    np.testing.assert_allclose(touched.loop_coupling_db, free.loop_coupling_db, atol=1e-9)
    assert free.visible[1] and not touched.visible[1]
    assert touched.visible[0] == free.visible[0]
