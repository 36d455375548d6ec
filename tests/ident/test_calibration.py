"""Stiffness-compensation calibration (mesg.ident.calibration) on a gyro that is not
Table 1, whose nominal Kn is 6.4 % low and whose gain Kv Ka Ks is 2 % high (k* = 1.091):

* noiseless closed-loop sweeps of the virtual bench at the seed's k = 0, 1, 2: k* back
  to 1e-6 of the truth (measured: ~1e-9), from one sweep at one k too;
* the fitted model at k* is flatter over 10-100 Hz than every measured curve and the
  model at every measured k; the flattest k lies above k* (the documented bias);
* the calibrated set reads back and makes k = 1 proper on the true plant (net spring
  below 1e-6 Kn); the stiffness increase is the true plant's;
* with pick-off noise (seeded), the true k* lies inside the 95 % interval, and the
  undetermined C and lambda are held (default) or refused (explicit names);
* the scores against closed forms; refusals;
* per axis, on an anisotropic rotor whose isotropic nominal set is 5 % over on x and
  7.5 % under on y: both k* back to 1e-6 inside their intervals, the calibrated file's
  Kn per axis the true one, each axis's stiffness increase; from sweeps of x alone, y
  reported not calibrated and its nominal Kn kept; when one Kn is written (the combined
  k* against its closed form); why the fit starts off lambda_x = lambda_y.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from support.ident_gyros import anisotropic_gyro

from mesg.bench.analyzer import SweepSettings, swept_sine
from mesg.bench.procedures import PRESET_SETTLE_MIN_S, PRESETS, preset_loop, run_preset
from mesg.blocks.controller import design_controller, stiffness_increase_pct
from mesg.digital.model import DigitalOptions
from mesg.errors import ConfigurationError, MeasuredDataError
from mesg.ident.calibration import (
    LAMBDA_SPLIT,
    PATHS,
    _LogKStar,
    _shared_k_star,
    calibrate_stiffness,
    calibrated_params,
    calibration_figure,
    closed_loop_experiment,
    closed_loop_sweep_experiment,
    compensation_ratio,
    fit_start,
    flatness,
    peak,
    score_curve,
)
from mesg.ident.experiments import experiment_from_sweep, path_values
from mesg.ident.greybox import NotIdentifiableError
from mesg.ident.parameters import default_names
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params
from mesg.params.writing import params_toml
from mesg.response import FrequencyResponse

SETTINGS = SweepSettings(2, 3000, points=21)
RATIOS = (0.0, 1.0, 2.0)


def gyro():
    """(true, nominal): a lighter, faster, less damped rotor than Table 1 with a stiffer
    negative spring and a weaker torquer; the nominal set 4-11 % off in the rotor, Kn
    6.4 % low, Kv 2 % high."""
    p = load_params()
    r = p.rotor
    w = r.spin_rad_s * 1.1
    true = replace(p, rotor=replace(r, Je=(8.0e-13, 8.0e-13), spin_rpm=r.spin_rpm * 1.1,
                                    H=r.Jz * w, C=(3.5e-11, 3.5e-11),
                                    lam=(3.5e-11 * w, 3.5e-11 * w)),
                   electronics=replace(p.electronics, Kn=(3.9e-6, 3.9e-6),
                                       Kv=(1.9e-9, 1.9e-9)))
    w_nom = w * 0.97
    nominal = replace(true, rotor=replace(true.rotor, Je=(8.3e-13, 8.3e-13),
                                          spin_rpm=true.rotor.spin_rpm * 0.97,
                                          H=r.Jz * w_nom, C=(3.9e-11, 3.9e-11),
                                          lam=(3.9e-11 * w_nom, 3.9e-11 * w_nom)),
                      electronics=replace(true.electronics, Kn=(3.65e-6, 3.65e-6),
                                          Kv=(1.94e-9, 1.94e-9)))
    return true, nominal


def sweeps(true, nominal, options=None, rng=None):
    loop = Loop.build(true, LoopOptions("stiffness"), nominal=nominal)
    out = []
    for k in RATIOS:
        _, sweep = run_preset(loop, "closed-loop", SETTINGS, stiffness_comp=k,
                              options=options, rng=rng)
        out.append(experiment_from_sweep(sweep, "closed-loop", stiffness_comp=k,
                                         name=f"k={k:g}"))
    return loop, out


@pytest.fixture(scope="module")
def noiseless():
    true, nominal = gyro()
    loop, experiments = sweeps(true, nominal)
    return true, nominal, loop, experiments, calibrate_stiffness(experiments, nominal)


@pytest.fixture(scope="module")
def noisy():
    true, nominal = gyro()
    _, experiments = sweeps(true, nominal, DigitalOptions(noise_v_per_rthz=1e-5),
                            np.random.default_rng(3))
    return true, nominal, experiments


def test_noiseless_sweeps_give_k_star_to_1e_6(noiseless):
    true, nominal, _, _, c = noiseless
    truth = compensation_ratio(true, nominal)
    assert truth == pytest.approx((3.9 / 3.65) * (1.94 / 1.9), rel=1e-14)
    assert abs(c.k_star / truth - 1) < 1e-6
    assert c.k_lower <= c.k_star <= c.k_upper
    assert c.held == () and c.names == ("Je", "C", "H", "lam", "Kn")
    assert c.one_k_star == (c.k_star, c.k_lower, c.k_upper) and c.ratio is None
    x, y = c.axes
    assert x.calibrated and y.calibrated and x.swept and not y.swept  # tied: one k*
    assert (y.k_star, y.k_lower, y.k_upper) == (x.k_star, x.k_lower, x.k_upper)
    assert x.kn_calibrated == pytest.approx(c.k_star * 3.65e-6, rel=1e-15)
    assert c.calibrated.electronics.Kn == (x.kn_calibrated, x.kn_calibrated)
    assert [s.k for s in c.measured] == list(RATIOS) == list(c.ratios)
    assert {s.axis for s in c.measured} == {"x"}


def test_one_sweep_at_one_k_determines_k_star(noiseless):
    true, nominal, _, experiments, _ = noiseless
    for e in (experiments[0], experiments[2]):  # k = 0 (plain loop) and k = 2
        c = calibrate_stiffness([e], nominal)
        assert abs(c.k_star / compensation_ratio(true, nominal) - 1) < 1e-6


def test_model_at_k_star_is_flatter_than_every_measured_k(noiseless):
    _, _, _, _, c = noiseless
    predicted = c.axes[0].predicted
    assert c.axes[1].predicted is None  # y is not swept
    for measured, modelled in zip(c.measured, c.modelled, strict=True):
        assert predicted.deviation_db < measured.deviation_db, measured
        assert predicted.deviation_db < modelled.deviation_db, modelled
        # the fitted model is scored on the measured curve's own points: the two agree
        assert measured.band_points == modelled.band_points == 6
        assert modelled.deviation_db == pytest.approx(measured.deviation_db, abs=1e-3)
        assert modelled.ripple_db == pytest.approx(measured.ripple_db, abs=1e-3)
    assert predicted.band_points == 201  # the model at k*: the dense band
    assert predicted.deviation_db < 0.25
    # the ripple hardly depends on k and does not rank the curves (module docstring)
    ripples = [s.ripple_db for s in c.modelled]
    assert max(ripples) - min(ripples) < 0.1 and min(ripples) == c.modelled[0].ripple_db


def test_flatness_alone_picks_a_k_above_k_star(noiseless):
    _, _, _, _, c = noiseless
    x = c.axes[0]
    assert c.k_star < x.flattest_k < 1.1 * c.k_star
    assert x.flattest.deviation_db < x.predicted.deviation_db


def test_calibrated_set_round_trips_and_makes_k_1_proper(noiseless, tmp_path):
    true, nominal, _, _, c = noiseless
    path = tmp_path / "calibrated.toml"
    path.write_text(params_toml(c.calibrated, "calibrated\nk* test"), encoding="utf-8")
    loaded = load_params(path)
    assert loaded.electronics.Kn == c.calibrated.electronics.Kn
    assert loaded.rotor == nominal.rotor and loaded.controller == nominal.controller
    assert replace(loaded.electronics, Kn=nominal.electronics.Kn) == nominal.electronics
    net = Loop.build(true, LoopOptions("stiffness"), nominal=loaded).net_stiffness
    assert max(abs(n) for n in net) < 1e-6 * true.electronics.Kn[0]
    # the nominal itself is 9 % under-compensated at k = 1
    before = Loop.build(true, LoopOptions("stiffness"), nominal=nominal).net_stiffness
    assert before[0] == pytest.approx((1 / compensation_ratio(true, nominal) - 1)
                                      * true.electronics.Kn[0], rel=1e-12)


def test_stiffness_increase_is_the_true_plants(noiseless):
    """The Fig. 11 increase k* gives is the true plant's proper-compensation increase
    under the measured Gc (the estimate sees Kn only relative to the gain, and so does
    the increase); k = 0 gives none; the calibrated set's re-designed Gc meets the
    design's specification on the true plant."""
    true, nominal, loop, _, c = noiseless
    ref = loop.design.reference_hz
    assert c.reference_hz == ref
    exact = stiffness_increase_pct(loop.design.controller, true, ref)
    x, y = c.axes
    assert x.increase_pct == pytest.approx(exact, rel=1e-6)
    assert x.increase_lower <= x.increase_pct <= x.increase_upper
    assert x.measured_increase_pct[0] == pytest.approx(0.0, abs=1e-9)
    assert x.measured_increase_pct[1] < x.increase_pct < x.measured_increase_pct[2]
    redesigned = design_controller(calibrated_params(nominal, compensation_ratio(true,
                                                                              nominal)))
    assert x.calibrated_increase_pct == pytest.approx(
        stiffness_increase_pct(redesigned.controller, true, ref), rel=1e-6)
    assert x.calibrated_increase_pct == pytest.approx(30.3, rel=1e-6)
    # an isotropic estimate: y's figures are x's
    assert y.increase_pct == pytest.approx(x.increase_pct, rel=1e-12)
    assert y.calibrated_increase_pct == pytest.approx(x.calibrated_increase_pct, rel=1e-12)


