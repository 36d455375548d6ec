"""closed_loop_frf's ``out=`` buffer and its serial/parallel drivers (issue 11, item 5):
the buffer is written and returned as the data, equal to a fresh call's, on the
compiled path and the general one; a wrong buffer is refused; the two drivers give the
same bits on both sides of the threshold."""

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
