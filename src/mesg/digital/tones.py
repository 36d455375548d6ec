"""The response at a multisine's tones and along a chirp, from a time run: pure
functions (the multisine and chirp figures of ``mesg simulate``'s summary).

* **multisine** (:func:`multisine_response`): the complex amplitude at each tone, one
  least-squares fit of every tone together over the run's second half;
* **chirp** (:func:`chirp_response`): the response identified at the chirp's
  instantaneous frequency, fitted over the third octave around each reported
  frequency (quasi-static: exact for a slow sweep).

As in :mod:`mesg.digital.metrics`, each is an accumulator (``add`` samples in order,
whole or in chunks, then ``result``) that the functions on whole arrays and the
streamed summary share.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.digital.metrics import WindowFit, check_record, columns
from mesg.errors import ConfigurationError

__all__ = ["CHIRP_MIN_CYCLES", "CHIRP_WIDTH_OCTAVES", "ChirpAccumulator", "ChirpPoint",
           "ToneAccumulator", "chirp_response", "chirp_windows", "multisine_response",
           "tone_window_start"]

#: Cycles a chirp window must hold before a response is fitted in it.
CHIRP_MIN_CYCLES = 3.0
#: Width of a chirp window, octaves (a third octave).
CHIRP_WIDTH_OCTAVES = 1.0 / 3.0


# --------------------------------------------------------------------------------------
# Multisine: the complex amplitude at each tone
# --------------------------------------------------------------------------------------

def _tone_basis(frequencies_hz):
    w = 2 * math.pi * np.asarray(frequencies_hz, dtype=float)

    def basis(t):
        phase = np.outer(t, w)
        return np.column_stack([np.sin(phase), np.cos(phase), np.ones(t.size)])
    return basis


class ToneAccumulator:
    """:func:`multisine_response` in chunks: every tone fitted together (sin, cos and an
    offset) over ``[t_from, inf)``."""

    def __init__(self, frequencies_hz, t_from: float, m: int) -> None:
        self.frequencies_hz = tuple(float(f) for f in frequencies_hz)
        self.fit = WindowFit(_tone_basis(self.frequencies_hz),
                             2 * len(self.frequencies_hz) + 1, t_from, math.inf, m)

    def add(self, t, y) -> None:
        self.fit.add(np.asarray(t, dtype=float), columns(y))

    def result(self) -> np.ndarray | None:
        """Complex amplitudes ``A e^{i phi}`` of ``A sin(2 pi f t + phi)``, shape
        (n_tones, m); None when the window cannot separate the tones."""
        c = self.fit.solve()
        if c is None:
            return None
        k = len(self.frequencies_hz)
        return c[:k] + 1j * c[k:2 * k]


def tone_window_start(t_first: float, t_end: float, frequencies_hz) -> float | None:
    """Where :func:`multisine_response` starts fitting: the run's second half, None when
    it is shorter than a period of the lowest tone."""
    half = 0.5 * (t_end - t_first)
    if half * min(frequencies_hz) < 1.0:
        return None
    return t_end - half


def multisine_response(time_s, y, frequencies_hz) -> np.ndarray:
    """The complex amplitude ``A_k e^{i phi_k}`` of each tone of
    ``y ~ sum_k A_k sin(2 pi f_k t + phi_k) + offset``, fitted together by least squares
    over the second half of the record (the first half left to the transient).

    Returns shape ``(n_tones,)`` for a 1-D ``y``, ``(n_tones, m)`` for ``(n, m)``.

    Raises
    ------
    ConfigurationError
        The second half is shorter than a period of the lowest tone, or too short to
        tell the tones apart.
    """
    t, values = check_record(time_s, y)
    frequencies = [float(f) for f in np.atleast_1d(frequencies_hz)]
    start = tone_window_start(t[0], t[-1], frequencies)
    if start is None:
        raise ConfigurationError(f"multisine_response: the second half of the record "
                                 f"({0.5 * (t[-1] - t[0]):g} s) is shorter than a period of "
                                 f"{min(frequencies):g} Hz")
    acc = ToneAccumulator(frequencies, start, values.shape[1])
    acc.add(t, values)
    found = acc.result()
    if found is None:
        raise ConfigurationError("multisine_response: the record is too short to tell the "
                                 "tones apart")
    return found[:, 0] if np.ndim(y) == 1 else found


# --------------------------------------------------------------------------------------
# Chirp: the response at the instantaneous frequency
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ChirpPoint:
    """The response identified at one frequency of a chirp.

    Attributes
    ----------
    frequency_hz : float
        The window's centre (geometric).
    response : ndarray of complex, shape (m,)
        Output amplitude over input amplitude, with the output's phase relative to the
        input's (``A e^{i phi}`` of ``A sin(phase(t) + phi)``, per unit chirp amplitude).
    window_s : tuple of float
        When the chirp swept the window's third octave.
    cycles : float
        Cycles of the chirp in the window.
    """

    frequency_hz: float
    response: np.ndarray
    window_s: tuple[float, float]
    cycles: float


def _chirp_rate(f0: float, f1: float, duration_s: float) -> float:
    return math.log(f1 / f0) / duration_s


def chirp_windows(f0_hz: float, f1_hz: float, duration_s: float, t_end: float, *,
                  points: int = 7, width_octaves: float = CHIRP_WIDTH_OCTAVES,
                  min_cycles: float = CHIRP_MIN_CYCLES
                  ) -> tuple[list[tuple[float, float, float, float]], float]:
    """The windows of :func:`chirp_response`: ``(centre_hz, t_a, t_b, cycles)`` for up to
    ``points`` log-spaced centres whose window lies inside the sweep and the run and
    holds at least ``min_cycles`` cycles; and the fewest cycles a window of the sweep
    holds (to say why none qualified)."""
    k = _chirp_rate(f0_hz, f1_hz, duration_s)
    lo, hi = min(f0_hz, f1_hz), max(f0_hz, f1_hz)
    half = 2.0 ** (width_octaves / 2)
    if hi / lo <= half * half:
        centres = np.array([math.sqrt(lo * hi)])
        half = math.sqrt(hi / lo)
    else:
        centres = np.geomspace(lo * half, hi / half, points)
    windows, fewest = [], math.inf
    for centre in centres:
        fa, fb = centre / half, centre * half
        ta, tb = sorted((math.log(fa / f0_hz) / k, math.log(fb / f0_hz) / k))
        cycles = (fb - fa) / abs(k)
        fewest = min(fewest, float(cycles))
        # a window may end within a few % of its width past the run's last sample
        if tb <= duration_s * (1 + 1e-12) and tb - t_end <= 0.05 * (tb - ta) \
                and cycles >= min_cycles:
            windows.append((float(centre), float(ta), float(min(tb, t_end)), float(cycles)))
    return windows, fewest


def _chirp_basis(f0_hz: float, k: float, duration_s: float):
    def basis(t):
        tc = np.minimum(t, duration_s)
        phase = 2 * math.pi * f0_hz * np.expm1(k * tc) / k
        return np.column_stack([np.sin(phase), np.cos(phase), np.ones(t.size)])
    return basis


class ChirpAccumulator:
    """:func:`chirp_response` in chunks."""

    def __init__(self, amplitude: float, f0_hz: float, f1_hz: float, duration_s: float,
                 t_end: float, m: int, *, points: int = 7) -> None:
        self.amplitude = amplitude
        k = _chirp_rate(f0_hz, f1_hz, duration_s)
        self.windows, self.fewest_cycles = chirp_windows(f0_hz, f1_hz, duration_s, t_end,
                                                         points=points)
        basis = _chirp_basis(f0_hz, k, duration_s)
        self.fits = [WindowFit(basis, 3, ta, tb, m) for _, ta, tb, _ in self.windows]

    def add(self, t, y) -> None:
        t, y = np.asarray(t, dtype=float), columns(y)
        for fit in self.fits:
            fit.add(t, y)

    def result(self) -> list[ChirpPoint]:
        found = []
        for (centre, ta, tb, cycles), fit in zip(self.windows, self.fits, strict=True):
            c = fit.solve()
            if c is not None:
                found.append(ChirpPoint(centre, (c[0] + 1j * c[1]) / self.amplitude,
                                        (ta, tb), cycles))
        return found


def chirp_response(time_s, y, *, amplitude: float, f0_hz: float, f1_hz: float,
                   duration_s: float, points: int = 7) -> list[ChirpPoint]:
    """The response to the logarithmic chirp of :class:`mesg.digital.inputs.Chirp`
    (``amplitude sin(2 pi f0 (e^{k t} - 1)/k)``, ``k = ln(f1/f0)/duration``), identified
    at up to ``points`` log-spaced frequencies of its sweep.

    At each frequency ``y ~ a sin(phase(t)) + b cos(phase(t)) + c`` is fitted over the
    time the chirp's instantaneous frequency spends in the third octave around it; the
    response is ``(a + i b)/amplitude``. This is the quasi-static response: exact as the
    sweep slows, biased by the sweep rate where the response changes quickly. A window
    must hold :data:`CHIRP_MIN_CYCLES` cycles; the frequencies where the chirp is faster
    are left out (an empty list when every one is: lengthen the chirp).
    """
    t, values = check_record(time_s, y)
    acc = ChirpAccumulator(amplitude, f0_hz, f1_hz, duration_s, t[-1], values.shape[1],
                           points=points)
    acc.add(t, values)
    found = acc.result()
    if np.ndim(y) == 1:
        return [ChirpPoint(p.frequency_hz, p.response[:1], p.window_s, p.cycles)
                for p in found]
    return found