def test_noisy_sweeps_interval_holds_the_true_k_star(noisy):
    true, nominal, experiments = noisy
    c = calibrate_stiffness(experiments, nominal)
    truth = compensation_ratio(true, nominal)
    assert c.k_lower <= truth <= c.k_upper, (c.k_lower, truth, c.k_upper)
    assert c.k_upper / c.k_lower - 1 < 0.02
    assert c.held == ("C", "lam") and c.names == ("Je", "H", "Kn")


def test_explicit_names_are_not_held_but_refused(noisy):
    _, nominal, experiments = noisy
    # C (with lambda) is what noise leaves undetermined: refused, named, not held
    with pytest.raises(NotIdentifiableError, match=r"C(, lam)? (only within|ran to the bound)"):
        calibrate_stiffness(experiments, nominal, names=("Je", "C", "H", "lam", "Kn"),
                            hold_undetermined=False)


def test_refusals(noiseless):
    true, nominal, loop, experiments, _ = noiseless
    _, inner = run_preset(loop, "inner-verify", SweepSettings(10, 100, points=3))
    with pytest.raises(ConfigurationError, match="inner loop"):
        calibrate_stiffness([experiment_from_sweep(inner, "inner-verify")], nominal)
    with pytest.raises(ConfigurationError, match="Kn .or Kn_x. must be free"):
        calibrate_stiffness(experiments, nominal, names=("Je", "H"))
    with pytest.raises(ConfigurationError, match="no experiment"):
        calibrate_stiffness([], nominal)
    with pytest.raises(ConfigurationError, match="band_hz"):
        calibrate_stiffness(experiments, nominal, band_hz=(100.0, 10.0))


