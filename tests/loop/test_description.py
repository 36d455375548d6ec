"""The loop's one description (mesg.loop.description) and every model derived from it.

Independent routes: the compiled closed form (the fast path) against the general
block-by-block solve; python-control's ``interconnect`` of the same blocks; the
return-difference identity det(I + AB) = det(I + BA) between break points that cut the
same loops; the anti-alias filter against the Butterworth closed form.
"""

import math

import control
import numpy as np
import pytest

import mesg
from mesg.blocks.pickoff import antialias_response
from mesg.digital import DigitalOptions, digital_frf
from mesg.digital.model import (
    W_NAMES,
    Y_NAMES,
    block_elements,
    digital_broken_system,
    digital_loop,
    dsp_block,
)
from mesg.errors import ConfigurationError, ParameterError
from mesg.guard import loop_stability
from mesg.loop.description import (
    Block,
    Domain,
    LoopDescription,
    describe,
    has_fast_path,
    pair,
)
from mesg.loop.frf import closed_loop_frf, general_frf, loop_return_ratio
from mesg.loop.statespace import broken_statespace, loop_statespace
from mesg.lti import StateSpaceBlock
from mesg.margins import break_point_margins, digital_broken_loop
from mesg.params import params_from_mapping

F_HZ = np.geomspace(0.3, 2e4, 120)
ANISOTROPIC = {"rotor": {"Je": [7.17e-13, 7.6e-13], "C": [4.21e-11, 3.7e-11]},
               "electronics": {"Ks": [590.0, 610.0], "Kn": [3.36e-6, 3.1e-6],
                               "Ka": [2.54, 2.6]}}
ANTIALIAS_HZ = 3000.0


def _with(**electronics):
    """Table 1 with some [electronics] keys changed."""
    return params_from_mapping({"electronics": electronics})


def _relative_error(a, b):
    """Worst |a - b| relative to each column's largest entry at that frequency."""
    scale = np.max(np.abs(a), axis=1, keepdims=True)
    return float(np.max(np.abs(a - b) / scale))


CASES = [(c, f, i, o) for c in ("plain", "stiffness", "inner", "full")
         for f in ("rigid-body", "paper") for i in ("seed", "damped")
         for o in ("paper", "rigid-body") if (c == "full" or o == "paper")
         and (c in ("inner", "full") or i == "damped")]


@pytest.mark.parametrize("configuration,formulation,inner,outer", CASES)
def test_fast_path_equals_the_general_route(table1, design, configuration, formulation,
                                            inner, outer):
    """Every configuration, both formulations, both D and both O: the compiled closed form
    and the block-by-block solve of the description agree to rounding."""
    loop = mesg.Loop.build(table1, mesg.LoopOptions(configuration, formulation, inner=inner,
                                                    outer=outer, outer_damping=0.05),
                           design=design)
    assert has_fast_path(loop)
    assert _relative_error(closed_loop_frf(loop, F_HZ).data, general_frf(loop, F_HZ)) < 1e-11


@pytest.mark.parametrize("k", [0.0, 0.7, 1.3])
def test_fast_path_equals_the_general_route_anisotropic_and_mismatched(table1, k):
    """Per-axis parameters, a nominal set off the true one, under/over compensation."""
    plant = params_from_mapping(ANISOTROPIC)
    nominal = params_from_mapping({"rotor": {"Je": [7.4e-13, 7.4e-13]},
                                   "electronics": {"Kv": [1.9e-9, 1.95e-9]}})
    loop = mesg.Loop.build(plant, mesg.LoopOptions("full", stiffness_comp=k), nominal=nominal)
    assert _relative_error(closed_loop_frf(loop, F_HZ).data, general_frf(loop, F_HZ)) < 1e-11
    s = 2j * np.pi * F_HZ
    broken = describe(loop).broken("u")
    general = -broken.response_at(s, pair("u"), pair("u_loop"))
    assert _relative_error(loop_return_ratio(loop, s), general) < 1e-11


