"""What a time run's outputs say about the loop, waveform by waveform: pure functions.

* **step** (:func:`step_metrics`): 10-90 % rise time, overshoot, settling time into a
  band (2 % of the change by default) and the final value;
* **ramp** (:func:`ramp_metrics`): the steady slope (per unit input slope: the loop's
  gain), the lag behind the ramp and the tracking error it makes;
* **constant** (:func:`steady_value`): the steady value and its ripple;
* multisine and chirp: the response at their frequencies, :mod:`mesg.digital.tones`.

Each metric is an accumulator (``add`` samples in order, in one call or in chunks, then
``result``): the function on whole arrays and :mod:`mesg.io.run`'s streamed summary of
a run written chunk by chunk are the same code. The least-squares metrics sum the normal
equations of their window; the step keeps every sample of its first :data:`STEP_KEEP`
after the step and, past those, the minimum and maximum of blocks of samples, so that a
streamed run of any length stays in bounded memory (its settling time is then known to
a block, which :attr:`StepMetrics.resolution_s` says).

Times are s, values in the signal's own units; arrays ``y`` are ``(n,)`` for one signal
or ``(n, m)`` for ``m`` signals sampled at the same times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.errors import ConfigurationError

__all__ = ["STEP_BAND", "STEP_KEEP", "RampMetrics", "SteadyValue", "StepMetrics",
           "WindowFit", "check_record", "columns", "ramp_metrics", "steady_value",
           "step_metrics"]

#: The settling band of :func:`step_metrics`: 2 % of the step's change.
STEP_BAND = 0.02
#: Rise-time levels, fractions of the change.
RISE_LEVELS = (0.1, 0.9)
#: The fraction of the time after the step over which its final value is averaged.
FINAL_TAIL = 0.1
#: A signal whose final change is under this fraction of its largest excursion has no
#: step response to measure (a decoupled output: a transient that dies out).
RESPONDS = 0.1
#: Samples after the step kept whole by a step accumulator (6.6 s at 20 kHz).
STEP_KEEP = 1 << 17


def columns(y) -> np.ndarray:
    """``y`` as a float array ``(n, m)``."""
    y = np.asarray(y, dtype=float)
    return y[:, None] if y.ndim == 1 else y


def check_record(time_s, y) -> tuple[np.ndarray, np.ndarray]:
    """Times and values ``(n, m)`` of a record of at least 2 samples (a
    ConfigurationError otherwise)."""
    t = np.asarray(time_s, dtype=float)
    values = columns(y)
    if t.ndim != 1 or t.size < 2 or values.shape[0] != t.size:
        raise ConfigurationError(f"a record of {t.size} times and values shaped "
                                 f"{values.shape}: expected at least 2 samples, one row each")
    return t, values


# --------------------------------------------------------------------------------------
# Least squares over a time window, in chunks
# --------------------------------------------------------------------------------------

class WindowFit:
    """Least squares ``y ~ basis(t) @ c`` over the samples with ``start <= t <= stop``,
    accumulated from chunks (the normal equations' sums; the bases used here are
    well conditioned over their windows)."""

    def __init__(self, basis, columns: int, start: float, stop: float, m: int) -> None:
        self.basis, self.start, self.stop = basis, start, stop
        self.gram = np.zeros((columns, columns))
        self.moments = np.zeros((columns, m))
        self.count = 0
        self.low = np.full(m, np.inf)
        self.high = np.full(m, -np.inf)

    def add(self, t: np.ndarray, y: np.ndarray) -> None:
        keep = (t >= self.start) & (t <= self.stop)
        if not keep.any():
            return
        X = self.basis(t[keep])
        Y = y[keep]
        self.gram += X.T @ X
        self.moments += X.T @ Y
        self.count += int(keep.sum())
        self.low = np.minimum(self.low, Y.min(axis=0))
        self.high = np.maximum(self.high, Y.max(axis=0))

    def solve(self) -> np.ndarray | None:
        """The coefficients, shape (columns, m); None with too few samples or a singular
        system."""
        if self.count < self.gram.shape[0]:
            return None
        scale = np.sqrt(np.diag(self.gram))
        if not np.all(scale > 0):
            return None
        normed = self.gram / np.outer(scale, scale)
        if np.linalg.cond(normed) > 1e10:
            return None
        return np.linalg.solve(normed, self.moments / scale[:, None]) / scale[:, None]


# --------------------------------------------------------------------------------------
# Constant: the steady value
# --------------------------------------------------------------------------------------

def _run_whole(accumulator, t: np.ndarray, values: np.ndarray, one: bool, empty: str):
    """An accumulator run once over a whole record: its result per column, or the
    single result of a 1-D record; ``empty`` is the refusal when it finds none."""
    accumulator.add(t, values)
    found = accumulator.result()
    if found is None:
        raise ConfigurationError(empty)
    return found[0] if one else found


@dataclass(frozen=True)
class SteadyValue:
    """The mean and the peak-to-peak ripple of a signal over the last
    ``tail`` of its run (:func:`steady_value`)."""

    value: float
    ripple: float
    tail_s: float


class SteadyAccumulator:
    """:func:`steady_value` in chunks; ``t_end`` is the run's last sample time."""

    def __init__(self, t_end: float, m: int, *, tail: float = FINAL_TAIL,
                 t_start: float = 0.0) -> None:
        self.tail_s = tail * (t_end - t_start)
        self.fit = WindowFit(lambda t: np.ones((t.size, 1)), 1, t_end - self.tail_s,
                             math.inf, m)

    def add(self, t, y) -> None:
        self.fit.add(np.asarray(t, dtype=float), columns(y))

    def result(self) -> list[SteadyValue] | None:
        c = self.fit.solve()
        if c is None:
            return None
        return [SteadyValue(float(c[0, j]), float(self.fit.high[j] - self.fit.low[j]),
                            self.tail_s) for j in range(c.shape[1])]


