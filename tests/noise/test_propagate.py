"""Each source's PSD through the exact loop: continuous against digital, a white torque
against python-control (mesg's state space exported, and the independently built loop
through the rotor's rate matrix), superposition of the sources, the isotropic symmetry,
the spin jitter's operating point, the rate-equivalent units by hand, the dither check
and the validation."""

import functools
import math
from dataclasses import replace

import control
import numpy as np
import pytest
from scipy.linalg import matrix_balance
from support.noise_gyros import LOOPS as NOISE_LOOPS
from support.noise_gyros import loop
from support.python_control import balanced_frequency_response, python_control_loop

from mesg.digital.model import DigitalOptions
from mesg.errors import ConfigurationError
from mesg.loop import Loop, closed_loop_frf
from mesg.loop.description import pair
from mesg.noise.inputs import noise_description
from mesg.noise.propagate import (
    OUTPUTS,
    RAD_S_TO_DPH,
    SCALE_REF_HZ,
    dither_steps,
    propagate,
    quantiser_steps,
    resolve_sources,
)
from mesg.noise.sources import BOLTZMANN, SOURCES, NoiseModel

LOW = np.geomspace(0.05, 10.0, 25)
F = np.geomspace(0.01, 9000.0, 60)
F_LOW = 1e-4
RATE = (10.0, -6.0)     # deg/s: the spin jitter's operating point where it is wanted


LOOPS = {**NOISE_LOOPS, "anisotropic inner": ("anisotropic", "inner")}
ALL = NoiseModel(applied_rate_dps=RATE)


@functools.cache
def prop(name: str, domain: str, f_key: str = "F"):
    f = {"F": F, "LOW": LOW}[f_key]
    return propagate(loop(*LOOPS[name]), ALL, f, domain=domain, f_low_hz=F_LOW)


@pytest.mark.parametrize("name", list(LOOPS))
def test_continuous_and_digital_totals_agree_below_10hz(name):
    c, d = prop(name, "continuous", "LOW"), prop(name, "digital", "LOW")
    assert c.domain == "continuous" and d.domain == "digital"
    assert np.max(np.abs(d.total[:, :2] / c.total[:, :2] - 1)) < 1e-2
    # rate-equivalent, over each domain's own scale factor
    assert np.max(np.abs(d.rate_asd_dph(d.total) / c.rate_asd_dph(c.total) - 1)) < 1e-2
    assert np.allclose(d.scale_factor, c.scale_factor, rtol=2e-3)
    # per source too, where a source matters (>1 % of the total)
    big = c.psd[:, :, :2] > 1e-2 * c.total[None, :, :2]
    assert np.max(np.abs(d.psd[:, :, :2][big] / c.psd[:, :, :2][big] - 1)) < 1.5e-2


def test_continuous_and_digital_part_near_nyquist():
    """They are two systems: the agreement above is a finding, not an identity."""
    f = np.array([9000.0])
    c = propagate(loop(), ALL, f, domain="continuous")
    d = propagate(loop(), ALL, f, domain="digital")
    assert abs(d.total[0, 0] / c.total[0, 0] - 1) > 0.1


def _balanced_ss(loop_: Loop, inputs, outputs) -> control.StateSpace:
    d = noise_description(loop_)
    ss = d.statespace(None, list(outputs))
    cols = [d.inputs.index(n) for n in inputs]
    a, t = matrix_balance(ss.A, permute=False, separate=False)
    ti = np.linalg.inv(t)
    return control.ss(a, ti @ ss.B[:, cols], ss.C @ t, ss.D[:, cols])


@pytest.mark.parametrize("name", ["table1 full", "table1 full seed D", "table1 full paper",
                                  "anisotropic full"])
def test_white_torque_psd_is_h_times_h_squared_python_control(name):
    """Brownian (white torque 4kTC per axis) and amplifier (white vc, the torque -Kv e):
    S_y = sum_c |H_yc|^2 h_c, with H from python-control's frequency response of the
    description's state space."""
    lp = loop(*LOOPS[name])
    outputs = pair("rate_out") + pair("pos_clean")
    sys = _balanced_ss(lp, pair("torque_noise"), outputs)
    h = np.moveaxis(control.frequency_response(sys, 2 * np.pi * F).complex, -1, 0)
    c = prop(name, "continuous")
    brownian = np.array(ALL.brownian_nm2_per_hz(lp.plant.rotor.C))
    expected = (np.abs(h) ** 2 * brownian).sum(axis=2)
    assert np.max(np.abs(c.psd[SOURCES.index("brownian"), :, :4] / expected - 1)) < 1e-8
    kv = np.array(lp.plant.electronics.Kv)
    expected = (np.abs(h * kv) ** 2).sum(axis=2) * ALL.amplifier_v_per_rthz ** 2
    assert np.max(np.abs(c.psd[SOURCES.index("amplifier"), :, :4] / expected - 1)) < 1e-8


