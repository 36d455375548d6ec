"""Grey-box identification (mesg.ident.greybox) on gyros that are not Table 1.

* Noiseless data of the exact digital model, an isotropic and an anisotropic gyro: every
  free parameter back to 1e-6 relative from starts 30 % off (measured: ~1e-8).
* Noiseless sweeps of the virtual analyzer (the time-domain loop): the same.
* Set-ups the data cannot resolve are refused, naming the combination and the bench
  tests that would resolve it, with no number given.
* Refusals: too few points, a model that misses the data.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from support.ident_gyros import anisotropic_gyro, isotropic_gyro

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import PRESETS, run_preset
from mesg.blocks.controller import design_controller
from mesg.errors import ConfigurationError
from mesg.ident.experiments import (
    DEFAULT_DSP,
    Experiment,
    experiment_from_sweep,
    loop_options_for,
    path_values,
    pooled_sigma,
)
from mesg.ident.greybox import (
    FitSettings,
    IdentificationError,
    NotIdentifiableError,
    identify,
)
from mesg.ident.parameters import apply, check_names, start_value
from mesg.loop import Loop

ONE_START = FitSettings(random_starts=0, data_starts=False)


def exact_experiments(true, nominal, design, tests, f):
    """Noiseless data: the exact digital model of each test on the true plant."""
    out = []
    for test in tests:
        options = loop_options_for(test, None, 1.0 if test in ("closed-loop", "stiffness")
                               else None)
        paths = tuple((PRESETS[test].source, o) for o in PRESETS[test].outputs)
        data = path_values(Loop(true, nominal, design, options), f, paths, DEFAULT_DSP)
        out.append(Experiment(test, test, options, f, paths, data))
    return out


def off_by_30_percent(true, names, seed):
    """``true`` with each named parameter 30 % above or below (seeded signs)."""
    signs = np.random.default_rng(seed).choice([0.7, 1.3], size=len(names))
    return apply(true, names, np.log(signs))


def relative_errors(result, true):
    truth = np.array([start_value(true, name) for name in result.names])
    return np.abs(result.values - truth) / truth


def test_isotropic_gyro_recovered_from_30_percent_off():
    true = isotropic_gyro()
    nominal = replace(true, rotor=replace(true.rotor, Je=(9.45e-13, 9.45e-13),
                                          H=true.rotor.H * 0.97))
    design = design_controller(nominal)
    experiments = exact_experiments(true, nominal, design, ("inner-verify", "closed-loop"),
                                    np.geomspace(2, 2000, 31))
    names = ("Je", "C", "H", "lam", "Kn")
    start = off_by_30_percent(true, names, seed=3)
    errors_at_start = np.abs([start_value(start, n) / start_value(true, n) - 1 for n in names])
    assert errors_at_start == pytest.approx(0.3, abs=1e-12)
    result = identify(experiments, start, nominal=nominal, design=design, names=names,
                      settings=ONE_START)
    assert relative_errors(result, true).max() < 1e-6
    assert result.reduced_chi2 < 1e-12  # noiseless: the model meets the data exactly
    assert all(e.stability == "stable" for e in result.experiments)
    assert np.all(result.lower <= result.values) and np.all(result.values <= result.upper)
    assert result.estimate.rotor.Je == pytest.approx(true.rotor.Je, rel=1e-6)


def test_anisotropic_gyro_recovered_per_axis():
    """Nine per-axis parameters of an anisotropic rotor, every one 30 % off at the start,
    from three tests that all excite x (the y axis is seen through the couplings)."""
    true = anisotropic_gyro()
    nominal = replace(true, rotor=replace(true.rotor, Je=(8.3e-13, 9.2e-13),
                                          H=true.rotor.H * 1.02))
    design = design_controller(nominal)
    experiments = exact_experiments(true, nominal, design,
                                    ("inner-verify", "outer-verify", "closed-loop"),
                                    np.geomspace(2, 2000, 21))
    names = ("Je_x", "Je_y", "C_x", "C_y", "H", "lam_x", "lam_y", "Kn_x", "Kn_y")
    result = identify(experiments, off_by_30_percent(true, names, seed=1), nominal=nominal,
                      design=design, names=names, settings=ONE_START)
    assert relative_errors(result, true).max() < 1e-6
    assert result.estimate.rotor.Je[0] != result.estimate.rotor.Je[1]


def test_gain_product_and_delay_recovered():
    """The loop gain Kv Ka Ks (moved through Kv) and the DSP's computation delay, with
    the rotor held: a wrong gain and a half-sample delay error are found."""
    true = replace(isotropic_gyro(), electronics=replace(
        isotropic_gyro().electronics, compute_delay_samples=0.6))
    nominal = replace(true, electronics=replace(true.electronics, Kv=(2.0e-9, 2.0e-9)))
    design = design_controller(nominal)
    experiments = exact_experiments(true, nominal, design, ("closed-loop", "stiffness"),
                                    np.geomspace(5, 3000, 31))
    start = apply(true, ("gain", "delay"), np.array([np.log(1.25), -0.5]))
    result = identify(experiments, start, nominal=nominal, design=design,
                      names=("gain", "delay"), settings=ONE_START)
    gain = np.prod([true.electronics.Kv[0], true.electronics.Ka[0], true.electronics.Ks[0]])
    assert result.values[0] == pytest.approx(gain, rel=1e-6)
    assert result.values[1] == pytest.approx(0.6, abs=1e-6)
    assert result.estimate.electronics.Ka == true.electronics.Ka  # moved through Kv only


def test_noiseless_bench_sweeps_recover_the_rotor():
    """Sweeps of the virtual analyzer (time-domain 20 kHz loop, settle and integrate on
    each point), not the model: the transients left in them are ~1e-9 of the response,
    and the parameters come back to better than 1e-6."""
    true = isotropic_gyro()
    nominal = replace(true, rotor=replace(true.rotor, Je=(9.45e-13, 9.45e-13),
                                          H=true.rotor.H * 0.97), electronics=replace(
        true.electronics, Kn=(4.2e-6, 4.2e-6)))
    loop = Loop.build(true, nominal=nominal)
    settings = SweepSettings(2, 1000, points=17)
    experiments = []
    for test, k in (("inner-verify", None), ("closed-loop", 1.0)):
        _, sweep = run_preset(loop, test, settings, stiffness_comp=k)
        experiments.append(experiment_from_sweep(sweep, test, stiffness_comp=k))
    names = ("Je", "C", "H", "lam", "Kn")
    result = identify(experiments, off_by_30_percent(true, names, seed=5), nominal=nominal,
                      names=names, settings=ONE_START)
    assert relative_errors(result, true).max() < 1e-6
    assert all(e.reduced_chi2 is not None for e in result.experiments)


@pytest.fixture(scope="module")
def inner_and_closed():
    true = isotropic_gyro()
    nominal = replace(true, rotor=replace(true.rotor, Je=(9.45e-13, 9.45e-13)))
    design = design_controller(nominal)
    return true, nominal, design, exact_experiments(
        true, nominal, design, ("inner-verify", "closed-loop"), np.geomspace(2, 2000, 21))


def test_kv_against_ka_is_named_not_identifiable(inner_and_closed):
    """Inner-verify and the closed loop see only Kv Ka Ks: Kv and Ka freed together is
    refused, the combination named, and the tests that measure the drive (after the
    amplifier) named as the ones that would separate them."""
    true, nominal, design, experiments = inner_and_closed
    with pytest.raises(NotIdentifiableError) as caught:
        identify(experiments, true, nominal=nominal, design=design,
                 names=("Je", "H", "Kv", "Ka"), settings=ONE_START)
    error = caught.value
    assert error.combinations == ("Kv^1 Ka^-1",)
    assert set(error.parameters) == {"Kv", "Ka"}
    assert set(error.determined_by) == {"outer-verify", "stiffness"}
    assert "Kv^1 Ka^-1" in str(error) and "outer-verify" in str(error)


def test_the_scale_of_the_rotor_against_the_gain_is_not_identifiable(inner_and_closed):
    """Every electrical test sees the rotor relative to the gain: scaling Je, C, H,
    lambda, Kn and the gain together changes no response, and no bench test fixes it."""
    true, nominal, design, experiments = inner_and_closed
    with pytest.raises(NotIdentifiableError) as caught:
        identify(experiments, true, nominal=nominal, design=design,
                 names=("Je", "C", "H", "lam", "Kn", "gain"), settings=ONE_START)
    assert caught.value.combinations == ("Je^1 C^1 H^1 lam^1 Kn^1 gain^1",)
    assert caught.value.determined_by == ()
    assert "no swept-sine test" in str(caught.value)


def test_a_parameter_the_band_barely_sees_is_refused_as_undetermined():
    """Je is seen only where the rotor's inertia matters, above the band: from noisy
    1-3 Hz data of the closed loop its interval reaches more than a factor 2 and it is
    refused, not estimated."""
    true = isotropic_gyro()
    design = design_controller(true)
    f = np.geomspace(1, 3, 8)
    (clean,) = exact_experiments(true, true, design, ("closed-loop",), f)
    rng = np.random.default_rng(0)
    noisy = clean.data * (1 + 1e-3 * (rng.standard_normal(clean.data.shape)
                                      + 1j * rng.standard_normal(clean.data.shape)))
    with pytest.raises(NotIdentifiableError, match="only within a factor") as caught:
        identify([replace(clean, data=noisy)], true, nominal=true, design=design,
                 names=("Je",), settings=ONE_START)
    assert caught.value.kind == "wide"


def test_too_few_points_refused(inner_and_closed):
    true, nominal, design, experiments = inner_and_closed
    short = replace(experiments[1], frequency_hz=experiments[1].frequency_hz[:3],
                    data=experiments[1].data[:3])
    with pytest.raises(IdentificationError, match="3 measured points for 5 parameters"):
        identify([short], true, nominal=nominal, design=design, settings=ONE_START)


def test_a_model_that_misses_the_data_is_refused(inner_and_closed):
    """Closed-loop data labelled as the inner-verify coupling path: no parameter set
    makes one the other, and the fit says so rather than returning numbers."""
    true, nominal, design, experiments = inner_and_closed
    inner, closed = experiments
    wrong = replace(inner, paths=(inner.paths[0],), data=closed.data[:, :1] * 0.01)
    with pytest.raises(IdentificationError, match="does not describe"):
        identify([wrong], true, nominal=nominal, design=design, names=("Je", "H"),
                 settings=ONE_START)


def test_bad_names_and_settings_refused():
    true = isotropic_gyro()
    with pytest.raises(ConfigurationError, match="no experiment"):
        identify([], true)
    with pytest.raises(ConfigurationError, match="'Jee'"):
        check_names(("Jee",), true)
    with pytest.raises(ConfigurationError, match="'Je_x' overlaps 'Je'"):
        check_names(("Je", "Je_x"), true)
    with pytest.raises(ConfigurationError, match="overlaps"):
        check_names(("spin", "H"), true)
    with pytest.raises(ConfigurationError, match="random_starts"):
        FitSettings(random_starts=-1)


def test_pooled_sigma_is_unbiased_for_chi_square_variances():
    """Pooled standard errors of variances with 14 degrees of freedom: the pooled
    variance's mean equals the true variance (to 1 %), and it scatters ~sqrt(7) less."""
    rng = np.random.default_rng(2)
    sigma = np.geomspace(1e-3, 1e-1, 41)[:, None]
    trials = []
    for _ in range(400):
        variance = sigma ** 2 * rng.chisquare(14, size=sigma.shape) / 14
        trials.append(pooled_sigma(np.sqrt(variance), 14, width=1) ** 2 / sigma ** 2)
    flat = np.sqrt(rng.chisquare(14, size=(400, 41, 1)) / 14)
    raw = np.array(trials)
    assert raw.mean() == pytest.approx(np.exp(0.0731258), rel=0.02)  # width 1: only
    # the bias correction acts, and it raises the mean by exp(0.0731)
    pooled = np.array([pooled_sigma(sigma * s, 14) ** 2 / sigma ** 2 for s in flat])
    interior = pooled[:, 3:-3]  # a full window (the trend of sigma is pooled in log)
    assert interior.mean() == pytest.approx(1.0, rel=0.01)
    assert interior.std() < raw.std() / 2


