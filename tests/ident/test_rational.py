"""Vector fitting (mesg.ident.rational): known rational models recovered, order selection,
stability, exports, and the refusals.

The models are built from their poles and residues (``evaluate_rational`` is checked
against the direct sum, and the exports against python-control), and the grids are
log-spaced and jittered (non-uniform) over 3.5 to 4 decades.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

from mesg.errors import ConfigurationError, MeasuredDataError
from mesg.ident.rational import (
    RationalFit,
    auto_fit,
    data_order_cap,
    evaluate_rational,
    relative_weights,
    starting_poles,
    vector_fit,
)

TWO_PI = 2 * np.pi
#: Two real poles and two lightly / well damped pairs (rad/s), 3 Hz to 3 kHz.
POLES = TWO_PI * np.array([-30.0, -3000.0, -5 + 100j, -5 - 100j, -200 + 2000j, -200 - 2000j])
RESIDUES = TWO_PI * np.array([50.0, 2e5, 300 + 40j, 300 - 40j, -1e4 + 5e3j, -1e4 - 5e3j])
D = 0.5


def grid(points: int = 300, lo: float = 1.0, hi: float = 1e4, seed: int = 7) -> np.ndarray:
    """A log grid with each point jittered by up to a third of its step (non-uniform)."""
    u = np.linspace(np.log10(lo), np.log10(hi), points)
    step = u[1] - u[0]
    u[1:-1] += np.random.default_rng(seed).uniform(-step / 3, step / 3, points - 2)
    return 10.0 ** u


def truth(f, poles=POLES, residues=RESIDUES, d=D, e=0.0):
    s = 2j * np.pi * np.asarray(f)
    return sum(r / (s - p) for p, r in zip(poles, residues, strict=True)) + d + e * s


def by_frequency(poles):
    return np.asarray(sorted(poles, key=lambda p: (abs(p), p.imag)))


def model_error(fit: RationalFit, f, h) -> float:
    return float(np.max(np.abs(fit.evaluate(f) - h) / np.abs(h)))


def noisy(h, level: float, seed: int = 3):
    rng = np.random.default_rng(seed)
    n = (rng.standard_normal(h.size) + 1j * rng.standard_normal(h.size)) / np.sqrt(2)
    return h * (1 + level * n)


# --------------------------------------------------------------------------------------
# Recovery of a known model
# --------------------------------------------------------------------------------------

def test_evaluate_rational_is_the_partial_fraction_sum():
    f = grid(50)
    s = 2j * np.pi * f
    direct = np.array([sum(r / (x - p) for p, r in zip(POLES, RESIDUES, strict=True))
                       for x in s]) + D + 1e-6 * s
    np.testing.assert_allclose(evaluate_rational(POLES, RESIDUES, D, 1e-6, f), direct,
                               rtol=1e-14)


@pytest.mark.parametrize("weighting", ["relative", "uniform"])
def test_recovers_a_known_model_to_rounding(weighting):
    f = grid()
    h = truth(f)
    weights = relative_weights(h) if weighting == "relative" else None
    fit = vector_fit(f, h, 6, weights=weights)
    assert fit.converged and fit.stable and fit.order == 6
    assert model_error(fit, f, h) < 1e-10
    assert fit.max_relative < 1e-10 and fit.max_db < 1e-9 and fit.max_deg < 1e-8
    np.testing.assert_allclose(by_frequency(fit.poles), by_frequency(POLES), rtol=1e-8)
    order = np.argsort([abs(p) + 1e-9 * p.imag for p in POLES])
    fitted = np.argsort([abs(p) + 1e-9 * p.imag for p in fit.poles])
    np.testing.assert_allclose(fit.residues[fitted], RESIDUES[order], rtol=1e-8)
    assert fit.d == pytest.approx(D, rel=1e-9) and fit.e == 0.0
    # off the grid too: the model, not an interpolation of the points
    f_between = np.geomspace(1.3, 9e3, 97)
    assert model_error(fit, f_between, truth(f_between)) < 1e-10


def test_recovers_a_proportional_term_and_its_layout():
    f = grid(200, 10.0, 1e4)
    h = truth(f, e=3e-5)
    fit = vector_fit(f, h, 6, weights=relative_weights(h), proportional=True)
    assert model_error(fit, f, h) < 1e-10
    assert fit.e == pytest.approx(3e-5, rel=1e-8)
    # real poles first, then each pair as p, conj(p) with Im p > 0, by modulus
    assert np.all(fit.poles[:2].imag == 0)
    np.testing.assert_array_equal(fit.poles[3::2], fit.poles[2::2].conj())
    assert np.all(fit.poles[2::2].imag > 0)
    assert np.all(np.diff(np.abs(fit.poles[2::2])) > 0)
    np.testing.assert_allclose(fit.pole_frequency_hz[[0, 2]], [30.0, np.hypot(5, 100)],
                               rtol=1e-9)
    assert fit.damping_ratio[2] == pytest.approx(5 / np.hypot(5, 100), rel=1e-8)


def test_too_low_an_order_is_stated_not_hidden():
    f = grid(200)
    h = truth(f)
    fit = vector_fit(f, h, 2, weights=relative_weights(h))
    assert fit.stable
    assert fit.rms_relative > 1e-2  # six poles do not fit in two
    assert f[0] <= fit.worst_hz <= f[-1]
    model = fit.evaluate(f)
    relative = np.abs(model - h) / np.abs(h)
    assert fit.max_relative == pytest.approx(relative.max(), rel=1e-12)
    assert fit.worst_hz == f[np.argmax(relative)]
    assert fit.rms_db == pytest.approx(np.sqrt(np.mean((20 * np.log10(np.abs(model / h)))
                                                       ** 2)), rel=1e-12)


# --------------------------------------------------------------------------------------
# Order selection
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("poles, residues, order", [
    (POLES, RESIDUES, 6),
    (POLES[1:], RESIDUES[1:], 5),  # odd: one real pole and two pairs
])
def test_auto_selects_the_true_order_on_noiseless_data(poles, residues, order):
    f = grid()
    h = truth(f, poles, residues)
    fit = auto_fit(f, h, weights=relative_weights(h))
    assert fit.order == order
    assert [n for n, _ in fit.candidates] == list(range(1, order + 1))  # stops at the floor
    assert fit.candidates[-1][1] < 1e-10 < fit.candidates[-2][1]
    assert model_error(fit, f, h) < 1e-10
    assert "numerical floor" in fit.order_rule


def test_auto_on_noisy_data_stops_at_the_noise_without_overfitting():
    f = grid()
    h = noisy(truth(f), 1e-3)
    fit = auto_fit(f, h, weights=relative_weights(h))
    assert fit.order == 6
    assert 5e-4 < fit.rms_relative < 2e-3  # the noise (rms 1e-3), not below it
    residual = dict(fit.candidates)
    assert residual[5] > 5 * residual[6]       # the sixth pole is needed ...
    assert min(residual.values()) > 0.9 * residual[6]  # ... more poles only fit noise
    assert max(residual) == 10  # four orders past the choice, then stop
    assert "within 2x of the best" in fit.order_rule
    # the truth is recovered to about the noise level
    assert model_error(fit, f, truth(f)) < 2e-3


def test_auto_with_the_uncertainty_stops_at_the_noise_level():
    f = grid()
    sigma = 1e-3 * np.abs(truth(f)) / np.sqrt(2) * np.sqrt(2)  # rms |noise| / |H| = 1e-3
    h = noisy(truth(f), 1e-3)
    fit = auto_fit(f, h, sigma=sigma)
    assert fit.order == 6
    assert fit.weighted_rms <= 1.0
    assert max(n for n, _ in fit.candidates) == 6
    assert "noise level" in fit.order_rule
    # a far smaller claimed uncertainty: the target is out of reach, the factor decides
    tight = auto_fit(f, h, sigma=sigma / 100)
    assert tight.order == 6 and tight.weighted_rms > 1


def test_auto_respects_max_order_and_the_points():
    f = grid(40)
    h = truth(f)
    fit = auto_fit(f, h, weights=relative_weights(h), max_order=3)
    assert max(n for n, _ in fit.candidates) == 3 and fit.order <= 3
    assert "order 3 is the cap" in fit.order_rule
    few = auto_fit(f[:6], h[:6], max_order=20, lookahead=10)
    # 6 complex points: 2N + 1 real unknowns (with d) at most 6, so N <= 2
    assert max(n for n, _ in few.candidates) == 2 == data_order_cap(6)
    assert "above what 6 points determine: 2N + 1 real unknowns at most 6" in few.order_rule
    assert data_order_cap(21) == 10 and data_order_cap(21, proportional=True) == 9


def test_auto_never_picks_an_order_whose_poles_still_move():
    """A tester's 21-point sweep got order 12 'NOT converged' with exit 0: an order
    whose relocation did not converge is left out of the choice while a converged one
    exists, and the rule names it."""
    from dataclasses import replace

    from mesg.ident.rational import _choice

    f = grid(60)
    h = truth(f)
    exact = vector_fit(f, h, 6, weights=relative_weights(h))
    assert exact.converged
    moving = replace(exact, order=5, converged=False)  # as good, poles still moving
    assert _choice([moving, exact], target=0.0, factor=2.0) is exact
    assert _choice([moving], target=0.0, factor=2.0) is moving  # none converged: kept
    auto = auto_fit(f, h, weights=relative_weights(h), max_iterations=3)
    assert auto.converged and auto.order == 6
    assert "orders 1, 2, 3, 4, 5 left out: the poles did not converge" in auto.order_rule


def test_a_resonance_between_the_measured_points_is_named():
    """zeta 0.0003 at 590 Hz is 0.35 Hz wide: on a 10 Hz grid no point sits on it, and
    its height is the model's guess; a 0.05 pair is resolved."""
    from mesg.ident.rational import resonances_between_points

    f = np.arange(500.0, 701.0, 10.0)
    sharp = 2 * np.pi * 590.0 * (-0.0003 + 1j * np.sqrt(1 - 0.0003**2))
    broad = 2 * np.pi * 640.0 * (-0.05 + 1j * np.sqrt(1 - 0.05**2))
    found = resonances_between_points([sharp, np.conj(sharp), broad, np.conj(broad)], f)
    assert len(found) == 1
    f_p, damping, width, gap = found[0]
    assert f_p == pytest.approx(590.0, rel=1e-12) and damping == pytest.approx(3e-4)
    assert width == pytest.approx(2 * 3e-4 * 590.0) and gap == pytest.approx(10.0)
    # a resonance outside the band is not judged
    assert resonances_between_points([2j * np.pi * 900.0 - 1.0, -2j * np.pi * 900.0 - 1.0],
                                     f) == ()


