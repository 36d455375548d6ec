"""``mesg noise`` and ``mesg datasheet`` end to end, in-process (``mesg.cli.main``).

One run of each command in the default suite:

* ``mesg noise --analytic-only --out DIR``: the figures, noise.json (strict, no record),
  noise.md, spectra.csv and the output marker; progress on stderr; the printed density
  is noise.json's;
* ``mesg noise --duration 10 --seed 3 --bootstrap 10 --quiet``: nothing on stderr; the
  printed N, B, K are noise.json's fit of the record;
* ``mesg datasheet`` with the same record: one printed line per datasheet row, equal to
  datasheet.json (each interval with its coverage), and the same noise.json bytes as
  ``mesg noise`` with that seed;
* the units of that one run agree in all its outputs: the console, datasheet.md,
  noise.md, datasheet.json, noise.json and the Allan and PSD figures' labels and legends
  (captured as the run draws them) spell angle random walk deg/sqrt(h), bias instability
  deg/h, rate random walk deg/h/sqrt(h) and the density deg/h/sqrt(Hz), IEEE 952's, with
  the same numbers.

Refusals are one line on stderr, no traceback, the exit status of mesg.cli's EPILOG
(2 bad arguments, 1 bad file or value, 3 unstable loop) and nothing written. The
unstable loop is ``--loop inner --inner seed --stiffness-comp 0`` (with the default
damped D, ``--loop inner --stiffness-comp 0`` is stable on Table 1 and is not refused).
"""

from __future__ import annotations

import contextlib
import io
import json
import re
from pathlib import Path

import pytest
from support.cli import assert_one_line, run

import mesg.noise.report
from mesg.cli import main
from mesg.cli.noise import NOISE_EPILOG
from mesg.io.atomic import MARKER

FIGURES = {f"{stem}.{fmt}" for stem in ("rate_psd", "allan", "tilt_psd")
           for fmt in ("png", "svg")}
NOISE_FILES = FIGURES | {"noise.json", "noise.md", "spectra.csv", MARKER}
RECORD = ("--duration", 10, "--seed", 3, "--bootstrap", 10, "--quiet")
UNSTABLE = ("--loop", "inner", "--inner", "seed", "--stiffness-comp", 0)


def strict_loads(text: str):
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")
    return json.loads(text, parse_constant=refuse)


def _names(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir()}


@pytest.fixture(scope="module")
def base(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cli-noise")


@pytest.fixture(scope="module")
def drawn():
    """The text of every figure the datasheet run writes, as it is drawn: {stem: (y
    label, legend labels)} (filled by :func:`results`)."""
    return {}


@pytest.fixture(scope="module")
def results(base, drawn):
    """The three end-to-end runs, once per module: {name: (status, out, err, folder)}."""
    out = {}
    original = mesg.noise.report.figure_bytes

    def recording(figure, fmt):
        ax = figure.axes[0]
        label = ax.get_ylabel()
        stem = "allan" if label.startswith("Allan") else \
            "rate_psd" if label.startswith("rate noise") else "tilt_psd"
        # the legend is the figure's, under the axes (mesg.noise.report._legend_below)
        (legend,) = figure.legends
        drawn[stem] = (ax.get_ylabel(), [t.get_text() for t in legend.get_texts()])
        return original(figure, fmt)

    for name, args in (("analytic", ("noise", "--analytic-only")),
                       ("noise", ("noise", *RECORD)),
                       ("datasheet", ("datasheet", *RECORD))):
        folder = base / name
        stdout, stderr = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr), \
                pytest.MonkeyPatch.context() as patch:
            if name == "datasheet":
                patch.setattr(mesg.noise.report, "figure_bytes", recording)
            code = main([str(a) for a in (*args, "--out", folder)])
        out[name] = (code, stdout.getvalue(), stderr.getvalue(), folder)
    return out


# --------------------------------------------------------------------------------------
# The commands
# --------------------------------------------------------------------------------------