@pytest.mark.parametrize("name", ["table1 full", "fast full", "anisotropic inner"])
def test_white_torque_psd_against_the_independent_python_control_loop(name):
    """The loop built from python-control's own primitives (tests/support; its seed O is
    for an isotropic nominal, hence the anisotropic rotor's inner loop), which has no
    torque input: the rate enters the rigid body as the torque N(s) Omega, so
    H_torque = H_rate N(s)^-1."""
    lp = loop(*LOOPS[name])
    sys = python_control_loop(lp)
    h_rate = balanced_frequency_response(sys, F)[:, 4:6, 0:2]     # rate -> rate_out
    r = lp.plant.rotor
    s = 2j * np.pi * F
    n = -np.array([[[r.Je[0] * si, r.H], [-r.H, r.Je[1] * si]] for si in s])
    h_torque = h_rate @ np.linalg.inv(n)
    brownian = np.array(ALL.brownian_nm2_per_hz(r.C))
    expected = (np.abs(h_torque) ** 2 * brownian).sum(axis=2)
    got = prop(name, "continuous").psd[SOURCES.index("brownian"), :, :2]
    assert np.max(np.abs(got / expected - 1)) < 1e-8


@pytest.mark.parametrize("name", ["table1 full", "anisotropic full"])
@pytest.mark.parametrize("domain", ["continuous", "digital"])
def test_sources_superpose(name, domain):
    """Each source's PSD in the whole model is what that source alone gives, and the
    total is their sum (the sources are independent)."""
    lp = loop(*LOOPS[name])
    whole = propagate(lp, ALL, F[:-1], domain=domain, f_low_hz=F_LOW)
    assert whole.sources == SOURCES and whole.outputs == OUTPUTS
    assert whole.psd.shape == (len(SOURCES), F.size - 1, len(OUTPUTS))
    for i, source in enumerate(SOURCES):
        alone = propagate(lp, ALL.only(source), F[:-1], domain=domain, f_low_hz=F_LOW)
        assert np.allclose(alone.total, whole.psd[i], rtol=1e-12, atol=0), source
        assert np.all(np.delete(alone.psd, i, axis=0) == 0), source
        assert np.all(whole.psd[i][:, :4] > 0), source
    assert np.allclose(whole.total, whole.psd.sum(axis=0), rtol=1e-15)


def test_isotropic_loop_is_symmetric_and_the_anisotropic_one_is_not():
    for domain in ("continuous", "digital"):
        iso = prop("table1 full", domain)
        no_spin = np.arange(len(SOURCES)) != SOURCES.index("spin")   # spin: (-Wy, Wx)
        p = iso.psd[no_spin]
        for a, b in ((0, 1), (2, 3), (4, 5), (6, 7)):
            assert np.allclose(p[..., a], p[..., b], rtol=1e-9, atol=0), (domain, a)
        assert iso.scale_factor[0] == pytest.approx(iso.scale_factor[1], rel=1e-12)
        aniso = prop("anisotropic full", domain)
        ratio = aniso.psd[no_spin][..., 0] / aniso.psd[no_spin][..., 1]
        assert np.max(np.abs(ratio - 1)) > 1e-2, domain


@pytest.mark.parametrize("domain", ["continuous", "digital"])
def test_spin_jitter_needs_a_rate_and_scales_as_its_square(domain):
    lp = loop()
    f = np.array([0.5, 1.0, 5.0])
    i = SOURCES.index("spin")
    at_rest = propagate(lp, NoiseModel(), f, domain=domain)
    assert np.all(at_rest.psd[i] == 0)
    assert not resolve_sources(lp, NoiseModel(), 1e-3)[i].active
    one = propagate(lp, NoiseModel(applied_rate_dps=(10.0, 0.0)), f, domain=domain)
    two = propagate(lp, NoiseModel(applied_rate_dps=(20.0, 0.0)), f, domain=domain)
    assert np.allclose(two.psd[i], 4 * one.psd[i], rtol=1e-12)
    assert np.allclose(np.delete(two.psd, i, 0), np.delete(one.psd, i, 0), rtol=1e-15)
    # the jitter's torque H eps (-Wy, Wx): a rate about x is the torque on y, rebalanced
    # on the y output as the rate eps Wx (the gyroscopic torque of eps Wx about x)
    j = NoiseModel().spin_jitter_per_rthz
    rate = one.rate_asd_dph()[i]
    assert rate[1, 1] == pytest.approx(10.0 * 3600.0 * j, rel=1e-2)
    assert rate[1, 0] < 1e-2 * rate[1, 1]
    other = propagate(lp, NoiseModel(applied_rate_dps=(0.0, -10.0)), f, domain=domain)
    rate = other.rate_asd_dph()[i]
    assert rate[1, 0] == pytest.approx(10.0 * 3600.0 * j, rel=1e-2)
    # one jitter drives both axes coherently: with both rates, each axis sees its own
    both = propagate(lp, NoiseModel(applied_rate_dps=(10.0, -10.0)), f, domain=domain)
    assert both.rate_asd_dph()[i][1] == pytest.approx([36000 * j, 36000 * j], rel=2e-2)


