"""One fixed design against a batch of true plants (mesg.tolerance.evaluate): the batched
FRFs against closed_loop_frf of each sample's own loop (fast path and, with a pick-off
skew, the general route), the mount misalignment, the batched stability against
mesg.guard.loop_stability in both domains, and the metric helpers against
mesg.response."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

import mesg.response as response
from mesg.digital.model import DigitalOptions
from mesg.guard import loop_stability
from mesg.loop import INPUTS, OUTPUTS, Loop, LoopOptions, closed_loop_frf
from mesg.loop.description import has_fast_path
from mesg.params import params_from_mapping
from mesg.params.model import H_SPIN, JE_X, JE_Y, KV_X, KV_Y
from mesg.response import FrequencyResponse
from mesg.tolerance.evaluate import (
    MARGINAL,
    STABLE,
    STATES,
    UNSTABLE,
    frf_batch,
    position_attenuation_db,
    position_coupling_db,
    prepare,
    rate_coupling_db,
    sensing_gain,
    stability_batch,
)
from mesg.tolerance.sampling import Plants

# Below, at and above the crossover; 400 Hz is the nutation frequency of Table 1.
FREQUENCIES = np.array([0.3, 1.0, 7.0, 60.0, 400.0, 2500.0])

OPTIONS = {
    "default": LoopOptions(),
    "seed-D": LoopOptions(inner="seed"),
    "paper-seed-D": LoopOptions(formulation="paper", inner="seed"),
    "rigid-body-O": LoopOptions(outer="rigid-body", outer_damping=0.3),
    "inner": LoopOptions("inner"),
    "stiffness-k0.7": LoopOptions("stiffness", stiffness_comp=0.7),
    "plain": LoopOptions("plain"),
}


def true_params(p, v, skew: float | None = None):
    """The parameter set whose plant vector is ``v`` (and pick-off skew ``skew``)."""
    rot = replace(p.rotor, Je=tuple(v[0:2]), C=tuple(v[2:4]), lam=tuple(v[4:6]),
                  H=float(v[6]))
    el = replace(p.electronics, Kv=tuple(v[7:9]), Ka=tuple(v[9:11]), Ks=tuple(v[11:13]),
                 Kn=tuple(v[13:15]))
    if skew is not None:
        el = replace(el, pickoff_skew_rad=float(skew))
    return replace(p, rotor=rot, electronics=el)


def perturbed(p, n: int, seed: int, spread: float = 0.03) -> np.ndarray:
    """The nominal vector and n - 1 with random relative errors on every entry."""
    rng = np.random.default_rng(seed)
    q = p.plant_vector()
    return np.vstack([q, q * (1.0 + spread * rng.uniform(-1.0, 1.0, (n - 1, q.size)))])


def rel_block(measured: np.ndarray, expected: np.ndarray) -> float:
    """Largest error of (nf, 2, 2) blocks relative to each block's largest |.|."""
    scale = np.abs(expected).max(axis=(-2, -1), keepdims=True)
    return float(np.max(np.abs(measured - expected) / scale))


def sample_loop(loop: Loop, v, skew: float | None = None, **options) -> Loop:
    built = Loop.build(true_params(loop.nominal, v, skew), loop.options,
                       nominal=loop.nominal, design=loop.design)
    return built.with_options(**options) if options else built


@pytest.fixture(scope="module")
def loops(table1, design):
    return {name: Loop.build(table1, options, design=design)
            for name, options in OPTIONS.items()}


@pytest.fixture(scope="module")
def designs(loops):
    return {name: prepare(loop, DigitalOptions(), FREQUENCIES) for name, loop in loops.items()}


# -- prepare --------------------------------------------------------------------------