def test_noise_analytic_only(results):
    code, out, err, folder = results["analytic"]
    assert code == 0, err
    assert _names(folder) == NOISE_FILES
    doc = strict_loads((folder / "noise.json").read_text(encoding="utf-8"))
    assert "run" not in doc
    assert doc["stability"]["digital"]["verdict"] == "stable"
    lines = out.splitlines()
    assert len(lines) == 2, out
    m = re.fullmatch(r"noise: (.+): (\S+) deg/h/sqrt\(Hz\) at 1 Hz \(about x; about y "
                     r"(\S+)\), digital, analytic", lines[0])
    assert m, lines[0]
    assert m.group(1) == doc["loop"] and "full loop" in m.group(1)
    density = doc["total_rate_asd_dph_at_1hz"]["digital"]
    # about x is read on rate_out_y (density[1]), about y on rate_out_x
    assert float(m.group(2)) == pytest.approx(density[1], rel=1e-3)
    assert float(m.group(3)) == pytest.approx(density[0], rel=1e-3)
    assert lines[1].startswith(f"written: {folder}/noise.md")
    # progress goes to stderr, one "noise: stage" line each, no record stage
    progress = err.splitlines()
    assert progress and all(line.startswith("noise: ") for line in progress), err
    assert any("analytic spectra" in line for line in progress)
    assert not any("simulated run" in line for line in progress)
    md = (folder / "noise.md").read_text(encoding="utf-8")
    assert md.startswith(f"# Noise of {doc['loop']}\n")


def test_noise_with_a_record(results):
    code, out, err, folder = results["noise"]
    assert code == 0, err
    assert err == ""                         # --quiet: no progress; nothing to warn of
    assert _names(folder) == NOISE_FILES
    doc = strict_loads((folder / "noise.json").read_text(encoding="utf-8"))
    assert doc["run"]["duration_s"] == pytest.approx(10.0)
    assert doc["run"]["ieee952"][0]["n_bootstrap"] == 10
    record = next(line for line in out.splitlines() if line.startswith("record 10 s: "))
    fit = doc["run"]["ieee952"][1]       # the rate about x: rate_out_y
    for term, label, unit in (("N", "angle random walk", "deg/sqrt(h)"),
                              ("B", "bias instability (IEEE 952 B)", "deg/h"),
                              ("K", "rate random walk", "deg/h/sqrt(h)")):
        entry = fit[term]                # in the datasheet's units
        assert entry["unit"] == unit
        if entry["determined"]:
            expected = (f"{label}, x: {entry['value']:.4g} {unit} ({entry['lower']:.3g}-"
                        f"{entry['upper']:.3g}, 95 %)")
        else:
            expected = f"{label}, x: not determined (< {entry['upper']:.3g} {unit}, 95 %)"
        assert expected in record, (expected, record)
    # N and B may or may not be determined in 10 s (the record shows what it can)
    assert "not determined" in record      # K, in 10 s
    assert out.splitlines()[-1].startswith("written: ")


def test_datasheet(results):
    code, out, err, folder = results["datasheet"]
    assert code == 0, err
    assert err == ""
    assert _names(folder) == NOISE_FILES | {"datasheet.json", "datasheet.md"}
    sheet = strict_loads((folder / "datasheet.json").read_text(encoding="utf-8"))
    rows = sheet["rows"]
    keys = {row["key"] for row in rows}
    for key in ("arw_x", "bias_instability_y", "rrw_x", "noise_density_1hz_x", "resolution_y",
                "scale_factor_x", "bandwidth_y", "phase_100hz_x", "cross_axis_coupling",
                "nonlinearity", "asymmetry", "range"):
        assert key in keys, key
    lines = out.splitlines()
    assert len(lines) == len(rows) + 1 + len(sheet["notes"])
    for line, row in zip(lines, rows, strict=False):
        coverage = "" if row["coverage"] is None else f", {100 * row['coverage']:.3g} %"
        if row["value"] is None:
            expected = f"{row['label']}: not determined (< {row['upper']:.3g} {row['unit']}" \
                f"{coverage})"
        elif row["upper"] is None:
            expected = f"{row['label']}: {row['value']:.4g} {row['unit']}"
        else:
            expected = (f"{row['label']}: {row['value']:.4g} {row['unit']} "
                        f"({row['lower']:.3g}-{row['upper']:.3g}{coverage})")
        assert line == expected
        assert (row["upper"] is None) == (row["coverage"] is None), row["key"]
    # the resolution's interval is the Allan deviation's 1-sigma one, the fit's 95 %
    by_key = {row["key"]: line for row, line in zip(rows, lines, strict=False)}
    assert by_key["resolution_x"].endswith(", 68.3 %)")
    assert by_key["rrw_x"].endswith(", 95 %)")
    # the bandwidth, and the notch below it named
    assert by_key["bandwidth_x"] == f"-3 dB bandwidth, x: {_row(rows, 'bandwidth_x'):.4g} Hz"
    assert _row(rows, "bandwidth_x") > 2000.0
    assert by_key["notch_1_x"].startswith("notch (the nutation), x: 40")
    assert by_key["notch_1_depth_x"].startswith("notch depth (re 1 Hz), x: -6.")
    assert by_key["notch_1_width_x"].startswith("notch width at -3 dB, x: 7.")
    assert lines[-1].startswith(f"written: {folder}/datasheet.md")
    sf = next(row for row in rows if row["key"] == "scale_factor_x")
    assert sf["value"] == pytest.approx(16.17, rel=1e-3)


