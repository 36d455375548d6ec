"""Lane blocks (``mesg.digital.lanes``) against the single runs they replace: a batch's
members run eight at a time — under the union of their non-zero patterns when these
differ in few entries (those added through per-lane masks), else one group per pattern
— and every member's outputs, saturation flags, lost sample and final state are bitwise
those of its own single run (the straight-line kernel, ``MESG_ENGINE=single``, and the
ELLPACK kernel, ``MESG_ENGINE=ellpack``; the outputs and states compared as their
64-bit patterns), on every configuration and formulation, for every batch size (padded
short blocks, single tails), with the quantisers, pick-off noise, DAC saturation and
lost rotors, with a caller's initial and final states, on a real parameter population
(round-off entries exactly zero in some members), with infinite and NaN inputs on an
entry a lane lacks, and with members of patterns that differ a lot in one batch;
``fastmath=True`` is close; one library per layout; the thread pool equals the serial
run."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from support.table1 import table1_design, table1_loop

import mesg.digital.engine as engine
from mesg import native
from mesg.digital import lanes, straight
from mesg.digital.engine import pack
from mesg.digital.engine import run as engine_run
from mesg.digital.inputs import Sine
from mesg.digital.model import DigitalOptions, digital_loop
from mesg.digital.simulate import input_array
from mesg.loop import Loop, LoopOptions
from mesg.params import params_from_mapping
from mesg.thread_pools import ThreadPools

STEPS = 3000
#: The matrices whose non-zeros are scaled per member (the pattern stays).
PERTURBED = ("A", "E", "Bq", "Bs", "Cs", "Fs", "Cy")


@pytest.fixture(autouse=True)
def _default_engine(monkeypatch):
    """Every test starts on the default engine (lane blocks on), whatever the shell's."""
    monkeypatch.delenv("MESG_ENGINE", raising=False)


class _Blocks(list):
    """The members of every lane block run, and (``layouts``) the layout of every
    block's coefficient arrays made."""

    def __init__(self):
        super().__init__()
        self.layouts: list[lanes.Layout] = []


@pytest.fixture
def blocks(monkeypatch):
    """The members of every lane block run (recorded around engine._run_block) and the
    layouts they were planned under (around lanes.block_arrays)."""
    seen = _Blocks()
    real, real_arrays = engine._run_block, lanes.block_arrays

    def spy(kernel, arrays, packed, members, *args):
        seen.append(list(members))
        return real(kernel, arrays, packed, members, *args)

    def arrays_spy(packed, layout, members):
        seen.layouts.append(layout)
        return real_arrays(packed, layout, members)

    monkeypatch.setattr(engine, "_run_block", spy)
    monkeypatch.setattr(lanes, "block_arrays", arrays_spy)
    return seen


def _perturbed(system, seed: int):
    """``system`` with its non-zeros scaled by 1 + 1e-6 noise: other numbers, the same
    pattern (a zero times anything stays zero)."""
    if seed == 0:
        return system
    rng = np.random.default_rng(seed)
    return dataclasses.replace(system, **{
        name: getattr(system, name) * (1.0 + 1e-6 * rng.standard_normal(
            getattr(system, name).shape)) for name in PERTURBED})


def _same_pattern(systems) -> bool:
    packed = pack(systems)
    return all(np.array_equal(a[b], a[0]) for a in packed.columns + packed.counts
               for b in range(packed.batch))


def _inputs(systems, steps=STEPS, stimuli=None, seed=None):
    """Each member's own inputs (other amplitudes and frequencies; noise of its own
    generator where the member has pick-off noise)."""
    ws = []
    for b, s in enumerate(systems):
        given = stimuli(b) if stimuli is not None else {
            "rate_x": Sine(0.01 * (1.0 + 0.1 * b), 37.0 + 3.0 * b),
            "excite_y": Sine(0.002 * (1.0 + 0.05 * b), 413.0 - 7.0 * b)}
        rng = np.random.default_rng(b if seed is None else seed + b)
        ws.append(input_array(given, steps, s.period_s, s.noise_sigma, rng, system=s))
    return np.stack(ws)


def _batch(systems, w, x0=None, monkeypatch=None, mode=None, fastmath=False):
    """The batch in one engine call: (y, saturated, lost, final state)."""
    packed = pack(systems)
    final = np.empty((packed.batch, packed.n_x))
    if mode is not None:
        monkeypatch.setenv("MESG_ENGINE", mode)
    try:
        y, saturated, lost = engine_run(packed, w, x0, final, fastmath=fastmath)
    finally:
        if mode is not None:
            monkeypatch.delenv("MESG_ENGINE")
    return y, saturated, lost, final


def _singles(systems, w, x0=None):
    """Each member run alone, packed alone (a batch of one: never a lane block)."""
    out = []
    for b, s in enumerate(systems):
        packed = pack([s])
        final = np.empty((1, packed.n_x))
        y, saturated, lost = engine_run(packed, w[b:b + 1],
                                        None if x0 is None else x0[b:b + 1], final)
        out.append((y[0], saturated[0], lost[0], final[0]))
    return tuple(np.stack([o[i] for o in out]) for i in range(4))


def _assert_bitwise(got, expected):
    """Equal, NaN where NaN, and the outputs and final states equal as 64-bit patterns
    too (signed zeros, NaN signs and payloads)."""
    names = ("y", "saturated", "lost", "final state")
    for name, a, b in zip(names, got, expected, strict=True):
        assert a.shape == b.shape and a.dtype == b.dtype, name
        for member in range(a.shape[0]):
            assert np.array_equal(a[member], b[member], equal_nan=True), \
                f"{name} of member {member} differs from its single run"
            if a.dtype == np.float64:
                assert np.array_equal(np.ascontiguousarray(a[member]).view(np.int64),
                                      np.ascontiguousarray(b[member]).view(np.int64)), \
                    f"the bits of {name} of member {member} differ from its single run"


