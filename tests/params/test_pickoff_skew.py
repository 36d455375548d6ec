"""The pick-off's non-orthogonality (``[electronics] pickoff_skew_rad``): loading, range,
round trip, the pick-off matrix, and the loop that takes the general route with it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mesg.digital.model import DigitalOptions
from mesg.errors import ParameterError
from mesg.guard import loop_stability
from mesg.loop import INPUTS, OUTPUTS, Loop, LoopOptions, closed_loop_frf
from mesg.loop.description import describe, has_fast_path
from mesg.loop.frf import general_frf
from mesg.params import load_params, params_from_mapping

pytestmark = pytest.mark.filterwarnings("error::mesg.errors.MesgWarning")

FREQUENCIES = np.array([0.5, 3.0, 30.0, 300.0, 3000.0])
SKEW = 0.01


def skewed(g: float = SKEW):
    return params_from_mapping({"electronics": {"pickoff_skew_rad": g}})


def test_the_key_loads_from_a_mapping_and_a_file(tmp_path):
    assert skewed().electronics.pickoff_skew_rad == SKEW
    path = tmp_path / "skew.toml"
    path.write_text("# a skewed pick-off\n[electronics]\npickoff_skew_rad = 0.01\n",
                    encoding="utf-8")
    params = load_params(path)
    assert params.electronics.pickoff_skew_rad == 0.01
    assert params.source == str(path)
    # Everything else is Table 1's.
    table1 = load_params()
    assert table1.electronics.pickoff_skew_rad == 0.0
    assert params.plant_vector().tolist() == table1.plant_vector().tolist()
    assert replace(params.electronics, pickoff_skew_rad=0.0) == table1.electronics


@pytest.mark.parametrize("g", [-0.5, -1e-300, 0.0, 0.25, 0.5])
def test_the_range_is_inclusive_and_has_no_tiny_window(g):
    assert skewed(g).electronics.pickoff_skew_rad == g


@pytest.mark.parametrize("g", [0.6, -0.6, 0.5000001, 3.2])
def test_out_of_range_is_refused_naming_the_key(g):
    with pytest.raises(ParameterError) as caught:
        skewed(g)
    message = str(caught.value)
    assert "[electronics] pickoff_skew_rad" in message
    assert repr(g) in message and "out of range" in message
    assert "-0.5" in message and "0.5" in message and "rad" in message


@pytest.mark.parametrize("value", ["0.01", True, [0.01, 0.02], math.nan, math.inf])
def test_a_non_number_is_refused(value):
    with pytest.raises(ParameterError, match=r"\[electronics\] pickoff_skew_rad"):
        params_from_mapping({"electronics": {"pickoff_skew_rad": value}})


def test_out_of_range_in_a_file_gives_the_line(tmp_path):
    path = tmp_path / "skew.toml"
    path.write_text("[electronics]\nKs = 590.0\npickoff_skew_rad = 0.6\n", encoding="utf-8")
    with pytest.raises(ParameterError) as caught:
        load_params(path)
    message = str(caught.value)
    assert message.startswith(f"{path} (line 3): [electronics] pickoff_skew_rad = 0.6")


def test_to_mapping_round_trips_it_and_omits_zero():
    params = skewed(-0.02)
    mapping = params.to_mapping()
    assert mapping["electronics"]["pickoff_skew_rad"] == -0.02
    back = params_from_mapping(mapping)
    assert back.electronics == params.electronics
    assert "pickoff_skew_rad" not in load_params().to_mapping()["electronics"]
    assert "pickoff_skew_rad" not in skewed(0.0).to_mapping()["electronics"]
    # A file applied to a skewed base keeps the base's skew.
    on_base = params_from_mapping({"electronics": {"Ks": 600.0}}, base=mapping)
    assert on_base.electronics.pickoff_skew_rad == -0.02
    assert on_base.electronics.Ks == (600.0, 600.0)


def test_load_params_on_a_skewed_base_keeps_it(tmp_path):
    path = tmp_path / "ks.toml"
    path.write_text("[electronics]\nKs = 600.0\n", encoding="utf-8")
    params = load_params(path, base=skewed(0.03))
    assert params.electronics.pickoff_skew_rad == 0.03
    assert params.electronics.Ks == (600.0, 600.0)


def test_pickoff_matrix():
    e = params_from_mapping({"electronics": {"Ks": [590.0, 610.0],
                                             "pickoff_skew_rad": 0.2}}).electronics
    np.testing.assert_allclose(e.pickoff_matrix(),
                               [[590.0, 0.0], [610.0 * math.sin(0.2), 610.0 * math.cos(0.2)]],
                               rtol=1e-15)
    # pos_y reads Ks_y (cos g theta_y + sin g theta_x): a unit theta_x shows on pos_y.
    assert (e.pickoff_matrix() @ [1.0, 0.0])[1] == pytest.approx(610.0 * math.sin(0.2),
                                                                 rel=1e-15)
    plain = load_params().electronics
    np.testing.assert_array_equal(plain.pickoff_matrix(), np.diag([590.0, 590.0]))
    np.testing.assert_array_equal(skewed(0.0).electronics.pickoff_matrix(), np.diag([590.0] * 2))
    # A negative skew: the sine changes sign, the cosine does not.
    m = skewed(-0.1).electronics.pickoff_matrix()
    assert m[1, 0] == pytest.approx(-590.0 * math.sin(0.1), rel=1e-15)
    assert m[1, 1] == pytest.approx(590.0 * math.cos(0.1), rel=1e-15)


@pytest.mark.parametrize("configuration", ["plain", "stiffness", "inner", "full"])
def test_no_fast_path_with_a_skew(configuration, design):
    options = LoopOptions(configuration)
    assert not has_fast_path(Loop.build(skewed(), options, nominal=load_params(), design=design))
    assert has_fast_path(Loop.build(load_params(), options, design=design))
    assert has_fast_path(Loop.build(skewed(0.0), options, design=design))


@pytest.fixture(scope="module")
def loops(design):
    nominal = load_params()
    options = LoopOptions()
    return (Loop.build(nominal, options, design=design),
            Loop.build(skewed(), options, nominal=nominal, design=design))


def test_stability_of_a_skewed_loop(loops):
    straight, skew = loops
    for options in (None, DigitalOptions()):
        a, b = loop_stability(straight, options), loop_stability(skew, options)
        assert b.verdict == "stable" == a.verdict
        # A 10 mrad skew moves the poles a little, not nowhere.
        assert b.growth == pytest.approx(a.growth, rel=1e-2)
        assert b.growth != a.growth


def test_closed_loop_frf_of_a_skewed_loop_is_the_general_route(loops):
    straight, skew = loops
    frf = closed_loop_frf(skew, FREQUENCIES)
    assert frf.data.shape == (FREQUENCIES.size, len(OUTPUTS), len(INPUTS))
    assert np.all(np.isfinite(frf.data))
    np.testing.assert_array_equal(frf.data, general_frf(skew, FREQUENCIES))
    # The skew changes the rate and position blocks by about its size where the loop's
    # gain has rolled off (3 kHz), by far less where the loop's gain suppresses it.
    reference = closed_loop_frf(straight, FREQUENCIES).data
    for rows, cols in ((slice(4, 6), slice(0, 2)), (slice(0, 2), slice(2, 4))):
        a, b = reference[:, rows, cols], frf.data[:, rows, cols]
        change = np.abs(b - a).max(axis=(1, 2)) / np.abs(a).max(axis=(1, 2))
        assert 0.1 * SKEW < change[-1] < 10 * SKEW
        assert 0 < change[0] < 1e-3 * SKEW
        assert np.all(np.diff(change) > 0)


def test_the_skew_enters_at_the_pickoff(loops):
    """pos = S theta for every input, S = pickoff_matrix() of the true set."""
    _, skew = loops
    signals = ("theta_x", "theta_y", "pos_x", "pos_y")
    response = describe(skew).frequency_response(FREQUENCIES, INPUTS, signals)
    S = skew.plant.electronics.pickoff_matrix()
    np.testing.assert_allclose(response[:, 2:4], S @ response[:, 0:2], rtol=1e-13,
                               atol=1e-13 * np.abs(response[:, 2:4]).max())
    # And the x pick-off does not see theta_y, the y one sees theta_x.
    assert S[0, 1] == 0.0 and S[1, 0] > 0.0


def test_a_zero_skew_is_bitwise_no_key(design):
    nominal = load_params()
    for options in (LoopOptions(), LoopOptions("inner", inner="seed"), LoopOptions("plain")):
        without = Loop.build(nominal, options, design=design)
        zero = Loop.build(skewed(0.0), options, nominal=nominal, design=design)
        negative = Loop.build(skewed(-0.0), options, nominal=nominal, design=design)
        a = closed_loop_frf(without, FREQUENCIES).data
        assert np.array_equal(a, closed_loop_frf(zero, FREQUENCIES).data)
        assert np.array_equal(a, closed_loop_frf(negative, FREQUENCIES).data)
        assert loop_stability(zero) == loop_stability(without)
