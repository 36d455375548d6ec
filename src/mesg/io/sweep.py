"""Bench outputs: a sweep's FRF with its uncertainty (CSV, and read back), its figure
against the model (:mod:`mesg.io.bode_figure`), and the summary (JSON).

Sweep CSV columns: ``frequency_hz``, then per measured channel ``re(SRC->OUT)``,
``im(SRC->OUT)``, ``unc(SRC->OUT)`` (half-width of the confidence interval, absolute),
then ``level_v`` and ``saturated`` (0/1). Right after the column names, the metadata
block of :mod:`mesg.io.csv_header` (kind ``sweep``): the loop swept (configuration,
model, decouplers, ``domain = digital``, the DSP's method), the analyzer's settings, what
the caller adds (``mesg sweep``: the test, the prewarp frequency, the ADC and noise) and
each column's unit.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mesg.bench.analyzer import SweepResult
from mesg.io import strict_json
from mesg.io.atomic import write_atomic
from mesg.io.bode_figure import ComparedPath, comparison_figure
from mesg.io.csv_header import FLAG_UNIT, SWEEP, header_lines, response_unit
from mesg.io.run_plot import to_png
from mesg.response import FrequencyResponse


def sweep_csv(result: SweepResult, metadata: Mapping | None = None) -> str:
    """The sweep as CSV text: the column names, the metadata block, one row per point.

    Parameters
    ----------
    result : SweepResult
    metadata : mapping, optional
        Entries added to (or replacing) the sweep's own metadata (``result.frf.
        metadata``, which is always of the DSP loop: ``domain = digital``).
    """
    frf = result.frf
    names = ["frequency_hz"]
    units: list[str] | None = ["Hz"]
    columns = [frf.frequency_hz]
    source = frf.inputs[0]
    signal_units = frf.metadata.get("units")
    for row, output in enumerate(frf.outputs):
        values = frf.data[:, row, 0]
        names += [f"re({source}->{output})", f"im({source}->{output})",
                  f"unc({source}->{output})"]
        columns += [values.real, values.imag, result.uncertainty[:, row, 0]]
        unit = response_unit(signal_units, source, output)
        units = None if units is None or unit is None else units + [unit] * 3
    names += ["level_v", "saturated"]
    columns += [result.level_v, result.saturated.astype(float)]
    if units is not None:
        units += [signal_units.get(source, "V"), FLAG_UNIT]
    document = {**frf.metadata, **(metadata or {})}
    document.setdefault("domain", "digital")
    buffer = io.StringIO()
    buffer.write(",".join(names) + "\n")
    buffer.write(header_lines(SWEEP, document, units))
    np.savetxt(buffer, np.column_stack(columns), delimiter=",", fmt="%.17g")
    return buffer.getvalue()


def sweep_paths(result: SweepResult, model_points: FrequencyResponse,
                model_dense: FrequencyResponse, outputs) -> list[ComparedPath]:
    """The measured paths of a sweep (``outputs``) with the model's, for
    :func:`mesg.io.bode_figure.comparison_figure`; each with its uncertainty and its
    low-SNR points (:func:`mesg.bench.summaries.low_snr`)."""
    from mesg.bench.summaries import low_snr

    frf = result.frf
    source = frf.inputs[0]
    paths = []
    for output in outputs:
        values = frf.path(source, output)
        u = result.uncertainty[:, frf.outputs.index(output), 0]
        paths.append(ComparedPath(f"{source}→{output}", frf.frequency_hz, values,
                                  model_points.path(source, output),
                                  model_dense.frequency_hz,
                                  model_dense.path(source, output), u, low_snr(values, u)))
    return paths


def sweep_figure(result: SweepResult, model_points: FrequencyResponse,
                 model_dense: FrequencyResponse, outputs, title: str):
    """The sweep against the model (:func:`mesg.io.bode_figure.comparison_figure`):
    magnitude and unwrapped phase with the 95 % uncertainty as error bars, the error
    per path in dB and degrees, saturated and contact points marked."""
    f = result.frf.frequency_hz
    unmeasured = np.flatnonzero(np.isnan(result.frf.data[:, 0, 0]))
    return comparison_figure(sweep_paths(result, model_points, model_dense, outputs),
                             title, saturated=result.saturated,
                             contact=np.broadcast_to(np.asarray(result.contact, bool),
                                                     f.shape),
                             lost_hz=float(f[unmeasured[0]]) if result.lost and
                             unmeasured.size else None)


def sweep_png(result: SweepResult, model_points: FrequencyResponse,
              model_dense: FrequencyResponse, outputs, title: str) -> bytes:
    """:func:`sweep_figure` as PNG bytes (the same bytes for the same sweep)."""
    return to_png(sweep_figure(result, model_points, model_dense, outputs, title))


def figure_png(figure) -> bytes:
    """Any figure as deterministic PNG bytes (:func:`mesg.io.run_plot.to_png`)."""
    return to_png(figure)


@dataclass(frozen=True)
class SweepColumns:
    """What a sweep CSV (this module's format) holds beside the response, read back for
    ``mesg compare``: each path's uncertainty and the saturated flags.

    Attributes
    ----------
    uncertainty : dict of (str, str) to ndarray
        ``(source, output)`` -> the ``unc(SRC->OUT)`` column.
    saturated : ndarray of bool or None
    """

    uncertainty: dict
    saturated: np.ndarray | None


def read_sweep_columns(path) -> SweepColumns | None:
    """The ``unc(SRC->OUT)`` and ``saturated`` columns of a sweep CSV, None when the file
    has none (another CSV). The file is read as :func:`mesg.files.read_csv_table` reads
    tables; the response itself is :func:`mesg.io.analyzer.read_csv_frf`'s to read (and
    to check): a value here that is not a number is left to it, this returns None."""
    import re

    from mesg.errors import MeasuredDataError
    from mesg.files import read_csv_table

    table = read_csv_table(path, noun="CSV file", error=MeasuredDataError)
    pairs = {name: re.fullmatch(r"unc\((\w+)->(\w+)\)", name) for name in table.header}
    pairs = {name: m.groups() for name, m in pairs.items() if m}
    if not pairs and "saturated" not in table.header:
        return None
    try:
        rows = np.array([[float(c) for c in cells] for _, cells in table.rows])
    except ValueError:
        return None
    if rows.ndim != 2 or rows.shape[1] != len(table.header):
        return None
    column = {name: rows[:, i] for i, name in enumerate(table.header)}
    saturated = column["saturated"] != 0 if "saturated" in column else None
    return SweepColumns({key: column[name] for name, key in pairs.items()}, saturated)


def write_json(path, document: dict) -> None:
    """``document`` as indented strict JSON (NaN/inf written as null), atomically."""
    write_atomic(path, strict_json.dumps(document))
