"""Measured frequency responses from dynamic signal analyzers and CSV files.

Formats read into the one :class:`~mesg.response.FrequencyResponse` container (a
measured trace is the analyzer's channel 2 / channel 1, input ``ch1``, output ``ch2``):

* **SDF binary** (HP/Agilent 3566x/3567x ``.DAT``/``.SDF``), read record by record in
  :mod:`mesg.io.sdf` (not through ``sdfascii``, which rescales 35670A data as a power
  spectrum): the raw y data with the format's trace correction; the frequency axis
  rebuilt from the data header (linear f_k = first + k delta, or logarithmic
  f_k = first delta^k) or read from the X-axis Data record (arbitrary axes).
* **DSA ASCII** (``BASE.HDR`` header, ``BASE.X`` abscissa, ``BASE.TXT`` data; the
  ``.Z`` file is ignored): the header is parsed here for the trace type and units; the
  ``.TXT`` of a frequency response holds two columns (real, imaginary). The data are
  read here too: ``sdfascii.read_ascii_files`` packs x and y into one record array and
  fails on a two-column ``.TXT``, i.e. on every frequency response.
* **CSV**: a header row, then ``frequency_hz`` with either ``re`` and ``im`` columns, or
  ``magnitude_db`` and ``phase_deg``, or ``magnitude`` and ``phase_deg``; mesg's own
  FRF export (``re(IN->OUT)``/``im(IN->OUT)`` pairs) reads back whole. The metadata
  block of mesg's CSV files (:mod:`mesg.io.csv_header`: the loop, the units) becomes
  the response's metadata; a file without one reads as before.

:func:`read_measured` tells the three apart by their content (:func:`detect_format`),
not by their names: analyzers and users name files freely (``.DAT``, ``.SDF``,
``.txt``), and a CSV named ``.txt`` is not a DSA ASCII set.

A trace that is not a frequency response (an auto-power spectrum, a time record) is
refused with a message naming what it is, as is an empty trace. Header metadata is kept in
``FrequencyResponse.metadata``. Every file is read through :mod:`mesg.files`: regular
files only (never a FIFO or a device), each kind under its size limit; text files may
start with a UTF-8 byte-order mark; a CSV column name given twice is refused.
"""

from __future__ import annotations

import io
import math
import os
import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from mesg.errors import MeasuredDataError
from mesg.files import (
    ANALYZER_LIMIT,
    CSV_LIMIT,
    HEADER_LIMIT,
    CsvTable,
    input_name,
    is_regular_file,
    read_csv_table,
    read_input_bytes,
    read_input_text,
)
from mesg.response import FrequencyResponse, first_bad_frequency, frequency_axis_problem

if TYPE_CHECKING:
    from mesg.io.csv_header import CsvHeader

_FRF_TYPES = {"Frequency response", "FREQ_RESP_DATA", "FRF_DATA", "Transfer function"}


def _check_axis(f: np.ndarray, where: str) -> None:
    """The frequency axis of an FRF file (:func:`mesg.response.frequency_axis_problem`,
    the one statement of the rule), as a MeasuredDataError naming ``where``."""
    problem = frequency_axis_problem(f, f"{where}: frequency")
    if problem is not None:
        hint = " (an FRF has no 0 Hz point: drop it first)" if np.any(f == 0) else ""
        raise MeasuredDataError(problem + hint)


def _metadata(source: str | Path, file_format: str, **fields) -> dict:
    """The metadata of a measured FRF: where it came from and in which format, then what
    the format's header tells (one layout for SDF, DSA ASCII and CSV)."""
    return {"source": str(source), "format": file_format, **fields}


def _frequency_axis(first: float, delta: float, count: int, resolution: str, where: str
                    ) -> np.ndarray:
    k = np.arange(count)
    if resolution.lower().startswith("log"):
        if not (first > 0 and delta > 1):
            raise MeasuredDataError(f"{where}: logarithmic axis with first x {first!r} and "
                                    f"ratio {delta!r}; expected first > 0 and ratio > 1")
        with np.errstate(over="ignore"):  # an overflow is a non-finite axis, named later
            return first * delta ** k
    if not delta > 0:
        raise MeasuredDataError(f"{where}: linear axis step {delta!r}; expected > 0")
    with np.errstate(over="ignore"):
        return first + delta * k