# --------------------------------------------------------------------------------------
# Stability
# --------------------------------------------------------------------------------------

def test_unstable_starting_poles_are_flipped():
    f = grid()
    h = truth(f)
    start = TWO_PI * np.array([40.0, 500.0, 2 + 30j, 2 - 30j, 50 + 900j, 50 - 900j])
    fit = vector_fit(f, h, 6, weights=relative_weights(h), initial_poles=start)
    assert fit.stable
    assert model_error(fit, f, h) < 1e-10
    np.testing.assert_allclose(by_frequency(fit.poles), by_frequency(POLES), rtol=1e-8)


def test_an_unstable_system_gives_a_stable_model():
    poles = POLES.copy()
    poles[2:4] = poles[2:4].conj() * -1  # the 100 Hz pair in the right half plane
    assert np.all(poles[2:4].real > 0)
    f = grid()
    h = truth(f, poles)
    for fit in (vector_fit(f, h, 6, weights=relative_weights(h), max_iterations=20),
                auto_fit(f, h, weights=relative_weights(h), max_order=8)):
        assert fit.stable and np.all(fit.poles.real < 0)
        z, p, k = fit.to_zpk()
        assert np.all(p.real < 0)


def test_starting_poles():
    p = starting_poles(5, 10.0, 1e4)
    assert p.size == 5 and np.all(p.real < 0)
    np.testing.assert_array_equal(p[1:4:2], p[0:4:2].conj())
    np.testing.assert_allclose(p[0:4:2].imag, TWO_PI * np.array([10.0, 1e4]))
    np.testing.assert_allclose(-p[0:4:2].real / p[0:4:2].imag, 0.01)
    assert p[4] == pytest.approx(-TWO_PI * 316.227766, rel=1e-8)
    mid = starting_poles(6, 10.0, 1e4)[0::2].imag / TWO_PI
    np.testing.assert_allclose(mid, [10.0, 316.227766, 1e4], rtol=1e-8)  # log-spaced


