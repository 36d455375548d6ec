"""The rate output's frequency-domain figures of merit: bandwidth, notches, phase, coupling.

The rate response of axis x is the loop's rate_x -> rate_out_y (the gyroscopic torque of
a rate about x is rebalanced on y) and of axis y rate_y -> rate_out_x; each is
normalised by its value at :data:`~mesg.noise.propagate.SCALE_REF_HZ` (the scale
factor), so that the response is 0 dB and 0 deg there. Its -3 dB points are found on a
log grid refined across every lightly damped pole and zero of the path
(:func:`search_grid`) and solved to 1e-9 relative by Brent's method on the exact
response (:func:`band_edges`):

* the **-3 dB bandwidth** is the frequency above which the normalised magnitude stays
  below 1/sqrt(2) up to the grid's top (the Nyquist frequency of the DSP, 100 kHz for
  the continuous model): the last downward crossing. A response still above -3 dB at
  the top has its bandwidth reported as that bound, flagged;
* a **notch** is a dip below -3 dB beneath the bandwidth that recovers: its centre (the
  minimum, by bounded Brent), depth (the normalised magnitude there, dB) and -3 dB
  edges. A dip counts as a notch only when it is narrow, at most
  :data:`NOTCH_MAX_WIDTH` of its centre frequency wide (quality factor 10 or more): a
  wider dip is a loss of the rate signal, so the bandwidth ends at its lower edge and
  the bands above it where the response comes back above -3 dB are reported as
  ``regained``. A notch whose -3 dB band, widened by its own width on either side, holds
  the free rotor's nutation frequency is named the nutation (on the seed's full loop
  the outer decoupler O(s) carries the nutation poles outside the feedback, and the
  rate response dips there by 4.7 dB, 6.5 dB in the DSP);
* the **peak** is the normalised response's largest magnitude between the reference and
  the bandwidth (0 dB at the reference when it only falls), refined by bounded Brent;
* the **flat band** ends at the first -3 dB crossing (the lower edge of the first notch,
  or the bandwidth): the response is within 3 dB of its reference value below it, so
  the loop's own dynamics start there (the noise analysis fits the IEEE 952 model only
  well above it).

The **cross-axis coupling** is 20 log10 |rate_x -> rate_out_x| / |rate_x -> rate_out_y| at
the reference (the rate of one axis read on the other's output), the worse axis.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from scipy.optimize import brentq, minimize_scalar

from mesg.digital.frf import frequency_response_z
from mesg.digital.model import W_COLUMNS, DigitalOptions, digital_loop
from mesg.guard import CONTINUOUS, DIGITAL, LoopStability, loop_stability
from mesg.loop.config import Loop
from mesg.loop.description import describe, pair
from mesg.noise.propagate import SCALE_REF_HZ, analysis_options

PHASE_AT_HZ = (10.0, 50.0, 100.0)
#: The continuous model's bandwidth search stops here, Hz.
CONTINUOUS_TOP_HZ = 1e5
HALF_POWER = 1 / math.sqrt(2)
#: A dip below -3 dB is a notch when its -3 dB width is at most this fraction of its
#: centre frequency (the nutation's is 1.2 % on Table 1, 0.26 % on a 30,000 rpm rotor).
NOTCH_MAX_WIDTH = 0.1
#: The poles and zeros :func:`search_grid` refines across: damping below this.
LIGHT_DAMPING = 0.2
#: (row, column) of each axis's sensing path in the 2x2 rate -> rate_out response: x is
#: rate_x -> rate_out_y.
SENSING_PATHS = ((1, 0), (0, 1))


@dataclass(frozen=True)
class Notch:
    """A narrow dip of the normalised rate response below -3 dB.

    Attributes
    ----------
    centre_hz : float
        Where the response is smallest.
    depth_db : float
        The normalised response there, dB re its value at the reference (< -3.01).
    lower_hz, upper_hz : float
        Its -3 dB edges.
    origin : str
        ``"nutation"`` when it is the rotor's nutation, else ``""``.
    """

    centre_hz: float
    depth_db: float
    lower_hz: float
    upper_hz: float
    origin: str = ""

    @property
    def width_hz(self) -> float:
        """The -3 dB width, Hz."""
        return self.upper_hz - self.lower_hz


@dataclass(frozen=True)
class BandEdges:
    """The -3 dB features of one normalised response (module docstring).

    Attributes
    ----------
    bandwidth_hz : float
        The last downward -3 dB crossing (the top when ``bounded``).
    bounded : bool
        The response had not fallen by 3 dB at the search's top.
    flat_to_hz : float
        The first -3 dB crossing (the top when there is none).
    peak_db, peak_hz : float
        The largest normalised magnitude between the reference and the bandwidth (0 dB
        at the reference when it only falls).
    notches : tuple of Notch
        Ascending in frequency, all below the bandwidth.
    regained : tuple of (float, float)
        Bands above the bandwidth where the response is back above -3 dB after a dip
        too wide to be a notch (lower, upper edge, Hz; the upper edge is the top when it
        does not fall again).
    """

    bandwidth_hz: float
    bounded: bool
    flat_to_hz: float
    peak_db: float
    peak_hz: float
    notches: tuple[Notch, ...] = ()
    regained: tuple[tuple[float, float], ...] = ()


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
    edges : tuple of BandEdges
        Per axis: the bandwidth, flat band, peak, notches and regained bands.
    nutation_hz : float
        The free rotor's nutation frequency (about H / Je), which names a notch.
    top_hz : float
        The search's top.
    """

    domain: str
    scale_factor_mv_per_dps: np.ndarray
    bandwidth_hz: np.ndarray
    bandwidth_bounded: np.ndarray
    phase_deg: dict[float, np.ndarray]
    peak_db: np.ndarray
    coupling_db: float
    stability: LoopStability
    edges: tuple[BandEdges, BandEdges]
    nutation_hz: float
    top_hz: float

    @property
    def flat_to_hz(self) -> np.ndarray:
        """The first -3 dB crossing per axis, Hz, shape (2,)."""
        return np.array([e.flat_to_hz for e in self.edges])

    @property
    def peak_hz(self) -> np.ndarray:
        """Where :attr:`peak_db` is, per axis, Hz."""
        return np.array([e.peak_hz for e in self.edges])

    @property
    def notches(self) -> tuple[tuple[Notch, ...], tuple[Notch, ...]]:
        """The notches below the bandwidth, per axis."""
        return tuple(e.notches for e in self.edges)


