"""Every input file is read safely, and bad content is a clean error (issue 9).

Each case goes through the library (the exception class and its one-line message) and
through the command line in-process (exit status 1, one line on stderr naming the file,
nothing on stdout, no output file created). Inputs: parameter files (TOML), rate
profiles (CSV), analyzer files (SDF binary, DSA ASCII, CSV FRFs). The SDF cases are
mutated copies of the real HP 35665A file in ../shared/data/analyzer.
"""

from __future__ import annotations

import os
import shutil
import socket
import struct
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest
import sdfascii
from support.cli import assert_one_line, run

from mesg.digital.inputs import read_profile_csv
from mesg.errors import MeasuredDataError, ParameterFileError
from mesg.files import CSV_LIMIT, TOML_LIMIT, read_input_bytes
from mesg.io.analyzer import read_csv_frf, read_dsa_ascii, read_measured, read_sdf
from mesg.params import load_params
from mesg.params.loading import MAX_TOML_DEPTH

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "analyzer"
SDF_FILE = DATA / "HP35665A_swept_sine_frf.DAT"
ASCII_BASE = DATA / "ASCII3KH"
BOM = b"\xef\xbb\xbf"

# Byte offsets in HP35665A_swept_sine_frf.DAT (SDF revision 2; see mesg.io.sdf).
APPLICATION = 2 + 8                 # file header: application code (short)
NUM_XDATA = 2 + 24 + 10             # file header: num_of_XDATA_record (short)
OFFSET_XDATA = 2 + 36 + 20          # file header: offset_of_XDATA_record (long)
DATA_HDR = 206
DATA_TYPE = DATA_HDR + 28           # data header: dataType (short)
NUM_POINTS = DATA_HDR + 30          # data header: num_of_points (short)
X_RESOLUTION = DATA_HDR + 42        # data header: xResolution_type, xdata_type, xPerPoint
Y_IS_POWER = DATA_HDR + 56
CHANNEL_2_EU = 358 + 192 + 138      # channel header 1 (the response channel): int2engrUnit


def _put(data: bytes, offset: int, fmt: str, *values) -> bytes:
    buffer = bytearray(data)
    struct.pack_into(fmt, buffer, offset, *values)
    return bytes(buffer)


@pytest.fixture(scope="module")
def sdf_bytes() -> bytes:
    return SDF_FILE.read_bytes()


def _error(call, *args, kind=Exception):
    """The exception ``call(*args)`` raises (it must raise ``kind``)."""
    with pytest.raises(kind) as info:
        call(*args)
    message = str(info.value)
    assert "\n" not in message, message
    return message


def _cli_fails(capsys, tmp_path, *args, fragments=(), out_file=None):
    """``mesg ARGS`` exits 1 with one line naming ``fragments``, nothing on stdout and
    ``out_file`` not created."""
    code, out, err = run(capsys, *args)
    assert code == 1, (code, err)
    assert out == ""
    assert_one_line(err, "mesg: error:", *fragments)
    if out_file is not None:
        assert not Path(out_file).exists()
    return err


def _params_cli(capsys, tmp_path, path, *fragments):
    out_file = tmp_path / "frf.csv"
    return _cli_fails(capsys, tmp_path, "frf", "--freq-hz", "1", "--params", path,
                      "--out", out_file, fragments=fragments, out_file=out_file)


def _profile_cli(capsys, tmp_path, path, *fragments):
    out_file = tmp_path / "run.csv"
    return _cli_fails(capsys, tmp_path, "simulate", "--input", "rate_x", "--waveform", "csv",
                      "--profile", path, "--duration-s", "0.1", "--out", out_file,
                      fragments=fragments, out_file=out_file)


def _import_cli(capsys, tmp_path, path, *fragments):
    out_file = tmp_path / "imported.csv"
    return _cli_fails(capsys, tmp_path, "import", path, "--out", out_file,
                      fragments=fragments, out_file=out_file)


# --------------------------------------------------------------------------------------
# Non-regular files: devices, FIFOs, sockets, folders; an empty name
# --------------------------------------------------------------------------------------

