"""Atomic writes and the FRF file formats."""

import csv
import io
import json
import os

import numpy as np
import pytest

import mesg
from mesg.errors import OutputError
from mesg.io import frf_to_csv, frf_to_json, write_atomic


@pytest.fixture(scope="module")
def frf():
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full", "paper"))
    return mesg.closed_loop_frf(loop, np.geomspace(1, 1e3, 7))


def test_write_atomic_replaces_whole_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    write_atomic(target, "new content")
    assert target.read_text() == "new content"
    assert os.listdir(tmp_path) == ["out.txt"]


def test_write_atomic_into_missing_folder_is_an_output_error(tmp_path):
    with pytest.raises(OutputError, match="does not exist") as info:
        write_atomic(tmp_path / "missing" / "out.txt", "x")
    assert isinstance(info.value, OSError)
    assert not (tmp_path / "missing").exists()


def test_write_atomic_keeps_old_file_when_interrupted(tmp_path, monkeypatch):
    target = tmp_path / "out.txt"
    target.write_text("old")

    def fail(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(KeyboardInterrupt):
        write_atomic(target, "new")
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.txt"]


def test_json_round_trips_every_value_exactly(frf):
    data = json.loads(frf_to_json(frf))
    assert data["frequency_hz"] == frf.frequency_hz.tolist()
    assert len(data["responses"]) == len(frf.inputs) * len(frf.outputs)
    for item in data["responses"]:
        values = np.array(item["re"]) + 1j * np.array(item["im"])
        np.testing.assert_array_equal(values, frf.path(item["input"], item["output"]))


def test_csv_round_trips_every_value_exactly(frf):
    rows = [row for row in csv.reader(io.StringIO(frf_to_csv(frf)))
            if not row[0].startswith("#")]  # the metadata block (mesg.io.csv_header)
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "frequency_hz"
    assert len(header) == 1 + 2 * len(frf.inputs) * len(frf.outputs)
    np.testing.assert_array_equal(body[:, 0], frf.frequency_hz)
    column = header.index("re(rate_x->rate_out_y)")
    assert header[column + 1] == "im(rate_x->rate_out_y)"
    values = body[:, column] + 1j * body[:, column + 1]
    np.testing.assert_array_equal(values, frf.path("rate_x", "rate_out_y"))
