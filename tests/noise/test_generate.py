"""Streaming power-law noise: PSDs against their exact forms, the flicker bank against 1/f,
chunk invariance, seeds, independent channels, validation."""

import numpy as np
import pytest
from scipy.signal import coherence, welch
from scipy.stats import binom, chi2

from mesg.errors import ConfigurationError
from mesg.noise.generate import (
    SUB_BLOCK,
    NoiseStream,
    PowerLaw,
    definition_psd,
    flicker_bank,
    kasdin_walter,
    sequence_psd,
)

FS = 100.0
N = 2**18
SEGMENT = 2048
#: Hann, 50 % overlap: the variance of a Welch bin is 1.056 / K of a periodogram's
#: (Welch 1967), so 2 K / 1.056 chi-square degrees of freedom.
DOF = 2 * (2 * (N // SEGMENT) - 1) / 1.056
LAWS = {"white": PowerLaw(3.0, 0), "flicker": PowerLaw(2.0, 1, FS / (10 * N)),
        "random walk": PowerLaw(0.5, 2)}


def welch_ratio(x: np.ndarray, psd) -> np.ndarray:
    """Welch estimate / exact PSD from the 4th bin up, (bins, channels)."""
    f, p = welch(x, fs=FS, nperseg=SEGMENT, axis=0)
    return p[4:] / psd(f[4:])[:, None]


def assert_chi2(ratio: np.ndarray) -> None:
    """Bins outside the 99 % chi-square interval no more often than chance allows, and the
    mean level within 5 standard errors (adjacent Hann bins correlate: x1.5 variance)."""
    lo, hi = chi2.ppf([0.005, 0.995], DOF) / DOF
    outside = np.count_nonzero((ratio < lo) | (ratio > hi))
    assert outside <= binom.ppf(0.9999, ratio.size, 0.01), (outside, ratio.size)
    sd = np.sqrt(2.0 / DOF * 1.5 / ratio.shape[0])
    assert np.all(np.abs(ratio.mean(axis=0) - 1.0) < 5 * sd), (ratio.mean(axis=0), sd)


@pytest.mark.parametrize("name", list(LAWS))
def test_welch_psd_matches_sequence_psd(name):
    stream = NoiseStream([LAWS[name]], 2, FS, np.random.default_rng(5))
    assert_chi2(welch_ratio(stream.next(N), stream.psd))


def test_sum_of_laws_is_sum_of_psds():
    laws = [LAWS["white"], PowerLaw(30.0, 1, FS / (10 * N))]   # pick-off with a 1/f corner
    stream = NoiseStream(laws, 1, FS, np.random.default_rng(9))
    f = np.geomspace(0.1, FS / 2, 7)
    assert np.allclose(stream.psd(f), 3.0 + sequence_psd(laws[1], f, FS), rtol=1e-15)
    assert_chi2(welch_ratio(stream.next(N), stream.psd))


def test_random_walk_exact_form_and_its_limit():
    law, T = LAWS["random walk"], 1 / FS
    f = np.array([1e-3, 0.1, 10.0, 50.0])
    exact = law.h * (np.pi * T) ** 2 / np.sin(np.pi * f * T) ** 2
    assert np.allclose(sequence_psd(law, f, FS), exact, rtol=1e-14)
    assert sequence_psd(law, [1e-3], FS)[0] / definition_psd(law, [1e-3])[0] - 1 < 1e-9


@pytest.mark.parametrize("f_low", [1e-6 * FS, 3.7e-5 * FS, 2e-3 * FS])
def test_flicker_bank_within_stated_ripple(f_low):
    """The docstring's ripple: within 0.03 dB from f_low to fs/200, +0.22 dB at fs/20
    (per_decade = 2); one pole per decade is visibly worse, so the check can fail."""
    f = np.geomspace(f_low, FS / 200, 5000)
    db = 10 * np.log10(sequence_psd(PowerLaw(1.0, 1, f_low), f, FS) / (1.0 / f))
    assert -0.03 < db.min() and db.max() < 0.03, (db.min(), db.max())
    at_20th = 10 * np.log10(sequence_psd(PowerLaw(1.0, 1, f_low), [FS / 20], FS)[0] * FS / 20)
    assert 0.15 < at_20th < 0.25
    coarse = 10 * np.log10(sequence_psd(PowerLaw(1.0, 1, f_low, 1), f, FS) * f)
    assert np.ptp(coarse) > 0.3
    a, _, _ = flicker_bank(PowerLaw(1.0, 1, f_low), FS)
    corners = -np.log(a) * FS / (2 * np.pi)
    assert corners[0] > FS and corners[-1] <= f_low / 100 and np.all(np.diff(a) > 0)


def test_kasdin_walter_reference_has_the_same_level():
    """The exact Kasdin-Walter record (whole-record FFT) and the streaming bank: the same
    1/f level below fs/200, within the bank's ripple and the statistics of the record
    (above, the two discretisations of 1/f part: at fs/20 the bank is 0.18 dB higher, at
    Nyquist +1.96 dB against +3.7 dB)."""
    law = LAWS["flicker"]
    x = np.column_stack([kasdin_walter(N, 1.0, np.random.default_rng(s), h=law.h,
                                       sample_rate_hz=FS) for s in (1, 2)])
    f = welch(x, fs=FS, nperseg=SEGMENT, axis=0)[0][4:]
    ratio = welch_ratio(x, lambda f: sequence_psd(law, f, FS))[f < FS / 200]
    assert_chi2(ratio)
    high = welch_ratio(x, lambda f: sequence_psd(law, f, FS))[f > 0.45 * FS]
    assert 0.6 < np.mean(high) < 0.8   # KW is 1.7 dB below the bank at Nyquist


def test_standard_normal_draws_are_chunk_invariant():
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    split = np.concatenate([a.standard_normal((1000, 2, 7)), a.standard_normal((2345, 2, 7))])
    assert np.array_equal(split, b.standard_normal((3345, 2, 7)))


def test_chunks_equal_one_call_bit_for_bit():
    laws = [LAWS["white"], LAWS["flicker"], LAWS["random walk"]]
    one = NoiseStream(laws, 2, FS, np.random.default_rng(11))
    many = NoiseStream(laws, 2, FS, np.random.default_rng(11))
    sizes = [1, 1000, 0, SUB_BLOCK + 7, 2 * SUB_BLOCK, 3]
    whole = one.next(sum(sizes))
    parts = np.concatenate([many.next(k) for k in sizes])
    assert parts.shape == whole.shape == (sum(sizes), 2)
    assert np.array_equal(parts, whole) and many.samples == one.samples == sum(sizes)


def test_reproducible_by_seed_and_seeds_differ():
    def draw(seed):
        return NoiseStream([LAWS["flicker"]], 2, FS, np.random.default_rng(seed)).next(500)

    assert np.array_equal(draw(4), draw(4))
    assert not np.any(draw(4) == draw(5))


def test_channels_are_independent():
    """Mean magnitude-squared coherence of independent channels ~ 1/K (K segments); a
    shared source would put it near 1."""
    stream = NoiseStream(list(LAWS.values()), 2, FS, np.random.default_rng(8))
    x = stream.next(N)
    _, c = coherence(x[:, 0], x[:, 1], fs=FS, nperseg=SEGMENT)
    k = 2 * (N // SEGMENT) - 1
    assert np.mean(c[4:]) < 2.0 / k
    white = NoiseStream([LAWS["white"]], 2, FS, np.random.default_rng(8)).next(N)
    assert abs(np.corrcoef(white.T)[0, 1]) < 4.0 / np.sqrt(N)


def test_zero_level_gives_zeros():
    assert not np.any(NoiseStream([PowerLaw(0.0, 2)], 1, FS, np.random.default_rng(1)).next(9))


@pytest.mark.parametrize("kwargs, match", [
    ({"h": -1.0, "alpha": 0}, "h = -1.0"),
    ({"h": float("nan"), "alpha": 0}, "h = nan"),
    ({"h": 1.0, "alpha": 3}, "alpha = 3: expected 0"),
    ({"h": 1.0, "alpha": True}, "alpha = True"),
    ({"h": 1.0, "alpha": 1}, "f_low_hz = None"),
    ({"h": 1.0, "alpha": 1, "f_low_hz": 0.0}, "f_low_hz = 0.0"),
    ({"h": 1.0, "alpha": 1, "f_low_hz": 1e-3, "per_decade": 0.5}, "per_decade = 0.5"),
])
def test_power_law_validation(kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        PowerLaw(**kwargs)


def test_stream_and_psd_validation():
    rng, law = np.random.default_rng(0), LAWS["white"]
    with pytest.raises(ConfigurationError, match="channels = 0"):
        NoiseStream([law], 0, FS, rng)
    with pytest.raises(ConfigurationError, match="laws = "):
        NoiseStream(law, 1, FS, rng)
    with pytest.raises(ConfigurationError, match="rng = 7"):
        NoiseStream([law], 1, FS, 7)
    with pytest.raises(ConfigurationError, match="sample_rate_hz = -1"):
        NoiseStream([law], 1, -1.0, rng)
    with pytest.raises(ConfigurationError, match="n = -2"):
        NoiseStream([law], 1, FS, rng).next(-2)
    with pytest.raises(ConfigurationError, match=r"f = 60.0 Hz: expected .*\(0, fs/2"):
        sequence_psd(law, [1.0, 60.0], FS)
    with pytest.raises(ConfigurationError, match="f_low_hz = 80.0: expected below fs/2"):
        flicker_bank(PowerLaw(1.0, 1, 80.0), FS)
    with pytest.raises(ConfigurationError, match="alpha = 2.5"):
        kasdin_walter(16, 2.5, rng)