def test_a_delay_the_data_need_is_added_and_one_they_do_not_is_held():
    """Data of a DSP with 0.75 samples of computation delay, fitted from the start's
    0.25: the delay is freed, the residual collapses and it is kept at 0.75; data with
    the start's own delay leave it held."""
    from mesg.ident.greybox import identify_with_delay

    true = isotropic_gyro()
    design = design_controller(true)
    f = np.geomspace(5, 3000, 25)
    names = ("Je", "H", "Kn")
    slow = replace(true, electronics=replace(true.electronics, compute_delay_samples=0.75))
    start = off_by_30_percent(true, names, seed=2)
    experiments = exact_experiments(slow, true, design, ("closed-loop", "inner-verify"), f)
    result, decision = identify_with_delay(experiments, start, nominal=true, design=design,
                                           names=names, settings=ONE_START)
    assert decision.kept and decision.estimate == pytest.approx(0.75, abs=1e-6)
    assert result.names == (*names, "delay")
    assert relative_errors(result, slow)[:3].max() < 1e-6
    assert result.start_values[-1] == 0.25 and result.start is start
    held = exact_experiments(true, true, design, ("closed-loop", "inner-verify"), f)
    result, decision = identify_with_delay(held, start, nominal=true, design=design,
                                           names=names, settings=ONE_START)
    assert not decision.kept and "do not need it" in decision.text
    assert result.names == names


