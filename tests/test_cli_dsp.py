"""``mesg export`` and ``mesg quantize`` end to end, in-process (``mesg.cli.main``).

``export --format c`` writes the four files (replacing the folder whole) and prints the
network and, for fixed point, every node's format; ``quantize`` prints the exact DSP's
row and one row per format, as text or JSON (without NaN: an unstable format has null
couplings), and writes quantize.csv/json/png with ``--out``. Every error is one line on
stderr with the exit status of the EPILOG of ``mesg.cli``: 1 for a bad value or file
(an output folder in a missing parent), 2 for bad arguments or an option with no effect.

The fixed-point runs cost seconds (the row bounds), so each is run once per module
(``cli``, memoised); the replacement test uses floating point, which is immediate.
"""

from __future__ import annotations

import csv
import json
import re

import pytest
from support.cli import assert_one_line, run

from mesg.dsp.compiled import build
from mesg.io.atomic import MARKER

FILES = {"mesg_dsp.h", "mesg_dsp.c", "mesg_host.c", "mesg_dsp.json"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
HIDDEN = ["--loop", "inner", "--inner", "seed", "--prewarp-hz", "3345", "--structure",
          "direct"]
NUMBER = r"-?\d+(?:\.\d+)?(?:e[-+]\d+)?"


@pytest.fixture(scope="module")
def cli():
    """Memoised runs: cli(capsys, *args) -> (exit status, stdout, stderr)."""
    cache: dict[tuple[str, ...], tuple[int, str, str]] = {}

    def call(capsys, *args):
        key = tuple(str(a) for a in args)
        if key not in cache:
            cache[key] = run(capsys, *key)
        return cache[key]

    return call


@pytest.fixture(scope="module")
def q15_folder(tmp_path_factory):
    return tmp_path_factory.mktemp("cli-export") / "q15"


def _strict_json(text: str):
    def refuse(constant):
        raise AssertionError(f"{constant} in the JSON output")

    return json.loads(text, parse_constant=refuse)


def test_export_q15_writes_the_folder_and_the_format_table(cli, capsys, q15_folder,
                                                           tmp_path):
    """The default loop (full) in Q15: the four files, a summary naming the loop, the
    method and the rate, and a table with one line per node of the network whose
    format is the header's and the manifest's; the folder builds as it is."""
    code, out, err = cli(capsys, "export", "--format", "c", "--precision", "q15", "--out",
                         q15_folder)
    # Q15 with the default ADC envelope is too coarse for this loop, and says so
    assert code == 0 and err.startswith("mesg: warning: mesg export: q15 with the adc "
                                        "envelope: the error bound at the DAC"), err
    assert err.count("\n") == 1
    assert {p.name for p in q15_folder.iterdir()} == FILES | {MARKER}
    manifest = _strict_json((q15_folder / "mesg_dsp.json").read_text(encoding="utf-8"))
    assert manifest["precision"] == "q15"
    lines = out.splitlines()
    assert lines[0] == (f"mesg export: q15 C for the full loop's DSP (tustin, 20000 Hz) -> "
                        f"{q15_folder}")
    assert re.fullmatch(rf"  {manifest['states']} states, \d+ rows, "
                        rf"{manifest['multiply_adds']} multiply-adds per sample, coupled "
                        r"sections", lines[1]), lines[1]
    assert lines[2].startswith("  scaling l1 over the adc envelope (ADC +-10 V;")
    assert lines[3].startswith("  largest sinusoidal rate without DAC saturation at the "
                               "worst frequency: ")
    assert lines[4].startswith("  constant rates up to the measuring range (the DAC's "
                               "limit at DC: ")
    assert lines[5].split() == ["signal", "format", "bound", "bound", "from"]
    table = {}
    end = next(i for i, line in enumerate(lines) if line.startswith("  error against"))
    for line in lines[6:end]:
        m = re.fullmatch(rf"  (\S+) +(Q-?\d+\.-?\d+) +({NUMBER})  (ADC range|closed loop)",
                         line)
        assert m, line
        table[m.group(1)] = m.group(2)
    # then the error bound, per recorded output, as the manifest has it
    assert lines[end + 1].split()[:4] == ["output", "coefficients", "roundoff", "<="]
    bound = manifest["error_bound_v"]["outputs"]
    for line in lines[end + 2:]:
        name, c, r, sigma = line.split()
        assert float(c) == pytest.approx(bound[name]["coefficient"], rel=2e-3)
        assert float(r) == pytest.approx(bound[name]["roundoff"], rel=2e-3)
        assert float(sigma) == pytest.approx(bound[name]["roundoff_sigma"], rel=2e-3)
    assert len(lines) - end - 2 == len(bound) == 8
    assert {"err_x", "u_x", "ud_x", "drive_x", "dac_x", "rate_out_y"} <= set(table)
    assert set(table) <= set(manifest["signals"])  # the printed nodes, of every row's
    for name, fmt in table.items():
        assert manifest["signals"][name]["q_format"] == fmt, name
    header = (q15_folder / "mesg_dsp.h").read_text(encoding="utf-8")
    assert "typedef int16_t mesg_sample;" in header
    assert build(q15_folder, tmp_path / "lib.so").is_file()


def test_export_replaces_the_folder(capsys, tmp_path):
    """Exporting into an existing folder replaces it whole: a file and a sub-folder of
    the earlier contents are gone and the manifest is the new precision's."""
    folder = tmp_path / "dsp"
    code, _, err = run(capsys, "export", "--format", "c", "--precision", "float64", "--out",
                       folder)
    assert code == 0 and err == ""
    (folder / "notes.txt").write_text("stale", encoding="utf-8")
    (folder / "old").mkdir()
    code, out, err = run(capsys, "export", "--format", "c", "--precision", "float32",
                         "--loop", "stiffness", "--out", folder)
    assert code == 0 and err == "", err
    assert {p.name for p in folder.iterdir()} == FILES | {MARKER}
    manifest = _strict_json((folder / "mesg_dsp.json").read_text(encoding="utf-8"))
    assert manifest["precision"] == "float32"
    assert manifest["loop"]["configuration"] == "stiffness"
    assert out.startswith("mesg export: float32 C for the stiffness loop's DSP")
    assert "signal" not in out  # no format table in floating point


@pytest.mark.parametrize(("args", "status", "fragments"), [
    (["export", "--format", "c", "--out", "{out}"], 2, ["--precision", "required"]),
    (["export", "--format", "c", "--precision", "float64", "--scaling", "l1", "--out",
      "{out}"], 2, ["--scaling", "floating point"]),
    (["export", "--format", "c", "--precision", "float32", "--envelope", "loop", "--out",
      "{out}"], 2, ["--envelope", "floating point"]),
    (["export", "--format", "c", "--precision", "float64", "--out", "{missing}"], 1,
     ["does not exist"]),
    (["export", "--format", "c", "--precision", "q15", "--envelope", "bad", "--out",
      "{out}"], 2, ["--envelope", "'bad'"]),
    (["export", "--format", "python", "--precision", "q15", "--out", "{out}"], 2,
     ["--format"]),
    (["quantize", "--words", "40:50"], 2, ["--words", "40:50"]),
    (["quantize", "--words", "16:14"], 2, ["--words"]),
    (["quantize", "--words", "14"], 2, ["--words", "LOW:HIGH"]),
], ids=["no-precision", "scaling-float", "envelope-float", "missing-parent",
        "bad-envelope", "bad-format", "words-range", "words-order", "words-syntax"])
def test_errors_are_one_line(capsys, tmp_path, args, status, fragments):
    """A bad argument is one line on stderr with its exit status, nothing on stdout, and
    no folder written."""
    out_dir, missing = tmp_path / "out", tmp_path / "no" / "such" / "dsp"
    argv = [a.format(out=out_dir, missing=missing) for a in args]
    code, out, err = run(capsys, *argv)
    assert code == status, (code, err)
    assert out == ""
    assert_one_line(err, *fragments)
    assert not out_dir.exists() and not missing.parent.exists()


FORMAT_ROW = re.compile(rf"^ +(exact|float32|fixed\d+|q15|q31) +({NUMBER}) +({NUMBER}) +"
                        rf"({NUMBER}) +({NUMBER}) +(.*)$")


def _rows(text: str) -> dict[str, list[str]]:
    rows = {}
    for line in text.splitlines():
        m = FORMAT_ROW.match(line)
        if m:
            rows[m.group(1)] = [m.group(i) for i in range(2, 6)] + m.group(6).split()
    return rows


def test_quantize_text_has_the_exact_row_and_the_formats(cli, capsys):
    """``quantize --words 14:16`` on the default loop: a heading, the exact DSP's row,
    float32 and one row per word (14, 15 and 16 = q15) in that order, each with its
    poles, hidden mode, couplings and noise, and the verdict on the shortest word."""
    code, out, err = cli(capsys, "quantize", "--words", "14:16")
    assert code == 0 and err == "", err
    lines = out.splitlines()
    assert lines[0].startswith("mesg quantize: coupled sections, coefficients per term; "
                               "scaling l1 over the adc envelope; couplings, attenuation "
                               "by D and the noise density at 1 Hz")
    assert lines[1].startswith("(couplings and attenuation with the format's coefficients, "
                               "without its roundoff")
    assert lines[2].split()[:3] == ["format", "max|z|", "hidden"]
    rows = _rows(out)
    assert list(rows) == ["exact", "float32", "fixed14", "fixed15", "q15"]
    for name, fields in rows.items():
        assert len(fields) == 8 and "UNSTABLE" not in fields, (name, fields)
        radius, hidden, hz, zeta, pos_db, atten_db, rate_db, noise = map(float, fields)
        assert 0 < hidden <= radius < 1 and 0 < zeta < 1 and hz > 0, name
        assert pos_db < -100 and rate_db < -40 and noise > 0, name
        assert atten_db > 60, name  # D lowers the position coupling by tens of dB
    noise = [float(rows[n][7]) for n in ("exact", "float32", "fixed14", "fixed15", "q15")]
    assert noise[0] < noise[1] < noise[4] < noise[3] < noise[2]  # longer words, less noise
    # 14 to 16 bits add far more than 0.1 deg/h/sqrt(Hz): none meets the default specs
    assert lines[-1].startswith("no fixed-point word length studied meets the specs"), \
        lines[-1]


def test_quantize_text_flags_the_unstable_hidden_mode(cli, capsys):
    """The hidden-mode case with direct sections: Q15 (and 15 bits) are UNSTABLE, with
    their hidden |z| above 1 and no couplings or noise; the exact DSP is stable."""
    code, out, err = cli(capsys, "quantize", *HIDDEN, "--words", "14:16")
    assert code == 0 and err == "", err
    lines = {line.split()[0]: line for line in out.splitlines()[2:] if line.strip()}
    for name in ("fixed15", "q15"):
        assert lines[name].rstrip().endswith("UNSTABLE"), lines[name]
        assert float(lines[name].split()[2]) > 1.0
    for name in ("exact", "float32", "fixed14"):
        assert "UNSTABLE" not in lines[name]
        assert float(lines[name].split()[1]) < 1.0
    assert float(lines["exact"].split()[3]) == pytest.approx(455.5, abs=0.1)


def test_quantize_json_and_out_folder(cli, capsys, tmp_path_factory):
    """``--format json --out DIR``: stdout is JSON without NaN, with the exact DSP and
    "formats" (an unstable one has null couplings and noise, not NaN); DIR holds
    quantize.json (the same document), quantize.csv (a row per format) and a PNG."""
    folder = tmp_path_factory.mktemp("quantize") / "q"
    code, out, err = cli(capsys, "quantize", *HIDDEN, "--words", "14:16", "--format", "json",
                         "--out", folder)
    assert code == 0 and err == "", err
    data = _strict_json(out)
    assert data["structure"] == "direct" and data["frequency_hz"] == 1.0
    assert data["exact"]["format"] == "float64" and data["exact"]["stable"] is True
    formats = {f["format"]: f for f in data["formats"]}
    assert list(formats) == ["float32", "fixed14", "fixed15", "q15"]
    assert formats["q15"]["bits"] == 16 and formats["q15"]["floating"] is False
    for name, f in formats.items():
        assert f["stable"] is (f["spectral_radius"] < 1.0), name
        keys = ("position_coupling_db", "rate_coupling_db", "noise_v_per_rthz",
                "noise_dph_per_rthz")
        if f["stable"]:
            assert all(isinstance(f[k], float) for k in keys), name
        else:
            assert all(f[k] is None for k in keys), name
    assert formats["q15"]["stable"] is False and formats["fixed14"]["stable"] is True
    assert {p.name for p in folder.iterdir()} - {MARKER} == {"quantize.csv", "quantize.json",
                                                 "quantize.png"}
    assert _strict_json((folder / "quantize.json").read_text(encoding="utf-8")) == data
    with open(folder / "quantize.csv", newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["format"] for r in rows] == ["exact", "float32", "fixed14", "fixed15", "q15"]
    assert rows[-1]["stable"] == "False" and rows[-1]["position_coupling_db"] == ""
    assert float(rows[0]["hidden_mode_hz"]) == pytest.approx(455.5, abs=0.1)
    assert (folder / "quantize.png").read_bytes()[:8] == PNG_SIGNATURE


def test_export_warns_when_its_coefficients_destabilise_the_loop(cli, capsys, tmp_path):
    """Direct-form Q15 rounds the outer decoupler's slow pole pair onto z = 1 (its a1 + a2
    becomes 1 to the last bit): the code is written, one warning line says the loop is
    unstable with these coefficients and has no error bound, and the header says so."""
    out = tmp_path / "d15"
    code, stdout, err = cli(capsys, "export", "--format", "c", "--precision", "q15",
                            "--structure", "direct", "--out", out)
    assert code == 0 and "error against the exact DSP" not in stdout
    assert err.startswith("mesg: warning: mesg export: with q15 coefficients the closed "
                          "loop is UNSTABLE (largest |z| = 1 (a pole on the unit circle))")
    assert err.count("\n") == 1
    header = (out / "mesg_dsp.h").read_text()
    assert "UNSTABLE with these coefficients" in header
    assert json.loads((out / "mesg_dsp.json").read_text())["error_bound_v"] is None