def test_statespace_response_equals_the_general_route(table1, design):
    """Two evaluations of one description: the connected state space (one solve of the
    whole interconnection) and the block-wise signal solve."""
    loop = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    model = loop_statespace(loop)
    f = np.geomspace(10.0, 1e4, 40)  # above the band where the state space loses digits
    assert _relative_error(model.frequency_response(2j * np.pi * f), general_frf(loop, f)) < 1e-8


# --- break points ------------------------------------------------------------------------


def _det_return_difference(L):
    return np.linalg.det(np.eye(2) + L)


def test_any_signal_can_be_broken_and_cuts_that_agree_give_one_return_difference(table1,
                                                                                  design):
    """det(I + L) is the same at two break points that cut the same loops: the
    controller's input and output (err, u: Gc X against X Gc), and the DAC against the
    pick-off (both cut every loop)."""
    loop = mesg.Loop.build(table1, mesg.LoopOptions("inner"), design=design)
    s = 2j * np.pi * np.geomspace(1.0, 5e3, 25)

    def ratio(point):
        broken = broken_statespace(loop, point)
        return -broken.frequency_response(s)[:, :, :2]

    for first, second in (("err", "controller"), ("dac", "pickoff"), ("ud", "err")):
        a, b = _det_return_difference(ratio(first)), _det_return_difference(ratio(second))
        assert np.max(np.abs(a - b) / np.abs(a)) < 1e-8, (first, second)
    with pytest.raises(ConfigurationError, match="signal of the loop"):
        broken_statespace(loop, "nowhere")
    for signal in ("drive", "rate_out"):  # outputs, not on a feedback loop
        with pytest.raises(ConfigurationError, match="not on a feedback loop"):
            broken_statespace(loop, signal)


def test_digital_break_inside_the_dsp_matches_sylvester_and_refuses_analog_signals(table1,
                                                                                   design):
    loop = mesg.Loop.build(table1, mesg.LoopOptions("inner"), design=design)
    T = table1.electronics.sample_period_s
    z = np.exp(2j * np.pi * np.geomspace(1.0, 9e3, 25) * T)

    def ratio(point):
        A, B, C, D = digital_broken_loop(loop, point)
        eye = np.eye(A.shape[0])
        return -np.stack([C @ np.linalg.solve(zk * eye - A, B) + D for zk in z])

    a, b = _det_return_difference(ratio("err")), _det_return_difference(ratio("controller"))
    assert np.max(np.abs(a - b) / np.abs(a)) < 1e-8
    a, b = _det_return_difference(ratio("dac")), _det_return_difference(ratio("pickoff"))
    assert np.max(np.abs(a - b) / np.abs(a)) < 1e-8
    broken = digital_broken_system(loop, "ud")
    assert broken.B.shape[1] == len(W_NAMES) + 2 and broken.C.shape[0] == len(Y_NAMES) + 2
    with pytest.raises(ConfigurationError, match="analog"):
        digital_broken_loop(loop, "theta")
    with pytest.raises(ConfigurationError, match="not on a feedback loop"):
        digital_broken_loop(loop, "drive")


# --- the description itself ---------------------------------------------------------------


def test_description_lists_the_loop_and_its_converters(table1, design):
    loop = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    d = describe(loop)
    assert [b.name for b in d.blocks] == ["rotor", "pickoff", "error", "controller", "inner",
                                          "drive", "stiffness", "command", "amplifier",
                                          "torquer", "outer"]
    sides = d.partition()
    assert sides.adc == pair("pos") and sides.dac == pair("dac")
    assert sides.analog_inputs == pair("rate") and sides.dsp_inputs == pair("excite")
    assert {"theta", "pos", "err", "u", "ud", "stiff", "dac", "vc", "torque", "drive",
            "rate_out"} <= set(d.pairs)


