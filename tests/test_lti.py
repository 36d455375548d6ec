"""The small LTI toolkit: connect, margins."""

import numpy as np
import pytest

from mesg.errors import ConfigurationError
from mesg.lti import Crossing, SisoMargins, StateSpaceBlock, connect, disk_margin, siso_margins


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


# Margin defects, each measured on the code before this suite.

def _negative_stiffness(s):
    return 4 * (1 + 0.5 * s) / ((1 + 0.05 * s) ** 2 * (s**2 - 1))


def test_phase_crossing_at_zero_frequency_is_reported():
    # L(0) = -4: a gain decrease of 12.04 dB closes a pole at s = 0 (was: +24.11 dB only).
    margins = siso_margins(_negative_stiffness, 1e-5, 1e5)
    dc, upper = margins.phase_crossings
    assert dc == Crossing(0.0, pytest.approx(-20 * np.log10(4), rel=1e-15))
    assert abs(_negative_stiffness(np.array([2j * np.pi * upper.frequency_hz]))[0].imag) < 1e-14
    assert margins.gain_margin_db == pytest.approx(-12.0412, abs=1e-4)
    assert margins.downward_gain_margin_db == dc.margin
    assert margins.upward_gain_margin_db == upper.margin == pytest.approx(24.1095, abs=1e-4)


def test_no_crossing_at_zero_frequency_for_a_pole_there_or_a_callable_that_fails():
    integrator = siso_margins(lambda s: 4.0 / (s * (s + 1) * (s + 2)), 1e-3, 1e2)
    assert [c.frequency_hz for c in integrator.phase_crossings] == [
        pytest.approx(np.sqrt(2) / (2 * np.pi), rel=1e-12)]

    def singular_at_zero(s):
        if np.any(s == 0):
            raise np.linalg.LinAlgError("Singular matrix")
        return _negative_stiffness(s)

    nan_at_zero = siso_margins(lambda s: np.where(s == 0, np.nan, _negative_stiffness(s)),
                               1e-5, 1e5)
    for margins in (siso_margins(singular_at_zero, 1e-5, 1e5), nan_at_zero):
        # the band start is examined instead: L(j 2 pi 1e-5) is 2.5e-5 rad off the axis
        assert [c.margin for c in margins.phase_crossings] == [pytest.approx(24.1095, abs=1e-4)]


def test_a_pole_at_z_1_that_rounding_leaves_finite_is_no_crossing_at_zero_frequency():
    """A state-space loop whose A has the eigenvalue 1 only to rounding: L(0) comes out
    -7.6e12, real negative, which read as a crossing would be a 257 dB gain decrease
    (mesg's digital pick-off margin printed 348 dB so). L grows as 1/f towards 0 Hz:
    it is a pole at z = 1, and there is no crossing at 0 Hz; a truly finite L(0) keeps
    its crossing (the test above)."""
    period = 5e-5
    basis = np.array([[1.0, 0.3], [0.7, 1.0]])
    a = basis @ np.diag([1.0, 0.5]) @ np.linalg.inv(basis)
    b, c = np.array([1.0, 0.2]), np.array([0.4, 1.0])

    def loop(s):
        z = np.exp(np.atleast_1d(s) * period)
        return np.array([-1e-3 * (c @ np.linalg.solve(zz * np.eye(2) - a, b)) for zz in z])

    dc = loop(np.zeros(1))[0]
    assert np.isfinite(dc) and dc.real < -1e12 and abs(dc.imag) == 0
    margins = siso_margins(loop, 1e-3, 0.999 / (2 * period), period_s=period)
    assert all(c.frequency_hz > 0 for c in margins.phase_crossings)
    assert margins.downward_gain_margin_db == -np.inf


def _sampled_integrator(s, gain=1.5, period=1e-3):
    return gain / (np.exp(s * period) - 1)


def test_sampled_loop_reports_its_phase_crossing_at_nyquist():
    # K/(z - 1): L(-1) = -K/2 = -0.75, GM = 2.4988 dB at 500 Hz (was: no crossing).
    expected = pytest.approx(20 * np.log10(2 / 1.5), rel=1e-12)
    margins = siso_margins(_sampled_integrator, 1e-2, 500.0, period_s=1e-3)
    assert margins.phase_crossings == (Crossing(500.0, expected),)
    assert margins.upward_gain_margin_db == expected
    assert margins.downward_gain_margin_db == -np.inf
    # as digital.stability calls it, without the period and the band ending just below
    (pc,) = siso_margins(_sampled_integrator, 1e-2, 500.0 * (1 - 1e-9)).phase_crossings
    assert pc.frequency_hz == pytest.approx(500.0, rel=1e-8) and pc.margin == expected
    # a band end within 1e-9 of Nyquist is Nyquist
    (pc,) = siso_margins(_sampled_integrator, 1e-2, 500.0 * (1 + 1e-10),
                         period_s=1e-3).phase_crossings
    assert pc.frequency_hz == 500.0


def test_band_end_creeping_towards_180_deg_is_no_crossing():
    # The phase of (s + 0.1)/(s^2 (s + 1)) tends to -180 deg as 1/omega: 1e-9 rad off at
    # 1e8 Hz, but the curve reaches the axis only at infinity.
    margins = siso_margins(lambda s: (s + 0.1) / (s**2 * (s + 1)), 1e-3, 1e8)
    assert margins.phase_crossings == ()


