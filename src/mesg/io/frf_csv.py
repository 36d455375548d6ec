"""Frequency responses as CSV.

One row per frequency. Columns: ``frequency_hz``, then for every input (outer) and
output (inner) two columns ``re(INPUT->OUTPUT)`` and ``im(INPUT->OUTPUT)``, e.g.
``re(rate_x->drive_y)``. Values use 17 significant digits, enough to round-trip
float64.
"""

from __future__ import annotations

import io

import numpy as np

from mesg.response import FrequencyResponse


def column_names(frf: FrequencyResponse) -> list[str]:
    """The CSV header of ``frf``."""
    names = ["frequency_hz"]
    for input_name in frf.inputs:
        for output_name in frf.outputs:
            names += [f"re({input_name}->{output_name})", f"im({input_name}->{output_name})"]
    return names


def frf_to_csv(frf: FrequencyResponse) -> str:
    """Serialise ``frf`` as CSV text."""
    columns = [frf.frequency_hz]
    for col in range(len(frf.inputs)):
        for row in range(len(frf.outputs)):
            values = frf.data[:, row, col]
            columns += [values.real, values.imag]
    buffer = io.StringIO()
    buffer.write(",".join(column_names(frf)) + "\n")
    np.savetxt(buffer, np.column_stack(columns), delimiter=",", fmt="%.17g")
    return buffer.getvalue()
