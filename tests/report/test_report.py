"""The reproduction's files: ``mesg reproduce`` end to end, and the figures of
:mod:`mesg.plots`.

The command runs twice per module into the same folder, first with ``--quiet`` and then
without, which gives the progress lines, the quiet run's silence and the rerun's
byte-identity at the cost of two runs.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
import re
import struct
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import matplotlib.image
import pytest
from matplotlib.figure import Figure

import mesg
from mesg.cli import main
from mesg.plots import FIGURES
from mesg.reproduction import reproduce

NAMES = [name for name, _ in FIGURES]
REQUIRED_IDS = [
    "H", "lambda", "Kc", "nutation_hz", "scale_factor_mv_per_dps", "range_dps",
    "stiffness_increase_pct", "closed_loop_flatness_db", "resonance_peak_db_c1",
    "resonance_peak_db_c2", "resonance_peak_db_c3",
    *(f"coupling_1hz_db_{c}_{m}" for c in ("plain", "inner", "full")
      for m in ("paper", "rigid_body")),
    "coupling_1hz_db_full_rigid_body_rigid_outer", "position_attenuation_1hz_db",
    "position_attenuation_10hz_db", "outer_attenuation_10hz_db",
]
CLAIM_FIELDS = {"id": str, "description": str, "seed_value": (float, type(None)),
                "value": float, "unit": str, "where": str, "model": str, "note": str}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _cli(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(list(args))
    return status, out.getvalue(), err.getvalue()


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reproduce") / "rep"
    quiet = _cli("reproduce", "--out", str(folder), "--quiet")
    first = _snapshot(folder)
    loud = _cli("reproduce", "--out", str(folder))
    return {"folder": folder, "quiet": quiet, "loud": loud, "first": first,
            "second": _snapshot(folder)}


@pytest.fixture(scope="module")
def folder(runs) -> Path:
    return runs["folder"]


@pytest.fixture(scope="module")
def summary(folder) -> dict:
    return json.loads((folder / "summary.json").read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def rep():
    return reproduce(mesg.load_params())


# --- the command ----------------------------------------------------------------------


def test_quiet_run_succeeds_silently(runs):
    status, out, err = runs["quiet"]
    assert (status, out, err) == (0, "", "")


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
            assert not isinstance(claim[key], bool), (claim["id"], key)
        assert math.isfinite(claim["value"]), claim["id"]
        assert claim["model"] in ("paper", "rigid-body", "both"), claim["id"]
    ids = [c["id"] for c in summary["claims"]]
    assert len(ids) == len(set(ids))
    assert set(REQUIRED_IDS) <= set(ids)


def test_summary_matches_the_analysis(summary, rep):
    assert [c["id"] for c in summary["claims"]] == [c.id for c in rep.claims]
    for entry, claim in zip(summary["claims"], rep.claims, strict=True):
        assert entry["value"] == claim.value, claim.id
        assert entry["seed_value"] == claim.seed_value, claim.id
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


def test_html_is_self_contained(html_text):
    references = re.findall(r"""\b(?:src|href)\s*=\s*["']?([^"'\s>]*)""", html_text,
                            flags=re.IGNORECASE)
    assert references
    for ref in references:
        assert ref.startswith(("data:", "#")), ref[:80]
    without_data = re.sub(r"data:[^\"'\s>]*", "data:", html_text)
    assert "http" not in without_data.lower()
    assert "<link" not in html_text.lower()
    assert not re.search(r"<script[^>]*\ssrc\s*=", html_text, flags=re.IGNORECASE)


def test_html_embeds_every_figure(html_text, folder):
    embedded = re.findall(r"""src\s*=\s*["']data:image/png;base64,([A-Za-z0-9+/=]+)["']""",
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
    assert len(NAMES) == len(set(NAMES)) == 10
    assert all(isinstance(f, Figure) for f in figures.values())


@pytest.mark.parametrize("name", NAMES)
def test_figure_title_and_legends(figures, name):
    figure = figures[name]
    title = figure.get_suptitle()
    assert title.strip()
    assert any(word in title for word in ("Seed", "Scale factor", "poles")), title
    assert figure.axes
    for ax in figure.axes:
        assert ax.get_legend() is not None, (name, ax.get_title())


_UNIT = re.compile(r"\(.+\)")


@pytest.mark.parametrize("name", NAMES)
def test_every_axes_has_labels_with_units(figures, name):
    for ax in figures[name].axes:
        assert _UNIT.search(ax.get_xlabel()), (name, ax.get_title(), ax.get_xlabel())
        assert _UNIT.search(ax.get_ylabel()), (name, ax.get_title(), ax.get_ylabel())


def test_pole_map_labels_its_outer_panels(figures):
    axes = figures["pole_map"].axes
    assert len(axes) == 8
    for ax in axes[4:]:
        assert _UNIT.search(ax.get_xlabel())
    for ax in (axes[0], axes[4]):
        assert _UNIT.search(ax.get_ylabel())
