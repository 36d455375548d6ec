"""The disturbance tones against independent routes (python-control's frequency response
of the description's state space; the compiled closed-form FRF through the rotor's rate
matrix), the seed D's hidden nutation mode under a 2x imbalance, the vibration tone as
a rate, and the tones that are off.

The two nutation poles and the modal split: the loop's nutation mode is the free rotor's
nutation continued as D's damping grows (mesg.reproduction_design.nutation_modes), O's
the free rotor's of the set O is built from, both as ``mesg stability`` lists them; the
tilt's modal terms and shares against scipy's eigenvectors of the loop without O (a
case where modes cancel, share 157 %, and one where the mode is the whole tilt); O's
pole's term in the rate output against O's own partial fractions (scipy.signal) times
the drive; which tones ring through it; the vibration as the measurand."""

import functools
import math
import warnings

import control
import numpy as np
import pytest
from scipy.linalg import eig, matrix_balance
from support.noise_gyros import LOOPS, loop

from mesg.blocks.decouplers import outer_statespace
from mesg.blocks.rotor import Formulation, rotor_statespace
from mesg.errors import MesgWarning
from mesg.loop import Loop, closed_loop_frf
from mesg.loop.description import pair
from mesg.loop.statespace import loop_statespace
from mesg.noise.disturbances import (
    OUTER_NUTATION,
    RESONANCE_GAIN,
    disturbance_responses,
    free_nutation_pole,
    tones_of,
)
from mesg.noise.inputs import noise_description
from mesg.noise.propagate import RAD_S_TO_DPH
from mesg.noise.sources import Disturbances
from mesg.reproduction_design import nutation_modes
from mesg.stability import classify_poles, rotor_modes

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


# --------------------------------------------------------------------------------------
# The two nutation poles, the modal terms and what a share means
# --------------------------------------------------------------------------------------

#: An anisotropic 18,000 rpm gyro (Jz = 2 Je, so its 2x imbalance falls near the
#: nutation) with the controller knobs ``params --tune`` proposed for it.
G18K = {"rotor": {"Jz": 2.0e-12, "Je": [1.00e-12, 1.06e-12], "spin_rpm": 18000.0,
                  "C": [3.0e-11, 3.6e-11], "gap_m": 3e-6, "radius_m": 1.5e-3},
        "electronics": {"Kv": [2.1e-9, 1.95e-9], "Ka": 2.54, "Ks": 600.0,
                        "Kn": [4.0e-6, 4.2e-6], "dac_limit_v": 1.25,
                        "sample_rate_hz": 20000.0, "compute_delay_samples": 0.25},
        "controller": {"lead_ratio": 30, "inner_damping_ratio": 0.2,
                       "inner_damping_corner": 0.6}}
#: Isotropic estimates of it: a nominal set O is built from.
G18K_NOMINAL = {"rotor": {"Jz": 2.0e-12, "Je": 1.03e-12, "spin_rpm": 18000.0, "C": 3.3e-11,
                          "gap_m": 3e-6, "radius_m": 1.5e-3},
                "electronics": {"Kv": 2.0e-9, "Ka": 2.54, "Ks": 600.0, "Kn": 4.1e-6,
                                "dac_limit_v": 1.25, "sample_rate_hz": 20000.0,
                                "compute_delay_samples": 0.25},
                "controller": G18K["controller"]}


@functools.cache
def g18k(configuration: str = "full", nominal: bool = False) -> Loop:
    from mesg.loop import LoopOptions
    from mesg.params import params_from_mapping

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)
        plant = params_from_mapping(G18K)
        design_set = params_from_mapping(G18K_NOMINAL) if nominal else None
        return Loop.build(plant, LoopOptions(configuration), nominal=design_set)


@functools.cache
def g18k_report(configuration: str = "full", nominal: bool = False):
    return disturbance_responses(g18k(configuration, nominal), Disturbances())


def _tone(rep, name):
    return {t.name: t for t in rep.tones}[name]