def test_compensation_ratio_zeroes_the_net_spring():
    true, nominal = gyro()
    k = compensation_ratio(true, nominal)
    loop = Loop.build(true, LoopOptions("stiffness", stiffness_comp=k), nominal=nominal)
    assert abs(loop.net_stiffness[0]) < 1e-15 * true.electronics.Kn[0]


# --------------------------------------------------------------------------------------
# Per axis: an anisotropic rotor whose nominal set is isotropic
# --------------------------------------------------------------------------------------

#: Its true Kn_x, Kn_y are 5 % under and 7.5 % over the nominal's 4e-6 (the gains as
#: the nominal's): k*_x = 0.95, k*_y = 1.075.
ANISOTROPIC_K = (0.95, 1.075)


def anisotropic_gyros():
    """(true, nominal): the true rotor Je (8, 9.5)e-13, C (3, 3.6)e-11, Kn (3.8, 4.3)e-6
    (tests/support/ident_gyros.py); the nominal one isotropic, Je 8.7e-13, C 3.3e-11,
    spin 3 % low, Kn 4e-6."""
    true = anisotropic_gyro()
    w = true.rotor.spin_rad_s * 0.97
    nominal = replace(true, rotor=replace(true.rotor, Je=(8.7e-13, 8.7e-13),
                                          spin_rpm=true.rotor.spin_rpm * 0.97,
                                          H=true.rotor.Jz * w, C=(3.3e-11, 3.3e-11),
                                          lam=(3.3e-11 * w, 3.3e-11 * w)),
                      electronics=replace(true.electronics, Kn=(4.0e-6, 4.0e-6)))
    return true, nominal