def _siso_zeros(A, b, c, d, b_next=None, d_next=None) -> np.ndarray:
    """Finite invariant zeros of x' = A x + (b + lam b_next) u, y = c x + (d + lam d_next) u
    (continuous: lam = s and no ``*_next``; discrete: lam = z, the input entering at k
    and k + 1), the generalised eigenvalues of the Rosenbrock pencil."""
    n = A.shape[0]
    b, c = b.reshape(n, 1), c.reshape(1, n)
    b_next = np.zeros((n, 1)) if b_next is None else b_next.reshape(n, 1)
    d_next = 0.0 if d_next is None else d_next
    pencil = np.block([[A, b], [c, np.array([[d]])]])
    mass = np.block([[np.eye(n), -b_next], [np.zeros((1, n)), -np.array([[d_next]])]])
    with np.errstate(all="ignore"):
        values = scipy.linalg.eigvals(pencil, mass)
    return values[np.isfinite(values)]


@dataclass(frozen=True)
class _Domain:
    respond: Callable[[np.ndarray], np.ndarray]
    top_hz: float
    stability: LoopStability
    #: Poles and the sensing paths' zeros, rad/s (a digital root z as ln(z) / T).
    roots: np.ndarray


def _domain(loop: Loop, domain: str, options: DigitalOptions | None) -> _Domain:
    """The 2x2 rate -> rate_out response f (array, Hz) -> (n, 2, 2), the domain's top
    frequency, its stability and the roots the search grid refines across."""
    if domain == CONTINUOUS:
        description = describe(loop)
        outputs = list(pair("rate_out"))

        def respond(f):
            return description.frequency_response(np.atleast_1d(f), inputs=list(pair("rate")),
                                                  outputs=outputs)
        model = description.statespace(outputs=outputs)
        columns = [description.inputs.index(name) for name in pair("rate")]
        zeros = [_siso_zeros(model.A, model.B[:, columns[c]], model.C[r], model.D[r, columns[c]])
                 for r, c in SENSING_PATHS]
        roots = np.concatenate([np.linalg.eigvals(model.A), *zeros])
        return _Domain(respond, CONTINUOUS_TOP_HZ, loop_stability(loop, None, CONTINUOUS),
                       roots)
    options = analysis_options(options)
    system = digital_loop(loop, options)
    linear = system.linear()
    rows = [system.outputs.index(name) for name in pair("rate_out")]
    cols = {name: W_COLUMNS[name] for name in pair("rate")}

    def respond(f):
        return frequency_response_z(linear, np.atleast_1d(np.asarray(f, dtype=float)), rows,
                                    cols)
    z = [np.linalg.eigvals(linear.A)]
    for r, c in SENSING_PATHS:
        now, *later = cols[pair("rate")[c]]
        if len(later) <= 1:   # an input at k and k + 1: a linear pencil in z
            nxt = later[0] if later else None
            z.append(_siso_zeros(
                linear.A, linear.B[:, now], linear.C[rows[r]], linear.D[rows[r], now],
                None if nxt is None else linear.B[:, nxt],
                None if nxt is None else linear.D[rows[r], nxt]))
    z = np.concatenate(z)
    with np.errstate(divide="ignore", invalid="ignore"):
        roots = np.log(z[z != 0]) / linear.period_s
    top = 0.999 * loop.plant.electronics.sample_rate_hz / 2
    return _Domain(respond, top, loop_stability(loop, options, DIGITAL), roots)


