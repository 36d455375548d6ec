"""The small LTI toolkit: connect, margins."""

import numpy as np
import pytest

from mesg.errors import ConfigurationError
from mesg.lti import StateSpaceBlock, connect, disk_margin, siso_margins


def _integrator(inp, out, name):
    return StateSpaceBlock(np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)),
                           np.zeros((1, 1)), (inp,), (out,), (name,))


def test_connect_closes_a_feedback_loop():
    # y = 1/s (r - k y)  =>  y/r = 1/(s + k)
    k = 3.0
    blocks = [StateSpaceBlock.gain(np.array([[1.0, -k]]), ("r", "y"), ("e",)),
              _integrator("e", "y", "int")]
    closed = connect(blocks, ["r"], ["y"])
    s = np.array([1j, 2 + 5j])
    np.testing.assert_allclose(closed.frequency_response(s)[:, 0, 0], 1 / (s + k), rtol=1e-14)


def test_connect_reports_an_unconnected_input():
    with pytest.raises(ConfigurationError, match="'e' is connected to nothing"):
        connect([_integrator("e", "y", "int")], [], ["y"])


def test_connect_reports_a_signal_with_two_sources():
    with pytest.raises(ConfigurationError, match="produced by two blocks"):
        connect([_integrator("a", "y", "i1"), _integrator("a", "y", "i2")], ["a"], ["y"])


def test_connect_reports_a_singular_algebraic_loop():
    blocks = [StateSpaceBlock.gain(np.array([[1.0]]), ("y",), ("e",)),
              StateSpaceBlock.gain(np.array([[1.0]]), ("e",), ("y",))]
    with pytest.raises(ConfigurationError, match="singular algebraic loop"):
        connect(blocks, [], ["y"])


def test_siso_margins_of_a_known_loop():
    # L = 4 / (s (s + 1)(s + 2)): phase crossover at sqrt(2) rad/s where |L| = 4/6.
    def loop(s):
        return 4.0 / (s * (s + 1) * (s + 2))

    margins = siso_margins(loop, 1e-3, 1e2)
    (pc,) = margins.phase_crossings
    assert pc.frequency_hz == pytest.approx(np.sqrt(2) / (2 * np.pi), rel=1e-12)
    assert pc.margin == pytest.approx(-20 * np.log10(4 / 6), rel=1e-12)
    (gc,) = margins.gain_crossings
    w = 2 * np.pi * gc.frequency_hz
    assert abs(loop(np.array([1j * w]))[0]) == pytest.approx(1.0, rel=1e-12)
    expected_pm = 180 + np.degrees(np.angle(loop(np.array([1j * w]))[0]))
    assert gc.margin == pytest.approx(expected_pm, abs=1e-9)


def test_disk_margin_of_a_siso_loop_is_exact():
    # L = 1/s: S - 1/2 = (s - 1)/(2 (s + 1)), |.| = 1/2 everywhere -> alpha = 2.
    f = np.geomspace(1e-3, 1e3, 200)
    L = 1.0 / (2j * np.pi * f)
    margin = disk_margin(f, L[:, None, None])
    assert margin.alpha == pytest.approx(2.0, rel=1e-12)
    assert margin.phase_margin_deg == pytest.approx(90.0, rel=1e-12)
