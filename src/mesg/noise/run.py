"""A long noise run of the digital loop: every source at once, in bounded memory.

:func:`noise_run` drives the Lur'e loop of :func:`mesg.noise.inputs.noise_system`
through the compiled engine chunk by chunk (each chunk continues from the previous
one's final state; the generators carry their filter states), with the ADC and DAC
quantising for real. It keeps only what the analyses need, so a one-hour record at
20 kHz (7.2e7 samples) needs a few tens of MB:

* a **Welch PSD** of the rate outputs and the position at the full rate, accumulated
  segment by segment (Hann window, 50 % overlap, each segment's mean removed, scaled as
  scipy.signal.welch's one-sided density), and
* the **block averages** of the rate outputs over ``decimation`` samples, the series the
  Allan deviation needs: the overlapping Allan variance at tau = m * decimation * T of
  the averages is the full-rate series' at those taus (the average of averages over
  aligned blocks), so nothing is lost at the taus it reports.

The loop starts in the steady state of the constant applied case rate (no onset
transient) and the first ``settle_s`` are run and discarded, so that the noise's own
start (the loop's states at rest) does not enter the statistics. A record whose rotor
is lost (its position leaves the ADC range) keeps the statistics of the samples before,
and says when.

Generators: each active source channel is its own stream of
:mod:`mesg.noise.generate`, seeded by a child of the run's generator
(``rng.spawn``) in the fixed order of :func:`~mesg.noise.propagate.resolve_sources`,
so a run is reproducible from its seed and independent of the chunk size.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mesg.digital.engine import pack, run
from mesg.digital.model import W_COLUMNS, DigitalOptions
from mesg.errors import ConfigurationError
from mesg.guard import LoopStability, guard_loop
from mesg.loop.config import Loop
from mesg.loop.description import pair
from mesg.noise.generate import NoiseStream
from mesg.noise.inputs import digital_columns, noise_system
from mesg.noise.propagate import analysis_options, resolve_sources
from mesg.noise.sources import NoiseModel

CHUNK_STEPS = 1 << 16
#: Run and discarded before a record, s: the loop's states reach the noise's steady state.
DEFAULT_SETTLE_S = 2.0
#: What a run records (the first four outputs of :data:`mesg.noise.propagate.OUTPUTS`).
RUN_OUTPUTS = pair("rate_out") + pair("pos")
#: About 4 h at 20 kHz: the block averages (and the Allan deviation's copies of them)
#: stay within a few GB.
MAX_RUN_STEPS = 300_000_000


@dataclass(frozen=True)
class NoiseRun:
    """What a noise run keeps.

    Attributes
    ----------
    duration_s : float
        Recorded length (after the settling), s.
    sample_rate_hz : float
    frequency_hz : ndarray
        The Welch axis (0 excluded).
    psd : ndarray, shape (n_f, 4)
        One-sided PSD of rate_out_x, rate_out_y, pos_x, pos_y, V^2/Hz.
    segments : int
        Welch segments averaged.
    averages : ndarray, shape (n_blocks, 2)
        Block means of rate_out_x and rate_out_y, V.
    decimation : int
        Samples per block.
    saturated_samples : int
        Samples at which the DAC clipped (the linear analysis does not hold there).
    lost_at_s : float or None
        When the rotor was lost (the run stops there).
    stability : LoopStability
        Of the digital loop that ran.
    """

    duration_s: float
    sample_rate_hz: float
    frequency_hz: np.ndarray
    psd: np.ndarray
    segments: int
    averages: np.ndarray
    decimation: int
    saturated_samples: int
    lost_at_s: float | None
    stability: LoopStability

    @property
    def average_rate_hz(self) -> float:
        """The sample rate of :attr:`averages`."""
        return self.sample_rate_hz / self.decimation


class _Welch:
    """Streaming Welch estimate over consecutive samples (50 % overlap, Hann)."""

    def __init__(self, nperseg: int, channels: int, sample_rate_hz: float) -> None:
        self.n = nperseg
        self.window = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nperseg) / nperseg)  # periodic
        self.scale = 1.0 / (sample_rate_hz * np.sum(self.window ** 2))
        self.buffer = np.empty((0, channels))
        self.sum = np.zeros((nperseg // 2 + 1, channels))
        self.count = 0

    def add(self, x: np.ndarray) -> None:
        data = np.concatenate([self.buffer, x]) if self.buffer.size else x
        step = self.n // 2
        start = 0
        while start + self.n <= data.shape[0]:
            seg = data[start:start + self.n]
            seg = (seg - seg.mean(axis=0)) * self.window[:, None]
            self.sum += np.abs(np.fft.rfft(seg, axis=0)) ** 2
            self.count += 1
            start += step
        self.buffer = data[start:].copy()

    def result(self) -> np.ndarray:
        psd = self.sum * (self.scale / self.count)
        psd[1:-1] *= 2.0       # one-sided: every bin but 0 Hz and Nyquist (n is even)
        return psd


def run_options(noise: NoiseModel, options: DigitalOptions | None) -> DigitalOptions:
    """The DSP of a noise run: ``options``' method and prewarp, the noise model's ADC and
    DAC resolutions and ADC range."""
    base = analysis_options(options)
    return DigitalOptions(method=base.method, prewarp_hz=base.prewarp_hz,
                          adc_bits=noise.adc_bits or None, adc_range_v=noise.adc_range_v,
                          dac_bits=noise.dac_bits or None)


def noise_run(loop: Loop, noise: NoiseModel, duration_s: float, rng: np.random.Generator, *,
              options: DigitalOptions | None = None, settle_s: float = DEFAULT_SETTLE_S,
              decimation: int = 20, nperseg: int = 1 << 15,
              f_low_hz: float | None = None, chunk_steps: int = CHUNK_STEPS,
              allow_unstable: bool = False,
              progress: Callable[[float], None] | None = None) -> NoiseRun:
    """Run the digital loop with every source of ``noise`` for ``duration_s``.

    Parameters
    ----------
    loop : Loop
    noise : NoiseModel
    duration_s : float
        Recorded length after the settling, s.
    rng : numpy.random.Generator
        The run's generator; each source channel draws from its own child.
    options : DigitalOptions, optional
        The DSP's method and prewarp (its ADC/DAC settings are the noise model's).
    settle_s : float
        Run and discarded first, s.
    decimation : int
        Samples per block average kept for the Allan deviation.
    nperseg : int
        Welch segment length, samples.
    f_low_hz : float, optional
        Lowest frequency of the flicker laws; default 0.1 / (duration_s + settle_s).
    chunk_steps : int
        Samples per engine call (memory: about 200 bytes per sample).
    allow_unstable : bool
        Run an unstable loop anyway (its numbers are flagged by :attr:`NoiseRun.stability`).
    progress : callable, optional
        Called with the fraction done after each chunk.

    Returns
    -------
    NoiseRun

    Raises
    ------
    UnstableLoopError
        The digital loop is unstable and ``allow_unstable`` is false.
    ConfigurationError
        A bad duration, settling time, decimation or segment length.
    """
    if not isinstance(rng, np.random.Generator):
        raise ConfigurationError(f"rng = {rng!r}: expected a numpy.random.Generator")
    fs = loop.plant.electronics.sample_rate_hz
    for name, value in (("duration_s", duration_s), ("settle_s", settle_s)):
        if isinstance(value, bool) or not (isinstance(value, int | float)
                                           and math.isfinite(value) and value >= 0):
            raise ConfigurationError(f"{name} = {value!r}: expected a finite time >= 0 s")
    settle = int(round(settle_s * fs))
    steps = int(round(duration_s * fs))
    for name, value, low in (("decimation", decimation, 1), ("nperseg", nperseg, 16),
                             ("chunk_steps", chunk_steps, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigurationError(f"{name} = {value!r}: expected a whole number >= {low}")
    if nperseg % 2:
        raise ConfigurationError(f"nperseg = {nperseg}: expected an even number of samples")
    if steps < max(nperseg, 4 * decimation):
        raise ConfigurationError(
            f"duration_s = {duration_s:g}: {steps} samples; a noise run needs at least one "
            f"Welch segment ({nperseg} samples) and 4 blocks of {decimation}")
    if settle + steps > MAX_RUN_STEPS:
        raise ConfigurationError(f"duration_s = {duration_s:g}: {settle + steps} samples; "
                                 f"allowed at most {MAX_RUN_STEPS}")
    dsp = run_options(noise, options)
    status = guard_loop(loop, dsp, what="the noise run", allow_unstable=allow_unstable)
    system = noise_system(loop, dsp)
    packed = pack([system])
    f_low = 0.1 * fs / (settle + steps) if f_low_hz is None else f_low_hz
    feeds = _feeds(loop, noise, system, f_low, rng)
    omega = np.radians(noise.applied_rate_dps)
    w_rate = np.zeros(len(system.inputs))
    for axis, value in zip(("rate_x", "rate_y"), omega, strict=True):
        w_rate[list(W_COLUMNS[axis])] = value   # at k and k + 1
    x = np.zeros((1, packed.n_x))
    if np.any(w_rate):
        # start in the steady state of the constant rate: no onset transient (a step of
        # 170 deg/s from rest would throw Table 1's rotor against its stops)
        linear = system.linear()
        if np.min(np.abs(np.linalg.eigvals(linear.A) - 1.0)) < 1e-9:
            raise ConfigurationError(
                f"applied_rate_dps = {list(noise.applied_rate_dps)}: this loop has no steady "
                "state under a constant case rate (a pole at z = 1: the paper formulation's "
                "case angle Omega/s, whose lambda Omega/s torque ramps); use the rigid-body "
                "model or applied_rate_dps = [0, 0]")
        x[0] = np.linalg.solve(np.eye(packed.n_x) - linear.A, linear.B @ w_rate)
    rows = [system.outputs.index(name) for name in RUN_OUTPUTS]
    welch = _Welch(nperseg, len(RUN_OUTPUTS), fs)
    averages: list[np.ndarray] = []
    pending = np.empty((0, 2))
    saturated, lost_at, recorded = 0, None, 0
    total, done = settle + steps, 0
    while done < total:
        n = min(chunk_steps, total - done)
        w = np.tile(w_rate, (n, 1))
        for feed in feeds:
            feed.fill(w, n)
        final = np.empty_like(x)
        y, sat, lost = run(packed, w[None], x, final)
        x = final
        stop = n if lost[0] < 0 else int(lost[0])   # after a lost rotor the outputs are NaN
        keep = slice(max(settle - done, 0), stop)
        if keep.start < stop:
            out = np.ascontiguousarray(y[0, keep][:, rows])
            saturated += int(sat[0, keep].sum())
            recorded += stop - keep.start
            welch.add(out)
            pending = np.concatenate([pending, out[:, :2]])
            whole = (pending.shape[0] // decimation) * decimation
            if whole:
                averages.append(_block_means(pending[:whole], decimation))
                pending = pending[whole:]
        if lost[0] >= 0:
            lost_at = (done + int(lost[0])) / fs
            break
        done += n
        if progress is not None:
            progress(done / total)
    if welch.count == 0:
        raise ConfigurationError(
            f"the noise run lost the rotor at {lost_at:.4g} s, before one Welch segment of "
            f"the record ({nperseg} samples after {settle_s:g} s of settling): no statistics")
    psd = welch.result()
    f = np.fft.rfftfreq(nperseg, 1.0 / fs)
    return NoiseRun(duration_s=recorded / fs, sample_rate_hz=fs, frequency_hz=f[1:],
                    psd=psd[1:], segments=welch.count,
                    averages=np.concatenate(averages) if averages else np.empty((0, 2)),
                    decimation=decimation, saturated_samples=saturated, lost_at_s=lost_at,
                    stability=status)


def _block_means(x: np.ndarray, size: int) -> np.ndarray:
    """Means of consecutive blocks of ``size`` rows, summed in row order (the same bits
    however the rows arrived in chunks)."""
    blocks = x.reshape(-1, size, x.shape[1])
    total = blocks[:, 0].copy()
    for j in range(1, size):
        total += blocks[:, j]
    return total / size


class _Feed:
    """One source channel's stream into the w columns of its point (x and y scaled by the
    source's gain); an analog point's samples at k and k + 1 through a one-sample look
    ahead, so that consecutive chunks join exactly."""

    def __init__(self, stream: NoiseStream, gain: np.ndarray, columns) -> None:
        self.stream, self.gain, self.columns = stream, gain, columns
        self.analog = len(columns[0]) == 2
        self.ahead = stream.next(1)[:, 0] if self.analog else None

    def fill(self, w: np.ndarray, n: int) -> None:
        new = self.stream.next(n)[:, 0]
        if self.analog:
            seq = np.concatenate([self.ahead, new])
            self.ahead = seq[-1:]
            now, later = seq[:-1], seq[1:]
        else:
            now, later = new, None
        for axis in range(2):
            g = self.gain[axis]
            if g == 0.0:
                continue
            cols = self.columns[axis]
            w[:, cols[0]] += g * now
            if later is not None:
                w[:, cols[1]] += g * later


def _feeds(loop: Loop, noise: NoiseModel, system, f_low: float, rng: np.random.Generator
           ) -> list[_Feed]:
    fs = loop.plant.electronics.sample_rate_hz
    feeds = []
    sources = resolve_sources(loop, noise, f_low)
    children = rng.spawn(sum(len(s.channels) for s in sources))
    child = iter(children)
    for source in sources:
        columns = digital_columns(system, source.point)
        for c, laws in enumerate(source.channels):
            generator = next(child)   # drawn for every channel: the seeding never shifts
            if source.quantiser or not source.active or not any(law.h > 0 for law in laws):
                continue
            active = tuple(law for law in laws if law.h > 0)
            feeds.append(_Feed(NoiseStream(active, 1, fs, generator), source.gain[:, c],
                               columns))
    return feeds