def test_prepare_holds_the_design_at_the_frequencies(loops, designs):
    d = designs["default"]
    np.testing.assert_array_equal(d.frequencies_hz, FREQUENCIES)
    np.testing.assert_allclose(d.s, 2j * np.pi * FREQUENCIES, rtol=1e-15)
    assert d.has_inner and not designs["stiffness-k0.7"].has_inner
    np.testing.assert_array_equal(d.nominal_vector, loops["default"].nominal.plant_vector())
    # No D and no O: identity blocks.
    eye = np.broadcast_to(np.eye(2), (FREQUENCIES.size, 2, 2))
    np.testing.assert_array_equal(designs["plain"].inner, eye)
    np.testing.assert_array_equal(designs["inner"].outer, eye)
    assert not np.allclose(d.inner, eye) and not np.allclose(d.outer, eye)
    np.testing.assert_allclose(designs["stiffness-k0.7"].stiffness,
                               0.7 * np.array(designs["default"].stiffness), rtol=1e-15)
    np.testing.assert_array_equal(designs["plain"].stiffness, [0.0, 0.0])
    # Gc from the controller's zeros, poles and gain.
    c = loops["default"].design.controller
    s = d.s[2]
    assert d.gc[2] == pytest.approx(c.gain * np.prod(s - c.zeros) / np.prod(s - c.poles),
                                    rel=1e-13)


def test_empty_frequencies_and_empty_batch(loops, table1):
    d = prepare(loops["default"], DigitalOptions(), np.array([]))
    plants = Plants(perturbed(table1, 3, 0), np.zeros(3), np.zeros(3))
    frf = frf_batch(d, plants)
    assert frf.rate_out.shape == frf.pos.shape == frf.pos_plain.shape == (3, 0, 2, 2)
    assert stability_batch(d, plants).continuous.tolist() == [STABLE] * 3
    empty = Plants(np.zeros((0, 15)), np.zeros(0), np.zeros(0))
    full = prepare(loops["default"], DigitalOptions(), FREQUENCIES)
    assert frf_batch(full, empty).rate_out.shape == (0, FREQUENCIES.size, 2, 2)
    result = stability_batch(full, empty)
    assert result.continuous.shape == result.max_real.shape == (0,)


# -- FRFs -----------------------------------------------------------------------------

@pytest.mark.parametrize("name", list(OPTIONS))
def test_frf_batch_equals_each_samples_closed_loop_frf(name, loops, designs, table1):
    loop, design = loops[name], designs[name]
    vectors = perturbed(table1, 6, seed=sum(map(ord, name)))
    frf = frf_batch(design, Plants(vectors, np.zeros(6), np.zeros(6)))
    for i, v in enumerate(vectors):
        true = sample_loop(loop, v)
        assert has_fast_path(true)
        data = closed_loop_frf(true, FREQUENCIES).data
        assert rel_block(frf.rate_out[i], data[:, 4:6, 0:2]) < 1e-12
        assert rel_block(frf.pos[i], data[:, 0:2, 2:4]) < 1e-12
        if design.has_inner:
            plain = closed_loop_frf(true.with_options(configuration="stiffness"),
                                    FREQUENCIES).data
            assert rel_block(frf.pos_plain[i], plain[:, 0:2, 2:4]) < 1e-12
        else:
            np.testing.assert_array_equal(frf.pos_plain[i], 0.0)
    # The samples differ from each other (the check is not of one loop six times).
    assert rel_block(frf.rate_out[1], frf.rate_out[0]) > 1e-3


@pytest.mark.parametrize("name", ["default", "seed-D", "paper-seed-D", "rigid-body-O",
                                  "stiffness-k0.7"])
def test_frf_batch_with_a_pickoff_skew_equals_the_general_route(name, loops, designs,
                                                                 table1):
    loop, design = loops[name], designs[name]
    vectors = perturbed(table1, 4, seed=7)
    skew = np.array([0.01, -0.02, 0.3, -0.5])
    frf = frf_batch(design, Plants(vectors, skew, np.zeros(4)))
    straight = frf_batch(design, Plants(vectors, np.zeros(4), np.zeros(4)))
    for i, v in enumerate(vectors):
        true = sample_loop(loop, v, skew[i])
        assert not has_fast_path(true)  # closed_loop_frf: describe(...).frequency_response
        data = closed_loop_frf(true, FREQUENCIES).data
        assert rel_block(frf.rate_out[i], data[:, 4:6, 0:2]) < 1e-9
        assert rel_block(frf.pos[i], data[:, 0:2, 2:4]) < 1e-9
        if design.has_inner:
            plain = closed_loop_frf(true.with_options(configuration="stiffness"),
                                    FREQUENCIES).data
            assert rel_block(frf.pos_plain[i], plain[:, 0:2, 2:4]) < 1e-9
        # The skew changes the response, by about its own size at least.
        assert rel_block(frf.pos[i], straight.pos[i]) > 0.1 * abs(skew[i])


