"""The impulse-response norms and the peak gain of mesg.dsp.norms against closed forms
and independent sums.

* first-order h[k] = b a^(k-1): l1 = |b|/(1 - |a|), l2^2 = b^2/(1 - a^2);
* an integrator (a = 1) and an undamped oscillator never converge: l1 = inf;
* a lightly damped second-order system: l1 against a 50-digit mpmath sum of the modal
  closed form and a long numpy sum of it, l2 against the discrete Lyapunov equation;
* the dual iteration (more inputs than outputs) equals element-by-element runs and the
  reference sums;
* the horizon norms are the partial sums h[0..N-1];
* a slow mode cut off at ``max_steps`` gets its geometric tail extrapolated (exact for a
  first-order mode, within 1 % for a lightly damped pair);
* peak_gain of a sharp resonance against a dense grid around it.

``impulse_norms`` runs all of ``max_steps`` when no horizon is given (see
``test_stops_once_converged``), so every call here passes a small ``max_steps``.
"""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
from scipy.linalg import solve_discrete_lyapunov

from mesg.dsp.norms import impulse_norms, peak_gain

STEPS = 1 << 15


def _first_order(a: float, b: float, c: float = 1.0, d: float = 0.0):
    return (np.array([[a]]), np.array([[b]]), np.array([[c]]), np.array([[d]]))


def _resonance(r: float, theta: float):
    """A coupled-form pair r e^(+-j theta), input into the second state, both read."""
    A = r * np.array([[math.cos(theta), math.sin(theta)],
                      [-math.sin(theta), math.cos(theta)]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.5]])
    D = np.array([[0.25]])
    return A, B, C, D


def _impulse(A, B, C, D, steps: int) -> np.ndarray:
    """h[0..steps-1], shape (steps, p, m), by iteration."""
    h = np.empty((steps,) + D.shape)
    h[0] = D
    X = B.copy()
    for k in range(1, steps):
        h[k] = C @ X
        X = A @ X
    return h


@pytest.mark.parametrize(("a", "b"), [(0.9, 2.0), (-0.9, 2.0), (0.5, -3.0), (0.99, 0.1)])
def test_first_order_closed_form(a, b):
    norms = impulse_norms(*_first_order(a, b), max_steps=STEPS)
    assert norms.converged.all()
    assert norms.l1[0, 0] == pytest.approx(abs(b) / (1 - abs(a)), rel=1e-10)
    assert norms.l2[0, 0] ** 2 == pytest.approx(b * b / (1 - a * a), rel=1e-10)
    assert norms.l1.shape == norms.l2.shape == (1, 1)


def test_direct_feedthrough_counts_as_h0():
    norms = impulse_norms(*_first_order(0.5, 1.0, 2.0, -0.75), max_steps=STEPS)
    assert norms.l1[0, 0] == pytest.approx(0.75 + 2.0 / 0.5, rel=1e-12)
    assert norms.l2[0, 0] ** 2 == pytest.approx(0.75**2 + 4.0 / 0.75, rel=1e-12)
    static = impulse_norms(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                           np.array([[3.0, -4.0]]), max_steps=3 * 2048)
    assert np.array_equal(static.l1, [[3.0, 4.0]]) and np.array_equal(static.l2, [[3.0, 4.0]])


def test_integrator_and_undamped_pair_do_not_converge():
    integrator = impulse_norms(*_first_order(1.0, 2.0), max_steps=STEPS)
    assert not integrator.converged[0, 0]
    assert integrator.l1[0, 0] == math.inf
    assert integrator.steps == STEPS
    # Its energy so far is still reported: h = 2 for k = 1..STEPS.
    assert integrator.l2[0, 0] == pytest.approx(2.0 * math.sqrt(STEPS), rel=1e-12)
    undamped = impulse_norms(*_resonance(1.0, 0.3), max_steps=STEPS)
    assert not undamped.converged[0, 0] and undamped.l1[0, 0] == math.inf


def test_mixed_elements_keep_their_own_verdict():
    """A decaying element beside an integrating one: each element its own norms."""
    A = np.diag([0.5, 1.0])
    B = np.eye(2)
    C = np.eye(2)
    D = np.zeros((2, 2))
    norms = impulse_norms(A, B, C, D, max_steps=STEPS)
    assert norms.converged.tolist() == [[True, True], [True, False]]
    assert norms.l1[0, 0] == pytest.approx(2.0, rel=1e-12)
    assert norms.l1[0, 1] == 0.0 and norms.l1[1, 0] == 0.0
    assert norms.l1[1, 1] == math.inf


