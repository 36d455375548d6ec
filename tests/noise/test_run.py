"""Acceptance of the noise run: the simulated 20 kHz loop's Welch PSD against the exact
digital propagation, source by source and all together, on Table 1 and on an anisotropic
gyro, within the chi-square scatter of the averaged segments; the quantisers (dithered:
the additive model holds; coarse or alone: it does not); chunk invariance, seeds and
superposition; the block averages' Allan deviation against the exact one; the
continuous propagation below 10 Hz; validation and the stability guard.

The expectation of a Welch bin is not the PSD at the bin: it is the PSD smoothed by the
Hann window's spectral kernel (a 1/f^2 rate output is 1.5x its bin-2 value there).
:func:`expected_welch` computes it from the propagation on a grid four times finer than
the bins (the kernel in closed form, +-32 bins; bins from 2 up, where removing each
segment's mean changes nothing, since the periodic Hann window's DFT vanishes there).
The scatter: a bin averaged over K half-overlapping Hann segments has relative variance
1.056 / K (Welch 1967), and adjacent bins correlate (|rho|^2 = 4/9 and 1/36 at one and
two bins), so the mean ratio over a band of M bins has relative standard deviation
sqrt(1.056 x 1.944 / (K M)). Each band's mean ratio must lie within Z_MAX of them.

Runs are short (10 s of record after 1 s of settling, 8192-sample segments: K = 47), so
the bands are wide: bins [2, 8), [8, 32), ..., [2048, 4096) (4.9 Hz to 10 kHz).
"""

import functools
import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import welch
from support.noise_gyros import loop as shared_loop

from mesg.digital.frf import digital_frf
from mesg.digital.model import DigitalOptions
from mesg.errors import ConfigurationError
from mesg.guard import UnstableLoopError
from mesg.loop import Loop
from mesg.noise.allan import allan_deviation, allan_variance_from_psd
from mesg.noise.analysis import psd_function
from mesg.noise.propagate import RAD_S_TO_DPH, dither_steps, propagate
from mesg.noise.run import RUN_OUTPUTS, NoiseRun, _Welch, noise_run
from mesg.noise.sources import SOURCES, Disturbances, NoiseModel, NoiseSpec

