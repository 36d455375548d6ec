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
* the scores against closed forms; refusals.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import run_preset
from mesg.blocks.controller import design_controller, stiffness_increase_pct
from mesg.digital.model import DigitalOptions
from mesg.errors import ConfigurationError
from mesg.ident.calibration import (
    calibrate_stiffness,
    calibrated_params,
    compensation_ratio,
    flatness,
    peak,
    score_curve,
)
from mesg.ident.experiments import experiment_from_sweep
from mesg.ident.greybox import NotIdentifiableError
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params
from mesg.params.writing import params_toml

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
    assert c.kn_calibrated == pytest.approx(c.k_star * 3.65e-6, rel=1e-15)
    assert [s.k for s in c.measured] == list(RATIOS)


def test_one_sweep_at_one_k_determines_k_star(noiseless):
    true, nominal, _, experiments, _ = noiseless
    for e in (experiments[0], experiments[2]):  # k = 0 (plain loop) and k = 2
        c = calibrate_stiffness([e], nominal)
        assert abs(c.k_star / compensation_ratio(true, nominal) - 1) < 1e-6


def test_model_at_k_star_is_flatter_than_every_measured_k(noiseless):
    _, _, _, _, c = noiseless
    for measured, modelled in zip(c.measured, c.modelled, strict=True):
        assert c.predicted.deviation_db < measured.deviation_db, measured
        assert c.predicted.deviation_db < modelled.deviation_db, modelled
        # the fitted model is scored on the measured curve's own points: the two agree
        assert measured.band_points == modelled.band_points == 6
        assert modelled.deviation_db == pytest.approx(measured.deviation_db, abs=1e-3)
        assert modelled.ripple_db == pytest.approx(measured.ripple_db, abs=1e-3)
    assert c.predicted.band_points == 201  # the model at k*: the dense band
    assert c.predicted.deviation_db < 0.25
    # the ripple hardly depends on k and does not rank the curves (module docstring)
    ripples = [s.ripple_db for s in c.modelled]
    assert max(ripples) - min(ripples) < 0.1 and min(ripples) == c.modelled[0].ripple_db


def test_flatness_alone_picks_a_k_above_k_star(noiseless):
    _, _, _, _, c = noiseless
    assert c.k_star < c.flattest_k < 1.1 * c.k_star
    assert c.flattest.deviation_db < c.predicted.deviation_db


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
    assert c.increase_pct == pytest.approx(exact, rel=1e-6)
    assert c.increase_lower <= c.increase_pct <= c.increase_upper
    assert c.measured_increase_pct[0] == pytest.approx(0.0, abs=1e-9)
    assert c.measured_increase_pct[1] < c.increase_pct < c.measured_increase_pct[2]
    redesigned = design_controller(calibrated_params(nominal, compensation_ratio(true,
                                                                              nominal)))
    assert c.calibrated_increase_pct == pytest.approx(
        stiffness_increase_pct(redesigned.controller, true, ref), rel=1e-6)
    assert c.calibrated_increase_pct == pytest.approx(30.3, rel=1e-6)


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
