"""The metadata block of mesg's CSV files (mesg.io.csv_header): written after the column
names, read back to the same metadata; the CSV and JSON forms carry the same keys; files
without the block (older mesg, spreadsheets) read as before; the table still loads in
numpy, pandas and the csv module as the module documents."""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from mesg import __version__
from mesg.bench.analyzer import SweepResult
from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import SimulationResult
from mesg.errors import MeasuredDataError
from mesg.io.analyzer import read_csv_frf, read_csv_header, read_measured
from mesg.io.csv_header import (
    FREQUENCY_RESPONSE,
    RUN,
    SWEEP,
    header_lines,
    parse_header,
    ratio_unit,
)
from mesg.io.file_loop import named_loop, parameter_sets
from mesg.io.frf_csv import column_names, frf_to_csv
from mesg.io.frf_json import frf_from_json, frf_to_json
from mesg.io.run import COLUMNS, SIGNAL_UNITS, stream_run_csv, write_run
from mesg.io.sweep import read_sweep_columns, sweep_csv
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params import load_params
from mesg.response import FrequencyResponse

OTHER_GYRO = "tests/data/other_gyro.toml"

#: Values of every kind the block must give back as they were.
AWKWARD = {"text": "inner", "spaced": "default (seed Table 1)", "numeric_text": "1.5",
           "null_text": "null", "empty": "", "padded": "  edge ", "two_lines": "a\nb",
           "quoted": '"x"', "unicode": "±1.25 V → 20 kHz", "integer": 16,
           "real": 0.1 + 0.2, "tiny": 5e-324, "negative": -1.25, "yes": True,
           "no": False, "none": None, "listed": [1, "two", None],
           "nested": {"a": 1.0, "b": {"c": "deep"}}, "empty_object": {},
           "odd_keys": {"not a name": 1}}


def test_the_block_gives_back_every_value_as_it_was():
    block = header_lines(FREQUENCY_RESPONSE, AWKWARD, ["Hz", "V/V"])
    header = parse_header("frequency_hz,re\n" + block + "1,2\n", "x.csv")
    assert header.version == __version__ and header.kind == FREQUENCY_RESPONSE
    assert header.metadata == AWKWARD
    assert header.column_units == ("Hz", "V/V")
    assert block.splitlines()[0] == f"# mesg {__version__} frequency response"
    # a nested object is flattened with dots; plain text is written bare
    assert "# nested.b.c = deep" in block.splitlines()
    assert "# text = inner" in block.splitlines()
    assert '# numeric_text = "1.5"' in block.splitlines()
    assert "# none = null" in block.splitlines()


def test_a_non_finite_number_is_null_as_in_json():
    block = header_lines(SWEEP, {"growth": math.nan, "peak": math.inf, "fine": 2.0})
    assert parse_header(block, "x").metadata == {"growth": None, "peak": None, "fine": 2.0}


@pytest.mark.parametrize("metadata", [{"not a name": 1}, {"column_units": "Hz"}, {3: "x"}])
def test_keys_that_cannot_be_entries_are_refused(metadata):
    with pytest.raises(ValueError):
        header_lines(FREQUENCY_RESPONSE, metadata)


def test_a_file_without_the_block_has_no_header():
    assert parse_header("frequency_hz,re,im\n1,2,3\n", "x") is None
    assert parse_header("# stability: continuous loop marginal\nfrequency_hz,re\n1,2\n",
                        "x") is None
    # a "# key = value" line that is not under a "# mesg" line is not an entry
    assert parse_header("frequency_hz,re\n# model = paper\n1,2\n", "x") is None


def test_the_block_is_read_before_the_names_and_past_other_comments():
    text = ("# stability: digital loop marginal (MARGINAL LOOP)\n"
            "# mesg 9.9 sweep\n# configuration = inner\nfrequency_hz,re\n"
            "# measured on bench 2\n# inner = seed\n1,2\n# model = paper\n")
    header = parse_header(text, "x")
    assert header.version == "9.9" and header.kind == "sweep"
    # the block ends at the first data row: a "# key = value" line below it is data's
    assert header.metadata == {"configuration": "inner", "inner": "seed"}