FS = 20000.0
DURATION, SETTLE, NPERSEG = 10.0, 1.0, 8192
F_LOW = 0.1 / (DURATION + SETTLE)          # the run's default flicker f_low
EDGES = (2, 8, 32, 128, 512, 2048, NPERSEG // 2)
VARIANCE = 1.056 * 1.944                   # overlap x adjacent-bin correlation
Z_MAX = 4.5
#: Every source on, and a case rate for the spin jitter.
ALL = NoiseModel(applied_rate_dps=(30.0, -20.0))
NOT_QUANTISERS = tuple(s for s in SOURCES if "quantisation" not in s)


def loop(name: str = "table1", configuration: str = "full", inner: str = "damped",
         k: float | None = None) -> Loop:
    return shared_loop(name, configuration, "rigid-body", inner, k)


# ---------------------------------------------------------------------------------------
# The expectation of a Welch estimate


def hann_kernel(nu: np.ndarray, n: int) -> np.ndarray:
    """|W(nu)|^2 of the periodic Hann window of n samples, nu in cycles per sample
    (0.5 D(nu) - 0.25 D(nu - 1/n) - 0.25 D(nu + 1/n), D the Dirichlet kernel)."""
    def dirichlet(x):
        return np.exp(-1j * np.pi * x * (n - 1)) * np.sin(np.pi * x * n) / np.sin(np.pi * x)

    w = 0.5 * dirichlet(nu) - 0.25 * dirichlet(nu - 1.0 / n) - 0.25 * dirichlet(nu + 1.0 / n)
    return np.abs(w) ** 2


def expected_welch(one_sided, nperseg: int, fs: float, bins: np.ndarray | None = None,
                   sub: int = 4, reach: int = 32) -> np.ndarray:
    """E[Welch PSD] at ``bins`` (default 0 .. nperseg/2) of a sequence with the one-sided
    PSD ``one_sided`` (f -> (n_f, ...)): the two-sided PSD on the circle convolved with
    the window's kernel, |offset| < reach bins, on midpoints (j + 1/2) fs / (sub nperseg)
    (folded at 0 and fs/2), scaled as scipy's density."""
    bins = np.arange(nperseg // 2 + 1) if bins is None else np.asarray(bins)
    size = sub * nperseg
    step = fs / size
    taps = np.arange(-reach * sub, reach * sub)
    index = bins[:, None] * sub - taps[None, :] - 1
    index = np.where(index < 0, -index - 1, index)
    index = np.where(index >= size // 2, size - 1 - index, index)
    needed, where = np.unique(index, return_inverse=True)
    where = where.reshape(index.shape)
    s = np.asarray(one_sided((needed + 0.5) * step))
    kernel = hann_kernel((taps + 0.5) / size, nperseg)
    out = np.zeros((bins.size,) + s.shape[1:])
    for t, weight in enumerate(kernel):          # all terms >= 0: no cancellation
        out += weight * s[where[:, t]]
    window = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nperseg) / nperseg)
    return out * step / (fs * np.sum(window ** 2))


def test_expected_welch_of_white_and_random_walk():
    """The helper itself: white noise comes out flat, and a random walk's (1/f^2)
    expectation is what scipy's Welch of 4000 segments of one converges to, 1.48 times
    its PSD at bin 2 (the smoothing the helper exists for)."""
    white = expected_welch(lambda f: np.ones((f.size, 1)), 1024, 1.0)
    assert np.allclose(white[1:-1], 1.0, rtol=1e-8)
    n = 256
    walk = np.cumsum(np.random.default_rng(0).standard_normal(n * 2000))
    _, p = welch(walk, fs=1.0, nperseg=n)
    segments = 2 * 2000 - 1
    law = expected_welch(lambda f: (2.0 / (4 * np.sin(np.pi * f) ** 2))[:, None], n, 1.0)
    ratio = p[2:40] / law[2:40, 0]
    assert np.all(np.abs(ratio - 1) < 5 * math.sqrt(1.056 / segments)), ratio
    point = 2.0 / (4 * np.sin(np.pi * 2 / n) ** 2)
    assert law[2, 0] / point == pytest.approx(1.48, abs=0.01)
    assert np.all(np.abs(p[2:5] / point - 1) > 0)


# ---------------------------------------------------------------------------------------
# Runs and expectations, each computed once


@functools.cache
def run(gyro_name: str, key: str, seed: int, duration: float = DURATION,
        nperseg: int = NPERSEG, **options) -> NoiseRun:
    return noise_run(loop(gyro_name), MODELS[key], duration, np.random.default_rng(seed),
                     settle_s=SETTLE, nperseg=nperseg, **options)


MODELS = {name: ALL.only(name) for name in SOURCES} | {
    "all": ALL,
    # quantisers dithered by the pick-off noise, coarse enough to show (16 % of the
    # white pick-off's PSD; 98 % of the low-frequency rate noise)
    "adc 16 bit over 1 V + pickoff": replace(ALL.only("pickoff"), adc_bits=16,
                                             adc_range_v=1.0),
    "dac 12 bit + pickoff": replace(ALL.only("pickoff"), dac_bits=12),
    "both": replace(ALL.only("pickoff"), adc_bits=16, adc_range_v=1.0, dac_bits=12),
    "coarse adc at rest": replace(NoiseModel(), adc_bits=16),
    "adc quantiser alone": NoiseModel().only("adc_quantisation"),
    "dac quantiser alone": NoiseModel().only("dac_quantisation"),
    "pickoff at rest": NoiseModel().only("pickoff"),
    "amplifier at rest": NoiseModel().only("amplifier"),
    "pickoff + amplifier at rest": replace(NoiseModel().only("pickoff"),
                                           amplifier_v_per_rthz=1e-6),
}


@functools.cache
def expectation(gyro_name: str, key: str = "all") -> tuple[np.ndarray, np.ndarray]:
    """Per source, the expected Welch PSD of the four run outputs, (bins, source, 4), and
    the digital propagation's total rate PSD (deg/h)^2/Hz on the midpoint grid
    (grid, 2) with its frequencies."""
    lp = loop(gyro_name)

    def per_source(f):
        p = propagate(lp, MODELS[key], f, domain="digital", f_low_hz=F_LOW)
        per_source.last = p
        return np.moveaxis(p.psd[..., :4], 0, 1)       # (f, source, 4)

    out = expected_welch(per_source, NPERSEG, FS)
    return out, per_source.last


def band_z(sim: NoiseRun, expected: np.ndarray, edges=EDGES) -> tuple[np.ndarray, np.ndarray]:
    """(mean ratio, z) per band and output, shape (bands, 4)."""
    ratio = sim.psd[1:-1] / expected[2:-1]
    means, zs = [], []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        part = ratio[lo - 2:hi - 2]
        mean = part.mean(axis=0)
        means.append(mean)
        zs.append((mean - 1.0) / math.sqrt(VARIANCE / (sim.segments * part.shape[0])))
    return np.array(means), np.array(zs)


CASES = [(g, s) for g in ("table1", "anisotropic") for s in (*NOT_QUANTISERS, "all")]


@pytest.mark.parametrize(("gyro_name", "source"), CASES)
def test_each_source_and_all_match_the_digital_propagation(gyro_name, source):
    seed = 1000 * ("table1", "anisotropic").index(gyro_name) + (
        (*NOT_QUANTISERS, "all").index(source))
    sim = run(gyro_name, source, seed)
    expected, _ = expectation(gyro_name)
    e = expected.sum(axis=1) if source == "all" else expected[:, SOURCES.index(source)]
    assert sim.segments == 2 * int(DURATION * FS) // NPERSEG - 1
    assert sim.saturated_samples == 0 and sim.lost_at_s is None
    assert sim.stability.stable
    assert np.array_equal(sim.frequency_hz, np.arange(1, NPERSEG // 2 + 1) * FS / NPERSEG)
    means, z = band_z(sim, e)
    assert np.max(np.abs(z)) < Z_MAX, (gyro_name, source, np.round(means, 3), np.round(z, 2))


def test_anisotropic_gyro_differs_between_its_axes():
    """The anisotropic check above is not Table 1 again: its axes differ."""
    expected, _ = expectation("anisotropic")
    total = expected.sum(axis=1)
    assert np.max(np.abs(total[2:-1, 0] / total[2:-1, 1] - 1)) > 0.01
    t1, _ = expectation("table1")
    assert np.max(np.abs(total[2:-1, 0] / t1.sum(axis=1)[2:-1, 0] - 1)) > 0.01


def test_dithered_quantisers_follow_the_additive_model():
    """An ADC of 16 bits over +-1 V (step 31 uV) under the 200 nV/sqrt(Hz) pick-off noise
    (0.9 steps rms) and a 12-bit DAC (0.6 mV) under the command's fluctuations (2 steps):
    the runs, quantising for real, agree with pick-off + step^2/12 white — and visibly
    not with the pick-off alone."""
    lp = loop()
    expected, _ = expectation("table1", "both")
    pickoff = expected[:, SOURCES.index("pickoff")]
    for key, name, seed in (("adc 16 bit over 1 V + pickoff", "adc_quantisation", 7),
                            ("dac 12 bit + pickoff", "dac_quantisation", 8)):
        steps = dither_steps(lp, MODELS[key])
        assert 0.5 < steps[name[:3]] < 5, steps
        sim = run("table1", key, seed)
        with_quantiser = pickoff + expected[:, SOURCES.index(name)]
        means, z = band_z(sim, with_quantiser)
        assert np.max(np.abs(z)) < Z_MAX, (key, np.round(means, 3), np.round(z, 2))
        without, z0 = band_z(sim, pickoff)
        if name == "adc_quantisation":        # +19 % everywhere the white noise rules
            assert np.all(without[-2:, :2] > 1.12), np.round(without, 3)
        else:                                  # the DAC's steps dominate the rate noise
            assert np.all(without[:3, :2] > 10), np.round(without, 3)
        assert np.max(z0) > 10


def test_a_coarse_adc_at_rest_breaks_the_additive_model():
    """The default model with a 16-bit ADC over +-10 V (0.3 mV steps) at rest: the noise
    at its input spans 0.38 steps (dither check < 1) and the quantiser is no additive
    white source: the position hides inside one step while the torque noise wanders it,
    then the loop answers whole steps — 4x the predicted rate noise power below 300 Hz,
    0.6-0.7x above 1.2 kHz, where the pick-off noise the model adds never passes."""
    lp = loop()
    model = MODELS["coarse adc at rest"]
    assert dither_steps(lp, model)["adc"] < 1
    sim = run("table1", "coarse adc at rest", 11)
    f = sim.frequency_hz[:-1]
    point = propagate(lp, model, f, domain="digital", f_low_hz=F_LOW).total[:, :4]
    ratio = sim.psd[:-1] / point
    low, high = (f >= 10) & (f < 300), (f >= 1250)
    assert np.all(ratio[low, :2].mean(axis=0) > 2.0), ratio[low].mean(axis=0)
    assert np.all(ratio[high, :2].mean(axis=0) < 0.85), ratio[high].mean(axis=0)


@pytest.mark.parametrize("key", ["adc quantiser alone", "dac quantiser alone"])
def test_a_quantiser_alone_at_rest_is_silent(key):
    """Without noise to dither it, a quantiser of a rotor at rest reads and writes 0:
    the run is exactly zero where the additive model predicts step^2/12 white."""
    sim = run("table1", key, 3, duration=1.0, nperseg=4096)
    assert np.all(sim.psd == 0.0) and np.all(sim.averages == 0.0)
    analytic = propagate(loop(), MODELS[key], sim.frequency_hz[:-1], domain="digital")
    assert np.all(analytic.total[:, :2] > 0)


def test_quantiser_alone_under_a_rate_is_deterministic_not_white():
    """Each source alone (NoiseModel.only) for the quantisers: under the case rate the
    undithered ADC settles into a limit cycle, several times the additive model's
    power at low frequency and less above 1 kHz."""
    sim = run("table1", "adc_quantisation", 4)
    expected, _ = expectation("table1")
    means, z = band_z(sim, expected[:, SOURCES.index("adc_quantisation")])
    assert np.all(means[:3, :2] > 2) and np.all(means[-2:, :2] < 0.9), np.round(means, 2)


# ---------------------------------------------------------------------------------------
# Chunks, seeds, superposition, the averages


SHORT = {"duration_s": 1.0, "settle_s": 0.25, "nperseg": 4096}


def short(model: NoiseModel, seed: int, lp: Loop | None = None, **kw) -> NoiseRun:
    return noise_run(lp or loop(), model, rng=np.random.default_rng(seed), **(SHORT | kw))


@functools.cache
def chunked(chunk: int) -> NoiseRun:
    return short(ALL, 5, chunk_steps=chunk)


@pytest.mark.parametrize("chunk", [4096, 777, 25_000])
def test_chunk_size_changes_nothing_but_rounding(chunk):
    """The samples are the same whatever the chunk (the engine continues each chunk from
    the last state, the generators carry theirs); the statistics agree to rounding (see
    test below for the bits)."""
    ref, other = chunked(1 << 16), chunked(chunk)
    assert other.segments == ref.segments == 2 * 20000 // 4096 - 1
    assert other.saturated_samples == ref.saturated_samples
    assert np.allclose(other.psd, ref.psd, rtol=1e-8, atol=0)
    assert np.allclose(other.averages, ref.averages, rtol=0,
                       atol=4 * np.finfo(float).eps * np.max(np.abs(ref.averages)))
    assert ref.averages.shape == (1000, 2)
    assert ref.average_rate_hz == FS / 20 and ref.duration_s == 1.0


@pytest.mark.parametrize("chunk", [4096, 777])
def test_chunk_size_changes_no_bit(chunk):
    ref, other = chunked(1 << 16), chunked(chunk)
    assert np.array_equal(other.psd, ref.psd)
    assert np.array_equal(other.averages, ref.averages)


def test_reproducible_by_seed():
    a, b, c = short(ALL, 5), short(ALL, 5), short(ALL, 6)
    assert np.array_equal(a.psd, b.psd) and np.array_equal(a.averages, b.averages)
    assert not np.array_equal(a.psd, c.psd)
    assert np.all(np.abs(a.averages - c.averages) > 0)


def test_sources_superpose_sample_by_sample_with_fixed_seeding():
    """Ideal converters, no rate: the loop is linear, and each source channel draws from
    its own child generator in a fixed order whichever sources are on, so the run with
    the pick-off and the amplifier is the sum of the two runs alone, block by block."""
    both = short(MODELS["pickoff + amplifier at rest"], 9)
    one = short(MODELS["pickoff at rest"], 9)
    two = short(MODELS["amplifier at rest"], 9)
    scale = np.max(np.abs(both.averages))
    assert np.max(np.abs(both.averages - one.averages - two.averages)) < 1e-11 * scale
    assert np.max(np.abs(one.averages)) > 0.1 * scale and np.max(np.abs(two.averages)) > (
        0.1 * scale)


def test_block_averages_carry_the_case_rate_at_the_scale_factor():
    lp = loop()
    model = NoiseModel(applied_rate_dps=(5.0, -3.0)).only("brownian")
    sim = short(model, 2)
    frf = digital_frf(lp, [1e-3])
    rows = [frf.outputs.index(n) for n in ("rate_out_x", "rate_out_y")]
    cols = [frf.inputs.index(n) for n in ("rate_x", "rate_y")]
    h = frf.data[0][rows][:, cols].real
    expected = h @ np.radians([5.0, -3.0])
    assert sim.averages.mean(axis=0) == pytest.approx(expected, rel=1e-4)
    # in deg/s over the 1 Hz scale factor: the rate about the other axis
    sf = propagate(lp, model, [1.0]).scale_factor
    assert np.abs(sim.averages.mean(axis=0)) / sf * RAD_S_TO_DPH / 3600 == pytest.approx(
        [3.0, 5.0], rel=1e-3)


def test_welch_accumulator_is_scipy_welch():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((50_000, 3)) * [1.0, 2.0, 0.5] + [0.0, 3.0, -1.0]
    acc = _Welch(2048, 3, 1234.0)
    for part in np.split(x, [1, 999, 5000, 5001, 20_000, 47_777]):
        acc.add(part)
    f, p = welch(x, fs=1234.0, window="hann", nperseg=2048, noverlap=1024,
                 detrend="constant", axis=0)
    assert acc.count == (50_000 - 1024) // 1024
    assert np.allclose(acc.result(), p, rtol=1e-10, atol=0)


def test_run_records_the_rate_outputs_and_the_position():
    assert RUN_OUTPUTS == ("rate_out_x", "rate_out_y", "pos_x", "pos_y")
    calls = []
    sim = short(ALL, 1, progress=calls.append)
    assert sim.psd.shape == (2048, 4)
    assert calls == sorted(calls) and calls[-1] == 1.0 and len(calls) >= 1


# ---------------------------------------------------------------------------------------
# Allan deviation of the block averages


ALLAN_DURATION = 20.0
ALLAN_F_LOW = 0.1 / (ALLAN_DURATION + SETTLE)


def _kernel_sum(rate_psd: np.ndarray, f: np.ndarray, m: int) -> float:
    """The Allan variance of m-sample block averages by the midpoint rule on the fine
    uniform grid of :func:`allan_case` (0.61 Hz: converged to 1e-10 on these spectra)."""
    period = 1.0 / FS
    k = 2 * np.sin(np.pi * f * m * period) ** 4 / (m * m * np.sin(np.pi * f * period) ** 2)
    return float(np.sum(rate_psd * k) * (f[1] - f[0]))


@functools.cache
def allan_case():
    """The default noise model (what ``mesg noise`` analyses) on Table 1, 20 s of record:
    the run's ADEV of its block averages (decimation 20: taus 1 ms to 4 s, 13 octaves)
    with 95 % intervals, the exact ADEV by the analysis' route (psd_function and
    allan_variance_from_psd), and the digital total rate PSD on a fine grid."""
    lp = loop()
    spec = NoiseSpec(NoiseModel(), Disturbances())
    psd, prop = psd_function(lp, spec, None, ALLAN_F_LOW)
    sim = noise_run(lp, spec.noise, ALLAN_DURATION, np.random.default_rng(0),
                    settle_s=SETTLE, nperseg=NPERSEG)
    rates = sim.averages * RAD_S_TO_DPH / prop.scale_factor
    adev = [allan_deviation(rates[:, a], sim.average_rate_hz, confidence=0.95)
            for a in range(2)]
    exact = [np.sqrt(allan_variance_from_psd(lambda f, a=a: psd(f)[..., a], d.tau_s, FS))
             for a, d in enumerate(adev)]
    f = (np.arange(2 * NPERSEG) + 0.5) * FS / (4 * NPERSEG)
    grid = propagate(lp, spec.noise, f, domain="digital", f_low_hz=ALLAN_F_LOW)
    return adev, exact, f, grid.rate_asd_dph(grid.total) ** 2, sim.decimation, psd


def test_allan_deviation_of_the_run_within_its_intervals():
    """The exact ADEV inside the run's 95 % intervals at every tau of 32 ms and up (both
    axes: 16 of 16; seeds 0-5 give 88-100 %), where white, flicker and random-walk noise
    rule and Greenhall's edf holds. Over all 13 taus 73 % (19 of 26): at 1-16 ms the ADEV
    is the 10-Hz-wide peak of the rate PSD at 405 Hz (the loop's nutation band), whose
    few degrees of freedom the power-law edf overstates, and at 1-4 ms the analysis'
    quadrature was low before its panels were cut to fs / 8192)."""
    adev, exact, *_ = allan_case()
    inside = np.array([(d.lower <= e) & (e <= d.upper) for d, e in zip(adev, exact,
                                                                        strict=True)])
    assert adev[0].tau_s.size == 13 and adev[0].tau_s[0] == 1e-3
    long = adev[0].tau_s >= 0.032
    assert inside[:, long].mean() >= 0.8, inside
    assert inside.mean() >= 0.6, inside
    # the analytic ADEV is the same curve on both (isotropic) axes
    assert np.allclose(exact[0], exact[1], rtol=1e-9)


def test_allan_deviation_at_short_taus_against_the_direct_integral():
    """At 1-16 ms, against the direct integral of the exact digital PSD: within 7 %
    (measured +0.1 to +1.7 % with this seed; seeds 0-5 scatter by 1.7 % rms)."""
    adev, exact, f, fine, decimation, _ = allan_case()
    for axis, d in enumerate(adev):
        for i in np.flatnonzero(d.tau_s <= 0.016):
            direct = math.sqrt(_kernel_sum(fine[:, axis], f, int(d.m[i]) * decimation))
            assert d.adev[i] / direct == pytest.approx(1.0, abs=0.07), (d.tau_s[i], axis)


def test_allan_variance_from_psd_resolves_the_loops_resonance():
    *_, f, _, _, psd = allan_case()
    interpolated = psd(f)[:, 0]
    for m in (20, 40, 80):
        quadrature = allan_variance_from_psd(lambda x: psd(x)[..., 0], [m / FS], FS)[0]
        assert quadrature == pytest.approx(_kernel_sum(interpolated, f, m), rel=1e-2), m


def test_the_analysis_psd_interpolant_near_the_resonance():
    """psd_function's log-log interpolant (400 points per decade) against the exact PSD:
    within 6 % at the 405 Hz peak, 1 % in the Allan variance at m = 20 (a second,
    smaller error of the analytic ADEV at short taus)."""
    *_, f, fine, _, psd = allan_case()
    band = (f > 300) & (f < 500)
    assert np.max(np.abs(psd(f[band])[:, 0] / fine[band, 0] - 1)) < 0.06
    assert _kernel_sum(psd(f)[:, 0], f, 20) == pytest.approx(_kernel_sum(fine[:, 0], f, 20),
                                                             rel=0.015)


# ---------------------------------------------------------------------------------------
# The continuous propagation against the run below 10 Hz


def test_continuous_propagation_matches_the_run_below_10hz():
    lp = loop()
    n = 16384
    sim = noise_run(lp, ALL, 20.0, np.random.default_rng(21), settle_s=SETTLE, nperseg=n)
    f_low = 0.1 / (20.0 + SETTLE)
    bins = np.arange(2, 9)                                # 2.4 to 9.8 Hz
    expect = {}
    for domain in ("continuous", "digital"):
        expect[domain] = expected_welch(
            lambda f, d=domain: propagate(lp, ALL, f, domain=d, f_low_hz=f_low).total[:, :4],
            n, FS, bins)
    assert np.max(np.abs(expect["continuous"] / expect["digital"] - 1)) < 1e-2
    ratio = sim.psd[bins - 1] / expect["continuous"]
    z = (ratio.mean(axis=0) - 1) / math.sqrt(VARIANCE / (sim.segments * bins.size))
    assert np.max(np.abs(z[:2])) < Z_MAX, (ratio.mean(axis=0), z)


# ---------------------------------------------------------------------------------------
# Validation and the stability guard


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"duration_s": 0.0}, "duration_s = 0"),
    ({"duration_s": -1.0}, "duration_s = -1.0"),
    ({"duration_s": math.nan}, "duration_s = nan"),
    ({"duration_s": math.inf}, "duration_s = inf"),
    ({"duration_s": "10"}, "duration_s = '10'"),
    ({"duration_s": 0.1}, "at least one Welch segment"),
    ({"duration_s": 1e6}, "allowed at most"),
    ({"settle_s": -1.0}, "settle_s = -1.0"),
    ({"settle_s": math.nan}, "settle_s = nan"),
    ({"decimation": 0}, "decimation = 0"),
    ({"decimation": 2.5}, "decimation = 2.5"),
    ({"decimation": True}, "decimation = True"),
    ({"nperseg": 4097}, "even number"),
    ({"nperseg": 8}, "nperseg = 8"),
    ({"nperseg": 4096.0}, "nperseg = 4096.0"),
    ({"chunk_steps": 0}, "chunk_steps = 0"),
    ({"rng": 42}, "numpy.random.Generator"),
    ({"rng": np.random.RandomState(0)}, "numpy.random.Generator"),
    ({"rng": None}, "numpy.random.Generator"),
])
def test_validation(kwargs, match):
    args = {"duration_s": 1.0, "rng": np.random.default_rng(0), "nperseg": 4096} | kwargs
    with pytest.raises(ConfigurationError, match=match):
        noise_run(loop(), ALL, **args)


