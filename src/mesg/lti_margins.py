"""Gain, phase and disk margins of loops given by their frequency response.

Pure functions on arrays, with no knowledge of gyroscopes (split from :mod:`mesg.lti`,
which re-exports them):

* :func:`siso_margins` — every gain and phase crossing of a SISO loop transfer function
  given as a callable of s (exact delays, sampled-data loops up to Nyquist), including
  omega = 0 and the Nyquist frequency, each refined to machine precision with Brent's
  method on the exact function (not interpolated from a grid); narrow crossing pairs
  around a lightly damped resonance are found by subdividing the grid where the phase or
  the magnitude moves fast and by searching the extrema between grid points.
* :func:`disk_margin` — the balanced (skew 0) disk margin of a MIMO loop from its
  frequency response, with the unstructured (full-block) perturbation: a lower bound of
  the multi-loop margin.

python-control offers both; mesg keeps its own because python-control's margins are
SISO-only, report one crossing by default and, through transfer functions, miss crossings
at a micromachined gyro's coefficient scales. The peer suite (tests/test_lti_peer.py)
runs python-control's own margin test cases through these.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from mesg.errors import ConfigurationError


@dataclass(frozen=True)
class Crossing:
    """One crossing of a SISO loop: where and the margin it gives.

    Attributes
    ----------
    frequency_hz : float
        0 for a phase crossing at omega = 0 (L(0) real negative).
    margin : float
        Phase margin in degrees for a gain crossing (180 + arg L, wrapped to
        [-180, 180)); gain margin in dB (-20 log10 |L|) for a phase crossing.
    """

    frequency_hz: float
    margin: float


@dataclass(frozen=True)
class SisoMargins:
    """Every gain and phase crossing of a SISO loop in a frequency band, by frequency.

    The headline values follow python-control's ``stability_margins``: the phase
    margin of smallest magnitude and the gain margin closest to 0 dB.
    """

    gain_crossings: tuple[Crossing, ...]
    phase_crossings: tuple[Crossing, ...]

    @property
    def phase_margin_deg(self) -> float:
        """The phase margin of smallest absolute value (nan if no gain crossing)."""
        return min((c.margin for c in self.gain_crossings), key=abs, default=float("nan"))

    @property
    def gain_margin_db(self) -> float:
        """The gain margin closest to 0 dB in absolute value (nan if none); negative
        means the loop tolerates only a gain decrease of that size."""
        return min((c.margin for c in self.phase_crossings), key=abs, default=float("nan"))

    @property
    def upward_gain_margin_db(self) -> float:
        """The smallest gain increase that destabilises, dB >= 0 (inf if none)."""
        return min((c.margin for c in self.phase_crossings if c.margin >= 0),
                   default=float("inf"))

    @property
    def downward_gain_margin_db(self) -> float:
        """The smallest gain decrease that destabilises, as a gain margin in dB <= 0
        (the negative one closest to 0 dB; -inf if none)."""
        return max((c.margin for c in self.phase_crossings if c.margin <= 0),
                   default=float("-inf"))


_AXIS_TOLERANCE = 1e-7
"""|sin arg L| below which a value of L counts as on the negative real axis."""
_STEP = 0.3
"""Largest change of arg L (rad) or ln|L| between search points before subdividing."""
_MAX_EXTREMA = 100
"""Most local extrema of each kind examined, those nearest zero first."""
_POLE_RATIO = 1e4
"""|L| at a refined root this many times |L| 1e-6 away marks a pole, not a crossing."""


def siso_margins(loop: Callable[[np.ndarray], np.ndarray], f_min_hz: float, f_max_hz: float,
                 points: int = 4000, *, period_s: float | None = None) -> SisoMargins:
    """Gain and phase crossings of a SISO loop transfer function.

    Crossings are bracketed on a log grid (subdivided where L turns fast, and with the
    local extrema of ln|L| and sin arg L that hide a pair of crossings between grid
    points added), then refined by Brent's method on ``loop`` itself. A sign change
    of Im L through a pole on the j omega axis is not a crossing. L(0) real negative
    is a phase crossing at 0 Hz (the lower gain limit of an open-loop unstable loop);
    so is a band end where L is real negative, such as the Nyquist frequency of a
    sampled loop.

    Parameters
    ----------
    loop : callable
        ``loop(s)`` returns L(s) for an array of complex ``s`` (the return ratio; the
        closed loop is 1/(1 + L)). It is also called at s = 0: infinite there (a pole
        at 0) means no crossing at 0 Hz; nan, or a ``ZeroDivisionError``,
        ``FloatingPointError`` or ``LinAlgError``, that the band start is examined.
    f_min_hz, f_max_hz : float
        Band searched, Hz, 0 < f_min_hz < f_max_hz.
    points : int
        Log-spaced grid used to bracket crossings, at least 2.
    period_s : float, optional
        Sample period of a sampled-data loop, whose ``loop`` is evaluated at
        s = j 2 pi f up to the Nyquist frequency 1/(2 period_s); ``f_max_hz`` must not
        exceed it (within 1e-9 relative it is taken as the Nyquist frequency exactly).

    Returns
    -------
    SisoMargins

    Raises
    ------
    ConfigurationError
        The band, ``points`` or ``period_s`` is invalid, or the loop is finite and
        non-zero at fewer than two grid points.
    """
    f_max_hz = _band_top(f_min_hz, f_max_hz, points, period_s)

    def at(freq: float) -> complex:
        return complex(_evaluate(loop, np.array([freq]))[0])

    f, values = _search_grid(loop, at, np.geomspace(f_min_hz, f_max_hz, points))
    if f.size < 2:
        raise ConfigurationError(f"siso_margins: the loop is finite and non-zero at "
                                 f"{f.size} of the {points} frequencies of "
                                 f"{f_min_hz:g}..{f_max_hz:g} Hz; need at least 2")
    gains = [Crossing(fc, _phase_margin_deg(at(fc)))
             for fc in _roots(lambda x: _log_mag(at(x)), f, _log_mag(values))]
    phases = []
    # Subdivided, L turns by less than _STEP between grid points, so a real-axis
    # crossing between two points of the right half-plane is on the positive axis.
    left_half = (values.real[:-1] < 0) | (values.real[1:] < 0)
    for fp in _roots(lambda x: _sin_phase(at(x)), f, _sin_phase(values), left_half):
        value = at(fp)
        if _on_negative_axis(value, _AXIS_TOLERANCE) and not _is_pole(at, fp, value):
            phases.append(Crossing(fp, _gain_margin_db(value)))
    phases += _band_end_crossings(loop, f, values, phases)
    return SisoMargins(tuple(gains),
                       tuple(sorted(phases, key=lambda c: c.frequency_hz)))


def _band_top(f_min_hz: float, f_max_hz: float, points: int, period_s: float | None
              ) -> float:
    """The checked top of the band: ``f_max_hz``, or the Nyquist frequency."""
    if not 0 < f_min_hz < f_max_hz < np.inf:
        raise ConfigurationError(f"siso_margins: band f_min_hz = {f_min_hz:g}, f_max_hz = "
                                 f"{f_max_hz:g}; need 0 < f_min_hz < f_max_hz < inf")
    if points < 2:
        raise ConfigurationError(f"siso_margins: points = {points}; need at least 2")
    if period_s is None:
        return f_max_hz
    if not 0 < period_s < np.inf:
        raise ConfigurationError(f"siso_margins: period_s = {period_s:g}; need > 0")
    nyquist = 0.5 / period_s
    if abs(f_max_hz - nyquist) <= 1e-9 * nyquist:
        return nyquist
    if f_max_hz > nyquist:
        raise ConfigurationError(f"siso_margins: f_max_hz = {f_max_hz:g} is above the "
                                 f"Nyquist frequency {nyquist:g} Hz of period_s = "
                                 f"{period_s:g}")
    return f_max_hz


def _evaluate(loop: Callable[[np.ndarray], np.ndarray], f: np.ndarray) -> np.ndarray:
    """L(j 2 pi f), complex, with floating-point warnings silenced (poles give inf)."""
    with np.errstate(all="ignore"):
        return np.asarray(loop(2j * np.pi * f), dtype=complex).reshape(f.shape)


def _log_mag(value: np.ndarray | complex) -> np.ndarray | float:
    with np.errstate(all="ignore"):
        return np.log(np.abs(value))


def _sin_phase(value: np.ndarray | complex) -> np.ndarray | float:
    with np.errstate(all="ignore"):
        return np.imag(value) / np.abs(value)


def _phase_margin_deg(value: complex) -> float:
    return float((np.degrees(np.angle(value)) + 360.0) % 360.0 - 180.0)


def _gain_margin_db(value: complex) -> float:
    return float(-20.0 * np.log10(abs(value)))


def _on_negative_axis(value: complex, tolerance: float) -> bool:
    """True if ``value`` is finite, non-zero and within ``tolerance`` (|sin arg|) of the
    negative real axis."""
    return bool(np.isfinite(value) and value.real < 0
                and abs(value.imag) <= tolerance * abs(value))


def _is_pole(at: Callable[[float], complex], f_hz: float, value: complex) -> bool:
    """True if |L| at ``f_hz`` dwarfs |L| a relative 1e-6 away: a pole on the j omega
    axis, through which Im L changes sign without crossing the real axis."""
    near = max(abs(at(f_hz * (1 - 1e-6))), abs(at(f_hz * (1 + 1e-6))))
    return bool(abs(value) > _POLE_RATIO * near)


def _search_grid(loop: Callable[[np.ndarray], np.ndarray], at: Callable[[float], complex],
                 f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The grid that brackets every crossing and its values of L (finite, non-zero).

    Intervals where arg L or ln|L| changes by more than ``_STEP`` are subdivided; then
    each local extremum of ln|L| or (near the negative real axis) of sin arg L whose
    continuous extremum lies across zero is added, so that a pair of crossings between
    two grid points (a lightly damped resonance just touching 0 dB) is bracketed.
    """
    f, values = _merge(f, _evaluate(loop, f))
    if f.size < 2:
        return f, values
    with np.errstate(all="ignore"):
        step = np.maximum(np.abs(np.angle(values[1:] / values[:-1])),
                          np.abs(np.diff(np.log(np.abs(values)))))
    pieces = np.minimum(np.ceil(np.nan_to_num(step / _STEP)), 64).astype(int)
    fast = np.flatnonzero(pieces > 1)
    fast = fast[np.argsort(-step[fast], kind="stable")]
    fast = np.sort(fast[np.cumsum(pieces[fast] - 1) <= f.size])  # at most doubling the grid
    if fast.size:
        new = np.concatenate([np.geomspace(f[i], f[i + 1], pieces[i] + 1)[1:-1]
                              for i in fast])
        f, values = _merge(np.r_[f, new], np.r_[values, _evaluate(loop, new)])
    extra = np.array(_hidden_extrema(at, f, values))
    if extra.size:
        f, values = _merge(np.r_[f, extra], np.r_[values, _evaluate(loop, extra)])
    return f, values