# --------------------------------------------------------------------------------------
# Exports
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("constant, proportional", [(True, False), (False, False),
                                                    (True, True)])
def test_zpk_equals_evaluate(constant, proportional):
    f = grid(200, 10.0, 1e4)
    h = truth(f, d=D if constant else 0.0, e=2e-5 if proportional else 0.0)
    fit = vector_fit(f, h, 6, weights=relative_weights(h), constant=constant,
                     proportional=proportional)
    zeros, poles, gain = fit.to_zpk()
    assert zeros.size == 6 - (not constant) + proportional
    np.testing.assert_array_equal(poles, fit.poles)
    s = 2j * np.pi * f
    zpk = gain * np.prod(s[:, None] - zeros, axis=1) / np.prod(s[:, None] - poles, axis=1)
    np.testing.assert_allclose(zpk, fit.evaluate(f), rtol=1e-9)
    # the zeros are conjugate-closed (a real model)
    gap = np.abs(zeros[:, None] - zeros.conj()[None, :]).min(axis=1)
    assert np.all(gap <= 1e-9 * np.abs(zeros))


def test_state_space_equals_evaluate_through_python_control():
    f = grid(200)
    h = truth(f)
    fit = vector_fit(f, h, 6, weights=relative_weights(h))
    a, b, c, d = fit.to_state_space()
    assert a.shape == (6, 6) and np.isrealobj(a) and np.isrealobj(c)
    response = control.ss(a, b, c, d).frequency_response(TWO_PI * f)
    np.testing.assert_allclose(response.complex.ravel(), fit.evaluate(f), rtol=1e-9)
    improper = vector_fit(f, truth(f, e=1e-6), 6, proportional=True)
    with pytest.raises(ConfigurationError, match="proportional term"):
        improper.to_state_space()


