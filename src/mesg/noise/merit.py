"""The rate output's frequency-domain figures of merit: bandwidth, phase, coupling.

The rate response of axis x is the loop's rate_x -> rate_out_y (the gyroscopic torque of
a rate about x is rebalanced on y) and of axis y rate_y -> rate_out_x; each is
normalised by its value at :data:`~mesg.noise.propagate.SCALE_REF_HZ` (the scale
factor), so that the response is 0 dB and 0 deg there. The **-3 dB bandwidth** is the
first frequency above the reference where the normalised magnitude falls to 1/sqrt(2)
(bracketed on a log grid refined across every lightly damped pole, :func:`search_grid`,
then solved to 1e-9 relative by Brent's method on the exact response); a response that
does not fall that far below the grid's top (the Nyquist frequency of the DSP, 100 kHz
for the continuous model) has its bandwidth reported as that bound, flagged. The
**cross-axis coupling** is 20 log10 |rate_x -> rate_out_x| / |rate_x -> rate_out_y| at
the reference (the rate of one axis read on the other's output), the worse axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from mesg.digital.frf import frequency_response_z
from mesg.digital.model import W_COLUMNS, DigitalOptions, digital_loop
from mesg.guard import CONTINUOUS, DIGITAL, LoopStability, loop_stability
from mesg.loop.config import Loop
from mesg.loop.description import describe, pair
from mesg.noise.propagate import SCALE_REF_HZ, analysis_options

PHASE_AT_HZ = (10.0, 50.0, 100.0)
#: The continuous model's bandwidth search stops here, Hz.
CONTINUOUS_TOP_HZ = 1e5


@dataclass(frozen=True)
class RateResponse:
    """The rate output's frequency-domain figures of one loop in one domain.

    Attributes
    ----------
    domain : str
    scale_factor_mv_per_dps : ndarray, shape (2,)
        Axes x, y at the reference frequency.
    bandwidth_hz : ndarray, shape (2,)
        -3 dB bandwidth per axis (the search's top when ``bandwidth_bounded``).
    bandwidth_bounded : ndarray of bool, shape (2,)
        The response had not fallen by 3 dB at the search's top.
    phase_deg : dict of float to ndarray
        Phase of the normalised response at :data:`PHASE_AT_HZ` per axis, deg.
    peak_db : ndarray, shape (2,)
        The normalised response's largest magnitude between the reference and the
        bandwidth (0 when it only falls), dB.
    coupling_db : float
        Cross-axis coupling at the reference, the worse axis.
    stability : LoopStability
    """

    domain: str
    scale_factor_mv_per_dps: np.ndarray
    bandwidth_hz: np.ndarray
    bandwidth_bounded: np.ndarray
    phase_deg: dict[float, np.ndarray]
    peak_db: np.ndarray
    coupling_db: float
    stability: LoopStability


def _responder(loop: Loop, domain: str, options: DigitalOptions | None):
    """A function f (array, Hz) -> the 2x2 rate -> rate_out response, shape (n, 2, 2),
    the domain's top frequency, its stability and the loop's poles (rad/s; a digital
    pole z as ln(z) / T)."""
    if domain == CONTINUOUS:
        description = describe(loop)

        def respond(f):
            return description.frequency_response(np.atleast_1d(f), inputs=list(pair("rate")),
                                                  outputs=list(pair("rate_out")))
        poles = np.linalg.eigvals(description.statespace().A)
        return respond, CONTINUOUS_TOP_HZ, loop_stability(loop, None, CONTINUOUS), poles
    options = analysis_options(options)
    system = digital_loop(loop, options)
    linear = system.linear()
    rows = [system.outputs.index(name) for name in pair("rate_out")]
    cols = {name: W_COLUMNS[name] for name in pair("rate")}

    def respond(f):
        return frequency_response_z(linear, np.atleast_1d(np.asarray(f, dtype=float)), rows,
                                    cols)
    top = 0.999 * loop.plant.electronics.sample_rate_hz / 2
    z = np.linalg.eigvals(linear.A)
    with np.errstate(divide="ignore"):
        poles = np.log(z[z != 0]) / linear.period_s
    return respond, top, loop_stability(loop, options, DIGITAL), poles


def search_grid(poles: np.ndarray, top_hz: float) -> np.ndarray:
    """The bandwidth search's frequencies: 1200 log-spaced from the reference to the top,
    and 65 more across each lightly damped pole (damping < 0.2: +-8 half-power widths),
    so that a narrow notch or peak (the nutation's, 2.5 Hz wide on a 30,000 rpm rotor)
    is not stepped over."""
    grid = [np.geomspace(SCALE_REF_HZ, top_hz, 1200)]
    for p in poles:
        magnitude = abs(p)
        if not (np.isfinite(magnitude) and magnitude > 0):
            continue
        zeta, f_n = -p.real / magnitude, magnitude / (2 * math.pi)
        if 0 <= zeta < 0.2 and SCALE_REF_HZ < f_n < top_hz:
            grid.append(f_n * (1 + max(zeta, 1e-6) * np.linspace(-8, 8, 65)))
    f = np.unique(np.concatenate(grid))
    return f[(f >= SCALE_REF_HZ) & (f <= top_hz)]


def rate_response(loop: Loop, domain: str = DIGITAL, options: DigitalOptions | None = None
                  ) -> RateResponse:
    """The rate output's bandwidth, phase, scale factor and coupling (module docstring).

    Parameters
    ----------
    loop : Loop
    domain : {"digital", "continuous"}
    options : DigitalOptions, optional
        The DSP's method and prewarp (digital).

    Returns
    -------
    RateResponse
    """
    from mesg.errors import ConfigurationError

    if domain not in (CONTINUOUS, DIGITAL):
        raise ConfigurationError(f"domain = {domain!r}: expected continuous or digital")
    respond, top, status, poles = _responder(loop, domain, options)
    ref = respond([SCALE_REF_HZ])[0]
    # (row, column) of each axis's sensing path: x is rate_x -> rate_out_y
    sensing = ((1, 0), (0, 1))
    grid = search_grid(poles, top)
    with np.errstate(all="ignore"):
        h = respond(grid)
    bandwidth, bounded, peak = np.empty(2), np.zeros(2, dtype=bool), np.zeros(2)
    for axis, (r, c) in enumerate(sensing):
        normalised = np.abs(h[:, r, c] / ref[r, c])
        below = np.flatnonzero(normalised < 1 / math.sqrt(2))
        if below.size == 0:
            bandwidth[axis], bounded[axis] = top, True
            peak[axis] = 20 * math.log10(max(float(np.max(normalised)), 1.0))
            continue
        k = int(below[0])

        def excess(f, r=r, c=c):
            return abs(respond([f])[0][r, c] / ref[r, c]) - 1 / math.sqrt(2)
        bandwidth[axis] = brentq(excess, grid[k - 1], grid[k], xtol=1e-12, rtol=1e-9) \
            if k > 0 else grid[0]
        peak[axis] = 20 * math.log10(max(float(np.max(normalised[:k + 1])), 1.0))
    phase = {}
    at = respond(np.array(PHASE_AT_HZ))
    for i, f in enumerate(PHASE_AT_HZ):
        phase[f] = np.array([math.degrees(np.angle(at[i, r, c] / ref[r, c]))
                             for r, c in sensing])
    coupling = max(20 * math.log10(abs(ref[1 - r, c]) / abs(ref[r, c])) for r, c in sensing)
    sf = np.array([abs(ref[r, c]) for r, c in sensing]) * 1e3 / math.degrees(1.0)
    return RateResponse(domain, sf, bandwidth, bounded, phase, peak, float(coupling), status)