def steady_value(time_s, y, *, tail: float = FINAL_TAIL) -> SteadyValue | list[SteadyValue]:
    """Mean and peak-to-peak of ``y`` over the last ``tail`` (a fraction) of the run.

    Returns a :class:`SteadyValue`, or a list of them for an ``(n, m)`` ``y``.
    """
    t, values = check_record(time_s, y)
    return _run_whole(SteadyAccumulator(t[-1], values.shape[1], tail=tail, t_start=t[0]),
                      t, values, np.ndim(y) == 1, "steady_value: no sample in the tail window")


# --------------------------------------------------------------------------------------
# Ramp: slope, lag and tracking error
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RampMetrics:
    """The steady response of one signal to a ramp ``slope (t - start)``.

    Over the fit window the signal is ``y ~ initial + gain slope (t - start - lag_s)``.

    Attributes
    ----------
    gain : float
        The output's steady slope over the input's (for a rate input: V per rad/s).
    lag_s : float or None
        How long the output lags the ramp (negative: it leads); None when it does not
        follow it: its slope is 0, or the lag is longer than the time from the ramp's
        start to the fit window (an output that settles to a value, or still settles).
    tracking_error : float or None
        ``slope lag_s``: what the output, read through ``gain``, falls behind the input,
        in the input's units (None with ``lag_s``).
    value : float
        The fitted output at the window's end (the steady value of an output that does
        not follow the ramp).
    window_s : tuple of float
        The fit window.
    """

    gain: float
    lag_s: float | None
    tracking_error: float | None
    value: float
    window_s: tuple[float, float]

    @property
    def follows(self) -> bool:
        return self.lag_s is not None


class RampAccumulator:
    """:func:`ramp_metrics` in chunks; ``t_end`` is the run's last sample time."""

    def __init__(self, slope: float, start_s: float, t_end: float, m: int, *,
                 tail: float = 0.5, t_start: float = 0.0) -> None:
        self.slope, self.start_s, self.t_end = slope, start_s, t_end
        origin = max(start_s, t_start)
        self.origin = origin
        self.window = (t_end - tail * (t_end - origin), t_end)
        self.initial = np.zeros(m)
        centre = 0.5 * (self.window[0] + self.window[1])
        self.centre = centre
        self.fit = WindowFit(lambda t: np.column_stack([np.ones(t.size), t - centre]), 2,
                             self.window[0], math.inf, m)

    def add(self, t, y) -> None:
        t, y = np.asarray(t, dtype=float), columns(y)
        before = t < self.start_s
        if before.any():
            self.initial = y[np.flatnonzero(before)[-1]].astype(float)
        self.fit.add(t, y)

    def result(self) -> list[RampMetrics] | None:
        c = self.fit.solve()
        if c is None or self.slope == 0:
            return None
        found = []
        for j in range(c.shape[1]):
            level, rate = float(c[0, j]), float(c[1, j])
            gain = rate / self.slope
            value = level + rate * (self.t_end - self.centre)
            lag = None
            if rate != 0:
                # y = initial + rate (t - start - lag): at the centre, level
                lag = float(self.centre - self.start_s - (level - self.initial[j]) / rate)
                # a steady lag is over before the window starts; a longer one is an
                # output still settling (or one that does not follow the ramp at all)
                if not abs(lag) <= self.window[0] - self.origin:
                    lag = None
            found.append(RampMetrics(gain, lag, None if lag is None else self.slope * lag,
                                     float(value), (float(self.window[0]),
                                                    float(self.window[1]))))
        return found


