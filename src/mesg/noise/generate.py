"""Streaming power-law noise: white, flicker (1/f) and random walk (1/f^2) sequences.

Convention: a sequence x[k] at sample period T = 1/fs has the ONE-SIDED power spectral
density S(f) = 2T sum_k R[k] exp(-j 2 pi f k T) on 0 < f <= fs/2 (R the autocovariance),
so white noise of per-sample standard deviation sigma has S = 2 T sigma^2, i.e.
sigma = sqrt(S fs / 2) (the convention of mesg's pick-off noise). A source is a power law
by its definition S_def(f) = h f^-alpha (:class:`PowerLaw`); :func:`sequence_psd` gives
the exact PSD of what :class:`NoiseStream` produces, which the analyses use.

Each law draws ONE standard normal e[k] per sample and channel and feeds it to its own
first-order recursions s_i[k] = a_i s_i[k-1] + e[k], its output being
sum_i g_i s_i[k] + d e[k]:

* white: no recursion, d = sqrt(h fs / 2), S = 2T d^2 = h;
* random walk: a = 1, g = pi sqrt(2 h T), S = 2T g^2 / |1 - e^{-jwT}|^2
  = h (pi T)^2 / sin^2(pi f T) -> h / f^2 for f << fs; it starts at 0;
* flicker: a one-input bank of first-order sections, the Stieltjes form of a
  half-order integrator (:func:`flicker_bank`).

The flicker bank starts in its stationary distribution (its states' joint covariance
1 / (1 - a_i a_j), drawn when the stream is built), so a record has its full
low-frequency content from its first sample. (An earlier version gave each section its
own normal: 5.5 times slower for the same accuracy.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from mesg.errors import ConfigurationError

#: The flicker bank's corners start this factor below ``f_low_hz``: the missing corners
#: below would take about (2/pi) / FLICKER_MARGIN (0.6 %) off the PSD at f_low_hz.
FLICKER_MARGIN = 100.0
#: The flicker bank's highest corner, in multiples of the sample rate (3x Nyquist): the
#: corners above Nyquist are nearly white and hold the 1/f level up to fs/20 (a bank
#: that stops at fs/2 is 0.11 dB low at fs/20).
FLICKER_TOP = 1.5
#: Samples drawn per pass of the kernel: the normals of one pass take at most
#: SUB_BLOCK * channels * units * 8 bytes, whatever the caller's chunk.
SUB_BLOCK = 8192


def _real(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigurationError(f"{name} = {value!r}: expected a real number")
    return float(value)


@dataclass(frozen=True)
class PowerLaw:
    """One power-law noise source, S_def(f) = h f^-alpha (one-sided).

    Parameters
    ----------
    h : float
        Level at 1 Hz, unit^2/Hz (unit^2 Hz^(alpha-1)), >= 0.
    alpha : {0, 1, 2}
        0 white, 1 flicker, 2 random walk.
    f_low_hz : float or None
        Flicker only (required there, ignored otherwise): the lowest frequency at which
        the 1/f shape must hold, > 0; e.g. 1 / (10 x the record's duration).
    per_decade : float
        Flicker only: poles per decade of its one-input bank (:func:`flicker_bank`), 1 to
        10. With the default 2 the generated sequence's PSD lies within 0.03 dB of h/f
        from f_low_hz to fs/200 (measured for f_low from 1e-6 fs to 2e-3 fs); above, the
        sample-held discretisation of the half-order integrator raises it, +0.22 dB at
        fs/20 and +3.7 dB at Nyquist, exactly as :func:`sequence_psd` says (the analyses
        use that). The bank has 2 log10(1.5 fs 100 / f_low) + 1 poles, 24 for an hour at
        20 kHz, and draws one normal per sample whatever their number.
    """

    h: float
    alpha: int
    f_low_hz: float | None = None
    per_decade: float = 2.0

    def __post_init__(self) -> None:
        h = _real(self.h, "h")
        if not (math.isfinite(h) and h >= 0.0):
            raise ConfigurationError(f"h = {self.h!r}: expected a finite level >= 0 "
                                     "(unit^2/Hz at 1 Hz)")
        if isinstance(self.alpha, bool) or self.alpha not in (0, 1, 2):
            raise ConfigurationError(f"alpha = {self.alpha!r}: expected 0 (white), "
                                     "1 (flicker) or 2 (random walk)")
        if self.f_low_hz is not None:
            f_low = _real(self.f_low_hz, "f_low_hz")
            if not (math.isfinite(f_low) and f_low > 0.0):
                raise ConfigurationError(f"f_low_hz = {self.f_low_hz!r}: expected a finite "
                                         "frequency > 0 Hz")
        elif self.alpha == 1:
            raise ConfigurationError("f_low_hz = None: a flicker law (alpha = 1) needs the "
                                     "lowest frequency of its 1/f shape, e.g. 1/(10 x "
                                     "duration)")
        per = _real(self.per_decade, "per_decade")
        if not (math.isfinite(per) and 1.0 <= per <= 10.0):
            raise ConfigurationError(f"per_decade = {self.per_decade!r}: expected 1 to 10 "
                                     "poles per decade")
        object.__setattr__(self, "h", h)
        object.__setattr__(self, "alpha", int(self.alpha))


def _rate(sample_rate_hz) -> float:
    fs = _real(sample_rate_hz, "sample_rate_hz")
    if not (math.isfinite(fs) and fs > 0.0):
        raise ConfigurationError(f"sample_rate_hz = {sample_rate_hz!r}: expected a finite "
                                 "rate > 0 Hz")
    return fs


def _frequencies(f, fs: float) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f <= 0.0) or np.any(f > fs / 2.0):
        bad = f[~(np.isfinite(f) & (f > 0.0) & (f <= fs / 2.0))].ravel()[0]
        raise ConfigurationError(f"f = {float(bad)!r} Hz: expected frequencies in (0, fs/2 = "
                                 f"{fs / 2.0!r}] Hz")
    return f


def flicker_bank(law: PowerLaw, sample_rate_hz: float
                 ) -> tuple[np.ndarray, np.ndarray, float]:
    """The one-input bank of a flicker law: x[k] = sum_i g_i s_i[k] + d e[k] with
    s_i[k] = a_i s_i[k-1] + e[k], e standard normal: one normal per sample.

    It is the Stieltjes form of a half-order integrator, s^(-1/2) = (1/pi) int_0^inf
    p^(-1/2) / (s + p) dp, by the midpoint rule in ln p: poles p_i = 2 pi f_i with corners
    f_i = FLICKER_TOP fs 10^(-i / per_decade) down to the first at or below
    f_low_hz / FLICKER_MARGIN, weights c_i = (Delta / pi) sqrt(p_i), Delta = ln 10 /
    per_decade (the rule's error falls like exp(-2 pi^2 / Delta)). The integral's tails
    are kept: above the top cell it is flat for f << fs, the feedthrough
    (2 / pi) (p_top e^(Delta/2))^(-1/2); below the bottom cell it acts as
    (2 / pi) sqrt(p_bottom e^(-Delta/2)) / s, which the bottom pole takes over. Each pole
    is the exact discretisation of c / (s + p) for a sample-held white input,
    g = c (1 - a) / p with a = exp(-p T). Driven by white noise of one-sided density
    2 pi h (per-sample variance pi h / T), |s^(-1/2)|^2 = 1 / (2 pi f) gives h / f.

    Returns
    -------
    a, g : ndarray
        Poles and output weights (the noise scale included), highest corner first.
    d : float
        The feedthrough of e[k].
    """
    fs = _rate(sample_rate_hz)
    if law.alpha != 1:
        raise ConfigurationError(f"alpha = {law.alpha!r}: a flicker bank needs alpha = 1")
    if not law.f_low_hz < fs / 2.0:
        raise ConfigurationError(f"f_low_hz = {law.f_low_hz!r}: expected below fs/2 = "
                                 f"{fs / 2.0!r} Hz")
    period = 1.0 / fs
    top = FLICKER_TOP * fs
    n = int(math.ceil(law.per_decade * math.log10(top * FLICKER_MARGIN / law.f_low_hz))) + 1
    p = 2.0 * np.pi * top * 10.0 ** (-np.arange(n) / law.per_decade)
    delta = math.log(10.0) / law.per_decade
    c = (delta / np.pi) * np.sqrt(p)
    c[-1] += (2.0 / np.pi) * math.sqrt(p[-1] * math.exp(-delta / 2.0))
    d = (2.0 / np.pi) / math.sqrt(p[0] * math.exp(delta / 2.0))
    a = np.exp(-p * period)
    scale = math.sqrt(np.pi * law.h / period)
    g = scale * c * (-np.expm1(-p * period)) / p
    return a, g, scale * d


def _law_parts(law: PowerLaw, fs: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """(a, g, d, F) of one law: its recursions s_i[k] = a_i s_i[k-1] + e[k], its output
    sum_i g_i s_i[k] + d e[k], and a factor F of the stationary covariance of s[-1]
    (s[-1] = F z, z standard normal; zero for the random walk, which starts at 0)."""
    period = 1.0 / fs
    if law.alpha == 0:
        return np.zeros(0), np.zeros(0), math.sqrt(law.h / (2.0 * period)), np.zeros((0, 0))
    if law.alpha == 2:
        return (np.ones(1), np.array([math.pi * math.sqrt(2.0 * law.h * period)]), 0.0,
                np.zeros((1, 1)))
    a, g, d = flicker_bank(law, fs)
    # cov(s_i, s_j) = 1 / (1 - a_i a_j), with 1 - a_i a_j = -expm1(-(p_i + p_j) T)
    rates = -np.log(a)
    cov = 1.0 / -np.expm1(-(rates[:, None] + rates[None, :]))
    values, vectors = np.linalg.eigh(cov)
    return a, g, d, vectors * np.sqrt(np.clip(values, 0.0, None))


def definition_psd(law: PowerLaw, f) -> np.ndarray:
    """The law's definition, S_def(f) = h f^-alpha (one-sided, continuous time).

    Parameters
    ----------
    law : PowerLaw
    f : array_like
        Frequencies, Hz, > 0.

    Returns
    -------
    ndarray
        unit^2/Hz, the shape of ``f``.
    """
    f = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(f) & (f > 0.0)):
        raise ConfigurationError("f: expected finite frequencies > 0 Hz")
    return law.h * f ** (-float(law.alpha))


def sequence_psd(law: PowerLaw, f, sample_rate_hz: float) -> np.ndarray:
    """The exact one-sided PSD of the sequence :class:`NoiseStream` draws for ``law``.

    White: h. Random walk: h (pi T)^2 / sin^2(pi f T). Flicker: sum over the bank of
    2T b_i^2 / |1 - a_i e^{-j 2 pi f T}|^2 = 2T b_i^2 / ((1 - a_i)^2 + 4 a_i sin^2(pi f T))
    with the floating-point a_i, b_i the generator uses (:func:`flicker_bank`).

    Parameters
    ----------
    law : PowerLaw
    f : array_like
        Frequencies, Hz, in (0, fs/2].
    sample_rate_hz : float

    Returns
    -------
    ndarray
        unit^2/Hz, the shape of ``f``.
    """
    fs = _rate(sample_rate_hz)
    f = _frequencies(f, fs)
    period = 1.0 / fs
    s2 = np.sin(np.pi * f * period) ** 2
    if law.alpha == 0:
        return np.full_like(f, law.h)
    if law.alpha == 2:
        return law.h * (np.pi * period) ** 2 / s2
    a, g, d = flicker_bank(law, fs)
    z = np.exp(-2j * np.pi * f * period)
    h = np.full(f.shape, d, dtype=complex)
    for ai, gi in zip(a, g, strict=True):
        h += gi / (1.0 - ai * z)
    return 2.0 * period * np.abs(h) ** 2


@njit(cache=True)
def _bank(a, g, owner, d, state, e, out):  # pragma: no cover - compiled
    """Per sample k and channel c: s_u = a_u s_u + e[k, c, owner_u] for every recursion u;
    out[k, c] = sum_u g_u s_u + sum_l d_l e[k, c, l]."""
    for k in range(e.shape[0]):
        for c in range(state.shape[0]):
            acc = 0.0
            for u in range(a.shape[0]):
                x = a[u] * state[c, u] + e[k, c, owner[u]]
                state[c, u] = x
                acc += g[u] * x
            for law in range(d.shape[0]):
                acc += d[law] * e[k, c, law]
            out[k, c] = acc


class NoiseStream:
    """Independent channels of a sum of power-law sources, drawn chunk by chunk.

    ``next(a)`` then ``next(b)`` returns bit for bit what ``next(a + b)`` returns from the
    same seed: the normals are drawn in one fixed order (sample, channel, law;
    ``Generator.standard_normal`` fills sequentially, so splitting a draw does not change
    it) and every recursion's state is carried across calls. Memory stays bounded
    whatever the chunk: at most :data:`SUB_BLOCK` samples' normals at a time.

    Parameters
    ----------
    laws : sequence of PowerLaw
        Summed in each channel (e.g. white + flicker for a pick-off with a 1/f corner).
    channels : int
        Independent channels (e.g. 2 for the x and y axes), >= 1.
    sample_rate_hz : float
    rng : numpy.random.Generator
        The only source of randomness; the initial states are drawn from it here.
    """

    def __init__(self, laws: Sequence[PowerLaw], channels: int, sample_rate_hz: float,
                 rng: np.random.Generator) -> None:
        laws = tuple(laws) if isinstance(laws, Sequence) else laws
        if not (isinstance(laws, tuple) and laws and all(isinstance(x, PowerLaw)
                                                         for x in laws)):
            raise ConfigurationError(f"laws = {laws!r}: expected a non-empty sequence of "
                                     "PowerLaw")
        if isinstance(channels, bool) or not isinstance(channels, int | np.integer) \
                or channels < 1:
            raise ConfigurationError(f"channels = {channels!r}: expected an integer >= 1")
        if not isinstance(rng, np.random.Generator):
            raise ConfigurationError(f"rng = {rng!r}: expected a numpy.random.Generator")
        self.laws = laws
        self.channels = int(channels)
        self.sample_rate_hz = _rate(sample_rate_hz)
        parts = [_law_parts(law, self.sample_rate_hz) for law in laws]
        self._a = np.ascontiguousarray(np.concatenate([p[0] for p in parts]))
        self._g = np.ascontiguousarray(np.concatenate([p[1] for p in parts]))
        self._owner = np.concatenate([np.full(p[0].size, i, dtype=np.int64)
                                      for i, p in enumerate(parts)])
        self._d = np.array([p[2] for p in parts])
        self._rng = rng
        # each law's recursions start in their stationary distribution (s[-1] = F z)
        z = rng.standard_normal((self.channels, self._a.size))
        self._state = np.empty_like(z)
        start = 0
        for part in parts:
            stop = start + part[0].size
            self._state[:, start:stop] = z[:, start:stop] @ part[3].T
            start = stop
        self.samples = 0

    @property
    def units(self) -> int:
        """Recursions per channel (one normal per law is drawn per sample and channel)."""
        return int(self._a.size)

    def psd(self, f) -> np.ndarray:
        """The exact one-sided PSD of each channel: the sum of the laws' :func:`sequence_psd`."""
        return sum(sequence_psd(law, f, self.sample_rate_hz) for law in self.laws)

    def next(self, n: int) -> np.ndarray:
        """The next ``n`` samples of every channel, shape (n, channels)."""
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 0:
            raise ConfigurationError(f"n = {n!r}: expected an integer number of samples >= 0")
        n = int(n)
        out = np.empty((n, self.channels))
        for start in range(0, n, SUB_BLOCK):
            stop = min(n, start + SUB_BLOCK)
            e = self._rng.standard_normal((stop - start, self.channels, self._d.size))
            _bank(self._a, self._g, self._owner, self._d, self._state, e, out[start:stop])
        self.samples += n
        return out


def kasdin_walter(n: int, alpha: float, rng: np.random.Generator, *, h: float = 1.0,
                  sample_rate_hz: float = 1.0) -> np.ndarray:
    """A whole record of power-law noise by the Kasdin-Walter method (reference only).

    White noise of variance Q_d through the filter (1 - z^-1)^(-alpha/2), truncated to
    ``n`` taps and applied by FFT (Kasdin & Walter, 1992). Its PSD is
    2T Q_d / (2 sin(pi f T))^alpha -> h f^-alpha for f << fs with
    Q_d = h (2 pi T)^alpha / (2T). Started at rest, so not stationary for alpha > 0.

    Parameters
    ----------
    n : int
        Samples, >= 2.
    alpha : float
        0 to 2.
    rng : numpy.random.Generator
    h, sample_rate_hz : float
        Level (unit^2/Hz at 1 Hz) and rate.

    Returns
    -------
    ndarray, shape (n,)
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
        raise ConfigurationError(f"n = {n!r}: expected an integer >= 2")
    alpha = _real(alpha, "alpha")
    if not 0.0 <= alpha <= 2.0:
        raise ConfigurationError(f"alpha = {alpha!r}: expected 0 <= alpha <= 2")
    if not isinstance(rng, np.random.Generator):
        raise ConfigurationError(f"rng = {rng!r}: expected a numpy.random.Generator")
    period = 1.0 / _rate(sample_rate_hz)
    qd = _real(h, "h") * (2.0 * np.pi * period) ** alpha / (2.0 * period)
    k = np.arange(1, n)
    taps = np.concatenate([[1.0], np.cumprod((alpha / 2.0 + k - 1.0) / k)])
    w = rng.standard_normal(n) * math.sqrt(qd)
    size = 2 * n
    return np.fft.irfft(np.fft.rfft(taps, size) * np.fft.rfft(w, size), size)[:n]
