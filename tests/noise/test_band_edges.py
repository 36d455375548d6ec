"""mesg.noise.merit.band_edges on synthetic responses whose -3 dB features are known in
closed form (the gyro loops' are tests/noise/test_merit.py).

Each response is a product of second-order sections of s = j 2 pi f:

* a notch N = (s^2 + 2 zeta_z w0 s + w0^2) / (s^2 + 2 zeta_p w0 s + w0^2), whose squared
  magnitude in v = (f / f0)^2 is ((1 - v)^2 + 4 zeta_z^2 v) / ((1 - v)^2 + 4 zeta_p^2 v);
* a low-pass L = wc^2 / (s^2 + 2 zeta wc s + wc^2), |L|^2 = 1 / ((1 - w)^2 + 4 zeta^2 w),
  w = (f / fc)^2.

|H / H(1 Hz)|^2 = 1/2 is then a polynomial equation in f^2, and so is d|H|^2 / d(f^2) = 0:
the crossings, the notch's minimum and the peak are the polynomial's real roots (and for
the notch alone and the resonant low-pass alone a quadratic's, written out). The
response is handed to band_edges with the search grid of its own poles and zeros.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from mesg.noise.datasheet import notch_rows, response_rows
from mesg.noise.merit import (
    NOTCH_MAX_WIDTH,
    BandEdges,
    Notch,
    _siso_zeros,
    band_edges,
    rate_response,
    search_grid,
)

TOP_HZ = 1e5
REF_HZ = 1.0
#: f^2 is scaled by this (Hz^2) to keep the polynomials' coefficients near 1.
SCALE_HZ = 1000.0


@dataclasses.dataclass(frozen=True)
class Section:
    """A second-order section: a notch (zeta_zero set) or a low-pass (zeta_zero None)."""

    f_hz: float
    zeta: float
    zeta_zero: float | None = None

    def value(self, f):
        s, w0 = 2j * np.pi * np.asarray(f, dtype=float), 2 * np.pi * self.f_hz
        den = s**2 + 2 * self.zeta * w0 * s + w0**2
        if self.zeta_zero is None:
            return w0**2 / den
        return (s**2 + 2 * self.zeta_zero * w0 * s + w0**2) / den

    def power(self) -> tuple[Polynomial, Polynomial]:
        """(numerator, denominator) of |value|^2 as polynomials in u = (f / SCALE_HZ)^2."""
        a = (SCALE_HZ / self.f_hz) ** 2      # v = a u

        def quadratic(zeta):
            return Polynomial([1.0, 4 * zeta**2 * a - 2 * a, a**2])   # (1 - v)^2 + 4 zeta^2 v
        if self.zeta_zero is None:
            return Polynomial([1.0]), quadratic(self.zeta)
        return quadratic(self.zeta_zero), quadratic(self.zeta)

    def roots(self) -> np.ndarray:
        w0 = 2 * np.pi * self.f_hz
        out = [w0 * (-self.zeta + 1j * math.sqrt(1 - self.zeta**2))]
        if self.zeta_zero is not None:
            out.append(w0 * (-self.zeta_zero + 1j * math.sqrt(1 - self.zeta_zero**2)))
        return np.array(out + [np.conj(r) for r in out])


def _response(sections):
    def h(f):
        out = np.ones(np.size(f), dtype=complex)
        for section in sections:
            out = out * section.value(f)
        return out
    return h


def _power(sections) -> tuple[Polynomial, Polynomial]:
    p, q = Polynomial([1.0]), Polynomial([1.0])
    for section in sections:
        num, den = section.power()
        p, q = p * num, q * den
    return p, q


def _real_roots_hz(poly: Polynomial, lo_hz: float, hi_hz: float) -> np.ndarray:
    """The real roots u of ``poly`` as f = SCALE_HZ sqrt(u) within (lo, hi), polished by
    Newton's method on the polynomial."""
    roots = poly.roots()
    u = np.sort(roots[np.abs(roots.imag) <= 1e-9 * np.abs(roots)].real)
    d = poly.deriv()
    for _ in range(3):
        u = u - poly(u) / d(u)
    f = SCALE_HZ * np.sqrt(u[u > 0])
    return f[(f > lo_hz) & (f < hi_hz)]


def _closed_form(sections):
    """The -3 dB crossings (ascending) and the extrema of |H|^2 (ascending) of the
    product, Hz, from the polynomials, and |H / H(1 Hz)| as a function of f."""
    p, q = _power(sections)
    u_ref = (REF_HZ / SCALE_HZ) ** 2
    ref = p(u_ref) / q(u_ref)
    crossings = _real_roots_hz(2 * p - ref * q, REF_HZ, TOP_HZ)
    extrema = _real_roots_hz(p.deriv() * q - p * q.deriv(), REF_HZ, TOP_HZ)

    def gain(f):
        u = (np.asarray(f, dtype=float) / SCALE_HZ) ** 2
        return np.sqrt(p(u) / q(u) / ref)
    return crossings, extrema, gain