READERS = [
    pytest.param(load_params, ParameterFileError, "parameter file", id="params"),
    pytest.param(lambda p: read_profile_csv(p, "rate_x"), ParameterFileError, "profile file",
                 id="profile"),
    pytest.param(read_measured, MeasuredDataError, "analyzer file", id="analyzer"),
    pytest.param(read_sdf, MeasuredDataError, "analyzer file", id="sdf"),
    pytest.param(read_csv_frf, MeasuredDataError, "CSV file", id="csv-frf"),
]


@pytest.mark.parametrize(("reader", "kind", "noun"), READERS)
def test_dev_zero_is_refused_at_once(reader, kind, noun):
    message = _error(reader, "/dev/zero", kind=kind)
    assert message == f"/dev/zero: cannot read {noun}: it is a character device, not a " \
                      "regular file"


@pytest.mark.parametrize(("reader", "kind", "noun"), READERS)
def test_directory_is_refused(tmp_path, reader, kind, noun):
    message = _error(reader, tmp_path, kind=kind)
    assert message == f"{tmp_path}: cannot read {noun}: it is a directory, not a regular file"


@pytest.mark.parametrize(("reader", "kind", "noun"), READERS)
def test_socket_is_refused(tmp_path, reader, kind, noun):
    path = tmp_path / "s.sock"
    with socket.socket(socket.AF_UNIX) as server:
        server.bind(str(path))
        assert _error(reader, path, kind=kind).endswith("it is a socket, not a regular file")


def _returns_promptly(call, fifo: Path, seconds: float = 10.0):
    """Run ``call()`` in a thread; it must finish within ``seconds``. A reader blocked in
    open() is released by opening the FIFO's write end, so the test never hangs."""
    result: dict = {}

    def target():
        try:
            result["value"] = call()
        except BaseException as exc:  # noqa: BLE001 - reported below
            result["error"] = exc

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(seconds)
    if thread.is_alive():
        fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
        os.close(fd)
        thread.join(seconds)
        pytest.fail(f"reading the FIFO {fifo} blocked for {seconds} s")
    return result


@pytest.mark.parametrize(("reader", "kind", "noun"), READERS)
def test_fifo_without_writer_returns_promptly(tmp_path, reader, kind, noun):
    fifo = tmp_path / ("pipe.csv" if noun == "CSV file" else "pipe")
    os.mkfifo(fifo)
    result = _returns_promptly(lambda: reader(fifo), fifo)
    assert isinstance(result.get("error"), kind), result
    assert str(result["error"]) == (f"{fifo}: cannot read {noun}: it is a FIFO (named "
                                    "pipe), not a regular file")


def test_fifo_through_the_cli_returns_promptly(tmp_path, capsys):
    fifo = tmp_path / "params.toml"
    os.mkfifo(fifo)
    out_file = tmp_path / "frf.csv"
    result = _returns_promptly(lambda: run(capsys, "frf", "--freq-hz", "1", "--params", fifo,
                                           "--out", out_file), fifo)
    code, out, err = result["value"]
    assert (code, out) == (1, "")
    assert_one_line(err, str(fifo), "FIFO", "not a regular file")
    assert not out_file.exists()


@pytest.mark.parametrize("cli", [_params_cli, _profile_cli, _import_cli],
                         ids=["params", "profile", "import"])
def test_devices_and_fifos_through_the_cli(tmp_path, capsys, cli):
    cli(capsys, tmp_path, "/dev/zero", "/dev/zero", "character device")
    cli(capsys, tmp_path, tmp_path, str(tmp_path), "directory")
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    result = _returns_promptly(lambda: cli(capsys, tmp_path, fifo, str(fifo), "FIFO"), fifo)
    assert "error" not in result, result


@pytest.mark.parametrize(("reader", "kind", "noun"), READERS)
def test_empty_name_is_refused(reader, kind, noun):
    assert _error(reader, "", kind=kind).startswith("'': empty file name")


def test_import_of_an_empty_name_is_a_clean_error(tmp_path, capsys):
    """Was: exit 70, "internal error: ValueError: PosixPath('.') has an empty name"."""
    _import_cli(capsys, tmp_path, "", "'': empty file name")


def test_a_symlink_to_a_regular_file_is_read(tmp_path):
    link = tmp_path / "link.DAT"
    link.symlink_to(SDF_FILE)
    np.testing.assert_array_equal(read_sdf(link).data, read_sdf(SDF_FILE).data)


