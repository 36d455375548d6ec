"""The disturbance tones against independent routes (python-control's frequency response
of the description's state space; the compiled closed-form FRF through the rotor's rate
matrix), the seed D's hidden nutation mode under a 2x imbalance, the vibration tone as
a rate, and the tones that are off."""

import functools
import math

import control
import numpy as np
import pytest
from scipy.linalg import matrix_balance
from support.noise_gyros import LOOPS, loop

from mesg.loop import Loop, closed_loop_frf
from mesg.loop.description import pair
from mesg.noise.disturbances import disturbance_responses, tones_of
from mesg.noise.inputs import noise_description
from mesg.noise.propagate import RAD_S_TO_DPH
from mesg.noise.sources import Disturbances

NAMES = ("imbalance_1x", "imbalance_2x", "motor_ripple", "vibration")


TONES = Disturbances(imbalance_1x_nm=2e-13, imbalance_2x_nm=3e-14, ripple_nm=5e-14,
                     ripple_harmonic=5, vibration_dps=0.5, vibration_hz=80.0)


@functools.cache
def report(name: str, tones: Disturbances = TONES):
    return disturbance_responses(loop(*LOOPS[name]), tones)


def phasors(lp: Loop, d: Disturbances) -> dict[str, tuple[float, str, np.ndarray]]:
    """Each tone written out independently: frequency, the input pair, its phasor."""
    spin = lp.plant.rotor.spin_rpm / 60.0
    return {
        # T = A (cos wt, sin wt) = Re(A (1, -j) e^{jwt}): rotating forward with the rotor
        "imbalance_1x": (spin, "torque_noise", d.imbalance_1x_nm * np.array([1, -1j])),
        "imbalance_2x": (2 * spin, "torque_noise", d.imbalance_2x_nm * np.array([1, -1j])),
        "motor_ripple": (d.ripple_harmonic * spin, "torque_noise",
                         d.ripple_nm * np.array([1, 0j])),
        "vibration": (d.vibration_hz, "rate", math.radians(d.vibration_dps)
                      * np.array([1, 0j])),
    }


def python_control_response(lp: Loop, f_hz: float, where: str) -> np.ndarray:
    """(rate_out, pos) from the input pair ``where``: python-control's frequency response
    of the description's state space, balanced."""
    d = noise_description(lp, ("torque",))
    outputs = pair("rate_out") + pair("pos")
    ss = d.statespace(None, outputs)
    cols = [d.inputs.index(n) for n in pair(where)]
    a, t = matrix_balance(ss.A, permute=False, separate=False)
    ti = np.linalg.inv(t)
    sys = control.ss(a, ti @ ss.B[:, cols], ss.C @ t, ss.D[:, cols])
    resp = control.frequency_response(sys, [2 * np.pi * f_hz])
    return np.moveaxis(resp.complex, -1, 0)[0]


def closed_form_response(lp: Loop, f_hz: float, where: str) -> np.ndarray:
    """(rate_out, pos) from ``where`` through the compiled closed form
    (mesg.loop.closed_loop_frf), which has no torque input: the rate enters the rigid
    body as the torque N(s) Omega, so torque -> output = (rate -> output) N(s)^-1."""
    frf = closed_loop_frf(lp, [f_hz])
    rows = [frf.outputs.index(n) for n in pair("rate_out") + pair("pos")]
    h = frf.data[0][rows][:, [frf.inputs.index(n) for n in pair("rate")]]
    if where == "rate":
        return h
    r = lp.plant.rotor
    s = 2j * np.pi * f_hz
    n = -np.array([[r.Je[0] * s, r.H], [-r.H, r.Je[1] * s]])
    return h @ np.linalg.inv(n)


@pytest.mark.parametrize("name", list(LOOPS))
def test_tones_against_python_control(name):
    lp = loop(*LOOPS[name])
    rep = report(name)
    ks = np.array(lp.plant.electronics.Ks)
    assert [t.name for t in rep.tones] == list(NAMES)
    for tone, (f, where, u) in zip(rep.tones, phasors(lp, TONES).values(), strict=True):
        assert tone.frequency_hz == pytest.approx(f, rel=1e-15)
        y = python_control_response(lp, f, where) @ u
        assert tone.rate_out_v == pytest.approx(np.abs(y[:2]), rel=1e-8), tone.name
        assert tone.tilt_rad == pytest.approx(np.abs(y[2:]) / ks, rel=1e-8), tone.name
        assert tone.rate_equivalent_dph == pytest.approx(
            tone.rate_out_v / rep.scale_factor * RAD_S_TO_DPH, rel=1e-12)


