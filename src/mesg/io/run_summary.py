"""The waveform's own figures in a run's summary (``mesg simulate``).

A sine has its steady-state amplitude and phase (:mod:`mesg.io.run`); the other
waveforms get theirs from :mod:`mesg.digital.metrics` and :mod:`mesg.digital.tones`:

* step: 10-90 % rise time, overshoot, settling time into the 2 % band, final value;
* ramp: the steady slope per unit input slope, the lag and the tracking error;
* constant: the steady value (last 10 % of the run) and its ripple;
* multisine: the response at each tone;
* chirp: the response identified at up to 7 frequencies of the sweep, and which part
  of the sweep was too fast to identify.

Every figure is per unit input (V per deg/s for a rate, V/V for an excitation), for every
output, in the order of :data:`mesg.digital.model.Y_NAMES`. The same accumulators
serve a run in memory and a run streamed to CSV chunk by chunk (:class:`Collector`), so
both print the same lines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.digital import metrics as m
from mesg.digital import tones
from mesg.digital.inputs import Chirp, Constant, MultiSine, Ramp, Step, Waveform
from mesg.digital.model import Y_NAMES

__all__ = ["STARTUP_TRANSIENT_S", "Collector", "RunMetrics", "Saturation",
           "SaturationTracker", "collect", "collect_before", "collect_csv_before",
           "event_lines", "metric_lines", "saturation_of"]

#: Saturation that ends within this time of the run's first sample is the loop's
#: start-up transient (the controller's states filling from zero), not the stimulus.
STARTUP_TRANSIENT_S = 5e-3

#: Blocks of a streamed step past :data:`mesg.digital.metrics.STEP_KEEP` (at most this
#: many, whatever the run's length).
_MAX_BLOCKS = 1 << 14


@dataclass(frozen=True)
class RunMetrics:
    """The figures of one run for its waveform.

    Attributes
    ----------
    kind : str
        ``step``, ``ramp``, ``constant``, ``multisine`` or ``chirp``.
    values : list
        One entry per output of :data:`~mesg.digital.model.Y_NAMES`: a
        :class:`~mesg.digital.metrics.StepMetrics`, :class:`~mesg.digital.metrics.
        RampMetrics`, :class:`~mesg.digital.metrics.SteadyValue`; for a multisine the
        complex amplitudes at its tones (ndarray); for a chirp a list of
        :class:`~mesg.digital.tones.ChirpPoint` (all outputs in each).
    waveform : Waveform
    note : str
        Why some figures are missing (a chirp too fast for part of its sweep, a record
        too short for a multisine), or "".
    """

    kind: str
    values: list
    waveform: Waveform
    note: str = ""


class Collector:
    """The accumulator of a waveform's figures, fed the run's samples in order (whole,
    or chunk by chunk) with :meth:`add`; :meth:`result` gives the :class:`RunMetrics`.

    Parameters
    ----------
    waveform : Waveform
    steps, period_s : int, float
        The run's samples and sample period.
    """

    def __init__(self, waveform: Waveform, steps: int, period_s: float) -> None:
        self.waveform = waveform
        t_end = (steps - 1) * period_s
        n = len(Y_NAMES)
        self.note = ""
        self.kind: str | None = None
        self.acc = None
        late = getattr(waveform, "start_s", 0.0) >= t_end
        silent = (isinstance(waveform, Chirp) and waveform.amplitude == 0) or (
            isinstance(waveform, MultiSine) and not any(waveform.amplitudes))
        if silent:
            self.note = "the input is 0: no response to identify"
        elif isinstance(waveform, Step | Ramp) and late:
            self.note = (f"{'step' if isinstance(waveform, Step) else 'ramp'}: it starts at "
                         f"{waveform.start_s:g} s, after the run's last sample "
                         f"({t_end:g} s): nothing to measure")
        elif isinstance(waveform, Step):
            start = min(max(waveform.start_s, 0.0), t_end)
            after = max(steps - int(math.ceil(start / period_s)), 1)
            block = max(64, math.ceil(max(after - m.STEP_KEEP, 0) / _MAX_BLOCKS))
            self.kind, self.acc = "step", m.StepAccumulator(start, t_end, n, block=block)
        elif isinstance(waveform, Ramp) and waveform.slope != 0:
            self.kind, self.acc = "ramp", m.RampAccumulator(waveform.slope, waveform.start_s,
                                                            t_end, n)
        elif isinstance(waveform, Constant):
            self.kind, self.acc = "constant", m.SteadyAccumulator(t_end, n)
        elif isinstance(waveform, MultiSine) and len(waveform.frequencies_hz) > 1:
            start = tones.tone_window_start(0.0, t_end, waveform.frequencies_hz)
            if start is None:
                self.note = (f"multisine: the run's second half ({t_end / 2:g} s) is "
                             f"shorter than a period of {min(waveform.frequencies_hz):g} Hz; "
                             "lengthen --duration-s")
            else:
                self.kind = "multisine"
                self.acc = tones.ToneAccumulator(waveform.frequencies_hz, start, n)
        elif isinstance(waveform, Chirp):
            self.kind = "chirp"
            self.acc = tones.ChirpAccumulator(waveform.amplitude, waveform.f0_hz,
                                          waveform.f1_hz, waveform.duration_s, t_end, n)
            self.note = _chirp_note(waveform, self.acc)

    def add(self, time_s: np.ndarray, signals: dict[str, np.ndarray]) -> None:
        """Samples with outputs (none after a lost rotor)."""
        if self.acc is not None and time_s.size:
            self.acc.add(time_s, np.column_stack([signals[name] for name in Y_NAMES]))

    def result(self) -> RunMetrics | None:
        if self.acc is None:
            return RunMetrics("none", [], self.waveform, self.note) if self.note else None
        found = self.acc.result()
        if found is None:
            return None
        if self.kind == "multisine":
            found = [found[:, j] for j in range(found.shape[1])]
        return RunMetrics(self.kind, found, self.waveform, self.note)


def _chirp_note(chirp: Chirp, acc: tones.ChirpAccumulator) -> str:
    lo, hi = sorted((chirp.f0_hz, chirp.f1_hz))
    reached = [w[0] for w in acc.windows]
    rate = abs(math.log(chirp.f1_hz / chirp.f0_hz)) / chirp.duration_s
    width = 2 ** (tones.CHIRP_WIDTH_OCTAVES / 2) - 2 ** (-tones.CHIRP_WIDTH_OCTAVES / 2)
    # a third octave centred on f holds f width / rate cycles: the duration that gives
    # CHIRP_MIN_CYCLES at the lowest centre
    lowest = lo * 2 ** (tones.CHIRP_WIDTH_OCTAVES / 2)
    needed = tones.CHIRP_MIN_CYCLES * chirp.duration_s * rate / (lowest * width)
    if not reached:
        return (f"chirp: it sweeps {lo:g}-{hi:g} Hz too fast to identify a response (fewer "
                f"than {tones.CHIRP_MIN_CYCLES:g} cycles per third octave); a --duration-s of "
                f"{needed:.3g} s would reach {lowest:.3g} Hz")
    if min(reached) > lowest * 1.001:
        return (f"chirp: below {min(reached):.3g} Hz it sweeps too fast to identify (fewer "
                f"than {tones.CHIRP_MIN_CYCLES:g} cycles per third octave); a --duration-s of "
                f"{needed:.3g} s would reach {lowest:.3g} Hz")
    return ""


def collect(result, waveform: Waveform) -> RunMetrics | None:
    """:class:`Collector` over a run in memory (its samples up to a lost rotor)."""
    t = result.time_s
    if t.size < 2:
        return None
    period = float(t[1] - t[0])
    collector = Collector(waveform, t.size, period)
    held = t.size if result.lost_at_s is None else int(round(result.lost_at_s / period))
    collector.add(t[:held], {name: result.signals[name][:held] for name in Y_NAMES})
    return collector.result()


def collect_before(result, waveform: Waveform, end_index: int) -> RunMetrics | None:
    """:class:`Collector` over the samples of a run in memory before ``end_index`` (e.g.
    the first saturated sample of a run that then lost its rotor)."""
    t = result.time_s
    held = min(int(end_index), t.size)
    if held < 2:
        return None
    collector = Collector(waveform, held, float(t[1] - t[0]))
    collector.add(t[:held], {name: result.signals[name][:held] for name in Y_NAMES})
    return collector.result()


def collect_csv_before(path: str, waveform: Waveform, end_index: int, period_s: float,
                       *, block_rows: int = 20000) -> RunMetrics | None:
    """:class:`Collector` over the first ``end_index`` samples of a run's CSV
    (:func:`mesg.io.run.write_run`), read back in blocks of ``block_rows`` (a streamed run
    that lost its rotor: its figures up to the first saturation)."""
    if end_index < 2:
        return None
    collector = Collector(waveform, int(end_index), period_s)
    with open(path, encoding="utf-8") as stream:
        names = stream.readline().strip().split(",")
        where = [names.index(name) for name in ("time_s", *Y_NAMES)]
        rows: list[list[float]] = []
        taken = 0

        def feed() -> None:
            block = np.array(rows, dtype=float)
            collector.add(block[:, 0], {name: block[:, k + 1]
                                        for k, name in enumerate(Y_NAMES)})
            rows.clear()

        for line in stream:
            if taken >= end_index:
                break
            if line.startswith("#") or not line.strip():
                continue
            fields = line.split(",")
            rows.append([float(fields[k]) for k in where])
            taken += 1
            if len(rows) >= block_rows:
                feed()
        if rows:
            feed()
    return collector.result()


# --------------------------------------------------------------------------------------
# The DAC's saturation and the run's events
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Saturation:
    """When the DAC saturated in a run.

    Attributes
    ----------
    count, samples : int
        Saturated samples, and the samples looked at (up to a lost rotor).
    first_s, last_s : float or None
        The times of the first and last saturated samples (None: never saturated).
    first_index : int or None
        The index of the first saturated sample.
    episodes : int
        Runs of consecutive saturated samples.
    """

    count: int
    samples: int
    first_s: float | None
    last_s: float | None
    first_index: int | None
    episodes: int

    @property
    def startup_only(self) -> bool:
        """Every saturated sample lies within :data:`STARTUP_TRANSIENT_S` of the start."""
        return self.last_s is not None and self.last_s <= STARTUP_TRANSIENT_S


class SaturationTracker:
    """:class:`Saturation` of a run fed in order, whole or chunk by chunk (:meth:`add`)."""

    def __init__(self) -> None:
        self.count = self.samples = self.episodes = 0
        self.first_s: float | None = None
        self.last_s: float | None = None
        self.first_index: int | None = None
        self._previous = False

    def add(self, time_s: np.ndarray, saturated: np.ndarray) -> None:
        """The next samples' times and saturation flags."""
        flags = np.asarray(saturated, dtype=bool)
        hits = np.flatnonzero(flags)
        if hits.size:
            if self.first_s is None:
                self.first_s = float(time_s[hits[0]])
                self.first_index = self.samples + int(hits[0])
            self.last_s = float(time_s[hits[-1]])
            starts = np.flatnonzero(np.diff(np.concatenate([[self._previous], flags])
                                            .astype(np.int8)) == 1)
            self.episodes += int(starts.size)
            self.count += int(hits.size)
        if flags.size:
            self._previous = bool(flags[-1])
        self.samples += int(flags.size)

    def result(self) -> Saturation:
        return Saturation(self.count, self.samples, self.first_s, self.last_s,
                          self.first_index, self.episodes)