@pytest.fixture(scope="module")
def anisotropic():
    """Noiseless closed-loop sweeps at k = 1 of x and of y, the calibration from both
    (the per-axis default names of the true rotor) and from x alone."""
    true, nominal = anisotropic_gyros()
    loop = preset_loop(Loop.build(true, LoopOptions("stiffness"), nominal=nominal),
                       PRESETS["closed-loop"], 1.0)
    settings = replace(SETTINGS, settle_min_s=PRESET_SETTLE_MIN_S)
    experiments = []
    for axis, (source, output) in enumerate(PATHS):
        sweep = swept_sine(loop, source, (output,), settings)
        experiments.append(closed_loop_sweep_experiment(sweep, axis, stiffness_comp=1.0,
                                                        name=f"{'xy'[axis]} k=1"))
    names = default_names(true)
    both = calibrate_stiffness(experiments, nominal, names=names)
    x_only = calibrate_stiffness(experiments[:1], nominal, names=names)
    return true, nominal, loop, experiments, both, x_only


def test_anisotropic_rotor_gets_a_k_star_per_axis(anisotropic):
    true, nominal, _, _, c, _ = anisotropic
    assert compensation_ratio(true, nominal, 0) == pytest.approx(ANISOTROPIC_K[0], rel=1e-14)
    assert compensation_ratio(true, nominal, 1) == pytest.approx(ANISOTROPIC_K[1], rel=1e-14)
    assert c.names == default_names(true) and c.held == ()
    for axis, truth in zip(c.axes, ANISOTROPIC_K, strict=True):
        assert axis.calibrated and axis.swept and axis.status == ""
        assert abs(axis.k_star / truth - 1) < 1e-6, axis
        assert axis.k_lower <= truth <= axis.k_upper
        assert axis.written_k == axis.k_star
    # the axes differ far beyond their intervals: no one k*, Kn per axis
    assert c.one_k_star is None
    ratio, low, high = c.ratio
    assert ratio == pytest.approx(1.075 / 0.95, rel=1e-6) and 1 < low <= ratio <= high
    with pytest.raises(ConfigurationError, match="a k\\* per axis"):
        _ = c.k_star
    assert [(s.axis, s.k) for s in c.measured] == [("x", 1.0), ("y", 1.0)]
    assert c.axes[0].predicted.axis == "x" and c.axes[1].predicted.axis == "y"


