"""Peer suite: python-control's own margin test cases run through mesg.lti.

The systems and expected values are transcribed from python-control 0.10.2,
``control/tests/margin_test.py`` (``tsys``, ``test_zmore_margin``,
``test_zmore_stability_margins``, ``test_phase_crossover_frequencies``,
``test_frd_indexing``, ``test_stability_margins_discrete``, the ``disk_margins``
tests). Conversions: python-control gives gain margins as ratios, mesg in dB
(-20 log10 |L|); python-control's frequencies are rad/s, mesg's Hz; python-control
reports inf for a missing margin, mesg nan for the headline (an empty crossing list).
Where both libraries can be run on the same system, the transcribed values are
cross-checked against python-control computed live, to many more digits.

python-control's ``stability_margins`` also returns the stability margin
min |1 + L| (``sm``, ``wms``): mesg has no such quantity, so those columns are not
checked. ``test_frd`` is left out: its expected 44.55 deg comes from python-control's
spline through tabulated data, not from a loop a callable could give.

The last tests are harder cases, where python-control is silent or wrong and mesg
must get the known answer: a negative-stiffness loop (crossing at omega = 0), a
lightly damped resonance just touching 0 dB, a pole on the j omega axis, and an
integrator sampled at 1 kHz (crossing at Nyquist).
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.signal import cont2discrete

from mesg.lti import SisoMargins, disk_margin, siso_margins

BAND_HZ = (1e-7, 1e4)
"""Searched band for the continuous cases: every crossing of every case lies inside."""
TWO_PI = 2 * np.pi


def _polynomial_loop(num, den):
    num, den = np.asarray(num, dtype=float), np.asarray(den, dtype=float)
    return lambda s: np.polyval(num, s) / np.polyval(den, s)


def _statespace_loop(A, B, C, D):
    A, B, C, D = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (A, B, C, D))
    eye = np.eye(A.shape[0])

    def loop(s):
        s = np.asarray(s, dtype=complex)
        x = np.linalg.solve(s[:, None, None] * eye - A, np.broadcast_to(B, (s.size, *B.shape)))
        return (C @ x + D)[:, 0, 0]

    return loop


def _polymul(*polys):
    out = np.array([1.0])
    for p in polys:
        out = np.polymul(out, p)
    return out


# tsys of margin_test.py: (name, (num, den) or statespace matrices, stability_margins
# headline (gm, pm, wpc, wgc), returnall (gm list, pm list, wpc list, wgc list)).
THREE_CROSSINGS = (8.75 * np.array([4, 0.4, 1]),
                   _polymul([100, 1], [1, 0.22, 1], [1 / 100, 2 * 0.04 / 10, 1]))
UNSTABLE_SS = ([[1., 4.], [3., 2.]], [[1.], [-4.]], [[1., 0.]], [[0.]])
TSYS = [
    ("second-order", ([1, 2], [1, 2, 3]),
     (np.inf, np.inf, np.nan, np.nan), ([], [], [], [])),
    ("third-order", ([1], [1, 2, 3, 4]),
     (2., np.inf, 1.7321, np.nan), ([2.], [], [1.7321], [])),
    ("unstable-statespace", UNSTABLE_SS,
     (np.inf, 147.0743, np.nan, 2.5483), ([], [147.0743], [], [2.5483])),
    ("three-gain-crossings", THREE_CROSSINGS,
     (2.2716, 97.5941, 10.0053, 0.0850),
     ([2.2716], [97.5941, -157.7844, 134.7359], [10.0053], [0.0850, 0.9373, 1.0919])),
    ("first-order", ([1], [1, 1]),
     (np.inf, np.inf, np.nan, np.nan), ([], [], [], [])),
    ("lag", (3 * np.array([1, 10]), [1, 2]),
     (np.inf, np.inf, np.nan, np.nan), ([], [], [], [])),
    ("nonminimum-phase", (0.01 * np.array([-1, 10]), _polymul([1, 2], [1, 1])),
     (300.0, np.inf, 5.6569, np.nan), ([300.0], [], [5.6569], [])),
]


def _loop_and_system(data):
    if len(data) == 4:
        return _statespace_loop(*data), control.ss(*data)
    return _polynomial_loop(*data), control.tf(*data)


def _as_lists(margins: SisoMargins):
    """mesg's crossings in python-control's returnall form: gm ratios, pm degrees,
    phase-crossover and gain-crossover frequencies in rad/s."""
    return ([10 ** (c.margin / 20) for c in margins.phase_crossings],
            [c.margin for c in margins.gain_crossings],
            [TWO_PI * c.frequency_hz for c in margins.phase_crossings],
            [TWO_PI * c.frequency_hz for c in margins.gain_crossings])


def _headline(margins: SisoMargins):
    """mesg's headline margins as python-control's (gm, pm, wpc, wgc)."""
    gm_db, pm = margins.gain_margin_db, margins.phase_margin_deg
    wpc = next((TWO_PI * c.frequency_hz for c in margins.phase_crossings
                if c.margin == gm_db), np.nan)
    wgc = next((TWO_PI * c.frequency_hz for c in margins.gain_crossings
                if c.margin == pm), np.nan)
    return (np.inf if np.isnan(gm_db) else 10 ** (gm_db / 20),
            np.inf if np.isnan(pm) else pm, wpc, wgc)


def _assert_lists(actual, desired, **tolerance):
    assert [len(a) for a in actual] == [len(d) for d in desired]
    for a, d in zip(actual, desired, strict=True):
        assert_allclose(a, d, **tolerance)


@pytest.mark.parametrize("name, data, headline, every", TSYS, ids=[c[0] for c in TSYS])
def test_tsys_every_crossing(name, data, headline, every):
    loop, _ = _loop_and_system(data)
    _assert_lists(_as_lists(siso_margins(loop, *BAND_HZ)), every, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name, data, headline, every", TSYS, ids=[c[0] for c in TSYS])
def test_tsys_headline(name, data, headline, every):
    loop, _ = _loop_and_system(data)
    assert_allclose(_headline(siso_margins(loop, *BAND_HZ)), headline, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("name, data, headline, every", TSYS, ids=[c[0] for c in TSYS])
def test_tsys_against_python_control_live(name, data, headline, every):
    loop, system = _loop_and_system(data)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(system, returnall=True)
    expected = (list(gm), list(pm), list(wpc), list(wgc))
    _assert_lists(_as_lists(siso_margins(loop, *BAND_HZ)), expected, rtol=1e-9, atol=1e-12)


s = control.tf("s")
ZMORE = {
    "typem1": s / (s + 1),
    "type0": 1 / (s + 1) ** 3,
    "type1": (s + 0.1) / s / (s + 1),
    "type2": (s + 0.1) / s**2 / (s + 1),
    "type3": (s + 0.1) * (s + 0.1) / s**3 / (s + 1),
    "example21": 0.002 * (s + 0.02) * (s + 0.05) * (s + 5) * (s + 10) / (
        (s - 0.0005) * (s + 0.0001) * (s + 0.01) * (s + 0.2) * (s + 1) * (s + 100) ** 2),
}
INF, NAN = np.inf, np.nan
ZMORE_MARGIN = [  # sysname, K, atol, margin() = (gm, pm, wpc, wgc)
    ("typem1", 2.0, 1.5e-3, (INF, -120.0007, NAN, 0.5774)),
    ("type0", 0.8, 1.5e-3, (10.0014, INF, 1.7322, NAN)),
    ("type0", 2.0, 1e-2, (4.000, 67.6058, 1.7322, 0.7663)),
    ("type1", 1.0, 1e-4, (INF, 144.9032, NAN, 0.3162)),
    ("type2", 1.0, 1e-4, (INF, 44.4594, NAN, 0.7907)),
    ("type3", 1.0, 1.5e-3, (0.0626, 37.1748, 0.1119, 0.7951)),
    ("example21", 1.0, 1e-2, (0.0100, -14.5640, 0, 0.0022)),
    ("example21", 1000.0, 1e-2, (0.1793, 22.5215, 0.0243, 0.0630)),
    ("example21", 5000.0, 1.5e-3, (4.5596, 21.2101, 0.4385, 0.1868)),
]


def _tf_loop(system: control.TransferFunction, gain: float = 1.0):
    num, den = (np.asarray(x, dtype=float) for x in control.tfdata(system)[:2])
    return _polynomial_loop(gain * num.ravel(), den.ravel())


@pytest.mark.parametrize("sysname, K, atol, result", ZMORE_MARGIN,
                         ids=[f"{c[0]}-K{c[1]:g}" for c in ZMORE_MARGIN])
def test_zmore_margin(sysname, K, atol, result):
    margins = siso_margins(_tf_loop(ZMORE[sysname], K), *BAND_HZ)
    assert_allclose(_headline(margins), result, atol=atol)


def test_zmore_example21_every_crossing():
    # test_zmore_stability_margins: rtol = atol = 1e-3; the crossing at omega = 0 is
    # L(0) = -100 (an open-loop pole at s = +0.0005).
    margins = siso_margins(_tf_loop(ZMORE["example21"]), *BAND_HZ)
    expected = ([0.01, 179.2931, 2.2798e+4, 1.5946e+07, 7.2477e+08], [-14.5640],
                [0, 0.0243, 0.4385, 6.8640, 84.9323], [0.0022])
    _assert_lists(_as_lists(margins), expected, rtol=1e-3, atol=1e-3)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(ZMORE["example21"], returnall=True)
    _assert_lists(_as_lists(margins), (gm, pm, wpc, wgc), rtol=1e-8, atol=1e-12)


PHASE_CROSSOVER = [  # num, den, dt, omega, gain (L there) of the crossings
    ([1], [1, 2, 3, 4], None, [1.7325, 0.], [-0.5, 0.25]),
    ([1], [1, 1], None, [0.], [1.]),
    ([2], [1, 3, 3, 1], None, [1.732, 0.], [-0.25, 2.]),
    (np.array([3, 11, 3]) * 1e-4, [1., -2.7145, 2.4562, -0.7408], .1,
     [1.6235, 0.], [-0.28598, 1.88889]),
    ([200.0], [1.0, 21.0, 20.0, 0.0], None, [4.47213595, 0], [-0.47619048, INF]),
]


@pytest.mark.parametrize("num, den, dt, omega, gain", PHASE_CROSSOVER)
def test_phase_crossover_frequencies(num, den, dt, omega, gain):
    # python-control lists every real-axis crossing; mesg's phase crossings are the
    # finite ones on the negative real axis.
    if dt is None:
        loop, band, period = _polynomial_loop(num, den), BAND_HZ, None
    else:
        z_loop = _polynomial_loop(num, den)
        loop, band, period = (lambda s: z_loop(np.exp(s * dt))), (1e-4, 0.5 / dt), dt
    margins = siso_margins(loop, *band, period_s=period)
    keep = [i for i, g in enumerate(gain) if np.isfinite(g) and g < 0]
    assert_allclose([TWO_PI * c.frequency_hz for c in margins.phase_crossings],
                    [omega[i] for i in keep], atol=1.5e-3)
    assert_allclose([c.margin for c in margins.phase_crossings],
                    [-20 * np.log10(-gain[i]) for i in keep], atol=1e-3)


def _frequency_data(response):
    """A loop known only on 0.99..2.01 rad/s, like python-control's FRD: nan elsewhere
    (so that s = 0 is not extrapolated)."""
    def loop(s):
        w = np.abs(s)
        return np.where((w > 0.98) & (w < 2.02), response(w), np.nan)

    return loop


def test_frd_indexing_gain_margins_at_the_band_ends():
    # The phase crosses -180 deg at w = 1 and -540 deg at w = 2, the band is
    # 0.99..2.01 rad/s: both crossings sit in the first and last grid intervals.
    loop = _frequency_data(lambda w: 0.6 * np.exp(1j * np.pi / 180 * (-180 * (2 * w - 1))))

    margins = siso_margins(loop, 0.99 / TWO_PI, 2.01 / TWO_PI, 11)
    gm, _, wpc, _ = _as_lists(margins)
    assert_allclose(gm, [1 / 0.6, 1 / 0.6], atol=0.01)
    assert_allclose(wpc, [1., 2.], atol=0.01)


def test_frd_indexing_phase_margins_at_the_band_ends():
    # |L| crosses 1 at w = 1 and w = 2 with the phase at -90 deg.
    loop = _frequency_data(lambda w: (-(2 * w - 3) ** 4 + 2) * np.exp(-0.5j * np.pi))

    margins = siso_margins(loop, 0.99 / TWO_PI, 2.01 / TWO_PI, 11)
    _, pm, _, wgc = _as_lists(margins)
    assert_allclose(pm, [90., 90.], atol=0.01)
    assert_allclose(wgc, [1., 2.], atol=0.01)


DISCRETE = [  # cnum, cden, dt, (gm, pm, sm, wpc, wgc, wms), rtol
    ([2], [1, 3, 2, 0], 1e-2,
     [2.955761, 32.398492, 0.429535, 1.403725, 0.749367, 0.923898], 1e-5),
    ([2], [1, 3, 3, 1], .1,
     [3.4927, 65.4212, 0.5763, 1.6283, 0.76625, 1.2019], 1e-4),
    ([1.1 * 4 * np.pi**2], [1, 2 * 0.2 * 2 * np.pi, 4 * np.pi**2], .05,
     [2.3842, 18.161, 0.26953, 11.712, 8.7478, 9.1504], 1e-4),
    ([5e4], [1., 101., 10101., 10100., 10000.], 1e-3,
     [18.8766, 26.3564, 0.406841, 9.76358, 2.32933, 2.55986], 1e-5),
]


def _sampled_loop(cnum, cden, dt):
    """The zero-order-hold sampling of cnum/cden as a callable of s, z = exp(s dt)."""
    numd, dend, _ = cont2discrete((cnum, cden), dt, method="zoh")
    z_loop = _polynomial_loop(np.ravel(numd), dend)
    return lambda s: z_loop(np.exp(s * dt))


@pytest.mark.parametrize("cnum, cden, dt, ref, rtol", DISCRETE,
                         ids=["gh-465", "third-order", "gh-523a", "gh-523b"])
def test_stability_margins_discrete(cnum, cden, dt, ref, rtol):
    margins = siso_margins(_sampled_loop(cnum, cden, dt), 1e-5, 0.5 / dt, period_s=dt)
    gm, pm, wpc, wgc = _headline(margins)
    assert_allclose([gm, pm, wpc, wgc], np.array(ref)[[0, 1, 3, 4]], rtol=rtol)


@pytest.mark.parametrize("cnum, cden, dt, ref, rtol", DISCRETE,
                         ids=["gh-465", "third-order", "gh-523a", "gh-523b"])
def test_stability_margins_discrete_against_python_control_live(cnum, cden, dt, ref, rtol):
    # python-control 0.10.2 never reports the phase crossing at the Nyquist frequency
    # (z = -1, where L is real): mesg does when L(-1) < 0, as for gh-523a (GM 64.7 dB).
    margins = siso_margins(_sampled_loop(cnum, cden, dt), 1e-5, 0.5 / dt, period_s=dt)
    sampled = control.tf(cnum, cden).sample(dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "numerical inaccuracy in 'poly'": its frd path
        gm, pm, _, wpc, wgc, _ = control.stability_margins(sampled, returnall=True)
    below = SisoMargins(margins.gain_crossings,
                        tuple(c for c in margins.phase_crossings if c.frequency_hz < 0.5 / dt))
    _assert_lists(_as_lists(below), (gm, pm, wpc, wgc), rtol=1e-5, atol=1e-9)
    at_nyquist = [c.margin for c in margins.phase_crossings if c.frequency_hz == 0.5 / dt]
    value = complex(sampled(-1))
    assert at_nyquist == ([pytest.approx(-20 * np.log10(-value.real), rel=1e-9)]
                          if value.real < 0 else [])


def test_siso_disk_margin():
    # test_siso_disk_margin and test_siso_disk_margin_return_all (balanced, skew 0):
    # DM 0.46, DGM 4.05 dB, DPM 25.8 deg (atol 0.1), the peak at 1.94 rad/s (atol 0.01).
    omega = np.logspace(-1, 2, 1001)
    s_ = 1j * omega
    L = 25 / (s_**3 + 10 * s_**2 + 10 * s_ + 10)
    margin = disk_margin(omega / TWO_PI, L[:, None, None])
    assert_allclose([margin.alpha, margin.gain_margin_db[1], margin.phase_margin_deg],
                    [0.46, 4.05, 25.8], atol=0.1)
    assert_allclose(TWO_PI * margin.frequency_hz, 1.94, atol=0.01)
    dm, dgm, dpm = control.disk_margins(control.tf(25, [1, 10, 10, 10]), omega, skew=0.0)
    assert_allclose([margin.alpha, margin.gain_margin_db[1], margin.phase_margin_deg],
                    [dm, dgm, dpm], rtol=1e-10)
    assert margin.gain_margin_db[0] == pytest.approx(-margin.gain_margin_db[1], rel=1e-12)


@pytest.mark.parametrize("side", ["output", "input"])
def test_mimo_disk_margin_is_the_unstructured_lower_bound(side):
    # test_mimo_disk_margin: python-control bounds the structured (diagonal, mu)
    # balanced margin, DM 0.3754, DGM 3.3 dB, DPM 21.26 deg (atol 0.1), the peak at the
    # lowest frequency. mesg's full-block bound (documented as conservative) must not
    # exceed it, and for this loop (the classic spinning body) it is much smaller.
    omega = np.logspace(-1, 3, 1001)  # holds 10 rad/s, a pole of the plant: L = inf there
    A = np.array([[0, 10], [-10, 0]])
    C = np.array([[1, 10], [-10, 1]])
    K = np.array([[1, -2], [0, 1]])
    on_pole = np.isclose(omega, 10.0, rtol=1e-14)
    assert on_pole.sum() == 1
    resolvent = np.full((omega.size, 2, 2), np.inf + 0j)
    resolvent[~on_pole] = np.linalg.inv(1j * omega[~on_pole, None, None] * np.eye(2) - A)
    with np.errstate(invalid="ignore"):  # inf * 0 = nan on the pole: left out too
        P = np.einsum("ij,fjk->fik", C, resolvent)
        L = P @ K if side == "output" else K @ P
    margin = disk_margin(omega / TWO_PI, L)
    assert margin.frequency_hz == pytest.approx(omega[0] / TWO_PI)
    # The full-block bound: alpha = 1/max sigma(S - I/2) over the finite points.
    S = np.linalg.inv(np.eye(2) + L[~on_pole])
    sigma = np.linalg.svd(S - 0.5 * np.eye(2), compute_uv=False)[:, 0]
    assert margin.alpha == pytest.approx(1 / sigma.max(), rel=1e-12)
    assert margin.alpha == pytest.approx(0.10026, abs=1e-5)
    plant, gain = control.ss(A, np.eye(2), C, 0), control.ss([], [], [], K)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        dm, dgm, dpm = control.disk_margins(plant * gain if side == "output" else gain * plant,
                                            omega, skew=0.0)
    assert_allclose([dm, dgm, dpm], [0.3754, 3.3, 21.26], atol=0.1)
    assert margin.alpha < 0.3 * dm


# Harder cases of our own.

def test_negative_stiffness_loop_matches_python_control_crossing_at_zero():
    # Open-loop unstable (s^2 - 1): L(0) = -4, a gain decrease of 12.04 dB destabilises.
    loop = _polynomial_loop(4 * np.array([0.5, 1]), _polymul([0.05, 1], [0.05, 1], [1, 0, -1]))
    margins = siso_margins(loop, 1e-5, 1e5)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(
        4 * (1 + 0.5 * s) / ((1 + 0.05 * s) ** 2 * (s**2 - 1)), returnall=True)
    _assert_lists(_as_lists(margins), (gm, pm, wpc, wgc), rtol=1e-9, atol=1e-12)
    assert margins.phase_crossings[0].frequency_hz == 0.0
    assert margins.gain_margin_db == pytest.approx(-20 * np.log10(4), rel=1e-14)
    assert margins.downward_gain_margin_db == pytest.approx(-20 * np.log10(4), rel=1e-14)
    assert margins.upward_gain_margin_db == pytest.approx(20 * np.log10(gm[1]), rel=1e-9)


def test_lightly_damped_resonance_just_above_0_db_matches_python_control():
    # zeta = 0.01 peaking 0.2 % above 0 dB, with an all-pass for phase: the two gain
    # crossings are 0.14 % apart, a third of the grid step.
    zeta, excess = 0.01, 0.002
    k = (1 + excess) * 2 * zeta * np.sqrt(1 - zeta**2)
    w0 = TWO_PI * 37.0
    num = k * w0**2 * np.array([-1 / (3 * w0), 1])
    den = _polymul([1, 2 * zeta * w0, w0**2], [1 / (3 * w0), 1])
    margins = siso_margins(_polynomial_loop(num, den), 1e-2, 1e6)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.tf(num, den), returnall=True)
    _assert_lists(_as_lists(margins), (gm, pm, wpc, wgc), rtol=1e-9, atol=1e-12)
    assert len(margins.gain_crossings) == 2


def test_pole_on_the_axis_gives_no_phase_crossing_as_in_python_control():
    system = (s + 0.5) / (s * (s**2 + 1.05**2))
    margins = siso_margins(_tf_loop(system), 1e-5, 1e5)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(system, returnall=True)
    _assert_lists(_as_lists(margins), (gm, pm, wpc, wgc), rtol=1e-9, atol=1e-12)
    assert margins.phase_crossings == ()


def test_sampled_integrator_has_its_gain_margin_at_nyquist():
    # K/(z - 1), K = 1.5, T = 1 ms: L(-1) = -0.75, GM = 2.4988 dB at 500 Hz. python-control
    # 0.10.2 misses this crossing (it returns no gain margin); its phase margin agrees.
    K, T = 1.5, 1e-3
    margins = siso_margins(lambda s: K / (np.exp(s * T) - 1), 1e-3, 500.0, period_s=T)
    (pc,) = margins.phase_crossings
    assert pc.frequency_hz == 500.0
    assert pc.margin == pytest.approx(20 * np.log10(2 / K), rel=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # its pole at z = 1 evaluated
        gm, pm, _, wpc, wgc, _ = control.stability_margins(control.tf([K], [1, -1], T),
                                                           returnall=True)
    assert len(gm) == 0
    assert_allclose([c.margin for c in margins.gain_crossings], pm, rtol=1e-9)
    assert_allclose([TWO_PI * c.frequency_hz for c in margins.gain_crossings], wgc, rtol=1e-9)
