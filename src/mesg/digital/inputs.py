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
from mesg.errors import ConfigurationError, ParameterFileError


@dataclass(frozen=True)
class Waveform:
    """Base class: ``values(t)`` for an array of times in s."""

    def values(self, t: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def acceleration(self, t: np.ndarray, period_s: float) -> np.ndarray:
        """The piecewise-constant derivative the first-order hold applies between t and
        t + period_s (for a rate waveform: the case angular acceleration, rad/s^2)."""
        return (self.values(t + period_s) - self.values(t)) / period_s


@dataclass(frozen=True)
class Constant(Waveform):
    amplitude: float

    def values(self, t):
        return np.full(np.shape(t), float(self.amplitude))


@dataclass(frozen=True)
class Step(Waveform):
    amplitude: float
    start_s: float = 0.0

    def values(self, t):
        return np.where(np.asarray(t) >= self.start_s, float(self.amplitude), 0.0)


@dataclass(frozen=True)
class Ramp(Waveform):
    slope: float  # units per second
    start_s: float = 0.0

    def values(self, t):
        return self.slope * np.maximum(np.asarray(t) - self.start_s, 0.0)


@dataclass(frozen=True)
class SmoothStep(Waveform):
    """From 0 to ``level`` over ``rise_s`` along a raised cosine, then held: a constant
    rate reached without the transient overshoot a step would cause."""

    level: float
    rise_s: float

    def values(self, t):
        x = np.clip(np.asarray(t, dtype=float) / self.rise_s, 0.0, 1.0)
        return self.level * 0.5 * (1.0 - np.cos(math.pi * x))


@dataclass(frozen=True)
class Sine(Waveform):
    amplitude: float
    frequency_hz: float
    phase_rad: float = 0.0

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

    Raises
    ------
    ParameterFileError
        Missing file or columns, non-numeric or non-finite values (with the line),
        times not strictly increasing.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise ParameterFileError(f"{path}: no such profile file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterFileError(f"{path}: cannot read profile ({exc})") from None
    if not lines:
        raise ParameterFileError(f"{path}: empty profile file")
    header = [h.strip() for h in lines[0].split(",")]
    for needed in ("time_s", column):
        if needed not in header:
            raise ParameterFileError(f"{path} (line 1): no column '{needed}'; the header has "
                                     f"{', '.join(header)}")
    it, iv = header.index("time_s"), header.index(column)
    times, values = [], []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        try:
            t, v = float(cells[it]), float(cells[iv])
        except (ValueError, IndexError):
            raise ParameterFileError(f"{path} (line {number}): {line.strip()!r}: expected "
                                     "numbers in time_s and " + column) from None
        if not (math.isfinite(t) and math.isfinite(v)):
            raise ParameterFileError(f"{path} (line {number}): non-finite value")
        if times and t <= times[-1]:
            raise ParameterFileError(f"{path} (line {number}): time_s = {t:g} does not "
                                     f"increase (previous {times[-1]:g})")
        times.append(t)
        values.append(v)
    if len(times) < 2:
        raise ParameterFileError(f"{path}: a profile needs at least 2 rows")
    return Sampled(np.array(times), np.array(values), str(path))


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




def make_waveform(kind: str, *, amplitude: float, frequency_hz: Sequence[float] = (),
                  duration_s: float = 1.0, start_s: float = 0.0,
                  profile: Sampled | None = None) -> Waveform:
    """A waveform by name (the CLI's ``--waveform``)."""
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