def _compare(systems, w, monkeypatch, blocks, x0=None, ellpack=True):
    """The lane run against the single runs (batch with MESG_ENGINE=single, each member
    packed alone, and the ELLPACK kernel); returns the lane run."""
    groups = lanes.plan(pack(systems))
    assert groups and lanes.kernel_for(groups[0][0]) is not None  # a C compiler is there
    got = _batch(systems, w, x0)
    ran, layouts = [list(b) for b in blocks], list(blocks.layouts)
    assert ran, "no member went through a lane block"
    blocks.clear()
    _assert_bitwise(got, _batch(systems, w, x0, monkeypatch, "single"))
    assert not blocks, "MESG_ENGINE=single still ran lane blocks"
    _assert_bitwise(got, _singles(systems, w, x0))
    if ellpack:
        _assert_bitwise(got, _batch(systems, w, x0, monkeypatch, "ellpack"))
    assert not blocks
    blocks.extend(ran)
    blocks.layouts[:] = layouts
    return got


# 1 ---------------------------------------------------------------------------------


@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
@pytest.mark.parametrize("configuration", ["plain", "stiffness", "inner", "full"])
def test_bitwise_on_every_configuration(configuration, formulation, monkeypatch, blocks):
    system = digital_loop(table1_loop(configuration, formulation))
    systems = [_perturbed(system, b) for b in range(8)]
    assert _same_pattern(systems)
    assert not np.array_equal(systems[1].A, systems[2].A)  # other numbers
    w = _inputs(systems)
    y, saturated, lost, final = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(8))]
    assert np.all(lost == -1) and np.all(np.isfinite(y)) and np.all(np.isfinite(final))
    # the members really differ from one another
    assert len({y[b].tobytes() for b in range(8)}) == 8


def _population(count, inner, spread=lambda b: b, je=1e-3, c=-1e-3):
    """A real parameter population: Je and C varied through params_from_mapping."""
    return [digital_loop(Loop.build(
        params_from_mapping({"rotor": {"Je": 7.17e-13 * (1.0 + je * spread(b)),
                                       "C": 4.21e-11 * (1.0 + c * spread(b))}}),
        LoopOptions("full", inner=inner), design=table1_design())) for b in range(count)]


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")  # margins of the spread
def test_bitwise_on_a_parameter_spread(monkeypatch, blocks):
    """Je and C varied through the parameters: the members' round-off zeros differ
    (their patterns are not one), and all of them run under the union, each lane still
    its member's single run. (How many entries differ depends on how the machine's
    BLAS rounds — 2 % of the union on one CPU, 28 % on another — so the union is made
    the plan whatever the share; the share rule has tests of its own.)"""
    monkeypatch.setattr(lanes, "MAX_MASKED_SHARE", 1.0)
    systems = _population(12, "damped", spread=lambda b: b % 3, c=-2e-3)
    assert not _same_pattern(systems)
    (layout, members), = lanes.plan(pack(systems))
    assert members == list(range(12)) and layout.masked > 0
    w = _inputs(systems)
    got = _batch(systems, w)
    assert blocks == [list(range(8)), list(range(8, 12))]
    assert [b.key for b in blocks.layouts] == [layout.key] * 2
    _assert_bitwise(got, _singles(systems, w))
    _assert_bitwise(got, _batch(systems, w, monkeypatch=monkeypatch, mode="ellpack"))


@pytest.mark.parametrize("doubles", [2, 4, 8])
def test_a_real_population_runs_as_one_masked_group(doubles, tmp_path, monkeypatch, blocks):
    """13 loops of Je (1 + 1e-3 b), C (1 - 1e-3 b): entries of ~1e-16 exactly zero in
    some members. One group of all 13 under the union, masked entries; each member's
    outputs (their 64-bit patterns: signed zeros count), saturation flags, lost sample
    and final state those of MESG_ENGINE=single, of its own single run and of the
    ELLPACK kernel. (The union is the plan here whatever share of it is masked: that
    share depends on the machine's BLAS.)"""
    _at_width(doubles, monkeypatch, tmp_path)
    systems = _population(13, "seed")
    packed = pack(systems)
    assert not _same_pattern(systems)
    union = lanes.layout(packed, range(13))
    natural = lanes.plan(packed)
    if union.masked <= lanes.MAX_MASKED_SHARE * union.entries:
        assert [m for _, m in natural] == [list(range(13))]
    else:  # one group per pattern of MIN_MEMBERS members or more, if any
        assert all(len(m) >= lanes.MIN_MEMBERS for _, m in natural)
    monkeypatch.setattr(lanes, "MAX_MASKED_SHARE", 1.0)
    (layout, members), = lanes.plan(packed)
    assert members == list(range(13)) and layout.masked > 0
    assert layout.key == lanes.layout(packed, range(13)).key
    w = _inputs(systems)
    y, saturated, lost, final = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(8)), list(range(8, 13))]
    assert [b.masked for b in blocks.layouts] == [layout.masked] * 2
    reference = _batch(systems, w, monkeypatch=monkeypatch, mode="single")
    assert np.array_equal(y.view(np.int64), reference[0].view(np.int64))
    assert np.array_equal(saturated, reference[1]) and np.array_equal(lost, reference[2])
    assert np.array_equal(final.view(np.int64), reference[3].view(np.int64))
    assert np.all(lost == -1) and np.all(np.isfinite(y))
    assert len({y[b].tobytes() for b in range(13)}) == 13


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")  # the filter's phase cost
def test_bitwise_with_an_optional_block(monkeypatch, blocks):
    """An anti-alias filter adds states and inputs (another n_w): the same in lanes."""
    plant = params_from_mapping({"electronics": {"antialias_hz": 8000.0}})
    system = digital_loop(Loop.build(plant, LoopOptions("full")))
    systems = [_perturbed(system, b) for b in range(6)]
    assert pack(systems).n_x > pack([digital_loop(table1_loop("full"))]).n_x
    w = _inputs(systems, 2000, stimuli=lambda b: {"rate_y": Sine(0.02, 11.0 + b)})
    _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(6))]


@pytest.mark.parametrize("steps", [0, 1, 2])
def test_the_shortest_runs(steps, monkeypatch, blocks):
    """No step at all (the final state is the initial one) and one or two steps."""
    systems, x0 = _state_systems(5)
    w = _inputs(systems, steps)
    y, _, lost, final = _compare(systems, w, monkeypatch, blocks, x0)
    assert blocks == [list(range(5))] and y.shape[1] == steps and np.all(lost == -1)
    if steps == 0:
        assert np.array_equal(final, x0)


# 2 ---------------------------------------------------------------------------------


