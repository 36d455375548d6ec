"""The reproduction's files: ``mesg reproduce`` end to end, and the figures of
:mod:`mesg.plots`.

The command runs twice per module into the same folder, first with ``--quiet`` and then
without, which gives the progress lines, the quiet run's silence and the rerun's
byte-identity. Both runs render the session's Table 1 reproduction
(``table1_reproduction``, conftest.py) instead of computing it again: the command's
own analysis on another parameter file runs in ``test_other_gyro.py``.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import re
import struct
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.image
import pytest
from matplotlib.figure import Figure

import mesg
from mesg.claims import FLOOR_DB, NOT_EVIDENCE
from mesg.cli import main
from mesg.io.atomic import MARKER
from mesg.plots import FIGURES

NAMES = [name for name, _ in FIGURES]
REQUIRED_IDS = [
    "H", "lambda", "Kc", "nutation_hz", "scale_factor_mv_per_dps", "range_dps",
    "stiffness_increase_pct", "closed_loop_flatness_db", "resonance_peak_db_c1",
    "resonance_peak_db_c2", "resonance_peak_db_c3",
    *(f"coupling_1hz_db_{c}_{m}" for c in ("plain", "kc_only", "inner", "full")
      for m in ("paper", "rigid_body")),
    "coupling_1hz_db_full_rigid_body_rigid_outer", "position_attenuation_1hz_db",
    "position_attenuation_10hz_db", "outer_attenuation_10hz_db",
]
CLAIM_FIELDS = {"id": str, "description": str, "seed_value": (float, type(None)),
                "value": (float, type(None)), "unit": str, "at_floor": bool,
                "floor_bound_db": (float, type(None)), "where": str, "model": str,
                "note": str, "verdict": str, "evidence": bool, "stability": list}
FORMULATION_ONLY = {"H", "lambda", "Kc", "nutation_hz", "negative_stiffness_hz",
                    "open_loop_growth_per_s", "open_loop_whirl_hz"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _cli(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(list(args))
    return status, out.getvalue(), err.getvalue()


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.name != MARKER}


@pytest.fixture(scope="module")
def runs(tmp_path_factory, table1_reproduction):
    import mesg.reproduction

    table1 = mesg.load_params().to_mapping()
    calls = []

    def session_reproduction(params, pool=None, progress=None):  # computed once per session
        assert params.to_mapping() == table1
        calls.append(params)
        return table1_reproduction

    folder = tmp_path_factory.mktemp("reproduce") / "rep"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(mesg.reproduction, "reproduce", session_reproduction)
        quiet = _cli("reproduce", "--out", str(folder), "--quiet")
        first = _snapshot(folder)
        # the figures rendered in this process, the first time by the worker processes:
        # the same bytes (test_rerun_gives_identical_bytes)
        loud = _cli("reproduce", "--out", str(folder), "--jobs", "1")
    return {"folder": folder, "quiet": quiet, "loud": loud, "first": first,
            "second": _snapshot(folder), "calls": calls}


@pytest.fixture(scope="module")
def folder(runs) -> Path:
    return runs["folder"]


@pytest.fixture(scope="module")
def summary(folder) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def rep(table1_reproduction):
    return table1_reproduction


# --- the command ----------------------------------------------------------------------


def test_quiet_run_succeeds_silently(runs):
    status, out, err = runs["quiet"]
    assert (status, out, err) == (0, "", "")
    assert len(runs["calls"]) == 2  # the command ran the (session's) analysis each time


def test_progress_lines_without_quiet(runs):
    status, out, err = runs["loud"]
    assert status == 0 and out == ""
    lines = err.splitlines()
    assert len(lines) >= 3
    assert all(line.startswith("mesg: ") for line in lines), lines
    assert not any("warning" in line or "error" in line for line in lines), lines


def test_every_file_is_written(runs):
    expected = {f"{n}.{ext}" for n in NAMES for ext in ("png", "svg")}
    expected |= {"summary.json", "report.md", "report.html"}
    assert set(runs["first"]) == expected
    assert set(runs["second"]) == expected  # and no temporary file left behind


def test_rerun_gives_identical_summary(runs):
    assert runs["second"]["summary.json"] == runs["first"]["summary.json"]


def test_rerun_gives_identical_png_and_reports(runs):
    for name in ["report.md", "report.html", *(f"{n}.png" for n in NAMES)]:
        assert runs["second"][name] == runs["first"][name], name


def test_rerun_gives_identical_svg(runs):
    for name in NAMES:
        assert runs["second"][f"{name}.svg"] == runs["first"][f"{name}.svg"], name


def test_missing_parent_folder_fails_with_one_line(tmp_path):
    target = tmp_path / "missing" / "rep"
    status, out, err = _cli("reproduce", "--out", str(target), "--quiet")
    assert status == 1 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and err.endswith("\n"), err
    assert lines[0].startswith("mesg: error: ") and str(tmp_path / "missing") in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "missing").exists()


# --- figure files ---------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_png_parses(folder, name):
    data = (folder / f"{name}.png").read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert width > 0 and height > 0
    image = matplotlib.image.imread(folder / f"{name}.png")
    assert image.shape[:2] == (height, width)


@pytest.mark.parametrize("name", NAMES)
def test_svg_parses(folder, name):
    root = ET.parse(folder / f"{name}.svg").getroot()
    assert root.tag.endswith("svg")


# --- summary.json ---------------------------------------------------------------------


def test_summary_schema(summary):
    assert {"claims", "parameters", "controller", "version"} <= set(summary)
    assert summary["version"] == mesg.__version__
    assert isinstance(summary["parameters"], dict) and isinstance(summary["controller"], dict)
    assert summary["claims"]
    for claim in summary["claims"]:
        assert set(claim) == set(CLAIM_FIELDS), claim
        for key, kind in CLAIM_FIELDS.items():
            assert isinstance(claim[key], kind), (claim["id"], key, claim[key])
            assert isinstance(claim[key], bool) == (key in ("evidence", "at_floor")), \
                (claim["id"], key)
        assert claim["value"] is not None or not claim["evidence"], claim["id"]
        assert claim["model"] in ("paper", "rigid-body", "both"), claim["id"]
        assert claim["verdict"] in ("none", "stable", "marginal", "unstable"), claim["id"]
        assert claim["evidence"] == (claim["verdict"] != "unstable"), claim["id"]
        assert (claim["stability"] == []) == (claim["id"] in FORMULATION_ONLY), claim["id"]
        for status in claim["stability"]:
            assert status["domain"] in ("continuous", "digital"), claim["id"]
            assert status["verdict"] in ("stable", "marginal", "unstable"), claim["id"]
            growth = "max_abs_z" if status["domain"] == "digital" else "max_real_rad_s"
            assert isinstance(status[growth], float), claim["id"]
    ids = [c["id"] for c in summary["claims"]]
    assert len(ids) == len(set(ids))
    assert set(REQUIRED_IDS) <= set(ids)


def test_summary_flags_floor_values_with_their_bound(summary):
    by_id = {c["id"]: c for c in summary["claims"]}
    # exact decouplings of the continuous model: a coupling below, an attenuation above
    coupling, attenuation = (by_id["coupling_1hz_db_full_paper"],
                             by_id["position_attenuation_1hz_db"])
    assert coupling["at_floor"] and coupling["floor_bound_db"] == -FLOOR_DB
    assert coupling["value"] <= -FLOOR_DB
    assert attenuation["at_floor"] and attenuation["floor_bound_db"] == FLOOR_DB
    # a finite figure is no floor, whatever its size
    for name in ("coupling_1hz_db_inner_paper", "digital_coupling_1hz_db_full_paper_no_prewarp",
                 "nutation_hz"):
        assert by_id[name]["at_floor"] is False and by_id[name]["floor_bound_db"] is None
    flagged = {c["id"] for c in summary["claims"] if c["at_floor"]}
    assert flagged == {c["id"] for c in summary["claims"] if c["unit"] == "dB"
                       and c["value"] is not None and abs(c["value"]) >= FLOOR_DB}
    assert len(flagged) >= 4


def test_summary_matches_the_analysis(summary, rep):
    assert [c["id"] for c in summary["claims"]] == [c.id for c in rep.claims]
    for entry, claim in zip(summary["claims"], rep.claims, strict=True):
        assert entry["value"] == claim.value, claim.id
        assert entry["seed_value"] == claim.seed_value, claim.id
        assert entry["verdict"] == claim.verdict and entry["evidence"] == claim.evidence
        assert [s["verdict"] for s in entry["stability"]] == [s.verdict
                                                              for s in claim.stability]
    assert summary["parameters"] == json.loads(json.dumps(mesg.load_params().to_mapping()))


def test_summary_stiffness_note_names_the_reference_frequency(summary):
    ref = mesg.load_params().controller.stiffness_ref_hz
    claim = next(c for c in summary["claims"] if c["id"] == "stiffness_increase_pct")
    quoted = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?)\s*Hz", claim["note"])]
    assert any(x == pytest.approx(ref, rel=1e-3) for x in quoted), claim["note"]


# --- report.html and report.md --------------------------------------------------------


class _Tables(HTMLParser):
    """Text of every table cell, per table and row."""

    def __init__(self):
        super().__init__()
        self.tables: list[list[list[str]]] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        if tag == "table":
            self.tables.append([])
        elif tag == "tr" and self.tables:
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


@pytest.fixture(scope="module")
def html_text(folder) -> str:
    return (folder / "report.html").read_text(encoding="utf-8")


_SCRIPT = re.compile(r"<script\b([^>]*)>(.*?)</script>", flags=re.IGNORECASE | re.DOTALL)


def test_html_is_self_contained(html_text):
    """No script, style or image from elsewhere: the one script bundle is plotly.js (its
    source holds URL strings it never loads; tests/report/test_browser.py checks that
    the page fetches nothing), every other reference is data: or an anchor."""
    scripts = _SCRIPT.findall(html_text)
    assert all(not re.search(r"\ssrc\s*=", attrs, flags=re.IGNORECASE) for attrs, _ in scripts)
    bundles = [body for _, body in scripts if re.match(r"/\*\*\s*\* plotly\.js v", body)]
    assert len(bundles) == 1
    for _, body in scripts:
        assert body is bundles[0] or "http" not in body.lower()
    markup = _SCRIPT.sub("<script></script>", html_text)
    references = re.findall(r"""\b(?:src|href)\s*=\s*["']?([^"'\s>]*)""", markup,
                            flags=re.IGNORECASE)
    assert references
    for ref in references:
        assert ref.startswith(("data:", "#")), ref[:80]
    without_data = re.sub(r"data:[^\"'\s>]*", "data:", markup)
    assert "http" not in without_data.lower()
    assert "<link" not in markup.lower()