@pytest.mark.parametrize("name", ["default", "paper-seed-D", "stiffness-k0.7"])
def test_misalignment_rotates_the_rate_input(name, designs, table1):
    design = designs[name]
    vectors = perturbed(table1, 4, seed=3)
    a = np.array([0.01, -0.2, 1.0, np.pi / 2])
    base = frf_batch(design, Plants(vectors, np.zeros(4), np.zeros(4)))
    turned = frf_batch(design, Plants(vectors, np.zeros(4), a))
    for i in range(4):
        R = np.array([[np.cos(a[i]), -np.sin(a[i])], [np.sin(a[i]), np.cos(a[i])]])
        assert rel_block(turned.rate_out[i], base.rate_out[i] @ R) < 1e-14
    # A quarter turn: a rate about x is seen as a rate about y.
    np.testing.assert_allclose(turned.rate_out[3][..., 0], base.rate_out[3][..., 1],
                               rtol=1e-14, atol=1e-14 * np.abs(base.rate_out[3]).max())
    # The position paths do not see the platform's rate.
    np.testing.assert_array_equal(turned.pos, base.pos)
    np.testing.assert_array_equal(turned.pos_plain, base.pos_plain)


def test_misalignment_and_skew_together(loops, designs, table1):
    loop, design = loops["default"], designs["default"]
    vectors = perturbed(table1, 3, seed=11)
    skew, a = np.array([0.02, -0.01, 0.05]), np.array([0.3, -0.1, 0.02])
    frf = frf_batch(design, Plants(vectors, skew, a))
    for i, v in enumerate(vectors):
        data = closed_loop_frf(sample_loop(loop, v, skew[i]), FREQUENCIES).data
        R = np.array([[np.cos(a[i]), -np.sin(a[i])], [np.sin(a[i]), np.cos(a[i])]])
        assert rel_block(frf.rate_out[i], data[:, 4:6, 0:2] @ R) < 1e-9


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")
def test_frf_batch_with_an_antialias_filter_equals_closed_loop_frf():
    """The ADC reads the pick-off through the filter: the batch solve takes h S for S,
    against the description's general route on the same (perturbed, skewed) loops."""
    nominal = params_from_mapping({"electronics": {"antialias_hz": 5000.0}})
    loop = Loop.build(nominal)
    design = prepare(loop, DigitalOptions(), FREQUENCIES)
    vectors = perturbed(nominal, 3, seed=9)
    skew = np.array([0.0, 0.01, -0.02])
    frf = frf_batch(design, Plants(vectors, skew, np.zeros(3)))
    for i, v in enumerate(vectors):
        true = sample_loop(loop, v, skew=skew[i])
        data = closed_loop_frf(true, FREQUENCIES).data
        assert rel_block(frf.rate_out[i], data[:, 4:6, 0:2]) < 1e-9
        assert rel_block(frf.pos[i], data[:, 0:2, 2:4]) < 1e-9


# -- stability ------------------------------------------------------------------------

def check_stability(loop: Loop, design, vectors, skew=None, digital=None):
    n = len(vectors)
    skew = np.zeros(n) if skew is None else np.asarray(skew)
    digital = DigitalOptions() if digital is None else digital
    result = stability_batch(design, Plants(vectors, skew, np.zeros(n)))
    verdicts = []
    for i, v in enumerate(vectors):
        true = sample_loop(loop, v, skew[i])
        continuous = loop_stability(true)
        sampled = loop_stability(true, digital)
        assert STATES[result.continuous[i]] == continuous.verdict, i
        assert STATES[result.digital[i]] == sampled.verdict, i
        assert result.max_real[i] == pytest.approx(continuous.growth, rel=1e-9), i
        assert result.max_abs_z[i] == pytest.approx(sampled.growth, rel=1e-9), i
        verdicts.append((continuous.verdict, sampled.verdict))
    return verdicts


