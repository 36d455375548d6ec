"""Allan deviation of a rate series, its exact value from a PSD, and the IEEE Std 952 fit.

* :func:`allan_deviation` — overlapping ADEV (allantools' ``oadev``) with Greenhall's
  equivalent degrees of freedom and chi-square intervals at each tau.
* :func:`allan_variance_from_psd` — the exact Allan variance of the block averages of a
  sequence with a given one-sided PSD (the convention of :mod:`mesg.noise.generate`).
* :func:`fit_ieee952` / :func:`model_adev` — the IEEE Std 952 model
  sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2, fitted by
  weighted non-negative least squares with parametric-bootstrap intervals.

IEEE 952 writes the model with two-sided PSDs. With the one-sided levels h_0 (white),
h_-1 (flicker, h/f) and h_-2 (random walk, h/f^2) of a rate: N^2 = h_0 / 2,
B^2 = pi h_-1, K^2 = 2 pi^2 h_-2; Q is white angle (phase) noise of standard deviation Q
per sample, R a ramp of the rate. Units, with ``unit`` the rate's: :data:`UNITS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import allantools
import numpy as np
from scipy.optimize import nnls
from scipy.stats import chi2
from scipy.stats import t as student_t

from mesg.errors import ConfigurationError
from mesg.noise.generate import NoiseStream, PowerLaw

#: The shortest series :func:`allan_deviation` takes (the noise identification needs 30
#: averages; three octave taus need 16 samples).
MIN_SAMPLES = 32
#: Points the lag-1 autocorrelation noise identification needs (Riley 2004, Stable32).
ID_POINTS = 30
TERMS = ("Q", "N", "B", "K", "R")
UNITS = {"Q": "unit s (angle)", "N": "unit sqrt(s) = unit/sqrt(Hz)", "B": "unit",
         "K": "unit/sqrt(s)", "R": "unit/s"}
#: A term whose share of the model stays below this at every tau is not determined.
VISIBLE_SHARE = 0.1
_P16 = 0.15865525393145707          # Phi(-1): the bootstrap's +-1 sigma quantiles
_FLICKER = 2.0 * math.log(2.0) / math.pi
_GL16 = np.polynomial.legendre.leggauss(16)
_GL8 = np.polynomial.legendre.leggauss(8)
#: allan_variance_from_psd: half periods of the kernel integrated node by node.
_FINE_HALF_PERIODS = 200


def _series(rate) -> np.ndarray:
    y = np.asarray(rate, dtype=float)
    if y.ndim != 1:
        raise ConfigurationError(f"rate: shape {y.shape}: expected a 1-D series")
    if y.size < MIN_SAMPLES:
        raise ConfigurationError(f"rate: {y.size} samples: expected at least {MIN_SAMPLES}")
    if not np.all(np.isfinite(y)):
        raise ConfigurationError(f"rate: sample {int(np.flatnonzero(~np.isfinite(y))[0])} is "
                                 f"{float(y[~np.isfinite(y)][0])!r}: expected finite samples")
    return y


def _number(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer
                                                      | np.floating)


def _positive(value, name: str) -> float:
    if not (_number(value) and math.isfinite(value) and value > 0):
        raise ConfigurationError(f"{name} = {value!r}: expected a finite number > 0")
    return float(value)


def _count(value, name: str, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise ConfigurationError(f"{name} = {value!r}: expected an integer >= {least}")
    return int(value)


def _generator(rng) -> None:
    if not isinstance(rng, np.random.Generator):
        raise ConfigurationError(f"rng = {rng!r}: expected a numpy.random.Generator")


def _confidence(confidence, low: float = 0.0) -> float:
    allowed = f"{low} <= confidence < 1" if low else "0 < confidence < 1"
    if not (_number(confidence) and low <= confidence < 1.0 and confidence > 0.0):
        raise ConfigurationError(f"confidence = {confidence!r}: expected {allowed}")
    return float(confidence)


def _factors(tau_s, fs: float, m_max: float | None = None) -> np.ndarray:
    """Averaging factors m = tau fs (integers within 1e-9, strictly increasing)."""
    tau = np.atleast_1d(np.asarray(tau_s, dtype=float))
    if tau.ndim != 1 or tau.size == 0 or not np.all(np.isfinite(tau)) or np.any(tau <= 0):
        raise ConfigurationError(f"tau_s = {tau_s!r}: expected a 1-D array of finite "
                                 "averaging times > 0 s")
    m = np.round(tau * fs)
    bad = (np.abs(tau * fs - m) > 1e-9 * np.maximum(m, 1.0)) | (m < 1)
    if m_max is not None:
        bad |= m > m_max
    if np.any(bad):
        top = "" if m_max is None else f" up to {int(m_max)}/fs = {m_max / fs!r} s"
        raise ConfigurationError(f"tau_s = {float(tau[bad][0])!r} s: expected whole multiples of "
                                 f"1/fs = {1.0 / fs!r} s from 1/fs{top}")
    if np.any(np.diff(m) <= 0):
        raise ConfigurationError(f"tau_s = {tau_s!r}: expected strictly increasing values")
    return m.astype(np.int64)


@dataclass(frozen=True)
class AllanDeviation:
    """Overlapping Allan deviation of a rate series, with its confidence intervals.

    ``alpha`` is the noise type at each tau as S_y(f) ~ f^alpha (the Stable32 / NIST SP1065
    sign: +2 white angle, 0 white rate, -1 flicker rate, -2 random-walk rate; opposite to
    :attr:`mesg.noise.generate.PowerLaw.alpha`), from which ``edf`` comes.
    """

    tau_s: np.ndarray
    adev: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    edf: np.ndarray
    alpha: np.ndarray
    n_samples: int
    sample_rate_hz: float
    confidence: float

    @property
    def m(self) -> np.ndarray:
        """Averaging factors tau fs."""
        return np.round(self.tau_s * self.sample_rate_hz).astype(np.int64)


def identify_noise(rate: np.ndarray, m: int, dmax: int = 2) -> int:
    """Riley's lag-1 autocorrelation noise type of a rate series at averaging factor ``m``.

    The algorithm of ``allantools.autocorr_noise_id(rate, m, data_type="freq")``
    (non-overlapping m-averages, linear detrend, differencing while rho >= 0.25), with
    numpy reductions instead of its Python loop; returns alpha (S_y ~ f^alpha) clipped to
    [-2, 2].
    """
    rate, m = np.asarray(rate, dtype=float), _count(m, "m", 1)
    n = rate.size // m
    if rate.ndim != 1 or n < ID_POINTS:
        raise ConfigurationError(f"rate: {rate.size} samples at m = {m}: expected a 1-D "
                                 f"series of at least {ID_POINTS} m samples")
    x = rate[:n * m].reshape(n, m).mean(axis=1)
    t = np.arange(n, dtype=float) - (n - 1) / 2.0
    x = x - x.mean()
    x = x - t * (t @ x) / (t @ t)
    d = 0
    while True:
        dx = x - x.mean()
        energy = dx @ dx
        r1 = (dx[:-1] @ dx[1:]) / energy if energy > 0 else 0.0
        rho = r1 / (1.0 + r1) if r1 > -1.0 else -1.0
        if rho < 0.25 or d >= dmax:
            return int(np.clip(int(-np.round(2.0 * rho) - 2.0 * d), -2, 2))
        x = np.diff(x)
        d += 1


def _edf(alpha: int, m: int, n_phase: int) -> float:
    try:
        return float(allantools.edf_greenhall(alpha=alpha, d=2, m=m, N=n_phase,
                                              overlapping=True, modified=False))
    except NotImplementedError:  # alpha = 2 with fewer than 3 tau-blocks: flicker PM's
        return float(allantools.edf_greenhall(alpha=1, d=2, m=m, N=n_phase,
                                              overlapping=True, modified=False))


def allan_deviation(rate, sample_rate_hz: float, tau_s=None,
                    confidence: float = 0.683) -> AllanDeviation:
    """Overlapping Allan deviation of a rate (frequency-type) series.

    Parameters
    ----------
    rate : array_like
        1-D, finite, at least :data:`MIN_SAMPLES` samples (any unit).
    sample_rate_hz : float
    tau_s : array_like, optional
        Strictly increasing whole multiples m/fs with 1 <= m <= N/4 (Stable32's stop
        ratio). Default: octaves m = 1, 2, 4, ... up to N/4.
    confidence : float
        Of the intervals, 0.5 <= confidence < 1; default 0.683 (Stable32's error bars).

    Returns
    -------
    AllanDeviation

    Notes
    -----
    The noise type at each tau is Riley's lag-1 autocorrelation identification
    (:func:`identify_noise`, as Stable32): unlike the ADEV's local slope it tells white
    from flicker angle noise (both slope -1) and needs no neighbouring taus; where fewer
    than 30 averages remain it is taken at m = N // 30. The EDF is Greenhall's
    (``allantools.edf_greenhall``, N = n + 1 phase points), the interval the chi-square
    one (``allantools.confidence_interval``, which needs confidence >= 0.5).
    """
    y = _series(rate)
    fs = _positive(sample_rate_hz, "sample_rate_hz")
    conf = _confidence(confidence, 0.5)
    n = y.size
    if tau_s is None:
        m = 2 ** np.arange(int(math.floor(math.log2(n // 4))) + 1)
    else:
        m = _factors(tau_s, fs, n // 4)
    taus, dev, _, _ = allantools.oadev(y, rate=fs, data_type="freq", taus=m / fs)
    if taus.size != m.size:  # pragma: no cover - m <= N/4 leaves N/2 terms
        raise ConfigurationError(f"tau_s = {m / fs!r}: allantools dropped some")
    alpha = np.array([identify_noise(y, int(min(mi, n // ID_POINTS))) for mi in m])
    edf = np.array([_edf(int(a), int(mi), n + 1) for a, mi in zip(alpha, m, strict=True)])
    lower, upper = np.array([allantools.confidence_interval(float(d), float(e), ci=conf)
                             for d, e in zip(dev, edf, strict=True)]).T
    return AllanDeviation(m / fs, np.asarray(dev, float), lower, upper, edf, alpha, n, fs,
                          conf)


#: No quadrature panel is wider than fs / PANEL_DIVISIONS: a loop's narrow resonance (the
#: rate output's 10 Hz wide peak at the nutation, 405 Hz on Table 1) is resolved whatever
#: the half period of the kernel (500 Hz at m = 20).
PANEL_DIVISIONS = 8192


def _split(edges: np.ndarray, width: float) -> np.ndarray:
    """``edges`` with every panel wider than ``width`` cut into equal pieces."""
    pieces = np.maximum(np.ceil(np.diff(edges) / width).astype(np.int64), 1)
    if np.all(pieces == 1):
        return edges
    parts = [np.linspace(a, b, k, endpoint=False) for a, b, k in
             zip(edges[:-1], edges[1:], pieces, strict=True)]
    return np.concatenate(parts + [edges[-1:]])


def _panels(edges: np.ndarray, rule) -> tuple[np.ndarray, np.ndarray]:
    x, w = rule
    half, mid = np.diff(edges) / 2.0, (edges[1:] + edges[:-1]) / 2.0
    return (mid[:, None] + half[:, None] * x).ravel(), (half[:, None] * w).ravel()


def allan_variance_from_psd(psd: Callable[[np.ndarray], np.ndarray], tau_s,
                            sample_rate_hz: float) -> np.ndarray:
    """The exact Allan variance of the m-sample block averages of a sequence with PSD ``psd``.

    sigma^2(m) = int_0^{fs/2} S(f) 2 sin^4(pi f m T) / (m^2 sin^2(pi f T)) df, tau = m T.

    Parameters
    ----------
    psd : callable
        Vectorised f -> one-sided S(f) >= 0 on (0, fs/2], e.g. ``NoiseStream.psd``.
    tau_s : array_like
        Whole multiples m/fs, m >= 1, strictly increasing.
    sample_rate_hz : float

    Returns
    -------
    ndarray
        unit^2, one per tau.

    Notes
    -----
    The kernel oscillates with period 1/tau. Up to 100/tau (all of (0, fs/2] when
    m <= 200) it is integrated by 16-point Gauss-Legendre on every half period (cut into
    pieces no wider than fs / :data:`PANEL_DIVISIONS`), the first
    split geometrically down to 2^-40/tau for PSDs with structure near 0 (flicker-bank
    corners). Beyond, sin^4 is replaced by its mean 3/8 (exact over each half period) and
    the smooth rest integrated on 20 log panels per decade; for S ~ f^-q the neglected
    part is about q(q+1)/(2 (2 pi f tau)^2) < 3e-5 of the tail there. It assumes S smooth
    on the scale of 1/tau above 100/tau. Accuracy (tests): white 1e-8 and random walk
    1e-13 against their discrete closed forms, flicker 1e-8 against mpmath.
    """
    if not callable(psd):
        raise ConfigurationError(f"psd = {psd!r}: expected a callable f -> S(f)")
    fs = _positive(sample_rate_hz, "sample_rate_hz")
    period, out = 1.0 / fs, []
    for m in _factors(tau_s, fs):
        half = 1.0 / (2.0 * m * period)                 # half a period of sin^4
        fine = half * np.arange(1, min(int(m), _FINE_HALF_PERIODS) + 1)
        edges = np.concatenate([[0.0], half * 2.0 ** -np.arange(40.0, 0.0, -1.0), fine])
        f, w = _panels(_split(edges, fs / PANEL_DIVISIONS), _GL16)
        kernel = 2.0 * np.sin(np.pi * f * m * period) ** 4 \
            / (m * m * np.sin(np.pi * f * period) ** 2)
        parts = [f, w * kernel]
        if m > _FINE_HALF_PERIODS:
            lo, hi = fine[-1], fs / 2.0
            tail = np.geomspace(lo, hi, int(math.ceil(20 * math.log10(hi / lo))) + 2)
            ft, wt = _panels(_split(tail, fs / PANEL_DIVISIONS), _GL8)
            parts = [np.concatenate([f, ft]), np.concatenate(
                [w * kernel, wt * 0.75 / (m * m * np.sin(np.pi * ft * period) ** 2)])]
        s = np.asarray(psd(parts[0]), dtype=float)
        if s.shape != parts[0].shape or not np.all(np.isfinite(s) & (s >= 0)):
            raise ConfigurationError("psd: expected finite values >= 0 of the shape of f")
        out.append(float(s @ parts[1]))
    return np.array(out)


def _columns(terms: Sequence[str], tau: np.ndarray) -> np.ndarray:
    cols = {"Q": 3.0 / tau**2, "N": 1.0 / tau, "B": np.full_like(tau, _FLICKER),
            "K": tau / 3.0, "R": tau**2 / 2.0}
    return np.column_stack([cols[t] for t in terms])


def _values(values: Mapping[str, float]) -> dict[str, float]:
    if not isinstance(values, Mapping) or set(values) - set(TERMS):
        raise ConfigurationError(f"values = {values!r}: expected a mapping of terms "
                                 f"{', '.join(TERMS)} to coefficients")
    for k, v in values.items():
        if not (_number(v) and math.isfinite(v) and v >= 0):
            raise ConfigurationError(f"values[{k!r}] = {v!r}: expected a finite number >= 0")
    return {t: float(values.get(t, 0.0)) for t in TERMS}


def model_adev(values: Mapping[str, float], tau_s) -> np.ndarray:
    """The IEEE 952 model's Allan deviation at ``tau_s`` (terms absent from ``values``: 0)."""
    v = _values(values)
    tau = np.asarray(tau_s, dtype=float)
    if not np.all(np.isfinite(tau) & (tau > 0)):
        raise ConfigurationError(f"tau_s = {tau_s!r}: expected finite times > 0 s")
    return np.sqrt(_columns(TERMS, tau.ravel()) @ np.array([v[t] ** 2 for t in TERMS])
                   ).reshape(tau.shape)


def simulate_ieee952(values: Mapping[str, float], n_samples: int, sample_rate_hz: float,
                     rng: np.random.Generator) -> np.ndarray:
    """A rate series of the IEEE 952 model: Q white angle noise differenced (/T), N white,
    B flicker (bank down to fs/(10 n)), K random walk (:mod:`mesg.noise.generate`),
    R a ramp R t."""
    v = _values(values)
    fs = _positive(sample_rate_hz, "sample_rate_hz")
    n = _count(n_samples, "n_samples", 2)
    _generator(rng)
    laws = [law for law, c in ((PowerLaw(2.0 * v["N"] ** 2, 0), v["N"]),
                               (PowerLaw(v["B"] ** 2 / math.pi, 1, fs / (10.0 * n)), v["B"]),
                               (PowerLaw(v["K"] ** 2 / (2 * math.pi**2), 2), v["K"])) if c > 0]
    y = NoiseStream(laws, 1, fs, rng).next(n)[:, 0] if laws else np.zeros(n)
    if v["Q"] > 0:
        y += np.diff(v["Q"] * rng.standard_normal(n + 1)) * fs
    return y + v["R"] * np.arange(n) / fs


def _wls(a: np.ndarray, var: np.ndarray, edf: np.ndarray, passes: int = 4) -> np.ndarray:
    """Non-negative coefficients c (squares) of var ~ a c, weights edf / (2 model^2)
    (var of an Allan-variance estimate ~ 2 sigma^4 / edf), the model iterated."""
    model = var
    for _ in range(passes):
        w = np.sqrt(edf / 2.0) / model
        aw = a * w[:, None]
        scale = np.linalg.norm(aw, axis=0)
        x, _ = nnls(aw / scale, var * w)
        c = x / scale
        fitted = a @ c
        model = np.where(fitted > 0, fitted, var)
    return c


@dataclass(frozen=True)
class IEEE952Fit:
    """The IEEE 952 coefficients of an Allan deviation (:func:`fit_ieee952`).

    Arrays follow ``terms``. ``values`` is NaN for a term not ``determined`` (its share
    of the model below :data:`VISIBLE_SHARE` at every tau, its bootstrap's lower
    percentile at 0, or the fitted value outside its own bias-corrected interval): quote
    ``upper`` as its bound (``lower`` is 0). ``fitted`` are the
    least-squares values of every term (the curve ``model_adev``). ``residuals`` =
    adev / model - 1; ``chi2`` the weighted sum of squares with ``dof`` = taus - non-zero
    terms (overlapping ADEVs are correlated, so chi2 / dof is only indicative). Units:
    :data:`UNITS`.
    """

    terms: tuple[str, ...]
    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    determined: np.ndarray
    fitted: np.ndarray
    tau_s: np.ndarray
    model_adev: np.ndarray
    residuals: np.ndarray
    chi2: float
    dof: int
    confidence: float
    n_bootstrap: int

    def value(self, term: str) -> tuple[float, float, float, bool]:
        """(value, lower, upper, determined) of one term."""
        if term not in self.terms:
            raise ConfigurationError(f"term = {term!r}: expected one of {', '.join(self.terms)}")
        i = self.terms.index(term)
        return (float(self.values[i]), float(self.lower[i]), float(self.upper[i]),
                bool(self.determined[i]))


def fit_ieee952(adev: AllanDeviation, terms: Sequence[str] = TERMS, *,
                rng: np.random.Generator, n_bootstrap: int = 50,
                confidence: float = 0.95) -> IEEE952Fit:
    """Fit the IEEE Std 952 Allan-variance model to an Allan deviation.

    Parameters
    ----------
    adev : AllanDeviation
        With adev > 0 at every tau and at least as many taus as terms.
    terms : sequence of {"Q", "N", "B", "K", "R"}
    rng : numpy.random.Generator
        Draws the bootstrap series.
    n_bootstrap : int
        Bootstrap series, >= 10 (each one a series as long as the original: the cost).
    confidence : float
        Of the intervals, 0 < confidence < 1.

    Returns
    -------
    IEEE952Fit

    Notes
    -----
    Weighted least squares on the variance, coefficients >= 0 (``scipy.optimize.nnls``),
    weights edf / (2 sigma^4) from the model, iterated. Overlapping ADEVs at different
    taus are correlated, so the least-squares covariance is too narrow; the intervals come
    from a parametric bootstrap instead: series of the same length and rate regenerated
    from the fitted model (:func:`simulate_ieee952`), their ADEV at the same taus refitted
    with the same EDF. The fit has a small bias that the bootstrap repeats (sampled
    flicker adds to the ADEV at the shortest taus, which the model gives to N: +0.5 % on N
    in the tests), which the percentile interval doubles (it held the truth in 62 % of
    records of 16384 samples). So the interval is bias-corrected and normal in log
    space: centre value^2 / median, half-width t_{n-1} (ln q84 - ln q16) / 2 of the
    refits. A term not determined gets [0, the largest value whose own contribution stays
    within the ADEV's upper confidence bound (at ``confidence``) at every tau]. Measured
    coverage of the 95 % intervals: see tests/noise/test_allan.py.
    """
    if not isinstance(adev, AllanDeviation):
        raise ConfigurationError(f"adev = {adev!r}: expected an AllanDeviation")
    terms = tuple(terms)
    if not terms or len(set(terms)) != len(terms) or set(terms) - set(TERMS):
        raise ConfigurationError(f"terms = {terms!r}: expected distinct names among "
                                 f"{', '.join(TERMS)}")
    if adev.tau_s.size < len(terms):
        raise ConfigurationError(f"adev: {adev.tau_s.size} taus for {len(terms)} terms: "
                                 "expected at least one tau per term")
    if not np.all(np.isfinite(adev.adev) & (adev.adev > 0)):
        raise ConfigurationError("adev.adev: expected finite deviations > 0 at every tau")
    if not np.all(np.isfinite(adev.edf) & (adev.edf > 0)):
        raise ConfigurationError("adev.edf: expected finite degrees of freedom > 0")
    _generator(rng)
    n_bootstrap, conf = _count(n_bootstrap, "n_bootstrap", 10), _confidence(confidence)
    tau, fs, var = adev.tau_s, adev.sample_rate_hz, adev.adev**2
    a = _columns(terms, tau)
    c = _wls(a, var, adev.edf)
    model = np.maximum(a @ c, np.finfo(float).tiny)
    boot = np.empty((n_bootstrap, len(terms)))
    values = dict(zip(terms, np.sqrt(c), strict=True))
    for r in range(n_bootstrap):
        y = simulate_ieee952(values, adev.n_samples, fs, rng)
        _, dev, _, _ = allantools.oadev(y, rate=fs, data_type="freq", taus=tau)
        boot[r] = np.sqrt(_wls(a, np.asarray(dev) ** 2, adev.edf))
    q_lo, q16, med, q84 = np.quantile(boot, [(1 - conf) / 2, _P16, 0.5, 1 - _P16], axis=0)
    fitted = np.sqrt(c)
    share = np.max(a * c / model[:, None], axis=0)
    determined = (share >= VISIBLE_SHARE) & (q_lo > 0)
    # An undetermined term's bound: the largest value that keeps its own contribution
    # within the ADEV's upper confidence bound at every tau (the other terms only add).
    envelope = var * adev.edf / chi2.ppf((1 - conf) / 2, adev.edf)
    bound = np.sqrt(np.min(envelope[:, None] / a, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        centre = fitted**2 / med                          # the bootstrap's bias removed
        half = student_t.ppf((1 + conf) / 2, n_bootstrap - 1) * np.log(q84 / q16) / 2
        lower, upper = centre * np.exp(-half), centre * np.exp(half)
    # A fit outside its own bias-corrected interval: the bootstrap and the record disagree
    # on the term (it trades off against a neighbour, e.g. N against Q and B over few
    # taus), so it is not determined either.
    disagree = determined & ~((lower <= fitted) & (fitted <= upper))
    determined &= ~disagree
    undetermined_upper = np.maximum(bound, fitted)
    undetermined_upper = np.where(disagree, np.maximum(undetermined_upper, upper),
                                  undetermined_upper)
    lower = np.where(determined, lower, 0.0)
    upper = np.where(determined, upper, undetermined_upper)
    w = adev.edf / (2.0 * model**2)
    return IEEE952Fit(terms, np.where(determined, fitted, np.nan), lower, upper, determined,
                      fitted, tau, np.sqrt(model), adev.adev / np.sqrt(model) - 1.0,
                      float(np.sum(w * (var - model) ** 2)),
                      int(tau.size - np.count_nonzero(c)), conf, n_bootstrap)
