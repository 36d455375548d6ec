"""Deterministic disturbances: how far each tone shows in the rate output, and what it
does to the hidden nutation mode.

Each tone of :class:`mesg.noise.sources.Disturbances` is a phasor on one loop input of
the continuous loop with the noise points (:func:`mesg.noise.inputs.noise_description`):

* rotor imbalance at 1x and 2x the spin frequency: a torque rotating forward with the
  rotor, T = A (cos w t, sin w t), the phasor A (1, -j) on ``torque_noise``;
* motor ripple at ``ripple_harmonic`` x spin: a case-fixed torque A (1, 0);
* angular vibration: a case rate about x, (1, 0) x amplitude on ``rate``.

The steady response at the tone's frequency comes from the closed loop's state space
(x = (jw I - A)^-1 B u), split into its modes: the share of the **nutation mode** (the
closed-loop pole pair nearest the free rotor's nutation pole, about H/Je, among those with
at least :data:`ROTOR_SHARE` of their participation in the rotor's states; O's own poles
at the nutation lie outside the feedback and have none) in the tilt and in the rate
output (a modal share, which can exceed the total where modes cancel). D cancels that
mode in the rate's transfer functions; with the
seed's D (Eq. 7) it keeps the free rotor's damping (about 0.01) — a 2x imbalance tone on
a rotor with Jz = 2 Je falls right on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig

from mesg.guard import CONTINUOUS, LoopStability, loop_stability
from mesg.loop.config import Loop
from mesg.loop.description import pair
from mesg.noise.propagate import RAD_S_TO_DPH, continuous_scale_factor
from mesg.noise.sources import Disturbances
from mesg.stability import rotor_modes

#: Smallest share of a mode's participation in the rotor's states for it to count as the
#: rotor's nutation (the damped D spreads it over its own states: 0.10 on Table 1; the
#: seed's D: 0.17).
ROTOR_SHARE = 0.05


@dataclass(frozen=True)
class Tone:
    """One disturbance tone.

    Attributes
    ----------
    name : str
    frequency_hz : float
    amplitude : float
        N m (torques) or deg/s (vibration).
    unit : str
    rate_out_v : ndarray, shape (2,)
        Amplitude at rate_out_x, rate_out_y, V.
    rate_equivalent_dph : ndarray, shape (2,)
        The same as a rate (over the scale factor at 1 Hz), deg/h.
    tilt_rad : ndarray, shape (2,)
        The rotor's tilt amplitude, x and y, rad.
    nutation_tilt_rad : float
        The nutation mode's share of the tilt (larger axis), rad.
    nutation_rate_out_v : float
        Its share of the rate output (larger axis), V.
    """

    name: str
    frequency_hz: float
    amplitude: float
    unit: str
    rate_out_v: np.ndarray
    rate_equivalent_dph: np.ndarray
    tilt_rad: np.ndarray
    nutation_tilt_rad: float
    nutation_rate_out_v: float


@dataclass(frozen=True)
class DisturbanceReport:
    """Every tone's response, with the nutation mode they were split on."""

    tones: tuple[Tone, ...]
    nutation_hz: float
    nutation_damping: float
    scale_factor: np.ndarray
    stability: LoopStability


def tones_of(loop: Loop, disturbances: Disturbances) -> tuple[tuple[str, float, float, str,
                                                                    str, np.ndarray], ...]:
    """(name, Hz, amplitude, unit, input pair, phasor per unit) of each tone that is on."""
    spin_hz = loop.plant.rotor.spin_rpm / 60.0
    d = disturbances
    rotating = np.array([1.0, -1.0j])
    fixed = np.array([1.0, 0.0j])
    table = (("imbalance_1x", spin_hz, d.imbalance_1x_nm, "N m", "torque_noise", rotating),
             ("imbalance_2x", 2 * spin_hz, d.imbalance_2x_nm, "N m", "torque_noise", rotating),
             ("motor_ripple", d.ripple_harmonic * spin_hz, d.ripple_nm, "N m", "torque_noise",
              fixed),
             ("vibration", d.vibration_hz, d.vibration_dps, "deg/s", "rate", fixed))
    return tuple(t for t in table if t[2] > 0)


def disturbance_responses(loop: Loop, disturbances: Disturbances) -> DisturbanceReport:
    """The steady response of the continuous loop to each tone (module docstring).

    Parameters
    ----------
    loop : Loop
    disturbances : Disturbances

    Returns
    -------
    DisturbanceReport
        Its ``stability`` says whether these steady amplitudes exist (an unstable loop
        has none: they are flagged, not refused).
    """
    from mesg.noise.inputs import noise_description

    description = noise_description(loop, ("torque",))
    outputs = pair("rate_out") + pair("pos")
    inputs = pair("torque_noise") + pair("rate")
    model = description.statespace(description.inputs, outputs)
    columns = [description.inputs.index(name) for name in inputs]
    A, B, C, D = model.A, model.B[:, columns], model.C, model.D[:, columns]
    values, left, right = eig(A, left=True, right=True)
    weights = np.abs(left.conj() * right)
    weights /= weights.sum(axis=0, keepdims=True)
    rotor = np.array([s.startswith("rotor.") for s in model.states])
    share = weights[rotor].sum(axis=0)
    free = rotor_modes(loop)["rotor nutation"]
    target = complex(free[np.argmax(free.imag)])
    candidates = [i for i in range(values.size)
                  if values[i].imag > 0 and share[i] >= ROTOR_SHARE]
    nut = min(candidates, key=lambda i: abs(values[i] - target)) if candidates else None
    ks = np.asarray(loop.plant.electronics.Ks, dtype=float)
    sf = continuous_scale_factor(description)
    tones = []
    for name, hz, amplitude, unit, where, phasor in tones_of(loop, disturbances):
        u = np.zeros(len(inputs), dtype=complex)
        scale = math.radians(amplitude) if unit == "deg/s" else amplitude
        start = 0 if where == "torque_noise" else 2
        u[start:start + 2] = phasor * scale
        s = 2j * math.pi * hz
        x = np.linalg.solve(s * np.eye(A.shape[0]) - A, B @ u)
        y = C @ x + D @ u
        if nut is None:
            mode_tilt, mode_rate = math.nan, math.nan
        else:
            mode = np.zeros(A.shape[0], dtype=complex)
            for i in (nut, int(np.argmin(np.abs(values - np.conj(values[nut]))))):
                w, v = left[:, i], right[:, i]
                mode += v * (w.conj() @ (B @ u)) / (w.conj() @ v) / (s - values[i])
            part = C @ mode
            mode_tilt = float(np.max(np.abs(part[2:]) / ks))
            mode_rate = float(np.max(np.abs(part[:2])))
        rate = np.abs(y[:2])
        tones.append(Tone(name, hz, amplitude, unit, rate,
                          rate / sf * RAD_S_TO_DPH, np.abs(y[2:]) / ks, mode_tilt, mode_rate))
    if nut is None:
        nut_hz, nut_zeta = math.nan, math.nan
    else:
        nut_hz = abs(values[nut]) / (2 * math.pi)
        nut_zeta = float(-values[nut].real / abs(values[nut]))
    return DisturbanceReport(tuple(tones), nut_hz, nut_zeta, sf,
                             loop_stability(loop, None, CONTINUOUS))