def _edges(sections, nutation_hz=math.nan) -> BandEdges:
    h = _response(sections)
    ref = h(np.array([REF_HZ]))[0]
    grid = search_grid(np.concatenate([s.roots() for s in sections]), TOP_HZ)
    return band_edges(lambda f: h(f) / ref, grid, nutation_hz)


NOTCH = Section(400.0, 0.01, 0.001)           # 20 dB deep, 8 Hz wide
LOW_PASS = Section(2000.0, 0.5)               # a 1.25 dB peak at 1414 Hz
REL = 1e-9


# --------------------------------------------------------------------------------------
# The notch alone, the resonant low-pass alone: quadratics
# --------------------------------------------------------------------------------------

def test_notch_alone_edges_by_the_quadratic():
    """|N/N(1 Hz)|^2 = 1/2 with k = |N(1 Hz)|^2: (1 - v)^2 = c v, c = (4 k zeta_p^2 - 8
    zeta_z^2) / (2 - k), so v = ((2 + c) -+ sqrt((2 + c)^2 - 4)) / 2: edges whose product
    is f0^2. The minimum is at f0, |N(f0)| = zeta_z / zeta_p. The response never falls
    for good: the bandwidth is the search's top, flagged."""
    f0, zp, zz = NOTCH.f_hz, NOTCH.zeta, NOTCH.zeta_zero
    k = abs(NOTCH.value(REF_HZ)) ** 2
    c = (4 * k * zp**2 - 8 * zz**2) / (2 - k)
    root = math.sqrt((2 + c) ** 2 - 4)
    lower, upper = f0 * math.sqrt((2 + c - root) / 2), f0 * math.sqrt((2 + c + root) / 2)
    e = _edges([NOTCH])
    assert e.bounded and e.bandwidth_hz == TOP_HZ
    (notch,) = e.notches
    assert notch.lower_hz == pytest.approx(lower, rel=REL)
    assert notch.upper_hz == pytest.approx(upper, rel=REL)
    assert notch.lower_hz * notch.upper_hz == pytest.approx(f0**2, rel=2 * REL)
    assert notch.width_hz == pytest.approx(upper - lower, rel=1e-7)
    assert notch.width_hz == pytest.approx(2 * zp * f0, rel=0.02)  # the light-damping limit
    assert notch.centre_hz == pytest.approx(f0, rel=1e-7)
    assert notch.depth_db == pytest.approx(20 * math.log10(zz / zp) - 10 * math.log10(k),
                                           abs=1e-9)
    assert notch.origin == ""
    assert e.flat_to_hz == pytest.approx(lower, rel=REL)
    assert (e.peak_db, e.peak_hz) == (0.0, REF_HZ)      # |N| <= 1: it only falls


def test_resonant_low_pass_alone_by_the_quadratic():
    """|L|^2 peaks at w = 1 - 2 zeta^2 with 1 / (4 zeta^2 (1 - zeta^2)); it crosses
    -3 dB where w^2 + (4 zeta^2 - 2) w + 1 - 2 / k = 0 (k = |L(1 Hz)|^2): no notch, the
    flat band is the bandwidth."""
    fc, zeta = 1000.0, 0.2
    section = Section(fc, zeta)
    k = abs(section.value(REF_HZ)) ** 2
    b = 4 * zeta**2 - 2
    w = (-b + math.sqrt(b**2 - 4 * (1 - 2 / k))) / 2
    e = _edges([section])
    assert not e.bounded and e.notches == () and e.regained == ()
    assert e.bandwidth_hz == pytest.approx(fc * math.sqrt(w), rel=REL)
    assert e.flat_to_hz == e.bandwidth_hz
    assert e.peak_hz == pytest.approx(fc * math.sqrt(1 - 2 * zeta**2), rel=1e-6)
    assert e.peak_db == pytest.approx(
        10 * math.log10(1 / (4 * zeta**2 * (1 - zeta**2)) / k), abs=1e-9)


# --------------------------------------------------------------------------------------
# Products: polynomial roots
# --------------------------------------------------------------------------------------