def search_grid(poles: np.ndarray, top_hz: float) -> np.ndarray:
    """The bandwidth search's frequencies: 1200 log-spaced from the reference to the top,
    and 65 more across each lightly damped root (damping < :data:`LIGHT_DAMPING`: +-8
    half-power widths), so that a narrow notch or peak (the nutation's, 2.5 Hz wide on
    a 30,000 rpm rotor) is not stepped over.

    Parameters
    ----------
    poles : ndarray of complex
        The response's poles and zeros, rad/s.
    top_hz : float
    """
    grid = [np.geomspace(SCALE_REF_HZ, top_hz, 1200)]
    for p in poles:
        magnitude = abs(p)
        if not (np.isfinite(magnitude) and magnitude > 0):
            continue
        zeta, f_n = -p.real / magnitude, magnitude / (2 * math.pi)
        if abs(zeta) < LIGHT_DAMPING and SCALE_REF_HZ < f_n < top_hz:
            grid.append(f_n * (1 + max(abs(zeta), 1e-6) * np.linspace(-8, 8, 65)))
    f = np.unique(np.concatenate(grid))
    f = f[(f >= SCALE_REF_HZ) & (f <= top_hz)]
    # a conjugate pair, or a root the two axes share, gives the same points to rounding:
    # one of each, so that a grid point's neighbours bracket what lies beside it
    return f[np.r_[True, np.diff(f) > 1e-9 * f[1:]]]


