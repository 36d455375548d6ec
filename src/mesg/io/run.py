"""Simulation runs as files: CSV or NPZ, a plot, and the one-line-per-output summary.

CSV: a header ``time_s,<inputs>,<outputs>,dac_x,dac_y,saturated`` and one row per
sample (17 significant digits). NPZ: the same arrays by name, plus ``lost_at_s``
(NaN when the rotor was never lost).
"""

from __future__ import annotations

import io
import math

import numpy as np

from mesg.digital.inputs import MultiSine, Sine, Waveform, tone
from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import SimulationResult
from mesg.io.atomic import write_atomic
from mesg.loop.config import INPUTS


def _columns(result: SimulationResult) -> list[str]:
    return ["time_s", *INPUTS, *Y_NAMES, "saturated"]


def write_run(result: SimulationResult, path: str) -> None:
    """Write ``result`` to ``path`` (.csv or .npz), atomically."""
    names = _columns(result)
    arrays = {"time_s": result.time_s, **result.signals,
              "saturated": result.saturated.astype(float)}
    if path.lower().endswith(".npz"):
        buffer = io.BytesIO()
        np.savez(buffer, **{n: arrays[n] for n in names},
                 lost_at_s=np.nan if result.lost_at_s is None else result.lost_at_s)
        write_atomic(path, buffer.getvalue())
        return
    buffer = io.StringIO()
    buffer.write(",".join(names) + "\n")
    np.savetxt(buffer, np.column_stack([arrays[n] for n in names]), delimiter=",",
               fmt="%.17g")
    write_atomic(path, buffer.getvalue())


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


def format_run_summary(result: SimulationResult, input_name: str, waveform: Waveform,
                       amplitude: float) -> str:
    """Steady-state amplitude and phase of each output at the drive frequency (per unit
    input amplitude) for a sine, whether the DAC saturated, and when the rotor's rim
    touched the electrodes (only when it did)."""
    lines = []
    freq = None
    if isinstance(waveform, Sine):
        freq = waveform.frequency_hz
    elif isinstance(waveform, MultiSine) and len(waveform.frequencies_hz) == 1:
        freq = waveform.frequencies_hz[0]
    if freq is not None and result.lost_at_s is None:
        unit = "V per deg/s" if input_name.startswith("rate") else "V/V"
        scale = math.radians(1.0) if input_name.startswith("rate") else 1.0
        try:
            for name in Y_NAMES:
                h = tone(result.time_s, result.signals[name], freq) / amplitude * scale
                lines.append(f"{name}: {abs(h):.6g} {unit}, phase {math.degrees(np.angle(h)):.3f}"
                             f" deg at {freq:g} Hz")
        except ValueError:
            pass
    if result.lost_at_s is not None:
        lines.append(f"rotor lost: position reading left the ADC range at {result.lost_at_s:g} s")
    if result.contact_at_s is not None:
        lines.append(f"rotor contact at t = {result.contact_at_s:g} s: tilt "
                     f"{1e6 * result.contact_tilt_rad:.6g} urad >= gap/radius "
                     f"{1e6 * result.max_tilt_rad:.6g} urad")
    count = int(result.saturated.sum())
    lines.append(f"DAC saturated: {'yes' if count else 'no'} ({count} of "
                 f"{result.saturated.size} samples)")
    return "\n".join(lines) + "\n"
