"""Stability verdicts of the digital loop from every discrete closed-loop eigenvalue."""

from __future__ import annotations

import math

import numpy as np
import pytest
from digital_support import table1, table1_loop

from mesg.blocks.decouplers import inner_statespace
from mesg.digital import DigitalOptions, digital_loop
from mesg.digital.discretize import Method, discretize_block, matched_siso, realize_siso
from mesg.digital.stability import digital_stability
from mesg.loop import Loop, LoopOptions
from mesg.stability import stability

CONFIGURATIONS = ("plain", "stiffness", "inner", "full")


@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
@pytest.mark.parametrize("configuration", CONFIGURATIONS)
def test_default_digital_loop_is_stable_in_every_configuration(configuration, formulation):
    loop = table1_loop(configuration, formulation)
    report = digital_stability(loop, points=1500)
    assert report.verdict == "stable" and report.stable
    assert report.method == "tustin" and report.sample_rate_hz == 20_000.0
    loop_poles = [p for p in report.poles if not p.exogenous]
    assert 0.99 < report.max_abs_z < 1.0
    assert report.max_abs_z == pytest.approx(max(abs(p.z) for p in loop_poles), rel=1e-15)
    # DESIGN §2: at least 30 deg of phase margin in the digital implementation
    for _, margins in report.axes:
        assert margins.phase_margin_deg >= 30.0
    # the case-angle integrators of the paper formulation are exogenous, at z = 1
    exogenous = [p for p in report.poles if p.exogenous]
    if formulation == "paper":
        assert len(exogenous) == 2
        assert all(abs(p.z - 1.0) < 1e-12 for p in exogenous)
    else:
        assert not exogenous


def test_inner_loop_without_stiffness_compensation_is_unstable_digitally():
    """Seed §3.1 / DESIGN §1: stiffness compensation is a precondition of D."""
    loop = table1_loop("inner", stiffness_comp=0.0)
    assert not stability(loop).stable            # as in continuous time
    report = digital_stability(loop, points=500)
    assert report.verdict == "unstable"
    assert report.max_abs_z > 1.01


def _angle_hz(z: complex, period_s: float) -> float:
    return abs(np.angle(z)) / (2 * math.pi * period_s)


def _d_zeros(method: str) -> np.ndarray:
    """Transmission zeros of the discretised D (near the nutation frequency)."""
    p = table1()
    T = p.electronics.sample_period_s
    f0 = table1_loop("inner").design.crossover_hz
    if method == "matched":
        # D = [[1, d12], [d21, 1]]: det D = 1 - d12 d21; its zeros from the realised
        # elements (as mesg builds them)
        from mesg.digital.model import DigitalOptions, dsp_block
        block = dsp_block(table1_loop("inner"), "inner", DigitalOptions("matched", f0))
    else:
        block = discretize_block(inner_statespace(p), T, Method(method), f0)
    zeros = np.linalg.eigvals(block.A - block.B @ np.linalg.solve(block.D, block.C))
    return zeros[[_angle_hz(z, T) > 100.0 for z in zeros]]


@pytest.mark.parametrize("method", ["zoh", "matched"])
def test_zoh_and_matched_d_destabilise_the_hidden_nutation_mode(method):
    """Finding: the inner loop (and so the full loop) with D discretised by zoh or
    matched is unstable, through the nutation mode (|z| > 1 near 398 Hz).

    Why: in continuous time D = M/a cancels the rotor's nutation poles with its own
    zeros; the nutation mode stays as a hidden mode with the rotor's damping (0.012).
    Near 400 Hz the loop gain is about 10 (crossover 1.27 kHz), so the closed-loop pole
    sits next to the loop's zeros there, which are D's transmission zeros (det D =
    1 - d12 d21 = 0). These zeros are only zeta w T = 1.5e-3 inside the unit circle and
    depend on the phase of d12 d21. Tustin keeps that phase at 400 Hz and maps the zeros
    next to exp(s_nut T), inside. zoh and matched map D's *poles* by exp(pT) but add lag
    to each element (zoh: half a sample; matched: the zero kept at infinity), i.e. about
    one sample on d12 d21, which moves the zeros of det D outside the unit circle
    (|z| = 1.006): D's zeros no longer cancel the rotor's nutation poles and the mode
    follows them out (test_one_sample_lag_moves_d_zeros_outside shows the mechanism).
    """
    p = table1()
    T = p.electronics.sample_period_s
    for configuration in ("inner", "full"):
        report = digital_stability(table1_loop(configuration),
                                   DigitalOptions(method=method), points=500)
        assert report.verdict == "unstable"
        unstable = [q for q in report.poles if abs(q.z) > 1.0]
        assert len(unstable) == 2                        # one conjugate pair
        for q in unstable:
            assert 1.004 < abs(q.z) < 1.008
            assert 370.0 < _angle_hz(q.z, T) < 420.0      # the nutation, ~399 Hz
    # the unstable pair sits on D's zeros, which lie outside the unit circle
    z_pole = np.linalg.eigvals(digital_loop(table1_loop("inner"),
                                            DigitalOptions(method=method)).linear().A)
    z_pole = z_pole[np.abs(z_pole) > 1.0]
    zeros = _d_zeros(method)
    assert np.all(np.abs(zeros) > 1.005)
    for z in z_pole:
        assert np.min(np.abs(zeros - z)) < 1.5e-3
    # ... far (relative to that) from the rotor's own sampled nutation pole
    nutation = -0.0117 * 2 * math.pi * 398.9 + 2j * math.pi * 398.9
    assert np.min(np.abs(np.exp(nutation * T) - z_pole)) > 5e-3


