"""Simulation runs as files: CSV or NPZ, a plot, and the one-line-per-output summary.

CSV: a header ``time_s,<inputs>,<outputs>,dac_x,dac_y,saturated``, the metadata block
of :mod:`mesg.io.csv_header` (kind ``simulation run``: the signals' units, each column's
unit, and the caller's metadata: the loop, its DSP, the input), then one row per sample
(17 significant digits). NPZ: the same arrays by name, plus ``lost_at_s`` (NaN when the
rotor was never lost).

A CSV is written in blocks of rows, never as one text: :func:`write_run` from a run in
memory, :func:`stream_run_csv` from the chunks of :func:`mesg.digital.simulate.
simulate_chunks` as they are simulated, in bounded memory whatever the run's length,
with the summary's numbers (:class:`RunDigest`) gathered on the way. Both write the same
bytes, through the atomic temporary (:func:`mesg.io.atomic.atomic_stream`).

The summary (:func:`format_run_summary`) gives each waveform its figures: a sine's
steady-state amplitude and phase per output, and those of :mod:`mesg.io.run_summary`
(step, ramp, constant, multisine, chirp); the plot is :mod:`mesg.io.run_plot`'s.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

from mesg.digital.inputs import MultiSine, Sine, Waveform, tone
from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import SimulationChunk, SimulationResult
from mesg.io.atomic import atomic_stream, write_atomic
from mesg.io.csv_header import FLAG_UNIT, RUN, header_lines
from mesg.io.run_summary import Collector, RunMetrics, collect, metric_lines
from mesg.loop.config import INPUTS

COLUMNS = ("time_s", *INPUTS, *Y_NAMES, "saturated")
#: The unit of each signal of a run (SI, as the engine runs: a rate in rad/s, every
#: voltage in V).
SIGNAL_UNITS = {**{name: "rad/s" if name.startswith("rate_") else "V" for name in INPUTS},
                **dict.fromkeys(Y_NAMES, "V")}
#: The unit of each column of the CSV.
COLUMN_UNITS = ("s", *(SIGNAL_UNITS[name] for name in COLUMNS[1:-1]), FLAG_UNIT)
_CSV_ROWS = 1 << 15  # rows formatted at a time


def _columns(result: SimulationResult) -> list[str]:
    return list(COLUMNS)


def run_csv_head(metadata: Mapping | None = None) -> bytes:
    """The column names and the metadata block of a run's CSV: ``metadata`` (the loop,
    the input; none by default) with the signals' units (``units``)."""
    document = {**(metadata or {}), "units": {**SIGNAL_UNITS,
                                              **(metadata or {}).get("units", {})}}
    text = ",".join(COLUMNS) + "\n" + header_lines(RUN, document, COLUMN_UNITS)
    return text.encode("utf-8")


def _write_csv_rows(stream: BinaryIO, time_s: np.ndarray, signals, saturated: np.ndarray
                    ) -> None:
    """Rows of the CSV, as ``np.savetxt(fmt="%.17g", delimiter=",")`` gives them, in
    blocks of :data:`_CSV_ROWS`."""
    arrays = {"time_s": time_s, **signals}
    for lo in range(0, time_s.size, _CSV_ROWS):
        part = slice(lo, lo + _CSV_ROWS)
        block = np.column_stack([arrays[n][part] for n in COLUMNS[:-1]]
                                + [saturated[part].astype(float)])
        # row by row into the buffered stream (ASCII: latin-1 is UTF-8), no text held
        np.savetxt(stream, block, delimiter=",", fmt="%.17g")


def write_run(result: SimulationResult, path: str, *,
              metadata: Mapping | None = None) -> None:
    """Write ``result`` to ``path`` (.csv or .npz), atomically; a CSV carries
    ``metadata`` (the loop, the input: JSON-ready values) in its metadata block
    (:func:`run_csv_head`)."""
    names = _columns(result)
    if path.lower().endswith(".npz"):
        arrays = {"time_s": result.time_s, **result.signals,
                  "saturated": result.saturated.astype(float)}
        buffer = io.BytesIO()
        np.savez(buffer, **{n: arrays[n] for n in names},
                 lost_at_s=np.nan if result.lost_at_s is None else result.lost_at_s)
        write_atomic(path, buffer.getvalue())
        return
    with atomic_stream(path) as stream:
        stream.write(run_csv_head(metadata))
        _write_csv_rows(stream, result.time_s, result.signals, result.saturated)


