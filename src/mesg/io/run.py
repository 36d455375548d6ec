"""Simulation runs as files: CSV or NPZ, a plot, and the one-line-per-output summary.

CSV: a header ``time_s,<inputs>,<outputs>,dac_x,dac_y,saturated`` and one row per
sample (17 significant digits). NPZ: the same arrays by name, plus ``lost_at_s``
(NaN when the rotor was never lost).

A CSV is written in blocks of rows, never as one text: :func:`write_run` from a run in
memory, :func:`stream_run_csv` from the chunks of :func:`mesg.digital.simulate.
simulate_chunks` as they are simulated, in bounded memory whatever the run's length,
with the summary's numbers (:class:`RunDigest`) gathered on the way. Both write the same
bytes, through the atomic temporary (:func:`mesg.io.atomic.atomic_stream`).
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

from mesg.digital.inputs import MultiSine, Sine, Waveform, tone
from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import SimulationChunk, SimulationResult
from mesg.io.atomic import atomic_stream, write_atomic
from mesg.loop.config import INPUTS

COLUMNS = ("time_s", *INPUTS, *Y_NAMES, "saturated")
_CSV_ROWS = 1 << 15  # rows formatted at a time


def _columns(result: SimulationResult) -> list[str]:
    return list(COLUMNS)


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


def write_run(result: SimulationResult, path: str) -> None:
    """Write ``result`` to ``path`` (.csv or .npz), atomically."""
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
        stream.write((",".join(names) + "\n").encode("utf-8"))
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
    """

    samples: int
    saturated_count: int
    lost_at_s: float | None
    contact_at_s: float | None
    contact_tilt_rad: float | None
    max_tilt_rad: float | None
    tones: dict[str, complex] | None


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
                   check: Callable[[SimulationChunk], None] | None = None) -> RunDigest:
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

    Returns
    -------
    RunDigest
    """
    frequency = _drive_frequency(waveform)
    fit = _ToneFit(frequency, steps, period_s) if frequency is not None else None
    samples = saturated = 0
    last: SimulationChunk | None = None
    with atomic_stream(path) as stream:
        stream.write((",".join(COLUMNS) + "\n").encode("utf-8"))
        for chunk in chunks:
            if check is not None:
                check(chunk)
            _write_csv_rows(stream, chunk.time_s, chunk.signals, chunk.saturated)
            samples += chunk.time_s.size
            saturated += int(chunk.saturated.sum())
            if fit is not None and chunk.lost_index is None:
                fit.add(chunk)
            last = chunk
    lost = None if last is None else last.lost_index
    contact = None if last is None else last.contact
    tones = fit.tones() if fit is not None and lost is None else None
    return RunDigest(samples, saturated, None if lost is None else lost * period_s,
                     None if contact is None else contact[0] * period_s,
                     None if contact is None else contact[1], max_tilt_rad, tones)


def write_run_plot(result: SimulationResult, path: str, title: str) -> None:
    """Plot every output against time into a PNG, atomically."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 7))
    axes = figure.subplots(4, 1, sharex=True)
    groups = (("pos", "V"), ("drive", "V"), ("rate_out", "V"), ("dac", "V"))
    for ax, (group, unit) in zip(axes, groups, strict=True):
        for axis in "xy":
            ax.plot(result.time_s, result.signals[f"{group}_{axis}"], lw=0.8,
                    label=f"{group}_{axis}")
        ax.set_ylabel(f"{group} ({unit})")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(True, alpha=0.3)
    if result.any_saturated:
        axes[3].fill_between(result.time_s, 0, 1, where=result.saturated, color="r",
                             alpha=0.2, transform=axes[3].get_xaxis_transform(),
                             label="DAC saturated")
    axes[-1].set_xlabel("time (s)")
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100)
    write_atomic(path, buffer.getvalue())


def _tones(result: SimulationResult, freq: float) -> dict[str, complex] | None:
    try:
        return {name: tone(result.time_s, result.signals[name], freq) for name in Y_NAMES}
    except ValueError:
        return None


def format_run_summary(result: SimulationResult | RunDigest, input_name: str,
                       waveform: Waveform, amplitude: float) -> str:
    """Steady-state amplitude and phase of each output at the drive frequency (per unit
    input amplitude) for a sine, whether the DAC saturated, and when the rotor's rim
    touched the electrodes (only when it did); of a run in memory or of the digest of
    a streamed one."""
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
