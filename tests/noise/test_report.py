"""What ``mesg noise`` and ``mesg datasheet`` write (mesg.noise.report).

* ``write_noise_outputs`` writes the three figures (PNG and SVG), noise.json, noise.md,
  spectra.csv, and with a datasheet datasheet.json and datasheet.md; it returns their
  names;
* the JSON files are strict JSON (no NaN or Infinity tokens, also with an ideal
  converter whose dither ratio is infinite) and hold the analysis' numbers (spot checks
  against the NoiseAnalysis and the Datasheet objects);
* two identical runs (same seed) write identical PNG and SVG bytes;
* the Markdown tables have one row per noise source, per IEEE 952 term and per
  datasheet row; the CSV's columns are the analysis' spectra.

The record is a 10 s one of the anisotropic set (Je and Kv per axis), so that the
per-axis numbers differ and a swap of the axes would show.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import warnings

import numpy as np
import pytest

import mesg
from mesg.guard import UnstableLoopError
from mesg.io.strict_json import dumps
from mesg.loop import Loop, LoopOptions
from mesg.noise.allan import TERMS
from mesg.noise.analysis import analyse_noise
from mesg.noise.datasheet import IEEE952_UNITS, datasheet
from mesg.noise.propagate import SENSING
from mesg.noise.report import (
    allan_figure,
    datasheet_document,
    figure_bytes,
    noise_document,
    noise_markdown,
    rate_psd_figure,
    tilt_figure,
    write_noise_outputs,
)
from mesg.noise.sources import SOURCES, load_noise, noise_from_mapping
from mesg.params import params_from_mapping

ANISOTROPIC = {"rotor": {"Je": [7.0e-13, 7.4e-13]}, "electronics": {"Kv": [1.9e-9, 2.0e-9]}}
FIGURES = [f"{stem}.{fmt}" for stem in ("rate_psd", "allan", "tilt_psd")
           for fmt in ("png", "svg")]
NOISE_FILES = set(FIGURES) | {"noise.json", "noise.md", "spectra.csv"}
X = SENSING["x"]   # the channel of the rate about x
LABEL = "the anisotropic test loop"
SEED = 11


def strict_loads(text: str):
    """json.loads that refuses NaN, Infinity and -Infinity."""
    def refuse(token):
        raise ValueError(f"non-strict JSON token {token}")
    return json.loads(text, parse_constant=refuse)


@pytest.fixture(scope="module")
def loop() -> Loop:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Loop.build(params_from_mapping(ANISOTROPIC), LoopOptions("full"))


def _record(loop):
    return analyse_noise(loop, load_noise(), duration_s=10.0, rng=np.random.default_rng(SEED),
                         n_bootstrap=10)


@pytest.fixture(scope="module")
def analysis(loop):
    return _record(loop)


@pytest.fixture(scope="module")
def sheet(loop, analysis):
    return datasheet(loop, analysis, turntable=False)


@pytest.fixture(scope="module")
def written(tmp_path_factory, analysis, sheet):
    folder = tmp_path_factory.mktemp("noise-report")
    names = write_noise_outputs(folder, analysis, LABEL, sheet)
    return folder, names


def test_files_written(written):
    folder, names = written
    assert len(names) == len(set(names))
    assert set(names) == NOISE_FILES | {"datasheet.json", "datasheet.md"}
    assert {p.name for p in folder.iterdir()} == set(names)
    for name in names:
        assert (folder / name).stat().st_size > 100, name
    assert (folder / "rate_psd.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (folder / "allan.svg").read_text(encoding="utf-8").lstrip().startswith("<?xml")


def test_analytic_only_document(loop):
    """No record, an ideal ADC (adc_bits = 0: its dither ratio is inf, written as null;
    the figures and files of a run without a record: tests/test_cli_noise.py)."""
    spec = noise_from_mapping({"noise": {"adc_bits": 0}})
    analytic = analyse_noise(loop, spec, duration_s=None, rng=np.random.default_rng(0))
    assert math.isinf(analytic.dither["adc"])
    doc = strict_loads(dumps(noise_document(analytic, LABEL)))
    assert "run" not in doc
    assert doc["quantiser_dither_steps"]["adc"] is None
    assert doc["quantiser_dither_steps"]["dac"] == pytest.approx(analytic.dither["dac"])
    terms = _table(noise_markdown(analytic, LABEL), "| term |")
    assert [row[1] for row in terms] == ["—"] * len(TERMS)     # no record column
    assert [float(row[3]) for row in terms] == pytest.approx(
        [analytic.analytic_fit[X][t] * IEEE952_UNITS[t][0] for t in TERMS], rel=1e-3,
        abs=1e-12)
    assert [row[4] for row in terms] == [IEEE952_UNITS[t][1] for t in TERMS]


def test_noise_json_is_strict_and_holds_the_analysis(written, analysis):
    folder, _ = written
    text = (folder / "noise.json").read_text(encoding="utf-8")
    assert "NaN" not in text and "Infinity" not in text
    doc = strict_loads(text)
    d, c = analysis.digital, analysis.continuous
    assert doc["loop"] == LABEL
    assert doc["stability"]["digital"]["verdict"] == "stable"
    assert doc["scale_factor_v_per_rad_s"] == pytest.approx(d.scale_factor.tolist(), rel=1e-15)
    assert doc["scale_factor_v_per_rad_s"][0] != pytest.approx(doc["scale_factor_v_per_rad_s"][1])
    i = int(np.argmin(np.abs(np.log(d.frequency_hz))))
    j = int(np.argmin(np.abs(np.log(c.frequency_hz))))
    total = doc["total_rate_asd_dph_at_1hz"]
    assert total["digital"] == pytest.approx(d.rate_asd_dph(d.total)[i].tolist(), rel=1e-15)
    assert total["continuous"] == pytest.approx(c.rate_asd_dph(c.total)[j].tolist(),
                                                rel=1e-15)
    assert set(doc["sources"]) == set(SOURCES)
    k = d.sources.index("pickoff")
    assert doc["sources"]["pickoff"]["rate_asd_dph_at_1hz"]["digital"] == pytest.approx(
        d.rate_asd_dph()[k, i].tolist(), rel=1e-15)
    allan = doc["analytic_allan"]
    assert allan["tau_s"] == pytest.approx(analysis.tau_s.tolist(), rel=1e-15)
    assert np.allclose(allan["adev_dph"], analysis.analytic_adev.T, rtol=1e-15)
    for axis in range(2):
        for term, value in analysis.analytic_fit[axis].items():
            scale, unit, name = IEEE952_UNITS[term]
            entry = allan["ieee952"][axis][term]
            assert (entry["unit"], entry["name"]) == (unit, name)
            assert entry["value"] == pytest.approx(value * scale, rel=1e-15)
    assert doc["units"]["ieee952"] == {t: IEEE952_UNITS[t][1] for t in TERMS}
    assert doc["quantiser_dither_steps"] == pytest.approx(analysis.dither, rel=1e-15)
    assert doc["noise_model"]["pickoff_v_per_rthz"] == analysis.spec.noise.pickoff_v_per_rthz
    assert doc["noise_model"]["adc_bits"] == analysis.spec.noise.adc_bits


def test_noise_json_holds_the_record(written, analysis):
    folder, _ = written
    run = strict_loads((folder / "noise.json").read_text(encoding="utf-8"))["run"]
    assert run["duration_s"] == pytest.approx(10.0)
    assert run["sample_rate_hz"] == pytest.approx(analysis.run.sample_rate_hz)
    assert run["lost_at_s"] is None
    for axis in range(2):
        adev = analysis.run_adev[axis]
        assert np.allclose(run["allan"][axis]["adev_dph"], adev.adev, rtol=1e-15)
        assert np.allclose(run["allan"][axis]["lower"], adev.lower, rtol=1e-15)
        assert run["allan"][axis]["confidence"] == adev.confidence
        fit = analysis.run_fit[axis]
        assert run["ieee952"][axis]["confidence"] == fit.confidence
        for term in fit.terms:
            value, lower, upper, determined = fit.value(term)
            scale, unit, _ = IEEE952_UNITS[term]
            entry = run["ieee952"][axis][term]
            assert entry["determined"] is determined and entry["unit"] == unit
            assert entry["upper"] == pytest.approx(upper * scale, rel=1e-15)
            if determined:
                assert entry["value"] == pytest.approx(value * scale, rel=1e-15)
                assert entry["lower"] == pytest.approx(lower * scale, rel=1e-15)
            else:
                assert entry["value"] is None       # NaN in the object, null in the file
    assert any(not d for d in analysis.run_fit[X].determined)   # a null was written


def test_datasheet_json_holds_the_rows(written, sheet):
    folder, _ = written
    doc = strict_loads((folder / "datasheet.json").read_text(encoding="utf-8"))
    assert doc["loop"] == LABEL
    assert doc["notes"] == list(sheet.notes)
    assert [row["key"] for row in doc["rows"]] == [row.key for row in sheet.rows]
    for entry, row in zip(doc["rows"], sheet.rows, strict=True):
        assert entry["unit"] == row.unit and entry["source"] == row.source
        if row.value is None:
            assert entry["value"] is None
        else:
            assert entry["value"] == pytest.approx(float(row.value), rel=1e-15)
    assert datasheet_document(sheet, LABEL)["rows"][0]["key"] == doc["rows"][0]["key"]
    coverage = {entry["key"]: entry["coverage"] for entry in doc["rows"]}
    assert coverage["arw_x"] == 0.95 and coverage["resolution_y"] == 0.683
    assert coverage["bandwidth_x"] is None
    # the rate response's -3 dB features, per axis
    response = doc["response"]
    assert response["domain"] == "digital"
    assert response["nutation_hz"] == pytest.approx(sheet.response.nutation_hz, rel=1e-15)
    for a, axis in enumerate("xy"):
        entry, edges = response["axes"][axis], sheet.response.edges[a]
        assert entry["bandwidth_hz"] == pytest.approx(edges.bandwidth_hz, rel=1e-15)
        assert entry["flat_to_hz"] == pytest.approx(edges.flat_to_hz, rel=1e-15)
        assert entry["bandwidth_bounded"] is False
        (notch,) = entry["notches"]
        assert notch["origin"] == "nutation"
        assert notch["width_hz"] == pytest.approx(notch["upper_hz"] - notch["lower_hz"],
                                                  rel=1e-12)
        assert notch["centre_hz"] == pytest.approx(edges.notches[0].centre_hz, rel=1e-15)
        assert notch["depth_db"] == pytest.approx(edges.notches[0].depth_db, rel=1e-15)
    # the anisotropic axes' notches differ
    assert response["axes"]["x"]["notches"][0]["depth_db"] != pytest.approx(
        response["axes"]["y"]["notches"][0]["depth_db"], rel=1e-3)


def test_figures_are_byte_identical_for_identical_runs(tmp_path, loop, written):
    """A second record with the same seed, written elsewhere: same bytes."""
    folder, _ = written
    again = _record(loop)
    write_noise_outputs(tmp_path, again, LABEL)
    for name in FIGURES + ["noise.json", "noise.md", "spectra.csv"]:
        assert (tmp_path / name).read_bytes() == (folder / name).read_bytes(), name


def test_figures_differ_for_another_label(analysis, written):
    """The bytes depend on what is drawn (so the check above can fail)."""
    folder, _ = written
    figure = allan_figure(analysis, LABEL + " (another)")
    assert figure_bytes(figure, "svg") != (folder / "allan.svg").read_bytes()
    same = allan_figure(analysis, LABEL)
    assert figure_bytes(same, "svg") == (folder / "allan.svg").read_bytes()


def _table(markdown: str, header_start: str) -> list[list[str]]:
    """The rows (cells stripped) of the Markdown table whose header starts so."""
    lines = markdown.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    assert set(lines[start + 1].replace("|", "").replace(" ", "")) <= set("-:")
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip("|").split("|")])
    return rows


def test_noise_markdown_tables(written, analysis):
    folder, _ = written
    text = (folder / "noise.md").read_text(encoding="utf-8")
    assert text.splitlines()[0] == f"# Noise of {LABEL}"
    sources = _table(text, "| source |")
    assert [row[0] for row in sources] == list(analysis.digital.sources) + ["**total**"]
    d = analysis.digital
    i = int(np.argmin(np.abs(np.log(d.frequency_hz))))
    assert float(sources[-1][1].strip("*")) == pytest.approx(d.rate_asd_dph(d.total)[i, X],
                                                             rel=1e-3)
    terms = _table(text, "| term |")
    assert [row[0] for row in terms] == [f"{IEEE952_UNITS[t][2]} ({t})" for t in TERMS]
    assert "| term | record | interval (95 %) |" in text
    n = dict(zip(TERMS, terms, strict=True))["N"]
    value, lower, upper, determined = analysis.run_fit[X].value("N")
    # N in deg/h sqrt(s) is the angle random walk N/60 in deg/sqrt(h)
    assert determined and float(n[1]) == pytest.approx(value / 60, rel=1e-3)
    assert float(n[3]) == pytest.approx(analysis.analytic_fit[X]["N"] / 60, rel=1e-3)
    assert n[4] == "deg/sqrt(h)"
    tones = _table(text, "| tone |")
    r = analysis.disturbances
    assert [row[0] for row in tones] == [t.name for t in r.disturbance_tones]
    assert "vibration" not in [row[0] for row in tones]     # the measurand: its own table
    for row, tone in zip(tones, r.disturbance_tones, strict=True):
        assert float(row[3]) == pytest.approx(np.max(tone.rate_equivalent_dph), rel=1e-3)
        assert float(row[5]) == pytest.approx(np.max(tone.tilt_rad), rel=1e-2)
        assert float(row[6]) == pytest.approx(tone.nutation_tilt_rad, rel=1e-2)
        assert float(row[7].rstrip(" %")) == pytest.approx(100 * tone.nutation_tilt_share,
                                                           rel=1e-2)
        assert row[4] == "neither" if tone.rings_through is None else \
            row[4].startswith(("O's nutation pole (", "the loop's nutation mode ("))
    # both nutation poles named with their frequency and damping, as mesg stability has
    assert (f"- the loop's nutation mode (in the feedback): {r.nutation.frequency_hz:.5g} Hz, "
            f"damping {r.nutation.damping:.4g}") in text
    assert (f"- O's nutation pole (the free rotor's): {r.outer_nutation.frequency_hz:.5g} Hz, "
            f"damping {r.outer_nutation.damping:.4g}; outside the feedback") in text
    (vibration,) = _table(text, "| input |")
    vib = r.rate_inputs[0]
    assert vibration[0] == "vibration (about x)"
    assert float(vibration[3]) == pytest.approx(vib.rate_equivalent_dph[X] / 3600, rel=1e-3)
    assert float(vibration[4]) == pytest.approx(vib.reading_gain, rel=1e-4)
    assert float(vibration[6]) == pytest.approx(vib.rate_equivalent_dph[1 - X], rel=1e-3)
    assert "a rate input (the measurand)" in text


def test_noise_json_holds_the_tones_and_the_two_poles(written, analysis):
    folder, _ = written
    doc = strict_loads((folder / "noise.json").read_text(encoding="utf-8"))["disturbances"]
    r = analysis.disturbances
    assert doc["loop_nutation_mode"] == {"name": "the loop's nutation mode",
                                         "frequency_hz": pytest.approx(r.nutation_hz),
                                         "damping": pytest.approx(r.nutation_damping),
                                         "in_feedback": True}
    assert doc["outer_nutation_pole"]["in_feedback"] is False
    assert doc["outer_nutation_pole"]["damping"] == pytest.approx(r.outer_nutation.damping)
    assert [t["name"] for t in doc["tones"]] == [t.name for t in r.disturbance_tones]
    assert [t["name"] for t in doc["rate_inputs"]] == ["vibration"]
    for entry, tone in zip(doc["tones"], r.disturbance_tones, strict=True):
        term = entry["loop_nutation_mode"]
        assert term["tilt_term_rad"] == pytest.approx(tone.nutation.tilt_rad.tolist())
        assert term["tilt_share"] == pytest.approx(tone.nutation.tilt_share.tolist())
        assert entry["outer_nutation_pole"]["rate_out_share"] == pytest.approx(
            tone.outer.rate_out_share.tolist())
        assert entry["rings_through"] == tone.rings_through
    assert doc["rate_inputs"][0]["reading_gain"] == pytest.approx(r.rate_inputs[0].reading_gain)
    assert "cancel" in doc["definitions"]["share"]


def test_tone_lines_of_a_loop_without_o():
    """The inner loop has no O: no outer pole is named, no tone rings through one, and the
    vibration still has its own table."""
    from mesg.noise.disturbances import disturbance_responses
    from mesg.noise.report import _disturbance_lines
    from mesg.noise.sources import Disturbances

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inner = Loop.build(params_from_mapping(ANISOTROPIC), LoopOptions("inner"))
    r = disturbance_responses(inner, Disturbances())
    text = "\n".join(_disturbance_lines(r))
    assert "- no outer decoupler O: the rate output has no pole outside the feedback" in text
    assert "O's nutation pole" not in text.split("| tone |")[1].split("Rate output")[0]
    assert f"(in the feedback): {r.nutation.frequency_hz:.5g} Hz" in text
    assert [row[0] for row in _table(text, "| input |")] == ["vibration (about x)"]


@pytest.mark.parametrize("build", [rate_psd_figure, allan_figure, tilt_figure])
def test_legends_sit_below_the_axes(analysis, build):
    """Each figure's legend is under the axes: its box does not overlap the data area,
    and lies inside the figure (nothing cut off)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figure = build(analysis, LABEL)
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    renderer = canvas.get_renderer()
    (ax,) = figure.axes
    assert ax.get_legend() is None
    (legend,) = figure.legends
    box, data = legend.get_window_extent(renderer), ax.get_window_extent(renderer)
    assert box.y1 < data.y0          # below the data area, with nothing overlapping
    assert not box.overlaps(data)
    assert ax.xaxis.label.get_window_extent(renderer).y0 > box.y1   # and below the label
    page = figure.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0