def read_sdf(path: str | Path) -> FrequencyResponse:
    """A frequency response from an SDF binary file (:mod:`mesg.io.sdf`: the raw y data
    with the format's trace correction, never a power-spectrum scaling; linear,
    logarithmic or arbitrary x axes).

    Raises
    ------
    MeasuredDataError
        Missing, not a regular file, over :data:`~mesg.files.ANALYZER_LIMIT`,
        truncated or corrupt, several traces or none, or a trace that is not a frequency
        response.
    """
    from mesg.io.sdf import read_sdf_trace

    name = input_name(path, "analyzer file", MeasuredDataError)
    data = read_input_bytes(path, noun="analyzer file", max_bytes=ANALYZER_LIMIT,
                            error=MeasuredDataError)
    trace = read_sdf_trace(data, name)
    kind = trace.data_type
    if kind not in _FRF_TYPES:
        article = "an" if kind[:1].lower() in "aeiou" else "a"
        raise MeasuredDataError(f"{name}: the trace is {article} {kind.lower()} ({kind!r}), "
                                "not a frequency response")
    if trace.x is None:
        start, stop = trace.fields["start_index"], trace.fields["stop_index"]
        f = _frequency_axis(trace.abscissa_first_x, trace.abscissa_delta_x,
                            trace.fields["num_points"], trace.x_resolution, name)
        f = f[start:stop + 1]
    else:
        f = trace.x
    _check_axis(f, name)
    if not np.all(np.isfinite(trace.y)):
        raise MeasuredDataError(f"{name}: non-finite values in the trace (point "
                                f"{int(np.argmin(np.isfinite(trace.y)))})")
    metadata = _metadata(path, "SDF", data_type=kind, x_resolution=trace.x_resolution,
                         abscissa_first_x=trace.abscissa_first_x,
                         abscissa_delta_x=trace.abscissa_delta_x, y_unit=trace.y_unit,
                         application=trace.application, sdf_revision=trace.revision,
                         trace_correction=trace.fields["trace_correction"])
    return FrequencyResponse(f, trace.y.astype(complex)[:, None, None], ("ch1",), ("ch2",),
                             metadata)


def _read_dsa_header(path: Path) -> dict[str, str]:
    fields: dict[str, str] = {}
    text = read_input_text(path, noun="DSA ASCII header", max_bytes=HEADER_LIMIT,
                           error=MeasuredDataError, encoding="latin-1")
    for line in text.splitlines():
        match = re.match(r"\s*([A-Za-z_][\w.]*)\s+(.*?)\s*$", line)
        if match and match.group(1) not in fields:
            fields[match.group(1)] = match.group(2).strip('"')
    return fields


_DSA_NAMES = {"AUTO_PWR_DATA": "an auto-power spectrum", "CROSS_PWR_DATA": "a cross-power "
              "spectrum", "TIME_DATA": "a time record", "LINEAR_SPECTRUM_DATA": "a linear "
              "spectrum", "PSD_DATA": "a power spectral density"}


def _dsa_numbers(path: Path, ndmin: int) -> np.ndarray:
    """The numbers of a DSA ASCII ``.X``/``.TXT`` file (whitespace-separated)."""
    text = read_input_text(path, noun="DSA ASCII data file", max_bytes=ANALYZER_LIMIT,
                           error=MeasuredDataError, encoding="latin-1")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": said below
            return np.loadtxt(io.StringIO(text), dtype=float, ndmin=ndmin)
    except ValueError as exc:
        raise MeasuredDataError(f"{path}: unreadable DSA ASCII data ({exc})") from None