@dataclass(frozen=True)
class RunDigest:
    """What the summary of a run needs, gathered while it was streamed
    (:func:`stream_run_csv`): :func:`format_run_summary` takes it in place of the
    :class:`~mesg.digital.simulate.SimulationResult`.

    Attributes
    ----------
    samples, saturated_count : int
    lost_at_s, contact_at_s, contact_tilt_rad, max_tilt_rad : float or None
        As in :class:`~mesg.digital.simulate.SimulationResult`.
    tones : dict of str to complex, or None
        Each output's complex amplitude at the drive frequency, as
        :func:`mesg.digital.inputs.tone` fits it (the whole periods of the run's second
        half); None without a single drive frequency, a record shorter than a period,
        or a lost rotor.
    metrics : RunMetrics or None
        The waveform's figures (:mod:`mesg.io.run_summary`): step, ramp, constant,
        multisine, chirp; None for a sine, a profile or a lost rotor.
    period_s : float
        The sample period.
    """

    samples: int
    saturated_count: int
    lost_at_s: float | None
    contact_at_s: float | None
    contact_tilt_rad: float | None
    max_tilt_rad: float | None
    tones: dict[str, complex] | None
    metrics: RunMetrics | None = None
    period_s: float = math.nan


class _ToneFit:
    """:func:`~mesg.digital.inputs.tone` over a run seen in chunks: the least-squares
    fit of sin, cos and an offset over the same window, from sums of its normal
    equations (the window's basis is near-orthogonal: whole periods)."""

    def __init__(self, frequency_hz: float, steps: int, period_s: float) -> None:
        self.frequency_hz = frequency_hz
        last = (steps - 1) * period_s
        whole = int(last / 2 * frequency_hz)
        self.ok = whole >= 1
        self.threshold = last - whole / frequency_hz
        self.gram = np.zeros((3, 3))
        self.moments = np.zeros((3, len(Y_NAMES)))

    def add(self, chunk: SimulationChunk) -> None:
        keep = chunk.time_s >= self.threshold
        if not (self.ok and keep.any()):
            return
        w = 2 * math.pi * self.frequency_hz * chunk.time_s[keep]
        X = np.column_stack([np.sin(w), np.cos(w), np.ones(w.size)])
        Y = np.column_stack([chunk.signals[name][keep] for name in Y_NAMES])
        self.gram += X.T @ X
        self.moments += X.T @ Y

    def tones(self) -> dict[str, complex] | None:
        if not self.ok:
            return None
        a, b, _ = np.linalg.solve(self.gram, self.moments)
        return {name: complex(a[i], b[i]) for i, name in enumerate(Y_NAMES)}


def _drive_frequency(waveform: Waveform | None) -> float | None:
    if isinstance(waveform, Sine):
        return waveform.frequency_hz
    if isinstance(waveform, MultiSine) and len(waveform.frequencies_hz) == 1:
        return waveform.frequencies_hz[0]
    return None


def stream_run_csv(chunks: Iterable[SimulationChunk], path: str, *, steps: int,
                   period_s: float, waveform: Waveform | None = None,
                   max_tilt_rad: float | None = None,
                   check: Callable[[SimulationChunk], None] | None = None,
                   metadata: Mapping | None = None) -> RunDigest:
    """Write a run to ``path`` as CSV while it is simulated, one chunk at a time.

    The file is the one :func:`write_run` writes of the same run, byte for byte, and
    appears whole or not at all (:func:`~mesg.io.atomic.atomic_stream`: an error, an
    interruption or ``check`` raising removes the temporary and leaves ``path`` as it
    was).

    Parameters
    ----------
    chunks : iterable of SimulationChunk
        :func:`mesg.digital.simulate.simulate_chunks` of the run.
    path : str
    steps, period_s : int, float
        The run's length in samples and its sample period
        (:func:`mesg.digital.simulate.simulation_steps`), for the tone's window.
    waveform : Waveform, optional
        The drive, whose frequency (a sine, a one-tone multisine) the summary's tones
        are fitted at.
    max_tilt_rad : float, optional
        The loop's contact tilt (``loop.plant.rotor.max_tilt_rad``), for the digest.
    check : callable, optional
        Called with each chunk before it is written (e.g. a finiteness check).
    metadata : mapping, optional
        For the CSV's metadata block (:func:`run_csv_head`), as :func:`write_run`.

    Returns
    -------
    RunDigest
    """
    frequency = _drive_frequency(waveform)
    fit = _ToneFit(frequency, steps, period_s) if frequency is not None else None
    collector = Collector(waveform, steps, period_s) if waveform is not None else None
    samples = saturated = 0
    last: SimulationChunk | None = None
    with atomic_stream(path) as stream:
        stream.write(run_csv_head(metadata))
        for chunk in chunks:
            if check is not None:
                check(chunk)
            _write_csv_rows(stream, chunk.time_s, chunk.signals, chunk.saturated)
            samples += chunk.time_s.size
            saturated += int(chunk.saturated.sum())
            if fit is not None and chunk.lost_index is None:
                fit.add(chunk)
            if collector is not None and chunk.lost_index is None:
                collector.add(chunk.time_s, chunk.signals)
            last = chunk
    lost = None if last is None else last.lost_index
    contact = None if last is None else last.contact
    tones = fit.tones() if fit is not None and lost is None else None
    metrics = collector.result() if collector is not None and lost is None else None
    return RunDigest(samples, saturated, None if lost is None else lost * period_s,
                     None if contact is None else contact[0] * period_s,
                     None if contact is None else contact[1], max_tilt_rad, tones,
                     metrics, period_s)


