"""Fuzz of the analyzer-file import (issue 9): mutated real files are read whole or
refused cleanly.

The bases are the real files of ../shared/data/analyzer (see its README):

* **SDF**: ``HP35665A_swept_sine_frf.DAT`` (401-point swept-sine FRF), mutated by bit
  flips anywhere or in the header records, truncations, appended bytes, and overwrites of
  header fields (the ones ``mesg.io.sdf`` reads: application, record counts and offsets,
  data type, point count, x resolution and formats, power/complex flags, units; each
  record's type and size; and any offset) with edge values of a short, long, float or
  double (0, -1, extremes, NaN, infinities, subnormals), and NaN/infinity poked into the
  y data.
* **DSA ASCII**: the ``ASCII3KH`` set (an HP 35670A power spectrum, refused as not an
  FRF) as it is, and retyped as a frequency response (``dataType FREQ_RESP_DATA``; its
  abscissa without the 0 Hz line; its spectrum as the real part beside a derived
  imaginary part), so that mutations reach the data and axis checks.
* **CSV**: the SDF's 401 points written as mesg's own export (``re(ch1->ch2)`` pairs),
  as ``re,im``, ``magnitude_db,phase_deg`` and ``magnitude,phase_deg``.

Text files are mutated line by line: deletions, duplications, swaps, inserted lines,
token replacements (nan, inf, 1e400, an empty token, text, a column name, a NUL...) and
byte truncations. Each mutated file is written to a temporary folder and read by
``mesg.io.analyzer.read_measured`` (what ``mesg import`` and ``mesg compare`` call) with
every warning an error. Asserted: it returns a FrequencyResponse with at least one point,
a finite, positive, strictly increasing frequency axis and finite data, or raises a
``MesgError`` whose message is one non-empty line; nothing else. A handful of mutated
files also go through ``mesg import FILE --out x.csv`` in-process.

CI runs a fixed (derandomised) set; ``HYPOTHESIS_PROFILE=explore`` draws new ones.
"""

from __future__ import annotations

import functools
import os
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.cli import assert_one_line, run

from mesg.errors import MesgError
from mesg.io import frf_to_csv
from mesg.io.analyzer import read_csv_frf, read_measured, read_sdf
from mesg.response import FrequencyResponse

pytestmark = pytest.mark.slow

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "analyzer"
SDF_FILE = DATA / "HP35665A_swept_sine_frf.DAT"
ASCII_BASE = DATA / "ASCII3KH"

EXPLORE = os.environ.get("HYPOTHESIS_PROFILE") == "explore"