def read_dsa_ascii(base: str | Path) -> FrequencyResponse:
    """A frequency response from a DSA ASCII set ``base.HDR``/``.X``/``.TXT``.

    ``base`` may be given with or without one of those suffixes. Each file is read as
    :func:`mesg.files.read_input_text` reads inputs (a regular file; the header at
    most :data:`~mesg.files.HEADER_LIMIT`, the data at most
    :data:`~mesg.files.ANALYZER_LIMIT` bytes).
    """
    base = Path(input_name(base, "DSA ASCII set", MeasuredDataError))
    if base.suffix.upper() in (".HDR", ".X", ".TXT", ".Z"):
        base = base.with_suffix("")
    if not base.name:
        raise MeasuredDataError(f"{base}: not a DSA ASCII set (expected BASE.HDR, BASE.X, "
                                "BASE.TXT)")
    files = {s: base.with_name(base.name + s) for s in (".HDR", ".X", ".TXT")}
    for suffix, file in files.items():
        if not os.path.lexists(file):
            raise MeasuredDataError(f"{base}: DSA ASCII set lacks {file.name} ({suffix} file)")
    header = _read_dsa_header(files[".HDR"])
    kind = header.get("dataType", "")
    if kind not in _FRF_TYPES:
        name = _DSA_NAMES.get(kind, f"a {kind or 'untyped'} trace")
        raise MeasuredDataError(f"{files['.HDR']}: the trace is {name} (dataType {kind}), not "
                                "a frequency response")
    f = _dsa_numbers(files[".X"], 1)
    y = _dsa_numbers(files[".TXT"], 2)
    if f.ndim != 1:
        raise MeasuredDataError(f"{files['.X']}: expected one abscissa value per line")
    if f.size == 0:
        raise MeasuredDataError(f"{files['.X']}: empty trace (no abscissa values)")
    if y.ndim != 2 or y.shape[1] != 2:
        raise MeasuredDataError(f"{files['.TXT']}: a frequency response needs two columns "
                                "(real, imaginary)")
    if f.size != y.shape[0]:
        raise MeasuredDataError(f"{base}: {f.size} abscissa values for {y.shape[0]} data rows")
    _check_axis(f, str(files[".X"]))
    if not np.all(np.isfinite(y)):
        raise MeasuredDataError(f"{files['.TXT']}: non-finite values in the trace")
    metadata = _metadata(base, "DSA ASCII", data_type=kind,
                         x_resolution=header.get("xResolution_type", ""))
    return FrequencyResponse(f, (y[:, 0] + 1j * y[:, 1])[:, None, None], ("ch1",), ("ch2",),
                             metadata)


def cell_numbers(table: CsvTable) -> tuple[np.ndarray, list[int]]:
    """The data rows of ``table`` as a float array (one row per line) and their line
    numbers; every cell a finite number."""
    rows, numbers = [], []
    for number, cells in table.rows:
        if len(cells) != len(table.header):
            raise MeasuredDataError(f"{table.where(number)}: {len(cells)} values for "
                                    f"{len(table.header)} columns")
        try:
            values = [float(c) for c in cells]
        except ValueError:
            raise MeasuredDataError(f"{table.where(number)}: {','.join(cells).strip()!r}: "
                                    "expected numbers") from None
        for column, value in zip(table.header, values, strict=True):
            if not math.isfinite(value):
                raise MeasuredDataError(f"{table.where(number)}: {column} = {value!r}: "
                                        "non-finite value; expected a finite number")
        rows.append(values)
        numbers.append(number)
    return np.array(rows), numbers


def read_csv_header(path: str | Path) -> CsvHeader | None:
    """The metadata block of a mesg CSV file (:func:`mesg.io.csv_header.parse_header`),
    None for a file without one. Read as :func:`mesg.files.read_csv_table` reads tables.

    Raises
    ------
    MeasuredDataError
        The file cannot be read, or its block is malformed (named, with the line).
    """
    from mesg.io.csv_header import parse_header

    text = read_input_text(path, noun="CSV file", max_bytes=CSV_LIMIT,
                           error=MeasuredDataError)
    return parse_header(text, input_name(path, "CSV file", MeasuredDataError))


def _finite_response(h: np.ndarray, col: dict[str, np.ndarray], numbers: list[int],
                     table: CsvTable) -> np.ndarray:
    """``h`` (n, ...) when every value is finite, else a MeasuredDataError naming the
    line and the column whose value overflowed in the conversion."""
    bad = ~np.isfinite(h.reshape(h.shape[0], -1)).all(axis=1)
    if not bad.any():
        return h
    i = int(np.argmax(bad))
    if "magnitude_db" in col:
        column = "magnitude_db"
        why = ("|H| = 10^(magnitude_db / 20) overflows; at most "
               f"{20 * math.log10(np.finfo(float).max):.6g} dB")
    else:
        column = next((name for name in ("magnitude", "re", "im") if name in col), "value")
        why = "the response is not a finite number"
    raise MeasuredDataError(f"{table.where(numbers[i])}: {column} = {col[column][i]:g}: "
                            f"{why}")


