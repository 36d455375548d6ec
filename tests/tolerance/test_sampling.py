"""Deterministic samples of a tolerance spec (mesg.tolerance.sampling): the per-block
streams, the marginals' statistics, the correlation, and the true plants the deviations
give (which plant-vector entries move, and by how much)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from mesg.params.model import (
    C_X,
    C_Y,
    H_SPIN,
    JE_X,
    JE_Y,
    KA_X,
    KA_Y,
    KN_X,
    KN_Y,
    KS_X,
    KS_Y,
    KV_X,
    KV_Y,
    LAM_X,
    LAM_Y,
)
from mesg.tolerance.sampling import (
    block_stream,
    deviations,
    marginal,
    normal_scores,
    sample_params,
    true_plants,
)
from mesg.tolerance.spec import Distribution, spec_from_mapping

BLOCKS = 20  # x 1024 samples: standard errors of ~0.7 % of sigma

REQUIREMENTS = [{"metric": "stable", "domain": "continuous"}]


def make_spec(parameters: dict, correlations: dict | None = None, seed: int = 12345,
              block: int | None = None):
    sampling = {"seed": seed} if block is None else {"seed": seed, "block": block}
    return spec_from_mapping({"sampling": sampling, "parameters": parameters,
                              "correlations": correlations or {},
                              "requirements": REQUIREMENTS})


def pooled(spec, blocks: int = BLOCKS) -> np.ndarray:
    return np.vstack([deviations(spec, b) for b in range(blocks)])


STAT_SPEC = {
    "Je": {"distribution": "normal", "sigma": 0.02, "mean": 0.005, "axes": "each"},
    "C": {"distribution": "uniform", "low": -0.1, "high": 0.3},
    "Kv": {"distribution": "truncnormal", "sigma": 0.05, "mean": 0.01, "low": -0.03,
           "high": 0.1},
    "Ka": {"distribution": "lognormal", "sigma": 0.04, "mean": -0.01},
    "pickoff_skew": {"distribution": "normal", "sigma": 1e-3},
}


@pytest.fixture(scope="module")
def stat_spec():
    return make_spec(STAT_SPEC)


@pytest.fixture(scope="module")
def stat_x(stat_spec):
    return pooled(stat_spec)


# -- determinism and the streams ------------------------------------------------------

def test_deviations_are_deterministic_per_seed_and_block(stat_spec):
    a = deviations(stat_spec, 3)
    assert a.shape == (1024, 6)
    np.testing.assert_array_equal(a, deviations(stat_spec, 3))
    np.testing.assert_array_equal(a, deviations(make_spec(STAT_SPEC), 3))  # a fresh spec
    assert not np.any(a == deviations(stat_spec, 4))  # another block: other draws
    assert not np.any(a == deviations(make_spec(STAT_SPEC, seed=12346), 3))


def test_a_block_does_not_depend_on_the_block_size_of_others():
    """A block draws its rows whatever was drawn before (no shared stream), and a short
    block's rows are the first rows of the same stream."""
    small = make_spec({"H": {"distribution": "normal", "sigma": 0.01}}, block=16)
    large = make_spec({"H": {"distribution": "normal", "sigma": 0.01}}, block=64)
    np.testing.assert_array_equal(deviations(small, 5), deviations(large, 5)[:16])
    np.testing.assert_array_equal(deviations(small, 5), deviations(small, 5))


@pytest.mark.parametrize("b", [0, 1, 7])
def test_block_b_is_the_bth_child_of_the_seed_sequence(b):
    seed = 20261216
    spec = make_spec({"Je": {"distribution": "normal", "sigma": 0.01, "axes": "each"},
                      "H": {"distribution": "normal", "sigma": 0.02, "mean": 0.001}},
                     seed=seed, block=128)
    child = np.random.SeedSequence(seed).spawn(b + 1)[b]
    z = np.random.Generator(np.random.PCG64(child)).standard_normal((128, 3))
    np.testing.assert_array_equal(normal_scores(spec, b), z)
    x = deviations(spec, b)
    np.testing.assert_array_equal(x[:, :2], 0.01 * z[:, :2])
    np.testing.assert_allclose(x[:, 2], 0.001 + 0.02 * z[:, 2], rtol=0, atol=1e-17)
    # The stream itself.
    stream = block_stream(seed, b)
    fresh = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed).spawn(b + 1)[b]))
    np.testing.assert_array_equal(stream.random(10), fresh.random(10))