def test_anisotropic_calibrated_file_has_the_true_kn_per_axis(anisotropic, tmp_path):
    """The gains are the nominal's, so Kn_cal = k*_i Kn_nom is the true Kn of each axis;
    the file reads back per axis and makes k = 1 proper on both (the nominal set left
    x 5 % over- and y 7 % under-compensated)."""
    true, nominal, _, _, c, _ = anisotropic
    path = tmp_path / "calibrated.toml"
    path.write_text(params_toml(c.calibrated, "per axis"), encoding="utf-8")
    loaded = load_params(path)
    for axis in (0, 1):
        assert loaded.electronics.Kn[axis] == pytest.approx(true.electronics.Kn[axis],
                                                            rel=1e-6)
        assert c.axes[axis].kn_lower <= loaded.electronics.Kn[axis] <= c.axes[axis].kn_upper
    assert loaded.rotor == nominal.rotor
    net = Loop.build(true, LoopOptions("stiffness"), nominal=loaded).net_stiffness
    assert max(abs(n) for n in net) < 1e-6 * max(true.electronics.Kn)
    before = Loop.build(true, LoopOptions("stiffness"), nominal=nominal).net_stiffness
    assert before == pytest.approx((0.2e-6, -0.3e-6), rel=1e-9)


def test_anisotropic_stiffness_increase_per_axis(anisotropic):
    """k*_i gives each axis its own proper-compensation increase:
    100 (|K_i Gc| / |K_i Gc - Kn_i| - 1), K_i = Kv_i Ka_i Ks_i of the true plant."""
    true, _, loop, _, c, _ = anisotropic
    e = true.electronics
    gc = complex(loop.design.controller(np.array([2j * np.pi * c.reference_hz]))[0])
    exact = []
    for axis in (0, 1):
        stiffness = e.Kv[axis] * e.Ka[axis] * e.Ks[axis] * gc
        exact.append(100 * (abs(stiffness) / abs(stiffness - e.Kn[axis]) - 1))
        calibration = c.axes[axis]
        assert calibration.increase_pct == pytest.approx(exact[axis], rel=1e-6)
        assert calibration.increase_lower <= calibration.increase_pct <= \
            calibration.increase_upper
    assert exact[1] - exact[0] > 1.0  # y's stiffer negative spring gains more


def test_one_axis_data_leave_the_other_uncalibrated(anisotropic):
    """Sweeps of x only: k*_x as from both, y reported not calibrated and the nominal's
    Kn_y kept (the fit's k*_y, seen through the coupling, is not written)."""
    true, nominal, _, _, both, c = anisotropic
    x, y = c.axes
    assert x.calibrated and abs(x.k_star / ANISOTROPIC_K[0] - 1) < 1e-6
    assert not y.calibrated and not y.swept
    assert y.status == ("no excite_y -> pos_y sweep (the x sweeps see the y axis only "
                        "through the gyroscopic coupling)")
    assert math.isfinite(y.k_star) and y.written_k == 1.0
    assert math.isnan(y.kn_lower) and math.isnan(y.increase_pct)
    assert y.predicted is None and y.calibrated_score is None
    assert c.calibrated.electronics.Kn == (x.kn_calibrated, nominal.electronics.Kn[1])
    assert c.one_k_star is None and c.ratio is not None
    assert both.axes[0].k_star == pytest.approx(x.k_star, rel=1e-6)


def test_figure_has_a_row_per_axis_labels_and_the_legend_off_the_data(anisotropic):
    _, _, _, experiments, c, _ = anisotropic
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figure = calibration_figure(c, experiments, "per axis")
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    axes = figure.get_axes()
    assert len(axes) == 4
    assert [ax.get_ylabel() for ax in axes] == ["magnitude, dB"] * 4
    assert [ax.get_title() for ax in axes[::2]] == [
        "|pos_x / excite_x|, closed loop (seed Fig. 10)",
        "|pos_y / excite_y|, closed loop (seed Fig. 10)"]
    renderer = canvas.get_renderer()
    for ax in axes:
        legend = ax.get_legend()
        if legend is not None:  # beside its panel, on none of the data
            assert legend.get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1
    labels = [t.get_text() for t in axes[3].get_legend().get_texts()]
    assert labels == ["y k=1", f"model at k*_y = {c.axes[1].k_star:.5g}"]