def _settings(examples: int) -> settings:
    """Derandomised for CI (``examples`` sized so the module stays within ~30 s on a
    loaded 2-core machine); ``HYPOTHESIS_PROFILE=explore``: random, 10 times as many."""
    return settings(max_examples=examples * (10 if EXPLORE else 1), deadline=None,
                    derandomize=not EXPLORE, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


# --------------------------------------------------------------------------------------
# The bases (read once)
# --------------------------------------------------------------------------------------

@functools.cache
def sdf_bytes() -> bytes:
    return SDF_FILE.read_bytes()


@functools.cache
def sdf_records() -> list[tuple[int, int, int]]:
    """(offset, recordType, recordSize) of every record of the real SDF file."""
    data, offset, records = sdf_bytes(), 2, []
    while offset + 6 <= len(data):
        kind, size = struct.unpack_from(">hi", data, offset)
        records.append((offset, kind, size))
        offset += size
    return records


def y_data_start() -> int:
    offset, kind, _ = sdf_records()[-1]
    assert kind == 17  # the Y-axis Data record comes last
    return offset + 6


# Byte offsets of the header fields mesg.io.sdf reads in the HP35665A file (SDF revision
# 2; record starts from sdf_records(): file header 2, measurement header 66, data header
# 206, vector header 340, channel headers 358 and 550, scan structure 1264), with formats.
FILE_HDR, MEAS_HDR, DATA_HDR, VECTOR_HDR, CHANNELS, SCAN = 2, 66, 206, 340, (358, 550), 1264
FIELDS = [
    (FILE_HDR + 6, ">h"), (FILE_HDR + 8, ">h"),          # revision, application code
    *[(FILE_HDR + 24 + 2 * k, ">h") for k in range(6)],  # record counts
    *[(FILE_HDR + 36 + 4 * k, ">i") for k in range(7)],  # record offsets
    (MEAS_HDR + 24, ">h"), (MEAS_HDR + 26, ">h"),        # start/stopFreqIndex
    (DATA_HDR + 26, ">h"), (DATA_HDR + 28, ">h"),        # domain, dataType
    (DATA_HDR + 30, ">h"), (DATA_HDR + 32, ">h"),        # num_of_points, last_valid_index
    (DATA_HDR + 114, ">d"), (DATA_HDR + 122, ">d"),      # abscissa first x, delta x
    *[(DATA_HDR + 42 + 2 * k, ">h") for k in range(9)],  # x resolution .. yIsValid
    (DATA_HDR + 60, ">i"),                               # first_VECTOR_recordNum
    (DATA_HDR + 64, ">h"), (DATA_HDR + 66, ">h"),        # rows, columns of traces
    *[(VECTOR_HDR + 10 + 2 * k, ">h") for k in range(4)],  # channels, channelPowers
    *[(c + 64, ">h") for c in CHANNELS], *[(c + 66, ">h") for c in CHANNELS],  # window
    *[(c + 68 + 4 * k, ">f") for c in CHANNELS for k in range(5)],  # window factors
    *[(c + 138, ">f") for c in CHANNELS],                # int2engrUnit
    (SCAN + 6, ">h"),                                    # scans
]
EDGE = {
    ">h": [0, 1, -1, 2, 3, 4, 5, 10, 17, 401, 402, -99, 32767, -32768],
    ">i": [0, 1, -1, 6, 64, 4518, 4519, 2**31 - 1, -(2**31), 1 << 20],
    ">f": [0.0, -0.0, 1.0, -1.0, float("nan"), float("inf"), float("-inf"), 1e-45, 3.4e38],
    ">d": [0.0, -0.0, 1.0, -1.0, 1.0000001, float("nan"), float("inf"), float("-inf"),
           5e-324, 1e300, -1e300, 1.7976931348623157e308],
    # raw IEEE bit patterns (a Python float cannot carry a signalling NaN through struct)
    ">I": [0x7F800001, 0xFF800001, 0x7FC00000, 0x7F800000, 0x00000001, 0x80000000],
    ">Q": [0x7FF0000000000001, 0x7FF8000000000000, 0x7FF0000000000000, 1],
}


@functools.cache
def dsa_bases() -> dict[str, dict[str, str]]:
    """The real set, and the same set retyped as a frequency response."""
    files = {s: ASCII_BASE.with_suffix(s).read_text(encoding="latin-1")
             for s in (".HDR", ".X", ".TXT")}
    x_lines = files[".X"].splitlines()
    y_lines = files[".TXT"].splitlines()
    assert float(x_lines[0]) == 0.0  # an FRF has no 0 Hz point: drop it
    frf = {".HDR": files[".HDR"].replace("AUTO_PWR_DATA", "FREQ_RESP_DATA"),
           ".X": "\n".join(x_lines[1:]) + "\n",
           ".TXT": "".join(f"{y}  {-float(y) / 3:.6e}\n" for y in y_lines[1:])}
    assert frf[".HDR"] != files[".HDR"]
    return {"power": files, "frf": frf}


@functools.cache
def csv_bases() -> dict[str, str]:
    """The SDF's points in each CSV layout read_csv_frf accepts."""
    frf = read_sdf(SDF_FILE)
    f, h = frf.frequency_hz, frf.data[:, 0, 0]

    def table(header: str, *columns) -> str:
        rows = (",".join(repr(float(v)) for v in row) for row in zip(f, *columns,
                                                                     strict=True))
        return header + "\n" + "\n".join(rows) + "\n"

    return {"mesg": frf_to_csv(frf),
            "re_im": table("frequency_hz,re,im", h.real, h.imag),
            "db": table("frequency_hz,magnitude_db,phase_deg",
                        20 * np.log10(np.abs(h)), np.degrees(np.angle(h))),
            "magnitude": table("frequency_hz,magnitude,phase_deg", np.abs(h),
                               np.degrees(np.angle(h)))}


def test_the_bases_are_read_as_expected(tmp_path):
    """The unmutated bases: the SDF and every CSV layout read (401 points), the real DSA
    set is refused as a power spectrum, the retyped one reads (1600 points)."""
    assert check_read(_write_sdf(tmp_path, sdf_bytes())).frequency_hz.size == 401
    for name, text in csv_bases().items():
        frf = check_read(_write_csv(tmp_path, text))
        assert frf.frequency_hz.size == 401, name
    assert check_read(_write_dsa(tmp_path, dsa_bases()["power"])) is None
    assert check_read(_write_dsa(tmp_path, dsa_bases()["frf"])).frequency_hz.size == 1600


# --------------------------------------------------------------------------------------
# Mutations (data, so that the CLI cases below can name theirs)
# --------------------------------------------------------------------------------------

def mutate_bytes(data: bytes, ops) -> bytes:
    buffer = bytearray(data)
    for op, *args in ops:
        if op == "flip":
            offset, bit = args
            if buffer:
                buffer[offset % len(buffer)] ^= 1 << bit
        elif op == "truncate":
            (length,) = args
            del buffer[length % (len(buffer) + 1):]
        elif op == "append":
            (extra,) = args
            buffer += extra
        elif op == "put":
            offset, fmt, value = args
            size = struct.calcsize(fmt)
            if offset + size <= len(buffer):
                struct.pack_into(fmt, buffer, offset, value)
        else:
            raise AssertionError(op)
    return bytes(buffer)


def mutate_text(text: str, ops, separator: str | None) -> str:
    """``separator``: the token separator (``None``: whitespace)."""
    lines = text.splitlines()
    for op, *args in ops:
        n = len(lines)
        if op == "truncate":
            joined = "\n".join(lines)
            lines = joined[:args[0] % (len(joined) + 1)].split("\n")
            continue
        if op == "insert":
            lines.insert(args[0] % (n + 1), args[1])
            continue
        if not n:
            continue
        i = args[0] % n
        if op == "delete":
            del lines[i]
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = args[1] % n
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "token":
            tokens = lines[i].split(separator)
            if tokens:
                tokens[args[1] % len(tokens)] = args[2]
            lines[i] = (separator or " ").join(tokens)
        else:
            raise AssertionError(op)
    return "\n".join(lines) + "\n"


INDEX = st.integers(0, 1 << 20)
TOKENS = ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e400", "-1e400", "1e-400",
          "1e308", "1e5", "0", "-0", "-1", "", " ", "text", "0x10", "1_0", "1,5", "é",
          "\x00", "\ufeff1", '"1"', "frequency_hz", "re", "im", "magnitude_db",
          "re(ch1->ch2)", "FREQ_RESP_DATA", "AUTO_PWR_DATA", "TIME_DATA"]