def test_correlated_scores_are_the_cholesky_image_of_the_block_stream():
    spec = make_spec({"Je": {"distribution": "normal", "sigma": 0.01, "axes": "each"}},
                     {"Je.x:Je.y": 0.8}, block=64)
    child = np.random.SeedSequence(12345).spawn(3)[2]
    z = np.random.Generator(np.random.PCG64(child)).standard_normal((64, 2))
    L = np.array([[1.0, 0.0], [0.8, 0.6]])
    np.testing.assert_allclose(normal_scores(spec, 2), z @ L.T, rtol=0, atol=1e-15)


# -- marginals --------------------------------------------------------------------------

def check_mean_std(x, mean, std, k: float = 4.0):
    n = x.size
    assert abs(x.mean() - mean) < k * std / math.sqrt(n), (x.mean(), mean)
    # std of the sample std ~ std / sqrt(2 n) for a normal; a uniform's is smaller.
    assert abs(x.std() - std) < k * std / math.sqrt(2 * n), (x.std(), std)


def test_normal_mean_and_std(stat_x):
    for column in (0, 1):
        check_mean_std(stat_x[:, column], 0.005, 0.02)
    check_mean_std(stat_x[:, 5], 0.0, 1e-3)
    # Je.x and Je.y are independent draws (no correlation given).
    assert abs(np.corrcoef(stat_x[:, 0], stat_x[:, 1])[0, 1]) < 4 / math.sqrt(stat_x.shape[0])


def test_uniform_bounds_and_moments(stat_x):
    x = stat_x[:, 2]
    assert x.min() >= -0.1 and x.max() <= 0.3
    assert x.min() < -0.1 + 1e-3 and x.max() > 0.3 - 1e-3  # it fills the interval
    check_mean_std(x, 0.1, 0.4 / math.sqrt(12.0))
    # Each tenth of the interval holds a tenth of the samples.
    counts, _ = np.histogram(x, bins=10, range=(-0.1, 0.3))
    expected = x.size / 10
    assert np.all(np.abs(counts - expected) < 5 * math.sqrt(expected))


def test_truncnormal_bounds_and_analytic_moments(stat_x):
    x = stat_x[:, 3]
    mean, sigma, low, high = 0.01, 0.05, -0.03, 0.1
    assert x.min() >= low and x.max() <= high
    reference = stats.truncnorm((low - mean) / sigma, (high - mean) / sigma, loc=mean,
                                scale=sigma)
    check_mean_std(x, reference.mean(), reference.std())
    # Its mean is not the untruncated one (the interval is lopsided about the mean).
    assert reference.mean() - mean > 0.005
    assert stats.kstest(x, reference.cdf).pvalue > 1e-4


def test_lognormal_deviation_is_the_normal_log_of_the_factor(stat_x):
    x = stat_x[:, 4]
    check_mean_std(x, -0.01, 0.04)
    assert x.min() < 0 < x.max()


@pytest.mark.parametrize("distribution", [
    Distribution("normal", sigma=0.1, mean=0.2),
    Distribution("uniform", low=-2.0, high=3.0),
    Distribution("truncnormal", sigma=1.0, mean=0.5, low=0.0, high=1.0),
    Distribution("lognormal", sigma=0.3, mean=-0.1),
])
def test_marginal_is_the_inverse_cdf_of_the_normal_score(distribution):
    """x = F^-1(Phi(z)): the quantile function of the marginal at the score's
    probability (exact for each kind, against scipy.stats)."""
    z = np.linspace(-3.5, 3.5, 29)
    d = distribution
    if d.kind in ("normal", "lognormal"):
        expected = stats.norm(d.mean, d.sigma).ppf(stats.norm.cdf(z))
    elif d.kind == "uniform":
        expected = stats.uniform(d.low, d.high - d.low).ppf(stats.norm.cdf(z))
    else:
        expected = stats.truncnorm((d.low - d.mean) / d.sigma, (d.high - d.mean) / d.sigma,
                                   loc=d.mean, scale=d.sigma).ppf(stats.norm.cdf(z))
    np.testing.assert_allclose(marginal(d, z), expected, rtol=1e-9, atol=1e-12)
    assert np.all(np.diff(marginal(d, z)) > 0)  # monotone: a Gaussian copula


def test_truncnormal_far_tail_stays_within_bounds():
    d = Distribution("truncnormal", sigma=0.01, mean=0.0, low=0.05, high=0.06)
    x = marginal(d, np.array([-40.0, -8.0, 0.0, 8.0, 40.0]))
    assert np.all((x >= 0.05) & (x <= 0.06)) and np.all(np.isfinite(x))