def test_to_dict_is_json_and_matches_the_fit():
    f = grid(100)
    fit = vector_fit(f, truth(f), 6)
    document = json.loads(json.dumps(fit.to_dict()))
    poles = np.array([complex(*p) for p in document["poles_rad_s"]])
    residues = np.array([complex(*r) for r in document["residues_rad_s"]])
    np.testing.assert_array_equal(poles, fit.poles)
    np.testing.assert_allclose(evaluate_rational(poles, residues, document["d"],
                                                 document["e_s"], f), fit.evaluate(f))
    assert document["band"] == {"f_min_hz": f[0], "f_max_hz": f[-1], "points": 100}
    assert document["stable"] is True and document["order"] == 6
    assert document["residual"]["max_relative"] == fit.max_relative


def test_iterations_are_capped_and_reported():
    f = grid()
    h = noisy(truth(f), 1e-2)
    fit = vector_fit(f, h, 12, weights=relative_weights(h), max_iterations=2)
    assert fit.iterations == 2 and not fit.converged and fit.stable


# --------------------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------------------

def test_too_few_points_for_the_order():
    f = grid(7)
    with pytest.raises(MeasuredDataError, match=r"7 frequency points for order 6: a model "
                       r"with 6 poles needs at least 8 points"):
        vector_fit(f, truth(f), 6)
    assert vector_fit(f[:7], truth(f[:7]), 5).order == 5  # 7 = 5 + 2: enough