def ramp_metrics(time_s, y, *, slope: float, start_s: float = 0.0, tail: float = 0.5
                 ) -> RampMetrics | list[RampMetrics]:
    """The steady response of ``y`` to the ramp ``slope * max(t - start_s, 0)``.

    A straight line is fitted over the last ``tail`` of the time after the ramp's start
    (default the second half, after the transient); its slope over ``slope`` is the
    gain, and the line's delay behind ``initial + gain slope (t - start)`` is the lag
    (``initial``: the value just before the ramp, 0 when it starts with the run). For
    a first-order ``G/(tau s + 1)`` the lag is ``tau`` and the tracking error
    ``slope tau``; for a second-order ``wn^2/(s^2 + 2 zeta wn s + wn^2)``, ``2 zeta/wn``.

    Returns a :class:`RampMetrics`, or a list of them for an ``(n, m)`` ``y``.
    """
    t, values = check_record(time_s, y)
    if not (math.isfinite(slope) and slope != 0):
        raise ConfigurationError(f"ramp_metrics: slope = {slope!r}: expected a finite, "
                                 "non-zero slope")
    acc = RampAccumulator(slope, start_s, t[-1], values.shape[1], tail=tail, t_start=t[0])
    return _run_whole(acc, t, values, np.ndim(y) == 1,
                      "ramp_metrics: too few samples in the fit window")


# --------------------------------------------------------------------------------------
# Step: rise, overshoot, settling
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StepMetrics:
    """The step response of one signal.

    Attributes
    ----------
    initial, final : float
        The value just before the step (0 when the step starts the run: the loop at
        rest) and the mean over the last :data:`FINAL_TAIL` of the time after it.
    responds : bool
        Whether the final change is at least :data:`RESPONDS` of the largest excursion;
        without, the signal only has a transient (``peak``) and the other figures are
        None.
    peak, peak_time_s : float
        The largest excursion from ``initial`` (signed) and when, from the step.
    rise_time_s : float or None
        From 10 % to 90 % of the change (None: 90 % is never reached).
    overshoot_pct : float or None
        How far the response goes beyond the final value, % of the change (0: it does
        not).
    settling_time_s : float or None
        From the step to the moment after which the response stays within ``band`` of
        the change around the final value (None: not settled within the run).
    band : float
    resolution_s : float
        The time resolution of ``settling_time_s``: the sample period, or a block of
        samples past :data:`STEP_KEEP` in a streamed run.
    drift_pct : float
        How far the mean of the tail's second half lies from its first half's, % of the
        change: over half the band and the response has not settled (it still moves:
        ``settling_time_s`` is None, whatever the band test says).
    """

    initial: float
    final: float
    responds: bool
    peak: float
    peak_time_s: float
    rise_time_s: float | None
    overshoot_pct: float | None
    settling_time_s: float | None
    band: float
    resolution_s: float
    drift_pct: float = 0.0


def _first_crossing(t: np.ndarray, z: np.ndarray, level: float, prev: tuple[float, float]
                    ) -> float | None:
    """The first time ``z`` reaches ``level``, linear between samples; ``prev`` is the
    point before the first sample (time, value)."""
    above = np.flatnonzero(z >= level)
    if not above.size:
        return None
    i = int(above[0])
    t0, z0 = (t[i - 1], z[i - 1]) if i else prev
    if z[i] == z0:
        return float(t[i])
    return float(t0 + (level - z0) / (z[i] - z0) * (t[i] - t0))