def test_correlation_is_reproduced():
    spec = make_spec({"Je": {"distribution": "normal", "sigma": 0.02, "axes": "each"},
                      "H": {"distribution": "normal", "sigma": 0.01}},
                     {"Je.x:Je.y": 0.8, "Je.x:H": -0.3})
    x = pooled(spec)
    r = np.corrcoef(x.T)
    assert r[0, 1] == pytest.approx(0.8, abs=0.02)
    assert r[0, 2] == pytest.approx(-0.3, abs=0.02)
    assert r[1, 2] == pytest.approx(0.0, abs=0.03)
    check_mean_std(x[:, 1], 0.0, 0.02)  # the marginals stay as specified
    check_mean_std(x[:, 2], 0.0, 0.01)


def test_correlation_of_non_normal_marginals_is_a_rank_correlation():
    """Gaussian copula: two uniforms with normal-score correlation rho have Spearman
    correlation (6 / pi) asin(rho / 2)."""
    spec = make_spec({"Kv": {"distribution": "uniform", "low": -0.01, "high": 0.01},
                      "Ks": {"distribution": "uniform", "low": -0.02, "high": 0.0}},
                     {"Kv:Ks": 0.8})
    x = pooled(spec, 10)
    rho_s = stats.spearmanr(x[:, 0], x[:, 1]).statistic
    assert rho_s == pytest.approx(6.0 / math.pi * math.asin(0.4), abs=0.02)


# -- true plants -------------------------------------------------------------------------

ALL_INDICES = set(range(15))


def single(table1, body: dict, name: str, value: float):
    """The true plant vector, skew and misalignment of one deviation ``value`` of the
    spec's only dimension ``name``."""
    spec = make_spec({name.split(".")[0]: body})
    assert name in spec.names
    x = np.zeros((1, len(spec.names)))
    x[0, spec.names.index(name)] = value
    plants = true_plants(spec, table1, x)
    return plants.vectors[0], plants.skew_rad[0], plants.misalignment_rad[0]


def moved(vector, nominal) -> set[int]:
    return {i for i in range(15) if vector[i] != nominal[i]}


@pytest.mark.parametrize(("name", "indices"), [
    ("Je", (JE_X, JE_Y)), ("Kv", (KV_X, KV_Y)), ("Ka", (KA_X, KA_Y)),
    ("Ks", (KS_X, KS_Y)), ("Kn", (KN_X, KN_Y)), ("lambda", (LAM_X, LAM_Y)),
    ("H", (H_SPIN,)),
])
def test_relative_deviation_scales_its_entries(table1, name, indices):
    q = table1.plant_vector()
    v, skew, mis = single(table1, {"distribution": "normal", "sigma": 0.01}, name, 0.03)
    assert moved(v, q) == set(indices)
    for i in indices:
        assert v[i] == pytest.approx(q[i] * 1.03, rel=1e-15)
    assert skew == 0.0 and mis == 0.0


@pytest.mark.parametrize(("name", "index", "value"), [
    ("Je", JE_X, 1e-14), ("Kv", KV_X, -1e-11), ("Ks", KS_X, 5.0), ("Kn", KN_X, 2e-7),
    ("Ka", KA_X, 0.01), ("lambda", LAM_X, 1e-9), ("H", H_SPIN, -1e-10),
])
def test_absolute_deviation_adds_to_its_entries(table1, name, index, value):
    q = table1.plant_vector()
    body = {"distribution": "normal", "sigma": abs(value), "relative": False}
    v, _, _ = single(table1, body, name, value)
    indices = (index,) if name == "H" else (index, index + 1)
    assert moved(v, q) == set(indices)
    for i in indices:
        assert v[i] == pytest.approx(q[i] + value, rel=1e-14)


def test_axes_each_sets_one_axis_only(table1):
    q = table1.plant_vector()
    body = {"distribution": "normal", "sigma": 0.01, "axes": "each"}
    spec = make_spec({"Je": body, "Kn": body})
    assert spec.names == ("Je.x", "Je.y", "Kn.x", "Kn.y")
    x = np.array([[0.02, 0.0, 0.0, 0.0], [0.0, -0.03, 0.0, 0.0], [0.0, 0.0, 0.0, 0.05]])
    v = true_plants(spec, table1, x).vectors
    assert moved(v[0], q) == {JE_X} and v[0, JE_X] == pytest.approx(q[JE_X] * 1.02, rel=1e-15)
    assert moved(v[1], q) == {JE_Y} and v[1, JE_Y] == pytest.approx(q[JE_Y] * 0.97, rel=1e-15)
    assert moved(v[2], q) == {KN_Y} and v[2, KN_Y] == pytest.approx(q[KN_Y] * 1.05, rel=1e-15)
    # C each: one axis's C and the same axis's lambda.
    spec = make_spec({"C": body})
    v = true_plants(spec, table1, np.array([[0.0, 0.04]])).vectors[0]
    assert moved(v, q) == {C_Y, LAM_Y}
    assert v[C_Y] == pytest.approx(q[C_Y] * 1.04, rel=1e-15)
    assert v[LAM_Y] == pytest.approx(q[LAM_Y] * 1.04, rel=1e-15)


