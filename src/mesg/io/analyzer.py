"""Measured frequency responses from dynamic signal analyzers and CSV files.

Formats read into the one :class:`~mesg.response.FrequencyResponse` container (a
measured trace is the analyzer's channel 2 / channel 1, input ``ch1``, output ``ch2``):

* **SDF binary** (HP/Agilent 3566x/3567x ``.DAT``/``.SDF``), through ``sdfascii``. The
  frequency axis is rebuilt from the data header: linear f_k = first + k delta, or
  logarithmic f_k = first delta^k.
* **DSA ASCII** (``BASE.HDR`` header, ``BASE.X`` abscissa, ``BASE.TXT`` data; the
  ``.Z`` file is ignored): the header is parsed here for the trace type and units; the
  ``.TXT`` of a frequency response holds two columns (real, imaginary). The data are
  read here too: ``sdfascii.read_ascii_files`` packs x and y into one record array and
  fails on a two-column ``.TXT``, i.e. on every frequency response.
* **CSV**: a header row, then ``frequency_hz`` with either ``re`` and ``im`` columns, or
  ``magnitude_db`` and ``phase_deg``, or ``magnitude`` and ``phase_deg``; mesg's own
  FRF export (``re(IN->OUT)``/``im(IN->OUT)`` pairs) reads back whole.

A trace that is not a frequency response (an auto-power spectrum, a time record) is
refused with a message naming what it is. Header metadata is kept in
``FrequencyResponse.metadata``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from mesg.errors import MeasuredDataError
from mesg.response import FrequencyResponse, first_bad_frequency, frequency_axis_problem

SDF_IDENTIFIER = b"B\x00"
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
        return first * delta ** k
    if not delta > 0:
        raise MeasuredDataError(f"{where}: linear axis step {delta!r}; expected > 0")
    return first + delta * k


def read_sdf(path: str | Path) -> FrequencyResponse:
    """A frequency response from an SDF binary file.

    Raises
    ------
    MeasuredDataError
        Missing, truncated or corrupt file, or a trace that is not a frequency response.
    """
    import sdfascii

    path = Path(path)
    if not path.is_file():
        raise MeasuredDataError(f"{path}: no such analyzer file")
    with path.open("rb") as stream:
        identifier = stream.read(2)
    if identifier != SDF_IDENTIFIER:
        # sdfascii would call sys.exit() here; say what the file is not instead.
        raise MeasuredDataError(f"{path}: not an SDF file (starts with {identifier!r}, SDF "
                                f"files start with {SDF_IDENTIFIER!r})")
    try:
        header, y = sdfascii.read_sdf_file(str(path))
    except (Exception, SystemExit) as exc:  # noqa: BLE001 - struct/Index/Key errors
        raise MeasuredDataError(f"{path}: not a readable SDF file ({type(exc).__name__}: "
                                f"{exc})") from None
    try:
        data_hdr = header["data_hdr"][0] if isinstance(header["data_hdr"], list) \
            else header["data_hdr"]
        kind = str(data_hdr["data_type"])
        count = int(data_hdr["num_points"])
        first, delta = float(data_hdr["abscissa_first_x"]), float(data_hdr["abscissa_delta_x"])
        resolution = str(data_hdr["x_resolution_type"])
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise MeasuredDataError(f"{path}: SDF data header incomplete ({exc})") from None
    if kind not in _FRF_TYPES:
        raise MeasuredDataError(f"{path}: the trace is a {kind.lower()} ({kind!r}), not a "
                                "frequency response")
    y = np.asarray(y)
    if y.ndim != 1 or y.size != count:
        raise MeasuredDataError(f"{path}: header announces {count} points, the file holds "
                                f"{y.size} (truncated?)")
    if not np.iscomplexobj(y):
        raise MeasuredDataError(f"{path}: frequency response without phase (real data)")
    f = _frequency_axis(first, delta, count, resolution, str(path))
    _check_axis(f, str(path))
    if not np.all(np.isfinite(y)):
        raise MeasuredDataError(f"{path}: non-finite values in the trace")
    metadata = _metadata(path, "SDF", data_type=kind, x_resolution=resolution,
                         abscissa_first_x=first, abscissa_delta_x=delta,
                         y_unit=data_hdr.get("yunit", {}).get("label", ""),
                         application=header.get("file_hdr", {}).get("application", ""))
    return FrequencyResponse(f, y.astype(complex)[:, None, None], ("ch1",), ("ch2",), metadata)


def _read_dsa_header(path: Path) -> dict[str, str]:
    fields: dict[str, str] = {}
    for line in path.read_text(encoding="latin-1").splitlines():
        match = re.match(r"\s*([A-Za-z_][\w.]*)\s+(.*?)\s*$", line)
        if match and match.group(1) not in fields:
            fields[match.group(1)] = match.group(2).strip('"')
    return fields


_DSA_NAMES = {"AUTO_PWR_DATA": "an auto-power spectrum", "CROSS_PWR_DATA": "a cross-power "
              "spectrum", "TIME_DATA": "a time record", "LINEAR_SPECTRUM_DATA": "a linear "
              "spectrum", "PSD_DATA": "a power spectral density"}


def read_dsa_ascii(base: str | Path) -> FrequencyResponse:
    """A frequency response from a DSA ASCII set ``base.HDR``/``.X``/``.TXT``.

    ``base`` may be given with or without one of those suffixes.
    """
    base = Path(base)
    if base.suffix.upper() in (".HDR", ".X", ".TXT", ".Z"):
        base = base.with_suffix("")
    files = {s: base.with_name(base.name + s) for s in (".HDR", ".X", ".TXT")}
    for suffix, file in files.items():
        if not file.is_file():
            raise MeasuredDataError(f"{base}: DSA ASCII set lacks {file.name} ({suffix} file)")
    header = _read_dsa_header(files[".HDR"])
    kind = header.get("dataType", "")
    if kind not in _FRF_TYPES:
        name = _DSA_NAMES.get(kind, f"a {kind or 'untyped'} trace")
        raise MeasuredDataError(f"{files['.HDR']}: the trace is {name} (dataType {kind}), not "
                                "a frequency response")
    try:
        f = np.loadtxt(files[".X"], dtype=float, ndmin=1)
        y = np.loadtxt(files[".TXT"], dtype=float, ndmin=2)
    except (OSError, ValueError) as exc:
        raise MeasuredDataError(f"{base}: unreadable DSA ASCII data ({exc})") from None
    if y.ndim != 2 or y.shape[1] != 2:
        raise MeasuredDataError(f"{files['.TXT']}: a frequency response needs two columns "
                                "(real, imaginary)")
    if f.size != y.shape[0] or f.size == 0:
        raise MeasuredDataError(f"{base}: {f.size} abscissa values for {y.shape[0]} data rows")
    _check_axis(f, str(files[".X"]))
    if not np.all(np.isfinite(y)):
        raise MeasuredDataError(f"{files['.TXT']}: non-finite values in the trace")
    metadata = _metadata(base, "DSA ASCII", data_type=kind,
                         x_resolution=header.get("xResolution_type", ""))
    return FrequencyResponse(f, (y[:, 0] + 1j * y[:, 1])[:, None, None], ("ch1",), ("ch2",),
                             metadata)


def read_csv_frf(path: str | Path) -> FrequencyResponse:
    """A frequency response from CSV (see the module docstring for the columns)."""
    path = Path(path)
    try:
        lines = [(number, line) for number, line in
                 enumerate(path.read_text(encoding="utf-8").splitlines(), start=1)
                 if line.strip() and not line.lstrip().startswith("#")]
    except FileNotFoundError:
        raise MeasuredDataError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MeasuredDataError(f"{path}: cannot read ({exc})") from None
    if len(lines) < 2:
        raise MeasuredDataError(f"{path}: needs a header row and at least one data row")
    header_line, header_text = lines[0]
    header = [h.strip() for h in header_text.split(",")]
    if "frequency_hz" not in header:
        raise MeasuredDataError(f"{path} (line {header_line}): no 'frequency_hz' column; "
                                f"header has {', '.join(header)}")
    rows = []
    for number, line in lines[1:]:
        cells = line.split(",")
        if len(cells) != len(header):
            raise MeasuredDataError(f"{path} (line {number}): {len(cells)} values for "
                                    f"{len(header)} columns")
        try:
            values = [float(c) for c in cells]
        except ValueError:
            raise MeasuredDataError(f"{path} (line {number}): {line.strip()!r}: expected "
                                    "numbers") from None
        if not all(math.isfinite(v) for v in values):
            raise MeasuredDataError(f"{path} (line {number}): non-finite value")
        rows.append(values)
    table = np.array(rows)
    col = {name: table[:, i] for i, name in enumerate(header)}
    f = col["frequency_hz"]
    numbers = [number for number, _ in lines[1:]]
    i = first_bad_frequency(f)
    if i is not None:
        raise MeasuredDataError(
            f"{path} (line {numbers[i]}): frequency_hz = {f[i]:g} must be positive and "
            "exceed the previous row's" + (f" ({f[i - 1]:g})" if i else ""))
    meta = _metadata(path, "CSV")
    header_where = f"{path} (line {header_line})"
    if "re" in col and "im" in col:
        h = col["re"] + 1j * col["im"]
    elif "phase_deg" in col and ("magnitude_db" in col or "magnitude" in col):
        mag = 10 ** (col["magnitude_db"] / 20) if "magnitude_db" in col else col["magnitude"]
        h = mag * np.exp(1j * np.radians(col["phase_deg"]))
    else:
        pairs = [re.fullmatch(r"re\((\w+)->(\w+)\)", name) for name in header]
        pairs = [m.groups() for m in pairs if m]
        if not pairs:
            raise MeasuredDataError(
                f"{header_where}: expected columns re,im or magnitude_db,phase_deg or "
                f"magnitude,phase_deg (or mesg's re(IN->OUT)/im(IN->OUT) pairs); header has "
                f"{', '.join(header)}")
        inputs = tuple(dict.fromkeys(i for i, _ in pairs))
        outputs = tuple(dict.fromkeys(o for _, o in pairs))
        data = np.zeros((f.size, len(outputs), len(inputs)), dtype=complex)
        for i, o in pairs:
            imag = col.get(f"im({i}->{o})")
            if imag is None:
                raise MeasuredDataError(f"{header_where}: re({i}->{o}) without im({i}->{o})")
            data[:, outputs.index(o), inputs.index(i)] = col[f"re({i}->{o})"] + 1j * imag
        return FrequencyResponse(f, data, inputs, outputs, meta)
    return FrequencyResponse(f, h[:, None, None], ("ch1",), ("ch2",), meta)


def read_measured(path: str | Path) -> FrequencyResponse:
    """Read an FRF file by its kind: ``.csv``, a DSA ASCII set (``.HDR``/``.X``/``.TXT``
    or a base name with a ``.HDR`` beside it), else SDF binary."""
    path = Path(path)
    if path.suffix.lower() == ".csv":
        return read_csv_frf(path)
    if path.suffix.upper() in (".HDR", ".X", ".TXT", ".Z") or \
            path.with_name(path.name + ".HDR").is_file():
        return read_dsa_ascii(path)
    return read_sdf(path)
