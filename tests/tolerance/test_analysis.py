"""What a tolerance run says (mesg.tolerance.analysis): the yield's interval, the
rank and variance sensitivities, the worst samples, and the known-answer yield.

* ``binomial_interval`` against Wilson's closed form, scipy's ``binomtest`` intervals and
  published values (Newcombe 1998: 0/10, 81/263), the Clopper-Pearson bounds' definition
  (binomial tail = alpha / 2), exact and simulated coverage, the edges, the refusals.
* ``spearman`` against ``scipy.stats.spearmanr``; ``correlation_ratio`` on functions
  whose first-order index is known.
* THE KNOWN-ANSWER YIELD: only H varies (relative normal, sigma 1 %), the requirement is
  the scale factor within 1 % at 0.05 Hz on the full loop. There the scale factor is
  linear in H (checked first: |sf - 100 x| < 1e-5 %), so the yield is
  P(|x| <= 0.01) = erf(1 / sqrt 2) = 0.6827, which must lie inside the run's 95 %
  Clopper-Pearson interval (20,000 samples, two seeds).
* ``sensitivity_ranking`` puts first the dimension that drives the least-met requirement;
  ``worst_samples`` picks the smallest worst_margin.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from mesg.errors import ConfigurationError
from mesg.tolerance.analysis import (
    INTERVAL_METHODS,
    YIELD,
    binomial_interval,
    correlation_ratio,
    requirement_margin,
    sensitivity_ranking,
    spearman,
    worst_samples,
    yield_table,
)
from mesg.tolerance.metrics import evaluate_block
from mesg.tolerance.run import read_columns, run_tolerance
from mesg.tolerance.spec import spec_from_mapping


def wilson(k: int, n: int, confidence: float) -> tuple[float, float]:
    """Wilson's score interval, written out."""
    z = stats.norm.ppf(0.5 + confidence / 2)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


# -- binomial_interval -----------------------------------------------------------------

@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
@pytest.mark.parametrize("k, n", [(1, 10), (5, 10), (9, 10), (37, 50), (81, 263),
                                  (990, 1000), (1, 1)])
def test_wilson_is_the_closed_form_and_scipys(k, n, confidence):
    low, high = binomial_interval(k, n, confidence)
    expected = wilson(k, n, confidence)
    if k == n:
        expected = (expected[0], 1.0)
    assert low == pytest.approx(expected[0], rel=1e-12, abs=1e-15)
    assert high == pytest.approx(expected[1], rel=1e-12, abs=1e-15)
    ci = stats.binomtest(k, n).proportion_ci(confidence, method="wilson")
    assert (low, high) == pytest.approx((ci.low, ci.high), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
@pytest.mark.parametrize("k, n", [(1, 10), (5, 10), (9, 10), (37, 50), (81, 263),
                                  (990, 1000)])
def test_clopper_pearson_bounds_are_the_binomial_tails(k, n, confidence):
    """At the upper bound P(X <= k) = alpha/2, at the lower P(X >= k) = alpha/2; and
    scipy's exact interval."""
    alpha = 1 - confidence
    low, high = binomial_interval(k, n, confidence, method="clopper-pearson")
    assert stats.binom.cdf(k, n, high) == pytest.approx(alpha / 2, rel=1e-9)
    assert stats.binom.sf(k - 1, n, low) == pytest.approx(alpha / 2, rel=1e-9)
    ci = stats.binomtest(k, n).proportion_ci(confidence, method="exact")
    assert (low, high) == pytest.approx((ci.low, ci.high), rel=1e-10)
    # wider than Wilson's (for these counts)
    w_low, w_high = binomial_interval(k, n, confidence)
    assert high - low > w_high - w_low


def test_published_values():
    """Newcombe (1998), Stat. Med. 17, 857, table I: 0/10 and 81/263; and 5/10."""
    assert binomial_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=5e-5)
    assert binomial_interval(0, 10, method="clopper-pearson") == pytest.approx(
        (0.0, 0.3085), abs=5e-5)
    assert binomial_interval(5, 10, method="clopper-pearson") == pytest.approx(
        (0.1871, 0.8129), abs=5e-5)
    assert binomial_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=5e-5)
    assert binomial_interval(81, 263) == pytest.approx((0.2553, 0.3662), abs=5e-5)
    assert binomial_interval(81, 263, method="clopper-pearson") == pytest.approx(
        (0.2527, 0.3676), abs=5e-5)