def test_c_also_scales_lambda(table1):
    q = table1.plant_vector()
    v, _, _ = single(table1, {"distribution": "normal", "sigma": 0.01}, "C", -0.05)
    assert moved(v, q) == {C_X, C_Y, LAM_X, LAM_Y}
    for i in (C_X, C_Y, LAM_X, LAM_Y):
        assert v[i] == pytest.approx(q[i] * 0.95, rel=1e-15)
    # Absolute: lambda moves by omega x (lambda = C omega).
    omega = table1.rotor.spin_rad_s
    v, _, _ = single(table1, {"distribution": "normal", "sigma": 1e-12, "relative": False},
                     "C", 2e-12)
    assert v[C_X] == pytest.approx(q[C_X] + 2e-12, rel=1e-14)
    assert v[LAM_X] - q[LAM_X] == pytest.approx(omega * 2e-12, rel=1e-9)
    assert v[LAM_X] / v[C_X] == pytest.approx(omega, rel=1e-12)


def test_lognormal_applies_exp(table1):
    q = table1.plant_vector()
    v, _, _ = single(table1, {"distribution": "lognormal", "sigma": 0.1}, "Kv", 0.2)
    assert moved(v, q) == {KV_X, KV_Y}
    assert v[KV_X] == pytest.approx(q[KV_X] * math.exp(0.2), rel=1e-15)
    v, _, _ = single(table1, {"distribution": "lognormal", "sigma": 0.1}, "C", -0.2)
    assert v[LAM_Y] == pytest.approx(q[LAM_Y] * math.exp(-0.2), rel=1e-15)


def test_spin_scales_h_and_lambda(table1):
    q = table1.plant_vector()
    v, _, _ = single(table1, {"distribution": "normal", "sigma": 0.01}, "spin", 0.02)
    assert moved(v, q) == {H_SPIN, LAM_X, LAM_Y}
    for i in (H_SPIN, LAM_X, LAM_Y):
        assert v[i] == pytest.approx(q[i] * 1.02, rel=1e-15)
    # Absolute, in rev/min: H = Jz omega and lambda = C omega move with omega.
    rpm = table1.rotor.spin_rpm
    v, _, _ = single(table1, {"distribution": "uniform", "low": -100.0, "high": 100.0,
                              "relative": False}, "spin", 60.0)
    factor = (rpm + 60.0) / rpm
    for i in (H_SPIN, LAM_X, LAM_Y):
        assert v[i] == pytest.approx(q[i] * factor, rel=1e-14)
    assert moved(v, q) == {H_SPIN, LAM_X, LAM_Y}


def test_angles_go_to_their_arrays(table1):
    q = table1.plant_vector()
    spec = make_spec({"pickoff_skew": {"distribution": "normal", "sigma": 1e-3},
                      "misalignment": {"distribution": "uniform", "low": -0.01,
                                       "high": 0.01}})
    x = np.array([[2e-3, -5e-3], [-1e-4, 0.0]])
    plants = true_plants(spec, table1, x)
    np.testing.assert_array_equal(plants.vectors, np.tile(q, (2, 1)))
    np.testing.assert_array_equal(plants.skew_rad, [2e-3, -1e-4])
    np.testing.assert_array_equal(plants.misalignment_rad, [-5e-3, 0.0])


def test_skew_adds_to_the_nominal_sets_own(table1):
    from dataclasses import replace

    nominal = replace(table1, electronics=replace(table1.electronics, pickoff_skew_rad=0.01))
    spec = make_spec({"pickoff_skew": {"distribution": "normal", "sigma": 1e-3}})
    plants = true_plants(spec, nominal, np.array([[2e-3], [-3e-3]]))
    np.testing.assert_allclose(plants.skew_rad, [0.012, 0.007], rtol=1e-15)
    # Without a skew dimension the nominal skew is every sample's.
    other = make_spec({"H": {"distribution": "normal", "sigma": 1e-3}})
    np.testing.assert_array_equal(true_plants(other, nominal, np.zeros((3, 1))).skew_rad,
                                  [0.01] * 3)