def feedback_expansion(lp: Loop, f_hz: float, phasor: np.ndarray):
    """The independent modal expansion of a torque tone in the loop's feedback part:
    scipy.linalg.eig of the *inner* loop's state space (the full loop without O: O is
    outside the feedback), the torque entering the rotor's states through the rotor's
    own torque columns (mesg.blocks.rotor), one term per eigenvalue.

    Returns (eigenvalues, terms (n, outputs), whole (outputs,), output names), outputs
    pos_x, pos_y, drive_x, drive_y."""
    from mesg.loop import LoopOptions

    inner = Loop.build(lp.plant, LoopOptions("inner", lp.options.formulation.value,
                                             inner=lp.options.inner.value),
                       nominal=lp.nominal, design=lp.design)
    ss = loop_statespace(inner)
    rotor = rotor_statespace(lp.plant, Formulation.RIGID_BODY)
    n = ss.A.shape[0]
    b = np.zeros(n, dtype=complex)
    b[[ss.states.index(name) for name in rotor.states]] = rotor.B[:, :2] @ phasor
    names = ("pos_x", "pos_y", "drive_x", "drive_y")
    c = ss.C[[ss.outputs.index(name) for name in names]]
    s = 2j * np.pi * f_hz
    values, left, right = eig(ss.A, left=True, right=True)
    terms = np.array([c @ right[:, i] * (left[:, i].conj() @ b)
                      / (left[:, i].conj() @ right[:, i]) / (s - values[i])
                      for i in range(n)])
    whole = c @ np.linalg.solve(s * np.eye(n) - ss.A, b)
    return values, terms, whole, names


def pair_term(values, terms, pole: complex) -> np.ndarray:
    """The term of the pole and of its conjugate."""
    i = int(np.argmin(np.abs(values - pole)))
    j = int(np.argmin(np.abs(values - np.conj(pole))))
    assert abs(values[i] - pole) < 1e-8 * abs(pole) and i != j
    return terms[i] + terms[j]


def outer_partial_fractions(lp: Loop, pole: complex, s: complex) -> np.ndarray:
    """O's term of its pole pair at s, 2x2 (rate_out per drive), from O's transfer
    functions' partial fractions (scipy.signal.ss2tf and residue: no eigenvectors)."""
    from scipy.signal import residue, ss2tf

    o = outer_statespace(lp.nominal, lp.options.outer, lp.options.outer_damping)
    out = np.zeros((2, 2), dtype=complex)
    for j in range(2):
        numerators, denominator = ss2tf(o.A, o.B, o.C, o.D, input=j)
        for i in range(2):
            r, p, _ = residue(numerators[i], denominator)
            for target in (pole, np.conj(pole)):
                k = int(np.argmin(np.abs(p - target)))
                assert abs(p[k] - target) < 1e-6 * abs(target)
                out[i, j] += r[k] / (s - p[k])
    return out


def share(term, whole) -> float:
    return float((term * np.conj(whole)).real / abs(whole) ** 2)


def test_the_two_nutation_poles_are_those_mesg_stability_lists():
    """The loop's nutation mode is the free rotor's nutation continued as D's damping
    grows (mesg.reproduction_design.nutation_modes, an independent identification); O's
    nutation pole is the free rotor's (det M(s) = 0) of the set O is built from. Both are
    poles of mesg stability's table, O's in block ``outer`` with the note "rotor
    nutation", the loop's in the feedback, with the same frequency and damping."""
    lp = g18k()
    rep = g18k_report()
    continued, _ = nutation_modes(lp.plant, lp.design, "damped")
    assert rep.nutation.value == pytest.approx(continued, rel=1e-9)
    free = rotor_modes(lp)["rotor nutation"]
    assert rep.outer_nutation.value == pytest.approx(free[np.argmax(free.imag)], rel=1e-9)
    poles = classify_poles(loop_statespace(lp), rotor_modes(lp))
    by_value = {p.value: p for p in poles}
    for named, block in ((rep.nutation, "inner"), (rep.outer_nutation, "outer")):
        pole = by_value[min(by_value, key=lambda v: abs(v - named.value))]
        assert pole.value == pytest.approx(named.value, rel=1e-9)
        assert pole.block == block
        assert named.frequency_hz == pytest.approx(pole.frequency_hz, rel=1e-12)
        assert named.damping == pytest.approx(pole.damping, rel=1e-12)
    assert not rep.outer_nutation.in_feedback and rep.nutation.in_feedback
    assert pole.note == "rotor nutation"
    # different poles: O's is nearly undamped, the loop's damped by D
    assert rep.outer_nutation.damping < 0.01 < 0.2 < rep.nutation.damping
    # with a nominal set, O carries the nominal rotor's nutation, not the true one's
    other = g18k_report(nominal=True)
    nominal_pole = free_nutation_pole(g18k(nominal=True).nominal)
    assert other.outer_nutation.value == pytest.approx(nominal_pole, rel=1e-9)
    # (H / Je with Je 1.03e-12 against the true rotor's sqrt(Je_x Je_y) = 1.0296e-12)
    assert abs(nominal_pole - free[np.argmax(free.imag)]) > 1e-4 * abs(nominal_pole)