LINES = st.one_of(st.sampled_from(["", "#", ",,,", "1,2,3", "1 2", "nan nan", "dataType",
                                   "frequency_hz,re,im", "\x00\x00", "1e400,0,0"]),
                  st.text(max_size=30))


def text_ops(max_ops: int = 4) -> st.SearchStrategy:
    op = st.one_of(
        st.tuples(st.just("delete"), INDEX),
        st.tuples(st.just("duplicate"), INDEX),
        st.tuples(st.just("swap"), INDEX, INDEX),
        st.tuples(st.just("token"), INDEX, st.integers(0, 8),
                  st.one_of(st.sampled_from(TOKENS), st.text(max_size=8))),
        st.tuples(st.just("insert"), INDEX, LINES),
        st.tuples(st.just("truncate"), INDEX),
    )
    return st.lists(op, min_size=1, max_size=max_ops)


@st.composite
def sdf_ops(draw):
    header_end = y_data_start()
    record_fields = [(o, ">h") for o, _, _ in sdf_records()] + \
                    [(o + 2, ">i") for o, _, _ in sdf_records()]
    size = len(sdf_bytes())

    def put(offset_strategy, fmt=None):
        fmt = fmt or draw(st.sampled_from(sorted(EDGE)))
        return ("put", draw(offset_strategy), fmt, draw(st.sampled_from(EDGE[fmt])))

    ops = []
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "flip-header", "truncate", "append", "field",
                                     "record", "put-anywhere", "poke-y"]))
        if kind == "flip":
            ops.append(("flip", draw(st.integers(0, size - 1)), draw(st.integers(0, 7))))
        elif kind == "flip-header":
            ops.append(("flip", draw(st.integers(0, header_end - 1)),
                        draw(st.integers(0, 7))))
        elif kind == "truncate":
            ops.append(("truncate", draw(st.integers(0, size - 1))))
        elif kind == "append":
            ops.append(("append", draw(st.binary(min_size=1, max_size=64))))
        elif kind in ("field", "record"):
            offset, fmt = draw(st.sampled_from(FIELDS if kind == "field" else record_fields))
            ops.append(put(st.just(offset), fmt))
        elif kind == "put-anywhere":
            ops.append(put(st.integers(0, header_end)))
        else:  # a non-finite or huge float32 in the y data
            fmt, values = draw(st.sampled_from([
                (">f", [float("nan"), float("inf"), float("-inf"), 3.4e38, 1e-45]),
                (">I", EDGE[">I"])]))
            ops.append(("put", draw(st.integers(header_end, size - 4)), fmt,
                        draw(st.sampled_from(values))))
    return ops