def test_html_embeds_every_figure(html_text, folder):
    embedded = re.findall(
        r"""<img\b[^>]*\bsrc\s*=\s*["']data:image/png;base64,([A-Za-z0-9+/=]+)["']""",
        html_text)
    assert len(embedded) == len(NAMES)
    decoded = [base64.b64decode(data, validate=True) for data in embedded]
    assert all(png[:8] == PNG_SIGNATURE for png in decoded)
    assert decoded == [(folder / f"{name}.png").read_bytes() for name in NAMES]


def test_html_claims_table(html_text, summary):
    parser = _Tables()
    parser.feed(html_text)
    ids = [c["id"] for c in summary["claims"]]
    table = next(t for t in parser.tables if t and t[0] and t[0][0] == "id")
    assert [row[0] for row in table[1:]] == ids


def test_markdown_references_figures_and_claims(folder, summary):
    text = (folder / "report.md").read_text(encoding="utf-8")
    for name in NAMES:
        assert re.search(rf"!\[[^\]]*\]\({re.escape(name)}\.png\)", text), name
    for claim_id in (c["id"] for c in summary["claims"]):
        assert f"| `{claim_id}` |" in text, claim_id


# --- mesg.plots -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def figures(rep) -> dict[str, Figure]:
    return {name: draw(rep) for name, draw in FIGURES}