@pytest.mark.parametrize(("lines", "fragment"), [
    (["# model = paper", "# model = rigid-body"], "(line 4): header entry model is given "
                                                  "twice"),
    (["# units = V", "# units.pos_x = V"], "(line 4): header entry units.pos_x under "
                                           "units, which has a value"),
])
def test_a_malformed_block_is_one_error_naming_the_line(lines, fragment):
    text = "\n".join(["frequency_hz,re", "# mesg 0.1.0 sweep", *lines, "1,2"]) + "\n"
    with pytest.raises(MeasuredDataError, match=fragment.replace("(", r"\(").replace(
            ")", r"\)")):
        parse_header(text, "bad.csv")


def test_ratio_units():
    assert ratio_unit("V", "V") == "V/V"
    assert ratio_unit("V", "rad/s") == "V/(rad/s)"
    assert ratio_unit("rad/s", "V") == "(rad/s)/V"


# --------------------------------------------------------------------------------------
# FRF CSV and JSON
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def anisotropic_frf():
    """The stiffness loop of an anisotropic gyro (its metadata: the loop, the units, the
    parameter file) with what ``mesg frf`` adds."""
    loop = Loop.build(load_params(OTHER_GYRO), LoopOptions("stiffness", "paper", 0.5))
    frf = closed_loop_frf(loop, np.geomspace(0.5, 3000, 9))
    from dataclasses import replace

    return replace(frf, metadata={**frf.metadata, "outer_damping": None,
                                  "stability": {"domain": "continuous",
                                                "verdict": "stable",
                                                "max_real_rad_s": -3.25}})


def test_frf_csv_round_trip_gives_the_metadata_and_every_value(tmp_path, anisotropic_frf):
    path = tmp_path / "frf.csv"
    path.write_text(frf_to_csv(anisotropic_frf), encoding="utf-8")
    back = read_csv_frf(path)
    np.testing.assert_array_equal(back.frequency_hz, anisotropic_frf.frequency_hz)
    np.testing.assert_array_equal(back.data, anisotropic_frf.data)
    assert back.metadata == {**anisotropic_frf.metadata, "source": str(path),
                             "format": "CSV"}
    assert back.metadata["stiffness_comp"] == 0.5 and back.metadata["inner"] is None
    assert named_loop(back.metadata, str(path)) == {
        "configuration": "stiffness", "model": "paper", "stiffness_comp": 0.5,
        "domain": "continuous"}
    assert parameter_sets(back.metadata) == (OTHER_GYRO, OTHER_GYRO)


def test_frf_column_units_follow_the_columns(tmp_path, anisotropic_frf):
    path = tmp_path / "frf.csv"
    path.write_text(frf_to_csv(anisotropic_frf), encoding="utf-8")
    header = read_csv_header(path)
    names = column_names(anisotropic_frf)
    assert len(header.column_units) == len(names)
    units = dict(zip(names, header.column_units, strict=True))
    assert units["frequency_hz"] == "Hz"
    assert units["re(rate_x->pos_y)"] == units["im(rate_x->pos_y)"] == "V/(rad/s)"
    assert units["re(excite_y->drive_x)"] == "V/V"


def test_csv_and_json_carry_the_same_metadata(tmp_path, anisotropic_frf):
    csv_path, json_path = tmp_path / "f.csv", tmp_path / "f.json"
    csv_path.write_text(frf_to_csv(anisotropic_frf), encoding="utf-8")
    json_path.write_text(frf_to_json(anisotropic_frf), encoding="utf-8")
    from_csv, from_json = read_measured(csv_path), read_measured(json_path)
    assert {k: v for k, v in from_csv.metadata.items() if k not in ("source", "format")} \
        == {k: v for k, v in from_json.metadata.items() if k not in ("source", "format")}
    assert json.loads(json_path.read_text())["mesg"] == __version__
    assert frf_from_json(json_path.read_text(), "j").metadata["configuration"] == "stiffness"