def saturation_of(time_s: np.ndarray, saturated: np.ndarray, held: int | None = None
                  ) -> Saturation:
    """:class:`Saturation` of a run in memory, over its first ``held`` samples (all by
    default; those up to a lost rotor)."""
    tracker = SaturationTracker()
    end = len(time_s) if held is None else min(int(held), len(time_s))
    tracker.add(np.asarray(time_s)[:end], np.asarray(saturated)[:end])
    return tracker.result()


def _saturation_line(sat: Saturation, input_name: str, waveform: Waveform,
                     lost: bool) -> str:
    of = (f"{sat.count} of the {sat.samples} samples up to the loss" if lost
          else f"{sat.count} of {sat.samples} samples")
    if not sat.count:
        return f"DAC saturated: no ({of})"
    if sat.startup_only:
        return (f"DAC saturated: during the start-up transient only (the first "
                f"{_ms(sat.last_s)}: {of})")
    span = (f"at t = {sat.first_s:g} s" if sat.first_s == sat.last_s
            else f"from t = {sat.first_s:g} s to {sat.last_s:g} s")
    if sat.episodes > 1:
        span += f" in {sat.episodes} episodes"
    if isinstance(waveform, Ramp):
        value = float(waveform.values(np.array([sat.first_s]))[0])
        u = _Units(input_name, 1.0)
        span += f" (first at an input of {u.input(value)})"
    return f"DAC saturated: {span} ({of})"