EXPECTED_BLOCKS = {
    3: [],
    4: [[0, 1, 2, 3]],
    5: [[0, 1, 2, 3, 4]],
    7: [list(range(7))],
    9: [list(range(8))],
    13: [list(range(8)), list(range(8, 13))],
    17: [list(range(8)), list(range(8, 16))],
}


@pytest.mark.parametrize("size", sorted(EXPECTED_BLOCKS))
def test_every_batch_size(size, monkeypatch, blocks):
    """Whole blocks of eight, a short last block padded when it has at least
    MIN_MEMBERS members, single runs for a shorter tail; every member its own run."""
    recorded, singles = [], []
    real, real_single = lanes.kernel_for, straight.kernel_for

    def counting(layout, *args, **kwargs):
        kernel = real(layout, *args, **kwargs)
        recorded.append((layout, kernel))
        return kernel

    def counting_single(packed, member=0, *args, **kwargs):
        singles.append(member)
        return real_single(packed, member, *args, **kwargs)

    monkeypatch.setattr(lanes, "kernel_for", counting)
    monkeypatch.setattr(straight, "kernel_for", counting_single)
    system = digital_loop(table1_loop("full", inner="damped"))
    systems = [_perturbed(system, b + 1) for b in range(size)]
    w = _inputs(systems, 2000)
    got = _batch(systems, w)
    assert blocks == EXPECTED_BLOCKS[size]
    if size >= lanes.MIN_MEMBERS:
        (layout, kernel), = recorded
        assert kernel is not None and layout.masked == 0
    else:
        assert recorded == []
    # single kernels only for the members that run singly (and member 0's, which tells
    # whether there are compiled kernels at all)
    alone = sorted(set(range(size)) - {b for block in blocks for b in block})
    assert set(singles) <= {0, *alone} and set(alone) <= set(singles)
    monkeypatch.setattr(straight, "kernel_for", real_single)
    blocks.clear()
    _assert_bitwise(got, _singles(systems, w))
    _assert_bitwise(got, _batch(systems, w, monkeypatch=monkeypatch, mode="single"))
    assert not blocks
    assert len({got[0][b].tobytes() for b in range(size)}) == size


def test_a_padded_block_with_identical_members(monkeypatch, blocks):
    """Five copies of one system with one input: the padding lanes repeat the last
    member, and nobody's record is the scratch's."""
    system = digital_loop(table1_loop("inner"))
    w = np.repeat(_inputs([system], 2000), 5, axis=0)
    y, saturated, lost, final = _compare([system] * 5, w, monkeypatch, blocks)
    assert blocks == [[0, 1, 2, 3, 4]]
    for b in range(1, 5):
        assert np.array_equal(y[b], y[0]) and np.array_equal(final[b], final[0])


# 3 ---------------------------------------------------------------------------------


def test_quantisers_and_noise_per_lane(monkeypatch, blocks):
    """Members with and without the ADC and DAC quantisers and pick-off noise share a
    pattern (the steps are the lanes' own numbers): one block, each lane its run."""
    loop = table1_loop("full", inner="damped")
    options = [DigitalOptions(adc_bits=14, noise_v_per_rthz=2e-6),
               DigitalOptions(adc_bits=14, noise_v_per_rthz=2e-6),
               DigitalOptions(dac_bits=12, adc_bits=16, noise_v_per_rthz=2e-6),
               DigitalOptions(dac_bits=12),
               DigitalOptions(),
               DigitalOptions(adc_bits=10, dac_bits=8),
               DigitalOptions(adc_bits=12, dac_bits=10, noise_v_per_rthz=5e-6),
               DigitalOptions(noise_v_per_rthz=1e-6)]
    systems = [_perturbed(digital_loop(loop, o), b) for b, o in enumerate(options)]
    assert _same_pattern(systems)
    assert len({(s.adc_step, s.dac_step, s.noise_sigma) for s in systems}) == 7
    w = _inputs(systems, stimuli=lambda b: {"rate_x": Sine(0.01 * (b + 1), 37.0),
                                            "excite_x": Sine(0.005, 100.0 + b)}, seed=3)
    y, _, lost, _ = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(8))] and np.all(lost == -1)
    for b in (2, 3, 5, 6):  # every DAC value written is a whole number of its steps
        step = systems[b].dac_step
        dac = y[b, :, systems[b].outputs.index("dac_x")]
        np.testing.assert_array_equal(dac, np.round(dac / step) * step)
        assert np.unique(dac).size > 10


def test_dac_saturation_with_limits_per_lane(monkeypatch, blocks):
    """Excitations that clip the DAC, each member with its own DAC limit and ADC range."""
    system = digital_loop(table1_loop("full", inner="damped"), DigitalOptions(adc_bits=16))
    systems = [dataclasses.replace(_perturbed(system, b), dac_limit=1.25 * (1.0 - 0.04 * b),
                                   adc_limit=10.0 * (1.0 - 0.01 * b),
                                   adc_step=system.adc_step * (1.0 + 0.5 * (b % 2)))
               for b in range(7)]
    w = _inputs(systems, stimuli=lambda b: {"excite_x": Sine(0.03 + 0.01 * b, 2000.0),
                                            "excite_y": Sine(0.02 * (b % 3), 1500.0)})
    _, saturated, lost, _ = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(7))] and np.sum(lost == -1) >= 5
    counts = saturated.sum(axis=1)
    assert np.all(counts > 100) and len(set(counts.tolist())) > 3
    assert not np.all(saturated)


# 4 ---------------------------------------------------------------------------------


def _lost_systems(count):
    system = digital_loop(table1_loop("full", inner="damped"))
    return [_perturbed(system, b) for b in range(count)]


def _tilts(systems, tilts):
    x0 = np.zeros((len(systems), systems[0].A.shape[0]))
    x0[:, systems[0].states.index("rotor.theta_x")] = tilts
    return x0


def _check_lost_rule(y, saturated, lost, final):
    for b in range(len(lost)):
        k = lost[b]
        if k < 0:
            assert np.all(np.isfinite(y[b])) and np.all(np.isfinite(final[b]))
            continue
        assert np.all(np.isfinite(y[b, :k])) and np.all(np.isnan(y[b, k:]))
        assert not saturated[b, k:].any() and np.all(np.isnan(final[b]))