def test_no_outer_pole_without_o():
    rep = g18k_report("inner")
    assert rep.outer_nutation is None and rep.nutation is not None
    assert rep.nutation.value == pytest.approx(g18k_report().nutation.value, rel=1e-9)
    for tone in rep.tones:
        assert tone.outer is None and tone.rings_through != OUTER_NUTATION


def test_a_modal_term_larger_than_the_whole_tilt_where_modes_cancel():
    """G18K's 1x imbalance (300 Hz): the loop's nutation mode's term in the tilt is 1.85
    times the tilt (share 157 %), because the 508 Hz pair's term (-104 %) cancels part of
    it; checked against an independent expansion (scipy eig of the inner loop), whose
    terms add up to the whole and whose shares add up to 1."""
    lp, rep = g18k(), g18k_report()
    tone = _tone(rep, "imbalance_1x")
    values, terms, whole, _ = feedback_expansion(lp, tone.frequency_hz,
                                                 1e-13 * np.array([1, -1j]))
    assert terms.sum(axis=0) == pytest.approx(whole, rel=1e-9)
    ks = np.array(lp.plant.electronics.Ks)
    assert tone.tilt_rad == pytest.approx(np.abs(whole[:2]) / ks, rel=1e-9)
    a = tone.tilt_axis
    term = pair_term(values, terms, rep.nutation.value)
    assert tone.nutation.tilt_rad == pytest.approx(np.abs(term[:2]) / ks, rel=1e-8)
    assert tone.nutation_tilt_share == pytest.approx(share(term[a], whole[a]), rel=1e-8)
    assert tone.nutation_tilt_rad > 1.5 * tone.tilt_rad[a]         # larger than the whole
    assert tone.nutation_tilt_share > 1.4
    # every pair's share, once: they add up to 1, and the most negative is the canceller
    upper = [i for i in range(values.size) if values[i].imag > 0]
    real = [i for i in range(values.size) if values[i].imag == 0]
    shares = {i: share(pair_term(values, terms, values[i])[a], whole[a]) for i in upper}
    shares.update({i: share(terms[i][a], whole[a]) for i in real})
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-9)
    nut = int(np.argmin(np.abs(values - rep.nutation.value)))
    canceller = min((i for i in shares if i != nut), key=shares.get)
    assert tone.tilt_cancelled_by_hz == pytest.approx(abs(values[canceller]) / (2 * np.pi),
                                                      rel=1e-9)
    assert tone.tilt_cancelled_share == pytest.approx(shares[canceller], rel=1e-8)
    assert tone.tilt_cancelled_share < -0.9