def _merge(f: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted by frequency, without non-finite or zero values (poles, zeros on the grid)."""
    keep = np.isfinite(values) & (values != 0)
    order = np.argsort(f[keep], kind="stable")
    return f[keep][order], values[keep][order]


def _hidden_extrema(at: Callable[[float], complex], f: np.ndarray, values: np.ndarray
                    ) -> list[float]:
    """Frequencies of the local extrema of ln|L| and sin arg L that cross zero between
    grid points where the grid samples do not."""
    from scipy.optimize import minimize_scalar

    found = []
    for series, where in ((_log_mag, np.ones(values.shape, dtype=bool)),
                          (_sin_phase, values.real < 0)):
        g = series(values)
        for i in _extremum_candidates(g, where):
            sense = 1.0 if g[i] < 0 else -1.0  # seek a maximum above 0, a minimum below

            def objective(x: float, series=series, sense=sense) -> float:
                value = sense * series(at(x))
                return -value if np.isfinite(value) else np.inf

            best = minimize_scalar(objective, bounds=(f[i - 1], f[i + 1]), method="bounded",
                                   options={"xatol": 1e-13 * f[i]})
            if objective(best.x) < 0:
                found.append(float(best.x))
    return found


def _extremum_candidates(g: np.ndarray, where: np.ndarray) -> np.ndarray:
    """Interior indices of local maxima below 0 and local minima above 0 of ``g``
    (standing out of rounding noise), restricted to ``where``, at most ``_MAX_EXTREMA``
    of them, those nearest 0 first."""
    inner, left, right = g[1:-1], g[:-2], g[2:]
    noise = 1e-12 * (1 + np.abs(inner))
    peak = ((inner >= left) & (inner >= right) & (inner < 0)
            & (np.maximum(inner - left, inner - right) > noise))
    dip = ((inner <= left) & (inner <= right) & (inner > 0)
           & (np.maximum(left - inner, right - inner) > noise))
    found = np.flatnonzero((peak | dip) & where[1:-1]) + 1
    return found[np.argsort(np.abs(g[found]), kind="stable")[:_MAX_EXTREMA]]


def _roots(func: Callable[[float], float], f: np.ndarray, g: np.ndarray,
           where: np.ndarray | None = None) -> list[float]:
    """Zeros of ``func`` on the grid ``f`` with samples ``g``: each exact zero (the
    first of a run), and a Brent refinement in each interval where ``g`` changes sign
    (among the intervals flagged by ``where``, if given)."""
    zero = g == 0
    found = [float(x) for x in f[zero & ~np.r_[False, zero[:-1]]]]
    sign = np.sign(g)
    change = sign[:-1] * sign[1:] < 0
    for i in np.flatnonzero(change if where is None else change & where):
        found.append(float(brentq(func, f[i], f[i + 1], xtol=1e-14 * f[i], rtol=1e-15)))
    return sorted(found)


def _band_end_crossings(loop: Callable[[np.ndarray], np.ndarray], f: np.ndarray,
                        values: np.ndarray, interior: list[Crossing]) -> list[Crossing]:
    """Phase crossings at omega = 0 and at the band ends, where Im L touches zero
    without changing sign on the grid.

    L(0) finite and real negative gives a crossing at 0 Hz. If L(0) is nan or the
    callable raises an arithmetic or singular-matrix error there, the band start is
    examined instead; if L(0) is infinite (a pole at 0), nothing, and likewise if L(0)
    is finite but L grows as 1/f or faster down to 1e-6 of the band start: a pole at
    0 that rounding left finite (a sampled loop's z - 1 at z = 1, which would
    otherwise read as a gain margin of some 300 dB). The band top (the
    Nyquist frequency of a sampled loop) gives a crossing where L is real negative.
    A band end counts only if arg L reaches 180 deg there (|sin arg L| at least 1000
    times smaller than at the next grid point), not if it creeps towards it like the
    phase of 1/s^2 at high frequency; and not if an interior crossing in its grid
    interval already stands for it.
    """
    ends = []
    try:
        dc = complex(_evaluate(loop, np.zeros(1))[0])
    except (ZeroDivisionError, FloatingPointError, np.linalg.LinAlgError):
        dc = complex(np.nan, np.nan)  # e.g. a singular solve at s = 0
    if np.isfinite(dc):
        if _on_negative_axis(dc, _AXIS_TOLERANCE) and not _pole_at_zero(loop, f[0]):
            ends.append(Crossing(0.0, _gain_margin_db(dc)))
    elif not np.isinf(dc) and not any(c.frequency_hz <= f[1] for c in interior):
        ends += _touching_end(f[0], values[0], values[1])
    if not any(c.frequency_hz >= f[-2] for c in interior):
        ends += _touching_end(f[-1], values[-1], values[-2])
    return ends


_POLE_AT_ZERO_SPAN = 1e-6
"""How far below the band start :func:`_pole_at_zero` follows L towards 0 Hz."""


def _pole_at_zero(loop: Callable[[np.ndarray], np.ndarray], f_low_hz: float) -> bool:
    """True if |L| grows at least as 1/f from ``f_low_hz`` down to a millionth of it:
    a pole at s = 0 (or within that millionth of it), whatever L(0) rounds to."""
    low, lower = np.abs(_evaluate(loop, np.array([f_low_hz, _POLE_AT_ZERO_SPAN * f_low_hz])))
    return bool(np.isfinite(lower) and lower > 0.1 * low / _POLE_AT_ZERO_SPAN)


def _touching_end(f_hz: float, value: complex, neighbour: complex) -> list[Crossing]:
    """A crossing at the band end ``f_hz`` if L reaches the negative real axis there."""
    reaches = abs(_sin_phase(value)) <= 1e-3 * abs(_sin_phase(neighbour))
    if reaches and _on_negative_axis(value, _AXIS_TOLERANCE):
        return [Crossing(float(f_hz), _gain_margin_db(value))]
    return []


@dataclass(frozen=True)
class DiskMargin:
    """Balanced disk margin of a (MIMO) loop.

    Attributes
    ----------
    alpha : float
        Disk size: the loop stays stable for every simultaneous complex gain
        perturbation inside the disk of radius ``alpha`` (balanced, skew 0).
    frequency_hz : float
        Where the margin is smallest.
    gain_margin_db : (float, float)
        The guaranteed gain range (decrease, increase), dB.
    phase_margin_deg : float
        The guaranteed phase variation, degrees.
    """

    alpha: float
    frequency_hz: float
    gain_margin_db: tuple[float, float]
    phase_margin_deg: float


def disk_margin(frequency_hz: np.ndarray, loop_response: np.ndarray) -> DiskMargin:
    """Balanced disk margin from a loop's frequency response.

    Parameters
    ----------
    frequency_hz : ndarray, shape (n,)
    loop_response : ndarray, shape (n, m, m) or (n,) for a SISO loop
        L(j 2 pi f), closed loop (I + L)^-1. Frequencies where L is not finite (a
        pole of L on the grid, where S = 0) are left out; where I + L is singular
        (a closed-loop pole on the j omega axis) the margin is 0.

    Returns
    -------
    DiskMargin
        alpha = 1 / max_f sigma_max(S - I/2), S = (I + L)^-1 — exact for SISO, the
        unstructured (conservative) bound for MIMO.

    Raises
    ------
    ConfigurationError
        The shapes disagree, or L is finite nowhere.
    """
    frequency_hz = np.asarray(frequency_hz, dtype=float)
    L = np.asarray(loop_response, dtype=complex)
    L = L[:, None, None] if L.ndim == 1 else L
    if L.ndim != 3 or L.shape[1] != L.shape[2] or L.shape[0] != frequency_hz.shape[0]:
        raise ConfigurationError(f"disk_margin: loop_response has shape {np.shape(loop_response)}"
                                 f"; need ({frequency_hz.shape[0]}, m, m) for "
                                 f"{frequency_hz.shape[0]} frequencies")
    finite = np.all(np.isfinite(L), axis=(1, 2))
    if not finite.any():
        raise ConfigurationError("disk_margin: loop_response is finite at no frequency")
    frequency_hz, L = frequency_hz[finite], L[finite]
    sigma = _balanced_sensitivity_peak(L)
    worst = int(np.argmax(sigma))
    alpha = 1.0 / sigma[worst]
    if alpha >= 2.0:
        gm = (float("-inf"), float("inf"))
    else:
        gm = (20 * np.log10((1 - alpha / 2) / (1 + alpha / 2)),
              20 * np.log10((1 + alpha / 2) / (1 - alpha / 2)))
    pm = float(np.degrees(2 * np.arctan(alpha / 2)))
    return DiskMargin(float(alpha), float(frequency_hz[worst]), (float(gm[0]), float(gm[1])), pm)


def _balanced_sensitivity_peak(L: np.ndarray) -> np.ndarray:
    """sigma_max(S - I/2) at each frequency of L (n, m, m); inf where I + L is singular."""
    eye = np.eye(L.shape[-1])
    return_difference = eye + L
    sv = np.linalg.svd(return_difference, compute_uv=False)
    regular = sv[:, -1] > np.finfo(float).eps * sv[:, 0]
    sigma = np.full(L.shape[0], np.inf)
    S = np.linalg.inv(return_difference[regular])
    sigma[regular] = np.linalg.svd(S - 0.5 * eye, compute_uv=False)[:, 0]
    return sigma