def test_some_members_lose_the_rotor(monkeypatch, blocks):
    """Members lost at different samples, and members that are not, in one block (and a
    second, padded one), each with its own ADC range: each keeps its single run's lost
    sample, NaN outputs from there, no saturation, a NaN final state; the others are
    untouched."""
    amplitudes = [0.5, 4.0, 1.0, 8.0, 2.0, 6.0, 0.3, 5.0, 3.0, 10.0, 0.2, 7.0, 1.5]
    # each member its own ADC range too (the reading that loses the rotor is the lane's)
    systems = [dataclasses.replace(s, adc_limit=s.adc_limit * (1.0 - 0.05 * (b % 4)))
               for b, s in enumerate(_lost_systems(len(amplitudes)))]
    x0 = _tilts(systems, [1e-4 * (b % 3) for b in range(len(systems))])
    x0[10, systems[0].states.index("rotor.theta_x")] = 0.01  # lost at once
    w = _inputs(systems, 4000, stimuli=lambda b: {"rate_x": Sine(amplitudes[b], 5.0)})
    y, saturated, lost, final = _compare(systems, w, monkeypatch, blocks, x0)
    assert blocks == [list(range(8)), list(range(8, 13))]
    assert np.sum(lost == -1) >= 4 and np.sum(lost >= 0) >= 6
    assert len(set(lost[lost >= 0].tolist())) == np.sum(lost >= 0)  # all different
    assert 0 <= lost[10] < 30
    _check_lost_rule(y, saturated, lost, final)


@pytest.mark.parametrize("size", [8, 5])
def test_every_member_lost_early(size, monkeypatch, blocks):
    """Every lane lost within a few dozen samples (the block stops there; the rest of
    the record is the NaN of the rule), one at sample 0."""
    systems = _lost_systems(size)
    tilts = [0.003, 0.01, 0.05, 0.004, 0.02, 0.006, 0.03, 0.008][:size]
    w = _inputs(systems, 3000)
    x0 = _tilts(systems, tilts)
    y, saturated, lost, final = _compare(systems, w, monkeypatch, blocks, x0)
    assert blocks == [list(range(size))]
    assert np.all((lost >= 0) & (lost < 50)) and 0 in lost.tolist()
    _check_lost_rule(y, saturated, lost, final)


def test_a_nan_state_in_one_lane(monkeypatch, blocks):
    """A NaN in one member's state with the ADC quantiser on: its reading stays NaN (not
    a lost rotor, not a clamped full-scale value), as in its single run, and the other
    lanes are untouched."""
    system = digital_loop(table1_loop("full", inner="damped"), DigitalOptions(adc_bits=14))
    systems = [_perturbed(system, b) for b in range(6)]
    x0 = _tilts(systems, [0.0, np.nan, 0.0, 1e-5, np.nan, 0.0])
    w = _inputs(systems, 500)
    y, _, lost, final = _compare(systems, w, monkeypatch, blocks, x0)
    assert blocks == [list(range(6))] and np.all(lost == -1)
    assert np.all(np.isnan(y[[1, 4], 10:])) and np.all(np.isnan(final[[1, 4]]))
    assert np.all(np.isfinite(y[[0, 2, 3, 5]]))


# 5 ---------------------------------------------------------------------------------


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")  # the filter's phase cost
@pytest.mark.parametrize("doubles", [2, 4, 8])
@pytest.mark.parametrize("antialias", [False, True])
def test_bitwise_at_every_vector_width(doubles, antialias, tmp_path, monkeypatch, blocks):
    """The block's lanes as vectors of 2, 4 or 8 doubles (SSE2 or NEON, AVX, AVX-512;
    the compiler lowers a width its target lacks): with quantisers on some lanes, DAC
    saturation, a lane lost, a padded block, with and without an anti-alias filter's
    states; the inputs and outputs through the transposes; every lane its member's
    single run, bit for bit."""
    _at_width(doubles, monkeypatch, tmp_path)
    plant = params_from_mapping({"electronics": {"antialias_hz": 8000.0}} if antialias
                                else {})
    loop = Loop.build(plant, LoopOptions("full", inner="damped"))
    options = [DigitalOptions(adc_bits=14), DigitalOptions(), DigitalOptions(dac_bits=12),
               DigitalOptions(), DigitalOptions(adc_bits=12, dac_bits=10), DigitalOptions()]
    systems = [_perturbed(digital_loop(loop, o), b) for b, o in enumerate(options)]
    assert _same_pattern(systems)
    w = _inputs(systems, 2000, stimuli=lambda b: {
        "rate_x": Sine((0.01, 0.02, 0.01, 6.0, 0.01, 0.03)[b], 5.0 + b),
        "excite_x": Sine((0.002, 0.05, 0.002, 0.002, 0.002, 0.002)[b], 2000.0 - b)})
    y, saturated, lost, final = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(6))]
    assert lost[3] >= 0 and np.all(np.delete(lost, 3) == -1)  # one lane lost
    assert saturated[1].any()  # one lane clipped at the DAC
    _check_lost_rule(y, saturated, lost, final)
    source = lanes.source(blocks.layouts[0], doubles)
    assert f"vector_size({8 * doubles})" in source
    assert doubles == 8 or "vector_size(64)" not in source
    assert "win[0][0] = " in source and "yk[r] = LANE(out[r], l);" not in source


def _at_width(doubles, monkeypatch, tmp_path) -> None:
    """Lane kernels built (into their own cache) with vectors of ``doubles``."""
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(lanes, "_LOADED", {})
    monkeypatch.setattr(lanes, "native_doubles", lambda name: doubles)


def _widened(system, inputs: int, outputs: int):
    """``system`` with ``inputs`` more inputs that nothing reads (zero columns of E, Dq,
    Ds and Dy) and ``outputs`` more recorded outputs (copies of its last one): counts
    of inputs and outputs no vector width divides."""
    extra_in = {name: np.hstack([getattr(system, name),
                                 np.zeros((getattr(system, name).shape[0], inputs))])
                for name in ("E", "Dq", "Ds", "Dy")}
    rows = {name: np.vstack([extra_in.get(name, getattr(system, name)),
                             np.repeat(extra_in.get(name, getattr(system, name))[-1:],
                                       outputs, axis=0)]) for name in ("Cy", "Dy", "Fy", "Gy")}
    return dataclasses.replace(system, **{**extra_in, **rows},
                               inputs=system.inputs + tuple(f"spare_{i}" for i in range(inputs)),
                               outputs=system.outputs + tuple(f"copy_{i}" for i in range(outputs)))