def test_figure_list(figures):
    assert len(NAMES) == len(set(NAMES)) == 11
    assert all(isinstance(f, Figure) for f in figures.values())


@pytest.mark.parametrize("name", NAMES)
def test_figure_title_and_legends(figures, name):
    figure = figures[name]
    title = figure.get_suptitle()
    assert title.strip()
    assert any(word in title for word in ("Seed", "Scale factor", "poles")), title
    assert figure.axes
    if name == "pole_map":  # one legend under its eight panels (tests/report/test_figures.py)
        assert len(figure.legends) == 1
        return
    for ax in figure.axes:
        assert ax.get_legend() is not None, (name, ax.get_title())


_UNIT = re.compile(r"\(.+\)")


@pytest.mark.parametrize("name", NAMES)
def test_every_axes_has_labels_with_units(figures, name):
    for ax in figures[name].axes:
        assert _UNIT.search(ax.get_xlabel()), (name, ax.get_title(), ax.get_xlabel())
        assert _UNIT.search(ax.get_ylabel()), (name, ax.get_title(), ax.get_ylabel())


def test_pole_map_labels_its_outer_panels(figures, rep):
    """One panel per loop with a stability report (nine: the marginal full loop with
    the rigid-body O included), row by row, rigid-body row first."""
    axes = figures["pole_map"].axes
    assert len(axes) == len(rep.stability) == 9
    for ax in axes[5:]:
        assert _UNIT.search(ax.get_xlabel())
    for ax in (axes[0], axes[5]):
        assert _UNIT.search(ax.get_ylabel())


