"""Allan deviation: published NBS14 values, an independent estimator, its intervals, its
exact value from a PSD, the power-law slopes, and the IEEE 952 fit with its intervals."""

import math

import allantools
import mpmath
import numpy as np
import pytest
from scipy.stats import chi2

from mesg.errors import ConfigurationError
from mesg.noise.allan import (
    MIN_SAMPLES,
    TERMS,
    AllanDeviation,
    allan_deviation,
    allan_variance_from_psd,
    fit_ieee952,
    identify_noise,
    model_adev,
    simulate_ieee952,
)
from mesg.noise.generate import NoiseStream, PowerLaw, sequence_psd


def nbs14_1000() -> np.ndarray:
    """The NBS14 1000-point set (NIST SP1065 p. 107: n[i+1] = 16807 n[i] mod 2^31 - 1)."""
    n = [1234567890]
    for _ in range(999):
        n.append(16807 * n[-1] % 2147483647)
    assert n[1:4] == [395529916, 1209410747, 633705974]
    return np.array(n) / 2147483647.0


def direct_oadev(y: np.ndarray, m: int) -> float:
    """The overlapping estimator straight from its definition, by moving averages."""
    c = np.concatenate([[0.0], np.cumsum(y - y.mean())])
    avg = (c[m:] - c[:-m]) / m
    return math.sqrt(0.5 * np.mean((avg[m:] - avg[:-m]) ** 2))


def test_nbs14_oadev_to_the_published_digits():
    """SP1065 Table (Riley): OADEV of NBS14 at tau = 1, 10, 100 (Stable32)."""
    r = allan_deviation(nbs14_1000(), 1.0, tau_s=[1.0, 10.0, 100.0])
    published = ["2.922319e-01", "9.159953e-02", "3.241343e-02"]
    assert [f"{v:.6e}" for v in r.adev] == published


def test_oadev_equals_direct_estimator():
    y = np.random.default_rng(2).standard_normal(3000).cumsum() * 0.01 + 5.0
    r = allan_deviation(y, 20.0)
    assert np.array_equal(r.m, 2 ** np.arange(10)) and r.m[-1] <= y.size // 4
    direct = [direct_oadev(y, int(m)) for m in r.m]
    assert np.allclose(r.adev, direct, rtol=1e-9)


def test_noise_identification_equals_allantools():
    rng = np.random.default_rng(3)
    white = rng.standard_normal(4000)
    series = {0: white, -2: white.cumsum(), 2: np.diff(rng.standard_normal(4001)),
              -1: NoiseStream([PowerLaw(1.0, 1, 1e-4)], 1, 1.0, rng).next(4000)[:, 0]}
    for alpha, y in series.items():
        for m in (1, 4, 16):
            assert identify_noise(y, m) == allantools.autocorr_noise_id(
                y, m, data_type="freq")[0]
        assert identify_noise(y, 1) == alpha


def test_white_angle_noise_edf_at_the_longest_tau():
    """Greenhall has no alpha = 2 case with fewer than three tau-blocks (m > N/5): the EDF
    there is flicker angle noise's, finite and positive."""
    r = allan_deviation(np.diff(np.random.default_rng(0).standard_normal(1025)), 1.0)
    assert r.alpha[0] == 2 and r.m[-1] == 256
    assert np.all(np.isfinite(r.edf) & (r.edf > 0)) and r.lower[-1] < r.adev[-1] < r.upper[-1]


def test_intervals_are_greenhall_chi_square():
    y = np.random.default_rng(4).standard_normal(2000)
    r = allan_deviation(y, 1.0, confidence=0.9)
    for i, m in enumerate(r.m):
        edf = allantools.edf_greenhall(alpha=int(r.alpha[i]), d=2, m=int(m), N=y.size + 1,
                                       overlapping=True, modified=False)
        assert r.edf[i] == pytest.approx(edf, rel=1e-12)
        lo, hi = chi2.ppf([0.95, 0.05], edf)
        assert (r.lower[i], r.upper[i]) == pytest.approx(
            (r.adev[i] * math.sqrt(edf / lo), r.adev[i] * math.sqrt(edf / hi)), rel=1e-12)