@pytest.mark.parametrize("doubles", [2, 4, 8])
def test_counts_no_vector_width_divides(doubles, tmp_path, monkeypatch, blocks):
    """Nine inputs and nine outputs: the inputs gathered one by one and the outputs
    stored lane by lane instead of the transposes, at every width; bit for bit."""
    _at_width(doubles, monkeypatch, tmp_path)
    system = _widened(digital_loop(table1_loop("full", inner="damped")), 1, 1)
    systems = [_perturbed(system, b) for b in range(5)]
    w = _inputs(systems, 1500)
    w[:, :, -1] = 0.25  # the spare input is set, and read by nobody
    y, _, lost, _ = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(5))] and np.all(lost == -1)
    assert y.shape[2] == 9 and np.array_equal(y[:, :, -1], y[:, :, -2])
    source = lanes.source(blocks.layouts[0], doubles)
    assert "win[0][0] = " not in source and "yk[r] = LANE(out[r], l);" in source


def _state_systems(count=8):
    system = digital_loop(table1_loop("full", "paper", inner="damped"))
    systems = [_perturbed(system, b) for b in range(count)]
    x0 = 1e-6 * np.random.default_rng(11).standard_normal((count, system.A.shape[0]))
    return systems, x0


def test_initial_state_and_a_non_contiguous_final_state(monkeypatch, blocks):
    systems, x0 = _state_systems(6)
    w = _inputs(systems, 2000)
    reference = _compare(systems, w, monkeypatch, blocks, x0)
    assert np.all(reference[2] == -1)
    zero_start = _batch(systems, w)
    assert not np.array_equal(zero_start[0], reference[0])  # x0 is used
    packed = pack(systems)
    n_x = packed.n_x
    interleaved = np.full((len(systems), n_x, 2), 5.0)
    fortran = np.asfortranarray(np.full((len(systems), n_x), 5.0))
    reversed_rows = np.full((len(systems), n_x), 5.0)[::-1]
    for final in (interleaved[:, :, 0], fortran, reversed_rows):
        assert not final.flags.c_contiguous
        y, saturated, lost = engine_run(packed, w, x0, final)
        _assert_bitwise((y, saturated, lost, np.array(final)), reference)
    assert np.all(interleaved[:, :, 1] == 5.0)  # nothing written beside the view
    assert blocks[-1] == list(range(len(systems)))


def test_continuing_in_segments(monkeypatch, blocks):
    """Two segments through lane blocks, the first's final state the second's start,
    equal one run (and so does continuing in place: final_state is x0)."""
    systems, x0 = _state_systems()
    w = _inputs(systems, 3000)
    whole = _batch(systems, w, x0)
    assert np.all(whole[2] == -1)
    packed = pack(systems)
    middle = np.empty((8, packed.n_x))
    end = np.empty((8, packed.n_x))
    y1, s1, l1 = engine_run(packed, w[:, :1234], x0, middle)
    y2, s2, l2 = engine_run(packed, w[:, 1234:], middle, end)
    assert np.all(l1 == -1) and np.all(l2 == -1)
    _assert_bitwise((np.concatenate([y1, y2], axis=1), np.concatenate([s1, s2], axis=1),
                     l2, end), whole)
    state = x0.copy()
    parts = [engine_run(packed, w[:, a:b], state, state)[0]
             for a, b in ((0, 1000), (1000, 1001), (1001, 3000))]
    assert np.array_equal(np.concatenate(parts, axis=1), whole[0])
    assert np.array_equal(state, whole[3])
    assert all(len(b) == 8 for b in blocks)
    # planned once per packed system (the whole run's and the segments'), not per run
    assert len(blocks) == 6 and len(blocks.layouts) == 2
    # the segments' reference: the same segments as single runs
    _assert_bitwise((y2, s2, l2, end), _singles(systems, w[:, 1234:], middle))


# 6 ---------------------------------------------------------------------------------


def _without(system, name: str, count: int = 1):
    """``system`` with the ``count`` smallest non-zeros of matrix ``name`` set to
    exactly zero."""
    matrix = getattr(system, name).copy()
    nz = np.flatnonzero(matrix)
    matrix.flat[nz[np.argsort(np.abs(matrix.flat[nz]), kind="stable")[:count]]] = 0.0
    return dataclasses.replace(system, **{name: matrix})


LABELS = [0, 1, 0, 0, 1, 2, 0, 1, 0, 1, 2, 1, 0]


def test_members_of_patterns_that_differ_in_few_entries(monkeypatch, blocks):
    """Three patterns interleaved in one batch, differing in one entry each: all 13
    members in one group under the union (the two entries masked), blocks of 8 and 5;
    all bitwise."""
    system = digital_loop(table1_loop("full", inner="damped"))
    variants = [system, _without(system, "A"), _without(system, "Cs")]
    systems = [_perturbed(variants[p], b) for b, p in enumerate(LABELS)]
    assert not _same_pattern([systems[0], systems[1]])
    assert not _same_pattern([systems[0], systems[5]])
    packed = pack(systems)
    (layout, members), = lanes.plan(packed)
    assert members == list(range(13)) and layout.masked == 2
    assert layout.entries == lanes.layout(packed, [0]).entries  # the union is variant 0
    w = _inputs(systems)
    y, _, lost, _ = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(8)), list(range(8, 13))]
    assert [b.key for b in blocks.layouts] == [layout.key] * 2
    assert np.all(lost == -1) and np.all(np.isfinite(y))


def test_members_of_patterns_that_differ_a_lot(monkeypatch, blocks):
    """Patterns that differ in more than MAX_MASKED_SHARE of the union's entries (60 of
    A's coefficients zeroed in one of them): one group, and one kernel, per pattern
    with at least MIN_MEMBERS members, none masked; the small group's members single
    runs; all bitwise."""
    system = digital_loop(table1_loop("full", inner="damped"))
    variants = [system, _without(system, "A", 60), _without(system, "Cs")]
    systems = [_perturbed(variants[p], b) for b, p in enumerate(LABELS)]
    packed = pack(systems)
    union = lanes.layout(packed, range(13))
    assert union.masked == 61 > lanes.MAX_MASKED_SHARE * union.entries
    group = {p: [b for b, q in enumerate(LABELS) if q == p] for p in range(3)}
    planned = lanes.plan(packed)
    assert [m for _, m in planned] == [group[0], group[1]]
    assert all(layout.masked == 0 for layout, _ in planned)
    assert planned[0][0].entries - planned[1][0].entries == 60
    assert lanes.kernel_for(planned[0][0]) is not lanes.kernel_for(planned[1][0])
    w = _inputs(systems)
    y, _, lost, _ = _compare(systems, w, monkeypatch, blocks)
    assert sorted(blocks) == sorted([group[0], group[1]])
    assert [layout.masked for layout in blocks.layouts] == [0, 0]
    assert np.all(lost == -1) and np.all(np.isfinite(y))