def test_the_modal_term_is_the_tilt_where_nothing_cancels():
    """The seed's D keeps the nutation mode at the free rotor's damping: Table 1's 2x
    imbalance (400 Hz, 1.1 Hz from it) is all that mode (share 100.7 %, term within 1 %
    of the tilt). The loop's mode and O's pole are the same number here (both the free
    rotor's nutation), and are kept apart all the same: the tilt's term against the
    inner loop's expansion."""
    lp = loop("table1", "full", "rigid-body", "seed")
    rep = disturbance_responses(lp, Disturbances())
    assert rep.nutation.value == pytest.approx(rep.outer_nutation.value, rel=1e-6)
    tone = _tone(rep, "imbalance_2x")
    values, terms, whole, _ = feedback_expansion(lp, 400.0, 1e-14 * np.array([1, -1j]))
    term = pair_term(values, terms, rep.nutation.value)
    a = tone.tilt_axis
    assert tone.nutation_tilt_share == pytest.approx(share(term[a], whole[a]), rel=1e-6)
    assert tone.nutation_tilt_share == pytest.approx(1.0, abs=0.02)
    assert tone.nutation_tilt_rad == pytest.approx(tone.tilt_rad[a], rel=0.02)
    # the rate output: D hides the loop's mode from it, O's pole carries it
    assert abs(tone.nutation.rate_out_share[tone.rate_axis]) < 0.05
    assert tone.rings_through == OUTER_NUTATION


def test_the_rate_output_rings_through_os_pole_in_its_resonance_only():
    """G18K: O's pole pair's term of the rate output (O's own partial fractions times
    the drive, independent of eigenvectors) carries nearly all of it at every tone; only
    the 2x tone (600 Hz, 17 Hz from O's 583 Hz pole, gain 16.5) is in its resonance and
    rings through it; 1x (300 Hz) and the ripple (1800 Hz) do not."""
    lp, rep = g18k(), g18k_report()
    pole = rep.outer_nutation
    zeta, fn = pole.damping, pole.frequency_hz
    for name, phasor, rings in (("imbalance_1x", 1e-13 * np.array([1, -1j]), None),
                                ("imbalance_2x", 1e-14 * np.array([1, -1j]), OUTER_NUTATION),
                                ("motor_ripple", 1e-14 * np.array([1, 0j]), None)):
        tone = _tone(rep, name)
        _, _, whole, names = feedback_expansion(lp, tone.frequency_hz, phasor)
        drive = whole[names.index("drive_x"):names.index("drive_y") + 1]
        s = 2j * np.pi * tone.frequency_hz
        term = outer_partial_fractions(lp, pole.value, s) @ drive
        o = outer_statespace(lp.nominal, lp.options.outer)
        rate = o.C @ np.linalg.solve(s * np.eye(o.A.shape[0]) - o.A, o.B @ drive) \
            + o.D @ drive
        assert tone.rate_out_v == pytest.approx(np.abs(rate), rel=1e-8), name
        assert tone.outer.rate_out_v == pytest.approx(np.abs(term), rel=1e-6), name
        axis = tone.rate_axis
        assert tone.outer.rate_out_share[axis] == pytest.approx(
            share(term[axis], rate[axis]), rel=1e-6), name
        r = tone.frequency_hz / fn
        assert tone.outer.resonance_gain == pytest.approx(
            1 / abs(1 - r ** 2 + 2j * zeta * r), rel=1e-12)
        assert tone.outer.rate_out_share[axis] > 0.9
        assert tone.rings_through == rings, name
        assert (tone.outer.resonance_gain >= RESONANCE_GAIN) == (rings is not None)
    two = _tone(rep, "imbalance_2x")
    assert 15 < two.outer.resonance_gain < 18


def test_vibration_is_a_rate_input_read_with_the_rate_response():
    """The vibration tone is the measurand: listed apart from the disturbances, its
    reading is H(f) / H(1 Hz) of rate_x -> rate_out_y (the compiled closed-form FRF),
    gain and phase."""
    lp = g18k()
    rep = g18k_report()
    assert [t.name for t in rep.rate_inputs] == ["vibration"]
    assert "vibration" not in [t.name for t in rep.disturbance_tones]
    vib = rep.rate_inputs[0]
    assert vib.rate_input and vib.rings_through is None
    frf = closed_loop_frf(lp, [1.0, vib.frequency_hz])
    h = frf.data[:, frf.outputs.index("rate_out_y"), frf.inputs.index("rate_x")]
    assert vib.reading_gain == pytest.approx(abs(h[1] / h[0]), rel=1e-9)
    assert vib.reading_phase_deg == pytest.approx(np.degrees(np.angle(h[1] / h[0])),
                                                  abs=1e-7)
    for tone in rep.disturbance_tones:
        assert math.isnan(tone.reading_gain) and not tone.rate_input