def test_description_refuses_a_miswired_block_list():
    gain = StateSpaceBlock.gain
    a = Block("a", Domain.DSP, gain(np.eye(2), pair("in"), pair("mid")))
    with pytest.raises(ConfigurationError, match="produced by blocks 'a' and 'b'"):
        LoopDescription((a, Block("b", Domain.DSP, gain(np.eye(2), pair("in"), pair("mid")))),
                        pair("in"), pair("mid"))
    with pytest.raises(ConfigurationError, match="connected to nothing"):
        LoopDescription((Block("c", Domain.DSP, gain(np.eye(2), pair("nowhere"), pair("o"))),),
                        pair("in"), pair("o"))
    with pytest.raises(ConfigurationError, match="used twice"):
        LoopDescription((a, Block("a", Domain.DSP, gain(np.eye(2), pair("mid"), pair("o")))),
                        pair("in"), pair("o"))


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_matched_elements_derived_from_a_state_space_equal_the_explicit_ones(table1, design):
    """A DSP block added without elements gets them from its state space (ss2zpk)."""
    loop = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    for name in ("controller", "inner", "outer"):
        block = describe(loop).block(name)
        derived = block_elements(Block(block.name, block.domain, block.model))
        s = 2j * np.pi * np.geomspace(1.0, 1e4, 17)
        for key, h in block.elements().items():
            assert np.max(np.abs(derived[key](s) / h(s) - 1.0)) < 1e-7, (name, key)
    with pytest.raises(ConfigurationError, match="analog"):
        dsp_block(loop, "rotor")


# --- the optional block added through the recipe: the pick-off anti-alias filter ---------


def test_antialias_block_is_a_unit_butterworth(table1, design):
    loop = mesg.Loop.build(_with(antialias_hz=ANTIALIAS_HZ), design=design)
    block = describe(loop).block("antialias")
    w = 2 * math.pi * ANTIALIAS_HZ
    f = np.array([1.0, ANTIALIAS_HZ / 3, ANTIALIAS_HZ, 4 * ANTIALIAS_HZ])
    s = 2j * np.pi * f
    h = block.model.frequency_response(s)
    expected = w**2 / (s**2 + math.sqrt(2) * w * s + w**2)
    np.testing.assert_allclose(h[:, 0, 0], expected, rtol=1e-12)
    np.testing.assert_allclose(antialias_response(s, ANTIALIAS_HZ), expected, rtol=1e-14)
    assert np.all(antialias_response(s, None) == 1.0)
    np.testing.assert_allclose(h[:, 1, 1], expected, rtol=1e-12)
    assert np.all(h[:, 0, 1] == 0)
    assert abs(abs(h[2, 0, 0]) - 1 / math.sqrt(2)) < 1e-12


def test_loop_with_antialias_takes_the_general_route_and_agrees_with_python_control(
        table1, design):
    """FRF of the loop with the filter: mesg's general route against python-control's
    interconnect of the same named blocks; and the loop phase the filter costs at
    crossover is exactly the filter's own: broken at the DAC both feedback paths (Gc D and
    the stiffness term) run through it, so L_dac = H_aa L_dac without it."""
    plant = _with(antialias_hz=ANTIALIAS_HZ)
    loop = mesg.Loop.build(plant, mesg.LoopOptions("full"), design=design)
    assert not has_fast_path(loop)
    names = [b.name for b in describe(loop).blocks]
    assert names[names.index("pickoff") + 1] == "antialias"
    assert "pickoff_raw" in describe(loop).pairs
    f = np.geomspace(10.0, 1e4, 30)
    ours = closed_loop_frf(loop, f).data
    systems = [control.ss(b.model.A, b.model.B, b.model.C, b.model.D, name=b.name,
                          inputs=list(b.model.inputs), outputs=list(b.model.outputs))
               for b in describe(loop).blocks]
    theirs_model = control.interconnect(systems, inputs=list(mesg.INPUTS),
                                        outputs=list(mesg.OUTPUTS), check_unused=False)
    theirs = np.moveaxis(theirs_model.frequency_response(2 * np.pi * f).complex, 2, 0)
    assert _relative_error(ours, theirs) < 1e-6
    base = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    s = 2j * np.pi * np.array([design.crossover_hz, 400.0, 2000.0])
    with_filter = -broken_statespace(loop, "dac").frequency_response(s)[:, :, :2]
    without = -broken_statespace(base, "dac").frequency_response(s)[:, :, :2]
    h = describe(loop).block("antialias").model.frequency_response(s)[:, 0, 0]
    np.testing.assert_allclose(with_filter, h[:, None, None] * without, rtol=1e-9)