@pytest.mark.parametrize("name", ["table1 full", "anisotropic full", "fast full"])
@pytest.mark.parametrize("domain", ["continuous", "digital"])
def test_rate_equivalent_torque_noise_by_hand(name, domain):
    """At low frequency the full loop rebalances a torque T on an axis as the rate T / H:
    the Brownian torque sqrt(4 k T C) / H rad/s/sqrt(Hz), the amplifier's Kv e_a / H, the
    flicker's T_f / H at 1 Hz, the random walk's T_rw / H at 1 Hz — in deg/h/sqrt(Hz)."""
    lp = loop(*LOOPS[name])
    r, e = lp.plant.rotor, lp.plant.electronics
    f = np.array([0.2, 1.0])
    p = propagate(lp, ALL, f, domain=domain, f_low_hz=F_LOW)
    asd = p.rate_asd_dph()                     # (source, f, axis)
    brownian = np.sqrt(4 * BOLTZMANN * ALL.temperature_k * np.array(r.C)) / r.H * RAD_S_TO_DPH
    assert asd[SOURCES.index("brownian")] == pytest.approx(np.tile(brownian, (2, 1)),
                                                            rel=1e-2)
    amplifier = np.array(e.Kv) * ALL.amplifier_v_per_rthz / r.H * RAD_S_TO_DPH
    assert asd[SOURCES.index("amplifier")] == pytest.approx(np.tile(amplifier, (2, 1)),
                                                             rel=1e-2)
    bias = ALL.bias_flicker_nm_per_rthz / r.H * RAD_S_TO_DPH
    assert asd[SOURCES.index("bias"), 1] == pytest.approx([bias, bias], rel=1e-2)
    rrw = ALL.rrw_nm_per_rthz / r.H * RAD_S_TO_DPH
    assert asd[SOURCES.index("rrw"), 1] == pytest.approx([rrw, rrw], rel=1e-2)
    # Table 1's Brownian figure itself: 4 k T C = 6.97e-31 (N m)^2/Hz, over H = 1.797e-9
    if name == "table1 full":
        assert brownian[0] == pytest.approx(math.sqrt(4 * 1.380649e-23 * 300 * 4.21e-11)
                                            / (1.43e-12 * 1.2e4 * math.pi / 30)
                                            * 180 / math.pi * 3600, rel=1e-9)
        assert 0.08 < brownian[0] < 0.11


def test_scale_factor_and_tilt():
    c = prop("table1 full", "continuous")
    lp = loop()
    e, r = lp.plant.electronics, lp.plant.rotor
    # the rigid-body full loop's scale factor at 1 Hz: H / Kv (DESIGN 16.17 mV/(deg/s))
    assert c.scale_factor == pytest.approx([r.H / e.Kv[0]] * 2, rel=1e-3)
    frf = closed_loop_frf(lp, [SCALE_REF_HZ])
    ref = frf.data[0, [frf.outputs.index("rate_out_x"), frf.outputs.index("rate_out_y")]][
        :, [frf.inputs.index("rate_y"), frf.inputs.index("rate_x")]]
    assert c.scale_factor == pytest.approx(np.abs(np.diag(ref)), rel=1e-10)
    assert np.array_equal(c.ks, np.array(e.Ks))
    assert np.allclose(c.tilt_asd(), np.sqrt(c.psd[..., 2:4]) / np.array(e.Ks), rtol=1e-15)
    assert np.allclose(c.rate_asd_dph(c.total),
                       np.sqrt(c.total[:, :2]) / c.scale_factor * RAD_S_TO_DPH, rtol=1e-15)


def test_the_adc_reads_position_plus_pickoff_noise():
    """OUTPUTS: rate_out, pos (the rotor), adc (pos + pick-off noise), dac (command + DAC
    noise); the pick-off's own noise appears at the ADC but is what the loop fights at pos."""
    for domain in ("continuous", "digital"):
        p = prop("table1 full", domain)
        i = SOURCES.index("pickoff")
        # the full loop follows the measured position: the rotor moves by -n (pos ~ n)
        # while what the ADC reads, pos + n, is small
        low = F < 10.0
        assert np.all(p.psd[i][low, 4] < 1e-2 * p.psd[i][low, 2])
        # the dac source at the dac output: the noise itself plus the loop's reaction
        j = SOURCES.index("dac")
        hi = F > 3000
        assert np.allclose(p.psd[j][hi, 6], ALL.dac_v_per_rthz ** 2, rtol=0.5)


