"""The discretisation of the DSP blocks and the exact sampling of the analog plant
(mesg.digital.discretize), each against an independent computation:

* Tustin prewarped is exact (magnitude and phase) at the prewarp frequency;
* zero-order hold is step invariant (against scipy's ODE solver);
* the matched map puts poles and zeros at exp(root T) and matches the gain at w0;
* D's integrator stays at z = 1 exactly (checked in rational arithmetic);
* ``sample_plant``'s fractional DAC delay and first-order-hold rate input are exact
  (against solve_ivp on a small random system, period by period);
* the matched blocks' realisation reproduces their transfer functions.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from digital_support import table1, table1_design, table1_loop
from scipy.integrate import solve_ivp

from mesg.blocks.decouplers import inner_statespace, outer_elements
from mesg.digital import DigitalOptions, digital_frf
from mesg.digital.discretize import (
    Method,
    Zpk,
    discretize_block,
    matched_siso,
    realize_siso,
    sample_plant,
)
from mesg.loop import Loop
from mesg.params import params_from_mapping

T = 1.0 / 20_000.0


def _discrete_response(A, B, C, D, z):
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(zz * np.eye(n) - A, B) + D for zz in np.atleast_1d(z)])


def _continuous_blocks():
    """The continuous DSP blocks with state spaces: Gc (SISO) and D (2x2)."""
    return {"controller": table1_design().controller.statespace(),
            "inner": inner_statespace(table1())}


def _zpk_elements():
    """Gc, D12 and O's four elements as SISO Zpk in s (Table 1)."""
    p, c = table1(), table1_design().controller
    r = p.rotor
    elements = {"Gc": Zpk(c.gain, np.asarray(c.zeros), np.asarray(c.poles)),
                "D12": Zpk(r.H / r.Je[1], np.array([-r.lam[0] / r.H]),
                           np.array([0.0, -r.C[1] / r.Je[1]]))}
    loop = table1_loop("full")
    for (i, j), h in outer_elements(loop.nominal, loop.options.outer,
                                    loop.options.outer_damping).items():
        elements[f"O{i}{j}"] = h
    return elements


# --- Tustin ------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["controller", "inner"])
@pytest.mark.parametrize("prewarp_hz", [397.0, 1267.0, 3000.0])
def test_tustin_prewarped_is_exact_at_the_prewarp_frequency(name, prewarp_hz):
    block = _continuous_blocks()[name]
    disc = discretize_block(block, T, Method.TUSTIN, prewarp_hz)
    w0 = 2 * math.pi * prewarp_hz
    continuous = block.frequency_response(np.array([1j * w0]))[0]
    discrete = _discrete_response(disc.A, disc.B, disc.C, disc.D, np.exp(1j * w0 * T))[0]
    # both magnitude and phase (complex equality), element by element
    nonzero = np.abs(continuous) > 0
    assert np.max(np.abs(discrete - continuous)[nonzero] / np.abs(continuous[nonzero])) < 1e-9
    assert np.max(np.abs(discrete[~nonzero]), initial=0.0) < 1e-12
    # ... and only there: a factor 1.5 away the bilinear map's warping shows
    w1 = 1.5 * w0
    off_c = block.frequency_response(np.array([1j * w1]))[0]
    off_d = _discrete_response(disc.A, disc.B, disc.C, disc.D, np.exp(1j * w1 * T))[0]
    assert np.max(np.abs(off_d - off_c)[nonzero] / np.abs(off_c[nonzero])) > 1e-5


# --- zero-order hold ---------------------------------------------------------------------

@pytest.mark.parametrize("name", ["controller", "inner"])
def test_zoh_is_step_invariant(name):
    block = _continuous_blocks()[name]
    disc = discretize_block(block, T, Method.ZOH, 1267.0)
    steps = 60
    for column in range(block.B.shape[1]):
        u = np.zeros(block.B.shape[1])
        u[column] = 1.0
        # continuous unit step, exact to the ODE solver's tolerance
        sol = solve_ivp(lambda t, x, u: block.A @ x + block.B @ u, (0.0, steps * T),
                        np.zeros(block.A.shape[0]), method="DOP853", rtol=1e-12, atol=1e-16,
                        t_eval=np.arange(steps + 1) * T, args=(u,))
        y_c = (block.C @ sol.y).T + block.D @ u
        # discrete step response
        x = np.zeros(disc.A.shape[0])
        y_d = []
        for _ in range(steps + 1):
            y_d.append(disc.C @ x + disc.D @ u)
            x = disc.A @ x + disc.B @ u
        y_d = np.array(y_d)
        scale = np.max(np.abs(y_c))
        assert np.max(np.abs(y_d - y_c)) < 1e-9 * scale
        # Tustin is not step invariant: the check can tell the difference
        tus = discretize_block(block, T, Method.TUSTIN, 1267.0)
        x = np.zeros(tus.A.shape[0])
        y_t = []
        for _ in range(steps + 1):
            y_t.append(tus.C @ x + tus.D @ u)
            x = tus.A @ x + tus.B @ u
        assert np.max(np.abs(np.array(y_t) - y_c)) > 1e-4 * scale