# --- claims from unstable loops -------------------------------------------------------


def test_summary_mismatch_lists_every_hypothesis_with_its_stability(summary, rep):
    entries = {m["parameter"]: m for m in summary["mismatch"]}
    assert set(entries) == {r.parameter for r in rep.mismatch}
    for result in rep.mismatch:
        hypotheses = entries[result.parameter]["hypotheses"]
        assert len(hypotheses) == len(result.hypotheses)
        for entry, h in zip(hypotheses, result.hypotheses, strict=True):
            assert entry["stable"] == all(s["verdict"] == "stable" for s in entry["stability"])
            assert entry["stable"] == h.stable and entry["fits_both"] == h.fits_both
            assert len(entry["stability"]) == 4  # without/with D, continuous and DSP
    # The DSP variants and their verdicts, the three prewarps named.
    digital = summary["digital"]
    assert {"continuous", "tustin", "tustin_plain", "tustin_nutation", "zoh",
            "matched"} <= set(digital)
    assert digital["tustin"]["prewarp_hz"] is None
    for name, entry in digital.items():
        assert set(entry["stability"]) == {"inner", "stiffness", "full"}, name


def test_unstable_claims_are_flagged_in_every_table(folder, summary, html_text):
    """Table 1's mismatch study has unstable hypotheses: each is flagged in summary.json,
    report.md and report.html, with its value kept."""
    flagged = [c for c in summary["claims"] if not c["evidence"]]
    assert flagged
    markdown = (folder / "report.md").read_text(encoding="utf-8")
    parser = _Tables()
    parser.feed(html_text)
    table = next(t for t in parser.tables if t and t[0] and t[0][0] == "id")
    header = table[0]
    rows = {row[0]: dict(zip(header, row, strict=True)) for row in table[1:]}
    for claim in flagged:
        assert claim["value"] is not None and claim["note"].startswith(NOT_EVIDENCE)
        row = next(line for line in markdown.splitlines()
                   if line.startswith(f"| `{claim['id']}` |"))
        assert f"| {NOT_EVIDENCE} |" in row
        assert rows[claim["id"]]["loop"] == NOT_EVIDENCE
    stable = [c for c in summary["claims"] if c["verdict"] == "stable"]
    assert stable and all(rows[c["id"]]["loop"].startswith("stable (") for c in stable)


