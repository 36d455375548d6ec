"""Bench outputs: a sweep's FRF with its uncertainty (CSV), the overlay plot with the
model, and the summary (JSON); the measured-vs-model comparison plot.

Sweep CSV columns: ``frequency_hz``, then per measured channel ``re(SRC->OUT)``,
``im(SRC->OUT)``, ``unc(SRC->OUT)`` (half-width of the confidence interval, absolute),
then ``level_v`` and ``saturated`` (0/1).
"""

from __future__ import annotations

import io

import numpy as np

from mesg.bench.analyzer import SweepResult
from mesg.io import strict_json
from mesg.io.atomic import write_atomic
from mesg.response import FrequencyResponse, db


def sweep_csv(result: SweepResult) -> str:
    """The sweep as CSV text."""
    frf = result.frf
    names = ["frequency_hz"]
    columns = [frf.frequency_hz]
    source = frf.inputs[0]
    for row, output in enumerate(frf.outputs):
        values = frf.data[:, row, 0]
        names += [f"re({source}->{output})", f"im({source}->{output})",
                  f"unc({source}->{output})"]
        columns += [values.real, values.imag, result.uncertainty[:, row, 0]]
    names += ["level_v", "saturated"]
    columns += [result.level_v, result.saturated.astype(float)]
    buffer = io.StringIO()
    buffer.write(",".join(names) + "\n")
    np.savetxt(buffer, np.column_stack(columns), delimiter=",", fmt="%.17g")
    return buffer.getvalue()


def overlay_png(measured: FrequencyResponse, model: FrequencyResponse, paths, title: str,
                saturated: np.ndarray | None = None) -> bytes:
    """Bode overlay of measured paths against the model's."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 6))
    mag, phase = figure.subplots(2, 1, sharex=True)
    for (m_in, m_out), (model_in, model_out) in paths:
        h = measured.path(m_in, m_out)
        ref = model.path(model_in, model_out)
        line, = mag.semilogx(measured.frequency_hz, db(h), "o", ms=3, mfc="none",
                             label=f"measured {m_in}→{m_out}")
        mag.semilogx(model.frequency_hz, db(ref), "-", color=line.get_color(), lw=1,
                     label=f"model {model_in}→{model_out}")
        phase.semilogx(measured.frequency_hz, np.degrees(np.angle(h)), "o", ms=3, mfc="none",
                       color=line.get_color())
        phase.semilogx(model.frequency_hz, np.degrees(np.angle(ref)), "-", lw=1,
                       color=line.get_color())
    if saturated is not None and saturated.any():
        mag.plot(measured.frequency_hz[saturated], np.zeros(int(saturated.sum())), "rx",
                 label="DAC saturated")
    mag.set_ylabel("magnitude (dB)")
    phase.set_ylabel("phase (deg)")
    phase.set_xlabel("frequency (Hz)")
    for ax in (mag, phase):
        ax.grid(True, alpha=0.3)
    mag.legend(fontsize=7)
    figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


def write_json(path, document: dict) -> None:
    """``document`` as indented strict JSON (NaN/inf written as null), atomically."""
    write_atomic(path, strict_json.dumps(document))
