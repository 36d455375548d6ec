"""mesg reads back the FRF JSON it writes (``mesg frf --format json``, ``mesg import --out
X.json``), told apart from CSV by its content, and refuses a malformed one in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mesg
from mesg.errors import MeasuredDataError
from mesg.io.analyzer import detect_format, read_measured
from mesg.io.frf_json import frf_from_json, frf_to_json

HP = "../shared/data/analyzer/HP35665A_swept_sine_frf.DAT"


def test_the_real_file_goes_through_json_and_back_bit_for_bit(tmp_path):
    original = read_measured(HP)
    path = tmp_path / "hp.txt"  # the name does not matter: the content does
    path.write_text(frf_to_json(original), encoding="utf-8")
    assert detect_format(path) == "json"
    again = read_measured(path)
    assert np.array_equal(again.frequency_hz, original.frequency_hz)
    assert np.array_equal(again.data, original.data)
    assert (again.inputs, again.outputs) == (original.inputs, original.outputs)
    assert again.metadata["format"] == "JSON"


def test_a_whole_loop_response_reads_back_with_every_path(tmp_path):
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("inner"))
    frf = mesg.closed_loop_frf(loop, np.geomspace(1.0, 1e3, 7))
    back = frf_from_json(frf_to_json(frf), "x.json")
    assert (back.inputs, back.outputs) == (frf.inputs, frf.outputs)
    assert np.array_equal(back.data, frf.data)


GOOD = {"frequency_hz": [1.0, 2.0],
        "responses": [{"input": "a", "output": "b", "re": [1.0, 2.0], "im": [0.0, 1.0]}]}


def _bad(change) -> dict:
    document = json.loads(json.dumps(GOOD))
    change(document)
    return document


@pytest.mark.parametrize(("document", "message"), [
    ('{"frequency_hz": [1.0]}', "expected an object with frequency_hz and responses"),
    ("{not json", "not valid JSON"),
    (_bad(lambda d: d["responses"][0].update(re=[1.0])), "responses[0]: 1 re and 2 im"),
    (_bad(lambda d: d["responses"][0].update(im=[0.0, "x"])), "responses[0].im: expected"),
    (_bad(lambda d: d["responses"].append(d["responses"][0])), "a -> b is given twice"),
    (_bad(lambda d: d["responses"].append({"input": "c", "output": "b", "re": [1.0, 1.0],
                                           "im": [0.0, 0.0]}) or d["responses"].append(
        {"input": "a", "output": "e", "re": [1.0, 1.0], "im": [0.0, 0.0]})),
     "no c -> e"),
    (_bad(lambda d: d.update(frequency_hz=[])), "frequency_hz: expected a non-empty list"),
])
def test_a_malformed_json_is_refused_naming_what(tmp_path, document, message):
    path = tmp_path / "bad.json"
    path.write_text(document if isinstance(document, str) else json.dumps(document),
                    encoding="utf-8")
    with pytest.raises(MeasuredDataError) as caught:
        read_measured(path)
    assert message in str(caught.value) and "\n" not in str(caught.value)


def test_a_decreasing_axis_is_refused_as_in_every_format(tmp_path):
    path = tmp_path / "down.json"
    path.write_text(json.dumps(_bad(lambda d: d.update(frequency_hz=[2.0, 1.0]))),
                    encoding="utf-8")
    with pytest.raises(MeasuredDataError, match="frequency"):
        read_measured(path)