def test_the_masked_share_threshold():
    """MAX_MASKED_SHARE of the union's entries masked is one group; one more entry and
    the batch splits into its patterns (and a pattern of fewer than MIN_MEMBERS
    members into single runs)."""
    system = digital_loop(table1_loop("full", inner="damped"))
    entries = lanes.layout(pack([system]), [0]).entries
    limit = int(np.floor(lanes.MAX_MASKED_SHARE * entries))
    for count, merged in ((limit, True), (limit + 1, False)):
        packed = pack([system] * 5 + [_without(system, "A", count)] * 3)
        planned = lanes.plan(packed)
        union = lanes.layout(packed, range(8))
        assert union.masked == count and union.entries == entries
        if merged:
            assert [m for _, m in planned] == [list(range(8))]
            assert planned[0][0].key == union.key
        else:
            assert [m for _, m in planned] == [list(range(5))]
            assert planned[0][0].masked == 0
    assert lanes.plan(pack([system] * (lanes.MIN_MEMBERS - 1))) == []


@pytest.mark.parametrize("doubles", [2, 4, 8])
def test_infinite_and_nan_inputs_on_an_entry_a_lane_lacks(doubles, tmp_path, monkeypatch,
                                                           blocks):
    """Two members without the entries of rate_x (a column of E) and noise_x (one of
    Dq) read +-inf and NaN there: their single runs never touch those inputs, but their
    lanes multiply them by a zero coefficient (0 inf = NaN) — the masks must keep the
    sums' bits. (A sum that is -0.0 cannot be made: every row is summed from +0.0, and
    +0.0 + -0.0 is +0.0 in round to nearest; so without inf or NaN an unmasked add of
    the zero would leave the bits as they are anyway.)"""
    _at_width(doubles, monkeypatch, tmp_path)
    system = digital_loop(table1_loop("full", inner="damped"), DigitalOptions(adc_bits=14))
    rate, noise = system.inputs.index("rate_x"), system.inputs.index("noise_x")
    E, Dq = system.E.copy(), system.Dq.copy()
    assert np.count_nonzero(Dq[:, noise]) == 1 and np.count_nonzero(E[:, rate]) > 0
    for name in ("Ds", "Dy"):  # nothing else reads those inputs
        assert not np.any(getattr(system, name)[:, [rate, noise]])
    E[:, rate], Dq[:, noise] = 0.0, 0.0
    lacking = dataclasses.replace(system, E=E, Dq=Dq)
    odd = (2, 5)
    systems = [_perturbed(lacking if b in odd else system, b) for b in range(8)]
    packed = pack(systems)
    (layout, members), = lanes.plan(packed)
    assert members == list(range(8))
    assert layout.masked == np.count_nonzero(system.E[:, rate]) + 1
    w = _inputs(systems, 1500)
    w[2, 100:, noise] = np.nan
    w[2, 300::7, rate] = np.inf
    w[5, :, rate] = -np.inf
    w[5, ::3, noise] = np.inf
    w[5, 1::3, noise] = np.nan
    # an unmasked add would poison lanes 2 and 5: their coefficient there is zero
    values, masks = lanes.block_arrays(packed, layout, np.arange(8))
    masks = masks.reshape(layout.masked, lanes.LANES)
    assert np.all(masks[:, list(odd)] == 0) and np.all(np.delete(masks, odd, axis=1) == -1)
    with np.errstate(invalid="ignore"):
        assert np.all(np.isnan(0.0 * w[5, :, rate]))
    y, saturated, lost, final = _compare(systems, w, monkeypatch, blocks)
    assert blocks == [list(range(8))] and blocks.layouts[0].masked == layout.masked
    assert np.all(lost == -1) and np.all(np.isfinite(y)) and np.all(np.isfinite(final))
    reference = _batch(systems, w, monkeypatch=monkeypatch, mode="single")
    assert np.array_equal(y.view(np.int64), reference[0].view(np.int64))
    assert np.array_equal(final.view(np.int64), reference[3].view(np.int64))
    # the same inputs on a member that has the entries: NaN from there on, lanes alike
    w[0, 200, noise] = np.nan
    y, _, lost, _ = _compare(systems, w, monkeypatch, blocks)
    assert np.all(np.isnan(y[0, 201:])) and np.all(np.isfinite(y[1:]))


# 7 ---------------------------------------------------------------------------------


def test_fastmath_through_lanes_is_close(monkeypatch, blocks):
    system = digital_loop(table1_loop("full", inner="damped"))
    systems = [_perturbed(system, b) for b in range(8)]
    w = _inputs(systems)
    packed = pack(systems)
    exact = engine_run(packed, w)[0]
    fast, _, lost = engine_run(packed, w, fastmath=True)
    assert len(blocks) == 2 and np.all(lost == -1)
    layout = lanes.layout(packed, range(8))
    assert lanes.kernel_for(layout, fastmath=True) is not lanes.kernel_for(layout)
    assert np.all(np.isfinite(fast))
    scale = np.max(np.abs(exact), axis=1, keepdims=True)  # per member and output
    assert np.all(scale > 0)
    assert np.max(np.abs(fast - exact) / scale) < 1e-9
    # the fast single runs are as close
    monkeypatch.setenv("MESG_ENGINE", "single")
    single_fast = engine_run(packed, w, fastmath=True)[0]
    assert np.max(np.abs(single_fast - exact) / scale) < 1e-9