def read_csv_frf(path: str | Path) -> FrequencyResponse:
    """A frequency response from CSV (see the module docstring for the columns).

    Read as :func:`mesg.files.read_csv_table` reads tables: a regular file of at
    most :data:`~mesg.files.CSV_LIMIT` bytes, a UTF-8 byte-order mark dropped, each
    column name at most once. Every value, and every response value after the
    conversion from dB or magnitude and phase, must be finite.
    """
    table = read_csv_table(path, noun="CSV file", error=MeasuredDataError)
    source, header = table.source, table.header
    written = read_csv_header(path)
    if not table.rows:
        raise MeasuredDataError(f"{source}: needs a header row and at least one data row")
    if "frequency_hz" not in header:
        raise MeasuredDataError(f"{table.where()}: no 'frequency_hz' column; header has "
                                f"{', '.join(header)}")
    values, numbers = cell_numbers(table)
    col = {name: values[:, i] for i, name in enumerate(header)}
    f = col["frequency_hz"]
    i = first_bad_frequency(f)
    if i is not None:
        raise MeasuredDataError(
            f"{table.where(numbers[i])}: frequency_hz = {f[i]:g} must be positive and "
            "exceed the previous row's" + (f" ({f[i - 1]:g})" if i else ""))
    meta = _metadata(source, "CSV") if written is None else \
        {**written.metadata, **_metadata(source, "CSV")}
    if "re" in col and "im" in col:
        h = col["re"] + 1j * col["im"]
    elif "phase_deg" in col and ("magnitude_db" in col or "magnitude" in col):
        if "magnitude_db" in col:
            with np.errstate(over="ignore"):
                mag = 10.0 ** (col["magnitude_db"] / 20)
        else:
            mag = col["magnitude"]
            if np.any(mag < 0):
                k = int(np.argmax(mag < 0))
                raise MeasuredDataError(f"{table.where(numbers[k])}: magnitude = "
                                        f"{mag[k]:g}: expected a value >= 0 (the phase "
                                        "carries the sign)")
        with np.errstate(invalid="ignore", over="ignore"):
            h = mag * np.exp(1j * np.radians(col["phase_deg"]))
    else:
        pairs = [re.fullmatch(r"re\((\w+)->(\w+)\)", name) for name in header]
        pairs = [m.groups() for m in pairs if m]
        if not pairs:
            raise MeasuredDataError(
                f"{table.where()}: expected columns re,im or magnitude_db,phase_deg or "
                f"magnitude,phase_deg (or mesg's re(IN->OUT)/im(IN->OUT) pairs); header has "
                f"{', '.join(header)}")
        inputs = tuple(dict.fromkeys(i for i, _ in pairs))
        outputs = tuple(dict.fromkeys(o for _, o in pairs))
        data = np.zeros((f.size, len(outputs), len(inputs)), dtype=complex)
        for i, o in pairs:
            imag = col.get(f"im({i}->{o})")
            if imag is None:
                raise MeasuredDataError(f"{table.where()}: re({i}->{o}) without im({i}->{o})")
            data[:, outputs.index(o), inputs.index(i)] = col[f"re({i}->{o})"] + 1j * imag
        return FrequencyResponse(f, _finite_response(data, col, numbers, table), inputs,
                                 outputs, meta)
    h = _finite_response(h, col, numbers, table)
    return FrequencyResponse(f, h[:, None, None], ("ch1",), ("ch2",), meta)


_DSA_SUFFIXES = (".HDR", ".X", ".TXT", ".Z")
#: What a DSA ASCII header holds near its top (the 35670A writes SDF_FILE_HDR first).
_DSA_MARKS = (b"SDF_FILE_HDR", b"dataType")
_SNIFF = 4096
_KINDS = ("SDF binary (it starts with b'B\\x00'), a DSA ASCII set (BASE.HDR, a text "
          "header naming SDF_FILE_HDR, beside BASE.X and BASE.TXT) or CSV (a header row "
          "with frequency_hz, comma-separated) or mesg's FRF JSON (an object with "
          "frequency_hz and responses)")


def _dsa_header_beside(path: Path) -> Path | None:
    """The ``BASE.HDR`` (any case of the suffix) of a set that ``path`` names or belongs
    to (``BASE``, ``BASE.X``, ``BASE.TXT``, ``BASE.Z``), if it exists."""
    base = path.with_suffix("") if path.suffix.upper() in _DSA_SUFFIXES else path
    if not base.name:
        return None
    for suffix in (".HDR", ".hdr", ".Hdr"):
        candidate = base.with_name(base.name + suffix)
        if is_regular_file(candidate):
            return candidate
    return None


