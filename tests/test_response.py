"""The frequency-axis rule (``mesg.response.first_bad_frequency``) against a plain loop
over the points, and the checked constructor the model FRF uses against the ordinary
one."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

import mesg
from mesg.loop.frf import closed_loop_frf
from mesg.response import FrequencyResponse, first_bad_frequency

SPECIAL = [0.0, -0.0, 5e-324, 1.0, 1.0, 2.0, -1.0, math.inf, -math.inf, math.nan, 1e308]


def _first_bad_by_loop(f: list[float]) -> int | None:
    for i, value in enumerate(f):
        if not (math.isfinite(value) and value > 0) or (i and not value > f[i - 1]):
            return i
    return None


@given(st.lists(st.one_of(st.sampled_from(SPECIAL),
                          st.floats(allow_nan=True, allow_infinity=True)), max_size=12))
def test_the_first_bad_point_is_the_loops(values):
    assert first_bad_frequency(np.array(values, dtype=float)) == _first_bad_by_loop(values)


@given(st.lists(st.floats(min_value=1e-300, max_value=1e300), min_size=1, max_size=40,
                unique=True))
def test_a_valid_axis_has_no_bad_point(values):
    f = np.sort(np.array(values))
    assert first_bad_frequency(f) is None
    assert first_bad_frequency(f[::-1]) == (1 if f.size > 1 else None)


def test_the_model_frf_is_what_the_checked_constructor_would_build():
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full"))
    response = closed_loop_frf(loop, np.logspace(-1, 4, 300))
    rebuilt = FrequencyResponse(response.frequency_hz, response.data, response.inputs,
                                response.outputs, response.metadata)
    for name in ("frequency_hz", "data"):
        got, expected = getattr(response, name), getattr(rebuilt, name)
        assert got.dtype == expected.dtype and got.flags.c_contiguous
        assert np.array_equal(got, expected)
    assert (response.inputs, response.outputs, response.metadata) == (
        rebuilt.inputs, rebuilt.outputs, rebuilt.metadata)