def test_band_period_and_points_are_checked():
    with pytest.raises(ConfigurationError, match="above the Nyquist frequency 500"):
        siso_margins(_sampled_integrator, 1e-2, 600.0, period_s=1e-3)
    with pytest.raises(ConfigurationError, match="period_s = -0.001"):
        siso_margins(_sampled_integrator, 1e-2, 400.0, period_s=-1e-3)
    with pytest.raises(ConfigurationError, match="need 0 < f_min_hz < f_max_hz"):
        siso_margins(_sampled_integrator, 10.0, 1.0)
    with pytest.raises(ConfigurationError, match="points = 1"):
        siso_margins(_sampled_integrator, 1.0, 10.0, 1)
    with pytest.raises(ConfigurationError, match="finite and non-zero at 0 of the 50"):
        siso_margins(lambda s: np.full(s.shape, np.nan), 1.0, 10.0, 50)


@pytest.mark.parametrize("band", [(1e-5, 1e5), (1e-3, 1e2), (1e-2, 1e3), (1e-4, 1e3)])
def test_pole_on_the_axis_is_no_phase_crossing(band):
    # Im L changes sign through infinity at 1.05 rad/s (was: a phase crossing of -283 dB).
    margins = siso_margins(lambda s: (s + 0.5) / (s * (s**2 + 1.05**2)), *band)
    assert margins.phase_crossings == ()
    assert len(margins.gain_crossings) == 1


def _three_gain_crossings(s):
    # python-control's margin_test.py: phase margins 97.59, -157.78, 134.74 deg.
    return (8.75 * (4 * s**2 + 0.4 * s + 1) / ((100 * s + 1) * (s**2 + 0.22 * s + 1))
            / (s**2 / 10.0**2 + 2 * 0.04 * s / 10.0 + 1))


def test_headline_phase_margin_is_the_smallest_in_magnitude():
    margins = siso_margins(_three_gain_crossings, 1e-4, 1e3)
    assert [c.margin for c in margins.gain_crossings] == [
        pytest.approx(m, abs=1e-4) for m in (97.5940, -157.7845, 134.7326)]
    assert margins.phase_margin_deg == pytest.approx(97.5940, abs=1e-4)  # was -157.8


def test_worst_gain_margins_both_ways():
    margins = SisoMargins((), tuple(Crossing(f, m) for f, m in
                                    ((0.0, -12.0), (3.0, -30.0), (5.0, 8.0), (9.0, 6.5))))
    assert margins.gain_margin_db == 6.5
    assert margins.upward_gain_margin_db == 6.5
    assert margins.downward_gain_margin_db == -12.0
    none = SisoMargins((), ())
    assert np.isnan(none.gain_margin_db) and np.isnan(none.phase_margin_deg)
    assert (none.downward_gain_margin_db, none.upward_gain_margin_db) == (-np.inf, np.inf)


def _resonances(excess: float, count: int = 25, seed: int = 20240611):
    """Loops k H(s) e^{-s tau}, H a zeta = 0.01 resonance, k setting the peak of |L| to
    1 + excess, and the two exact gain crossovers (Hz)."""
    rng = np.random.default_rng(seed)
    zeta = 0.01
    for _ in range(count):
        wn = 2 * np.pi * 10 ** rng.uniform(0.0, 4.0)
        tau = rng.uniform(0.0, 2.0) / wn
        k = (1 + excess) * 2 * zeta * np.sqrt(1 - zeta**2)
        # |L| = 1 where (1 - x)^2 + 4 zeta^2 x = k^2, x = (w/wn)^2
        c = 1 - 2 * zeta**2
        x = c + np.array([-1, 1]) * np.sqrt(c**2 - 1 + k**2)
        yield ((lambda s, wn=wn, tau=tau, k=k:
                k * wn**2 / (s**2 + 2 * zeta * wn * s + wn**2) * np.exp(-s * tau)),
               wn / (2 * np.pi) * np.sqrt(x))


@pytest.mark.slow
@pytest.mark.parametrize("excess", [0.01, 0.002])
def test_narrow_crossing_pairs_of_a_resonance_just_above_0_db(excess):
    # The pair is 0.28 % / 0.13 % apart, under the 0.46 % step of the 4000-point grid
    # over 1e-2..1e6 Hz (was: missed in 8 and 18 of 25 loops).
    found = 0
    for loop, crossovers in _resonances(excess):
        margins = siso_margins(loop, 1e-2, 1e6)
        got = [c.frequency_hz for c in margins.gain_crossings]
        found += len(got) == 2 and np.allclose(got, crossovers, rtol=1e-13, atol=0)
    assert found == 25


def test_disk_margin_skips_points_where_the_loop_is_not_finite():
    # A pole of L on the grid: numpy gives inf+nanj for 1/0j (was: LinAlgError).
    f = np.geomspace(1e-3, 1e3, 1001)
    s = 2j * np.pi * f
    L = 1.0 / (s * (s + 1))
    reference = disk_margin(f, L[:, None, None])
    for bad in (complex(np.inf, np.nan), complex(np.nan, np.nan), np.inf):
        broken = L.copy()
        broken[500] = bad
        assert disk_margin(f, broken[:, None, None]) == reference
    assert disk_margin(f, L) == reference  # (n,) is a SISO loop
    with pytest.raises(ConfigurationError, match="finite at no frequency"):
        disk_margin(f[:2], np.full((2, 1, 1), np.nan))
    with pytest.raises(ConfigurationError, match="shape"):
        disk_margin(f, L[:10, None, None])


def test_disk_margin_is_zero_where_the_closed_loop_has_a_pole_on_the_axis():
    # L = -1 at one frequency: I + L singular, S infinite there (was: LinAlgError).
    f = np.geomspace(1e-3, 1e3, 1001)
    L = 1.0 / (2j * np.pi * f)
    L[300] = -1.0
    margin = disk_margin(f, L[:, None, None])
    assert (margin.alpha, margin.frequency_hz, margin.phase_margin_deg) == (0.0, f[300], 0.0)
    assert margin.gain_margin_db == (0.0, 0.0)
