"""Rotor contact in simulations: SimulationResult.contact_at_s / contact, from the
recorded signals (radius |theta| >= gap, theta = pos / Ks of the true plant).

Expected contact times and thresholds come from the loop's steady state (the digital
FRF) and from a slow ramp the rotor follows (pos = phi_e at DC), not from the flags.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from digital_support import KS, table1, table1_design

from mesg.digital import digital_frf
from mesg.digital.inputs import Ramp, Sine
from mesg.digital.simulate import first_contact, simulate, simulate_batch
from mesg.io.run import format_run_summary, write_run
from mesg.loop import Loop, LoopOptions
from mesg.params import params_from_mapping

RADIUS_M = 1.0e-3
F_HZ, AMPLITUDE_V = 10.0, 0.1


def loop_with(gap_m: float | None, ks: float = KS) -> Loop:
    rotor = {} if gap_m is None else {"rotor": {"gap_m": gap_m, "radius_m": RADIUS_M}}
    plant = params_from_mapping({**rotor, "electronics": {"Ks": ks}})
    return Loop.build(plant, LoopOptions("inner"), nominal=table1(), design=table1_design())


@pytest.fixture(scope="module")
def steady_tilt_rad() -> float:
    """Steady tilt amplitude of a 0.1 V, 10 Hz excitation, larger axis."""
    frf = digital_frf(loop_with(None), np.array([F_HZ]))
    pos = max(abs(frf.path("excite_x", f"pos_{a}")[0]) for a in "xy")
    return AMPLITUDE_V * pos / KS


def run(loop: Loop, duration_s: float = 1.0):
    return simulate(loop, duration_s, {"excite_x": Sine(AMPLITUDE_V, F_HZ)})


def test_without_geometry_there_is_no_contact_check():
    result = run(loop_with(None))
    assert result.contact_at_s is None and not result.contact
    assert result.max_tilt_rad is None and result.contact_tilt_rad is None


def test_a_gap_just_below_the_steady_tilt_is_touched(steady_tilt_rad):
    gap = RADIUS_M * steady_tilt_rad * (1 - 1e-3)
    result = run(loop_with(gap))
    assert result.contact
    assert 0.0 < result.contact_at_s < 1.0
    assert result.max_tilt_rad == pytest.approx(gap / RADIUS_M, rel=1e-15)
    assert RADIUS_M * result.contact_tilt_rad >= gap
    # The flagged sample is the first where either axis reaches the gap.
    tilt = np.abs(np.column_stack([result.signals["pos_x"], result.signals["pos_y"]])) / KS
    touching = np.flatnonzero(np.any(RADIUS_M * tilt >= gap, axis=1))
    assert result.contact_at_s == pytest.approx(result.time_s[touching[0]], abs=1e-12)
    assert result.contact_tilt_rad == pytest.approx(tilt[touching[0]].max(), rel=1e-15)


def test_a_gap_just_above_the_steady_tilt_is_not_touched(steady_tilt_rad):
    # The start-up transient overshoots the steady tilt by about 1e-4 here.
    result = run(loop_with(RADIUS_M * steady_tilt_rad * (1 + 2e-3)))
    assert not result.contact and result.contact_at_s is None
    assert result.max_tilt_rad is not None


def test_contact_time_on_a_slow_ramp():
    """phi_e = s t: the rotor follows (pos = phi_e at DC), so the rim reaches the gap
    at t = gap Ks / (radius s), to within the DSP's delay of a sample or two."""
    slope, t_contact = 1.0, 0.5
    gap = RADIUS_M * slope * t_contact / KS
    result = simulate(loop_with(gap), 1.0, {"excite_x": Ramp(slope)})
    assert result.contact_at_s == pytest.approx(t_contact, abs=3 / 20_000)


def test_contact_uses_the_true_pick_off_gain(steady_tilt_rad):
    """theta = pos / Ks of the plant: the loop holds pos ~ phi_e, so a true Ks 10 %
    above the nominal tilts the rotor 10 % less for the same excitation."""
    gap = RADIUS_M * steady_tilt_rad / 1.05
    result = run(loop_with(gap, ks=1.1 * KS))
    pos = np.abs(np.column_stack([result.signals["pos_x"], result.signals["pos_y"]]))
    assert not result.contact
    # pos / (nominal Ks) would have crossed the gap
    assert np.any(RADIUS_M * pos / KS >= gap)
    assert run(loop_with(gap)).contact


def test_first_contact_of_nan_samples_is_none():
    loop = loop_with(RADIUS_M * 0.5e-5 / KS)  # touches at pos = 5 uV
    assert first_contact(loop, np.full((5, 2), np.nan)) is None
    pos = np.array([[0.0, np.nan], [0.0, 1e-5], [1e-2, np.nan]])
    index, tilt = first_contact(loop, pos)
    assert index == 1 and tilt == pytest.approx(1e-5 / KS, rel=1e-15)
    assert first_contact(loop_with(None), pos) is None


@pytest.mark.slow
def test_batch_flags_each_loop_like_single_runs(steady_tilt_rad):
    loops = [loop_with(RADIUS_M * steady_tilt_rad * (1 - 1e-3)), loop_with(None),
             loop_with(RADIUS_M * steady_tilt_rad * (1 + 2e-3))]
    batch = simulate_batch(loops, 0.5, {"excite_x": Sine(AMPLITUDE_V, F_HZ)})
    assert [r.contact for r in batch] == [True, False, False]
    single = simulate(loops[0], 0.5, {"excite_x": Sine(AMPLITUDE_V, F_HZ)})
    assert batch[0].contact_at_s == single.contact_at_s
    assert batch[0].contact_tilt_rad == single.contact_tilt_rad


def test_summary_names_the_contact(steady_tilt_rad):
    gap = RADIUS_M * steady_tilt_rad * (1 - 1e-3)
    result = run(loop_with(gap))
    text = format_run_summary(result, "excite_x", Sine(AMPLITUDE_V, F_HZ), AMPLITUDE_V)
    lines = [line for line in text.splitlines() if line.startswith("rotor contact")]
    assert len(lines) == 1, text
    match = re.fullmatch(r"rotor contact at t = (\S+) s: tilt (\S+) urad >= gap/radius "
                         r"(\S+) urad", lines[0])
    assert match, lines[0]
    t, tilt, limit = (float(g) for g in match.groups())
    assert t == pytest.approx(result.contact_at_s, rel=1e-5)
    assert tilt == pytest.approx(1e6 * result.contact_tilt_rad, rel=1e-5)
    assert limit == pytest.approx(1e6 * gap / RADIUS_M, rel=1e-5)
    assert tilt >= limit
    quiet = format_run_summary(run(loop_with(None)), "excite_x", Sine(AMPLITUDE_V, F_HZ),
                               AMPLITUDE_V)
    assert "contact" not in quiet


def test_run_files_keep_their_format(tmp_path, steady_tilt_rad):
    result = run(loop_with(RADIUS_M * steady_tilt_rad * (1 - 1e-3)), 0.05)
    untouched = run(loop_with(None), 0.05)
    for name, r in (("a", result), ("b", untouched)):
        write_run(r, str(tmp_path / f"{name}.csv"))
        write_run(r, str(tmp_path / f"{name}.npz"))
    assert (tmp_path / "a.csv").read_text().splitlines()[0] == \
        (tmp_path / "b.csv").read_text().splitlines()[0]
    with np.load(tmp_path / "a.npz") as a, np.load(tmp_path / "b.npz") as b:
        assert set(a.files) == set(b.files)