@pytest.mark.parametrize("n", [1, 10, 1000])
def test_the_edges_zero_and_all_passes(n):
    alpha = 0.05
    for method in INTERVAL_METHODS:
        low, high = binomial_interval(0, n, method=method)
        assert low == 0.0 and 0.0 < high < 1.0
        low, high = binomial_interval(n, n, method=method)
        assert high == 1.0 and 0.0 < low < 1.0
    # closed forms: Wilson z^2 / (n + z^2); Clopper-Pearson 1 - (alpha/2)^(1/n)
    z = stats.norm.ppf(1 - alpha / 2)
    assert binomial_interval(0, n)[1] == pytest.approx(z * z / (n + z * z), rel=1e-12)
    assert binomial_interval(n, n)[0] == pytest.approx(n / (n + z * z), rel=1e-12)
    cp = (alpha / 2) ** (1 / n)
    assert binomial_interval(0, n, method="clopper-pearson")[1] == pytest.approx(1 - cp,
                                                                                 rel=1e-12)
    assert binomial_interval(n, n, method="clopper-pearson")[0] == pytest.approx(cp,
                                                                                 rel=1e-12)


@pytest.mark.parametrize("p, n", [(0.5, 50), (0.9, 200), (0.99, 200), (0.5, 200)])
def test_exact_coverage(p, n):
    """Coverage summed over the binomial pmf: Clopper-Pearson never below 95 %; Wilson
    close to it (93 to 97 %)."""
    ks = np.arange(n + 1)
    pmf = stats.binom.pmf(ks, n, p)
    coverage = {}
    for method in INTERVAL_METHODS:
        bounds = np.array([binomial_interval(int(k), n, method=method) for k in ks])
        coverage[method] = pmf[(bounds[:, 0] <= p) & (p <= bounds[:, 1])].sum()
    assert coverage["clopper-pearson"] >= 0.95
    assert 0.93 <= coverage["wilson"] <= 0.97
    assert coverage["clopper-pearson"] >= coverage["wilson"]


def test_simulated_coverage():
    """p = 0.9, n = 200, 2000 binomial draws: Wilson covers 93-97 %, Clopper-Pearson >= 95 %
    (exact: 95.6 % and 96.7 %)."""
    draws = np.random.default_rng(12345).binomial(200, 0.9, 2000)
    for method, (low, high) in (("wilson", (0.93, 0.97)), ("clopper-pearson", (0.95, 1.0))):
        bounds = np.array([binomial_interval(int(k), 200, method=method) for k in draws])
        covered = np.mean((bounds[:, 0] <= 0.9) & (0.9 <= bounds[:, 1]))
        assert low <= covered <= high, (method, covered)


@pytest.mark.parametrize("passes, n", [(-1, 10), (11, 10), (0, 0), (1, -1), (5.0, 10),
                                       (5, 10.0), ("5", 10), (None, 10)])
def test_bad_counts_are_refused(passes, n):
    with pytest.raises(ConfigurationError, match="expected 0 <= passes <= n"):
        binomial_interval(passes, n)


@pytest.mark.parametrize("confidence", [0.0, 1.0, -0.5, 1.5, float("nan")])
def test_bad_confidence_is_refused(confidence):
    with pytest.raises(ConfigurationError, match="confidence"):
        binomial_interval(5, 10, confidence)


def test_unknown_method_is_refused():
    with pytest.raises(ConfigurationError, match="wilson, clopper-pearson"):
        binomial_interval(5, 10, method="wald")


def test_numpy_integers_are_accepted():
    assert binomial_interval(np.int64(5), np.int32(10)) == binomial_interval(5, 10)


# -- spearman, correlation_ratio -------------------------------------------------------