def test_rate_psd_marks_both_nutation_poles_above_the_curves(analysis):
    figure = rate_psd_figure(analysis, LABEL)
    (ax,) = figure.axes
    r = analysis.disturbances
    marks = {line.get_label(): line for line in ax.get_lines() if line.get_marker() == "v"}
    for pole in (r.nutation, r.outer_nutation):
        (mark,) = [m for label, m in marks.items() if label.startswith(pole.name)]
        assert mark.get_xdata()[0] == pytest.approx(pole.frequency_hz)
    curves = [line for line in ax.get_lines() if line.get_marker() != "v"]
    top = max(np.max(line.get_ydata()) for line in curves)
    low, high = np.log10(ax.get_ylim())
    highest = (math.log10(top) - low) / (high - low)    # axes fraction
    assert all(m.get_ydata()[0] > highest for m in marks.values())


def test_no_label_repeats_its_term(written, analysis):
    """No doubled IEEE 952 label ("bias instability (IEEE 952 B) (B)") in noise.md,
    datasheet.md or the Allan legend."""
    folder, _ = written
    figure = allan_figure(analysis, LABEL)
    texts = [(folder / "noise.md").read_text(encoding="utf-8"),
             (folder / "datasheet.md").read_text(encoding="utf-8"),
             *[t.get_text() for t in figure.legends[0].get_texts()]]
    for text in texts:
        for line in text.splitlines():
            for term in TERMS:
                assert len(re.findall(rf"\({term}\)|952 {term}\)", line)) <= 1, line