def test_notch_below_a_low_pass():
    """The gyro's case: a narrow notch, then a peak, then the fall. The bandwidth is the
    last crossing (the low-pass's), not the notch's lower edge."""
    sections = [NOTCH, LOW_PASS]
    crossings, extrema, gain = _closed_form(sections)
    assert crossings.size == 3                  # down, up (the notch), down (the fall)
    e = _edges(sections)
    assert not e.bounded and e.regained == ()
    assert e.bandwidth_hz == pytest.approx(crossings[2], rel=REL)
    assert e.flat_to_hz == pytest.approx(crossings[0], rel=REL)
    (notch,) = e.notches
    assert (notch.lower_hz, notch.upper_hz) == pytest.approx(tuple(crossings[:2]), rel=REL)
    (centre,) = extrema[(extrema > crossings[0]) & (extrema < crossings[1])]
    assert notch.centre_hz == pytest.approx(centre, rel=1e-6)
    assert notch.depth_db == pytest.approx(20 * math.log10(gain(centre)), abs=1e-9)
    # the notch's own -20 dB, lifted by the low-pass's gain there
    lift = 20 * math.log10(abs(LOW_PASS.value(NOTCH.f_hz)))
    assert notch.depth_db == pytest.approx(-20.0 + lift, abs=0.01)
    peaks = extrema[(extrema > crossings[1]) & (extrema < crossings[2])]
    peak = peaks[np.argmax(gain(peaks))]
    assert e.peak_hz == pytest.approx(peak, rel=1e-6)
    assert e.peak_db == pytest.approx(20 * math.log10(gain(peak)), abs=1e-9)
    assert e.peak_db > 1.0


@pytest.mark.parametrize(("nutation_hz", "named"), [
    (400.0, True), (NOTCH.f_hz * 1.015, True), (NOTCH.f_hz * 0.985, True), (600.0, False),
    (math.nan, False)])
def test_a_notch_is_named_the_nutation_within_its_width(nutation_hz, named):
    """Named when the nutation frequency lies within the notch's -3 dB band widened by
    its width (8 Hz) on either side: 406 and 394 Hz are, 600 Hz is not."""
    (notch,) = _edges([NOTCH, LOW_PASS], nutation_hz).notches
    assert notch.origin == ("nutation" if named else "")


def test_the_naming_boundary_is_one_width():
    (bare,) = _edges([NOTCH, LOW_PASS]).notches
    inside = bare.upper_hz + 0.99 * bare.width_hz
    outside = bare.upper_hz + 1.01 * bare.width_hz
    assert _edges([NOTCH, LOW_PASS], inside).notches[0].origin == "nutation"
    assert _edges([NOTCH, LOW_PASS], outside).notches[0].origin == ""
    below = bare.lower_hz - 1.01 * bare.width_hz
    assert _edges([NOTCH, LOW_PASS], below).notches[0].origin == ""


def test_two_notches_the_nearest_the_nutation_named():
    sections = [Section(300.0, 0.01, 0.002), Section(700.0, 0.02, 0.005),
                Section(3000.0, 0.6)]
    crossings, extrema, gain = _closed_form(sections)
    assert crossings.size == 5
    e = _edges(sections, nutation_hz=701.0)
    assert e.bandwidth_hz == pytest.approx(crossings[4], rel=REL)
    assert [(n.lower_hz, n.upper_hz) for n in e.notches] == [
        pytest.approx(tuple(crossings[0:2]), rel=REL),
        pytest.approx(tuple(crossings[2:4]), rel=REL)]
    assert [n.origin for n in e.notches] == ["", "nutation"]
    for notch in e.notches:
        (centre,) = extrema[(extrema > notch.lower_hz) & (extrema < notch.upper_hz)]
        assert notch.centre_hz == pytest.approx(centre, rel=1e-6)
        assert notch.depth_db == pytest.approx(20 * math.log10(gain(centre)), abs=1e-9)


def test_a_wide_dip_ends_the_bandwidth():
    """A dip wider than NOTCH_MAX_WIDTH of its frequency is a loss of the signal, not a
    notch: the bandwidth is its lower edge, and the band where the response comes back
    above -3 dB (to the low-pass's fall) is reported as regained. A Butterworth
    low-pass and a dip: |H| <= 1, no peak."""
    dip = Section(300.0, 0.5, 0.05)
    sections = [dip, Section(3000.0, 1 / math.sqrt(2))]
    crossings, _, _ = _closed_form(sections)
    assert crossings.size == 3
    assert crossings[1] - crossings[0] > NOTCH_MAX_WIDTH * dip.f_hz
    e = _edges(sections, nutation_hz=300.0)
    assert not e.bounded and e.notches == ()
    assert e.bandwidth_hz == pytest.approx(crossings[0], rel=REL)
    assert e.flat_to_hz == e.bandwidth_hz
    assert len(e.regained) == 1
    assert e.regained[0] == pytest.approx(tuple(crossings[1:]), rel=REL)
    assert (e.peak_db, e.peak_hz) == (0.0, REF_HZ)


