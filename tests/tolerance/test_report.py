"""The report of a tolerance run (mesg.tolerance.report), written into its run folder.

One small run (2,048 samples, blocks of 256; anisotropy, a pick-off skew and a mount
misalignment; four requirements) and its report, built once per module:

* ``tolerance.json`` (strict JSON): the yield rows are the counts of the data, with
  their intervals; the stability counts, the ranking and the coupling table are the
  analysis's;
* the worst samples' files are parameter files the rest of mesg reads: ``load_params``
  gives exactly the sample's true plant (plant vector and pick-off skew, bit for bit);
  the loop rebuilt from the file (``Loop.build(load_params(worst), options,
  nominal=load_params(nominal.toml))``) gives, by ``closed_loop_frf``, the metric values
  the run recorded (to 1e-9 dB and 1e-9 %), and the ``mesg stability`` command in the
  file's header gives the run's largest pole real part;
* ``params_toml`` round-trips parameter sets exactly;
* report.md and report.html hold the yield table and the figures (the HTML embeds them as
  base64 PNG, with no external resource); the figures are valid PNG and SVG;
* a tiny run with unstable samples: -inf margins, fewer than five worst files (stale ones
  removed), the histogram counts.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
import shlex
import struct
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from support.cli import run

import mesg
from mesg.loop import Loop, closed_loop_frf
from mesg.params import params_from_mapping
from mesg.params.writing import params_toml
from mesg.tolerance.analysis import binomial_interval, sensitivity_ranking
from mesg.tolerance.metrics import design_for
from mesg.tolerance.report import WORST, write_tolerance_report
from mesg.tolerance.run import read_columns, run_tolerance
from mesg.tolerance.sampling import true_plants
from mesg.tolerance.sensitivity import coupling_sensitivities, dimension_spread
from mesg.tolerance.spec import design_options, spec_from_mapping

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SAMPLES = 2048
F = 1.0
SPEC = {
    "sampling": {"seed": 5, "block": 256},
    "parameters": {
        "Je": {"distribution": "normal", "sigma": 0.01, "axes": "each"},
        "Kv": {"distribution": "normal", "sigma": 0.02, "axes": "each"},
        "C": {"distribution": "lognormal", "sigma": 0.1},
        "pickoff_skew": {"distribution": "uniform", "low": -2e-3, "high": 2e-3},
        "misalignment": {"distribution": "normal", "sigma": 1e-3},
    },
    "correlations": {"Je.x:Je.y": 0.7},
    "requirements": [
        {"metric": "rate_coupling", "frequency_hz": F, "max": -50.0},
        {"metric": "position_attenuation", "frequency_hz": F, "min": 30.0},
        {"metric": "scale_factor", "frequency_hz": F, "within": 3.0},
        {"metric": "stable", "domain": "digital"},
    ],
}
FILES = {"histograms.png", "histograms.svg", "sensitivity.png", "sensitivity.svg",
         "tolerance.json", "report.md", "report.html", "nominal.toml",
         *(f"worst/worst-{i:02d}.toml" for i in range(1, WORST + 1))}


def strict_load(path: Path):
    def refuse(constant):
        raise AssertionError(f"{constant} in {path}")

    return json.loads(path.read_text(encoding="utf-8"), parse_constant=refuse)


@pytest.fixture(scope="module")
def report(tmp_path_factory, table1):
    """(spec, folder, data, written files, tolerance.json)."""
    spec = spec_from_mapping(SPEC, source="report spec")
    folder = tmp_path_factory.mktemp("report") / "run"
    result = run_tolerance(spec, table1, SAMPLES, folder)
    data = read_columns(result.folder)
    written = write_tolerance_report(spec, table1, data, result.folder, result.executor,
                                     result.seconds)
    return spec, Path(result.folder), data, written, strict_load(folder / "tolerance.json")


def test_the_report_files(report):
    spec, folder, _, written, doc = report
    assert {str(p.relative_to(folder)) for p in written} == FILES
    assert all(p.is_file() and p.stat().st_size > 0 for p in written)
    assert doc["samples"] == SAMPLES and doc["seed"] == 5 and doc["block"] == 256
    assert doc["digest"] == spec.digest() and doc["spec"] == "report spec"
    assert doc["executor"] == "in-process"
    assert [d["name"] for d in doc["dimensions"]] == list(spec.names)
    assert doc["dimensions"][-1] == {"name": "misalignment", "parameter": "misalignment",
                                     "relative": False,
                                     "distribution": "normal(sigma=0.001)"}


def test_yield_rows_are_the_counts_of_the_data(report):
    spec, _, data, _, doc = report
    rows = doc["yield"]
    assert [r["column"] for r in rows] == ["pass"] + [f"pass:{r.column}"
                                                      for r in spec.requirements]
    assert rows[0]["requirement"] == "all requirements"
    for row in rows:
        k = int(np.count_nonzero(data[row["column"]]))
        assert row["passes"] == k and row["samples"] == SAMPLES
        assert row["yield"] == k / SAMPLES
        assert row["wilson_95"] == list(binomial_interval(k, SAMPLES))
        assert row["clopper_pearson_95"] == list(binomial_interval(
            k, SAMPLES, method="clopper-pearson"))
    # all requirements: the AND of each
    both = np.logical_and.reduce([data[r["column"]] for r in rows[1:]])
    assert rows[0]["passes"] == int(np.count_nonzero(both))
    # the spec is not trivial: some samples fail
    assert 0 < rows[0]["passes"] < SAMPLES


def test_stability_counts_ranking_and_quantiles(report, table1):
    spec, _, data, _, doc = report
    for domain in ("continuous", "digital"):
        codes = data[f"stability_{domain}"]
        assert doc["stability"][domain] == {
            "stable": int(np.sum(codes == 0)), "marginal": int(np.sum(codes == 1)),
            "unstable": int(np.sum(codes == 2))}
    ranking, rows = sensitivity_ranking(spec, data)
    assert doc["ranking"] == ranking
    # one per (dimension, requirement), then one per dimension on the overall verdict
    assert len(doc["sensitivities"]) == len(rows) == len(spec.names) * (len(spec.requirements)
                                                                       + 1)
    q = doc["quantiles_of_stable_samples"]["rate_coupling_db@1Hz"]
    values = data["rate_coupling_db@1Hz"][data["stability_continuous"] == 0]
    assert q["min"] == values.min() and q["max"] == values.max()
    assert q["median"] == pytest.approx(np.median(values), rel=1e-12)
    assert "stable_digital" not in doc["quantiles_of_stable_samples"]


def test_the_coupling_table(report, table1):
    """One row per dimension and frequency: |slope| of each ratio and the coupling at one
    spread, 20 log10 |r0 + sigma S|; the misalignment's rate slopes are 1 to O(|r0|^2)
    (1 - 5e-6 at 1 Hz)."""
    spec, _, _, _, doc = report
    cs = coupling_sensitivities(spec, design_for(spec, table1), table1)
    spread = dimension_spread(spec)
    rows = doc["coupling_sensitivities"]
    assert [(r["dimension"], r["frequency_hz"]) for r in rows] == [(n, F) for n in spec.names]
    for d, row in enumerate(rows):
        assert row["spread"] == spread[d]
        for k, path in enumerate(cs.paths):
            assert row[path]["slope_abs"] == abs(cs.slopes[d, 0, k])
            assert row[path]["db_at_one_spread"] == pytest.approx(
                20 * math.log10(abs(cs.nominal[0, k] + spread[d] * cs.slopes[d, 0, k])),
                abs=1e-12)
            nominal_db = 20 * math.log10(abs(cs.nominal[0, k]))
            assert row[path]["nominal_db"] == pytest.approx(nominal_db, abs=1e-12)
            assert row[path]["nominal_at_floor"] == (abs(nominal_db) >= 250)
            assert row[path]["floor_bound_db"] == -250
            if not (row[path]["nominal_at_floor"] or row[path]["at_floor"]):
                assert row[path]["change_db"] == pytest.approx(
                    row[path]["db_at_one_spread"] - nominal_db, abs=1e-12)
    mis = rows[spec.names.index("misalignment")]
    assert mis["rate x"]["slope_abs"] == pytest.approx(1.0, abs=1e-4)
    assert mis["rate y"]["slope_abs"] == pytest.approx(1.0, abs=1e-4)
    assert spread[spec.names.index("pickoff_skew")] == pytest.approx(4e-3 / math.sqrt(12))


def test_coupling_cells_name_the_floor():
    """An exact decoupling reads as one, never as -271.4 dB from a slope of 4e-31 (the
    full loop's position couplings under the damped D sit at the floor)."""
    from mesg.tolerance.report import _coupling_cell

    def cell(nominal_db, value_db, change_db_or_none, slope, *, change_floor=False):
        return {"slope_abs": slope, "nominal_db": nominal_db,
                "nominal_at_floor": nominal_db is None or abs(nominal_db) >= 250,
                "db_at_one_spread": value_db,
                "at_floor": value_db is None or abs(value_db) >= 250,
                "change_at_floor": change_floor, "change_db": change_db_or_none,
                "floor_bound_db": -250}

    assert _coupling_cell(cell(-267.9, -271.4, None, 4.17e-31, change_floor=True)) == (
        "exact (≤ −250 dB), unchanged")
    assert _coupling_cell(cell(-78.4, -78.4, 0.0, 8e-22, change_floor=True)) == (
        "-78.4 dB, unchanged (change ≤ −250 dB)")
    assert _coupling_cell(cell(-267.6, -140.2, None, 4.9e-6)) == (
        "slope 4.9e-06; -140.2 dB (exact at the nominal set)")
    assert _coupling_cell(cell(-60.2, -60.0, 0.2, 0.00174)) == (
        "slope 0.00174; -60.0 dB (+0.20 dB from -60.2)")


def test_the_worst_samples(report):
    spec, _, data, _, doc = report
    worst = doc["worst"]
    assert [w["rank"] for w in worst] == list(range(1, WORST + 1))
    order = np.lexsort((data["sample"], data["worst_margin"]))[:WORST]
    assert [w["sample"] for w in worst] == data["sample"][order].tolist()
    margins = [w["worst_margin"] for w in worst]
    assert margins == sorted(margins) and margins[0] == data["worst_margin"].min()
    for w in worst:
        i = int(np.flatnonzero(data["sample"] == w["sample"])[0])
        assert w["deviations"] == {n: data[f"x:{n}"][i] for n in spec.names}
        assert w["passes"] == {r.column: bool(data[f"pass:{r.column}"][i])
                               for r in spec.requirements}
        assert w["metrics"]["rate_coupling_db@1Hz"] == data["rate_coupling_db@1Hz"][i]
        assert w["metrics"]["stable_digital"] == "stable"
        assert w["file"] == f"worst/worst-{w['rank']:02d}.toml"


# Je drawn alone can give Jz > Je_x + Je_y: the loader's warning (docs/tolerance.md)
@pytest.mark.filterwarnings("ignore:.*no rigid body allows")
def test_worst_files_are_the_samples_true_sets(report, table1):
    """load_params of each worst file: exactly the sample's true plant vector and pick-off
    skew (the nominal skew plus the deviation), every other value the nominal set's."""
    spec, folder, data, _, doc = report
    for w in doc["worst"]:
        i = int(np.flatnonzero(data["sample"] == w["sample"])[0])
        x = np.array([[data[f"x:{n}"][i] for n in spec.names]])
        plants = true_plants(spec, table1, x)
        loaded = mesg.load_params(folder / w["file"])
        np.testing.assert_array_equal(loaded.plant_vector(), plants.vectors[0])
        assert loaded.electronics.pickoff_skew_rad == plants.skew_rad[0] != 0.0
        assert loaded.controller == table1.controller
        assert loaded.rotor.Jz == table1.rotor.Jz
        assert loaded.rotor.spin_rpm == table1.rotor.spin_rpm
        text = (folder / w["file"]).read_text(encoding="utf-8")
        assert f"Sample {w['sample']} of the tolerance run report spec" in text
        assert "Mount misalignment" in text  # not a parameter: said in the header
    nominal = mesg.load_params(folder / "nominal.toml")
    assert (nominal.rotor, nominal.electronics, nominal.controller) == (
        table1.rotor, table1.electronics, table1.controller)


def _rotation(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


@pytest.mark.filterwarnings("ignore:.*no rigid body allows")
def test_the_worst_loops_rebuilt_from_their_files_give_the_recorded_metrics(report):
    """The worst case as a parameter file the rest of mesg reads: its loop (the spec's
    options, the design from nominal.toml) by closed_loop_frf gives the run's position
    attenuation, rate coupling (the rate input rotated by the sample's misalignment) and
    scale factor (against the nominal loop's own) at 1 Hz."""
    spec, folder, data, _, doc = report
    options, _ = design_options(spec.design)
    nominal = mesg.load_params(folder / "nominal.toml")
    f = np.array([F])
    own = closed_loop_frf(Loop.build(nominal, options), f).data[0]
    reference = np.abs([own[5, 0], own[4, 1]])  # rate_x -> rate_out_y, rate_y -> rate_out_x
    for w in doc["worst"]:
        i = int(np.flatnonzero(data["sample"] == w["sample"])[0])
        loop = Loop.build(mesg.load_params(folder / w["file"]), options, nominal=nominal)
        full = closed_loop_frf(loop, f).data[0]
        plain = closed_loop_frf(loop.with_options(configuration="stiffness"), f).data[0]
        with_d, without_d = full[0:2, 2:4], plain[0:2, 2:4]
        attenuation = 20 * math.log10(min(abs(without_d[1, 0] / with_d[1, 0]),
                                          abs(without_d[0, 1] / with_d[0, 1])))
        rate = full[4:6, 0:2] @ _rotation(w["deviations"]["misalignment"])
        coupling = 20 * math.log10(max(abs(rate[0, 0] / rate[1, 0]),
                                       abs(rate[1, 1] / rate[0, 1])))
        sf = 100 * (np.abs([rate[1, 0], rate[0, 1]]) / reference - 1)
        farther = sf[np.argmax(np.abs(sf))]
        assert attenuation == pytest.approx(data["position_attenuation_db@1Hz"][i], abs=1e-9)
        assert attenuation == pytest.approx(w["metrics"]["position_attenuation_db@1Hz"],
                                            abs=1e-9)
        assert coupling == pytest.approx(data["rate_coupling_db@1Hz"][i], abs=1e-9)
        assert farther == pytest.approx(data["scale_factor_pct@1Hz"][i], abs=1e-9)
    # the worst one misses its requirement by its worst margin
    first = doc["worst"][0]
    assert first["worst_margin"] < 0 and not all(first["passes"].values())


def test_the_header_command_rebuilds_the_loop(report, capsys, monkeypatch):
    """The file's header names the mesg stability command of the sample's loop; run from
    the run folder, it gives the loop the run evaluated: stable, with the run's largest
    pole real part (the batch leaves out O, whose poles lie further left here)."""
    _, folder, data, _, doc = report
    w = doc["worst"][0]
    text = (folder / w["file"]).read_text(encoding="utf-8")
    line = next(t for t in text.splitlines() if t.startswith("# Its loop: "))
    words = shlex.split(line.removeprefix("# Its loop: "))
    assert words[:2] == ["mesg", "stability"]
    assert words[2:4] == ["--params", w["file"]] and "--nominal" in words
    monkeypatch.chdir(folder)
    code, out, err = run(capsys, *words[1:], "--format", "json")
    assert code == 0, err
    summary = json.loads(out)
    i = int(np.flatnonzero(data["sample"] == w["sample"])[0])
    assert summary["verdict"] == "stable"
    if "--domain" in words:  # a digital requirement: the DSP loop's own measure
        assert words[words.index("--domain") + 1] == "digital"
        assert summary["max_abs_z"] == pytest.approx(data["max_abs_z"][i], rel=1e-12)
    else:
        assert summary["max_real_rad_s"] == pytest.approx(data["max_real"][i], rel=1e-9)


# -- params_toml ------------------------------------------------------------------------

def _round_trip(tmp_path: Path, params, header: str = "a header"):
    path = tmp_path / "set.toml"
    path.write_text(params_toml(params, header), encoding="utf-8")
    return mesg.load_params(path)


def test_params_toml_round_trips_table1(tmp_path, table1):
    back = _round_trip(tmp_path, table1, 'Table 1\nwith "quotes", \\ and\n\nan empty line')
    assert (back.rotor, back.electronics, back.controller) == (
        table1.rotor, table1.electronics, table1.controller)
    np.testing.assert_array_equal(back.plant_vector(), table1.plant_vector())
    text = params_toml(table1, "one\ntwo")
    assert text.startswith("# one\n# two\n\n[rotor]\n")
    assert "pickoff_skew_rad = 0.0" in text  # always stated


def test_params_toml_round_trips_other_sets(tmp_path):
    """Anisotropic values that are not short decimals, a resolved H that is not
    Jz omega, a pick-off skew, the anti-alias filter, the rotor's geometry, an explicit
    controller."""
    odd = params_from_mapping({
        "rotor": {"Je": [7.1e-13 / 1.1, 7.3e-13 / 1.05], "Jz": 1.1e-12, "C": [4e-11 / 3, 4.4e-11],
                  "H": 1.8e-9 / 7, "gap_m": 1e-6, "radius_m": 1e-3},
        "electronics": {"Kv": [1.9e-9, 2e-9 / 3], "pickoff_skew_rad": 0.01 / 3,
                        "antialias_hz": 5000.0, "Kn": [3.3e-6, 3.4e-6]},
    })
    explicit = params_from_mapping({"controller": {"num": [1.0 / 3, 2.0],
                                                   "den": [1.0, 3.0 / 7, 5.0]}})
    for params in (odd, explicit):
        back = _round_trip(tmp_path, params)
        assert (back.rotor, back.electronics, back.controller) == (
            params.rotor, params.electronics, params.controller)


# -- report.md, report.html, the figures ------------------------------------------------

def _yield_cells(doc) -> list[list[str]]:
    out = []
    for r in doc["yield"]:
        lo, hi = r["wilson_95"]
        c_lo, c_hi = r["clopper_pearson_95"]
        out.append([r["requirement"], f"{r['passes']}/{r['samples']}",
                    f"{100 * r['yield']:.2f} %", f"{100 * lo:.2f} – {100 * hi:.2f} %",
                    f"{100 * c_lo:.2f} – {100 * c_hi:.2f} %"])
    return out


def test_report_md_holds_the_yield_table_and_the_figures(report):
    _, folder, _, _, doc = report
    text = (folder / "report.md").read_text(encoding="utf-8")
    assert text.startswith("# mesg tolerance analysis\n")
    assert "| requirement | passes | yield | Wilson | Clopper-Pearson |" in text
    for cells in _yield_cells(doc):
        assert "| " + " | ".join(cells) + " |" in text, cells
    for name in ("histograms.png", "sensitivity.png"):
        assert f"]({name})" in text and (folder / name).is_file()
    for w in doc["worst"]:
        assert w["file"] in text
    assert f"{SAMPLES} samples, seed 5" in text


def test_report_html_is_self_contained(report):
    _, folder, _, _, doc = report
    text = (folder / "report.html").read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    for cells in _yield_cells(doc):
        row = "".join(f"<td>{html.escape(c)}</td>" for c in cells)
        assert f"<tr>{row}</tr>" in text, cells
    # every resource is inline: no external src or href, no script or stylesheet link
    sources = re.findall(r"""(?:src|href)\s*=\s*['"]([^'"]*)['"]""", text)
    assert len(sources) == 2 and all(s.startswith("data:image/png;base64,") for s in sources)
    assert "http" not in "".join(sources) and "<script" not in text and "<link" not in text
    assert not re.search(r"url\(", text)
    # the embedded images are the figure files
    embedded = [base64.b64decode(s.removeprefix("data:image/png;base64,")) for s in sources]
    assert embedded == [(folder / "histograms.png").read_bytes(),
                        (folder / "sensitivity.png").read_bytes()]


@pytest.mark.parametrize("name", ["histograms", "sensitivity"])
def test_the_figures_are_valid_png_and_svg(report, name):
    _, folder, _, _, _ = report
    png = (folder / f"{name}.png").read_bytes()
    assert png.startswith(PNG_SIGNATURE) and png[12:16] == b"IHDR"
    width, height = struct.unpack(">II", png[16:24])
    assert width > 300 and height > 200
    assert png.endswith(b"IEND\xaeB`\x82")
    import matplotlib.image

    pixels = matplotlib.image.imread(folder / f"{name}.png")
    assert pixels.shape[:2] == (height, width)
    assert pixels.std() > 0.01  # something is drawn
    root = ET.fromstring((folder / f"{name}.svg").read_bytes())
    assert root.tag == "{http://www.w3.org/2000/svg}svg"
    assert len(list(root.iter())) > 50


# -- a tiny run: unstable samples, fewer worst files ------------------------------------

def test_a_tiny_run_with_unstable_samples(tmp_path, table1):
    """3 samples with Kn up to 4x nominal: one unstable (continuous and digital) sample,
    first among the worst with margin -inf (null in the JSON, "-inf" in the Markdown);
    three worst files, a stale fourth and fifth removed; no sampled sensitivity (fewer
    than 100 samples) shown as a dash."""
    spec = spec_from_mapping({
        "sampling": {"seed": 7, "block": 64},
        "parameters": {"Kn": {"distribution": "uniform", "low": -0.5, "high": 3.0},
                       "Je": {"distribution": "normal", "sigma": 0.01}},
        "requirements": [{"metric": "rate_coupling", "frequency_hz": 1.0, "max": -50.0},
                         {"metric": "stable", "domain": "digital"}]})
    folder = tmp_path / "run"
    run_tolerance(spec, table1, 3, folder)
    (folder / "worst").mkdir()
    for stale in ("worst-04.toml", "worst-05.toml"):
        (folder / "worst" / stale).write_text("stale", encoding="utf-8")
    data = read_columns(folder)
    unstable = data["stability_continuous"] != 0
    assert unstable.sum() == 1
    write_tolerance_report(spec, table1, data, folder, "in-process", 0.0)
    assert sorted(p.name for p in (folder / "worst").iterdir()) == [
        "worst-01.toml", "worst-02.toml", "worst-03.toml"]
    doc = strict_load(folder / "tolerance.json")
    first = doc["worst"][0]
    assert first["sample"] == int(data["sample"][unstable][0])
    assert first["worst_margin"] is None  # -inf
    assert first["metrics"]["stable_digital"] == "unstable"
    assert all(w["worst_margin"] is not None for w in doc["worst"][1:])
    assert doc["stability"]["continuous"] == {"stable": 2, "marginal": 0, "unstable": 1}
    assert all(s["first_order_index"] is None for s in doc["sensitivities"])
    # the frequency requirement's sensitivities use the 2 stable samples only
    assert [s["samples"] for s in doc["sensitivities"][:2]] == [2, 2]
    text = (folder / "report.md").read_text(encoding="utf-8")
    row = next(line for line in text.splitlines()
               if line.startswith("| 1 | " + str(first["sample"]) + " | "))
    assert " | -inf | " in row  # its margin: the limiting requirement's loop is unstable
    assert "| Kn | — | — |" in text
    assert "1 unstable" in text
    # the unstable sample's file is still a parameter set mesg reads
    loaded = mesg.load_params(folder / "worst" / "worst-01.toml")
    assert loaded.electronics.Kn[0] > 2.0 * table1.electronics.Kn[0]


# -- margin requirements: no frequency, a domain ----------------------------------------

@pytest.fixture(scope="module")
def margin_report(tmp_path_factory, table1):
    """Kv from 0.5x to 5x nominal (about half the DSP loops unstable); requirements: the
    DSP loop's gain margin and the continuous loop's phase margin at the DAC."""
    spec = spec_from_mapping({
        "sampling": {"seed": 3, "block": 256},
        "parameters": {"Kv": {"distribution": "uniform", "low": -0.5, "high": 4.0}},
        "requirements": [{"metric": "gain_margin", "domain": "digital", "min": 3.0},
                         {"metric": "phase_margin", "domain": "continuous", "min": 20.0}]})
    folder = tmp_path_factory.mktemp("margins") / "run"
    run_tolerance(spec, table1, 256, folder)
    data = read_columns(folder)
    write_tolerance_report(spec, table1, data, folder, "in-process", 0.0)
    return spec, folder, data, strict_load(folder / "tolerance.json")


def test_a_report_of_margin_requirements(margin_report):
    """No requirement frequency: no coupling rows; the labels name the domain; the yield
    rows are the data's counts."""
    spec, folder, data, doc = margin_report
    assert doc["coupling_sensitivities"] == []
    labels = [r["requirement"] for r in doc["yield"][1:]]
    assert labels == ["gain_margin at the DAC (digital) >= 3 dB",
                      "phase_margin at the DAC (continuous) >= 20 deg"]
    for row in doc["yield"]:
        assert row["passes"] == int(np.count_nonzero(data[row["column"]]))
    text = (folder / "report.md").read_text(encoding="utf-8")
    assert "| gain_margin at the DAC (digital) >= 3 dB | " in text
    unstable = int(np.sum(data["stability_digital"] == 2))
    assert doc["stability"]["digital"]["unstable"] == unstable > 0
    q = doc["quantiles_of_stable_samples"]["phase_margin_deg_continuous"]
    assert q["min"] == data["phase_margin_deg_continuous"].min()  # all continuous stable


def test_margin_quantiles_are_of_loops_stable_in_their_domain(margin_report):
    _, _, data, doc = margin_report
    stable = data["stability_digital"] == 0
    q = doc["quantiles_of_stable_samples"]["gain_margin_db_digital"]
    assert q["min"] == data["gain_margin_db_digital"][stable].min()


@pytest.mark.parametrize(("fraction", "text"), [
    (0.758, "75.80 %"), (1.0, "100.00 %"), (0.0, "0.00 %"),
    (29999 / 30000, "99.997 %"), (1 / 30000, "0.003 %"), (0.99999999, "99.999999 %"),
    (1 - 1e-12, "99.9999999999 %"),
])
def test_percent_keeps_a_near_certain_yield_apart_from_100(fraction, text):
    from mesg.tolerance.report import percent

    assert percent(fraction) == text