def test_datasheet_markdown_has_a_row_per_figure(written, sheet):
    folder, _ = written
    text = (folder / "datasheet.md").read_text(encoding="utf-8")
    rows = _table(text, "| figure of merit |")
    assert [row[0] for row in rows] == [row.label for row in sheet.rows]
    by_label = {row[0]: row for row in rows}
    sf = sheet.row("scale_factor_y")
    assert float(by_label[sf.label][1]) == pytest.approx(sf.value, rel=1e-3)
    assert by_label[sf.label][4] == "mV/(deg/s)"
    rrw = sheet.row("rrw_x")
    if rrw.value is None:
        assert by_label[rrw.label][1] == "not determined"
        assert by_label[rrw.label][2] == f"< {rrw.upper:.3g} (95 %)"
    # every interval cell says its own coverage: the fit's 95 %, the Allan bars' 68.3 %
    assert "| interval (coverage) |" in text
    arw, resolution = sheet.row("arw_y"), sheet.row("resolution_x")
    assert by_label[arw.label][2] == f"{arw.lower:.3g} – {arw.upper:.3g} (95 %)"
    assert by_label[resolution.label][2] == \
        f"{resolution.lower:.3g} – {resolution.upper:.3g} (68.3 %)"
    for row in sheet.rows:
        cell = by_label[row.label][2]
        assert (cell == "") == (row.upper is None), row.key
        if cell:
            assert cell.endswith(f"({100 * row.coverage:.3g} %)"), (row.key, cell)
    assert "angle random walk N/60 deg/sqrt(h)" in text