@pytest.mark.parametrize("name", ["table1 full", "table1 full seed D", "table1 plain",
                                  "anisotropic full", "fast full"])
def test_tones_against_the_compiled_closed_form(name):
    """A route that shares nothing with the noise points: the standard loop's compiled
    FRF and the rotor's rate matrix (rigid body)."""
    lp = loop(*LOOPS[name])
    rep = report(name)
    ks = np.array(lp.plant.electronics.Ks)
    for tone, (f, where, u) in zip(rep.tones, phasors(lp, TONES).values(), strict=True):
        y = closed_form_response(lp, f, where) @ u
        assert tone.rate_out_v == pytest.approx(np.abs(y[:2]), rel=1e-7), tone.name
        assert tone.tilt_rad == pytest.approx(np.abs(y[2:]) / ks, rel=1e-7), tone.name


def test_tone_frequencies_follow_the_spin():
    for name, spin_hz in (("table1 full", 200.0), ("fast full", 500.0)):
        f = {t.name: t.frequency_hz for t in report(name).tones}
        assert f == pytest.approx({"imbalance_1x": spin_hz, "imbalance_2x": 2 * spin_hz,
                                   "motor_ripple": 5 * spin_hz, "vibration": 80.0},
                                  rel=1e-15)
    units = {t.name: (t.unit, t.amplitude) for t in report("table1 full").tones}
    assert units == {"imbalance_1x": ("N m", 2e-13), "imbalance_2x": ("N m", 3e-14),
                     "motor_ripple": ("N m", 5e-14), "vibration": ("deg/s", 0.5)}


def test_rotating_imbalance_is_round_on_an_isotropic_loop_and_ripple_is_not():
    tones = {t.name: t for t in report("table1 full").tones}
    for name in ("imbalance_1x", "imbalance_2x"):
        assert tones[name].tilt_rad[0] == pytest.approx(tones[name].tilt_rad[1], rel=1e-9)
        assert tones[name].rate_out_v[0] == pytest.approx(tones[name].rate_out_v[1],
                                                          rel=1e-9)
    ripple = tones["motor_ripple"]   # case-fixed on x
    assert abs(ripple.tilt_rad[0] / ripple.tilt_rad[1] - 1) > 0.1
    aniso = {t.name: t for t in report("anisotropic full").tones}["imbalance_2x"]
    assert abs(aniso.tilt_rad[0] / aniso.tilt_rad[1] - 1) > 1e-3


def test_vibration_tone_is_the_scale_factor_times_the_rate():
    """1 deg/s about x at 100 Hz (the defaults): the y rate output (a rate about x is
    rebalanced on y) is the rate response at 100 Hz times the amplitude; it is the 1 Hz
    scale factor times the amplitude within |H(100 Hz)| / |H(1 Hz)| (1.9 % on Table 1)."""
    lp = loop()
    rep = disturbance_responses(lp, Disturbances())
    vib = {t.name: t for t in rep.tones}["vibration"]
    assert vib.frequency_hz == 100.0 and vib.amplitude == 1.0 and vib.unit == "deg/s"
    frf = closed_loop_frf(lp, [1.0, 100.0])
    h = np.abs(frf.data[:, frf.outputs.index("rate_out_y"), frf.inputs.index("rate_x")])
    assert rep.scale_factor[1] == pytest.approx(h[0], rel=1e-9)
    assert vib.rate_out_v[1] == pytest.approx(h[1] * math.radians(1.0), rel=1e-9)
    ratio = vib.rate_out_v[1] / (rep.scale_factor[1] * math.radians(1.0))
    assert ratio == pytest.approx(h[1] / h[0], rel=1e-9)
    assert 1.0 < ratio < 1.05
    assert vib.rate_equivalent_dph[1] == pytest.approx(3600.0 * ratio, rel=1e-9)
    assert vib.rate_out_v[0] < 0.05 * vib.rate_out_v[1]      # the decoupled axis