def test_tustin_keeps_d_zeros_inside_the_unit_circle():
    p = table1()
    T = p.electronics.sample_period_s
    zeros = _d_zeros("tustin")
    assert zeros.size == 2
    assert np.all(np.abs(zeros) < 1.0)
    # next to exp(s T) of the continuous zeros (the rotor's nutation, ~398.9 Hz)
    for z in zeros:
        assert abs(_angle_hz(z, T) - 398.9) < 10.0
        assert abs(abs(z) - math.exp(-0.0117 * 2 * math.pi * 398.9 * T)) < 1e-4


def _det_zero_near_nutation(lag_samples: float) -> complex:
    """The zero of det D(z) near 400 Hz for the tustin D with d12 delayed by
    ``lag_samples`` (Newton's method on det D)."""
    p = table1()
    T = p.electronics.sample_period_s
    block = discretize_block(inner_statespace(p), T, Method.TUSTIN,
                             table1_loop("inner").design.crossover_hz)
    n = block.A.shape[0]

    def det(z):
        m = block.C @ np.linalg.solve(z * np.eye(n) - block.A, block.B) + block.D
        return m[0, 0] * m[1, 1] - m[0, 1] * z ** (-lag_samples) * m[1, 0]

    z = np.exp((-0.0117 + 1j) * 2 * math.pi * 398.9 * T)
    for _ in range(30):
        step = 1e-9
        z = z - det(z) * step / (det(z + step) - det(z))
    assert abs(det(z)) < 1e-12
    return z


def test_one_sample_lag_moves_d_zeros_outside():
    """The mechanism of the zoh/matched finding: one sample of extra lag on d12 d21 (half
    a sample per element, as zoh adds) turns the tustin D's nutation zeros from |z| =
    0.9985 into |z| = 1.0065, where zoh's are (1.0064)."""
    assert abs(_det_zero_near_nutation(0.0)) < 0.999
    assert abs(_det_zero_near_nutation(1.0)) > 1.006
    zoh = _d_zeros("zoh")
    assert abs(abs(_det_zero_near_nutation(1.0)) - np.max(np.abs(zoh))) < 5e-4


def test_zoh_destabilisation_is_a_sampling_effect():
    """At 200 kHz the zoh-discretised D's zeros move back inside: stable again."""
    from mesg.loop import Loop, LoopOptions
    from mesg.params import params_from_mapping

    loop = Loop.build(params_from_mapping({"electronics": {"sample_rate_hz": 2e5}}),
                      LoopOptions("inner"))
    z = np.linalg.eigvals(digital_loop(loop, DigitalOptions(method="zoh")).linear().A)
    assert np.max(np.abs(z)) < 1.0


def test_matched_zpk_and_realisation_agree_on_d():
    """Sanity for the zero computation above: the matched D's elements realised by
    realize_siso keep their poles (exp(0) = 1 and exp(-C T/Je))."""
    p = table1()
    T = p.electronics.sample_period_s
    r = p.rotor
    from mesg.digital.discretize import Zpk
    d12 = matched_siso(Zpk(r.H / r.Je[1], np.array([-r.lam[0] / r.H]),
                           np.array([0.0, -r.C[1] / r.Je[1]])), T, 1267.0)
    A, _, _, _ = realize_siso(d12)
    assert np.allclose(np.sort(np.linalg.eigvals(A).real),
                       np.sort([math.exp(-r.C[1] / r.Je[1] * T), 1.0]), rtol=0, atol=1e-12)


def test_an_undamped_rotor_is_marginal_in_the_dsp_not_unstable():
    """C = 0 (so lambda = 0): D cancels an undamped precession, whose DSP poles sit on
    the unit circle to within rounding (|z| = 1 + 2e-16, ln|z|/T ~ 4e-12 rad/s): the
    verdict is marginal, as in continuous time, not unstable."""
    from mesg.params import params_from_mapping

    params = params_from_mapping({"rotor": {"C": 0.0}})
    loop = Loop.build(params, LoopOptions("inner", inner="seed"))
    report = digital_stability(loop)
    assert report.verdict == "marginal"
    assert abs(report.max_abs_z - 1.0) < 1e-12
