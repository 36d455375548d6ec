"""Stability of the digital loop from its discrete closed-loop eigenvalues, and its
exact sampled-data margins.

The verdict uses every eigenvalue z of the linear discrete loop (ideal ADC,
unsaturated DAC): stable when all lie inside the unit circle. Each is reported with its
s-plane equivalent ln(z)/T, so frequencies and damping ratios read as in continuous
time, and labelled like the continuous poles (:func:`mesg.stability.classify_poles`).

The margins are exact for the sampled loop (no delay approximation): the loop is broken
at the controller output inside the DSP, L(z) = -(u_in -> u_loop), evaluated on
z = exp(j 2 pi f T) up to the Nyquist frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesg.digital.frf import frequency_response_z
from mesg.digital.model import (
    W_COLUMNS,
    W_NAMES,
    DigitalOptions,
    digital_loop,
    digital_return_ratio_system,
)
from mesg.loop.config import Loop
from mesg.lti import (
    DiskMargin,
    SisoMargins,
    StateSpaceBlock,
    disk_margin,
    loop_at_a_time,
    siso_margins,
)
from mesg.stability import Pole, classify_poles, rotor_modes, verdict

_W_GROUPS = {"rate": [*W_COLUMNS["rate_x"], *W_COLUMNS["rate_y"]],
             "excite": [*W_COLUMNS["excite_x"], *W_COLUMNS["excite_y"]]}


@dataclass(frozen=True)
class DigitalStabilityReport:
    """Discrete poles, verdict and exact sampled-data margins."""

    poles: tuple[Pole, ...]
    verdict: str
    max_abs_z: float
    axes: tuple[tuple[str, SisoMargins], ...]
    disk: DiskMargin
    method: str
    sample_rate_hz: float

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"


def digital_poles(loop: Loop, options: DigitalOptions | None = None) -> tuple[Pole, ...]:
    """Every eigenvalue of the linear digital loop, labelled (see the module docstring)."""
    linear = digital_loop(loop, options or DigitalOptions()).linear()
    model = StateSpaceBlock(linear.A, linear.B, linear.C, linear.D,
                            tuple(f"w{i}" for i in range(linear.B.shape[1])),
                            tuple(f"y{i}" for i in range(linear.C.shape[0])), linear.states)
    return classify_poles(model, rotor_modes(loop), period_s=linear.period_s,
                          input_groups=_W_GROUPS)


def digital_stability(loop: Loop, options: DigitalOptions | None = None,
                      points: int = 4000) -> DigitalStabilityReport:
    """Poles, verdict and margins of the digital implementation of ``loop``."""
    options = options or DigitalOptions()
    poles = digital_poles(loop, options)
    state, _ = verdict(poles)
    max_abs_z = max(abs(p.z) for p in poles if not p.exogenous)
    broken = digital_return_ratio_system(loop, options)
    fs = loop.plant.electronics.sample_rate_hz
    n_w = len(W_NAMES)  # the broken loop's u_x, u_y follow the loop inputs
    cols = {"u_x": (n_w,), "u_y": (n_w + 1,)}
    rows = [broken.C.shape[0] - 2, broken.C.shape[0] - 1]

    def ratio(f_hz: np.ndarray) -> np.ndarray:
        return -frequency_response_z(broken, f_hz, rows, cols)

    def axis_loop(index: int):
        return lambda s: loop_at_a_time(ratio(np.abs(s) / (2 * np.pi)), index)

    band = (1e-2, fs / 2)
    axes = tuple((axis, siso_margins(axis_loop(i), *band, points, period_s=1.0 / fs))
                 for i, axis in enumerate("xy"))
    f = np.geomspace(*band, points)
    return DigitalStabilityReport(poles, state, float(max_abs_z), axes,
                                  disk_margin(f, ratio(f)), options.method.value, fs)