def test_an_injected_unstable_claim_is_not_evidence_anywhere(rep):
    """Swap the 1 Hz position-attenuation claim for one from an unstable loop: its note,
    the tables and the paragraphs that rest on it state no conclusion."""
    import dataclasses

    from mesg.claims import make_claim
    from mesg.guard import LoopStability
    from mesg.report import claims_markdown_table, summary_document
    from mesg.report.readings import EVIDENCE, readings

    original = rep.claim("position_attenuation_1hz_db")
    unstable = LoopStability("continuous", "unstable", 444.0)
    bad = make_claim(original.id, original.description, original.seed_value, original.value,
                     original.unit, original.where, original.model, original.note,
                     (original.stability[0], unstable))
    assert bad.note.startswith(NOT_EVIDENCE) and "+444 rad/s" in bad.note
    assert bad.value == original.value and not bad.evidence
    injected = dataclasses.replace(rep, claims=tuple(bad if c.id == bad.id else c
                                                     for c in rep.claims))
    paragraphs, honest = readings(injected), readings(rep)
    for name, ids in EVIDENCE.items():
        if bad.id in ids:
            assert paragraphs[name].startswith(NOT_EVIDENCE), name
            assert not honest[name].startswith(NOT_EVIDENCE), name
        else:
            assert paragraphs[name] == honest[name], name
    row = next(line for line in claims_markdown_table(injected).splitlines()
               if line.startswith(f"| `{bad.id}` |"))
    assert f"| {NOT_EVIDENCE} |" in row and "Eq. 12" not in row
    entry = next(c for c in summary_document(injected)["claims"] if c["id"] == bad.id)
    assert entry["evidence"] is False and entry["verdict"] == "unstable"


def test_digital_floor_legend_flags_unstable_implementations(figures, rep):
    legend = [t.get_text() for ax in figures["digital_floor"].axes
              for t in ax.get_legend().get_texts()]
    for name, label in rep.digital_labels.items():
        shown = [t for t in legend if t.startswith(label)]
        assert shown, label
        unstable = any(s.unstable for s in rep.digital_floor.stability[name].values())
        assert any(NOT_EVIDENCE in t for t in shown) == unstable, label
    assert sum("Tustin" in t for t in legend) >= 6  # three prewarps, two panels


def test_mismatch_figure_shows_both_signs_and_marks_hypotheses(figures, rep):
    axes = figures["mismatch"].axes
    assert len(axes) == 2
    assert "under" in axes[0].get_xlabel() and "over" in axes[1].get_xlabel()
    legend = [t.get_text() for t in axes[0].get_legend().get_texts()]
    assert any(NOT_EVIDENCE in t for t in legend) and any("stable" in t for t in legend)
    markers = [(line.get_marker(), line.get_xdata()[0]) for ax in axes for line in ax.lines
               if line.get_marker() in ("o", "x") and len(line.get_xdata()) == 1]
    hypotheses = [h for r in rep.mismatch for h in r.hypotheses]
    assert len(markers) == len(hypotheses)
    assert sorted(m for m, _ in markers) == sorted("o" if h.stable else "x"
                                                   for h in hypotheses)


def test_markdown_claims_rows_have_eight_cells(rep):
    """A "|" in a note (|k Kc pos|) is escaped, so every row keeps its eight cells."""
    from mesg.report import claims_markdown_table

    rows = claims_markdown_table(rep).splitlines()
    assert any("\\|" in row for row in rows)  # the max-excitation note has magnitudes
    for row in rows:
        cells = re.split(r"(?<!\\)\|", row)[1:-1]
        assert len(cells) == 8, row
