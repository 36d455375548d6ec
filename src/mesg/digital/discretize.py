"""Discretisation of the DSP's blocks and exact sampling of the analog plant.

DSP blocks (Gc, D, O; the stiffness compensation is a gain and needs none) are
continuous designs turned into difference equations by one of three methods:

* ``tustin`` (default): bilinear transform prewarped at a stated frequency (the
  design's crossover), s = w0/tan(w0 T/2) (z - 1)/(z + 1). It maps the left half-plane
  onto the unit disc, keeps the block's phase exact at w0 and is the usual choice for
  emulating a controller designed in continuous time; realised as scipy's bilinear
  transform with the period T' = 2 tan(w0 T/2)/w0, which is the same map.
* ``zoh``: step invariance (exact for a held input, a half-sample lag for a controller).
* ``matched``: every pole and finite zero p maps to exp(p T), each zero at infinity but
  one to z = -1, and the gain's magnitude is matched at w0 (not at DC, where D's
  integrator makes it infinite). Element by element, so O's four transfer functions
  are realised separately, each as a cascade of first- and second-order sections.

D's pole at s = 0 (seed Eq. 7) is an integrator in every method, and stays exactly at
z = 1 so that the DSP integrates without a spurious leak or drift: D's realisation is
upper triangular with the integrator first (:func:`mesg.blocks.decouplers.inner_statespace`),
so ``zoh`` (expm) and ``tustin`` (solve) give exactly 1 on its diagonal, and
``matched`` maps it to exp(0) = 1, kept exact by the sectioned realisation
(:func:`realize_siso`); the tests check all three.

The analog plant (rotor, torquer, pick-off, amplifier) is sampled exactly: the DAC
holds its command for a period but updates ``compute_delay_samples`` after the sample
instant, so each period sees the previous command for tau = d T and the new one for
T - tau (Van Loan's matrix exponentials); the case rate enters with first-order hold
(piecewise linear between samples), which makes a ramp exact and the angular
acceleration piecewise constant, consistent with the rate profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve

from mesg.choices import Method
from mesg.errors import ConfigurationError
from mesg.lti import StateSpaceBlock, Zpk


def _zoh(A, B, C, D, dt):
    """Step invariance, as scipy.signal.cont2discrete(..., "zoh") computes it (the same
    operations, so the same bits) without importing scipy.signal (0.6 s)."""
    n, m = A.shape[0], B.shape[1]
    em = np.vstack((np.hstack((A, B)), np.zeros((m, n + m))))
    ms = expm(dt * em)[:n, :]
    return ms[:, :n], ms[:, n:], C, D


def _bilinear(A, B, C, D, dt):
    """The bilinear transform, as scipy.signal.cont2discrete(..., "bilinear") computes it
    (its generalised bilinear transform with alpha = 1/2, the same operations)."""
    alpha = 0.5
    ima = np.eye(A.shape[0]) - alpha * dt * A
    ad = solve(ima, np.eye(A.shape[0]) + (1.0 - alpha) * dt * A)
    bd = solve(ima, dt * B)
    cd = solve(ima.transpose(), C.transpose()).transpose()
    return ad, bd, cd, D + alpha * np.dot(C, bd)


def discretize_block(block: StateSpaceBlock, period_s: float, method: Method,
                     prewarp_hz: float) -> StateSpaceBlock:
    """A continuous DSP block as a difference equation x[k+1] = A x[k] + B u[k],
    y[k] = C x[k] + D u[k] (same names).

    Parameters
    ----------
    block : StateSpaceBlock
    period_s : float
    method : Method
        ``zoh`` or ``tustin``; ``matched`` works on transfer functions, see
        :func:`matched_siso`.
    prewarp_hz : float
        Prewarping frequency of ``tustin``.
    """
    if block.A.shape[0] == 0:
        return block
    if method is Method.ZOH:
        A, B, C, D = _zoh(block.A, block.B, block.C, block.D, period_s)
    elif method is Method.TUSTIN:
        w0 = 2 * math.pi * prewarp_hz
        if not 0 < w0 * period_s < math.pi:
            raise ConfigurationError(f"prewarp frequency {prewarp_hz:g} Hz must lie between 0 and "
                             f"the Nyquist frequency {0.5 / period_s:g} Hz")
        warped = 2.0 * math.tan(w0 * period_s / 2.0) / w0
        A, B, C, D = _bilinear(block.A, block.B, block.C, block.D, warped)
    else:
        raise ConfigurationError(f"discretize_block: method {method.value!r} needs transfer "
                         "functions; use matched_siso")
    return StateSpaceBlock(np.array(A), np.array(B), np.array(C), np.array(D), block.inputs,
                           block.outputs, block.states)


def matched_siso(h: Zpk, period_s: float, match_hz: float) -> Zpk:
    """Matched pole-zero discretisation of a proper SISO transfer function.

    Poles and finite zeros map to exp(root T); of the n_p - n_z zeros at infinity all
    but one map to z = -1 (one is kept at infinity so the result stays strictly proper
    when ``h`` is, i.e. a one-sample computational lag is not added); the gain is
    matched at ``match_hz``.
    """
    zeros = np.exp(np.asarray(h.zeros, dtype=complex) * period_s)
    poles = np.exp(np.asarray(h.poles, dtype=complex) * period_s)
    excess = poles.size - zeros.size
    if excess > 1:
        zeros = np.concatenate([zeros, -np.ones(excess - 1)])
    s0 = 2j * math.pi * match_hz
    z0 = np.exp(s0 * period_s)
    unit = Zpk(1.0, zeros, poles)
    gain = h(np.array([s0]))[0] / unit(np.array([z0]))[0]
    # The map is real: match |H| at w0 with the sign the phase is closest to.
    return Zpk(float(np.copysign(abs(gain), gain.real)), zeros, poles)


def _split_roots(roots: np.ndarray) -> tuple[list[float], list[complex]]:
    """Real roots, and one of each conjugate pair (positive imaginary part)."""
    real, pairs = [], []
    for r in np.asarray(roots, dtype=complex):
        if abs(r.imag) <= 1e-12 * max(1.0, abs(r)):
            real.append(float(r.real))
        elif r.imag > 0:
            pairs.append(complex(r))
    return real, pairs


def series(first, second):
    """The cascade first -> second of two (A, B, C, D) SISO realisations."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1], A[n1:, n1:], A[n1:, :n1] = A1, A2, B2 @ C1
    return A, np.vstack([B1, B2 @ D1]), np.hstack([D2 @ C1, C2]), D2 @ D1