def test_seed_d_keeps_the_nutation_mode_and_a_2x_imbalance_excites_it():
    """With the seed's D (Eq. 7) the rotor's nutation stays in the closed loop as a hidden
    mode near H/Je (399 Hz) with damping about 0.01; a 2x imbalance (400 Hz on Table 1,
    Jz = 2 Je) falls on it and tilts the rotor far more than with the damped D."""
    d = Disturbances()
    seed = disturbance_responses(loop("table1", "full", "rigid-body", "seed"), d)
    damped = disturbance_responses(loop(), d)
    r = loop().plant.rotor
    assert seed.nutation_hz == pytest.approx(r.H / r.Je[0] / (2 * math.pi), rel=1e-2)
    assert 0.005 < seed.nutation_damping < 0.02
    assert damped.nutation_damping > 0.2          # the damped D's aim
    two_seed = {t.name: t for t in seed.tones}["imbalance_2x"]
    two_damped = {t.name: t for t in damped.tones}["imbalance_2x"]
    assert two_seed.frequency_hz == 400.0
    assert two_seed.tilt_rad[0] > 10 * two_damped.tilt_rad[0]
    assert two_seed.nutation_tilt_rad > 10 * two_damped.nutation_tilt_rad
    # 1 Hz from a lightly damped pole, the mode is the whole tilt
    assert two_seed.nutation_tilt_rad == pytest.approx(two_seed.tilt_rad.max(), rel=0.05)
    # while the 1x tone, half the nutation frequency, tilts both loops alike
    one_seed = {t.name: t for t in seed.tones}["imbalance_1x"]
    one_damped = {t.name: t for t in damped.tones}["imbalance_1x"]
    assert 0.5 < one_seed.tilt_rad[0] / one_damped.tilt_rad[0] < 2
    # D hides the mode from the rate output: the tilt's 30x is not in the rate output
    assert two_seed.rate_out_v[0] < 2 * two_damped.rate_out_v[0]


def test_tilt_of_an_independent_lightly_damped_rotor_mode():
    """The seed loop's nutation, checked against the free rotor: M(s) = Je s^2 + C s -
    j(H s + lambda) in complex form has its nutation root near -C/Je + j H/Je; the
    reported damping is that of the closed-loop mode, which D leaves nearly alone."""
    r = loop().plant.rotor
    je, c, h, lam = r.Je[0], r.C[0], r.H, r.lam[0]
    roots = np.roots([je, c - 1j * h, -1j * lam])
    free = roots[np.argmax(np.abs(roots))]
    seed = report("table1 full seed D")
    assert seed.nutation_hz == pytest.approx(abs(free) / (2 * math.pi), rel=1e-2)
    assert seed.nutation_damping == pytest.approx(-free.real / abs(free), rel=0.5)


def test_fast_rotor_nutation_and_its_2x_tone():
    """Not Table 1: 30,000 rpm, Je 9e-13: nutation at Jz w / Je = 794 Hz, 2x spin at
    1 kHz; the seed D's mode is there too."""
    lp = loop("fast", "full", "rigid-body", "seed")
    rep = disturbance_responses(lp, Disturbances())
    r = lp.plant.rotor
    assert rep.nutation_hz == pytest.approx(r.H / r.Je[0] / (2 * math.pi), rel=2e-2)
    assert rep.nutation_damping < 0.05
    two = {t.name: t for t in rep.tones}["imbalance_2x"]
    assert two.frequency_hz == 1000.0
    y = python_control_response(lp, 1000.0, "torque_noise") @ (1e-14 * np.array([1, -1j]))
    assert two.tilt_rad == pytest.approx(np.abs(y[2:]) / np.array(lp.plant.electronics.Ks),
                                         rel=1e-8)


def test_tones_of_amplitude_zero_are_omitted():
    lp = loop()
    d = Disturbances(imbalance_1x_nm=0.0, ripple_nm=0.0)
    names = [t[0] for t in tones_of(lp, d)]
    assert names == ["imbalance_2x", "vibration"]
    rep = disturbance_responses(lp, d)
    assert [t.name for t in rep.tones] == names
    off = Disturbances(imbalance_1x_nm=0.0, imbalance_2x_nm=0.0, ripple_nm=0.0,
                       vibration_dps=0.0)
    assert tones_of(lp, off) == ()
    assert disturbance_responses(lp, off).tones == ()
    assert len(tones_of(lp, Disturbances())) == 4


def test_tone_response_is_linear_in_its_amplitude():
    small = {t.name: t for t in report("table1 full").tones}
    double = Disturbances(imbalance_1x_nm=4e-13, imbalance_2x_nm=6e-14, ripple_nm=1e-13,
                          ripple_harmonic=5, vibration_dps=1.0, vibration_hz=80.0)
    big = {t.name: t for t in disturbance_responses(loop(), double).tones}
    for name in NAMES:
        assert big[name].rate_out_v == pytest.approx(2 * small[name].rate_out_v, rel=1e-12)
        assert big[name].tilt_rad == pytest.approx(2 * small[name].tilt_rad, rel=1e-12)


def test_unstable_loop_is_flagged_not_refused():
    bad = loop("table1", "inner", "rigid-body", "seed", 0.0)
    rep = disturbance_responses(bad, Disturbances())
    assert rep.stability.unstable and len(rep.tones) == 4
    assert report("table1 full").stability.stable