def _is_dsa_header(data: bytes) -> bool:
    head = data[:_SNIFF]
    return any(mark in head for mark in _DSA_MARKS)


def _first_text_line(data: bytes) -> str | None:
    """The first line that is neither blank nor a ``#`` comment, when the file's start
    is text (UTF-8, a byte-order mark allowed, no NUL); None for binary data."""
    head = data[:_SNIFF]
    if head.startswith(b"\xef\xbb\xbf"):
        head = head[3:]
    if any(byte < 0x20 and byte not in b"\t\n\r\x0c" for byte in head):
        return None   # control bytes: binary data
    text = head.decode("utf-8", errors="replace")
    if text.count("\ufffd") > 2:
        return None
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            return line.strip()
    return ""


def detect_format(path: str | Path) -> str:
    """Which reader an FRF file needs, from its content: ``"sdf"``, ``"dsa"``, ``"json"``
    or ``"csv"`` (the extension only breaks a tie: a ``.csv`` that is neither SDF nor a DSA
    header is read as CSV, so that its error names the line).

    * SDF: the file starts with the SDF identifier ``b"B\\x00"``;
    * DSA ASCII: the file is a DSA header (``SDF_FILE_HDR`` or ``dataType`` in its first
      4 KiB), or a member (``.X``, ``.TXT``, ``.Z``) or the base name of a set whose
      ``BASE.HDR`` exists (a missing member is then named by :func:`read_dsa_ascii`);
    * JSON: text starting with ``{`` (mesg's FRF JSON, :mod:`mesg.io.frf_json`);
    * CSV: text whose first line (past blank and ``#`` lines) has a comma.

    Raises
    ------
    MeasuredDataError
        Missing, unreadable, not a regular file, over the size limit, or none of the
        three (naming what the file starts with and what is allowed).
    """
    path = Path(input_name(path, "analyzer file", MeasuredDataError))
    if not os.path.lexists(path):
        if _dsa_header_beside(path) is not None:
            return "dsa"   # BASE, or a missing member of a set: read_dsa_ascii names it
        if path.suffix.lower() == ".csv":
            return "csv"   # "no such CSV file"
    data = read_input_bytes(path, noun="analyzer file", max_bytes=ANALYZER_LIMIT,
                            error=MeasuredDataError)
    from mesg.io.sdf import IDENTIFIER

    if data.startswith(IDENTIFIER):
        return "sdf"
    if _is_dsa_header(data):
        return "dsa"
    if path.suffix.upper() in _DSA_SUFFIXES[1:] and _dsa_header_beside(path) is not None:
        return "dsa"
    if data.lstrip().startswith(b"{"):
        return "json"  # before CSV: mesg's JSON is one line with commas
    line = _first_text_line(data)
    if line and "," in line:
        return "csv"
    if path.suffix.lower() == ".csv":
        return "csv"
    if path.suffix.upper() in (".X", ".TXT") and line is not None:
        raise MeasuredDataError(
            f"{path}: a column of numbers without its DSA ASCII header "
            f"{path.with_suffix('.HDR').name} beside it, and not CSV (no comma in its first "
            f"line {line[:40]!r}); expected {_KINDS}")
    start = data[:8]
    what = "an empty file" if not data else \
        (f"text whose first line is {line[:40]!r}" if line is not None
         else f"binary data starting with {start!r}")
    raise MeasuredDataError(f"{path}: not an FRF file mesg reads: {what}; expected {_KINDS}")


def read_measured(path: str | Path) -> FrequencyResponse:
    """Read an FRF file of any of the three formats, told apart by its content
    (:func:`detect_format`), not by its extension: a CSV named ``.txt`` is read as CSV,
    an SDF file named ``.csv`` as SDF."""
    kind = detect_format(path)
    if kind == "sdf":
        return read_sdf(path)
    if kind == "dsa":
        return read_dsa_ascii(path)
    if kind == "json":
        from mesg.io.frf_json import frf_from_json

        return frf_from_json(read_input_bytes(path, noun="analyzer file",
                                             max_bytes=ANALYZER_LIMIT,
                                             error=MeasuredDataError).decode("utf-8",
                                                                             "replace"),
                             str(path))
    return read_csv_frf(path)
