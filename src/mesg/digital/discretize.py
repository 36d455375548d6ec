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
  one to z = -1, and the gain is matched at w0 (not at DC, where D's integrator makes
  it infinite). Element by element, so O's four transfer functions are realised
  separately.

D's pole at s = 0 (seed Eq. 7) is an integrator in every method: ``zoh`` and ``tustin``
give z = 1 to rounding through expm/solve, which is then set to exactly 1 so that the
DSP integrates without a spurious leak or drift; ``matched`` maps it to exp(0) = 1
exactly.

The analog plant (rotor, torquer, pick-off, amplifier) is sampled exactly: the DAC
holds its command for a period but updates ``compute_delay_samples`` after the sample
instant, so each period sees the previous command for tau = d T and the new one for
T - tau (Van Loan's matrix exponentials); the case rate enters with first-order hold
(piecewise linear between samples), which makes a ramp exact and the angular
acceleration piecewise constant, consistent with the rate profile.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm
from scipy.signal import cont2discrete

from mesg.lti import StateSpaceBlock


class Method(enum.StrEnum):
    """Discretisation method of the DSP blocks."""

    TUSTIN = "tustin"
    ZOH = "zoh"
    MATCHED = "matched"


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
    integrators = np.flatnonzero(~np.any(block.A, axis=1))
    if method is Method.ZOH:
        A, B, C, D, _ = cont2discrete((block.A, block.B, block.C, block.D), period_s, "zoh")
    elif method is Method.TUSTIN:
        w0 = 2 * math.pi * prewarp_hz
        if not 0 < w0 * period_s < math.pi:
            raise ValueError(f"prewarp frequency {prewarp_hz:g} Hz must lie between 0 and "
                             f"the Nyquist frequency {0.5 / period_s:g} Hz")
        warped = 2.0 * math.tan(w0 * period_s / 2.0) / w0
        A, B, C, D, _ = cont2discrete((block.A, block.B, block.C, block.D), warped,
                                      "bilinear")
    else:
        raise ValueError(f"discretize_block: method {method.value!r} needs transfer "
                         "functions; use matched_siso")
    A = np.array(A)
    for i in integrators:
        # The continuous row was zero (a pure integrator state): its discrete row is
        # e_i + (terms from the states it integrates); keep z = 1 exact.
        A[i, i] = 1.0
    return StateSpaceBlock(A, np.array(B), np.array(C), np.array(D), block.inputs,
                           block.outputs, block.states)


@dataclass(frozen=True)
class Zpk:
    """gain * prod(s - zeros) / prod(s - poles) (or the same in z)."""

    gain: float
    zeros: np.ndarray
    poles: np.ndarray

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=complex)
        value = np.full(x.shape, self.gain, dtype=complex)
        for z in self.zeros:
            value = value * (x - z)
        for p in self.poles:
            value = value / (x - p)
        return value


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
    return Zpk(float(gain.real), zeros, poles)


def realize_siso(h: Zpk) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A real state space of a proper SISO discrete Zpk with conjugate-closed roots,
    as a cascade of real first- and second-order sections (well scaled)."""
    from scipy.signal import zpk2ss

    A, B, C, D = zpk2ss(h.zeros, h.poles, h.gain)
    return np.real(A), np.real(B), np.real(C), np.real(D)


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
        raise ValueError(f"DAC update delay {delay_s:g} s must lie in [0, {period_s:g}) s")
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