def scaled(table1, changes: dict[int, float]) -> np.ndarray:
    v = table1.plant_vector().copy()
    for index, factor in changes.items():
        v[index] *= factor
    return v


#: With the seed's D (exact cancellations) these errors destabilise the loop: Je + 5 %
#: with H - 5 % in both domains, Je + 5 % with Kv - 5 % the continuous loop only.
UNSTABLE_SEED_D = {
    "Je+5%,H-5%": {JE_X: 1.05, JE_Y: 1.05, H_SPIN: 0.95},
    "Je+5%,Kv-5%": {JE_X: 1.05, JE_Y: 1.05, KV_X: 0.95, KV_Y: 0.95},
    "H-5%": {H_SPIN: 0.95},
}


@pytest.mark.parametrize("name", ["default", "seed-D", "paper-seed-D", "rigid-body-O",
                                  "inner", "stiffness-k0.7"])
def test_stability_batch_agrees_with_loop_stability(name, loops, designs, table1):
    vectors = np.vstack([perturbed(table1, 4, seed=5)]
                        + [scaled(table1, c) for c in UNSTABLE_SEED_D.values()])
    verdicts = check_stability(loops[name], designs[name], vectors)
    if name in ("seed-D", "paper-seed-D"):
        assert verdicts[4] == ("unstable", "unstable")
        assert verdicts[5] == ("unstable", "stable")
        assert verdicts[6] == ("stable", "stable")


def test_stability_batch_agrees_with_a_skew(loops, designs, table1):
    vectors = perturbed(table1, 4, seed=9)
    verdicts = check_stability(loops["seed-D"], designs["seed-D"], vectors,
                               skew=[0.01, -0.05, 0.3, 0.5])
    assert ("stable", "stable") in verdicts


@pytest.mark.parametrize("method", ["zoh", "matched"])
def test_digital_stability_with_other_methods(method, loops, table1):
    loop = loops["seed-D"]
    digital = DigitalOptions(method=method)
    design = prepare(loop, digital, FREQUENCIES)
    vectors = np.vstack([perturbed(table1, 2, seed=1), scaled(table1, UNSTABLE_SEED_D["H-5%"])])
    verdicts = check_stability(loop, design, vectors, digital=digital)
    # The seed's D discretised by zoh or matched is already unstable on the nominal set.
    assert verdicts[0] == ("stable", "unstable")