def event_lines(saturation: Saturation, *, input_name: str, waveform: Waveform,
                lost_at_s: float | None, contact_at_s: float | None,
                contact_tilt_rad: float | None, max_tilt_rad: float | None) -> list[str]:
    """The run's events in time order: the DAC's saturation (from its first saturated
    sample; a run that never saturated says so last), the rim's first contact with the
    electrodes and the loss of the rotor."""
    timed = []
    if lost_at_s is not None:
        timed.append((lost_at_s, 2, "rotor lost: position reading left the ADC range at "
                                    f"{lost_at_s:g} s"))
    if contact_at_s is not None:
        timed.append((contact_at_s, 1, f"rotor contact at t = {contact_at_s:g} s: tilt "
                                       f"{1e6 * contact_tilt_rad:.6g} urad >= gap/radius "
                                       f"{1e6 * max_tilt_rad:.6g} urad"))
    line = _saturation_line(saturation, input_name, waveform, lost_at_s is not None)
    when = saturation.first_s if saturation.first_s is not None else math.inf
    timed.append((when, 0, line))
    return [text for _, _, text in sorted(timed, key=lambda event: event[:2])]


# --------------------------------------------------------------------------------------
# The lines
# --------------------------------------------------------------------------------------

def _ms(seconds: float) -> str:
    return f"{1e3 * seconds:.3g} ms" if abs(seconds) < 1 else f"{seconds:.4g} s"