def test_the_table_loads_in_numpy_pandas_and_csv_as_documented(tmp_path, anisotropic_frf):
    path = tmp_path / "frf.csv"
    path.write_text(frf_to_csv(anisotropic_frf), encoding="utf-8")
    names = column_names(anisotropic_frf)
    f = anisotropic_frf.frequency_hz
    h = anisotropic_frf.path("rate_x", "pos_y")
    column = names.index("re(rate_x->pos_y)")
    table = np.loadtxt(path, delimiter=",", comments="#", skiprows=1)
    assert table.shape == (f.size, len(names))
    np.testing.assert_array_equal(table[:, 0], f)
    np.testing.assert_array_equal(table[:, column] + 1j * table[:, column + 1], h)
    named = np.genfromtxt(path, delimiter=",", names=True, deletechars="")
    np.testing.assert_array_equal(named["frequency_hz"], f)
    assert len(named.dtype.names) == len(names)
    pandas = pytest.importorskip("pandas")
    frame = pandas.read_csv(path, comment="#")
    assert list(frame.columns) == names
    np.testing.assert_array_equal(frame["im(rate_x->pos_y)"].to_numpy(), h.imag)
    with open(path, newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(line for line in stream if not line.startswith("#")))
    assert [float(r["frequency_hz"]) for r in rows] == f.tolist()


def test_an_old_csv_without_the_block_still_reads(tmp_path, anisotropic_frf):
    text = frf_to_csv(anisotropic_frf)
    old = "".join(line for line in io.StringIO(text) if not line.startswith("#"))
    path = tmp_path / "old.csv"
    path.write_text(old, encoding="utf-8")
    back = read_csv_frf(path)
    assert back.metadata == {"source": str(path), "format": "CSV"}
    np.testing.assert_array_equal(back.data, anisotropic_frf.data)
    assert read_csv_header(path) is None
    assert named_loop(back.metadata, str(path)) is None
    plain = tmp_path / "plain.csv"
    plain.write_text("frequency_hz,re,im\n10,0.5,0.1\n20,0.4,0.2\n", encoding="utf-8")
    assert read_csv_frf(plain).metadata == {"source": str(plain), "format": "CSV"}


def test_a_file_header_naming_a_loop_no_option_allows_is_refused(tmp_path):
    for key, value, allowed in (("configuration", "fuller",
                                 "one of plain, stiffness, inner, full"),
                                ("outer_damping", 1.5, "a number >= 0 and < 1"),
                                ("stiffness_comp", "one", "a number >= 0"),
                                ("prewarp_hz", 0, "a number > 0")):
        metadata = {"configuration": "full", "domain": "digital", key: value}
        with pytest.raises(MeasuredDataError, match=f"x.csv: header {key} = .*expected "
                                                    f"{allowed}"):
            named_loop(metadata, "x.csv")


def test_a_continuous_file_names_no_dsp():
    named = named_loop({"configuration": "inner", "domain": "continuous",
                        "method": "tustin", "prewarp_hz": 10.0, "outer": None}, "x")
    assert named == {"configuration": "inner", "domain": "continuous"}


# --------------------------------------------------------------------------------------
# Sweep CSV and run CSV
# --------------------------------------------------------------------------------------

def _sweep() -> SweepResult:
    f = np.geomspace(2, 200, 5)
    data = np.stack([1 / (1 + 1j * f / 50), 1e-3 * np.exp(-1j * f / 90)], axis=1)[:, :, None]
    metadata = {"source": "excite_x", "configuration": "inner", "model": "rigid-body",
                "stiffness_comp": 1.0, "outer": None, "inner": "damped",
                "units": {"excite_x": "V", "pos_x": "V", "pos_y": "V"},
                "method": "zoh"}
    frf = FrequencyResponse(f, data, ("excite_x",), ("pos_x", "pos_y"), metadata)
    saturated = np.array([False, False, True, False, False])
    return SweepResult(frf, np.abs(data) * 1e-3, saturated, False, np.full(5, 5e-3), 2.0,
                       np.zeros(5, bool))