def test_one_sigma_intervals_cover_about_68_percent():
    """White rate noise, truth sqrt(h / (2 tau)): 300 records; the fraction inside the
    0.683 interval within 3 binomial standard deviations (0.60 .. 0.76)."""
    rng, hits = np.random.default_rng(5), np.zeros(2)
    for _ in range(300):
        r = allan_deviation(rng.standard_normal(512), 1.0, tau_s=[4.0, 32.0])
        truth = np.sqrt(1.0 / r.tau_s)            # sigma^2 / m
        hits += (r.lower <= truth) & (truth <= r.upper)
    assert np.all((0.60 < hits / 300) & (hits / 300 < 0.76)), hits / 300


@pytest.mark.parametrize("m", [1, 2, 3, 7, 64, 200, 201, 1000, 100_000])
def test_psd_route_exact_for_white_and_random_walk(m):
    """Discrete closed forms: white S = h gives h / (2 tau); a random walk of one-sided
    h / f^2 gives (pi^2 h / 3)(2 tau + T^2 / tau)."""
    fs, h = 10.0, 2.0
    T, tau = 1 / fs, m / fs
    white = allan_variance_from_psd(lambda f: np.full_like(f, h), [tau], fs)[0]
    assert white == pytest.approx(h / (2 * tau), rel=1e-7)
    law = PowerLaw(h, 2)
    walk = allan_variance_from_psd(lambda f: sequence_psd(law, f, fs), [tau], fs)[0]
    assert walk == pytest.approx(math.pi**2 * h / 3 * (2 * tau + T**2 / tau), rel=1e-10)


def test_psd_route_flicker_against_mpmath_and_its_limit():
    m, h = 64, 1.0
    mpmath.mp.dps = 20

    def integrand(f):
        return h / f * 2 * mpmath.sin(mpmath.pi * f * m) ** 4 / (
            m * m * mpmath.sin(mpmath.pi * f) ** 2)

    ref = mpmath.quad(integrand, [k / (2 * m) for k in range(m + 1)])
    ours = allan_variance_from_psd(lambda f: h / f, [float(m)], 1.0)[0]
    assert ours == pytest.approx(float(ref), rel=1e-8)
    assert ours / (2 * math.log(2) * h) - 1 == pytest.approx(2.36e-4, rel=0.01)
    big = allan_variance_from_psd(lambda f: h / f, [1e4], 1.0)[0]
    assert big == pytest.approx(2 * math.log(2) * h, rel=1e-6)


def test_psd_route_tail_against_brute_force():
    """Beyond 100/tau sin^4 -> 3/8: against Gauss-Legendre on every half period."""
    m, fs = 5000, 1.0
    law = PowerLaw(1.0, 1, 1e-6)
    x, w = np.polynomial.legendre.leggauss(16)
    edges = np.arange(m + 1) / (2.0 * m)
    f = ((edges[1:] + edges[:-1])[:, None] / 2 + np.diff(edges)[:, None] / 2 * x).ravel()
    wt = (np.diff(edges)[:, None] / 2 * w).ravel()
    kernel = 2 * np.sin(np.pi * f * m) ** 4 / (m * m * np.sin(np.pi * f) ** 2)
    brute = np.sum(wt * kernel * sequence_psd(law, f, fs))
    assert allan_variance_from_psd(lambda g: sequence_psd(law, g, fs), [float(m)], fs)[0] \
        == pytest.approx(brute, rel=1e-5)


@pytest.mark.parametrize("law, slope", [(PowerLaw(1.0, 0), -0.5),
                                        (PowerLaw(1.0, 1, 1 / (10 * 2**15)), 0.0),
                                        (PowerLaw(1.0, 2), 0.5)])
def test_allan_slopes(law, slope):
    """White -1/2, flicker 0, random walk +1/2 from tau = 8 T to N/4 T: the slope between
    the end points is bounded by their 95 % intervals; the neighbouring types' slopes
    (+-1/2 away) fall outside."""
    y = NoiseStream([law], 1, 1.0, np.random.default_rng(6)).next(2**15)[:, 0]
    r = allan_deviation(y, 1.0, tau_s=2.0 ** np.arange(3, 14), confidence=0.95)
    span = math.log(r.tau_s[-1] / r.tau_s[0])
    low = math.log(r.lower[-1] / r.upper[0]) / span
    high = math.log(r.upper[-1] / r.lower[0]) / span
    assert low < slope < high and high - low < 0.5, (low, high)