def _row(rows, key):
    return next(row["value"] for row in rows if row["key"] == key)


#: IEEE Std 952's units, spelled one way.
ARW, BIAS, RRW, DENSITY = "deg/sqrt(h)", "deg/h", "deg/h/sqrt(h)", "deg/h/sqrt(Hz)"


def _md_table(text: str, header_start: str) -> list[list[str]]:
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    out = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        out.append([cell.strip() for cell in line.strip("|").split("|")])
    return out


def test_units_agree_in_every_output_of_one_run(results, drawn):
    """One datasheet run: the console, datasheet.md, noise.md, datasheet.json, noise.json
    and the Allan / PSD figures carry the same units, spelled the same, with the same
    numbers (ARW 3 significant figures in the legend)."""
    code, out, err, folder = results["datasheet"]
    assert code == 0, err
    sheet = strict_loads((folder / "datasheet.json").read_text(encoding="utf-8"))
    noise = strict_loads((folder / "noise.json").read_text(encoding="utf-8"))
    sheet_md = (folder / "datasheet.md").read_text(encoding="utf-8")
    noise_md = (folder / "noise.md").read_text(encoding="utf-8")
    rows = {row["key"]: row for row in sheet["rows"]}
    expected = {"arw_x": ARW, "bias_instability_x": BIAS, "rrw_x": RRW,
                "noise_density_1hz_x": DENSITY, "resolution_x": BIAS}
    # datasheet.json
    for key, unit in expected.items():
        assert rows[key]["unit"] == unit, key
    # noise.json: the units map, the IEEE 952 fits of the record and the exact curve
    assert noise["units"]["rate_asd_dph"] == DENSITY and noise["units"]["adev_dph"] == BIAS
    fit = noise["run"]["ieee952"][1]          # the rate about x
    exact = noise["analytic_allan"]["ieee952"][1]
    for term, unit in (("N", ARW), ("B", BIAS), ("K", RRW)):
        assert fit[term]["unit"] == exact[term]["unit"] == noise["units"]["ieee952"][term] \
            == unit
    assert noise["run"]["allan"][1]["unit"] == BIAS
    assert rows["arw_x"]["upper"] == pytest.approx(fit["N"]["upper"], rel=1e-12)
    assert rows["arw_x"]["analytic"] == pytest.approx(exact["N"]["value"], rel=1e-12)
    # console: the unit right after each value
    lines = {line.split(": ")[0]: line for line in out.splitlines()}
    for key, unit in expected.items():
        line = lines[rows[key]["label"]]
        value = rows[key]["value"]
        assert (f": {value:.4g} {unit}" in line) if value is not None else \
            (f" {unit}, " in line), line
    # datasheet.md: the unit column
    md_rows = {r[0]: r for r in _md_table(sheet_md, "| figure of merit |")}
    for key, unit in expected.items():
        assert md_rows[rows[key]["label"]][4] == unit, key
    # noise.md: the IEEE 952 table's unit column and values, the density heading
    terms = {r[0]: r for r in _md_table(noise_md, "| term |")}
    for term, name, unit in (("N", "angle random walk", ARW), ("B", "bias instability", BIAS),
                             ("K", "rate random walk", RRW)):
        row = terms[f"{name} ({term})"]
        assert row[4] == unit
        assert float(row[3]) == pytest.approx(exact[term]["value"], rel=1e-3)
        if fit[term]["determined"]:
            assert float(row[1]) == pytest.approx(fit[term]["value"], rel=1e-3)
    assert f"## Rate-equivalent noise at 1 Hz ({DENSITY}, one-sided" in noise_md
    # the figures, as drawn
    allan_label, allan_legend = drawn["allan"]
    psd_label, _ = drawn["rate_psd"]
    assert allan_label == f"Allan deviation ({BIAS})"
    assert psd_label == f"rate noise, one-sided ({DENSITY})"
    determined = [t for t in ("N", "B", "K") if fit[t]["determined"]]
    assert determined, "the 10 s record determines neither N nor B"
    for term, name, unit in (("N", "angle random walk", ARW), ("B", "bias instability", BIAS),
                             ("K", "rate random walk", RRW)):
        entries = [t for t in allan_legend if t.startswith(f"{name} ({term}) ")]
        if fit[term]["determined"]:
            assert entries == [f"{name} ({term}) {fit[term]['value']:.3g} {unit}"]
        else:
            assert entries == []
    coverage = noise["run"]["allan"][1]["confidence"]
    assert f"simulated record ({100 * coverage:.3g} % intervals)" in allan_legend
    # no other spelling anywhere
    for text in (out, sheet_md, noise_md, json.dumps(sheet), json.dumps(noise),
                 allan_label, psd_label, *allan_legend):
        for other in ("√", "sqrt(s)", "deg/h s", "/rtHz", "dph/"):
            assert other not in text, other


