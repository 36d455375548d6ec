"""Input waveforms of the time-domain simulation.

A :class:`Waveform` is a pure function of time, evaluated at the sample instants by the
simulation. Case-rate waveforms are in rad/s and reach the analog plant through a
first-order hold between samples (:mod:`mesg.digital.discretize`), so the case's
angular acceleration seen by the rotor is piecewise constant and consistent with the
profile; :meth:`Waveform.acceleration` gives that acceleration. Excitation waveforms are
in V and enter the DSP at the sample instants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mesg.choices import WAVEFORMS
from mesg.errors import ArgumentTypeError, ConfigurationError, ParameterFileError
from mesg.finite import real_array, real_number


def _number(waveform, name: str, **bounds) -> None:
    """Check field ``name`` of a frozen waveform (a finite real number within
    ``bounds``) and store it as a float; errors name the class and the field."""
    value = real_number(type(waveform).__name__, name, getattr(waveform, name), **bounds)
    object.__setattr__(waveform, name, value)


@dataclass(frozen=True)
class Waveform:
    """Base class: ``values(t)`` for an array of times in s.

    Every waveform checks its fields when built: finite real numbers (an
    :class:`~mesg.errors.ArgumentTypeError` for a wrong type, a
    :class:`~mesg.errors.ConfigurationError` for NaN, infinity or a value out of range,
    e.g. a frequency <= 0 or a chirp from a frequency to itself).
    :attr:`max_frequency_hz` is the highest frequency it holds (None for a waveform
    without one), which :func:`check_stimuli` compares with the Nyquist frequency.
    """

    @property
    def max_frequency_hz(self) -> float | None:
        """The highest frequency of the waveform, Hz (None: not a tone)."""
        return None

    def values(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def acceleration(self, t: np.ndarray, period_s: float) -> np.ndarray:
        """The piecewise-constant derivative the first-order hold applies between t and
        t + period_s (for a rate waveform: the case angular acceleration, rad/s^2)."""
        return (self.values(t + period_s) - self.values(t)) / period_s


@dataclass(frozen=True)
class Constant(Waveform):
    amplitude: float

    def __post_init__(self) -> None:
        _number(self, "amplitude")

    def values(self, t):
        return np.full(np.shape(t), float(self.amplitude))


@dataclass(frozen=True)
class Step(Waveform):
    amplitude: float
    start_s: float = 0.0

    def __post_init__(self) -> None:
        _number(self, "amplitude")
        _number(self, "start_s", unit="s")

    def values(self, t):
        return np.where(np.asarray(t) >= self.start_s, float(self.amplitude), 0.0)


@dataclass(frozen=True)
class Ramp(Waveform):
    slope: float  # units per second
    start_s: float = 0.0

    def __post_init__(self) -> None:
        _number(self, "slope")
        _number(self, "start_s", unit="s")

    def values(self, t):
        return self.slope * np.maximum(np.asarray(t) - self.start_s, 0.0)


@dataclass(frozen=True)
class SmoothStep(Waveform):
    """From 0 to ``level`` over ``rise_s`` along a raised cosine, then held: a constant
    rate reached without the transient overshoot a step would cause."""

    level: float
    rise_s: float

    def __post_init__(self) -> None:
        _number(self, "level")
        _number(self, "rise_s", positive=True, unit="s")

    def values(self, t):
        x = np.clip(np.asarray(t, dtype=float) / self.rise_s, 0.0, 1.0)
        return self.level * 0.5 * (1.0 - np.cos(math.pi * x))


@dataclass(frozen=True)
class Sine(Waveform):
    amplitude: float
    frequency_hz: float
    phase_rad: float = 0.0

    def __post_init__(self) -> None:
        _number(self, "amplitude")
        _number(self, "frequency_hz", positive=True, unit="Hz")
        _number(self, "phase_rad")

    @property
    def max_frequency_hz(self) -> float:
        return self.frequency_hz

    def values(self, t):
        return self.amplitude * np.sin(2 * math.pi * self.frequency_hz * np.asarray(t)
                                       + self.phase_rad)


@dataclass(frozen=True)
class Chirp(Waveform):
    """Logarithmic sweep from f0 to f1 over ``duration_s`` (then holds f1)."""

    amplitude: float
    f0_hz: float
    f1_hz: float
    duration_s: float

    def __post_init__(self) -> None:
        _number(self, "amplitude")
        _number(self, "f0_hz", positive=True, unit="Hz")
        _number(self, "f1_hz", positive=True, unit="Hz")
        _number(self, "duration_s", positive=True, unit="s")
        if self.f1_hz == self.f0_hz:
            raise ConfigurationError(f"Chirp: f0_hz = f1_hz = {self.f0_hz!r} Hz: a chirp "
                                     "sweeps between two different frequencies (use a Sine "
                                     "for one)")
        if not math.isfinite(math.log(self.f1_hz / self.f0_hz) / self.duration_s):
            raise ConfigurationError(f"Chirp: from {self.f0_hz:g} to {self.f1_hz:g} Hz in "
                                     f"{self.duration_s:g} s: the sweep rate overflows")

    @property
    def max_frequency_hz(self) -> float:
        return max(self.f0_hz, self.f1_hz)

    def values(self, t):
        t = np.minimum(np.asarray(t, dtype=float), self.duration_s)
        k = math.log(self.f1_hz / self.f0_hz) / self.duration_s
        phase = 2 * math.pi * self.f0_hz * np.expm1(k * t) / k
        return self.amplitude * np.sin(phase)


@dataclass(frozen=True)
class MultiSine(Waveform):
    amplitudes: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    phases_rad: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        fields = {"amplitudes": self.amplitudes, "frequencies_hz": self.frequencies_hz,
                  "phases_rad": self.phases_rad}
        for name, values in fields.items():
            if isinstance(values, (str, bytes)) or not isinstance(values, Sequence | np.ndarray):
                raise ArgumentTypeError(f"MultiSine: {name} = {values!r}: expected a "
                                        "sequence of real numbers")
            array = real_array("MultiSine", name, values)
            if array.ndim != 1:
                raise ConfigurationError(f"MultiSine: {name}: expected a 1-D sequence")
            object.__setattr__(self, name, tuple(float(v) for v in array))
        if not self.frequencies_hz:
            raise ConfigurationError("MultiSine: frequencies_hz is empty: give at least one "
                                     "frequency")
        if len(self.amplitudes) != len(self.frequencies_hz) or (
                self.phases_rad and len(self.phases_rad) != len(self.frequencies_hz)):
            raise ConfigurationError(
                f"MultiSine: {len(self.amplitudes)} amplitudes, {len(self.frequencies_hz)} "
                f"frequencies, {len(self.phases_rad)} phases: expected one amplitude (and "
                "one phase, if any) per frequency")
        for index, f in enumerate(self.frequencies_hz):
            if not f > 0:
                raise ConfigurationError(f"MultiSine: frequencies_hz[{index}] = {f!r}: "
                                         "expected a frequency > 0 Hz")
            if f in self.frequencies_hz[:index]:  # one tone twice: no response to tell apart
                raise ConfigurationError(f"MultiSine: frequencies_hz[{index}] = {f!r} is "
                                         "given twice: expected distinct tones")

    @property
    def max_frequency_hz(self) -> float:
        return max(self.frequencies_hz)

    def values(self, t):
        t = np.asarray(t, dtype=float)
        phases = self.phases_rad or (0.0,) * len(self.frequencies_hz)
        out = np.zeros(t.shape)
        for a, f, ph in zip(self.amplitudes, self.frequencies_hz, phases, strict=True):
            out += a * np.sin(2 * math.pi * f * t + ph)
        return out


@dataclass(frozen=True)
class Sampled(Waveform):
    """A profile given at times ``time_s`` (strictly increasing), linearly interpolated;
    it must cover the simulated interval."""

    time_s: np.ndarray
    samples: np.ndarray
    source: str = "<array>"

    def __post_init__(self) -> None:
        time_s = real_array("Sampled", "time_s", self.time_s)
        samples = real_array("Sampled", "samples", self.samples)
        if time_s.ndim != 1 or samples.shape != time_s.shape or time_s.size < 2:
            raise ConfigurationError(f"Sampled ({self.source}): time_s {time_s.shape} and "
                                     f"samples {samples.shape}: expected two 1-D arrays of "
                                     "the same length, at least 2")
        steps = np.flatnonzero(np.diff(time_s) <= 0)
        if steps.size:
            i = int(steps[0]) + 1
            raise ConfigurationError(f"Sampled ({self.source}): time_s[{i}] = "
                                     f"{float(time_s[i])!r} does not exceed time_s[{i - 1}] = "
                                     f"{float(time_s[i - 1])!r}: times must strictly increase")
        object.__setattr__(self, "time_s", time_s)
        object.__setattr__(self, "samples", samples)

    def values(self, t):
        t = np.asarray(t, dtype=float)
        if t.size and (t.min() < self.time_s[0] - 1e-12 or t.max() > self.time_s[-1] + 1e-12):
            raise ConfigurationError(
                f"{self.source}: the profile covers {self.time_s[0]:g} to {self.time_s[-1]:g}"
                f" s, the simulation needs {t.min():g} to {t.max():g} s")
        return np.interp(t, self.time_s, self.samples)


def read_profile_csv(path: str | Path, column: str) -> Sampled:
    """A rate profile from CSV: a header row, a ``time_s`` column and ``column``
    (rad/s).

    The file is read as :func:`mesg.files.read_csv_table` reads tables: a regular
    file (never a FIFO or a device) of at most :data:`mesg.files.CSV_LIMIT` bytes, a
    UTF-8 byte-order mark dropped, blank and ``#`` comment lines skipped, each column
    name at most once.

    Raises
    ------
    ParameterFileError
        Missing, unreadable or oversized file, missing or repeated columns,
        non-numeric or non-finite values (with the line and column), times not strictly
        increasing.
    """
    from mesg.files import read_csv_table

    table = read_csv_table(path, noun="profile file", error=ParameterFileError)
    if not table.header:
        raise ParameterFileError(f"{table.source}: empty profile file")
    header = table.header
    for needed in ("time_s", column):
        if needed not in header:
            raise ParameterFileError(f"{table.where()}: no column '{needed}'; the header "
                                     f"has {', '.join(header)}")
    it, iv = header.index("time_s"), header.index(column)
    times, values = [], []
    for number, cells in table.rows:
        try:
            t, v = float(cells[it]), float(cells[iv])
        except (ValueError, IndexError):
            raise ParameterFileError(f"{table.where(number)}: {','.join(cells).strip()!r}: "
                                     f"expected numbers in time_s and {column}") from None
        for name, value in (("time_s", t), (column, v)):
            if not math.isfinite(value):
                raise ParameterFileError(f"{table.where(number)}: {name} = {value!r}: "
                                         "non-finite value; expected a finite number")
        if times and t <= times[-1]:
            raise ParameterFileError(f"{table.where(number)}: time_s = {t:g} does not "
                                     f"increase (previous {times[-1]:g})")
        times.append(t)
        values.append(v)
    if len(times) < 2:
        raise ParameterFileError(f"{table.source}: a profile needs at least 2 rows")
    return Sampled(np.array(times), np.array(values), table.source)


def fit_sine(time_s: np.ndarray, signal: np.ndarray, frequency_hz: float) -> complex:
    """Complex amplitude A e^{i phi} of signal ~ A sin(2 pi f t + phi) + offset, by least
    squares over the whole record (exact for any record length, unlike a correlation)."""
    w = 2 * math.pi * frequency_hz * np.asarray(time_s, dtype=float)
    X = np.column_stack([np.sin(w), np.cos(w), np.ones(w.size)])
    a, b, _ = np.linalg.lstsq(X, np.asarray(signal), rcond=None)[0]
    return complex(a, b)


def tone(time_s: np.ndarray, signal: np.ndarray, frequency_hz: float,
         periods: int | None = None) -> complex:
    """Complex amplitude A e^{i phi} of ``signal`` ~ A sin(2 pi f t + phi) + offset,
    least-squares over the last whole ``periods`` of the record (default: the whole
    periods of its second half, leaving the first half to the transient).
    """
    t = np.asarray(time_s, dtype=float)
    span = (t[-1] - t[0]) if periods else (t[-1] - t[0]) / 2
    whole = int(span * frequency_hz)
    if whole < 1:
        raise ConfigurationError(f"record of {span:g} s is shorter than one period of "
                                 f"{frequency_hz:g} Hz")
    use = min(whole, periods) if periods else whole
    keep = t >= t[-1] - use / frequency_hz
    return fit_sine(t[keep], np.asarray(signal)[keep], frequency_hz)




def check_stimuli(stimuli, sample_rate_hz: float, function: str = "simulate",
                  inputs: tuple[str, ...] | None = None) -> None:
    """The checks of a ``stimuli`` argument (:func:`mesg.digital.simulate.simulate`): a
    mapping of loop input names (``inputs``, default the standard
    :data:`mesg.choices.INPUTS`) to :class:`Waveform` objects, every tone below the
    Nyquist frequency ``sample_rate_hz / 2``.

    Raises
    ------
    ArgumentTypeError
        Not a mapping, or a value that is not a Waveform (e.g. a number).
    ConfigurationError
        An unknown input name, or a frequency at or above Nyquist.
    """
    from collections.abc import Mapping

    from mesg.choices import INPUTS

    allowed = INPUTS if inputs is None else inputs
    if not isinstance(stimuli, Mapping):
        raise ArgumentTypeError(f"{function}: stimuli = {stimuli!r}: expected a mapping of "
                                f"input names ({', '.join(allowed)}) to waveforms")
    nyquist = sample_rate_hz / 2
    for name, waveform in stimuli.items():
        if name not in allowed:
            raise ConfigurationError(f"{function}: input {name!r}: expected one of "
                                     f"{', '.join(allowed)}")
        if not isinstance(waveform, Waveform):
            raise ArgumentTypeError(
                f"{function}: stimuli[{name!r}] = {waveform!r}: expected a waveform "
                "(mesg.digital.inputs.Constant, Step, Ramp, SmoothStep, Sine, Chirp, "
                "MultiSine, Sampled)")
        top = waveform.max_frequency_hz
        if top is not None and top >= nyquist:
            raise ConfigurationError(f"{function}: stimuli[{name!r}]: {top:g} Hz: must lie "
                                     f"below the Nyquist frequency {nyquist:g} Hz of the DSP")


def make_waveform(kind: str, *, amplitude: float, frequency_hz: Sequence[float] = (),
                  duration_s: float = 1.0, start_s: float = 0.0,
                  profile: Sampled | None = None) -> Waveform:
    """A waveform by name (the CLI's ``--waveform``).

    Raises
    ------
    ConfigurationError
        An unknown kind, a missing or wrong number of frequencies, a bad value (the
        waveform's own checks).
    """
    if kind == "constant":
        return Constant(amplitude)
    if kind == "step":
        return Step(amplitude, start_s)
    if kind == "ramp":
        return Ramp(amplitude, start_s)
    if kind in ("sine", "chirp", "multisine") and not frequency_hz:
        raise ConfigurationError(f"--waveform {kind} needs --freq-hz")
    if kind == "sine":
        if len(frequency_hz) != 1:
            raise ConfigurationError(f"--waveform sine takes one --freq-hz, got "
                                     f"{len(frequency_hz)}; use --waveform multisine")
        return Sine(amplitude, frequency_hz[0])
    if kind == "chirp":
        if len(frequency_hz) != 2:
            raise ConfigurationError("--waveform chirp needs --freq-hz F0,F1")
        return Chirp(amplitude, frequency_hz[0], frequency_hz[1], duration_s)
    if kind == "multisine":
        return MultiSine(tuple(amplitude for _ in frequency_hz), tuple(frequency_hz))
    if kind == "csv":
        if profile is None:
            raise ConfigurationError("--waveform csv needs --profile FILE")
        return profile
    raise ConfigurationError(f"--waveform {kind!r}: expected one of {', '.join(WAVEFORMS)}")
