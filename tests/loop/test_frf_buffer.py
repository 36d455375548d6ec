"""closed_loop_frf's ``out=`` buffer, its serial/parallel drivers and its requested paths
(issue 11, item 5):
the buffer is written and returned as the data, equal to a fresh call's, on the
compiled path and the general one; a wrong buffer is refused; the two drivers give the
same bits on both sides of the threshold; the paths asked for are the whole response's
bits, in the order asked, on every configuration, and the general route's values."""

from __future__ import annotations

import numpy as np
import pytest
from support.table1 import table1_loop

import mesg.loop.frf as frf
from mesg.errors import ConfigurationError
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params import params_from_mapping


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")  # the filter's phase cost
@pytest.mark.parametrize("general", [False, True])
def test_out_is_written_and_returned(general):
    if general:  # an optional block takes the general route
        loop = Loop.build(params_from_mapping({"electronics": {"antialias_hz": 8000.0}}),
                          LoopOptions("full"))
    else:
        loop = table1_loop("full", inner="damped")
    assert frf.has_fast_path(loop) is not general
    f = np.geomspace(0.5, 5e3, 700)
    buffer = np.full((f.size, 6, 4), np.nan + 0j)
    result = closed_loop_frf(loop, f, out=buffer)
    assert result.data is buffer
    assert np.array_equal(buffer, closed_loop_frf(loop, f).data)


@pytest.mark.parametrize("bad", [np.empty((10, 6, 4)), np.empty((11, 6, 4), complex),
                                 np.empty((10, 4, 6), complex),
                                 np.empty((10, 6, 8), complex)[:, :, ::2], [0j] * 240])
def test_a_wrong_buffer_is_refused(bad):
    with pytest.raises(ConfigurationError, match=r"out must be a writeable C-contiguous "
                                                 r"complex128 array of shape \(10, 6, 4\)"):
        closed_loop_frf(table1_loop("full"), np.geomspace(1, 100, 10), out=bad)


@pytest.mark.parametrize("n", [frf.PARALLEL_MIN_POINTS - 1, frf.PARALLEL_MIN_POINTS, 3000])
def test_serial_and_parallel_drivers_agree_bitwise(monkeypatch, n):
    loop = table1_loop("full", inner="damped")
    f = np.geomspace(0.1, 1e4, n)
    first = closed_loop_frf(loop, f).data
    monkeypatch.setattr(frf, "PARALLEL_MIN_POINTS", 1 if n < frf.PARALLEL_MIN_POINTS else 10**9)
    assert np.array_equal(closed_loop_frf(loop, f).data, first)


# --- only the requested paths ---------------------------------------------------------

_SUBSETS = [(("excite_x",), ("pos_y",)), (("rate_x",), ("rate_out_y",)),
            (("rate_y", "excite_x"), ("rate_out_y", "pos_x", "drive_y")),
            (("excite_y", "excite_x", "rate_y", "rate_x"), tuple(reversed(frf.OUTPUTS)))]


@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
@pytest.mark.parametrize("configuration, inner, outer", [
    ("plain", "seed", "paper"), ("stiffness", "seed", "paper"), ("inner", "damped", "paper"),
    ("full", "seed", "paper"), ("full", "damped", "paper"), ("full", "seed", "rigid-body")])
def test_requested_paths_are_the_whole_response_bitwise(configuration, inner, outer,
                                                        formulation):
    loop = table1_loop(configuration, formulation, inner=inner,
                       **({} if outer == "paper" else {"outer": outer}))
    f = np.geomspace(0.1, 1e4, 300)
    whole = closed_loop_frf(loop, f)
    for inputs, outputs in _SUBSETS:
        part = closed_loop_frf(loop, f, inputs=inputs, outputs=outputs)
        assert part.inputs == inputs and part.outputs == outputs
        rows = [frf.OUTPUTS.index(o) for o in outputs]
        cols = [frf.INPUTS.index(i) for i in inputs]
        assert np.array_equal(part.data, whole.data[:, rows][:, :, cols])
        assert np.array_equal(part.path(inputs[0], outputs[0]),
                              whole.path(inputs[0], outputs[0]))


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")
def test_requested_paths_on_the_general_route_and_into_a_buffer():
    loop = Loop.build(params_from_mapping({"electronics": {"antialias_hz": 8000.0}}),
                      LoopOptions("full"))
    assert not frf.has_fast_path(loop)
    f = np.geomspace(0.5, 5e3, 200)
    whole = closed_loop_frf(loop, f)
    buffer = np.empty((f.size, 2, 1), complex)
    part = closed_loop_frf(loop, f, inputs=["rate_x"], outputs=["rate_out_y", "pos_x"],
                           out=buffer)
    assert part.data is buffer
    np.testing.assert_allclose(part.data[:, :, 0], whole.data[:, [5, 0], 0], rtol=1e-12,
                               atol=0)
    with pytest.raises(ConfigurationError, match=r"shape \(200, 6, 1\)"):
        closed_loop_frf(loop, f, inputs=["rate_x"], out=np.empty((f.size, 6, 4), complex))


@pytest.mark.parametrize("inputs, outputs, message", [
    (("excite_z",), None, "inputs = \\['excite_z'\\]: unknown 'excite_z'"),
    ((), None, "inputs = \\[\\]: none given"),
    (None, ("pos_x", "pos_x"), "outputs = \\['pos_x', 'pos_x'\\]: a name repeated"),
])
def test_bad_path_names_are_refused(inputs, outputs, message):
    with pytest.raises(ConfigurationError, match=message):
        closed_loop_frf(table1_loop("full"), np.geomspace(1, 100, 10), inputs=inputs,
                        outputs=outputs)


def test_one_name_as_a_string_is_refused():
    from mesg.errors import ArgumentTypeError

    with pytest.raises(ArgumentTypeError, match="expected a sequence of names"):
        closed_loop_frf(table1_loop("full"), np.geomspace(1, 100, 10), outputs="pos_x")