def test_fastmath_keeps_the_lost_rule(blocks):
    systems = _lost_systems(6)
    w = _inputs(systems, 2000, stimuli=lambda b: {"rate_x": Sine((0.5, 8.0)[b % 2], 5.0)})
    exact = _batch(systems, w)
    fast = _batch(systems, w, fastmath=True)
    assert blocks == [list(range(6))] * 2
    assert np.array_equal(fast[2], exact[2]) and np.sum(exact[2] >= 0) == 3
    _check_lost_rule(*fast)


# 8 ---------------------------------------------------------------------------------


def _layout(systems, members=None):
    packed = pack(systems)
    return lanes.layout(packed, range(packed.batch) if members is None else members)


def _statements(text: str) -> int:
    """The masked additions in a lane source (the macro's definition is not one)."""
    return text.count("MASKED(") - text.count("#define MASKED(")


def test_source_depends_on_the_layout_only():
    system = digital_loop(table1_loop("full", inner="damped"))
    first, other = pack([system]), pack([_perturbed(system, 7)])
    assert not np.array_equal(first.values[3], other.values[3])
    text = lanes.source(lanes.layout(first, [0]))
    assert text == lanes.source(lanes.layout(other, [0]))
    assert lanes.layout(first, [0]).key == lanes.layout(other, [0]).key
    assert f"vector_size({8 * lanes.LANES})" in text and lanes.SYMBOL in text
    assert not any(repr(float(v)) in text for v in first.values[3].ravel()
                   if abs(v) not in (0.0, 1.0))  # no coefficient is written in
    assert lanes.source(_layout([_without(system, "A")])) != text
    assert _statements(text) == 0 and "mk[" not in text


def test_masked_entries_in_the_source_and_the_key():
    """A masked layout writes each entry only some members have through MASKED, one
    mask each; its key is not the unmasked layout's of the same union (nor its
    source), and the key covers which entries are masked."""
    system = digital_loop(table1_loop("full", inner="damped"))
    members = [system, _without(system, "A", 3), system, _without(system, "Cy")]
    packed = pack(members)
    masked, plain = lanes.layout(packed, range(4)), lanes.layout(packed, [0])
    assert masked.masked == 4 and plain.masked == 0 and masked.entries == plain.entries
    for m in range(4):
        for a, b in zip(masked.columns[m], plain.columns[m], strict=True):
            assert np.array_equal(a, b)  # the same union
    assert masked.key != plain.key
    text, plain_text = lanes.source(masked), lanes.source(plain)
    assert _statements(text) == masked.masked and _statements(plain_text) == 0
    assert text.count(" = MASKED(") == masked.masked
    for i in range(masked.masked):
        assert text.count(f"mk[{i}]") == 1
    assert f"mk[{masked.masked}]" not in text
    # other entries masked, the same union: another key
    other = lanes.layout(pack([system, _without(system, "A", 4)]), [0, 1])
    assert other.masked == 4 and other.entries == masked.entries
    assert other.key != masked.key and lanes.source(other) != text
    # the partial rows of a layout are those of ~common within the union
    assert sum(int(p.sum()) for p in masked.partial[3]) == 3
    assert sum(int(p.sum()) for p in masked.partial[2]) == 1


def test_block_arrays():
    """Each entry that differs between members has its LANES values next to each other,
    zero where a member lacks it; an entry all members share has one value, after the
    four matrices' vectors; the masks -1 where the member has the entry, 0 where not,
    (masked * LANES,) int64."""
    from mesg.digital.engine import _work_matrices

    system = digital_loop(table1_loop("inner"))
    variants = [_perturbed(system, 1), _without(_perturbed(system, 2), "A", 2),
                _without(_perturbed(system, 3), "Cs"), _perturbed(system, 4)]
    systems = [variants[b % 4] for b in range(6)]
    packed = pack(systems)
    layout = lanes.layout(packed, range(6))
    assert layout.masked == 3
    lanes_of = np.array([0, 1, 2, 3, 4, 5, 5, 5])  # a padded block, as _run_block's
    values, masks = lanes.block_arrays(packed, layout, lanes_of)
    assert masks.dtype == np.int64 and masks.shape == (layout.masked * lanes.LANES,)
    assert set(np.unique(masks).tolist()) == {-1, 0}
    masks = masks.reshape(layout.masked, lanes.LANES)
    dense = [_work_matrices(systems[b]) for b in lanes_of]
    index = 0
    assert len(values) == 8
    for m in range(4):
        assert values[m].dtype == np.float64 and values[m].flags.c_contiguous
        shared = [layout.is_shared(m, r) for r in range(len(layout.columns[m]))]
        n = sum(int((~one).sum()) for one in shared)
        assert values[m].shape == (n * lanes.LANES,)
        assert values[4 + m].shape == (sum(int(one.sum()) for one in shared),)
        table = values[m].reshape(n, lanes.LANES)
        e = f = 0
        for r, (cols, part) in enumerate(zip(layout.columns[m], layout.partial[m],
                                             strict=True)):
            for col, partial, one in zip(cols, part, shared[r], strict=True):
                expected = np.array([d[m][r, col] for d in dense])
                if one:  # every member has it, with the same value
                    assert not partial and np.all(expected == values[4 + m][f])
                    f += 1
                    continue
                assert np.array_equal(table[e], expected)  # zero where it is lacking
                if partial:
                    assert np.array_equal(masks[index], np.where(expected != 0.0, -1, 0))
                    assert 0 in masks[index] and -1 in masks[index]
                    index += 1
                else:
                    assert np.all(expected != 0.0)
                e += 1
    assert index == layout.masked
    # in matrix order: the Cs entry (in Ms) lacking in lane 2, A's two in lanes 1, 5-7
    assert np.array_equal(masks, [[-1, -1, 0, -1, -1, -1, -1, -1]]
                          + [[-1, 0, -1, -1, -1, 0, 0, 0]] * 2)
    # an unmasked layout: no masks at all
    plain = lanes.layout(packed, [0])
    assert lanes.block_arrays(packed, plain, np.zeros(lanes.LANES, int))[1].size == 0