# --- matched pole-zero -------------------------------------------------------------------

@pytest.mark.parametrize("name", ["Gc", "D12", "O00", "O01"])
def test_matched_maps_roots_to_exp_root_T(name):
    h = _zpk_elements()[name]
    hd = matched_siso(h, T, 1267.0)
    assert np.allclose(np.sort_complex(hd.poles), np.sort_complex(np.exp(h.poles * T)),
                       rtol=0, atol=1e-15)
    excess = len(h.poles) - len(h.zeros)
    expected_zeros = np.concatenate([np.exp(np.asarray(h.zeros, complex) * T),
                                     -np.ones(max(excess - 1, 0))])
    assert np.allclose(np.sort_complex(hd.zeros), np.sort_complex(expected_zeros),
                       rtol=0, atol=1e-15)
    # strictly proper stays strictly proper (one zero kept at infinity)
    assert len(hd.poles) - len(hd.zeros) == min(excess, 1)


@pytest.mark.parametrize("name", ["D12", "O01"])
def test_matched_gain_is_matched_at_the_match_frequency(name):
    h = _zpk_elements()[name]
    f0 = 1267.0
    hd = matched_siso(h, T, f0)
    s0 = np.array([2j * math.pi * f0])
    assert abs(abs(hd(np.exp(s0 * T))[0]) / abs(h(s0)[0]) - 1.0) < 1e-9


# --- D's integrator ----------------------------------------------------------------------

def _exact_det(matrix) -> Fraction:
    """det of a float matrix in rational arithmetic (Gaussian elimination on Fractions)."""
    m = [[Fraction(float(v)) for v in row] for row in np.asarray(matrix)]
    n, det = len(m), Fraction(1)
    for col in range(n):
        pivot = next((r for r in range(col, n) if m[r][col] != 0), None)
        if pivot is None:
            return Fraction(0)
        if pivot != col:
            m[col], m[pivot] = m[pivot], m[col]
            det = -det
        det *= m[col][col]
        for r in range(col + 1, n):
            factor = m[r][col] / m[col][col]
            m[r] = [a - factor * b for a, b in zip(m[r], m[col], strict=True)]
    return det


def _d12_zpk() -> Zpk:
    return _zpk_elements()["D12"]


@pytest.mark.parametrize("method", [
    "tustin", "zoh",
    "matched"])
def test_inner_decoupler_integrator_is_exactly_at_z_equal_1(method):
    if method == "matched":
        A, _, _, _ = realize_siso(matched_siso(_d12_zpk(), T, 1267.0))
        blocks = [A]
    else:
        disc = discretize_block(inner_statespace(table1()), T, Method(method), 1267.0)
        # D has one integrator per off-diagonal element: two poles at z = 1
        assert np.sum(np.linalg.eigvals(disc.A) == 1.0) == 2
        blocks = [disc.A[:2, :2], disc.A[2:, 2:]]
    for A in blocks:
        # a pole at exactly z = 1 of the realised difference equation: det(I - A) = 0
        assert _exact_det(np.eye(A.shape[0]) - A) == 0


def test_matched_zpk_integrator_is_exactly_1():
    assert np.sum(matched_siso(_d12_zpk(), T, 1267.0).poles == 1.0) == 1


# --- realisation of the matched blocks ---------------------------------------------------

@pytest.mark.parametrize("name", [
    "Gc", "D12",
    "O00", "O01"])
def test_realize_siso_reproduces_its_transfer_function(name):
    period = 1.0 / 200_000.0
    h = _zpk_elements()[name]
    hd = matched_siso(h, period, 1267.0)
    A, B, C, D = realize_siso(hd)
    z = np.exp(2j * math.pi * np.array([1.0, 10.0, 100.0, 1000.0, 5000.0]) * period)
    realised = _discrete_response(A, B, C, D, z)[:, 0, 0]
    assert np.max(np.abs(realised - hd(z)) / np.abs(hd(z))) < 1e-8