class _Units:
    """Per unit input: V per deg/s for a rate (rad/s inside), V/V for an excitation."""

    def __init__(self, input_name: str, amplitude: float) -> None:
        self.rate = input_name.startswith("rate")
        self.amplitude = amplitude
        self.per = "V per deg/s" if self.rate else "V/V"
        self.scale = math.radians(1.0) if self.rate else 1.0

    def gain(self, value: float) -> str:
        """An output value per unit input amplitude (in V with an input of 0)."""
        if self.amplitude == 0:
            return f"{value:.6g} V"
        return f"{value / self.amplitude * self.scale:.6g} {self.per}"

    def input(self, value: float) -> str:
        """A value in the input's units (deg/s or mV)."""
        return (f"{math.degrees(value):.4g} deg/s" if self.rate
                else f"{1e3 * value:.4g} mV")


def _step_line(name: str, s: m.StepMetrics, u: _Units, period_s: float) -> str:
    if not s.responds:
        return (f"{name}: settles at {u.gain(s.final - s.initial)} after a peak of "
                f"{u.gain(s.peak)} at {_ms(s.peak_time_s)} (a final change under "
                f"{100 * m.RESPONDS:g} % of the peak: no rise, overshoot or settling figures)")
    rise = (f"10-90 % rise {_ms(s.rise_time_s)}" if s.rise_time_s is not None
            else "never reaches 90 % of the change")
    if s.settling_time_s is None:
        drifting = abs(s.drift_pct) > 100 * s.band / 2
        settle = (f"not settled within {100 * s.band:g} % by the end of the run"
                  + (f" (still drifting {s.drift_pct:+.2g} % of the change over its last "
                     f"{100 * m.FINAL_TAIL:g} %)" if drifting else "")
                  + "; lengthen --duration-s")
    else:
        settle = f"settles within {100 * s.band:g} % in {_ms(s.settling_time_s)}"
        if s.resolution_s > 1.5 * period_s:
            settle += (f" (to {_ms(s.resolution_s)}: a streamed run keeps every sample of "
                       f"its first {m.STEP_KEEP * period_s:g} s after the step only)")
    return (f"{name}: step to {u.gain(s.final - s.initial)}: {rise}, overshoot "
            f"{s.overshoot_pct:.3g} %, {settle}")


