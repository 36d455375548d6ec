"""Time-domain runs of the digital loop against its z-domain FRF and the seed's numbers:
sine steady states, the DC scale factor, DAC saturation and the measuring range, and
batch runs equal to one-at-a-time runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from digital_support import (
    DAC_LIMIT_V,
    KA,
    KV,
    OUTPUTS,
    RANGE_RAD_S,
    SCALE_V_PER_RAD_S,
    H,
    table1,
    table1_design,
    table1_loop,
)

from mesg.digital import DigitalOptions, digital_frf
from mesg.digital.analyses import measuring_range_dps
from mesg.digital.inputs import Constant, Ramp, Sine, tone
from mesg.digital.simulate import simulate, simulate_batch, simulate_runs
from mesg.loop import Loop, LoopOptions
from mesg.params import derived, params_from_mapping

F_HZ = (3.0, 30.0, 300.0)
# The slowest closed-loop pole (the lag, ~2 Hz, 12.7 /s) decays by e^-12.7 ~ 3e-6 per
# second: in a 2 s record the fitted second half starts after ~1e-5 of it is left, and
# the fit over whole periods rejects most of the rest.
DURATION_S = 2.0


@pytest.fixture(scope="module")
def loops():
    return {(c, f): table1_loop(c, f) for c in ("stiffness", "inner", "full")
            for f in ("rigid-body", "paper")}


@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
@pytest.mark.parametrize("configuration", ["stiffness", "full"])
@pytest.mark.parametrize("input_name, amplitude", [
    pytest.param("rate_x", math.radians(1.0), id="rate_x-1dps"),
    pytest.param("excite_x", 5e-3, id="excite_x-5mV")])
def test_sine_steady_state_matches_digital_frf(loops, configuration, formulation, input_name,
                                               amplitude):
    loop = loops[configuration, formulation]
    frf = digital_frf(loop, np.array(F_HZ))
    for index, f in enumerate(F_HZ):
        run = simulate(loop, DURATION_S, {input_name: Sine(amplitude, f)})
        assert not run.any_saturated and run.lost_at_s is None
        for out in OUTPUTS:
            measured = tone(run.time_s, run.signals[out], f) / amplitude
            expected = frf.path(input_name, out)[index]
            assert abs(measured - expected) <= 1e-6 * abs(expected), (f, out, measured,
                                                                      expected)


def test_sine_on_the_y_axis_mirrors_the_x_axis(loops):
    """Isotropic set: rate_y -> drive_x is minus rate_x -> drive_y (the complex form)."""
    loop = loops["full", "rigid-body"]
    amplitude, f = math.radians(2.0), 30.0
    h = {}
    for inp, out in (("rate_x", "drive_y"), ("rate_y", "drive_x")):
        run = simulate(loop, DURATION_S, {inp: Sine(amplitude, f)})
        h[inp] = tone(run.time_s, run.signals[out], f) / amplitude
    assert abs(h["rate_y"] + h["rate_x"]) < 1e-9 * abs(h["rate_x"])


@pytest.mark.parametrize("configuration", ["inner", "full"])
def test_dc_scale_factor_from_a_constant_rate(loops, configuration):
    """A constant rate about x: in the rigid-body loop with D (whose integrator drives
    the error to zero), the drive voltage settles at exactly H/Kv per rad/s (seed §2.1:
    16.05 mV/(deg/s); Table 1 gives 16.17)."""
    loop = loops[configuration, "rigid-body"]
    rate = math.radians(10.0)
    run = simulate(loop, 2.0, {"rate_x": Constant(rate), "rate_y": Constant(-0.5 * rate)})
    fs = table1().electronics.sample_rate_hz
    tail = slice(-int(0.2 * fs), None)
    low = digital_frf(loop, np.array([1e-3]))
    for out, expected_frf in (("drive_y", low.path("rate_x", "drive_y")[0]),
                              ("drive_x", low.path("rate_y", "drive_x")[0])):
        scale = run.signals[out][-1] / (rate if out == "drive_y" else -0.5 * rate)
        # settled: the last 0.2 s sit still to 1e-9
        y = run.signals[out][tail]
        assert np.ptp(y) < 1e-9 * abs(y[-1])
        # equals the FRF's low-frequency value, which is real there
        assert abs(scale - expected_frf.real) < 1e-6 * abs(expected_frf)
        assert abs(expected_frf.imag) < 1e-5 * abs(expected_frf)
        sign = 1.0 if out == "drive_y" else -1.0
        assert abs(scale - sign * SCALE_V_PER_RAD_S) < 1e-6 * SCALE_V_PER_RAD_S
    if configuration == "full":   # O(0) = 1: the rate output reads the same
        assert abs(run.signals["rate_out_y"][-1] / rate - SCALE_V_PER_RAD_S) \
            < 1e-6 * SCALE_V_PER_RAD_S
    # in mV per deg/s, from the seed's Table 1 by hand
    assert abs(SCALE_V_PER_RAD_S * 1e3 * math.pi / 180 - 16.1667) < 1e-4
    # the position is nulled (D's integrator)
    assert abs(run.signals["pos_x"][-1]) < 1e-12 and abs(run.signals["pos_y"][-1]) < 1e-12


def test_rate_beyond_the_range_saturates_the_dac(loops):
    loop = loops["full", "rigid-body"]
    fs = table1().electronics.sample_rate_hz
    # the rate reaches the range at 0.5 s and twice it at 1 s
    run = simulate(loop, 1.0, {"rate_x": Ramp(RANGE_RAD_S / 0.5)})
    assert run.any_saturated
    first = int(np.argmax(run.saturated))
    # saturation begins as the rate passes the range (the loop tracks the slow ramp)
    assert abs(run.signals["rate_x"][first] / RANGE_RAD_S - 1.0) < 1e-3
    dac_before = run.signals["dac_y"][:first]
    assert np.all(np.abs(dac_before) < DAC_LIMIT_V)
    # the rotor is then lost: its reading leaves the ADC range and outputs go NaN
    assert run.lost_at_s is not None and 0.5 < run.lost_at_s < 1.0
    lost = int(round(run.lost_at_s * fs))
    assert np.all(np.isnan(run.signals["pos_x"][lost:]))
    # saturated until the loss; after it nothing is measured (and nothing is flagged)
    assert np.all(run.saturated[first:lost])
    assert not np.any(run.saturated[lost:])
    # until then the DAC stays clipped at exactly the limit
    dac = run.signals["dac_y"][first:lost]
    assert dac.size > 100
    assert np.all(np.abs(dac) == DAC_LIMIT_V)
    # which in rate terms is Ka * 1.25 * Kv / H, the measuring range
    equivalent = KA * np.max(np.abs(dac)) * KV / H
    assert abs(equivalent / RANGE_RAD_S - 1.0) < 1e-9
    range_dps = derived(table1()).range_dps
    assert abs(math.radians(range_dps[0]) / RANGE_RAD_S - 1.0) < 1e-9


def test_measuring_range_from_simulation(loops):
    """Bisection on simulated runs: within 0.5 % of Ka * dac_limit * Kv / H (DESIGN:
    about 196 deg/s)."""
    loop = loops["full", "rigid-body"]
    expected_dps = math.degrees(RANGE_RAD_S)
    assert 195.0 < expected_dps < 197.0
    measured = measuring_range_dps(loop, tolerance_dps=0.05)
    assert abs(measured / expected_dps - 1.0) < 5e-3
    assert measured <= expected_dps * (1 + 1e-6)


# --- batch runs --------------------------------------------------------------------------

_SETS = (
    {},
    {"rotor": {"Je": 7.4e-13}},
    {"rotor": {"C": 3.8e-11, "spin_rpm": 1.15e4}},
    {"electronics": {"Ks": 610.0, "Kn": 3.2e-6}},
    {"rotor": {"Je": [7.17e-13, 7.5e-13], "C": [4.21e-11, 3.9e-11]},
     "electronics": {"Ka": [2.54, 2.6]}},
    {"electronics": {"dac_limit_v": 0.02}},          # saturates and loses the rotor
)


@pytest.fixture(scope="module")
def population():
    loops = []
    for mapping in _SETS:
        loops.append(Loop.build(params_from_mapping(mapping), LoopOptions("full")))
    # a mismatched plant: the designer believes Table 1
    plant = params_from_mapping({"rotor": {"Je": 7.3e-13, "C": 4.5e-11}})
    loops.append(Loop.build(plant, LoopOptions("full"), nominal=table1(),
                            design=table1_design()))
    return loops


def _assert_same(a, b):
    assert np.array_equal(a.time_s, b.time_s)
    assert a.signals.keys() == b.signals.keys()
    for name in a.signals:
        assert np.array_equal(a.signals[name], b.signals[name], equal_nan=True), name
    assert np.array_equal(a.saturated, b.saturated)
    assert a.lost_at_s == b.lost_at_s


_STIMULI = {"rate_x": Sine(math.radians(5.0), 17.0), "excite_y": Sine(4e-3, 230.0)}


def test_batch_equals_one_at_a_time(population):
    batch = simulate_batch(population, 0.25, _STIMULI)
    single = [simulate(loop, 0.25, _STIMULI) for loop in population]
    for a, b in zip(batch, single, strict=True):
        _assert_same(a, b)
    # the population is not trivial: the runs differ, one saturates and is lost
    assert not np.array_equal(batch[0].signals["drive_y"], batch[1].signals["drive_y"])
    assert batch[-2].any_saturated and batch[-2].lost_at_s is not None
    assert not batch[0].any_saturated


def test_batch_equals_one_at_a_time_with_noise(population):
    options = DigitalOptions(noise_v_per_rthz=2e-6)
    loops = population[:4]
    batch = simulate_batch(loops, 0.2, _STIMULI, options=options,
                           rng=np.random.default_rng(2016))
    rng = np.random.default_rng(2016)
    single = [simulate(loop, 0.2, _STIMULI, options=options, rng=rng) for loop in loops]
    for a, b in zip(batch, single, strict=True):
        _assert_same(a, b)
    quiet = simulate(loops[0], 0.2, _STIMULI)
    assert np.std(batch[0].signals["pos_x"] - quiet.signals["pos_x"]) > 1e-6
    # each loop got its own draw
    assert not np.array_equal(batch[0].signals["pos_x"] - quiet.signals["pos_x"],
                              batch[1].signals["pos_x"]
                              - simulate(loops[1], 0.2, _STIMULI).signals["pos_x"])


def test_batch_in_the_paper_formulation(population):
    loops = [loop.with_options(formulation="paper") for loop in population[:3]]
    batch = simulate_batch(loops, 0.2, _STIMULI)
    for loop, a in zip(loops, batch, strict=True):
        _assert_same(a, simulate(loop, 0.2, _STIMULI))


def test_runs_of_one_loop_equal_successive_simulate_calls(population):
    """Six stimuli (a lane block of six and noise drawn run after run, one losing the
    rotor) equal six simulate calls with one generator, bit for bit."""
    options = DigitalOptions(noise_v_per_rthz=2e-6)
    loop = population[0]
    stimuli = [{"excite_x": Sine(0.01 * (1 + i), 40.0 + 30 * i)} for i in range(5)]
    stimuli.append({"excite_x": Sine(3.0, 20.0)})  # drives the rotor to its stops
    runs = simulate_runs(loop, 0.2, stimuli, options=options,
                         rng=np.random.default_rng(7))
    rng = np.random.default_rng(7)
    single = [simulate(loop, 0.2, each, options=options, rng=rng) for each in stimuli]
    assert len(runs) == 6
    for a, b in zip(runs, single, strict=True):
        _assert_same(a, b)
        assert a.lost_at_s == b.lost_at_s and a.contact_at_s == b.contact_at_s
    assert runs[-1].lost_at_s is not None and runs[0].lost_at_s is None
    assert not np.array_equal(runs[0].signals["pos_x"], runs[1].signals["pos_x"])


def test_runs_refuse_one_mapping_and_take_none(population):
    from mesg.errors import ArgumentTypeError

    with pytest.raises(ArgumentTypeError, match="expected a sequence of mappings"):
        simulate_runs(population[0], 0.1, {"excite_x": Sine(0.01, 40.0)})
    assert simulate_runs(population[0], 0.1, []) == []


def test_initial_tilt_is_the_first_sample_and_the_loop_recenters_it(loops):
    from mesg.digital.simulate import simulate

    loop = loops["inner", "rigid-body"]
    tilt = (50e-6, -20e-6)
    run = simulate(loop, 0.5, {}, initial_tilt_rad=tilt)
    ks = loop.plant.electronics.Ks
    assert run.signals["pos_x"][0] == pytest.approx(ks[0] * tilt[0], rel=1e-12)
    assert run.signals["pos_y"][0] == pytest.approx(ks[1] * tilt[1], rel=1e-12)
    # D's integrator and the lag pull the rotor back to the case's centre.
    assert abs(run.signals["pos_x"][-1]) < 1e-3 * abs(run.signals["pos_x"][0])
    assert not run.any_saturated


def test_cli_initial_tilt(tmp_path, capsys):
    from mesg.cli import main

    out = tmp_path / "tilt.csv"
    code = main(["simulate", "--loop", "inner", "--input", "excite_x", "--waveform",
                 "constant", "--amplitude-mv", "0", "--duration-s", "0.05",
                 "--initial-tilt-urad", "50,-20", "--out", str(out)])
    assert code == 0
    row = np.genfromtxt(out, delimiter=",", names=True)[0]
    assert row["pos_x"] == pytest.approx(590.0 * 50e-6, rel=1e-12)
    assert row["pos_y"] == pytest.approx(590.0 * -20e-6, rel=1e-12)
    assert main(["simulate", "--input", "excite_x", "--waveform", "constant",
                 "--initial-tilt-urad", "1,2,3", "--out", str(out)]) == 2
    assert "X,Y" in capsys.readouterr().err


def test_measuring_range_refuses_an_unknown_axis():
    from mesg.errors import ConfigurationError

    loop = Loop.build(params_from_mapping({}), LoopOptions("full"))
    with pytest.raises(ConfigurationError, match=r"axis = 'z': expected 'x' or 'y'"):
        measuring_range_dps(loop, axis="z")