def test_a_symlink_to_a_device_is_refused(tmp_path):
    link = tmp_path / "zero.toml"
    link.symlink_to("/dev/zero")
    assert "character device" in _error(load_params, link, kind=ParameterFileError)


def test_a_long_name_is_a_clean_error(tmp_path, capsys):
    name = "a" * 5000
    _import_cli(capsys, tmp_path, name, "cannot read analyzer file", "File name too long")


# --------------------------------------------------------------------------------------
# Size limits
# --------------------------------------------------------------------------------------

def test_parameter_file_over_the_limit_is_refused(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_bytes(b"# padding\n" * (TOML_LIMIT // 10 + 1))
    message = _error(load_params, path, kind=ParameterFileError)
    assert message.startswith(f"{path}: cannot read parameter file: ")
    assert "exceeds the limit of 1 MiB for parameter files" in message
    _params_cli(capsys, tmp_path, path, str(path), "exceeds the limit of 1 MiB")


def test_parameter_file_at_the_limit_is_read(tmp_path):
    path = tmp_path / "full.toml"
    text = b"[rotor]\nJz = 1.43e-12\n"
    path.write_bytes(text + b"#" * (TOML_LIMIT - len(text) - 1) + b"\n")
    assert load_params(path).rotor.Jz == 1.43e-12


@pytest.mark.parametrize("reader", [read_csv_frf, lambda p: read_profile_csv(p, "rate_x")],
                         ids=["csv-frf", "profile"])
def test_csv_over_the_limit_is_refused(tmp_path, reader):
    path = tmp_path / "big.csv"
    with path.open("wb") as stream:  # sparse: no 64 MiB written
        stream.truncate(CSV_LIMIT + 1)
    assert "exceeds the limit of 64 MiB" in _error(reader, path)


def test_sdf_over_the_limit_is_refused(tmp_path, capsys):
    path = tmp_path / "big.DAT"
    with path.open("wb") as stream:
        stream.write(b"B\x00")
        stream.truncate(64 * 2**20 + 1)
    assert "exceeds the limit of 64 MiB for analyzer files" in _error(read_sdf, path)
    _import_cli(capsys, tmp_path, path, str(path), "exceeds the limit of 64 MiB")


def test_the_limit_is_the_helpers_argument(tmp_path):
    path = tmp_path / "grows.toml"
    path.write_bytes(b"#" * 100)
    with pytest.raises(ParameterFileError, match="exceeds the limit of 50 bytes"):
        read_input_bytes(path, noun="parameter file", max_bytes=50, error=ParameterFileError)


# --------------------------------------------------------------------------------------
# TOML nesting
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["[" * 5000 + "]" * 5000,
                                   "{a = " * 600 + "1" + "}" * 600,
                                   "[" * (MAX_TOML_DEPTH + 1) + "]" * (MAX_TOML_DEPTH + 1)],
                         ids=["array-5000", "inline-table-600", "array-just-over"])
def test_deep_nesting_is_refused_with_the_limit(tmp_path, capsys, value):
    """Was: RecursionError (exit 70) for the 5,000-deep array."""
    path = tmp_path / "deep.toml"
    path.write_text(f"[rotor]\n\nJz = {value}\n", encoding="utf-8")
    message = _error(load_params, path, kind=ParameterFileError)
    assert message == (f"{path} (line 3): nested deeper than {MAX_TOML_DEPTH} levels of "
                       f"arrays and tables; at most {MAX_TOML_DEPTH} are allowed")
    _params_cli(capsys, tmp_path, path, f"{path} (line 3)", f"{MAX_TOML_DEPTH} levels")


def test_deep_dotted_keys_are_refused(tmp_path, capsys):
    path = tmp_path / "dotted.toml"
    path.write_text("[rotor]\nJz." + ".".join(["a"] * 5000) + " = 1\n", encoding="utf-8")
    assert f"nested deeper than {MAX_TOML_DEPTH}" in _error(load_params, path,
                                                            kind=ParameterFileError)
    _params_cli(capsys, tmp_path, path, str(path), f"{MAX_TOML_DEPTH} levels")


def test_nesting_at_the_limit_reaches_the_value_rules(tmp_path):
    """Depth within the limit is TOML's to parse: the value rules then refuse it."""
    depth = MAX_TOML_DEPTH - 1  # the [rotor] table is one level
    path = tmp_path / "ok.toml"
    path.write_text("[rotor]\nJz = " + "[" * depth + "]" * depth + "\n", encoding="utf-8")
    message = _error(load_params, path)
    assert "nested deeper" not in message and "[rotor] Jz" in message


def test_brackets_in_strings_and_comments_do_not_count(tmp_path):
    deep = "[" * 100
    path = tmp_path / "strings.toml"
    path.write_text(f'# {deep}\n[rotor]  # {deep}\nJz = 1.43e-12 # "{deep}\n',
                    encoding="utf-8")
    assert load_params(path).rotor.Jz == 1.43e-12


# --------------------------------------------------------------------------------------
# UTF-8 byte-order marks
# --------------------------------------------------------------------------------------

def test_toml_with_a_bom_is_read(tmp_path, capsys):
    """Was: "TOML syntax error: Invalid statement (at line 1, column 1)"."""
    path = tmp_path / "bom.toml"
    path.write_bytes(BOM + b"[rotor]\nJz = 1.2e-12\n")
    assert load_params(path).rotor.Jz == 1.2e-12
    code, out, err = run(capsys, "params", "--params", path)
    assert code == 0, err


def test_toml_with_a_bom_keeps_its_line_numbers(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(BOM + b"[rotor]\nJz = -1\n")
    assert f"{path} (line 2): [rotor] Jz" in _error(load_params, path)


def test_csv_frf_with_a_bom_is_read(tmp_path, capsys):
    """Was: "no 'frequency_hz' column" (the header's first name held the BOM)."""
    path = tmp_path / "bom.csv"
    path.write_bytes(BOM + b"frequency_hz,re,im\n1,1,0\n2,0,1\n")
    np.testing.assert_array_equal(read_csv_frf(path).path("ch1", "ch2"), [1, 1j])
    code, out, err = run(capsys, "import", path)
    assert code == 0, err
    assert out.startswith("frequency_hz,re(ch1->ch2),im(ch1->ch2)\n")


def test_profile_with_a_bom_is_read(tmp_path):
    """Was: "no column 'time_s'"."""
    path = tmp_path / "bom.csv"
    path.write_bytes(BOM + b"time_s,rate_x\n0,0\n1,0.5\n")
    profile = read_profile_csv(path, "rate_x")
    np.testing.assert_array_equal(profile.time_s, [0, 1])


def test_undecodable_bytes_are_named_with_their_line(tmp_path):
    path = tmp_path / "latin.toml"
    path.write_bytes(b"[rotor]\n# caf\xe9\n")
    assert _error(load_params, path, kind=ParameterFileError) == (
        f"{path} (line 2): cannot read parameter file: byte 0xe9 at offset 13 is not utf-8 "
        "text")


# --------------------------------------------------------------------------------------
# CSV: repeated columns and non-finite values
# --------------------------------------------------------------------------------------

def test_repeated_csv_column_is_refused_in_an_frf(tmp_path, capsys):
    """Was: the second ``re`` column silently won."""
    path = tmp_path / "dup.csv"
    path.write_text("frequency_hz,re,im,re\n1,1,0,5\n", encoding="utf-8")
    assert _error(read_csv_frf, path, kind=MeasuredDataError) == (
        f"{path} (line 1): column 're' appears twice (columns 2 and 4); each name may "
        "appear once")
    _import_cli(capsys, tmp_path, path, f"{path} (line 1)", "'re'", "columns 2 and 4")


def test_repeated_mesg_path_column_is_refused(tmp_path):
    path = tmp_path / "dup.csv"
    path.write_text("# note\nfrequency_hz,re(a->b),im(a->b),im(a->b)\n1,1,0,2\n",
                    encoding="utf-8")
    assert "(line 2): column 'im(a->b)' appears twice (columns 3 and 4)" in _error(
        read_csv_frf, path)


def test_repeated_csv_column_is_refused_in_a_profile(tmp_path, capsys):
    path = tmp_path / "dup.csv"
    path.write_text("time_s,rate_x,rate_x\n0,0,1\n1,0,1\n", encoding="utf-8")
    assert "column 'rate_x' appears twice (columns 2 and 3)" in _error(
        read_profile_csv, path, "rate_x", kind=ParameterFileError)
    _profile_cli(capsys, tmp_path, path, str(path), "'rate_x'", "columns 2 and 3")


def test_magnitude_db_that_overflows_is_refused(tmp_path, capsys):
    """Was: the row imported as inf, nan; ``compare`` printed "max nan dB", exit 0."""
    path = tmp_path / "db.csv"
    path.write_text("frequency_hz,magnitude_db,phase_deg\n10,0,0\n20,1e5,0\n",
                    encoding="utf-8")
    message = _error(read_csv_frf, path, kind=MeasuredDataError)
    assert message.startswith(f"{path} (line 3): magnitude_db = 100000: |H| = "
                              "10^(magnitude_db / 20) overflows; at most 6165.09 dB")
    _import_cli(capsys, tmp_path, path, f"{path} (line 3)", "magnitude_db")
    code, out, err = run(capsys, "compare", path, "--loop", "inner", "--path",
                         "excite_x:pos_x")
    assert (code, out) == (1, "")
    assert_one_line(err, f"{path} (line 3)", "magnitude_db = 100000")


def test_non_finite_cells_name_line_and_column(tmp_path, capsys):
    path = tmp_path / "nan.csv"
    path.write_text("frequency_hz,re,im\n1,1,0\n2,0,nan\n", encoding="utf-8")
    assert _error(read_csv_frf, path) == (f"{path} (line 3): im = nan: non-finite value; "
                                          "expected a finite number")
    profile = tmp_path / "profile.csv"
    profile.write_text("time_s,rate_x\n0,0\n0.5,inf\n", encoding="utf-8")
    assert _error(read_profile_csv, profile, "rate_x") == (
        f"{profile} (line 3): rate_x = inf: non-finite value; expected a finite number")
    _profile_cli(capsys, tmp_path, profile, f"{profile} (line 3)", "rate_x = inf")


def test_negative_magnitude_is_refused(tmp_path):
    path = tmp_path / "mag.csv"
    path.write_text("frequency_hz,magnitude,phase_deg\n1,1,0\n2,-1,0\n", encoding="utf-8")
    assert "(line 3): magnitude = -1: expected a value >= 0" in _error(read_csv_frf, path)


# --------------------------------------------------------------------------------------
# SDF: raw y data, the format's rules, arbitrary axes, empty traces
# --------------------------------------------------------------------------------------

def _sdf(tmp_path: Path, data: bytes, name: str = "mutated.DAT") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def test_the_35670a_application_code_does_not_rescale_the_frf(tmp_path, sdf_bytes, capsys):
    """Was: sdfascii's sqrt(y)/sqrt(2) (a Vpk^2 -> Vrms conversion for power spectra)
    replaced the complex FRF, and the import accepted it."""
    path = _sdf(tmp_path, _put(sdf_bytes, APPLICATION, ">h", 10))
    _, mangled = sdfascii.read_sdf_file(str(path))
    _, raw = sdfascii.read_sdf_file(str(SDF_FILE))
    np.testing.assert_allclose(mangled, np.sqrt(raw) / np.sqrt(2), rtol=1e-6)  # the bug
    frf = read_sdf(path)
    assert frf.metadata["application"] == "HP 35670A"
    np.testing.assert_array_equal(frf.data, read_sdf(SDF_FILE).data)
    np.testing.assert_array_equal(frf.path("ch1", "ch2"), np.asarray(raw, dtype=complex))
    code, out, err = run(capsys, "import", path)
    assert code == 0, err
    table = np.loadtxt(out.splitlines()[1:], delimiter=",")
    np.testing.assert_array_equal(table[:, 1] + 1j * table[:, 2], raw.astype(complex))


def test_the_trace_correction_follows_the_sdf_rule(tmp_path, sdf_bytes):
    """int2engrUnit of the response channel (power +48) divides the data."""
    path = _sdf(tmp_path, _put(sdf_bytes, CHANNEL_2_EU, ">f", 4.0))
    np.testing.assert_allclose(read_sdf(path).data, read_sdf(SDF_FILE).data / 4.0,
                               rtol=1e-15)
    assert read_sdf(path).metadata["trace_correction"] == 0.25


def test_zero_points_is_an_empty_trace(tmp_path, sdf_bytes, capsys):
    """Was: an empty FRF (exit 0, or exit 70 with --out)."""
    path = _sdf(tmp_path, _put(sdf_bytes, NUM_POINTS, ">h", 0))
    assert _error(read_sdf, path, kind=MeasuredDataError) == (
        f"{path}: empty trace: the data header announces num_of_points = 0; a frequency "
        "response needs at least one point")
    _import_cli(capsys, tmp_path, path, str(path), "empty trace")
    code, out, err = run(capsys, "import", path)
    assert (code, out) == (1, "")


def test_arbitrary_axis_without_x_data_is_refused(tmp_path, sdf_bytes, capsys):
    """Was: a made-up linear axis from abscissa_firstX/deltaX."""
    path = _sdf(tmp_path, _put(sdf_bytes, X_RESOLUTION, ">3h", 2, 4, 1))
    assert _error(read_sdf, path, kind=MeasuredDataError) == (
        f"{path}: xResolution_type 'Arbitrary, one per file' but the file holds no X-axis "
        "Data record")
    _import_cli(capsys, tmp_path, path, str(path), "X-axis Data record")


@pytest.mark.parametrize(("code", "x_type", "fmt"), [(2, 4, ">f8"), (4, 3, ">f4")])
def test_arbitrary_axis_is_read_from_the_x_data_record(tmp_path, sdf_bytes, code, x_type,
                                                       fmt):
    x = np.geomspace(5.0, 7000.0, 401) * (1 + 0.01 * np.sin(np.arange(401)))
    x = np.sort(x).astype(fmt)
    record = struct.pack(">hl", 16, 6 + x.nbytes) + x.tobytes()
    data = _put(sdf_bytes, X_RESOLUTION, ">3h", code, x_type, 1)
    data = _put(data, NUM_XDATA, ">h", 1)
    data = _put(data, OFFSET_XDATA, ">l", len(sdf_bytes)) + record
    frf = read_sdf(_sdf(tmp_path, data))
    np.testing.assert_array_equal(frf.frequency_hz, x.astype(float))
    np.testing.assert_array_equal(frf.data, read_sdf(SDF_FILE).data)


def test_x_data_record_cut_short_is_truncated(tmp_path, sdf_bytes):
    x = np.linspace(10.0, 1000.0, 401).astype(">f8")
    record = struct.pack(">hl", 16, 6 + x.nbytes) + x.tobytes()
    data = _put(_put(sdf_bytes, X_RESOLUTION, ">3h", 2, 4, 1), NUM_XDATA, ">h", 1)
    data = _put(data, OFFSET_XDATA, ">l", len(sdf_bytes)) + record[:-80]
    assert "truncated" in _error(read_sdf, _sdf(tmp_path, data), kind=MeasuredDataError)


@pytest.mark.parametrize(("offset", "fmt", "value", "fragment"), [
    (Y_IS_POWER, ">h", 1, "marked as power data (yIsPowerData = 1)"),
    (DATA_HDR + 52, ">h", 0, "without phase"),
    (DATA_HDR + 58, ">h", 0, "not valid (yIsValid = 0)"),
    (DATA_HDR + 48, ">h", 1, "short integers"),
    (DATA_HDR + 48, ">h", 9, "ydata_type code 9"),
    (DATA_HDR + 50, ">h", 2, "yPerPoint = 2"),
    (X_RESOLUTION, ">h", 7, "xResolution_type code 7"),
    (DATA_HDR + 26, ">h", 1, "in the time domain"),
    (DATA_HDR + 64, ">2h", (2, 1), "2 x 1 traces"),
    (2 + 6, ">h", 7, "SDF revision 7"),
    (2 + 24, ">h", 2, "2 data headers"),
    (2 + 24, ">h", 0, "no data header"),
    (DATA_HDR + 32, ">h", 401, "last_valid_index = 401"),
    (DATA_HDR, ">h", 13, "expected the data header record (type 12)"),
    (CHANNEL_2_EU, ">f", 0.0, "int2engrUnit = 0.0"),
    (2 + 36 + 24, ">l", -1, "no Y-axis Data record"),
    (2 + 36 + 24, ">l", 10**6, "outside the file"),
], ids=["power", "real", "invalid", "short", "y-type", "y-per-point", "x-res", "domain",
        "traces", "revision", "data-headers", "no-data-header", "last-valid", "record-type",
        "eu-zero", "no-y", "y-offset"])
def test_sdf_fields_are_checked_against_the_format(tmp_path, sdf_bytes, offset, fmt, value,
                                                   fragment):
    values = value if isinstance(value, tuple) else (value,)
    path = _sdf(tmp_path, _put(sdf_bytes, offset, fmt, *values))
    message = _error(read_sdf, path, kind=MeasuredDataError)
    assert message.startswith(f"{path}: ") and fragment in message, message


def test_sdf_double_y_data_is_read_as_double(tmp_path, sdf_bytes):
    """ydata_type 4 (double): 16 bytes a complex point (sdfascii reads float always)."""
    y = read_sdf(SDF_FILE).path("ch1", "ch2") * (1 + 1e-12)
    pairs = np.column_stack([y.real, y.imag]).astype(">f8").tobytes()
    data = _put(sdf_bytes, DATA_HDR + 48, ">h", 4)
    record = struct.pack(">hl", 17, 6 + len(pairs)) + pairs
    data = _put(data, 2 + 36 + 24, ">l", len(sdf_bytes)) + record
    np.testing.assert_array_equal(read_sdf(_sdf(tmp_path, data)).path("ch1", "ch2"), y)


def test_other_data_types_are_named(tmp_path, sdf_bytes):
    path = _sdf(tmp_path, _put(sdf_bytes, DATA_TYPE, ">h", 2))
    assert _error(read_sdf, path) == (f"{path}: the trace is an auto-power spectrum "
                                      "('Auto-power spectrum'), not a frequency response")


def test_random_sdf_mutations_are_clean_errors_or_frfs(tmp_path, sdf_bytes):
    """Seeded byte flips in the headers: a MeasuredDataError or a finite FRF, never
    another exception and never a warning."""
    rng = np.random.default_rng(9)
    path = tmp_path / "flip.DAT"
    for _ in range(300):
        data = bytearray(sdf_bytes)
        for position in rng.integers(0, 1304, size=3):
            data[position] = int(rng.integers(0, 256))
        path.write_bytes(bytes(data))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                frf = read_sdf(path)
            except MeasuredDataError as exc:
                assert "\n" not in str(exc)
                continue
        assert np.all(np.isfinite(frf.data)) and frf.frequency_hz.size > 0


# --------------------------------------------------------------------------------------
# DSA ASCII sets
# --------------------------------------------------------------------------------------

def _dsa_frf(folder: Path, x_text: str, y_text: str) -> Path:
    header = ASCII_BASE.with_suffix(".HDR").read_text(encoding="latin-1")
    (folder / "FRF.HDR").write_text(header.replace("AUTO_PWR_DATA", "FREQ_RESP_DATA"),
                                    encoding="latin-1")
    (folder / "FRF.X").write_text(x_text)
    (folder / "FRF.TXT").write_text(y_text)
    return folder / "FRF"


def test_dsa_empty_trace_is_refused(tmp_path, capsys):
    base = _dsa_frf(tmp_path, "", "")
    assert "empty trace" in _error(read_dsa_ascii, base, kind=MeasuredDataError)
    _import_cli(capsys, tmp_path, base.with_suffix(".HDR"), "FRF.X", "empty trace")


def test_dsa_data_file_that_is_a_fifo_is_refused(tmp_path):
    base = _dsa_frf(tmp_path, "10\n20\n", "1 0\n0 1\n")
    (tmp_path / "FRF.TXT").unlink()
    os.mkfifo(tmp_path / "FRF.TXT")
    result = _returns_promptly(lambda: read_dsa_ascii(base), tmp_path / "FRF.TXT")
    assert "FIFO" in str(result.get("error")), result


def test_dsa_with_a_bom_is_read(tmp_path):
    base = _dsa_frf(tmp_path, "\ufeff10\n20\n", "\ufeff1 0\n0 1\n")
    np.testing.assert_array_equal(read_dsa_ascii(base).path("ch1", "ch2"), [1, 1j])


def test_the_real_ascii_set_is_still_named(tmp_path):
    for suffix in (".HDR", ".X", ".TXT", ".Z"):
        shutil.copy(ASCII_BASE.with_suffix(suffix), tmp_path / f"A{suffix}")
    assert "auto-power spectrum" in _error(read_measured, tmp_path / "A")