def test_a_dip_just_narrower_than_the_limit_is_a_notch():
    """The same dip made narrower: zeta_p such that its -3 dB width is 9 % of f0 (from
    the notch quadratic, the light-damping width 2 zeta_p f0 within a few %)."""
    narrow = Section(300.0, 0.045, 0.005)
    sections = [narrow, Section(3000.0, 1 / math.sqrt(2))]
    crossings, _, _ = _closed_form(sections)
    width = crossings[1] - crossings[0]
    assert 0.08 * narrow.f_hz < width < NOTCH_MAX_WIDTH * narrow.f_hz
    e = _edges(sections)
    assert len(e.notches) == 1 and e.regained == ()
    assert e.bandwidth_hz == pytest.approx(crossings[2], rel=REL)


def test_search_grid_holds_one_of_each_point():
    """Roots shared by the two axes (or a conjugate pair) give one set of points, so that a
    grid point's neighbours bracket its surroundings."""
    roots = NOTCH.roots()
    grid = search_grid(np.concatenate([roots, roots * (1 + 1e-14)]), TOP_HZ)
    assert np.all(np.diff(grid) > 1e-9 * grid[1:])
    assert grid[0] == REF_HZ and grid[-1] == TOP_HZ
    near = grid[(grid > 0.9 * NOTCH.f_hz) & (grid < 1.1 * NOTCH.f_hz)]
    assert near.size >= 65       # the refinement across the pole (and the zero's)


def test_siso_zeros_of_known_systems():
    """(s + 3) / ((s + 1)(s + 2)) in controllable form: one zero at -3; the discrete
    x[k+1] = a x + b0 u[k] + b1 u[k+1], y = x: (b0 + b1 z) / (z - a), a zero at -b0/b1."""
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    zeros = _siso_zeros(A, np.array([0.0, 1.0]), np.array([3.0, 1.0]), 0.0)
    assert zeros == pytest.approx([-3.0], rel=1e-12)
    z = _siso_zeros(np.array([[0.5]]), np.array([0.2]), np.array([1.0]), 0.0,
                    np.array([0.8]), 0.0)
    assert z == pytest.approx([-0.25], rel=1e-12)


# --------------------------------------------------------------------------------------
# The datasheet's rows of a response with notches
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def table1_response():
    import mesg
    from mesg.loop import Loop, LoopOptions

    return rate_response(Loop.build(mesg.load_params(), LoopOptions("full")), "digital")


def test_notch_rows_number_the_notches(table1_response):
    """Two notches on x (the second the nutation), none on y: keys notch_<n>_<axis>,
    their centre, depth and width, the nutation named in the label."""
    first = Notch(150.0, -4.0, 148.0, 152.5)
    nutation = Notch(401.0, -6.5, 397.0, 404.5, "nutation")
    x = dataclasses.replace(table1_response.edges[0], notches=(first, nutation))
    y = dataclasses.replace(table1_response.edges[1], notches=())
    response = dataclasses.replace(table1_response, edges=(x, y))
    rows = notch_rows(response, 0)
    assert [r.key for r in rows] == ["notch_1_x", "notch_1_depth_x", "notch_1_width_x",
                                     "notch_2_x", "notch_2_depth_x", "notch_2_width_x"]
    assert [r.value for r in rows] == [150.0, -4.0, 4.5, 401.0, -6.5, 7.5]
    assert [r.unit for r in rows] == ["Hz", "dB", "Hz"] * 2
    assert rows[0].label == "notch 1, x"
    assert rows[3].label == "notch 2 (the nutation), x"
    assert f"{response.nutation_hz:.4g} Hz" in rows[3].note
    assert "397 to 404.5 Hz" in rows[5].note
    assert notch_rows(response, 1) == []
    keys = [r.key for r in response_rows(response)]
    assert "notch_1_x" in keys and not any(k.startswith("notch") and k.endswith("_y")
                                           for k in keys)
    assert "2 notches below it" in next(r.note for r in response_rows(response)
                                        if r.key == "bandwidth_x")


def test_bandwidth_row_of_a_wide_dip_says_where_the_response_comes_back(table1_response):
    x = dataclasses.replace(table1_response.edges[0], notches=(),
                            regained=((480.0, 2900.0),))
    response = dataclasses.replace(table1_response, edges=(x, table1_response.edges[1]))
    note = next(r.note for r in response_rows(response) if r.key == "bandwidth_x")
    assert "back above -3 dB from 480 to 2900 Hz" in note