def test_spearman_is_scipys():
    rng = np.random.default_rng(4)
    x = rng.standard_normal(500)
    y = x + rng.standard_normal(500)
    assert spearman(x, y) == pytest.approx(stats.spearmanr(x, y).statistic, rel=1e-12)
    # with ties (average ranks)
    a, b = rng.integers(0, 5, 300).astype(float), rng.integers(0, 7, 300).astype(float)
    assert spearman(a, b) == pytest.approx(stats.spearmanr(a, b).statistic, rel=1e-12)
    # a rank statistic: monotone maps change nothing; a decreasing one flips the sign
    assert spearman(np.exp(x), y ** 3) == pytest.approx(spearman(x, y), rel=1e-12)
    assert spearman(-x, y) == pytest.approx(-spearman(x, y), rel=1e-12)
    assert spearman(x, np.exp(x)) == pytest.approx(1.0, rel=1e-12)
    assert math.isnan(spearman(x, np.ones_like(x)))
    assert math.isnan(spearman(np.ones_like(x), y))


def test_correlation_ratio_of_a_deterministic_function():
    """Uniform x, y = x: B equal-count bins leave the within-bin variance 1/B^2 of the
    whole, eta^2 = 1 - 1/B^2 (B = 20 given, 200 by default at 20,000 samples); a bounded
    monotone function of a normal deviation ~ 1, and a skewed one (exp) closer to it with
    fine bins (0.91 - 0.95 at 20,000 samples, by the draw of the tail) than coarse."""
    rng = np.random.default_rng(5)
    u = rng.uniform(size=20000)
    assert correlation_ratio(u, u, bins=20) == pytest.approx(1 - 1 / 400, abs=1e-3)
    assert correlation_ratio(u, u) == pytest.approx(1 - 1 / 200**2, abs=1e-4)
    skewed = rng.standard_normal(20000)
    fine, coarse = (correlation_ratio(skewed, np.exp(skewed), bins=b) for b in (200, 20))
    assert fine > 0.88 and fine > coarse + 0.08  # the tail bin holds 1 / bins of x
    x = rng.standard_normal(20000)
    assert correlation_ratio(x, np.tanh(x)) > 0.99
    # non-monotone: Spearman sees nothing, the variance index everything
    assert correlation_ratio(u, (u - 0.5) ** 2) > 0.98  # 0.988: the bins are coarse
    assert abs(spearman(u, (u - 0.5) ** 2)) < 0.03
    # bins of x by rank: a monotone map of x changes nothing
    y = np.sin(3 * x) + 0.3 * rng.standard_normal(x.size)
    assert correlation_ratio(np.exp(x), y) == correlation_ratio(x, y)


def test_correlation_ratio_of_independent_noise_is_zero():
    rng = np.random.default_rng(6)
    x, y = rng.standard_normal((2, 20000))
    assert 0.0 <= correlation_ratio(x, y) < 0.02
    # the bias correction: the raw ratio of independent noise is ~ (bins - 1) / (n - 1)
    # = 0.019 at n = 1000 (20 bins, at most n / 50); corrected (and clipped at 0) ~0.0025
    # on average
    values = [correlation_ratio(*rng.standard_normal((2, 1000))) for _ in range(200)]
    assert np.mean(values) < 0.008


def raw_ratio(x: np.ndarray, y: np.ndarray, bins: int) -> float:
    """Var(E[y | bin of x]) / Var(y) over equal-count bins of x, written out."""
    groups = np.array_split(y[np.argsort(x, kind="stable")], bins)
    between = sum(g.size * (g.mean() - y.mean()) ** 2 for g in groups) / y.size
    return between / y.var()


