"""Measured data: real analyzer files (SDF binary, DSA ASCII) and CSV, through
mesg.io.analyzer.

The real files are in /work/shared/data/analyzer (see its README): a swept-sine FRF
from an HP 35665A (SDF) and a power spectrum from an HP 35670A (DSA ASCII set).
``sdfascii`` is read directly as the independent reference.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
import sdfascii

from mesg.errors import MeasuredDataError
from mesg.io import frf_to_csv
from mesg.io.analyzer import read_csv_frf, read_dsa_ascii, read_measured, read_sdf
from mesg.response import FrequencyResponse

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "analyzer"
SDF_FILE = DATA / "HP35665A_swept_sine_frf.DAT"
ASCII_BASE = DATA / "ASCII3KH"
FIRST_HZ, RATIO, POINTS = 20.0, 1.0174193661806048, 401


def error_of(call, *args) -> BaseException:
    """The exception ``call(*args)`` raises, of any kind (SystemExit included)."""
    try:
        call(*args)
    except BaseException as exc:  # noqa: BLE001 - the point is to see SystemExit too
        return exc
    raise AssertionError(f"{call.__name__}{args} raised nothing")


def assert_measured_error(exc: BaseException, *fragments: str) -> None:
    assert isinstance(exc, MeasuredDataError), f"{type(exc).__name__}: {exc}"
    assert isinstance(exc, ValueError)
    message = str(exc)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_the_data_folder_is_found():
    assert SDF_FILE.is_file(), SDF_FILE
    assert ASCII_BASE.with_suffix(".HDR").is_file()


# --------------------------------------------------------------------------------------
# SDF binary: HP35665A_swept_sine_frf.DAT
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sdf():
    return read_sdf(SDF_FILE)


@pytest.fixture(scope="module")
def raw():
    header, y = sdfascii.read_sdf_file(str(SDF_FILE))
    return header, np.asarray(y)


def test_sdf_is_one_frequency_response_of_401_points(sdf):
    assert isinstance(sdf, FrequencyResponse)
    assert sdf.frequency_hz.shape == (POINTS,)
    assert sdf.data.shape == (POINTS, 1, 1)
    assert sdf.data.dtype == np.complex128
    assert (sdf.inputs, sdf.outputs) == (("ch1",), ("ch2",))


def test_sdf_axis_is_logarithmic_from_20hz(sdf):
    f = sdf.frequency_hz
    assert f[0] == FIRST_HZ
    np.testing.assert_allclose(f, FIRST_HZ * RATIO ** np.arange(POINTS), rtol=1e-13)
    np.testing.assert_allclose(f[1:] / f[:-1], RATIO, rtol=1e-12)
    assert f[-1] == pytest.approx(20_000.0, rel=1e-6)


@pytest.mark.parametrize("index", [0, 1, 57, 200, 399, 400])
def test_sdf_values_equal_sdfascii_by_index(sdf, raw, index):
    _, y = raw
    assert sdf.data[index, 0, 0] == complex(y[index])


def test_sdf_values_are_the_whole_trace(sdf, raw):
    _, y = raw
    np.testing.assert_array_equal(sdf.path("ch1", "ch2"), y.astype(complex))
    # A plausible swept-sine FRF, not zeros or a power spectrum.
    assert np.all(np.abs(y) > 0)
    assert np.ptp(np.angle(y)) > 1.0


def test_sdf_metadata_keeps_the_header_fields(sdf, raw):
    header, _ = raw
    data_hdr = header["data_hdr"][0]
    meta = sdf.metadata
    assert meta["format"] == "SDF"
    assert meta["data_type"] == data_hdr["data_type"] == "Frequency response"
    assert meta["x_resolution"] == data_hdr["x_resolution_type"] == "Logarithmic"
    assert meta["abscissa_first_x"] == data_hdr["abscissa_first_x"] == FIRST_HZ
    assert meta["abscissa_delta_x"] == data_hdr["abscissa_delta_x"] == RATIO
    assert meta["application"] == header["file_hdr"]["application"] == "HP 35665A"
    assert meta["y_unit"] == ""
    assert Path(meta["source"]).resolve() == SDF_FILE.resolve()


def test_read_measured_reads_sdf_by_default(sdf):
    frf = read_measured(SDF_FILE)
    np.testing.assert_array_equal(frf.frequency_hz, sdf.frequency_hz)
    np.testing.assert_array_equal(frf.data, sdf.data)


@pytest.fixture(scope="module")
def sdf_bytes():
    return SDF_FILE.read_bytes()


@pytest.mark.parametrize("keep", [1, 2, 40, 300, 1000, 1304, 1310, 3000, -1])
def test_truncated_sdf_is_a_measured_data_error(tmp_path, sdf_bytes, keep):
    path = tmp_path / "cut.DAT"
    path.write_bytes(sdf_bytes[:keep])
    exc = error_of(read_sdf, path)
    assert_measured_error(exc, str(path))
    if keep >= 1310 or keep < 0:   # header complete, data short
        assert "truncated" in str(exc)
    assert_measured_error(error_of(read_measured, path), str(path))


def test_truncated_sdf_at_every_length_never_exits(tmp_path, sdf_bytes):
    """Every cut (step 37 bytes) is a MeasuredDataError, never SystemExit or another
    exception from inside sdfascii."""
    path = tmp_path / "cut.DAT"
    for keep in range(0, len(sdf_bytes), 37):
        path.write_bytes(sdf_bytes[:keep])
        exc = error_of(read_sdf, path)
        assert isinstance(exc, MeasuredDataError), (keep, type(exc).__name__, exc)


def test_wrong_identifier_is_named(tmp_path, sdf_bytes):
    path = tmp_path / "other.DAT"
    path.write_bytes(b"PK" + sdf_bytes[2:])
    exc = error_of(read_sdf, path)
    assert_measured_error(exc, str(path), "not an SDF file", "b'PK'")


def test_empty_file_is_not_sdf(tmp_path):
    path = tmp_path / "empty.DAT"
    path.write_bytes(b"")
    assert_measured_error(error_of(read_sdf, path), str(path), "not an SDF file")
    assert_measured_error(error_of(read_measured, path), str(path))


def test_missing_file_is_named(tmp_path):
    path = tmp_path / "nothing.DAT"
    assert_measured_error(error_of(read_sdf, path), str(path), "no such")
    assert_measured_error(error_of(read_measured, path), str(path), "no such")


# --------------------------------------------------------------------------------------
# DSA ASCII: ASCII3KH is a power spectrum, not an FRF
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["ASCII3KH", "ASCII3KH.HDR", "ASCII3KH.TXT", "ASCII3KH.X",
                                  "ASCII3KH.Z"])
def test_power_spectrum_is_refused_as_an_frf(name):
    for reader in (read_measured, read_dsa_ascii):
        exc = error_of(reader, DATA / name)
        assert_measured_error(exc, "power spectrum", "not a frequency response",
                              "AUTO_PWR_DATA")


@pytest.fixture
def ascii_copy(tmp_path):
    for suffix in (".HDR", ".X", ".TXT", ".Z"):
        shutil.copy(ASCII_BASE.with_suffix(suffix), tmp_path / f"ASCII3KH{suffix}")
    return tmp_path / "ASCII3KH"


@pytest.mark.parametrize("missing", [".X", ".TXT", ".HDR"])
def test_dsa_set_with_a_missing_file_names_it(ascii_copy, missing):
    ascii_copy.with_suffix(missing).unlink()
    exc = error_of(read_dsa_ascii, ascii_copy)
    assert_measured_error(exc, f"ASCII3KH{missing}")
    assert_measured_error(error_of(read_measured, ascii_copy.with_suffix(".HDR")),
                          f"ASCII3KH{missing}")


def _dsa_frf(folder: Path, f: np.ndarray, columns: np.ndarray) -> Path:
    """A DSA ASCII set typed as a frequency response (the 35670A header, retyped)."""
    header = ASCII_BASE.with_suffix(".HDR").read_text(encoding="latin-1")
    (folder / "FRF.HDR").write_text(header.replace("AUTO_PWR_DATA", "FREQ_RESP_DATA"),
                                    encoding="latin-1")
    np.savetxt(folder / "FRF.X", f, fmt="%.17g")
    np.savetxt(folder / "FRF.TXT", columns, fmt="%.17g")
    return folder / "FRF"


def test_dsa_frequency_response_with_real_and_imaginary_columns_reads(tmp_path):
    f = np.array([10.0, 20.0, 40.0, 80.0])
    h = np.array([1 + 2j, 0.5 - 1j, -0.25 + 0.125j, 3e-3 - 4e-4j])
    base = _dsa_frf(tmp_path, f, np.column_stack([h.real, h.imag]))
    frf = read_dsa_ascii(base)
    np.testing.assert_array_equal(frf.frequency_hz, f)
    np.testing.assert_array_equal(frf.path("ch1", "ch2"), h)


def test_dsa_frequency_response_with_one_column_is_refused(tmp_path):
    base = _dsa_frf(tmp_path, np.array([10.0, 20.0, 40.0]), np.array([1.0, 2.0, 3.0]))
    assert_measured_error(error_of(read_dsa_ascii, base), "two columns")


def test_dsa_garbage_data_is_a_measured_data_error(tmp_path):
    base = _dsa_frf(tmp_path, np.array([10.0, 20.0]), np.array([1.0, 2.0]))
    (tmp_path / "FRF.TXT").write_text("1 2\nabc def\n")
    assert_measured_error(error_of(read_dsa_ascii, base), "FRF")


# --------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------

F_HZ = np.array([1.0, 3.5, 10.0, 120.0, 2500.0])
H_KNOWN = np.array([1 + 2j, -0.5 + 0.25j, 3e-3 - 4e-4j, -2 - 1e-6j, 1e-7 + 5e-8j])


def _csv(path: Path, header: list[str], columns: list[np.ndarray]) -> Path:
    rows = [",".join(repr(float(v)) for v in row) for row in zip(*columns, strict=True)]
    path.write_text(",".join(header) + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return path


CSV_VARIANTS = {
    "re-im": (["frequency_hz", "re", "im"], lambda h: [h.real, h.imag]),
    "db-deg": (["frequency_hz", "magnitude_db", "phase_deg"],
               lambda h: [20 * np.log10(np.abs(h)), np.degrees(np.angle(h))]),
    "mag-deg": (["frequency_hz", "magnitude", "phase_deg"],
                lambda h: [np.abs(h), np.degrees(np.angle(h))]),
    "reordered": (["re", "frequency_hz", "im"], None),
}


@pytest.mark.parametrize("variant", list(CSV_VARIANTS))
def test_csv_variants_round_trip(tmp_path, variant):
    header, make = CSV_VARIANTS[variant]
    if make is None:
        columns = [H_KNOWN.real, F_HZ, H_KNOWN.imag]
    else:
        columns = [F_HZ, *make(H_KNOWN)]
    path = _csv(tmp_path / "frf.csv", header, columns)
    for reader in (read_csv_frf, read_measured):
        frf = reader(path)
        np.testing.assert_array_equal(frf.frequency_hz, F_HZ)
        assert frf.data.shape == (F_HZ.size, 1, 1)
        np.testing.assert_allclose(frf.path("ch1", "ch2"), H_KNOWN, rtol=1e-12, atol=0)
        assert frf.metadata["format"] == "CSV"


def test_mesg_frf_export_reads_back_whole(tmp_path):
    inputs, outputs = ("rate_x", "excite_x"), ("pos_x", "pos_y", "drive_y")
    rng = np.random.default_rng(3)
    data = rng.normal(size=(F_HZ.size, 3, 2)) + 1j * rng.normal(size=(F_HZ.size, 3, 2))
    data *= 10.0 ** rng.uniform(-9, 3, size=data.shape)
    frf = FrequencyResponse(F_HZ, data, inputs, outputs)
    path = tmp_path / "export.csv"
    path.write_text(frf_to_csv(frf), encoding="utf-8")
    back = read_measured(path)
    assert (back.inputs, back.outputs) == (inputs, outputs)
    np.testing.assert_array_equal(back.frequency_hz, F_HZ)
    np.testing.assert_array_equal(back.data, data)


BAD_ROWS = [
    ("frequency_hz,re,im\n1,1,0\n2,x,0\n", 3, "expected numbers"),
    ("frequency_hz,re,im\n1,1,0\n2,1,0\n3,1\n", 4, "2 values for 3 columns"),
    ("frequency_hz,re,im\n1,1,0,7\n", 2, "4 values for 3 columns"),
    ("frequency_hz,re,im\n1,1,0\n2,inf,0\n", 3, "non-finite"),
]


@pytest.mark.parametrize(("text", "line", "fragment"), BAD_ROWS,
                         ids=["non-numeric", "short-row", "long-row", "non-finite"])
def test_bad_csv_rows_name_the_line(tmp_path, text, line, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    assert_measured_error(error_of(read_csv_frf, path), str(path), f"(line {line})",
                          fragment)


@pytest.mark.parametrize("text", ["frequency_hz,re,im\n1,1,0\n3,1,0\n2,1,0\n",
                                  "frequency_hz,re,im\n1,1,0\n1,1,0\n"],
                         ids=["decreasing", "repeated"])
def test_non_increasing_frequency_is_refused(tmp_path, text):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    assert_measured_error(error_of(read_csv_frf, path), str(path), "frequency_hz",
                          "increasing")


def test_non_increasing_frequency_names_the_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("frequency_hz,re,im\n1,1,0\n3,1,0\n2,1,0\n", encoding="utf-8")
    assert_measured_error(error_of(read_csv_frf, path), "(line 4)")


def test_line_numbers_count_comment_and_blank_lines(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("# exported 2024-06-11\nfrequency_hz,re,im\n1,1,0\n2,x,0\n",
                    encoding="utf-8")
    assert_measured_error(error_of(read_csv_frf, path), "(line 4)")


def test_comment_and_blank_lines_are_skipped(tmp_path):
    path = tmp_path / "ok.csv"
    path.write_text("# exported\nfrequency_hz,re,im\n\n1,1,0\n# note\n2,0,1\n",
                    encoding="utf-8")
    np.testing.assert_array_equal(read_csv_frf(path).path("ch1", "ch2"), [1, 1j])


@pytest.mark.parametrize(("text", "fragment"), [
    ("freq,re,im\n1,1,0\n", "no 'frequency_hz' column"),
    ("frequency_hz,re\n1,1\n", "expected columns re,im"),
    ("frequency_hz,re,im\n", "at least one data row"),
    ("", "at least one data row"),
    ("frequency_hz,re(a->b),im(a->b),re(a->c)\n1,1,0,2\n", "re(a->c) without im(a->c)"),
    ("frequency_hz,re,im\n-1,1,0\n1,1,0\n", "positive"),
])
def test_bad_csv_files_are_explained(tmp_path, text, fragment):
    path = tmp_path / "bad.csv"
    path.write_text(text, encoding="utf-8")
    assert_measured_error(error_of(read_csv_frf, path), str(path), fragment)


def test_missing_and_undecodable_csv(tmp_path):
    missing = tmp_path / "none.csv"
    assert_measured_error(error_of(read_measured, missing), str(missing), "no such CSV file")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    assert_measured_error(error_of(read_csv_frf, binary), str(binary), "cannot read")