@pytest.fixture(scope="module")
def loops_200khz():
    p = params_from_mapping({"electronics": {"sample_rate_hz": 2e5}})
    full = Loop.build(p)
    return full, full.with_options(configuration="inner")


@pytest.mark.parametrize("method", [
    "tustin", "zoh",
    "matched"])
def test_outer_decoupler_does_not_change_the_loop(loops_200khz, method):
    """O post-processes the drive voltage: the full and inner loops have the same
    position and drive responses, to rounding."""
    full, inner = loops_200khz
    f = np.array([1.0, 10.0, 100.0, 1000.0])
    options = DigitalOptions(method=method)
    a = digital_frf(full, f, options).data[:, :4]
    b = digital_frf(inner, f, options).data[:, :4]
    assert np.max(np.abs(a - b)) < 1e-9 * np.max(np.abs(b))


# --- exact sampling of the analog plant --------------------------------------------------

@pytest.mark.parametrize("delay_fraction", [0.0, 0.25, 0.7])
def test_sample_plant_is_exact_against_solve_ivp(delay_fraction):
    """By hand, period by period: the DAC holds v[k-1] for tau = d T after t_k, then
    v[k]; the case rate is linear between samples (first-order hold)."""
    rng = np.random.default_rng(20160823)
    n, period = 4, 0.5
    A = rng.normal(size=(n, n)) - 1.5 * np.eye(n)
    B_drive, B_rate = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    C = rng.normal(size=(2, n))
    tau = delay_fraction * period
    sp = sample_plant(A, B_drive, B_rate, C, tuple(f"s{i}" for i in range(n)), period, tau)
    assert np.array_equal(sp.C, C)
    steps = 6
    v = rng.normal(size=(steps + 1, 2))         # v[-1] is v[steps], used as "previous" at k=0
    rate = rng.normal(size=(steps + 1, 2))
    x = rng.normal(size=n)
    for k in range(steps):
        v_old, v_new = v[k - 1], v[k]
        r0, r1 = rate[k], rate[k + 1]

        def rhs(t, state, v_held, offset, r0=r0, r1=r1):
            omega = r0 + (offset + t) / period * (r1 - r0)
            return A @ state + B_drive @ v_held + B_rate @ omega

        state = x
        if tau > 0:
            state = solve_ivp(rhs, (0.0, tau), state, args=(v_old, 0.0), method="DOP853",
                              rtol=1e-12, atol=1e-14).y[:, -1]
        state = solve_ivp(rhs, (0.0, period - tau), state, args=(v_new, tau),
                          method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        predicted = (sp.Phi @ x + sp.G_new @ v_new + sp.G_old @ v_old + sp.G_rate0 @ r0
                     + sp.G_rate1 @ (r1 - r0))
        assert np.max(np.abs(predicted - state)) < 1e-10 * max(1.0, np.max(np.abs(state)))
        x = state
    if tau == 0:
        assert np.array_equal(sp.G_old, np.zeros_like(sp.G_old))


def test_sample_plant_rejects_a_delay_of_a_whole_period():
    with pytest.raises(ValueError, match="DAC update delay"):
        sample_plant(-np.eye(1), np.ones((1, 1)), np.ones((1, 1)), np.ones((1, 1)), ("s",),
                     1.0, 1.0)


@pytest.mark.parametrize("method", ["zoh", "bilinear"])
def test_own_discretisation_is_scipys_to_the_bit(method):
    """mesg's ZOH and bilinear transform (which spare the import of scipy.signal) give
    scipy.signal.cont2discrete's matrices bit for bit, on random blocks."""
    from scipy.signal import cont2discrete

    from mesg.digital.discretize import _bilinear, _zoh

    rng = np.random.default_rng(7)
    ours = {"zoh": _zoh, "bilinear": _bilinear}[method]
    for n in (1, 3, 8):
        A, B = rng.normal(size=(n, n)), rng.normal(size=(n, 2))
        C, D = rng.normal(size=(3, n)), rng.normal(size=(3, 2))
        theirs = cont2discrete((A, B, C, D), 5e-5, method)[:4]
        assert all(np.array_equal(x, y) for x, y in zip(ours(A, B, C, D, 5e-5), theirs,
                                                        strict=True))