def test_spectra_csv_columns(written, analysis):
    folder, _ = written
    rows = list(csv.reader(io.StringIO((folder / "spectra.csv").read_text(encoding="utf-8"))))
    head, body = rows[0], np.array(rows[1:], dtype=float)
    d, c = analysis.digital, analysis.continuous
    assert head[0] == "frequency_hz"
    assert head[1:1 + len(d.sources)] == [f"{n}_digital_dph_rthz_about_x" for n in d.sources]
    assert body.shape == (d.frequency_hz.size, len(head))
    assert np.allclose(body[:, 0], d.frequency_hz, rtol=1e-9)
    column = {name: body[:, k] for k, name in enumerate(head)}
    # "about x" is the rate about x, read on rate_out_y (SENSING)
    assert np.allclose(column["total_digital_dph_rthz_about_y"],
                       d.rate_asd_dph(d.total)[:, SENSING["y"]], rtol=1e-9)
    assert np.allclose(column["total_continuous_dph_rthz_about_x"],
                       c.rate_asd_dph(c.total)[:, X], rtol=1e-9)


def test_noise_outputs_of_an_unstable_loop_say_so():
    loop = Loop.build(mesg.load_params(), LoopOptions("inner", stiffness_comp=0.0,
                                                      inner="seed"))
    with pytest.raises(UnstableLoopError):   # refused unless asked for
        analyse_noise(loop, load_noise(), duration_s=None, rng=np.random.default_rng(0))
    analytic = analyse_noise(loop, load_noise(), duration_s=None, rng=np.random.default_rng(0),
                             allow_unstable=True)
    doc = noise_document(analytic, "unstable")
    assert doc["stability"]["digital"]["verdict"] == "unstable"
    strict_loads(dumps(doc))
    line = noise_markdown(analytic, "unstable").splitlines()[2]
    assert line.startswith("- digital loop:") and "unstable" in line
    assert "UNSTABLE" in allan_figure(analytic, "unstable").axes[0].get_title()