def write_run_plot(result: SimulationResult, path: str, title: str, *,
                   input_name: str | None = None, dac_limit_v: float | None = None) -> None:
    """The run's figure (:func:`mesg.io.run_plot.run_figure`: the input, then every
    output against time, the loss and contact marked) into a PNG (or an SVG for a
    ``.svg`` path), atomically; the same bytes for the same run.

    Raises
    ------
    ConfigurationError
        ``path`` names another kind of file (:func:`mesg.io.run_plot.figure_format`).
    """
    from mesg.errors import ConfigurationError
    from mesg.io.run_plot import figure_format, render, run_figure

    fmt = figure_format(path)
    if fmt is None:
        raise ConfigurationError(f"--plot {path!r}: expected a .png or .svg file")
    figure = run_figure(result, title, input_name=input_name, dac_limit_v=dac_limit_v)
    write_atomic(path, render(figure, fmt))


def _tones(result: SimulationResult, freq: float) -> dict[str, complex] | None:
    try:
        return {name: tone(result.time_s, result.signals[name], freq) for name in Y_NAMES}
    except ValueError:
        return None


def format_run_summary(result: SimulationResult | RunDigest, input_name: str,
                       waveform: Waveform, amplitude: float) -> str:
    """The summary of a run, of a run in memory or of the digest of a streamed one.

    For a sine, the steady-state amplitude and phase of each output at the drive
    frequency (per unit input amplitude); for the other waveforms their figures
    (:mod:`mesg.io.run_summary`: a step's rise, overshoot and settling, a ramp's slope
    and lag, a constant's steady value, the response at a multisine's tones and along a
    chirp); then when the rotor was lost, when its rim touched the electrodes (only when
    it did), and whether the DAC saturated.
    """
    lines = []
    freq = _drive_frequency(waveform)
    if freq is not None and result.lost_at_s is None:
        unit = "V per deg/s" if input_name.startswith("rate") else "V/V"
        scale = math.radians(1.0) if input_name.startswith("rate") else 1.0
        tones = result.tones if isinstance(result, RunDigest) else _tones(result, freq)
        for name, value in (tones or {}).items():
            h = value / amplitude * scale
            lines.append(f"{name}: {abs(h):.6g} {unit}, phase {math.degrees(np.angle(h)):.3f}"
                         f" deg at {freq:g} Hz")
    elif result.lost_at_s is None:
        if isinstance(result, RunDigest):
            found, period = result.metrics, result.period_s
        else:
            found = collect(result, waveform)
            period = float(result.time_s[1] - result.time_s[0]) if result.time_s.size > 1 \
                else math.nan
        lines += metric_lines(found, input_name, amplitude, period)
    if result.lost_at_s is not None:
        lines.append(f"rotor lost: position reading left the ADC range at {result.lost_at_s:g} s")
    if result.contact_at_s is not None:
        lines.append(f"rotor contact at t = {result.contact_at_s:g} s: tilt "
                     f"{1e6 * result.contact_tilt_rad:.6g} urad >= gap/radius "
                     f"{1e6 * result.max_tilt_rad:.6g} urad")
    if isinstance(result, RunDigest):
        count, total = result.saturated_count, result.samples
    else:
        count, total = int(result.saturated.sum()), result.saturated.size
    lines.append(f"DAC saturated: {'yes' if count else 'no'} ({count} of {total} samples)")
    return "\n".join(lines) + "\n"