def test_sweep_csv_round_trip(tmp_path):
    result = _sweep()
    path = tmp_path / "frf.csv"
    path.write_text(sweep_csv(result, {"test": "inner-verify", "prewarp_hz": None,
                                       "adc_bits": 12}), encoding="utf-8")
    back = read_csv_frf(path)
    assert back.metadata == {**result.frf.metadata, "test": "inner-verify",
                             "prewarp_hz": None, "adc_bits": 12, "domain": "digital",
                             "source": str(path), "format": "CSV"}
    assert named_loop(back.metadata, "f") == {
        "configuration": "inner", "model": "rigid-body", "stiffness_comp": 1.0,
        "inner": "damped", "domain": "digital", "method": "zoh", "test": "inner-verify"}
    columns = read_sweep_columns(path)
    np.testing.assert_array_equal(columns.saturated, result.saturated)
    np.testing.assert_array_equal(columns.uncertainty[("excite_x", "pos_y")],
                                  result.uncertainty[:, 1, 0])
    header = read_csv_header(path)
    assert header.kind == SWEEP
    assert header.column_units == ("Hz", *["V/V"] * 6, "V", "0/1")
    table = np.loadtxt(path, delimiter=",", comments="#", skiprows=1)
    assert table.shape == (5, 9)


def _run() -> SimulationResult:
    t = np.arange(200) * 5e-5
    signals = {name: np.sin(2 * np.pi * 100 * t + i) for i, name in
               enumerate(("rate_x", "rate_y", "excite_x", "excite_y", *Y_NAMES))}
    return SimulationResult(t, signals, t > 0.009)


def test_run_csv_names_its_units_and_the_callers_metadata(tmp_path):
    result = _run()
    metadata = {"configuration": "inner", "input": "excite_x", "waveform": "sine"}
    path = tmp_path / "run.csv"
    write_run(result, str(path), metadata=metadata)
    header = parse_header(path.read_text(encoding="utf-8"), str(path))
    assert header.kind == RUN
    assert header.metadata == {**metadata, "units": SIGNAL_UNITS}
    assert header.metadata["units"]["rate_x"] == "rad/s"
    assert dict(zip(COLUMNS, header.column_units, strict=True)) == {
        "time_s": "s", "rate_x": "rad/s", "rate_y": "rad/s", "excite_x": "V",
        "excite_y": "V", **dict.fromkeys(Y_NAMES, "V"), "saturated": "0/1"}
    table = np.genfromtxt(path, delimiter=",", names=True)
    np.testing.assert_array_equal(table["pos_y"], result.signals["pos_y"])
    np.testing.assert_array_equal(table["saturated"], result.saturated.astype(float))


def test_a_streamed_run_csv_has_the_same_header(tmp_path):
    from mesg.digital.simulate import SimulationChunk

    result = _run()
    metadata = {"configuration": "full"}
    write_run(result, str(tmp_path / "a.csv"), metadata=metadata)
    chunk = SimulationChunk(0, result.time_s, result.signals, result.saturated,
                            result.time_s.size)
    stream_run_csv([chunk], str(tmp_path / "b.csv"), steps=result.time_s.size,
                   period_s=5e-5, metadata=metadata)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


@pytest.mark.parametrize("value", [10**400, float("nan"), -1.0, "bogus", True])
def test_a_header_number_out_of_range_is_one_error(value):
    """A 400-digit integer raised OverflowError through compare ('internal error')."""
    with pytest.raises(MeasuredDataError, match=r"f.csv: header stiffness_comp = .*: "
                                                r"expected a number >= 0"):
        named_loop({"configuration": "full", "stiffness_comp": value}, "f.csv")