def test_datasheet_and_noise_share_the_analysis(results):
    """The same record (seed 3, 10 s): the noise outputs are the same bytes."""
    noise_folder, sheet_folder = results["noise"][3], results["datasheet"][3]
    for name in sorted(NOISE_FILES - {MARKER}):
        assert (noise_folder / name).read_bytes() == (sheet_folder / name).read_bytes(), name


# --------------------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def files(base) -> dict[str, Path]:
    unknown = base / "unknown.toml"
    unknown.write_text("[noise]\npickoff_v_per_rthz = 2e-7\nbogus_density = 1.0\n",
                       encoding="utf-8")
    not_toml = base / "not-toml.toml"
    not_toml.write_text("[noise\npickoff_v_per_rthz = 2e-7\n", encoding="utf-8")
    section = base / "section.toml"
    section.write_text("[noises]\nadc_bits = 16\n", encoding="utf-8")
    range_ = base / "range.toml"
    range_.write_text("[noise]\nadc_bits = 40\n", encoding="utf-8")
    return {"unknown": unknown, "not_toml": not_toml, "section": section, "range": range_}


@pytest.mark.parametrize("command", ["noise", "datasheet"])
@pytest.mark.parametrize(("args", "fragments"), [
    (("--analytic-only", "--duration", 5), ("--analytic-only", "--duration")),
    (("--bootstrap", 5), ("--bootstrap 5", "10")),
    (("--bootstrap", 0), ("--bootstrap",)),
    (("--duration", -1), ("--duration",)),
    (("--duration", 0), ("--duration",)),
    (("--method", "bogus"), ("--method", "bogus")),
    (("--method", "zoh", "--prewarp-hz", 100), ("--prewarp-hz",)),
    (("--loop", "inner", "--outer", "rigid-body"), ("--outer",)),
    (("--seed", "x"), ("--seed",)),
], ids=["analytic-and-duration", "bootstrap-5", "bootstrap-0", "duration-negative",
        "duration-zero", "method", "prewarp-zoh", "outer-on-inner", "seed-not-int"])
def test_bad_arguments_exit_2(capsys, tmp_path, command, args, fragments):
    folder = tmp_path / "out"
    code, out, err = run(capsys, command, *args, "--out", folder)
    assert code == 2 and out == ""
    assert_one_line(err, *fragments)
    assert not folder.exists()


@pytest.mark.parametrize("option", [("--seed", 3), ("--bootstrap", 20)], ids=["seed", "bootstrap"])
def test_record_options_without_a_record_exit_2(capsys, tmp_path, option):
    """Refused as a usage error, before the output folder is looked at (a foreign folder
    here, which today gives exit 1 after the options were accepted)."""
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me", encoding="utf-8")
    code, out, err = run(capsys, "noise", "--analytic-only", *option, "--out", folder)
    assert code == 2 and out == ""
    assert_one_line(err, option[0], "--analytic-only")