def test_antialias_enters_the_sampled_plant_and_the_digital_loop(table1, design):
    """The filter is analog: its poles are sampled exactly (exp(p T)); at low frequency
    the DSP loop tracks the excitation as the continuous one does (9 kHz: a stable DSP
    loop, below). (The drive differs there by physics, not rounding: the sampled
    stiffness compensation acts late and adds negative damping that Gc must supply.)"""
    plant = _with(antialias_hz=9000.0)
    loop = mesg.Loop.build(plant, mesg.LoopOptions("full"), design=design)
    lure = digital_loop(loop)
    assert sum(name.startswith("antialias.") for name in lure.states) == 4
    T = plant.electronics.sample_period_s
    w = 2 * math.pi * 9000.0
    butterworth = w * np.exp(1j * np.array([3, 5]) * math.pi / 4)
    n_plant = sum(name.startswith(("rotor.", "antialias.")) for name in lure.states)
    phi = np.linalg.eigvals(lure.A[:n_plant, :n_plant])
    for pole in np.exp(butterworth * T):
        assert np.min(np.abs(phi - pole)) < 1e-9
    f = np.array([1.0, 3.0])
    digital = digital_frf(loop, f).path("excite_x", "pos_x")
    continuous = closed_loop_frf(loop, f).path("excite_x", "pos_x")
    np.testing.assert_allclose(digital, continuous, rtol=1e-5)


def test_antialias_costs_its_phase_at_crossover_and_a_low_corner_breaks_the_dsp_loop(
        table1, design):
    """The physics the block shows: a 9 kHz filter takes exactly its own phase at the
    gain crossover off the DSP loop's phase margin (|H| ~ 1 there, so the crossover does
    not move); a 3 kHz one (about 2 x the crossover) leaves the continuous loop stable
    but, with the sampling delay on top, makes the 20 kHz loop unstable."""
    base = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    filtered = mesg.Loop.build(_with(antialias_hz=9000.0), mesg.LoopOptions("full"),
                               design=design)
    before = break_point_margins(base, "dac", points=800).axes[0].gain_crossings[0]
    after = break_point_margins(filtered, "dac", points=800).axes[0].gain_crossings[0]
    s = 2j * np.pi * after.frequency_hz
    w = 2 * math.pi * 9000.0
    lag_deg = -math.degrees(np.angle(w**2 / (s**2 + math.sqrt(2) * w * s + w**2)))
    assert abs(after.frequency_hz / before.frequency_hz - 1) < 1e-3
    assert abs((before.margin - after.margin) - lag_deg) < 0.3
    low = mesg.Loop.build(_with(antialias_hz=ANTIALIAS_HZ), mesg.LoopOptions("full"),
                          design=design)
    assert loop_stability(low, domain="continuous").stable
    assert loop_stability(low, DigitalOptions(), "digital").verdict == "unstable"