def _mp_l1_resonance(r: float, theta: float, tol: float = 1e-30) -> mpmath.mpf:
    """sum_k |h[k]| of _resonance at 50 digits from its closed form, until r^k < tol."""
    mpmath.mp.dps = 50
    # A = r [[cos, sin], [-sin, cos]], B = [0, 1]: A^(k-1) B = r^(k-1) [sin((k-1) theta),
    # cos((k-1) theta)], read by C = [1, 0.5]; D = 0.25.
    rr, th = mpmath.mpf(r), mpmath.mpf(theta)
    total = mpmath.mpf(0.25)
    k = 1
    power = mpmath.mpf(1)
    while True:
        phase = (k - 1) * th
        h = power * (mpmath.sin(phase) + mpmath.mpf(0.5) * mpmath.cos(phase))
        total += abs(h)
        if power < tol:
            return total
        power *= rr
        k += 1


def test_lightly_damped_pair_against_mpmath():
    r, theta = 0.99, 0.3
    norms = impulse_norms(*_resonance(r, theta), max_steps=STEPS)
    assert norms.converged[0, 0]
    exact = _mp_l1_resonance(r, theta)
    assert abs(norms.l1[0, 0] - float(exact)) <= 1e-11 * float(exact)
    A, B, C, D = _resonance(r, theta)
    P = solve_discrete_lyapunov(A, B @ B.T)
    l2_squared = float((C @ P @ C.T + D @ D.T)[0, 0])
    assert norms.l2[0, 0] ** 2 == pytest.approx(l2_squared, rel=1e-11)


def test_very_lightly_damped_pair_against_a_long_sum():
    """r = 0.999: ~40,000 samples to decay; the numpy sum of the same closed form."""
    r, theta = 0.999, 0.05
    norms = impulse_norms(*_resonance(r, theta), max_steps=1 << 16)
    assert norms.converged[0, 0]
    k = np.arange(1, 60_000)
    h = r ** (k - 1.0) * (np.sin((k - 1) * theta) + 0.5 * np.cos((k - 1) * theta))
    reference = 0.25 + math.fsum(np.abs(h))
    assert norms.l1[0, 0] == pytest.approx(reference, rel=1e-10)
    assert norms.l2[0, 0] ** 2 == pytest.approx(0.0625 + math.fsum(h * h), rel=1e-10)


@pytest.fixture(scope="module")
def wide_system():
    """A stable 5-state system with 4 inputs and 2 outputs (iterated as its dual)."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    A = Q @ np.diag([0.95, -0.8, 0.6, 0.3, -0.1]) @ Q.T
    A[:2, :2] += 0.9 * np.array([[0.0, 0.3], [-0.3, 0.0]])  # a complex pair too
    assert np.abs(np.linalg.eigvals(A)).max() < 0.99
    B = rng.standard_normal((5, 4))
    C = rng.standard_normal((2, 5))
    D = rng.standard_normal((2, 4))
    return A, B, C, D


def test_dual_path_equals_the_direct_one(wide_system):
    A, B, C, D = wide_system
    wide = impulse_norms(A, B, C, D, max_steps=STEPS)  # p = 2 < m = 4: the dual
    tall = impulse_norms(A.T, C.T, B.T, D.T, max_steps=STEPS)  # p = 4 > m = 2: direct
    assert wide.l1.shape == (2, 4) and tall.l1.shape == (4, 2)
    assert np.allclose(wide.l1, tall.l1.T, rtol=1e-13, atol=0)
    assert np.allclose(wide.l2, tall.l2.T, rtol=1e-13, atol=0)
    for j in range(4):  # single-input runs are not dual
        single = impulse_norms(A, B[:, [j]], C, D[:, [j]], max_steps=STEPS)
        assert np.allclose(wide.l1[:, j], single.l1[:, 0], rtol=1e-12, atol=0)
        assert np.allclose(wide.l2[:, j], single.l2[:, 0], rtol=1e-12, atol=0)
    h = _impulse(A, B, C, D, 2000)
    assert np.allclose(wide.l1, np.abs(h).sum(axis=0), rtol=1e-12, atol=0)
    assert np.allclose(wide.l2, np.sqrt((h * h).sum(axis=0)), rtol=1e-12, atol=0)


@pytest.mark.parametrize("horizon", [1, 2, 17, 300])
def test_horizon_norms_are_partial_sums(wide_system, horizon):
    A, B, C, D = wide_system
    h = _impulse(A, B, C, D, 2000)
    for a, b, c, d in ((A, B, C, D), (A.T, C.T, B.T, D.T)):  # dual and direct
        hh = h if a is A else h.transpose(0, 2, 1)
        norms = impulse_norms(a, b, c, d, max_steps=STEPS, horizon=horizon)
        assert np.allclose(norms.l1_horizon, np.abs(hh[:horizon]).sum(axis=0),
                           rtol=1e-13, atol=0)
        assert np.allclose(norms.l2_horizon, np.sqrt((hh[:horizon] ** 2).sum(axis=0)),
                           rtol=1e-13, atol=0)
        # The full norms are those without a horizon.
        assert np.allclose(norms.l1, np.abs(hh).sum(axis=0), rtol=1e-12, atol=0)
        assert np.all(norms.l1_horizon <= norms.l1)


def test_horizon_of_an_integrator_is_finite():
    norms = impulse_norms(*_first_order(1.0, 1.0), max_steps=STEPS, horizon=100)
    assert norms.l1[0, 0] == math.inf
    assert norms.l1_horizon[0, 0] == 99.0  # h[0] = 0, h[1..99] = 1
    assert norms.l2_horizon[0, 0] == pytest.approx(math.sqrt(99.0), rel=1e-15)


def test_slow_first_order_mode_tail_is_extrapolated():
    """a = 0.9999: 0.9999^16384 = 0.19 left at max_steps; the remaining geometric tail
    comes from the last windows' ratio."""
    a = 0.9999
    for steps in (3 * 2048, 8 * 2048):
        norms = impulse_norms(*_first_order(a, 1.0), max_steps=steps)
        assert norms.steps == steps
        assert norms.converged[0, 0]
        assert norms.l1[0, 0] == pytest.approx(1.0 / (1.0 - a), rel=1e-9)
        assert norms.l2[0, 0] == pytest.approx(math.sqrt(1.0 / (1.0 - a * a)), rel=1e-3)
        # Without the extrapolation the partial sum would be far below.
        partial = (1 - a**steps) / (1 - a)
        assert partial < 0.9 / (1.0 - a)