def test_adev_of_a_stream_matches_its_psd():
    """white + flicker + random walk, 10 records: the mean Allan variance within 4 standard
    errors (var of an estimate ~ 2 sigma^4 / edf) of the exact one from the stream's
    sequence PSD at every tau, the 95 % intervals holding it at 85 % of the (record, tau)
    pairs or more (300 records: 92-98 % per tau), and the noise types going from white to
    random walk."""
    fs, n = 100.0, 2**16
    laws = [PowerLaw(2e-2, 0), PowerLaw(1e-3, 1, fs / (10 * n)), PowerLaw(1e-5, 2)]
    rng, ratio, inside, alpha, edf = np.random.default_rng(7), [], [], [], []
    for _ in range(10):
        stream = NoiseStream(laws, 1, fs, rng)
        r = allan_deviation(stream.next(n)[:, 0], fs, confidence=0.95)
        exact = np.sqrt(allan_variance_from_psd(stream.psd, r.tau_s, fs))
        ratio.append((r.adev / exact) ** 2)
        inside.append((r.lower < exact) & (exact < r.upper))
        alpha.append(r.alpha)
        edf.append(r.edf)
    ratio, alpha = np.array(ratio), np.array(alpha)
    se = np.sqrt(2 / np.mean(edf, axis=0) / len(ratio))
    assert np.all(np.abs(ratio.mean(axis=0) - 1) < 4 * se), ratio.mean(axis=0)
    assert np.mean(inside) >= 0.85
    assert np.all(alpha[:, :6] == 0) and alpha[:, -1].mean() < -1


def test_ieee952_mapping_of_one_sided_levels():
    """N^2 = h_0 / 2, B^2 = pi h_-1, K^2 = 2 pi^2 h_-2: the PSD route reproduces the model."""
    fs, tau = 1.0, np.array([1e3, 4e3])
    pairs = [({"N": 0.7}, lambda f: np.full_like(f, 2 * 0.7**2), 1e-6),
             ({"B": 0.3}, lambda f: 0.3**2 / math.pi / f, 2e-6),
             ({"K": 0.02}, lambda f: sequence_psd(PowerLaw(0.02**2 / (2 * math.pi**2), 2),
                                                  f, fs), 1e-6)]
    for values, psd, tol in pairs:
        assert np.allclose(np.sqrt(allan_variance_from_psd(psd, tau, fs)),
                           model_adev(values, tau), rtol=tol)
    assert model_adev({"Q": 2.0, "R": 0.5}, [1.0])[0] == pytest.approx(
        math.sqrt(12 + 0.125))


def test_fit_recovers_the_exact_model():
    values = {"Q": 0.3, "N": 1.0, "B": 0.3, "K": 0.01, "R": 1e-4}
    tau = 2.0 ** np.arange(13)
    dev = model_adev(values, tau)
    big = np.full(tau.size, 1e12)
    exact = AllanDeviation(tau, dev, dev, dev, big, np.zeros(tau.size, int), 2**14, 1.0,
                           0.683)
    fit = fit_ieee952(exact, rng=np.random.default_rng(0), n_bootstrap=10)
    assert np.allclose(fit.fitted, [values[t] for t in TERMS], rtol=1e-6)
    assert np.allclose(fit.model_adev, dev, rtol=1e-9) and fit.chi2 < 1e-6