@pytest.mark.parametrize("order", [0, -3, 2.5, True, "4", None])
def test_bad_orders(order):
    f = grid(50)
    with pytest.raises(ConfigurationError, match=r"order = .*expected a whole number"):
        vector_fit(f, truth(f), order)


@pytest.mark.parametrize("kwargs, match", [
    ({"weights": -np.ones(50)}, r"weights\[0\] = -1.0: expected a finite number > 0"),
    ({"weights": np.ones(49)}, r"weights: shape \(49,\) for 50 frequencies"),
    ({"max_iterations": 0}, r"max_iterations = 0"),
    ({"tolerance": 0.0}, r"tolerance = 0.0"),
    ({"initial_poles": [-1.0, -2.0]}, r"initial_poles: 2 values for order 6"),
    ({"initial_poles": [-1.0, -2.0, -1 + 1j, -1 + 1j, -3 + 2j, -3 - 2j]},
     r"conjugate pairs"),
])
def test_bad_settings(kwargs, match):
    f = grid(50)
    with pytest.raises(ConfigurationError, match=match):
        vector_fit(f, truth(f), 6, **kwargs)


def test_bad_data():
    f = grid(50)
    h = truth(f)
    bad = h.copy()
    bad[4] = np.nan
    with pytest.raises(MeasuredDataError, match=r"response\[4\] = .* every value must be "
                       "finite"):
        vector_fit(f, bad, 4)
    bad[4] = 0.0
    with pytest.raises(MeasuredDataError, match=r"response\[4\] = 0"):
        vector_fit(f, bad, 4)
    with pytest.raises(MeasuredDataError, match=r"response: shape \(49,\)"):
        vector_fit(f, h[:49], 4)
    with pytest.raises(MeasuredDataError, match="strictly increase"):
        vector_fit(f[::-1], h, 4)
    with pytest.raises(MeasuredDataError, match="relative weights need"):
        relative_weights(bad)


@pytest.mark.parametrize("kwargs, match", [
    ({"factor": 1.0}, r"factor = 1.0: expected a number > 1"),
    ({"max_order": 0}, r"max_order = 0"),
    ({"lookahead": 0}, r"lookahead = 0"),
    ({"sigma": np.ones(50), "weights": np.ones(50)}, r"weights and sigma"),
    ({"sigma": np.zeros(50)}, r"sigma\[0\] = 0.0"),
])
def test_bad_auto_settings(kwargs, match):
    f = grid(50)
    with pytest.raises(ConfigurationError, match=match):
        auto_fit(f, truth(f), **kwargs)


def test_auto_with_too_few_points():
    with pytest.raises(MeasuredDataError, match="needs at least 3 points"):
        auto_fit([1.0, 2.0], [1.0 + 1j, 2.0])


def test_the_rule_quotes_the_best_of_the_orders_it_chooses_from():
    """The order rule's 'best weighted rms residual' was taken over every order, also
    those left out for not converging: order 9 read 'within 2x' of a best 600x below
    it. On Table 1's excite_x -> pos_x at 40 points the orders above 10 do not
    converge; the best quoted is a converged order's, and the chosen is within 2x."""
    import re

    import mesg

    f = np.geomspace(1, 3000, 40)
    h = mesg.closed_loop_frf(mesg.Loop.build(mesg.load_params()), f).data[:, 0, 2]
    fit = auto_fit(f, h, weights=relative_weights(h))
    match = re.search(r"best weighted rms residual \((\S+) at order (\d+)\)", fit.order_rule)
    assert match, fit.order_rule
    assert vector_fit(f, h, int(match.group(2)), weights=relative_weights(h)).converged
    assert "left out: the poles did not converge" in fit.order_rule
    assert fit.converged and fit.weighted_rms <= 2 * float(match.group(1))