def _ramp_line(name: str, r: m.RampMetrics, u: _Units, slope: float) -> str:
    if not r.follows:
        return (f"{name}: does not follow the ramp: {r.value:.6g} V at the end, slope "
                f"{r.gain * slope:.3g} V/s")
    where = f"{_ms(r.lag_s)} behind" if r.lag_s >= 0 else f"{_ms(-r.lag_s)} ahead of"
    return (f"{name}: follows the ramp with {u.gain(r.gain * slope)}, {where} it: tracking "
            f"error {u.input(r.tracking_error)} at {u.input(slope)} per s")


def metric_lines(metrics: RunMetrics | None, input_name: str, amplitude: float,
                 period_s: float) -> list[str]:
    """The summary lines of ``metrics`` (none for None)."""
    if metrics is None:
        return []
    u = _Units(input_name, amplitude)
    lines = []
    if metrics.kind == "step":
        start = metrics.waveform.start_s
        per = "per unit step" if amplitude else "in V (the step is 0)"
        lines.append(f"step of {u.input(amplitude)} at t = {start:g} s; {per}, times "
                     f"from the step (final value: the mean of the last "
                     f"{100 * m.FINAL_TAIL:g} %):")
        lines += [_step_line(name, s, u, period_s) for name, s in zip(Y_NAMES, metrics.values,
                                                             strict=True)]
    elif metrics.kind == "ramp":
        slope = metrics.waveform.slope
        window = metrics.values[0].window_s
        lines.append(f"ramp of {u.input(slope)} per s from t = {metrics.waveform.start_s:g} "
                     f"s; line fitted over {window[0]:g}-{window[1]:g} s:")
        lines += [_ramp_line(name, r, u, slope) for name, r in zip(Y_NAMES, metrics.values,
                                                                     strict=True)]
    elif metrics.kind == "constant":
        tail = metrics.values[0].tail_s
        lines.append(f"constant {u.input(amplitude)}; steady values over the last {tail:g} s:")
        lines += [f"{name}: steady {u.gain(v.value)} (ripple {v.ripple:.3g} V peak to peak)"
                  for name, v in zip(Y_NAMES, metrics.values, strict=True)]
    elif metrics.kind == "multisine":
        freqs = metrics.waveform.frequencies_hz
        amps = metrics.waveform.amplitudes
        lines.append(f"multisine at {', '.join(f'{f:g}' for f in freqs)} Hz; response at "
                     "each tone (fitted together over the run's second half):")
        for name, values in zip(Y_NAMES, metrics.values, strict=True):
            parts = [f"{f:g} Hz {_Units(input_name, a).gain(abs(v))}, "
                     f"{math.degrees(np.angle(v)):.2f} deg"
                     for f, a, v in zip(freqs, amps, values, strict=True)]
            lines.append(f"{name}: " + "; ".join(parts))
    elif metrics.kind == "chirp":
        points = metrics.values
        if points:
            lines.append(f"chirp {metrics.waveform.f0_hz:g}-{metrics.waveform.f1_hz:g} Hz; "
                         "response at its instantaneous frequency (fitted over a third "
                         "octave of the sweep each):")
            for j, name in enumerate(Y_NAMES):
                parts = [f"{p.frequency_hz:.4g} Hz {u.gain(abs(p.response[j]) * amplitude)}, "
                         f"{math.degrees(np.angle(p.response[j])):.2f} deg" for p in points]
                lines.append(f"{name}: " + "; ".join(parts))
    if metrics.note:
        lines.append(metrics.note)
    return lines