@pytest.mark.parametrize("n, bins", [(1000, 20), (230, 4), (5000, 7)])
def test_correlation_ratio_is_the_bias_corrected_binned_ratio(n, bins):
    """(eta^2 - b) / (1 - b), b = (bins - 1) / (n - 1), at most n // 50 bins."""
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n)
    y = 0.3 * x + rng.standard_normal(n)
    used = min(bins, n // 50)
    b = (used - 1) / (n - 1)
    expected = (raw_ratio(x, y, used) - b) / (1 - b)
    assert 0 < expected < 1
    assert correlation_ratio(x, y, bins) == pytest.approx(expected, rel=1e-12)


def test_correlation_ratio_of_a_sum_of_two_normals():
    """y = x1 + x2, independent standard normals: Var(E[y | x_i]) / Var(y) = 0.5 each."""
    rng = np.random.default_rng(7)
    x1, x2 = rng.standard_normal((2, 20000))
    y = x1 + x2
    assert correlation_ratio(x1, y) == pytest.approx(0.5, abs=0.03)
    assert correlation_ratio(x2, y) == pytest.approx(0.5, abs=0.03)
    # and 0.2 / 0.8 for y = x1 + 2 x2
    y = x1 + 2 * x2
    assert correlation_ratio(x1, y) == pytest.approx(0.2, abs=0.03)
    assert correlation_ratio(x2, y) == pytest.approx(0.8, abs=0.03)


def test_correlation_ratio_undefined_cases():
    x = np.arange(200.0)
    assert math.isnan(correlation_ratio(x, np.ones(200)))  # constant margin
    assert math.isnan(correlation_ratio(x[:99], x[:99]))   # fewer than 2 bins of 50
    assert not math.isnan(correlation_ratio(x[:100], x[:100]))


# -- the known-answer yield ------------------------------------------------------------

N_KNOWN = 20000
FREQUENCY = 0.05
COLUMN = "scale_factor_pct@0.05Hz"
ANALYTIC = math.erf(1 / math.sqrt(2))  # P(|x| <= sigma) for a normal x


def h_only_spec(seed: int):
    return spec_from_mapping({
        "design": {"loop": "full"},
        "sampling": {"seed": seed},
        "parameters": {"H": {"distribution": "normal", "sigma": 0.01}},
        "requirements": [{"metric": "scale_factor", "frequency_hz": FREQUENCY,
                          "within": 1.0}]}, source=f"H only, seed {seed}")


@pytest.fixture(scope="module")
def known_runs(tmp_path_factory, table1):
    """Two 20,000-sample runs of the H-only spec, on different seeds."""
    out = {}
    for seed in (20261216, 4242):
        folder = tmp_path_factory.mktemp("known") / "run"
        run_tolerance(h_only_spec(seed), table1, N_KNOWN, folder)
        out[seed] = read_columns(folder)
    return out


def test_the_scale_factor_is_linear_in_h_at_low_frequency(known_runs):
    """The premise of the known answer: at 0.05 Hz the full loop's scale factor moves one
    for one with H (the rebalance torque is H Omega): |sf - 100 x| < 1e-5 % over every
    sample (1.3e-7 % measured, |x| up to 4.4 sigma); so the requirement passes exactly
    when |x| <= 0.01."""
    data = known_runs[20261216]
    x = data["x:H"]
    assert np.abs(x).max() > 0.035  # the samples reach the tails
    assert np.max(np.abs(data[COLUMN] - 100.0 * x)) < 1e-5
    # both axes alike: the farther one is either
    np.testing.assert_allclose(data["scale_factor_x_pct@0.05Hz"],
                               data["scale_factor_y_pct@0.05Hz"], rtol=0, atol=1e-9)
    assert np.all(data["stability_continuous"] == 0)
    near = np.abs(np.abs(x) - 0.01) < 1e-9  # none this close to the limit
    assert not near.any()
    np.testing.assert_array_equal(data["pass"], np.abs(x) <= 0.01)


@pytest.mark.parametrize("seed", [20261216, 4242])
def test_the_known_answer_yield_lies_in_the_interval(seed, known_runs):
    """The analytic yield erf(1/sqrt 2) = 0.6827 inside the run's 95 % Clopper-Pearson
    (and Wilson) interval, for each seed; the two seeds' samples differ."""
    data = known_runs[seed]
    spec = h_only_spec(seed)
    rows = yield_table(spec, data)
    assert [r.requirement for r in rows] == ["all requirements",
                                             "scale_factor within +- 1 % at 0.05 Hz"]
    overall = rows[0]
    assert overall.samples == N_KNOWN
    assert overall.passes == int(np.count_nonzero(np.abs(data["x:H"]) <= 0.01))
    low, high = overall.clopper_pearson
    assert low <= ANALYTIC <= high, (low, high)
    assert overall.wilson[0] <= ANALYTIC <= overall.wilson[1]
    assert high - low < 0.015  # the interval is informative: 20,000 samples
    assert rows[1].passes == overall.passes
    other = known_runs[4242 if seed == 20261216 else 20261216]
    assert not np.array_equal(data["x:H"], other["x:H"])


# -- sensitivity_ranking, worst_samples, yield_table -----------------------------------

def block_data(spec, nominal, samples: int) -> dict[str, np.ndarray]:
    parts = [evaluate_block(spec, nominal, b, spec.block) for b in range(samples // spec.block)]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


@pytest.fixture(scope="module")
def kv_je_data(table1):
    spec = spec_from_mapping({
        "sampling": {"seed": 11, "block": 1024},
        "parameters": {"Je": {"distribution": "normal", "sigma": 1e-4, "axes": "each"},
                       "Kv": {"distribution": "normal", "sigma": 0.02}},
        "requirements": [{"metric": "scale_factor", "frequency_hz": 1.0, "within": 1.0}]})
    return spec, block_data(spec, table1, 4096)


def test_kv_drives_the_scale_factor(kv_je_data):
    """Kv (2 %) against Je.x, Je.y (0.01 %): Kv is ranked first, with a first-order index
    near 1 (0.957 measured) and the Je axes' near 0. The margin 1 - |sf| is not monotone
    in Kv, so Spearman does not see it: the variance index does."""
    spec, data = kv_je_data
    ranking, rows = sensitivity_ranking(spec, data)
    assert ranking[0] == "Kv" and set(ranking) == {"Kv", "Je.x", "Je.y"}
    assert len(rows) == 6 and all(r.samples == 4096 for r in rows)
    assert [r.requirement for r in rows[3:]] == [YIELD] * 3
    # three on the overall verdict (YIELD), three on the requirement's margin
    on_yield = {r.dimension: r for r in rows if r.requirement == YIELD}
    by_name = {r.dimension: r for r in rows if r.requirement != YIELD}
    assert set(on_yield) == set(by_name) == {"Kv", "Je.x", "Je.y"}
    assert on_yield["Kv"].first_order > 0.5 > on_yield["Je.x"].first_order
    passed = data["pass"].astype(float)
    assert on_yield["Kv"].first_order == correlation_ratio(data["x:Kv"], passed)
    assert by_name["Kv"].first_order > 0.9
    assert by_name["Je.x"].first_order < 0.05 and by_name["Je.y"].first_order < 0.05
    assert abs(by_name["Kv"].spearman) < 0.1
    # the index is the correlation ratio of the requirement's margin on the deviation
    margin, usable = requirement_margin(spec, data, 0)
    assert usable.all()
    np.testing.assert_array_equal(margin, 1.0 - np.abs(data["scale_factor_pct@1Hz"]))
    assert by_name["Kv"].first_order == correlation_ratio(data["x:Kv"], margin)
    assert by_name["Kv"].spearman == spearman(data["x:Kv"], margin)
    assert by_name["Kv"].to_dict()["first_order_index"] == by_name["Kv"].first_order


@pytest.mark.parametrize("scale_factor, rate_coupling, first", [
    (1.0, -40.0, "Kv"),            # the scale factor is the least met: Kv
    (10.0, -52.3, "misalignment"),  # the rate coupling is: the misalignment
])
def test_the_ranking_follows_the_least_met_requirement(scale_factor, rate_coupling, first,
                                                      table1):
    spec = spec_from_mapping({
        "sampling": {"seed": 11, "block": 1024},
        "parameters": {"Kv": {"distribution": "normal", "sigma": 0.02},
                       "misalignment": {"distribution": "normal", "sigma": 1e-3}},
        "requirements": [
            {"metric": "scale_factor", "frequency_hz": 1.0, "within": scale_factor},
            {"metric": "rate_coupling", "frequency_hz": 1.0, "max": rate_coupling}]})
    data = block_data(spec, table1, 2048)
    ranking, rows = sensitivity_ranking(spec, data)
    assert ranking[0] == first
    yields = {r.requirement: r.fraction for r in yield_table(spec, data)[1:]}
    least = min(yields, key=yields.get)
    index = {(r.dimension, r.requirement): r.first_order for r in rows}
    assert index[first, least] > 0.8
    other = "Kv" if first == "misalignment" else "misalignment"
    assert index[other, least] < 0.05


def test_unstable_samples_are_left_out_of_the_sensitivities(table1):
    """Kn up to 4x nominal makes some continuous loops unstable: they are not usable for
    a frequency requirement's margin (and counted out of ``samples``); the stability
    requirement's margin is -max_real over all samples."""
    spec = spec_from_mapping({
        "sampling": {"seed": 7, "block": 256},
        "parameters": {"Kn": {"distribution": "uniform", "low": -0.5, "high": 3.0}},
        "requirements": [{"metric": "rate_coupling", "frequency_hz": 1.0, "max": -50.0},
                         {"metric": "stable", "domain": "continuous"}]})
    data = block_data(spec, table1, 512)
    stable = data["stability_continuous"] == 0
    assert 0 < stable.sum() < stable.size
    _, rows = sensitivity_ranking(spec, data)
    assert rows[0].samples == int(stable.sum())
    assert rows[1].samples == stable.size
    margin, usable = requirement_margin(spec, data, 1)
    np.testing.assert_array_equal(margin, -data["max_real"])
    assert usable.all()
    # Kn drives the continuous loop's stability
    assert rows[1].first_order > 0.5 and rows[1].spearman < -0.5


def test_worst_samples_picks_the_smallest_margins():
    data = {"sample": np.arange(10, 18),
            "worst_margin": np.array([3.0, -np.inf, 0.5, -2.0, 0.5, np.inf, -2.0, 1.0])}
    order = worst_samples(data, 5)
    np.testing.assert_array_equal(order, [1, 3, 6, 2, 4])  # ties by sample index
    np.testing.assert_array_equal(worst_samples(data, 1), [1])
    assert worst_samples(data, 20).size == 8
    # ties decided by the sample number, not the row
    data = {"sample": np.array([5, 3, 4]), "worst_margin": np.zeros(3)}
    np.testing.assert_array_equal(worst_samples(data, 3), [1, 2, 0])


def test_yield_table_counts(kv_je_data):
    spec, data = kv_je_data
    rows = yield_table(spec, data)
    assert rows[0].column == "pass" and rows[1].column == "pass:scale_factor_pct@1Hz"
    for row in rows:
        k = int(np.count_nonzero(data[row.column]))
        assert (row.passes, row.samples) == (k, 4096)
        assert row.fraction == k / 4096
        assert row.wilson == binomial_interval(k, 4096)
        assert row.clopper_pearson == binomial_interval(k, 4096, method="clopper-pearson")
        d = row.to_dict()
        assert d["yield"] == row.fraction and d["wilson_95"] == list(row.wilson)
    assert 0 < rows[0].passes < 4096


# -- a margin requirement: the loop of its own domain must be stable ------------------

@pytest.fixture(scope="module")
def margin_data(table1):
    """Kv from 0.5x to 5x nominal: every continuous loop stable, about half the DSP loops
    unstable; the requirement: the gain margin at the DAC of the DSP loop >= 3 dB."""
    spec = spec_from_mapping({
        "sampling": {"seed": 3, "block": 256},
        "parameters": {"Kv": {"distribution": "uniform", "low": -0.5, "high": 4.0}},
        "requirements": [{"metric": "gain_margin", "domain": "digital", "min": 3.0}]})
    return spec, block_data(spec, table1, 256)


def test_a_margin_requirement_fails_the_unstable_loops_of_its_domain(margin_data):
    """The premise: the samples whose DSP loop is unstable (their continuous loop is
    stable) fail the margin requirement, although some have a 'margin' above 3 dB by
    value (a margin of an unstable loop means nothing)."""
    spec, data = margin_data
    unstable = data["stability_digital"] != 0
    assert np.all(data["stability_continuous"] == 0)
    assert 20 < unstable.sum() < 236
    assert not data["pass"][unstable].any()
    assert np.all(data["worst_margin"][unstable] == -np.inf)
    assert (data["gain_margin_db_digital"][unstable] >= 3.0).any()


def test_a_margin_requirements_sensitivity_leaves_out_the_unstable_loops(margin_data):
    spec, data = margin_data
    stable = data["stability_digital"] == 0
    _, usable = requirement_margin(spec, data, 0)
    assert not usable[~stable].any()
    _, rows = sensitivity_ranking(spec, data)
    assert rows[0].samples == int(stable.sum())