def test_lambda_swap_leaves_the_closed_loop_paths_unchanged(anisotropic):
    """Why the fit starts off lambda_x = lambda_y (fit_start): the direct paths see the
    two lambdas as an unordered pair; only the cross path, not fitted here, tells them
    apart."""
    true, nominal, loop, _, _, _ = anisotropic
    lam = true.rotor.lam
    swapped = replace(loop, plant=replace(true, rotor=replace(true.rotor,
                                                             lam=(lam[1], lam[0]))))
    f = np.geomspace(2, 3000, 40)
    for path in PATHS:
        a, b = (path_values(lp, f, (path,), DigitalOptions()) for lp in (loop, swapped))
        assert np.max(np.abs(b / a - 1)) < 1e-13, path
    cross = [path_values(lp, f, (("excite_x", "pos_y"),), None) for lp in (loop, swapped)]
    assert np.max(np.abs(cross[1] / cross[0] - 1)) > 0.01


def test_fit_start_splits_only_equal_free_lambdas():
    true, nominal = anisotropic_gyros()
    names = default_names(true)
    start = fit_start(nominal, names)
    lam = nominal.rotor.lam[0]
    assert start.rotor.lam == (lam / LAMBDA_SPLIT, lam * LAMBDA_SPLIT)
    assert replace(start, rotor=replace(start.rotor, lam=nominal.rotor.lam)) == nominal
    assert fit_start(nominal, ("Je", "C", "H", "lam", "Kn")) is nominal
    assert fit_start(true, names) is true  # already apart


def _logs(values, covariance) -> _LogKStar:
    return _LogKStar(np.log(values), np.asarray(covariance, dtype=float), 2.0)


def test_one_k_star_when_the_axes_agree_on_an_isotropic_nominal():
    """The least-variance combination of log k*_x and log k*_y (generalised least squares
    on their covariance [[a, c], [c, b]]: weights (b - c, a - c) / (a + b - 2c),
    variance (ab - c^2) / (a + b - 2c)), and when the file keeps one Kn."""
    a, b, c = 1e-4, 4e-4, 0.5e-4
    logs = _logs((1.02, 1.025), [[a, c], [c, b]])
    one, ratio = _shared_k_star(logs, False, (True, True), True)
    w = np.array([b - c, a - c]) / (a + b - 2 * c)
    centre = float(w @ np.log([1.02, 1.025]))
    sigma = math.sqrt((a * b - c * c) / (a + b - 2 * c))
    assert one == pytest.approx((math.exp(centre), math.exp(centre - 2 * sigma),
                                 math.exp(centre + 2 * sigma)), rel=1e-12)
    # the ratio's interval: log k*_y - log k*_x, variance a + b - 2c
    spread = 2 * math.sqrt(a + b - 2 * c)
    q = math.log(1.025 / 1.02)
    assert ratio == pytest.approx((math.exp(q), math.exp(q - spread), math.exp(q + spread)),
                                  rel=1e-12)
    # an anisotropic nominal, or one axis not calibrated: per axis
    assert _shared_k_star(logs, False, (True, True), False) == (None, ratio)
    assert _shared_k_star(logs, False, (True, False), True) == (None, ratio)
    # apart beyond the ratio's interval: per axis
    apart = _logs((1.02, 1.10), [[a, c], [c, b]])
    assert _shared_k_star(apart, False, (True, True), True)[0] is None
    # tied: x's (which is y's), and no ratio
    tied = _logs((1.02, 1.02), [[a, a], [a, a]])
    one, ratio = _shared_k_star(tied, True, (True, True), True)
    assert ratio is None
    assert one == pytest.approx((1.02, 1.02 * math.exp(-2 * math.sqrt(a)),
                                 1.02 * math.exp(2 * math.sqrt(a))), rel=1e-12)
    assert tied.combined() == pytest.approx(one, rel=1e-12)  # singular: equal weights


def test_closed_loop_experiment_of_the_y_axis():
    """A file's excite_y -> pos_y is read as the closed-loop test on y: the same points
    and weights as the same numbers named excite_x -> pos_x, the path y's; a file
    without y's path is refused."""
    f = np.geomspace(10, 1000, 9)
    values = (1.0 + 0.1j * f / 1000)[:, None, None]
    half = 1e-3 * np.abs(values[:, 0, 0])
    y = FrequencyResponse(f, values, ("excite_y",), ("pos_y",))
    x = FrequencyResponse(f, values, ("excite_x",), ("pos_x",))
    e_y, _ = closed_loop_experiment(y, 1, uncertainty={PATHS[1]: half}, stiffness_comp=1.0)
    e_x, _ = closed_loop_experiment(x, 0, uncertainty={PATHS[0]: half}, stiffness_comp=1.0)
    assert e_y.paths == (PATHS[1],) and e_x.paths == (PATHS[0],)
    np.testing.assert_array_equal(e_y.data, e_x.data)
    np.testing.assert_array_equal(e_y.sigma, e_x.sigma)
    assert e_y.options == e_x.options and e_y.options.k == 1.0
    with pytest.raises(MeasuredDataError, match="not excite_y -> pos_y"):
        closed_loop_experiment(x, 1, stiffness_comp=1.0)