class StepAccumulator:
    """:func:`step_metrics` in chunks.

    Parameters
    ----------
    start_s, t_end : float
        The step's time and the run's last sample time.
    m : int
        Signals per sample.
    band, tail : float
    keep : int
        Samples after the step kept whole; past them, the minimum and maximum of each
        block of ``block`` samples.
    block : int
    """

    def __init__(self, start_s: float, t_end: float, m: int, *, band: float = STEP_BAND,
                 tail: float = FINAL_TAIL, keep: int = STEP_KEEP, block: int = 256) -> None:
        self.start_s, self.t_end, self.band, self.keep, self.block = \
            start_s, t_end, band, keep, block
        self.final = SteadyAccumulator(t_end, m, tail=tail, t_start=start_s)
        # the tail's two halves: a response still drifting there has not settled
        mid = t_end - self.final.tail_s / 2
        self.halves = (WindowFit(lambda t: np.ones((t.size, 1)), 1, t_end - self.final.tail_s,
                                 np.nextafter(mid, -math.inf), m),
                       WindowFit(lambda t: np.ones((t.size, 1)), 1, mid, math.inf, m))
        self.initial = np.zeros(m)
        self.prev_t = start_s
        self.times: list[np.ndarray] = []
        self.values: list[np.ndarray] = []
        self.kept = 0
        self.blocks_t: list[tuple[float, float]] = []
        self.blocks_lo: list[np.ndarray] = []
        self.blocks_hi: list[np.ndarray] = []
        self.pending_t: list[np.ndarray] = []
        self.pending_y: list[np.ndarray] = []
        self.pending = 0
        self.period = math.nan

    def add(self, t, y) -> None:
        t, y = np.asarray(t, dtype=float), columns(y).astype(float)
        if t.size > 1 and not math.isfinite(self.period):
            self.period = float(t[1] - t[0])
        before = t < self.start_s
        if before.any():
            last = int(np.flatnonzero(before)[-1])
            self.initial = y[last].copy()
            self.prev_t = float(t[last])
        after = ~before
        t, y = t[after], y[after]
        if not t.size:
            return
        self.final.add(t, y)
        for half in self.halves:
            half.add(t, y)
        room = max(self.keep - self.kept, 0)
        if room:
            self.times.append(t[:room])
            self.values.append(y[:room])
            self.kept += min(room, t.size)
            t, y = t[room:], y[room:]
        if t.size:
            self.pending_t.append(t)
            self.pending_y.append(y)
            self.pending += t.size
            self._flush(final=False)

    def _flush(self, final: bool) -> None:
        if not self.pending_t:
            return
        t = np.concatenate(self.pending_t)
        y = np.concatenate(self.pending_y)
        whole = (t.size // self.block) * self.block if not final else t.size
        for lo in range(0, whole, self.block):
            part = slice(lo, min(lo + self.block, whole))
            self.blocks_t.append((float(t[part][0]), float(t[part][-1])))
            self.blocks_lo.append(y[part].min(axis=0))
            self.blocks_hi.append(y[part].max(axis=0))
        self.pending_t = [t[whole:]] if whole < t.size else []
        self.pending_y = [y[whole:]] if whole < t.size else []
        self.pending = t.size - whole

    def result(self) -> list[StepMetrics] | None:
        self._flush(final=True)
        finals = self.final.result()
        if finals is None or not self.times:
            return None
        t = np.concatenate(self.times)
        y = np.concatenate(self.values)
        bt = np.array(self.blocks_t).reshape(-1, 2)
        blo = np.array(self.blocks_lo).reshape(-1, y.shape[1])
        bhi = np.array(self.blocks_hi).reshape(-1, y.shape[1])
        first, second = (h.solve() for h in self.halves)
        drift = (second - first)[0] if first is not None and second is not None else \
            np.zeros(y.shape[1])
        return [self._one(t, y[:, j], bt, blo[:, j], bhi[:, j], finals[j].value,
                          float(self.initial[j]), float(drift[j]))
                for j in range(y.shape[1])]

    def _one(self, t, y, bt, blo, bhi, final, initial, drift) -> StepMetrics:
        period = self.period if math.isfinite(self.period) else 0.0
        start = self.start_s
        change = final - initial
        # the largest excursion, signed, and when
        lows = np.concatenate([y, blo]) - initial
        highs = np.concatenate([y, bhi]) - initial
        times = np.concatenate([t, bt[:, 0]])
        i_hi, i_lo = int(np.argmax(highs)), int(np.argmin(lows))
        if highs[i_hi] >= -lows[i_lo]:
            peak, peak_t = float(highs[i_hi]), float(times[i_hi])
        else:
            peak, peak_t = float(lows[i_lo]), float(times[i_lo])
        responds = change != 0 and abs(change) >= RESPONDS * abs(peak)
        if not responds:
            return StepMetrics(initial, final, False, peak, peak_t - start, None, None, None,
                               self.band, period, 0.0)
        # the peak in the direction of the change (the overshoot's)
        far = highs if change > 0 else lows
        i_far = int(np.argmax(far) if change > 0 else np.argmin(far))
        peak, peak_t = float(far[i_far]), float(times[i_far])
        sign = math.copysign(1.0, change)
        scale = abs(change)
        z = sign * (y - initial) / scale
        # blocks: the extreme in the direction of the change, for the crossings
        zb_far = sign * ((bhi if sign > 0 else blo) - initial) / scale
        prev = (self.prev_t, 0.0)
        crossings = []
        for level in RISE_LEVELS:
            at = _first_crossing(t, z, level, prev)
            if at is None and zb_far.size:
                hit = np.flatnonzero(zb_far >= level)
                at = float(bt[hit[0], 0]) if hit.size else None
            crossings.append(at)
        rise = None if None in crossings else crossings[1] - crossings[0]
        overshoot = 100.0 * max(sign * peak / scale - 1.0, 0.0)
        settling, resolution = self._settling(t, z, bt, blo, bhi, final, initial, sign,
                                              scale, period)
        drift_pct = 100.0 * sign * drift / scale
        if abs(drift_pct) > 100.0 * self.band / 2:
            settling = None   # still drifting over the tail: no final value yet
        return StepMetrics(initial, final, True, peak, peak_t - start, rise, overshoot,
                           settling, self.band, resolution, drift_pct)

    def _settling(self, t, z, bt, blo, bhi, final, initial, sign, scale, period):
        band = self.band
        if bt.size:
            zb_lo = (np.minimum(blo, bhi) - final) / scale
            zb_hi = (np.maximum(blo, bhi) - final) / scale
            out = np.flatnonzero((zb_lo < -band) | (zb_hi > band))
            if out.size:
                j = int(out[-1])
                if j == bt.shape[0] - 1:
                    return None, period * self.block
                return float(bt[j + 1, 0]) - self.start_s, period * self.block
        d = np.abs(z - 1.0)
        out = np.flatnonzero(d > band)
        if not out.size:
            return float(t[0]) - self.start_s, period
        i = int(out[-1])
        if i == t.size - 1:
            if bt.size:   # the kept part ends outside the band, the blocks are inside
                return float(bt[0, 0]) - self.start_s, period * self.block
            return None, period
        cross = t[i] + (d[i] - band) / (d[i] - d[i + 1]) * (t[i + 1] - t[i])
        return float(cross) - self.start_s, period


def step_metrics(time_s, y, *, start_s: float = 0.0, band: float = STEP_BAND,
                 tail: float = FINAL_TAIL) -> StepMetrics | list[StepMetrics]:
    """Rise time, overshoot and settling time of the response ``y`` to a step at
    ``start_s``.

    The change is from the value just before the step (0 when the step starts the run:
    the loop is at rest) to the final value, the mean over the last ``tail`` of the time
    after the step. The rise time goes from 10 % to 90 % of the change (first
    crossings, linear between samples); the overshoot is how far the response goes
    beyond the final value, in % of the change; the settling time is when it enters,
    for good, the band of ``band`` times the change around the final value (None if it
    is outside at the last sample, or the tail still drifts: its two halves' means
    differ by more than half the band). For ``1 - e^{-t/tau}`` these are ``tau ln 9``, 0
    and ``tau ln(1/band)``; a second-order step overshoots by
    ``exp(-pi zeta/sqrt(1 - zeta^2))``.

    A signal whose final change is under :data:`RESPONDS` of its largest excursion (an
    output the step only disturbs) gets ``responds=False`` and its peak only.

    Returns a :class:`StepMetrics`, or a list of them for an ``(n, m)`` ``y``.
    """
    t, values = check_record(time_s, y)
    if not 0 < band < 1:
        raise ConfigurationError(f"step_metrics: band = {band!r}: expected a fraction "
                                 "between 0 and 1")
    if not t[0] <= start_s < t[-1]:
        if start_s < t[0]:
            start_s = float(t[0])
        else:
            raise ConfigurationError(f"step_metrics: start_s = {start_s:g} s: the record "
                                     f"ends at {t[-1]:g} s")
    acc = StepAccumulator(start_s, t[-1], values.shape[1], band=band, tail=tail,
                          keep=t.size)
    return _run_whole(acc, t, values, np.ndim(y) == 1, "step_metrics: no sample after the step")
