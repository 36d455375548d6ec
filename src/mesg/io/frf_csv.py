"""Frequency responses as CSV.

One row per frequency. Columns: ``frequency_hz``, then for every input (outer) and
output (inner) two columns ``re(INPUT->OUTPUT)`` and ``im(INPUT->OUTPUT)``, e.g.
``re(rate_x->drive_y)``. Values use 17 significant digits, enough to round-trip
float64. Right after the column names comes the metadata block of
:mod:`mesg.io.csv_header`: the response's metadata (the loop, its domain, the parameter
sets, the signals' units; the keys of the JSON form's ``metadata``) and each column's
unit (``column_units``, when every signal's unit is known).
"""

from __future__ import annotations

import io

import numpy as np

from mesg.io.csv_header import FREQUENCY_RESPONSE, header_lines, response_unit
from mesg.response import FrequencyResponse


def column_names(frf: FrequencyResponse) -> list[str]:
    """The CSV header of ``frf``."""
    names = ["frequency_hz"]
    for input_name in frf.inputs:
        for output_name in frf.outputs:
            names += [f"re({input_name}->{output_name})", f"im({input_name}->{output_name})"]
    return names


def column_units(frf: FrequencyResponse) -> list[str] | None:
    """The unit of each column of :func:`column_names` (``Hz``, then OUT/IN twice per
    path), from ``frf.metadata["units"]``; None when a signal's unit is not known."""
    units = ["Hz"]
    for input_name in frf.inputs:
        for output_name in frf.outputs:
            unit = response_unit(frf.metadata.get("units"), input_name, output_name)
            if unit is None:
                return None
            units += [unit, unit]
    return units


def frf_to_csv(frf: FrequencyResponse) -> str:
    """Serialise ``frf`` as CSV text: the column names, the metadata block
    (:func:`mesg.io.csv_header.header_lines`), one row per frequency."""
    columns = [frf.frequency_hz]
    for col in range(len(frf.inputs)):
        for row in range(len(frf.outputs)):
            values = frf.data[:, row, col]
            columns += [values.real, values.imag]
    buffer = io.StringIO()
    buffer.write(",".join(column_names(frf)) + "\n")
    buffer.write(header_lines(FREQUENCY_RESPONSE, frf.metadata, column_units(frf)))
    np.savetxt(buffer, np.column_stack(columns), delimiter=",", fmt="%.17g")
    return buffer.getvalue()