# --------------------------------------------------------------------------------------
# Scores against closed forms
# --------------------------------------------------------------------------------------

def second_order(f, fn, zeta):
    s = 1j * f / fn
    return 1.0 / (s * s + 2 * zeta * s + 1)


def test_flatness_of_a_first_order_lag():
    fc = 1000.0
    f = np.geomspace(1, 1000, 301)  # 10 and 100 Hz are points of the grid
    h = 1 / (1 + 1j * f / fc)
    deviation, ripple, points = flatness(f, h, (10.0, 100.0))
    assert points == 101
    assert deviation == pytest.approx(10 * math.log10(1 + 0.1 ** 2), rel=1e-9)
    assert ripple == pytest.approx(10 * math.log10((1 + 0.1 ** 2) / (1 + 0.01 ** 2)),
                                   rel=1e-9)
    deviation, ripple, _ = flatness(f, np.full(f.size, 1.1 + 0j))
    assert deviation == pytest.approx(20 * math.log10(1.1), rel=1e-12)
    assert ripple == 0.0


def test_flatness_with_a_resonance_in_the_band():
    """A resonance at 50 Hz inside 10-100 Hz: the ripple is its peak over the lower of
    the band's two ends (here 100 Hz, -9.8 dB), the deviation the larger of the peak and
    the ends' |dB|."""
    fn, zeta = 50.0, 0.2
    f = np.geomspace(10, 100, 20001)
    h = second_order(f, fn, zeta)
    deviation, ripple, _ = flatness(f, h)
    top = -20 * math.log10(2 * zeta * math.sqrt(1 - zeta ** 2))
    ends = 20 * np.log10(np.abs(second_order(np.array([10.0, 100.0]), fn, zeta)))
    assert deviation == pytest.approx(max(top, abs(ends).max()), abs=1e-6)
    assert ripple == pytest.approx(top - ends.min(), abs=1e-6)


def test_too_few_points_in_the_band_give_nan():
    deviation, ripple, points = flatness(np.array([1.0, 20.0, 500.0]), np.ones(3))
    assert points == 1 and math.isnan(deviation) and math.isnan(ripple)


@pytest.mark.parametrize("zeta", [0.05, 0.2, 0.5])
def test_peak_of_a_second_order_resonance(zeta):
    fn = 400.0
    f = np.geomspace(10, 5000, 241)  # 88 points per decade
    top, where, edge = peak(f, second_order(f, fn, zeta))
    exact_db = -20 * math.log10(2 * zeta * math.sqrt(1 - zeta ** 2))
    exact_hz = fn * math.sqrt(1 - 2 * zeta ** 2)
    assert not edge
    assert top == pytest.approx(exact_db, abs=1e-9)
    assert where == pytest.approx(exact_hz, rel=1e-9)
    raw = 20 * np.log10(np.abs(second_order(f, fn, zeta))).max()
    assert abs(top - exact_db) <= abs(raw - exact_db)  # the parabola improves on the grid


def test_peak_at_the_edge_and_the_score():
    f = np.geomspace(1, 100, 11)
    top, where, edge = peak(f, 1 / (1 + 1j * f / 1e3))
    assert edge and where == 1.0 and top == pytest.approx(-10 * math.log10(1 + 1e-6))
    score = score_curve(f, np.ones(11) * 2, label="flat", k=1.5)
    assert score.k == 1.5 and score.peak_db == pytest.approx(20 * math.log10(2))
    assert score.ripple_db == 0.0 and score.band_points == 6  # 10, 15.8, ... 100 Hz
