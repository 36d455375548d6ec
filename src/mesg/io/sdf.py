"""The HP/Agilent Standard Data Format (SDF, revisions 1 to 3), read from its records.

mesg reads SDF files itself rather than through ``sdfascii.read_sdf_file``, which (0.8.2)
calls ``sys.exit`` on a bad record, reads complex y data with the wrong count, ignores
``ydata_type`` (double data is read as float), invents a linear axis for "arbitrary"
x-resolution files, and, when the file header's application code is the HP 35670A's,
replaces every y value by ``sqrt(y) / sqrt(2)`` (a Vpk^2 -> Vrms conversion meant for
power spectra, which mangles a complex frequency response).

What is read, following the SDF chapter of the HP/Agilent analyzer manuals ("Standard
Data Format (SDF)", appendix B of e.g. the 3588A user's guide):

* every record starts with ``recordType`` (short) and ``recordSize`` (long), checked
  against the record expected at that offset and against the file's length;
* the file header gives the revision, the application, the record counts and offsets;
  the measurement header (right after it) gives ``startFreqIndex``/``stopFreqIndex``
  (revisions 2 and 3);
* the (single) data header gives the domain, the data type, ``num_of_points``,
  ``last_valid_index``, the x-resolution (0 linear ``x_k = firstX + k deltaX``,
  1 logarithmic ``x_k = firstX deltaX^k``, 2-4 arbitrary: the values are in the X-axis
  Data record), the x and y number formats (short, long, float, double; big-endian),
  ``xPerPoint``/``yPerPoint``, ``yIsComplex``, ``yIsPowerData``, ``yIsValid``;
* the y values are the first ``num_of_points`` of the Y-axis Data record (real and
  imaginary parts interleaved when complex), multiplied by the trace correction factor
  of the format: for each channel of the trace's vector header,
  ``(window correction / int2engrUnit) ** (channelPower / 48)`` (the window correction
  is 1 unless the channel's ``windowCorrMode`` names the narrow- or wide-band factor,
  and only applies to frequency- or order-domain data). For a frequency response
  (powers +48 and -48 of channels with the same window and units) it is 1.
  No power-spectrum scaling is ever applied.

A file holding several results (data headers, traces, scans) is refused: mesg reads one
trace. Every problem is a :class:`~mesg.errors.MeasuredDataError` naming the file.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from mesg.errors import MeasuredDataError

IDENTIFIER = b"B\x00"
FILE_HDR, MEAS_HDR, DATA_HDR, VECTOR_HDR, CHANNEL_HDR, SCAN_STRUCT, XDATA, YDATA = range(10, 18)

APPLICATIONS = {-1: "HP VISTA", -2: "HP SINE", -3: "HP 35660A", -4: "HP 3562A, HP 3563A",
                -5: "HP 3588A", -6: "HP 3589A", -99: "Unknown", 1: "HP 3566A, HP 3567A",
                2: "HP 35665A", 3: "HP 3560A", 4: "HP 89410A, HP 89440A", 7: "HP 35635R",
                8: "HP 35654A-S1A", 9: "HP 3569A", 10: "HP 35670A", 11: "HP 3587S"}
DOMAINS = {-99: "unknown", 0: "frequency", 1: "time", 2: "amplitude", 3: "RPM", 4: "order",
           5: "channel", 6: "octave"}
DATA_TYPES = {-99: "Unknown", 0: "Time", 1: "Linear spectrum", 2: "Auto-power spectrum",
              3: "Cross-power spectrum", 4: "Frequency response", 5: "Auto-correlation",
              6: "Cross-correlation", 7: "Impulse response", 8: "Ordinary coherence",
              9: "Partial coherence", 10: "Multiple coherence", 11: "Full octave",
              12: "Third octave", 13: "Convolution", 14: "Histogram",
              15: "Probability density function", 16: "Cumulative density function",
              44: "PSD data"}
FREQUENCY_RESPONSE = 4
X_RESOLUTIONS = {0: "Linear", 1: "Logarithmic", 2: "Arbitrary, one per file",
                 3: "Arbitrary, one per data type", 4: "Arbitrary, one per trace"}
NUMBER_TYPES = {1: (">i2", "short"), 2: (">i4", "long"), 3: (">f4", "float"),
                4: (">f8", "double")}
# Smallest record sizes of the fields read here, by revision (SDF table B-1).
_DATA_HDR_SIZE = {1: 114, 2: 134, 3: 148}
_CHANNEL_HDR_SIZE = {1: 146, 2: 192, 3: 212}
_RECORD = struct.Struct(">hl")


@dataclass(frozen=True)
class SdfTrace:
    """One trace of an SDF file: its x values (Hz for a frequency-domain trace), its y
    values (corrected as the format says) and the header fields mesg reports."""

    x: np.ndarray | None  # None: linear or logarithmic, rebuilt from first and delta
    y: np.ndarray
    data_type: str
    x_resolution: str
    abscissa_first_x: float
    abscissa_delta_x: float
    application: str
    y_unit: str
    revision: int
    fields: dict = field(default_factory=dict)


class _File:
    """The bytes of an SDF file and checked access to its records."""

    def __init__(self, data: bytes, name: str):
        self.data, self.name = data, name

    def fail(self, text: str) -> MeasuredDataError:
        return MeasuredDataError(f"{self.name}: {text}")

    def record(self, offset: int, kind: int, what: str, minimum: int) -> bytes:
        """The record of type ``kind`` at ``offset`` (its recordType and recordSize
        included), at least ``minimum`` bytes long and whole inside the file."""
        end = len(self.data)
        if offset < 0 or offset + _RECORD.size > end:
            raise self.fail(f"not a readable SDF file: the {what} record at byte {offset} "
                            f"lies outside the file of {end} bytes (truncated?)")
        record_type, size = _RECORD.unpack_from(self.data, offset)
        if record_type != kind:
            raise self.fail(f"not a readable SDF file: expected the {what} record (type "
                            f"{kind}) at byte {offset}, found record type {record_type}")
        if size < minimum:
            raise self.fail(f"not a readable SDF file: the {what} record at byte {offset} "
                            f"is {size} bytes, shorter than its {minimum}")
        if offset + size > end:
            raise self.fail(f"truncated SDF file: the {what} record at byte {offset} "
                            f"announces {size} bytes, the file ends {end - offset} bytes "
                            "after its start")
        return self.data[offset:offset + size]

    def numbers(self, offset: int, code: int, count: int, what: str,
                limit: int) -> np.ndarray:
        """``count`` big-endian numbers of SDF type ``code`` from ``offset``, inside the
        record ending at ``limit``."""
        dtype = np.dtype(NUMBER_TYPES[code][0])
        available = max(min(limit, len(self.data)) - offset, 0) // dtype.itemsize
        if available < count:
            raise self.fail(f"truncated SDF file: header announces {count} {what} values, "
                            f"the file holds {available}")
        raw = np.frombuffer(self.data, dtype=dtype, count=count, offset=offset)
        with np.errstate(invalid="ignore"):  # a signalling NaN: refused as non-finite later
            return raw.astype(float)


def _code(value: int, table: dict[int, str], what: str, sdf: _File) -> str:
    if value not in table:
        raise sdf.fail(f"not a readable SDF file: {what} code {value} is not one of "
                       f"{', '.join(map(str, sorted(table)))}")
    return table[value]


def _label(raw: bytes) -> str:
    return raw.split(b"\x00")[0].decode("latin-1").strip()


def read_sdf_trace(data: bytes, name: str) -> SdfTrace:
    """The one trace of the SDF file whose bytes are ``data`` (``name`` for messages).

    Raises
    ------
    MeasuredDataError
        Not an SDF file, a record out of place or cut short, a field outside the format's
        range, several traces, no points.
    """
    sdf = _File(data, name)
    if data[:2] != IDENTIFIER:
        raise sdf.fail(f"not an SDF file (starts with {data[:2]!r}, SDF files start with "
                       f"{IDENTIFIER!r})")
    file_hdr = sdf.record(2, FILE_HDR, "file header", 64)
    revision, application_code = struct.unpack_from(">2h", file_hdr, 6)
    if revision not in (1, 2, 3):
        raise sdf.fail(f"not a readable SDF file: SDF revision {revision}; the format has "
                       "revisions 1 to 3")
    application = APPLICATIONS.get(application_code, f"application code {application_code}")
    (n_data, n_vector, n_channel, _n_unique, n_scan, n_x) = struct.unpack_from(">6h",
                                                                               file_hdr, 24)
    (off_data, off_vector, off_channel, _off_unique, off_scan, off_x,
     off_y) = struct.unpack_from(">7l", file_hdr, 36)
    meas_hdr = sdf.record(2 + len(file_hdr), MEAS_HDR, "measurement header",
                          28 if revision >= 2 else 6)

    if n_data < 1:
        raise sdf.fail("the SDF file holds no data header (no trace)")
    if n_data > 1:
        raise sdf.fail(f"the SDF file holds {n_data} data headers (several results); mesg "
                       "reads files of one trace")
    hdr = sdf.record(off_data, DATA_HDR, "data header", _DATA_HDR_SIZE[revision])
    domain_code, type_code = struct.unpack_from(">2h", hdr, 26)
    data_type = DATA_TYPES.get(type_code, f"data type {type_code}")
    if revision == 3:
        count, last_valid = struct.unpack_from(">2l", hdr, 134)
    else:
        count, last_valid = struct.unpack_from(">2h", hdr, 30)
    first, delta = struct.unpack_from(">2f" if revision == 1 else ">2d", hdr,
                                      34 if revision == 1 else 114)
    (x_res_code, x_type, x_per_point, y_type, y_per_point, y_complex, _y_normalized,
     y_power, y_valid) = struct.unpack_from(">9h", hdr, 42)
    first_vector, = struct.unpack_from(">l", hdr, 60)
    rows, cols = struct.unpack_from(">2h", hdr, 64)
    y_unit = _label(hdr[92:102])
    fields = {"domain": DOMAINS.get(domain_code, str(domain_code)), "num_points": count,
              "last_valid_index": last_valid, "y_data_type": NUMBER_TYPES.get(y_type,
                                                                           ("", str(y_type)))[1]}

    if type_code != FREQUENCY_RESPONSE:
        return SdfTrace(np.empty(0), np.empty(0), data_type, "", first, delta, application,
                        y_unit, revision, fields)  # the caller says what it is
    if rows * cols != 1:
        raise sdf.fail(f"the data header holds {rows} x {cols} traces; mesg reads files "
                       "of one trace")
    if domain_code != 0:
        raise sdf.fail(f"the frequency response is in the {fields['domain']} domain "
                       f"(domain code {domain_code}); expected the frequency domain (0)")
    if count <= 0:
        raise sdf.fail(f"empty trace: the data header announces num_of_points = {count}; "
                       "a frequency response needs at least one point")
    if not 0 <= last_valid < count:
        raise sdf.fail(f"last_valid_index = {last_valid} lies outside the trace's "
                       f"{count} points (0 to {count - 1})")
    y_name = _code(y_type, {k: v[1] for k, v in NUMBER_TYPES.items()}, "ydata_type", sdf)
    if y_type in (1, 2):
        raise sdf.fail(f"y data stored as {y_name} integers, which need the channel's volt "
                       "scaling; a frequency response is stored as float or double")
    if y_per_point != 1:
        raise sdf.fail(f"yPerPoint = {y_per_point}; mesg reads one y value per point")
    if not y_complex:
        raise sdf.fail("frequency response without phase (real data, yIsComplex = 0)")
    if y_power:
        raise sdf.fail("the frequency response is marked as power data (yIsPowerData = 1); "
                       "a frequency response is a ratio of linear spectra")
    if not y_valid:
        raise sdf.fail("the analyzer marked the y data not valid (yIsValid = 0)")
    x_resolution = _code(x_res_code, X_RESOLUTIONS, "xResolution_type", sdf)
    if n_scan > 0:
        scan = sdf.record(off_scan, SCAN_STRUCT, "scan structure", 8)
        scans, = struct.unpack_from(">h", scan, 6)
        if scans > 1:
            raise sdf.fail(f"the SDF file holds {scans} scans; mesg reads files of one "
                           "trace")

    factor = _trace_correction(sdf, revision, n_vector, off_vector, first_vector,
                               n_channel, off_channel, domain_code)
    if off_y < 0:
        raise sdf.fail("the SDF file holds no Y-axis Data record")
    y_rec = sdf.record(off_y, YDATA, "Y-axis data", _RECORD.size)
    values = sdf.numbers(off_y + _RECORD.size, y_type, 2 * count, "y",
                         off_y + len(y_rec)).reshape(count, 2)
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite values are refused next
        y = (values[:, 0] + 1j * values[:, 1]) * factor

    if x_res_code >= 2:
        if n_x < 1 or off_x < 0:
            raise sdf.fail(f"xResolution_type {x_resolution!r} but the file holds no X-axis "
                           "Data record")
        _code(x_type, {k: v[1] for k, v in NUMBER_TYPES.items()}, "xdata_type", sdf)
        if x_per_point != 1:
            raise sdf.fail(f"xPerPoint = {x_per_point}; mesg reads one x value per point")
        x_rec = sdf.record(off_x, XDATA, "X-axis data", _RECORD.size)
        x = sdf.numbers(off_x + _RECORD.size, x_type, count, "x", off_x + len(x_rec))
    else:
        x = None  # computed by the caller's axis rule (it checks first and delta)

    start, stop = 0, last_valid
    if revision >= 2:
        start, stop_freq = struct.unpack_from(">2h", meas_hdr, 24)
        if not 0 <= start <= min(stop_freq, last_valid):
            raise sdf.fail(f"startFreqIndex {start} and stopFreqIndex {stop_freq} do not "
                           f"select points of the trace (0 to {last_valid})")
        stop = min(stop_freq, last_valid)
    fields.update(start_index=start, stop_index=stop, trace_correction=factor)
    keep = slice(start, stop + 1)
    return SdfTrace(None if x is None else x[keep], y[keep], data_type, x_resolution, first,
                    delta, application, y_unit, revision, fields)


def _trace_correction(sdf: _File, revision: int, n_vector: int, off_vector: int,
                      first_vector: int, n_channel: int, off_channel: int,
                      domain_code: int) -> float:
    """The trace correction factor of the SDF rules ("Correcting Y-axis Data")."""
    if not 0 <= first_vector < n_vector:
        raise sdf.fail(f"first_VECTOR_recordNum {first_vector} names no vector header (the "
                       f"file has {n_vector})")
    size = len(sdf.record(off_vector, VECTOR_HDR, "vector header", 18))
    vector = sdf.record(off_vector + first_vector * size, VECTOR_HDR, "vector header", 18)
    channels = struct.unpack_from(">2h", vector, 10)
    powers = struct.unpack_from(">2h", vector, 14)
    factor = 1.0
    for channel, power in zip(channels, powers, strict=True):
        if channel == -1:
            continue
        if not 0 <= channel < n_channel:
            raise sdf.fail(f"the vector header names channel record {channel}; the file has "
                           f"{n_channel}")
        minimum = _CHANNEL_HDR_SIZE[revision]
        size = len(sdf.record(off_channel, CHANNEL_HDR, "channel header", minimum))
        record = sdf.record(off_channel + channel * size, CHANNEL_HDR, "channel header",
                            minimum)
        _window_type, mode, _bw, _tc, _trunc, wide, narrow = struct.unpack_from(
            ">2h5f", record, 64)
        eu, = struct.unpack_from(">f", record, 138)
        window = {1: narrow, 2: wide}.get(mode, 1.0) if domain_code in (0, 4) else 1.0
        if not (math.isfinite(eu) and eu != 0 and math.isfinite(window) and window > 0):
            raise sdf.fail(f"channel record {channel}: correction factors int2engrUnit = "
                           f"{eu!r}, window = {window!r}; expected finite, non-zero values")
        ratio, exponent = window / eu, power / 48
        if ratio < 0 and not exponent.is_integer():
            raise sdf.fail(f"channel record {channel}: int2engrUnit = {eu!r} is negative "
                           f"and channelPower = {power} is not a multiple of 48")
        try:
            factor *= ratio ** exponent
        except OverflowError:
            factor = math.inf
    if not (math.isfinite(factor) and factor != 0):
        raise sdf.fail(f"the trace correction factor is {factor!r}")
    return factor
