"""Frequency responses as JSON.

Format::

    {"frequency_hz": [...],
     "responses": [{"input": "rate_x", "output": "drive_y", "re": [...], "im": [...]},
                   ...],                  # every input-output pair, inputs outer
     "metadata": {...},
     "mesg": "0.1.0"}                     # the version that wrote it

``metadata`` holds the same keys as the metadata block of the CSV form
(:mod:`mesg.io.csv_header`): the loop, its domain, the parameter sets, the signals'
units.
"""

from __future__ import annotations

import json
import math

import numpy as np

from mesg import __version__
from mesg.errors import MeasuredDataError
from mesg.io import strict_json
from mesg.response import FrequencyResponse, frequency_axis_problem


def frf_to_json(frf: FrequencyResponse) -> str:
    """Serialise ``frf`` (full float64 precision: repr round-trips)."""
    responses = []
    for col, input_name in enumerate(frf.inputs):
        for row, output_name in enumerate(frf.outputs):
            values = frf.data[:, row, col]
            responses.append({"input": input_name, "output": output_name,
                              "re": values.real.tolist(), "im": values.imag.tolist()})
    return strict_json.dumps({"frequency_hz": frf.frequency_hz.tolist(),
                              "responses": responses, "metadata": frf.metadata,
                              "mesg": __version__})


def _numbers(values, where: str) -> np.ndarray:
    if not isinstance(values, list) or not values or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            for v in values):
        raise MeasuredDataError(f"{where}: expected a non-empty list of finite numbers")
    return np.asarray(values, dtype=float)


def frf_from_json(text: str, source: str) -> FrequencyResponse:
    """The frequency response of a JSON text in the format above (what
    :func:`frf_to_json`, ``mesg frf --format json`` and ``mesg import --out X.json``
    write), every pair of its inputs and outputs given once.

    Raises
    ------
    MeasuredDataError
        Not JSON, or a key missing or malformed (named, with the response's index).
    """
    try:
        document = json.loads(text)
    except ValueError as exc:
        raise MeasuredDataError(f"{source}: not valid JSON ({exc})") from None
    if not isinstance(document, dict) or not {"frequency_hz", "responses"} <= set(document):
        raise MeasuredDataError(f"{source}: expected an object with frequency_hz and "
                                "responses (mesg's FRF JSON)")
    f = _numbers(document["frequency_hz"], f"{source}: frequency_hz")
    problem = frequency_axis_problem(f, f"{source}: frequency")
    if problem is not None:
        raise MeasuredDataError(problem)
    responses = document["responses"]
    if not isinstance(responses, list) or not responses:
        raise MeasuredDataError(f"{source}: responses: expected a non-empty list")
    values: dict[tuple[str, str], np.ndarray] = {}
    for index, entry in enumerate(responses):
        where = f"{source}: responses[{index}]"
        if not isinstance(entry, dict) or not {"input", "output", "re", "im"} <= set(entry):
            raise MeasuredDataError(f"{where}: expected input, output, re and im")
        key = (entry["input"], entry["output"])
        if not all(isinstance(name, str) and name for name in key):
            raise MeasuredDataError(f"{where}: input and output must be names")
        if key in values:
            raise MeasuredDataError(f"{where}: {key[0]} -> {key[1]} is given twice")
        re, im = _numbers(entry["re"], f"{where}.re"), _numbers(entry["im"], f"{where}.im")
        if re.size != f.size or im.size != f.size:
            raise MeasuredDataError(f"{where}: {re.size} re and {im.size} im values for "
                                    f"{f.size} frequencies")
        values[key] = re + 1j * im
    inputs = tuple(dict.fromkeys(i for i, _ in values))
    outputs = tuple(dict.fromkeys(o for _, o in values))
    missing = [f"{i} -> {o}" for i in inputs for o in outputs if (i, o) not in values]
    if missing:
        raise MeasuredDataError(f"{source}: responses: no {', '.join(missing[:3])}: expected "
                                "every input with every output")
    data = np.stack([np.stack([values[(i, o)] for i in inputs], axis=-1) for o in outputs],
                    axis=1)
    metadata = document.get("metadata", {})
    if not isinstance(metadata, dict):
        raise MeasuredDataError(f"{source}: metadata: expected an object")
    return FrequencyResponse(f, data, inputs, outputs,
                             {**metadata, "source": source, "format": "JSON"})