def test_antialias_parameter_is_validated(table1, tmp_path):
    assert table1.electronics.antialias_hz is None
    p = _with(antialias_hz=ANTIALIAS_HZ)
    assert p.electronics.antialias_hz == ANTIALIAS_HZ
    assert params_from_mapping(p.to_mapping()).electronics.antialias_hz == ANTIALIAS_HZ
    with pytest.raises(ParameterError, match="antialias_hz"):
        _with(antialias_hz=-1.0)
    with pytest.raises(ParameterError, match="at most 1000 x sample_rate_hz"):
        _with(antialias_hz=1e9)
    with pytest.warns(mesg.errors.MesgWarning, match="Nyquist"):
        _with(antialias_hz=15000.0)


def test_badly_scaled_feedthroughs_are_not_a_singular_loop(table1):
    """Kv 2000 x below Table 1: the designed Gc's feedthrough grows by the same factor, so
    the feedthrough loop's entries span many decades; scaled, it is regular (an unscaled
    condition test called it singular)."""
    plant = _with(Kv=1e-12)
    loop = mesg.Loop.build(plant, mesg.LoopOptions("full"))
    assert mesg.stability(loop).verdict == "stable"
    assert _relative_error(closed_loop_frf(loop, F_HZ).data, general_frf(loop, F_HZ)) < 1e-10
    singular = StateSpaceBlock.gain(np.array([[1.0]]), ("a",), ("b",))
    back = StateSpaceBlock.gain(np.array([[1.0]]), ("b",), ("a2",))
    with pytest.raises(ConfigurationError, match="singular algebraic loop"):
        mesg.lti.connect([singular, StateSpaceBlock.gain(np.array([[1.0, 1.0]]), ("b", "w"),
                                                         ("a",)), back], ("w",), ("b",))


def test_explicit_gc_without_a_crossover_names_prewarp_hz(table1):
    plant = params_from_mapping({"controller": {"num": [1e-3], "den": [1.0, 1e4]}})
    loop = mesg.Loop.build(plant, mesg.LoopOptions("plain"))
    with pytest.raises(ConfigurationError, match="no gain crossover.*give prewarp_hz"):
        digital_loop(loop)
    assert digital_loop(loop, DigitalOptions(prewarp_hz=100.0)).A.shape[0] > 0


def test_an_optional_block_is_one_definition(table1, design, monkeypatch):
    """The recipe, followed with a block the library does not have (a first-order
    amplifier pole on the torquer command): one Insertion function. The loop then leaves
    the fast path, its FRF and poles include the block, and the DSP model samples it as
    analog hardware."""
    from mesg.loop import description

    pole_hz = 5000.0
    w = 2 * math.pi * pole_hz

    def amplifier_pole(loop):
        model = StateSpaceBlock(-w * np.eye(2), w * np.eye(2), np.eye(2), np.zeros((2, 2)),
                                pair("vc_raw"), pair("vc"), ("pole.x", "pole.y"))
        return description.Insertion("vc", "vc_raw", Block("pole", Domain.ANALOG, model))

    loop = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    before = closed_loop_frf(loop, F_HZ).data
    monkeypatch.setattr(description, "OPTIONAL_BLOCKS",
                        description.OPTIONAL_BLOCKS + (amplifier_pole,))
    assert not has_fast_path(loop)
    after = closed_loop_frf(loop, F_HZ).data
    assert _relative_error(after, before) > 1e-3  # the pole is felt
    s = 2j * np.pi * np.array([300.0, 1500.0])
    broken = -broken_statespace(loop, "dac").frequency_response(s)[:, :, :2]
    monkeypatch.setattr(description, "OPTIONAL_BLOCKS", ())
    plain = -broken_statespace(loop, "dac").frequency_response(s)[:, :, :2]
    np.testing.assert_allclose(broken, (w / (s + w))[:, None, None] * plain, rtol=1e-9)
    monkeypatch.setattr(description, "OPTIONAL_BLOCKS", (amplifier_pole,))
    lure = digital_loop(loop)
    assert {"pole.x", "pole.y"} <= set(lure.states)