def test_zero_deviation_is_the_nominal_plant(stat_spec, table1):
    plants = true_plants(stat_spec, table1, np.zeros((4, len(stat_spec.names))))
    np.testing.assert_array_equal(plants.vectors, np.tile(table1.plant_vector(), (4, 1)))
    np.testing.assert_array_equal(plants.skew_rad, np.zeros(4))


def test_several_dimensions_combine(table1, stat_spec):
    q = table1.plant_vector()
    x = deviations(stat_spec, 0)[:50]
    v = true_plants(stat_spec, table1, x).vectors
    np.testing.assert_allclose(v[:, JE_X], q[JE_X] * (1 + x[:, 0]), rtol=1e-15)
    np.testing.assert_allclose(v[:, JE_Y], q[JE_Y] * (1 + x[:, 1]), rtol=1e-15)
    np.testing.assert_allclose(v[:, C_X], q[C_X] * (1 + x[:, 2]), rtol=1e-15)
    np.testing.assert_allclose(v[:, LAM_Y], q[LAM_Y] * (1 + x[:, 2]), rtol=1e-15)
    np.testing.assert_allclose(v[:, KV_Y], q[KV_Y] * (1 + x[:, 3]), rtol=1e-15)
    np.testing.assert_allclose(v[:, KA_X], q[KA_X] * np.exp(x[:, 4]), rtol=1e-15)
    for i in (H_SPIN, KS_X, KS_Y, KN_X, KN_Y):
        np.testing.assert_array_equal(v[:, i], q[i])


# -- sample_params -----------------------------------------------------------------------

@pytest.mark.parametrize("relative", [True, False])
def test_sample_params_is_the_samples_plant(table1, relative):
    parameters = {
        "Je": {"distribution": "normal", "sigma": 0.02, "axes": "each"},
        "C": {"distribution": "normal", "sigma": 0.05},
        "spin": ({"distribution": "normal", "sigma": 0.01} if relative else
                 {"distribution": "normal", "sigma": 50.0, "relative": False}),
        "Kv": {"distribution": "lognormal", "sigma": 0.02},
        "Ka": {"distribution": "normal", "sigma": 0.01, "axes": "each"},
        "Ks": {"distribution": "uniform", "low": -0.05, "high": 0.05},
        "Kn": {"distribution": "normal", "sigma": 0.1},
        "pickoff_skew": {"distribution": "normal", "sigma": 1e-3},
        "misalignment": {"distribution": "normal", "sigma": 1e-3},
    }
    spec = make_spec(parameters, block=8)
    x = deviations(spec, 0)
    plants = true_plants(spec, table1, x)
    spin = spec.names.index("spin")
    for row in range(8):
        params = sample_params(spec, table1, x[row], source=f"sample {row}")
        np.testing.assert_array_equal(params.plant_vector(), plants.vectors[row])
        assert params.electronics.pickoff_skew_rad == plants.skew_rad[row]
        assert params.source == f"sample {row}"
        expected_rpm = (table1.rotor.spin_rpm * (1 + x[row, spin]) if relative
                        else table1.rotor.spin_rpm + x[row, spin])
        assert params.rotor.spin_rpm == pytest.approx(expected_rpm, rel=1e-15)
        # What does not vary stays the nominal set's.
        assert params.rotor.Jz == table1.rotor.Jz
        assert params.electronics.sample_rate_hz == table1.electronics.sample_rate_hz
        assert params.controller == table1.controller
    # Sampled H still equals Jz omega of the sampled spin (it moved with it).
    params = sample_params(spec, table1, x[0], source="s")
    assert params.rotor.H == pytest.approx(params.rotor.Jz * params.rotor.spin_rad_s,
                                           rel=1e-12)


def test_sample_params_round_trips_through_a_parameter_file(table1, tmp_path):
    """A worst case is written as a parameter file: reading it back gives the same
    plant and skew."""
    import tomllib

    from mesg.params import params_from_mapping

    spec = make_spec({"Je": {"distribution": "normal", "sigma": 0.02},
                      "pickoff_skew": {"distribution": "normal", "sigma": 1e-3}}, block=4)
    x = deviations(spec, 1)
    params = sample_params(spec, table1, x[2], source="worst")
    back = params_from_mapping(tomllib.loads(_toml(params.to_mapping())))
    np.testing.assert_array_equal(back.plant_vector(), params.plant_vector())
    assert back.electronics.pickoff_skew_rad == params.electronics.pickoff_skew_rad != 0.0


def _toml(mapping: dict) -> str:
    lines = []
    for section, body in mapping.items():
        lines.append(f"[{section}]")
        for key, value in body.items():
            lines.append(f"{key} = {value!r}")
    return "\n".join(lines) + "\n"