def test_the_undamped_rigid_body_outer_decoupler(loops, table1, design):
    """O sits outside the feedback, the same for every sample: its own poles are checked
    once and join each sample's verdict. With outer_damping = 0 (O's nutation poles on
    the imaginary axis) every sample is marginal in both domains, as loop_stability says;
    the growth is the larger of the feedback loop's and O's own (0 rad/s, |z| = 1)."""
    loop = Loop.build(table1, LoopOptions(outer="rigid-body", outer_damping=0.0),
                      design=design)
    assert loop_stability(loop).verdict == "marginal"
    assert loop_stability(loop, DigitalOptions()).verdict == "marginal"
    d = prepare(loop, DigitalOptions(), FREQUENCIES)
    vectors = perturbed(table1, 3, seed=2)
    result = stability_batch(d, Plants(vectors, np.zeros(3), np.zeros(3)))
    assert result.continuous.tolist() == [MARGINAL] * 3
    assert result.digital.tolist() == [MARGINAL] * 3
    assert d.outer_continuous[0] == MARGINAL and d.outer_digital[0] == MARGINAL
    for i, v in enumerate(vectors):
        without_o = sample_loop(loop, v, configuration="inner")
        assert loop_stability(without_o).growth < -1.0  # the feedback loop is stable
        assert abs(result.max_real[i]) < 1e-9
        assert result.max_abs_z[i] == pytest.approx(
            loop_stability(sample_loop(loop, v), DigitalOptions()).growth, abs=1e-12)
        with_o = sample_loop(loop, v)
        assert loop_stability(with_o).verdict == "marginal"
        assert abs(loop_stability(with_o).growth) < 1e-9


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered in divide:RuntimeWarning")
@pytest.mark.parametrize(("delay", "rate", "expected"), [
    (1.25, 20000.0, "unstable"),  # a whole sample and a quarter
    (1.0, 20000.0, "unstable"),   # a whole sample, no fraction
    (0.25, 20000.0, "stable"),
    (0.0, 20000.0, "stable"),
    (1.25, 80000.0, "stable"),    # the same delay in samples, a quarter of it in time
    (2.0, 80000.0, "stable"),
])
def test_digital_stability_with_antialias_filter_and_delay(delay, rate, expected):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        nominal = params_from_mapping({"electronics": {
            "antialias_hz": 5000.0, "compute_delay_samples": delay, "sample_rate_hz": rate}})
    options = LoopOptions(inner="seed")
    loop = Loop.build(nominal, options)
    for digital in (DigitalOptions(), DigitalOptions(method="zoh")):
        design = prepare(loop, digital, FREQUENCIES)
        assert design.antialias_hz == 5000.0
        vectors = perturbed(nominal, 3, seed=4)
        verdicts = check_stability(loop, design, vectors, skew=[0.0, 0.02, -0.01],
                                   digital=digital)
        if digital.method.value == "tustin":
            assert verdicts[0] == ("stable", expected)


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")
def test_whole_sample_delay_gives_no_runtime_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        nominal = params_from_mapping({"electronics": {"compute_delay_samples": 1.0}})
    loop = Loop.build(nominal)
    design = prepare(loop, DigitalOptions(), FREQUENCIES)
    plants = Plants(nominal.plant_vector()[None], np.zeros(1), np.zeros(1))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        result = stability_batch(design, plants)
    assert STATES[result.digital[0]] == loop_stability(loop, DigitalOptions()).verdict


def test_verdict_codes():
    assert STATES[STABLE] == "stable" and STATES[MARGINAL] == "marginal"
    assert STATES[UNSTABLE] == "unstable"


# -- metric helpers -------------------------------------------------------------------

def _swapped(frf: FrequencyResponse) -> FrequencyResponse:
    """The same data with the x and y names exchanged: mesg.response's x-input metrics
    of it are the y input's."""
    def swap(name: str) -> str:
        return name[:-1] + {"x": "y", "y": "x"}[name[-1]]

    return FrequencyResponse(frf.frequency_hz, frf.data, tuple(map(swap, frf.inputs)),
                             tuple(map(swap, frf.outputs)))


@pytest.fixture(scope="module")
def anisotropic(table1, design):
    """A full loop and its loop without D on a true plant that differs from the nominal
    per axis (so that the x and y inputs' metrics differ)."""
    v = scaled(table1, {JE_X: 1.03, JE_Y: 0.98, KV_Y: 1.04, H_SPIN: 1.01})
    loop = Loop.build(table1, LoopOptions(), design=design)
    true = sample_loop(loop, v)
    full = closed_loop_frf(true, FREQUENCIES)
    plain = closed_loop_frf(true.with_options(configuration="stiffness"), FREQUENCIES)
    assert full.inputs == INPUTS and full.outputs == OUTPUTS
    return full, plain


def test_rate_coupling_db_is_the_worse_axis_of_mesg_response(anisotropic):
    full, _ = anisotropic
    block = full.data[:, 4:6, 0:2]
    x_only = block.copy()
    x_only[:, 1, 1] = 0.0  # the y input's ratio at -inf dB
    np.testing.assert_allclose(rate_coupling_db(x_only), response.rate_coupling_db(full),
                               rtol=0, atol=1e-12)
    x_db, y_db = response.rate_coupling_db(full), response.rate_coupling_db(_swapped(full))
    assert np.max(np.abs(x_db - y_db)) > 0.1  # the axes do differ
    np.testing.assert_allclose(rate_coupling_db(block), np.maximum(x_db, y_db), rtol=0,
                               atol=1e-12)