def test_general_route_refuses_unknown_inputs_and_outputs(table1, design):
    d = describe(mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design))
    with pytest.raises(ConfigurationError, match="input 'typo_x'"):
        d.frequency_response(F_HZ, ("typo_x",), ("pos_x",))
    with pytest.raises(ConfigurationError, match="output 'typo_y'"):
        d.frequency_response(F_HZ, ("excite_x",), ("typo_y",))


def test_the_design_sees_the_antialias_filter(table1):
    """The filter is hardware the designer builds: the design's decoupled axis includes
    it, so the phase margin it reports with the sampling delay drops by the filter's
    phase at the design's own crossover."""
    from mesg.blocks.controller import decoupled_axis_loop

    filtered = _with(antialias_hz=9000.0)
    # 42.4 deg of delayed phase margin without the filter, less its 12.7 deg at 1.4 kHz
    with pytest.warns(mesg.errors.MesgWarning, match=r"sampling delay is 29\.7 deg"):
        design = mesg.design_controller(filtered)
    s = 2j * np.pi * np.geomspace(10.0, 1e4, 9)
    ratio = (decoupled_axis_loop(s, design.controller, filtered)
             / decoupled_axis_loop(s, design.controller, table1))
    np.testing.assert_allclose(ratio, antialias_response(s, 9000.0), rtol=1e-12)


def _torque_disturbance(loop):
    """A disturbance torque added to the torquer's (the recipe's external-input case):
    torque = torque_cmd + disturbance, N m."""
    from mesg.loop import description

    model = StateSpaceBlock.gain(np.hstack([np.eye(2), np.eye(2)]),
                                 pair("torque_cmd") + pair("disturbance"), pair("torque"))
    return description.Insertion("torque", "torque_cmd",
                                 Block("disturbance", Domain.ANALOG, model), ("disturbance",))


def test_an_external_input_is_one_definition(table1, design, monkeypatch):
    """A block that brings a new input (a disturbance torque) is one Insertion too: the
    continuous general FRF takes it (against python-control's interconnect of the same
    blocks), the DSP model appends it to its input vector held first-order like the case
    rate (its z-domain response approaches the continuous one at low frequency), and
    simulate drives it by name (the steady tone equals the z-domain response)."""
    from mesg.digital.frf import frequency_response_z
    from mesg.digital.inputs import Sine, tone
    from mesg.digital.model import W_NAMES
    from mesg.digital.simulate import simulate
    from mesg.loop import description

    monkeypatch.setattr(description, "OPTIONAL_BLOCKS", (_torque_disturbance,))
    loop = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    d = describe(loop)
    assert d.inputs[-2:] == pair("disturbance") and not has_fast_path(loop)
    f = np.array([20.0, 200.0, 2000.0])  # python-control loses digits lower (DESIGN 6)
    ours = d.frequency_response(f, pair("disturbance"), ("pos_x", "pos_y"))
    systems = [control.ss(b.model.A, b.model.B, b.model.C, b.model.D, name=b.name,
                          inputs=list(b.model.inputs), outputs=list(b.model.outputs))
               for b in d.blocks]
    theirs = control.interconnect(systems, inputs=list(pair("disturbance")),
                                  outputs=["pos_x", "pos_y"], check_unused=False)
    theirs = np.moveaxis(theirs.frequency_response(2 * np.pi * f).complex, 2, 0)
    assert _relative_error(ours, theirs) < 1e-6
    # unchanged where the disturbance is 0: the standard inputs' FRF is the fast path's
    monkeypatch.setattr(description, "OPTIONAL_BLOCKS", ())
    standard = closed_loop_frf(loop, F_HZ).data
    monkeypatch.setattr(description, "OPTIONAL_BLOCKS", (_torque_disturbance,))
    assert _relative_error(standard, closed_loop_frf(loop, F_HZ).data) < 1e-11

    lure = digital_loop(loop)
    assert lure.inputs[:len(W_NAMES)] == W_NAMES
    assert lure.inputs[len(W_NAMES):] == ("disturbance_x", "disturbance_y",
                                          "disturbance_next_x", "disturbance_next_y")
    # A torque about x tilts the rotor mostly about y (gyroscopic precession). The 20 kHz
    # loop differs from the continuous one there by a few per cent (as its case-rate
    # response does: the sampled stiffness path); sampled 10 x faster it converges.
    columns = {"disturbance_x": lure.input_columns("disturbance_x")}
    rows = [Y_NAMES.index("pos_y")]

    def gap(sample_rate_hz):
        fast = mesg.Loop.build(_with(sample_rate_hz=sample_rate_hz), mesg.LoopOptions("full"),
                               design=design)
        system = digital_loop(fast, DigitalOptions(prewarp_hz=design.crossover_hz))
        z = frequency_response_z(system.linear(), np.array([2.0]), rows,
                                 {"disturbance_x": system.input_columns("disturbance_x")})
        s = describe(fast).frequency_response(np.array([2.0]), ("disturbance_x",), ("pos_y",))
        return abs(z[0, 0, 0] / s[0, 0, 0] - 1)

    assert 1e-3 < gap(20000.0) < 0.1 and gap(200000.0) < gap(20000.0) / 5
    hz, amplitude = 50.0, 1e-11  # N m: a few urad of tilt, far from the DAC limit
    run = simulate(loop, 1.0, {"disturbance_x": Sine(amplitude, hz)})
    settled = run.time_s >= 0.5
    measured = tone(run.time_s[settled], run.signals["pos_y"][settled], hz) / amplitude
    expected = frequency_response_z(lure.linear(), np.array([hz]), rows, columns)[0, 0, 0]
    np.testing.assert_allclose(measured, expected, rtol=1e-6)
    with pytest.raises(ConfigurationError, match="input 'nowhere_x'"):
        lure.input_columns("nowhere_x")


