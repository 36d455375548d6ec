"""Frequency responses as JSON.

Format::

    {"frequency_hz": [...],
     "responses": [{"input": "rate_x", "output": "drive_y", "re": [...], "im": [...]},
                   ...],                  # every input-output pair, inputs outer
     "metadata": {...}}
"""

from __future__ import annotations

from mesg.io import strict_json
from mesg.response import FrequencyResponse


def frf_to_json(frf: FrequencyResponse) -> str:
    """Serialise ``frf`` (full float64 precision: repr round-trips)."""
    responses = []
    for col, input_name in enumerate(frf.inputs):
        for row, output_name in enumerate(frf.outputs):
            values = frf.data[:, row, col]
            responses.append({"input": input_name, "output": output_name,
                              "re": values.real.tolist(), "im": values.imag.tolist()})
    return strict_json.dumps({"frequency_hz": frf.frequency_hz.tolist(),
                              "responses": responses, "metadata": frf.metadata})