def test_position_coupling_db_is_the_worse_axis_of_mesg_response(anisotropic):
    full, _ = anisotropic
    block = full.data[:, 0:2, 2:4]
    x_only = block.copy()
    x_only[:, 0, 1] = 0.0
    np.testing.assert_allclose(position_coupling_db(x_only),
                               response.position_coupling_db(full), rtol=0, atol=1e-12)
    x_db = response.position_coupling_db(full)
    y_db = response.position_coupling_db(_swapped(full))
    assert np.max(np.abs(x_db - y_db)) > 0.1
    np.testing.assert_allclose(position_coupling_db(block), np.maximum(x_db, y_db), rtol=0,
                               atol=1e-12)


def test_position_attenuation_db_is_the_worse_axis_of_mesg_response(anisotropic):
    full, plain = anisotropic
    with_d, without_d = full.data[:, 0:2, 2:4], plain.data[:, 0:2, 2:4]
    huge = without_d.copy()
    huge[:, 0, 1] *= 1e6  # the y input's attenuation far above the x input's
    np.testing.assert_allclose(position_attenuation_db(huge, with_d),
                               response.position_attenuation_db(plain, full), rtol=0,
                               atol=1e-12)
    x_db = response.position_attenuation_db(plain, full)
    y_db = response.position_attenuation_db(_swapped(plain), _swapped(full))
    assert np.max(np.abs(x_db - y_db)) > 0.1
    np.testing.assert_allclose(position_attenuation_db(without_d, with_d),
                               np.minimum(x_db, y_db), rtol=0, atol=1e-12)
    assert np.all(x_db > 0)  # D does attenuate the cross-axis path


def test_sensing_gain_is_the_sensing_outputs_magnitude(anisotropic):
    full, _ = anisotropic
    gain = sensing_gain(full.data[:, 4:6, 0:2])
    assert gain.shape == (FREQUENCIES.size, 2)
    np.testing.assert_array_equal(gain[:, 0], np.abs(full.path("rate_x", "rate_out_y")))
    np.testing.assert_array_equal(gain[:, 1], np.abs(full.path("rate_y", "rate_out_x")))
    # The sensing output dominates the cross-axis one (the coupling is negative dB).
    assert np.all(rate_coupling_db(full.data[:, 4:6, 0:2])[:3] < -20.0)


def test_metric_helpers_on_the_batch_equal_them_on_closed_loop_frf(loops, designs, table1):
    """The helpers read the batch's (n, nf, 2, 2) arrays the same way: the batch's
    metrics equal mesg.response's of each sample's closed_loop_frf (x input)."""
    loop, design = loops["default"], designs["default"]
    vectors = perturbed(table1, 4, seed=13)
    frf = frf_batch(design, Plants(vectors, np.zeros(4), np.zeros(4)))
    rate = rate_coupling_db(frf.rate_out)
    attenuation = position_attenuation_db(frf.pos_plain, frf.pos)
    assert rate.shape == attenuation.shape == (4, FREQUENCIES.size)
    for i, v in enumerate(vectors):
        true = sample_loop(loop, v)
        full = closed_loop_frf(true, FREQUENCIES)
        plain = closed_loop_frf(true.with_options(configuration="stiffness"), FREQUENCIES)
        # dB of paths up to 150 dB below their block's largest: to 1e-6 dB.
        assert np.all(rate[i] >= response.rate_coupling_db(full) - 1e-6)
        assert np.all(attenuation[i] <= response.position_attenuation_db(plain, full) + 1e-6)
        np.testing.assert_allclose(
            attenuation[i], np.minimum(response.position_attenuation_db(plain, full),
                                       response.position_attenuation_db(_swapped(plain),
                                                                        _swapped(full))),
            rtol=0, atol=1e-6)
        np.testing.assert_allclose(sensing_gain(frf.rate_out[i])[:, 0],
                                   np.abs(full.path("rate_x", "rate_out_y")), rtol=1e-12)
        np.testing.assert_allclose(
            rate[i], np.maximum(response.rate_coupling_db(full),
                                response.rate_coupling_db(_swapped(full))), rtol=0, atol=1e-6)