def band_edges(normalised: Callable[[np.ndarray], np.ndarray], grid_hz: np.ndarray,
               nutation_hz: float = math.nan) -> BandEdges:
    """The bandwidth, flat band, peak, notches and regained bands of one response.

    Parameters
    ----------
    normalised : callable
        Frequencies (Hz, 1-D array) -> the complex response divided by its value at the
        grid's first frequency (the reference).
    grid_hz : ndarray
        Ascending, from the reference to the search's top (:func:`search_grid`).
    nutation_hz : float, optional
        The rotor's nutation frequency, which names a notch there (NaN: none named).

    Returns
    -------
    BandEdges
    """
    f = np.asarray(grid_hz, dtype=float)
    with np.errstate(all="ignore"):
        magnitude = np.abs(normalised(f))

    def gain(x: float) -> float:
        with np.errstate(all="ignore"):
            return float(abs(normalised(np.array([x]))[0]))

    above = magnitude >= HALF_POWER
    changes = np.flatnonzero(above[1:] != above[:-1]) + 1

    def crossing(k: int) -> float:
        """The -3 dB point between grid points k - 1 and k."""
        a, b = f[k - 1], f[k]
        ga, gb = gain(a) - HALF_POWER, gain(b) - HALF_POWER
        if ga == 0.0 or gb == 0.0 or (ga > 0) == (gb > 0):   # rounding at a grid point
            return float(b if above[k - 1] else a)
        return float(brentq(lambda x: gain(x) - HALF_POWER, a, b, xtol=1e-12, rtol=1e-9))

    def extremum(i: int, lo: float, hi: float, sign: float) -> tuple[float, float]:
        """(frequency, |H|) of the extremum near grid point i, within [lo, hi]."""
        a, b = max(f[max(i - 1, 0)], lo), min(f[min(i + 1, f.size - 1)], hi)
        if b <= a:
            return float(f[i]), float(magnitude[i])
        result = minimize_scalar(lambda x: -sign * gain(x), bounds=(a, b), method="bounded",
                                 options={"xatol": 1e-9 * b})
        x, value = float(result.x), gain(float(result.x))
        return (x, value) if sign * value >= sign * magnitude[i] else \
            (float(f[i]), float(magnitude[i]))

    # each dip: (grid index of its downward change, of its upward change or None)
    downs = [int(k) for k in changes if not above[k]]
    ups = [int(k) for k in changes if above[k]]
    top = float(f[-1])
    notches: list[Notch] = []
    bandwidth, bounded = top, True
    end = f.size                 # the grid points below the bandwidth: f[:end]
    regained: list[tuple[float, float]] = []
    for down in downs:
        up = next((u for u in ups if u > down), None)
        lower = crossing(down)
        if up is None:
            bandwidth, bounded, end = lower, False, down
            break
        upper = crossing(up)
        i = down + int(np.argmin(magnitude[down:up]))
        centre, smallest = extremum(i, lower, upper, -1.0)
        if upper - lower > NOTCH_MAX_WIDTH * centre:
            bandwidth, bounded, end = lower, False, down
            rest = [k for k in changes if k >= up]
            for j in range(0, len(rest), 2):
                regained.append((crossing(rest[j]),
                                 crossing(rest[j + 1]) if j + 1 < len(rest) else top))
            break
        notches.append(Notch(centre, 20 * math.log10(max(smallest, 1e-300)), lower, upper))
    if notches and math.isfinite(nutation_hz):
        near = [n for n in notches
                if n.lower_hz - n.width_hz <= nutation_hz <= n.upper_hz + n.width_hz]
        if near:
            named = min(near, key=lambda n: abs(n.centre_hz - nutation_hz))
            notches = [Notch(n.centre_hz, n.depth_db, n.lower_hz, n.upper_hz, "nutation")
                       if n is named else n for n in notches]
    flat_to = crossing(downs[0]) if downs else top
    i = int(np.argmax(magnitude[:end]))
    peak_hz, peak = extremum(i, float(f[0]), bandwidth, 1.0)
    if peak <= 1.0:
        peak_hz, peak = float(f[0]), 1.0
    return BandEdges(bandwidth, bounded, flat_to, 20 * math.log10(peak), peak_hz,
                     tuple(notches), tuple(regained))


def nutation_frequency_hz(loop: Loop) -> float:
    """The free rotor's nutation frequency (about H / Je), Hz."""
    from mesg.stability import rotor_modes

    return float(np.max(np.abs(rotor_modes(loop)["rotor nutation"]))) / (2 * math.pi)


def rate_response(loop: Loop, domain: str = DIGITAL, options: DigitalOptions | None = None
                  ) -> RateResponse:
    """The rate output's bandwidth, notches, phase, scale factor and coupling (module
    docstring).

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
    model = _domain(loop, domain, options)
    respond = model.respond
    ref = respond([SCALE_REF_HZ])[0]
    grid = search_grid(model.roots, model.top_hz)
    nutation = nutation_frequency_hz(loop)
    edges = tuple(band_edges(lambda f, r=r, c=c: respond(f)[:, r, c] / ref[r, c], grid,
                             nutation) for r, c in SENSING_PATHS)
    phase = {}
    at = respond(np.array(PHASE_AT_HZ))
    for i, f in enumerate(PHASE_AT_HZ):
        phase[f] = np.array([math.degrees(np.angle(at[i, r, c] / ref[r, c]))
                             for r, c in SENSING_PATHS])
    coupling = max(20 * math.log10(abs(ref[1 - r, c]) / abs(ref[r, c]))
                   for r, c in SENSING_PATHS)
    sf = np.array([abs(ref[r, c]) for r, c in SENSING_PATHS]) * 1e3 / math.degrees(1.0)
    return RateResponse(domain, sf, np.array([e.bandwidth_hz for e in edges]),
                        np.array([e.bounded for e in edges]), phase,
                        np.array([e.peak_db for e in edges]), float(coupling),
                        model.stability, edges, nutation, model.top_hz)