def test_slow_resonance_tail_within_one_percent():
    r, theta = 0.9998, 0.2
    norms = impulse_norms(*_resonance(r, theta), max_steps=4 * 2048)
    assert norms.converged[0, 0]
    k = np.arange(1, 250_000)
    h = r ** (k - 1.0) * (np.sin((k - 1) * theta) + 0.5 * np.cos((k - 1) * theta))
    exact = 0.25 + math.fsum(np.abs(h))
    assert r ** (4 * 2048) > 0.1  # far from decayed at max_steps
    assert norms.l1[0, 0] == pytest.approx(exact, rel=0.01)  # measured 0.2 %
    l2 = math.sqrt(0.0625 + math.fsum(h * h))
    assert norms.l2[0, 0] == pytest.approx(l2, rel=0.01)  # measured 0.4 %


def test_stops_once_converged():
    """0.9^(2 windows) is far below rtol: the docstring's run stops after a few windows
    (every call otherwise costs max_steps, ~1 s for 2^20 steps)."""
    norms = impulse_norms(*_first_order(0.9, 1.0), max_steps=1 << 16)
    assert norms.converged[0, 0]
    assert norms.steps <= 4 * 2048


# --------------------------------------------------------------------------------------
# peak_gain
# --------------------------------------------------------------------------------------

def _frf(A, B, C, D, w):
    """H(e^jw), shape (len(w), p, m), one batched solve."""
    z = np.exp(1j * np.asarray(w, dtype=float))
    M = z[:, None, None] * np.eye(A.shape[0]) - A
    return C @ np.linalg.solve(M, np.broadcast_to(B, (z.size,) + B.shape)) + D


@pytest.mark.parametrize(("r", "theta"), [(0.9999, 0.1), (0.999, 2.0), (0.995, 0.05)])
def test_peak_gain_of_a_resonance_against_a_dense_grid(r, theta):
    A, B, C, D = _resonance(r, theta)
    peak = peak_gain(A, B, C, D)
    width = 1.0 - r
    w = np.concatenate([np.linspace(0.0, math.pi, 20_001),
                        theta + np.linspace(-30.0, 30.0, 60_001) * width])
    dense = np.abs(_frf(A, B, C, D, w[(w >= 0) & (w <= math.pi)])).max()
    assert peak.shape == (1, 1)
    assert abs(peak[0, 0] - dense) <= 1e-6 * dense
    # A resonance: its peak far above the static gain.
    assert dense > 5 * abs(_frf(A, B, C, D, [0.0])[0, 0, 0])


def test_peak_gain_first_order_and_matrix_shape(wide_system):
    # 1/(z - a) peaks at z = 1 for a > 0 (1/(1 - a)) and at z = -1 for a < 0 (1/(1 + a)).
    assert peak_gain(*_first_order(0.9, 1.0))[0, 0] == pytest.approx(10.0, rel=1e-9)
    assert peak_gain(*_first_order(-0.5, 1.0))[0, 0] == pytest.approx(2.0, rel=1e-9)
    A, B, C, D = wide_system
    peak = peak_gain(A, B, C, D)
    norms = impulse_norms(A, B, C, D, max_steps=STEPS)
    assert peak.shape == (2, 4)
    w = np.linspace(0.0, math.pi, 20_001)
    dense = np.abs(_frf(A, B, C, D, w)).max(axis=0)
    assert np.all(peak >= dense * (1 - 1e-6)) and np.all(peak <= dense * (1 + 1e-6))
    # |H| <= ||h||_1 everywhere on the circle.
    assert np.all(peak <= norms.l1 * (1 + 1e-12))