def test_a_bool_duration_is_refused():
    with pytest.raises(ConfigurationError, match="duration_s = True"):
        noise_run(loop(), ALL, True, np.random.default_rng(0), nperseg=4096, settle_s=0.1)


def test_an_unstable_loop_is_refused_unless_allowed():
    """The inner loop without stiffness compensation is unstable with the seed's D (with
    the damped D it is stable): the run refuses it, or runs it flagged."""
    bad = loop("table1", "inner", "seed", 0.0)
    with pytest.raises(UnstableLoopError, match="the noise run: the digital"):
        noise_run(bad, ALL, 1.0, np.random.default_rng(0), nperseg=4096)
    stable_inner = loop("table1", "inner", "damped", 0.0)
    assert noise_run(stable_inner, ALL, 0.5, np.random.default_rng(0), nperseg=4096,
                     settle_s=0.1).stability.stable
    # lost before one Welch segment: no statistics, refused even when allowed
    with pytest.raises(ConfigurationError, match="lost the rotor at .* before one Welch"):
        noise_run(bad, ALL, 0.5, np.random.default_rng(0), nperseg=4096, settle_s=0.0,
                  allow_unstable=True)


def test_a_lost_rotor_leaves_finite_statistics_of_the_samples_before():
    bad = loop("table1", "inner", "seed", 0.0)
    flagged = noise_run(bad, ALL, 0.5, np.random.default_rng(0), nperseg=256,
                        settle_s=0.0, decimation=5, allow_unstable=True)
    assert flagged.stability.unstable and flagged.lost_at_s is not None
    assert flagged.segments > 0 and flagged.averages.shape[0] > 0
    assert np.all(np.isfinite(flagged.psd)) and np.all(np.isfinite(flagged.averages))
    assert flagged.duration_s == pytest.approx(flagged.lost_at_s, abs=1 / FS)


def test_a_rate_inside_the_measuring_range_keeps_the_rotor():
    sim = short(NoiseModel(applied_rate_dps=(180.0, 0.0)), 0)
    assert sim.lost_at_s is None and sim.saturated_samples == 0


def test_a_rate_of_150_dps_is_held():
    sim = short(NoiseModel(applied_rate_dps=(150.0, 0.0)), 0)
    assert sim.lost_at_s is None and np.all(np.isfinite(sim.psd))


def test_run_options_take_the_models_converters():
    """The run quantises with the noise model's ADC and DAC whatever the options say."""
    a = short(ALL, 3, options=DigitalOptions())
    b = short(ALL, 3, options=DigitalOptions(adc_bits=8, dac_bits=8, adc_range_v=1.0))
    assert np.array_equal(a.psd, b.psd)
    c = short(ALL, 3, options=DigitalOptions(method="zoh"))
    assert not np.array_equal(a.psd, c.psd)