def test_dither_steps():
    lp = loop()
    default = dither_steps(lp, NoiseModel())
    assert default["adc"] > 1 and default["dac"] > 1
    coarse = dither_steps(lp, NoiseModel(adc_bits=16))
    assert coarse["adc"] < 1 < coarse["dac"]
    ideal = dither_steps(lp, NoiseModel(adc_bits=0, dac_bits=0))
    assert ideal == {"adc": math.inf, "dac": math.inf}
    # by hand: above 1 Hz the ADC sees at least the white pick-off noise over the band
    fs = lp.plant.electronics.sample_rate_hz
    white = NoiseModel().pickoff_v_per_rthz * math.sqrt(fs / 2 - 1.0)
    adc_step, _ = quantiser_steps(lp, NoiseModel())
    assert white / adc_step < default["adc"] < 2 * white / adc_step
    # 8 bits fewer: the steps are 256 times larger and the signal quantised the same (the
    # converter's own quantisation error is not counted as its dither)
    assert default["adc"] / coarse["adc"] == pytest.approx(256, rel=1e-6)


def test_quantisers_are_white_at_step_squared_over_12():
    lp = loop()
    fs = lp.plant.electronics.sample_rate_hz
    noise = NoiseModel(adc_bits=12, dac_bits=14)
    adc, dac = quantiser_steps(lp, noise)
    assert adc == 20.0 / 4096 and dac == 2 * lp.plant.electronics.dac_limit_v / 2**14
    sources = {s.name: s for s in resolve_sources(lp, noise, 1e-3)}
    for name, step in (("adc_quantisation", adc), ("dac_quantisation", dac)):
        s = sources[name]
        assert s.quantiser and s.active
        (law,), (law_y,) = s.channels
        assert law.alpha == 0 and law.h == pytest.approx(2 / fs * step**2 / 12, rel=1e-12)
        assert law_y == law
    assert not sources["adc_quantisation"].active or adc > 0
    off = {s.name: s for s in resolve_sources(lp, replace(noise, adc_bits=0), 1e-3)}
    assert not off["adc_quantisation"].active


def test_paper_formulation_scale_factor_is_not_flat():
    """DESIGN §1: in the paper form the lambda/s term dominates the rate response below
    C/(2 pi Jz) = 4.7 Hz; the rate-equivalent noise divides by the 1 Hz scale factor."""
    c = prop("table1 full paper", "continuous")
    rigid = prop("table1 full", "continuous")
    assert c.scale_factor[0] > 1.5 * rigid.scale_factor[0]
    # the torque sources' rate_out PSDs are the same loop response in both forms
    i = SOURCES.index("brownian")
    assert np.allclose(c.psd[i][:, :2], rigid.psd[i][:, :2], rtol=1e-2)


def test_stability_is_reported_not_refused():
    bad = loop("table1", "inner", "rigid-body", "seed", 0.0)
    for domain in ("continuous", "digital"):
        p = propagate(bad, ALL, np.array([1.0, 10.0]), domain=domain)
        assert p.stability.unstable and p.stability.domain == domain
    assert prop("table1 full", "digital").stability.stable


@pytest.mark.parametrize(("frequency", "domain", "match"), [
    ([], "digital", "1-D increasing"),
    ([1.0, 1.0], "digital", "1-D increasing"),
    ([2.0, 1.0], "continuous", "1-D increasing"),
    ([0.0, 1.0], "continuous", "1-D increasing"),
    ([1.0, np.nan], "continuous", "1-D increasing"),
    ([[1.0, 2.0]], "continuous", "1-D increasing"),
    ([1.0, 10000.0], "digital", "Nyquist"),
    ([1.0, 2.0], "analog", "expected continuous or digital"),
])
def test_validation(frequency, domain, match):
    with pytest.raises(ConfigurationError, match=match):
        propagate(loop(), ALL, np.array(frequency, dtype=float), domain=domain)


def test_options_choose_the_dsp_but_not_its_converters():
    """propagate takes the options' method and prewarp and ignores their ADC/DAC: the
    noise model's converters are the ones analysed."""
    lp = loop()
    f = np.array([1.0, 100.0, 2000.0])
    plain = propagate(lp, ALL, f, options=DigitalOptions())
    converters = propagate(lp, ALL, f, options=DigitalOptions(adc_bits=8, dac_bits=8))
    assert np.array_equal(plain.psd, converters.psd)
    other = propagate(lp, ALL, f, options=DigitalOptions(method="zoh"))
    assert not np.allclose(other.psd, plain.psd, rtol=1e-3, atol=0)