# --------------------------------------------------------------------------------------
# Writing and the check
# --------------------------------------------------------------------------------------

def _write_sdf(folder: Path, data: bytes) -> Path:
    path = folder / "mutated.DAT"
    path.write_bytes(data)
    return path


def _write_csv(folder: Path, text: str) -> Path:
    path = folder / "mutated.csv"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    return path


def _write_dsa(folder: Path, files: dict[str, str]) -> Path:
    for suffix, text in files.items():
        (folder / f"FRF{suffix}").write_bytes(text.encode("latin-1", "replace"))
    return folder / "FRF"


# Warnings the library once let escape (found by this fuzz, fixed at their source; the
# tests at the end pin them): none is tolerated now.
KNOWN_WARNINGS: set[tuple[str, str]] = set()


def _innermost_mesg_function(exc: BaseException) -> str | None:
    tb, name = exc.__traceback__, None
    while tb is not None:
        if f"{os.sep}mesg{os.sep}" in tb.tb_frame.f_code.co_filename:
            name = tb.tb_frame.f_code.co_name
        tb = tb.tb_next
    return name


def _read_checked(path: Path, *, ignore_runtime_warnings: bool = False
                  ) -> FrequencyResponse | None:
    """read_measured(path) with every warning an error (but RuntimeWarnings, when
    ignored): a whole, finite FRF (returned), or a MesgError of one line (None)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if ignore_runtime_warnings:
            warnings.simplefilter("ignore", RuntimeWarning)
        try:
            frf = read_measured(path)
        except MesgError as exc:
            message = str(exc)
            assert message.strip() and "\n" not in message and "\r" not in message, \
                repr(message)
            return None
    assert isinstance(frf, FrequencyResponse), type(frf)
    f = np.asarray(frf.frequency_hz)
    data = np.asarray(frf.data)
    assert f.ndim == 1 and f.size >= 1, f.shape
    assert f.dtype.kind == "f" and np.all(np.isfinite(f)) and f[0] > 0, f[:5]
    assert np.all(np.diff(f) > 0), "frequency axis not strictly increasing"
    assert data.ndim == 3 and data.shape[0] == f.size and data.size, data.shape
    assert np.all(np.isfinite(data)), "non-finite data"
    return frf


def check_read(path: Path, *, tolerate_known: bool = True) -> FrequencyResponse | None:
    """:func:`_read_checked`. With ``tolerate_known``, a warning of
    :data:`KNOWN_WARNINGS` is let through, and the file read again without it must still
    be read whole or refused cleanly (the known bugs only add the warning: a bad point
    outside startFreqIndex..stopFreqIndex, say, is dropped and the rest reads)."""
    try:
        return _read_checked(path)
    except RuntimeWarning as exc:
        if not (tolerate_known and
                (str(exc), _innermost_mesg_function(exc)) in KNOWN_WARNINGS):
            raise
    return _read_checked(path, ignore_runtime_warnings=True)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("analyzer_fuzz")


# --------------------------------------------------------------------------------------
# The fuzz
# --------------------------------------------------------------------------------------

@_settings(1500)
@given(ops=sdf_ops())
def test_mutated_sdf_reads_whole_or_is_refused(folder, ops):
    check_read(_write_sdf(folder, mutate_bytes(sdf_bytes(), ops)))


@_settings(400)
@given(base=st.sampled_from(["frf", "frf", "frf", "power"]),
       edits=st.lists(st.tuples(st.sampled_from([".HDR", ".X", ".TXT"]), text_ops()),
                      min_size=1, max_size=2))
def test_mutated_dsa_ascii_reads_whole_or_is_refused(folder, base, edits):
    files = dict(dsa_bases()[base])
    for suffix, ops in edits:
        files[suffix] = mutate_text(files[suffix], ops, None)
    check_read(_write_dsa(folder, files))


@_settings(800)
@given(base=st.sampled_from(["mesg", "re_im", "db", "magnitude"]), ops=text_ops(5))
def test_mutated_csv_reads_whole_or_is_refused(folder, base, ops):
    check_read(_write_csv(folder, mutate_text(csv_bases()[base], ops, ",")))


# --------------------------------------------------------------------------------------
# A few mutated files through `mesg import` (in-process)
# --------------------------------------------------------------------------------------

CLI_CASES = [
    # A low mantissa bit of one y value: still a whole FRF.
    pytest.param("sdf", None, [("flip", 1310 + 4 * 7 + 3, 0)], 0, id="sdf-y-bit-flip"),
    pytest.param("sdf", None, [("truncate", 3000)], 1, id="sdf-truncated"),
    pytest.param("sdf", None, [("put", DATA_HDR + 30, ">h", 0)], 1, id="sdf-num-points-0"),
    pytest.param("csv", "db", [("delete", 7)], 0, id="csv-db-line-deleted"),
    pytest.param("dsa", "frf", [(".TXT", [("token", 20, 1, "nan")])], 1, id="dsa-nan-token"),
]


@pytest.mark.parametrize(("kind", "base", "ops", "code"), CLI_CASES)
def test_mutated_file_through_mesg_import(capsys, tmp_path, kind, base, ops, code):
    if kind == "sdf":
        path = _write_sdf(tmp_path, mutate_bytes(sdf_bytes(), ops))
    elif kind == "csv":
        path = _write_csv(tmp_path, mutate_text(csv_bases()[base], ops, ","))
    else:
        files = dict(dsa_bases()[base])
        for suffix, text_ops_ in ops:
            files[suffix] = mutate_text(files[suffix], text_ops_, None)
        path = _write_dsa(tmp_path, files)
    expected = check_read(path)  # the library's verdict, for the same file
    out_file = tmp_path / "x.csv"
    status, out, err = run(capsys, "import", path, "--out", out_file)
    assert status == code, (status, err)
    assert status == (1 if expected is None else 0)
    assert out == ""
    assert_one_line(err, "mesg")
    if status == 0:
        back = read_csv_frf(out_file)
        np.testing.assert_array_equal(back.frequency_hz, expected.frequency_hz)
        np.testing.assert_array_equal(back.data, expected.data)
    else:
        assert "error" in err
        assert not out_file.exists()


# --------------------------------------------------------------------------------------
# The bugs the fuzz found, fixed: one regression test each
# --------------------------------------------------------------------------------------

# Each was a numpy RuntimeWarning escaping as a second stderr line of `mesg import`:
# an inf y value (inf * 0 in (re + 1j im) * factor, mesg/io/sdf.py), also past the stop
# index where the point is dropped; an inf first frequency (inf - inf in np.diff,
# mesg.response.first_bad_frequency); a signalling NaN cast to float64 (mesg/io/sdf.py).


@pytest.mark.parametrize(("ops", "status"), [
    pytest.param([("put", 1310, ">f", float("inf"))], 1, id="sdf-y-inf",
                 ),
    pytest.param([("put", DATA_HDR + 114, ">d", float("inf"))], 1, id="sdf-first-x-inf",
                 ),
    pytest.param([("put", 1310, ">I", 0x7F800001)], 1, id="sdf-y-signalling-nan",
                 ),
    pytest.param([("put", 1310 + 8 * 393, ">f", float("inf")), ("put", MEAS_HDR + 26, ">h", 0)],
                 0, id="sdf-y-inf-outside-the-stop-index", ),
])
def test_non_finite_sdf_values_are_read_without_a_warning(capsys, tmp_path, ops, status):
    """Found by the SDF fuzz: each file is refused (or, the bad point dropped, read)
    with no warning from the library and one line from ``mesg import``."""
    assert y_data_start() == 1310
    path = _write_sdf(tmp_path, mutate_bytes(sdf_bytes(), ops))
    frf = check_read(path, tolerate_known=False)
    assert (frf is None) == (status == 1)
    out_file = tmp_path / "x.csv"
    code, out, err = run(capsys, "import", path, "--out", out_file)
    assert (code, out) == (status, "")
    assert_one_line(err, "mesg: error:" if status else "mesg: 1 points", "mutated.DAT"
                    if status else "x.csv")
    assert out_file.exists() == (status == 0)