def realize_siso(h: Zpk) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A real state space of a proper SISO Zpk with conjugate-closed roots, as a cascade
    of first-order sections (real poles) and second-order sections in modal form
    [[sigma, omega], [-omega, sigma]] (complex pairs).

    Each section's poles are its A block's exact eigenvalues, so clustered poles near
    z = 1 (O's precession pair, D's integrator at exactly 1) keep machine accuracy,
    which a companion-form realisation of the product polynomial does not.
    """
    real_p, pair_p = _split_roots(h.poles)
    real_z, pair_z = _split_roots(h.zeros)
    if len(h.zeros) > len(h.poles):
        raise ConfigurationError("realize_siso: improper transfer function (more zeros than "
                                 "poles)")
    sections = []
    for p in pair_p:
        sigma, omega = p.real, p.imag
        if pair_z:
            z = pair_z.pop(0)
            c1, c0, degree = -2 * z.real, abs(z) ** 2, 2
        elif len(real_z) >= 2:
            z1, z2 = real_z.pop(0), real_z.pop(0)
            c1, c0, degree = -(z1 + z2), z1 * z2, 2
        elif real_z:
            c1, c0, degree = 1.0, -real_z.pop(0), 1
        else:
            c1, c0, degree = 0.0, 1.0, 0
        a1, a0 = -2 * sigma, sigma**2 + omega**2
        if degree == 2:  # 1 + ((c1 - a1) z + (c0 - a0)) / den
            n1, n0, d = c1 - a1, c0 - a0, 1.0
        else:
            n1, n0, d = (c1, c0, 0.0) if degree == 1 else (0.0, c0, 0.0)
        A = np.array([[sigma, omega], [-omega, sigma]])
        B = np.array([[0.0], [1.0]])
        C = np.array([[(n0 + n1 * sigma) / omega, n1]])
        sections.append((A, B, C, np.array([[d]])))
    leftover_z = real_z + [w for z in pair_z for w in (z, z.conjugate())]
    if any(isinstance(z, complex) for z in leftover_z):
        raise ConfigurationError(
            "method 'matched': a transfer function with complex zeros but real poles (e.g. "
            "an explicit [controller] num/den) cannot be realised in sections here; use "
            "method 'tustin' or 'zoh'")
    for p in real_p:
        A, B = np.array([[p]]), np.array([[1.0]])
        if leftover_z:
            zr = leftover_z.pop(0)
            sections.append((A, B, np.array([[p - zr]]), np.array([[1.0]])))
        else:
            sections.append((A, B, np.array([[1.0]]), np.array([[0.0]])))
    system = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[float(h.gain)]]))
    for section in sections:
        system = series(system, section)
    return system


@dataclass(frozen=True)
class SampledPlant:
    """The analog plant sampled exactly, with the DAC update delayed by tau.

    x[k+1] = Phi x[k] + G_new v[k] + G_old v[k-1] + G_rate0 Omega[k]
             + G_rate1 (Omega[k+1] - Omega[k])
    theta[k] = C x[k]
    """

    Phi: np.ndarray
    G_new: np.ndarray
    G_old: np.ndarray
    G_rate0: np.ndarray
    G_rate1: np.ndarray
    C: np.ndarray
    states: tuple[str, ...]


def _integrals(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    """(exp(A h), int_0^h exp(A s) ds B, int_0^h exp(A s) (h - s)/h ds B)."""
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A * h
    M[:n, n:n + m] = B * h
    M[n:n + m, n + m:] = np.eye(m)
    E = expm(M)
    return E[:n, :n], E[:n, n:n + m], E[:n, n + m:]


def sample_plant(A: np.ndarray, B_drive: np.ndarray, B_rate: np.ndarray, C: np.ndarray,
                 states: tuple[str, ...], period_s: float, delay_s: float) -> SampledPlant:
    """Exact discretisation of dx/dt = A x + B_drive v(t) + B_rate Omega(t).

    Parameters
    ----------
    A, B_drive, B_rate, C : ndarray
        The continuous plant with the DAC voltage v and the case rate Omega as inputs.
    states : tuple of str
    period_s : float
    delay_s : float
        DAC update delay within the period, 0 <= delay_s < period_s.
    """
    if not 0.0 <= delay_s < period_s:
        raise ConfigurationError(f"DAC update delay {delay_s:g} s must lie in [0, {period_s:g}) s")
    T, tau = period_s, delay_s
    Phi, G_full, _ = _integrals(A, B_drive, T)
    Phi_late, G_late, _ = _integrals(A, B_drive, T - tau)
    _, G_early, _ = _integrals(A, B_drive, tau) if tau > 0 else (None, np.zeros_like(G_full),
                                                                 None)
    G_new = G_late
    G_old = Phi_late @ G_early
    # First-order hold: Omega(t_k + s) = Omega[k] + (s/T) (Omega[k+1] - Omega[k]).
    # int_0^T e^{A (T - s)} B ds = G0;  int_0^T e^{A (T - s)} (s/T) ds B
    # = int_0^T e^{A u} (T - u)/T du B = G_ramp.
    _, G0, G_ramp = _integrals(A, B_rate, T)
    return SampledPlant(Phi, G_new, G_old, G0, G_ramp, C, states)