def test_out_is_required(capsys):
    code, out, err = run(capsys, "noise", "--analytic-only")
    assert code == 2 and out == ""
    assert_one_line(err, "--out")


@pytest.mark.parametrize(("name", "fragments"), [
    ("unknown", ("unknown.toml", "[noise] bogus_density", "unknown key")),
    ("not_toml", ("not-toml.toml", "not valid TOML")),
    ("section", ("section.toml", "[noises]", "unknown section")),
    ("range", ("range.toml", "adc_bits", "40")),
])
def test_bad_noise_model_exit_1(capsys, tmp_path, files, name, fragments):
    folder = tmp_path / "out"
    code, out, err = run(capsys, "noise", "--analytic-only", "--noise-model", files[name],
                         "--out", folder)
    assert code == 1 and out == ""
    assert_one_line(err, "mesg: error: ", *fragments)
    assert not folder.exists()


def test_missing_noise_model_exit_1(capsys, tmp_path):
    missing = tmp_path / "nowhere.toml"
    code, out, err = run(capsys, "datasheet", "--analytic-only", "--noise-model", missing,
                         "--out", tmp_path / "out")
    assert code == 1 and out == ""
    assert_one_line(err, "mesg: error: ", "nowhere.toml")


@pytest.mark.parametrize("command", ["noise", "datasheet"])
def test_a_foreign_folder_is_refused_untouched(capsys, tmp_path, command):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me", encoding="utf-8")
    code, out, err = run(capsys, command, "--analytic-only", "--out", folder)
    assert code == 1 and out == ""
    assert_one_line(err, "mesg: error: ", str(folder), MARKER, "not empty")
    assert _names(folder) == {"notes.txt"}
    assert (folder / "notes.txt").read_text(encoding="utf-8") == "keep me"


@pytest.mark.parametrize("command", ["noise", "datasheet"])
@pytest.mark.parametrize("record", [("--analytic-only",), ("--duration", 10)],
                         ids=["analytic-only", "record"])
def test_an_unstable_loop_exits_3(capsys, tmp_path, command, record):
    folder = tmp_path / "out"
    code, out, err = run(capsys, command, *UNSTABLE, *record, "--quiet", "--out", folder)
    assert code == 3 and out == ""
    assert_one_line(err, "mesg: error: ", "unstable", "--allow-unstable")
    assert not folder.exists()


def test_a_record_too_short_for_the_fit_exit_1(capsys, tmp_path):
    folder = tmp_path / "out"
    code, out, err = run(capsys, "noise", "--duration", 0.5, "--quiet", "--out", folder)
    assert code == 1 and out == ""
    assert_one_line(err, "mesg: error: ", "duration_s = 0.5", "record longer")
    assert not folder.exists()


@pytest.mark.slow
def test_an_unstable_loop_with_allow_unstable_is_flagged(capsys, tmp_path):
    folder = tmp_path / "out"
    code, out, err = run(capsys, "noise", *UNSTABLE, "--analytic-only", "--allow-unstable",
                         "--quiet", "--out", folder)
    assert code == 0
    assert_one_line(err, "mesg: warning: ", "unstable", "(UNSTABLE LOOP)")
    assert out.splitlines()[0].endswith("(UNSTABLE LOOP)")
    doc = strict_loads((folder / "noise.json").read_text(encoding="utf-8"))
    assert doc["stability"]["digital"]["verdict"] == "unstable"


# --------------------------------------------------------------------------------------
# Help
# --------------------------------------------------------------------------------------

def test_help_lists_the_commands(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert re.search(r"^\s+noise\s+every noise source", text, re.M)
    assert re.search(r"^\s+datasheet\s+the figures of merit", text, re.M)


@pytest.mark.parametrize("command", ["noise", "datasheet"])
def test_command_help(capsys, command):
    with pytest.raises(SystemExit) as exit_info:
        main([command, "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--noise-model", "--duration", "--analytic-only", "--seed", "--bootstrap",
                   "--allow-unstable", "--out", "--quiet", "--method", "--loop"):
        assert option in text, option
    assert " ".join(NOISE_EPILOG.split()[:12]) in " ".join(text.split())