def test_a_point_far_outside_its_stated_uncertainty_is_down_weighted():
    """Closed-loop data with a stated uncertainty of 1e-3 of the response and noise to
    match, one point off by 40 of its sigmas (an analyzer's block scatter understating
    the error): Student-t weights keep the fit on the truth (plain least squares would be
    pulled by it) and the point is named."""
    true = isotropic_gyro()
    design = design_controller(true)
    f = np.geomspace(5, 1000, 30)
    (clean,) = exact_experiments(true, true, design, ("closed-loop",), f)
    rng = np.random.default_rng(4)
    sigma = 1e-3 * np.abs(clean.data)
    noise = sigma / np.sqrt(2) * (rng.standard_normal(sigma.shape)
                                  + 1j * rng.standard_normal(sigma.shape))
    noise[20] += 40 * sigma[20]
    names = ("Je", "H", "Kn")
    result = identify([replace(clean, data=clean.data + noise, sigma=sigma)], true,
                      nominal=true, design=design, names=names, settings=ONE_START)
    truth = np.array([start_value(true, n) for n in names])
    assert np.all((result.lower <= truth) & (truth <= result.upper))
    # measured: 1.3e-3 at most (H); weighted alike, the point pulls Kn 5.6e-3 off
    assert relative_errors(result, true).max() < 2e-3
    assert any(f"{f[20]:.4g} Hz" in note and "weight" in note for note in result.understated)
    # The fit's reduced chi-square is on the re-weighted residuals (the outlier counts
    # little); the stated one pools the file's own, against its stated uncertainties (a
    # tester saw 0.47 overall beside 1.5-6.6 per file and could not tell which was which).
    (fit,) = result.experiments
    n_free, points = len(names), 2 * clean.points
    assert result.stated_reduced_chi2 * result.dof == pytest.approx(
        fit.reduced_chi2 * points * (1 - n_free / points), rel=1e-12)
    assert result.stated_reduced_chi2 > 20 * result.reduced_chi2  # the 40-sigma point
    assert result.to_dict()["stated_reduced_chi2"] == result.stated_reduced_chi2


def test_anisotropic_gyro_from_bench_sweeps():
    """The anisotropic rotor's nine per-axis parameters from sweeps of the virtual
    analyzer (time domain), each 30 % off at the start: back to better than 1e-6."""
    true = anisotropic_gyro()
    nominal = replace(true, rotor=replace(true.rotor, Je=(8.3e-13, 9.2e-13),
                                          H=true.rotor.H * 1.02))
    loop = Loop.build(true, nominal=nominal)
    settings = SweepSettings(2, 2000, points=21, settle_min_s=0.5)
    experiments = []
    for test, k in (("inner-verify", None), ("outer-verify", None), ("closed-loop", 1.0)):
        _, sweep = run_preset(loop, test, settings, stiffness_comp=k)
        experiments.append(experiment_from_sweep(sweep, test, stiffness_comp=k))
    names = ("Je_x", "Je_y", "C_x", "C_y", "H", "lam_x", "lam_y", "Kn_x", "Kn_y")
    result = identify(experiments, off_by_30_percent(true, names, seed=1), nominal=nominal,
                      names=names, settings=ONE_START)
    assert relative_errors(result, true).max() < 1e-6