def test_one_library_per_layout(tmp_path, monkeypatch):
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(lanes, "_LOADED", {})
    system = digital_loop(table1_loop("inner"))
    first = _layout([_perturbed(system, b + 1) for b in range(4)])
    other = _layout([_perturbed(system, b + 5) for b in range(4)])  # the same entries vary
    changed = _layout([_without(system, "A")] * 4)
    masked = _layout([system, _without(system, "A")] * 2)
    assert masked.masked == 1

    def libraries():
        return len(list((tmp_path / "kernels").glob(f"{lanes.SYMBOL}_*.so")))

    kernel = lanes.kernel_for(first)
    assert kernel is not None and lanes.kernel_for(other) is kernel
    assert len(lanes._LOADED) == 1
    assert lanes.kernel_for(changed) not in (None, kernel)
    assert len(lanes._LOADED) == 2  # another key
    assert libraries() == 2
    assert lanes.kernel_for(masked) not in (None, kernel, lanes.kernel_for(changed))
    assert len(lanes._LOADED) == 3 and libraries() == 3  # the union's, masked
    assert lanes.kernel_for(first, fastmath=True) not in (None, kernel)
    assert libraries() == 4
    # a fresh process (an empty table) loads the cached library, builds nothing new
    monkeypatch.setattr(lanes, "_LOADED", {})
    assert lanes.kernel_for(other) is not None
    assert lanes.kernel_for(masked) is not None
    assert libraries() == 4
    # members alike in every entry share all their coefficients: scalars, another source
    alike = _layout([system] * 4)
    assert alike.entries == first.entries and alike.key != first.key
    assert all(one.all() for group in alike.shared for one in group)
    assert lanes.kernel_for(alike) is not None and libraries() == 5


def test_the_engine_switch_is_read_at_each_call(monkeypatch, blocks):
    system = digital_loop(table1_loop("stiffness"))
    packed = pack([system] * 4)
    for mode, lane, single in (("single", False, True), ("ellpack", False, False),
                               ("SINGLE", False, True), ("", True, True)):
        monkeypatch.setenv("MESG_ENGINE", mode)
        assert (lanes.kernel_for(lanes.layout(packed, range(4))) is not None) == lane
        assert (straight.kernel_for(packed) is not None) == single
    w = np.zeros((4, 50, packed.n_w))
    engine_run(packed, w)
    assert blocks == [[0, 1, 2, 3]]
    monkeypatch.setenv("MESG_ENGINE", "single")
    engine_run(packed, w)
    assert blocks == [[0, 1, 2, 3]]


def test_a_failing_lane_build_keeps_the_single_runs(tmp_path, monkeypatch, blocks):
    """The lane kernel cannot be built (the compiler fails): one warning, and the batch
    runs member by member on the single kernels already loaded, with the same results."""
    from mesg.errors import MesgWarning

    system = digital_loop(table1_loop("stiffness", "paper"))
    systems = [_perturbed(system, b) for b in range(5)]
    w = _inputs(systems, 1000)
    expected = _singles(systems, w)
    assert straight.kernel_for(pack(systems)) is not None  # loaded before CC breaks
    monkeypatch.setenv("MESG_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("CC", "false")
    monkeypatch.setattr(lanes, "_LOADED", {})
    monkeypatch.setattr(native, "_NATIVE_TARGETS", {})
    monkeypatch.setattr(native, "_IDENTITY", {})
    with pytest.warns(MesgWarning, match="could not be built.*single-run kernels"):
        got = _batch(systems, w)
    assert blocks == []
    _assert_bitwise(got, expected)


# 9 ---------------------------------------------------------------------------------


def test_a_batch_on_the_thread_pool_equals_the_serial_run(monkeypatch, blocks):
    """35 members x 20000 steps (2^19 steps and more): four blocks and three single runs
    on a pool of two threads equal the serial run and the single runs."""
    import concurrent.futures

    used = []
    real = concurrent.futures.ThreadPoolExecutor

    def spy(*args, **kwargs):
        used.append(kwargs.get("max_workers"))
        return real(*args, **kwargs)

    monkeypatch.setattr(concurrent.futures, "ThreadPoolExecutor", spy)
    monkeypatch.setattr(engine, "_POOLS", ThreadPools("mesg-engine"))
    system = digital_loop(table1_loop("inner"))
    systems = [_perturbed(system, b) for b in range(35)]
    steps = 20000
    assert len(systems) * steps >= 1 << 19
    w = _inputs(systems, steps, stimuli=lambda b: {"rate_x": Sine(0.01 * (1 + b % 5),
                                                                  23.0 + b)})
    monkeypatch.setattr(engine.numba, "get_num_threads", lambda: 2)
    pooled = _batch(systems, w)
    assert used == [2]
    assert sorted(blocks) == [list(range(8 * i, 8 * i + 8)) for i in range(4)]
    monkeypatch.setattr(engine.numba, "get_num_threads", lambda: 1)
    serial = _batch(systems, w)
    assert used == [2]  # no pool the second time
    _assert_bitwise(pooled, serial)
    _assert_bitwise(pooled, _batch(systems, w, monkeypatch=monkeypatch, mode="single"))


def test_a_packed_system_is_read_only():
    """The engine keeps each packed system's lane blocks (coefficients and converter
    limits copied per block): changing the system in place is refused, not half-used."""
    system = digital_loop(table1_loop("inner"))
    packed = pack([system] * 9)
    for array in (*packed.values, *packed.columns, *packed.counts, packed.adc_step,
                  packed.adc_limit, packed.dac_limit, packed.dac_step):
        with pytest.raises(ValueError, match="read-only"):
            array[...] = 0


def test_a_failing_block_leaves_nothing_running(monkeypatch):
    """A block that raises on the pool: run() re-raises only once no other block is
    still writing into the batch's arrays (the ones not started are cancelled)."""
    import threading
    import time

    monkeypatch.setattr(engine, "_POOLS", ThreadPools("mesg-engine"))
    monkeypatch.setattr(engine.numba, "get_num_threads", lambda: 2)
    started, finished, lock = [], [], threading.Lock()
    real = engine._run_block

    def flaky(kernel, arrays, packed, members, *args):
        with lock:
            started.append(members[0])
            first = len(started) == 1
        if first:
            raise RuntimeError("block failed")
        time.sleep(0.3)
        real(kernel, arrays, packed, members, *args)
        with lock:
            finished.append(members[0])

    monkeypatch.setattr(engine, "_run_block", flaky)
    system = digital_loop(table1_loop("inner"))
    systems = [_perturbed(system, b) for b in range(32)]
    w = _inputs(systems, 20000)
    with pytest.raises(RuntimeError, match="block failed"):
        _batch(systems, w)
    assert len(started) >= 2 and sorted(finished) == sorted(started[1:])