def test_fit_intervals_cover_the_truth():
    """30 records of 4096 samples with N, B, K each at least 50 % of the model somewhere;
    40 bootstrap series each. Observed (seed 11): 86 of 90 intervals hold the truth
    (N 29/30, B 29/30, K 28/30; K determined in 17 records). Larger runs, 50 bootstrap
    series: 200 records of 4096 samples N 94 %, B 94.5 %, K 95 % (K determined in 51 %);
    100 records of 16384 samples N 95 %, B 96 %, K 99 %. The plain percentile interval
    held N in only 62 % at 16384 samples (the fit's small bias, which the bootstrap
    repeats)."""
    truth = {"N": 1.0, "B": 0.25, "K": 0.02}
    rng, hits = np.random.default_rng(11), np.zeros(3)
    for _ in range(30):
        y = simulate_ieee952(truth, 4096, 1.0, rng)
        fit = fit_ieee952(allan_deviation(y, 1.0), ("N", "B", "K"), rng=rng, n_bootstrap=40)
        t = np.array([truth[k] for k in fit.terms])
        hits += (fit.lower <= t) & (t <= fit.upper)
    assert hits.sum() / 90 >= 0.85 and np.all(hits >= 24), hits


def test_white_noise_alone_leaves_b_and_k_undetermined():
    y = simulate_ieee952({"N": 0.5}, 8192, 10.0, np.random.default_rng(12))
    fit = fit_ieee952(allan_deviation(y, 10.0), rng=np.random.default_rng(13), n_bootstrap=20)
    value, lo, hi, determined = fit.value("N")
    assert determined and lo < 0.5 < hi
    for term in ("B", "K"):
        value, lo, hi, determined = fit.value(term)
        assert not determined and math.isnan(value) and lo == 0.0 and 0 < hi < 0.5
    assert math.isnan(fit.values[fit.terms.index("B")])


@pytest.mark.parametrize("call, match", [
    (lambda: allan_deviation(np.zeros(MIN_SAMPLES - 1), 1.0), "31 samples: expected at least"),
    (lambda: allan_deviation(np.r_[np.zeros(40), np.nan], 1.0), "sample 40 is nan"),
    (lambda: allan_deviation(np.zeros((40, 2)), 1.0), r"shape \(40, 2\): expected a 1-D"),
    (lambda: allan_deviation(np.zeros(64), 1.0, tau_s=[1.5]), "tau_s = 1.5 s: expected whole"),
    (lambda: allan_deviation(np.zeros(64), 1.0, tau_s=[32.0]), r"up to 16/fs"),
    (lambda: allan_deviation(np.zeros(64), 1.0, tau_s=[4.0, 2.0]), "strictly increasing"),
    (lambda: allan_deviation(np.zeros(64), 1.0, tau_s=[-1.0]), "averaging times > 0"),
    (lambda: allan_deviation(np.zeros(64), 1.0, confidence=1.0), "confidence = 1.0"),
    (lambda: allan_deviation(np.zeros(64), 1.0, confidence=0.3), "0.5 <= confidence < 1"),
    (lambda: allan_deviation(np.zeros(64), 0.0), "sample_rate_hz = 0.0"),
    (lambda: allan_variance_from_psd(3.0, [1.0], 1.0), "psd = 3.0: expected a callable"),
    (lambda: allan_variance_from_psd(lambda f: -f, [1.0], 1.0), "finite values >= 0"),
    (lambda: model_adev({"X": 1.0}, [1.0]), "mapping of terms"),
    (lambda: model_adev({"N": -1.0}, [1.0]), r"values\['N'\] = -1.0"),
])
def test_validation_messages(call, match):
    with pytest.raises(ConfigurationError, match=match):
        call()


def test_fit_validation_messages():
    r = allan_deviation(np.random.default_rng(1).standard_normal(256), 1.0)
    rng = np.random.default_rng(1)
    with pytest.raises(ConfigurationError, match="terms = .*'X'"):
        fit_ieee952(r, ("N", "X"), rng=rng)
    with pytest.raises(ConfigurationError, match="distinct"):
        fit_ieee952(r, ("N", "N"), rng=rng)
    with pytest.raises(ConfigurationError, match="n_bootstrap = 5"):
        fit_ieee952(r, rng=rng, n_bootstrap=5)
    with pytest.raises(ConfigurationError, match="rng = None"):
        fit_ieee952(r, rng=None)
    with pytest.raises(ConfigurationError, match="confidence = 0.0"):
        fit_ieee952(r, rng=rng, confidence=0.0)
    short = allan_deviation(np.random.default_rng(1).standard_normal(40), 1.0)
    with pytest.raises(ConfigurationError, match="4 taus for 5 terms"):
        fit_ieee952(short, rng=rng)