def test_equal_loops_share_their_blocks_and_equal_a_build_from_nothing(table1, design,
                                                                        monkeypatch):
    """describe remembers the plant's blocks by the true set and the DSP's by the nominal
    set, the controller and the options (mesg.memo): a box search's corners share them,
    read-only, and the description is the one built from nothing, bit for bit."""
    import dataclasses

    import mesg.loop.description as description
    from mesg.memo import Memory

    loop = mesg.Loop.build(table1, mesg.LoopOptions("full"), design=design)
    first, again = describe(loop), describe(loop)
    assert all(a.model is b.model for a, b in zip(first.blocks, again.blocks, strict=True))
    with pytest.raises(ValueError, match="read-only"):
        first.block("rotor").model.A[0, 0] = 1.0
    # another true set shares the DSP's blocks, not the plant's
    heavier = dataclasses.replace(loop, plant=params_from_mapping(
        {"rotor": {"Je": [7.6e-13, 7.6e-13]}}))
    other = describe(heavier)
    assert other.block("controller").model is first.block("controller").model
    assert other.block("inner").model is first.block("inner").model
    assert other.block("rotor").model is not first.block("rotor").model
    # another estimate shares the plant's, not the DSP's
    estimate = dataclasses.replace(loop, nominal=heavier.plant)
    mixed = describe(estimate)
    assert mixed.block("rotor").model is first.block("rotor").model
    assert mixed.block("inner").model is not first.block("inner").model
    monkeypatch.setattr(description, "_BLOCKS", Memory())
    fresh = describe(loop)
    for a, b in zip(first.blocks, fresh.blocks, strict=True):
        assert a.name == b.name and a.domain is b.domain and a.model is not b.model
        for m in "ABCD":
            assert np.array_equal(getattr(a.model, m).view(np.int64),
                                  getattr(b.model, m).view(np.int64)), (a.name, m)
        assert (a.model.inputs, a.model.outputs, a.model.states) == \
            (b.model.inputs, b.model.outputs, b.model.states)
