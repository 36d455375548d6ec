"""The interactive page's parts (:mod:`mesg.report.page`), without a browser: the plot
specs drawn from the reproduction, their strict JSON, the floating-point floor, the link
from each claim to its figure, the sortable table's markup.

The specs are built from the session's Table 1 reproduction (``table1_reproduction``);
the claim-to-figure mapping is also checked on ``tests/data/other_gyro.toml``, in
``test_other_gyro.py`` on the reproduction it renders. ``test_browser.py`` draws the page
in Chromium.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import math
import re
from html.parser import HTMLParser

import numpy as np
import pytest

from mesg.claims import FLOOR_DB, NOT_EVIDENCE, make_claim
from mesg.figures import FIGURES
from mesg.figures.model import (
    FAINT_OPACITY,
    FAINT_WIDTH,
    FLOOR_BELOW_LABEL,
    Axis,
    Curve,
    FigureModel,
    Style,
    db_panel,
    nice_limits,
)
from mesg.guard import LoopStability
from mesg.report import interactive, page
from mesg.report.writer import _fmt
from mesg.reproduction import seed_loop

NAMES = [name for name, _ in FIGURES]
FORMULATION_ONLY = {"H", "lambda", "Kc", "nutation_hz", "negative_stiffness_hz",
                    "open_loop_growth_per_s", "open_loop_whirl_hz"}
# claim id prefix -> the figure it must link to
EXPECTED = {"coupling_": "fig4_rate_coupling", "position_attenuation_": "fig6_position_coupling",
            "outer_": "fig8_outer_coupling", "closed_loop_": "fig10_closed_loop",
            "resonance_peak_": "fig10_closed_loop", "stiffness_increase": "fig11_stiffness",
            "scale_factor": "scale_factor", "range_dps": "scale_factor",
            "measuring_range_digital": "scale_factor",
            "mismatch_": "mismatch", "digital_": "digital_floor",
            "max_excitation": "max_excitation", "design_": "robust_design"}


@pytest.fixture(scope="module")
def rep(table1_reproduction):
    return table1_reproduction


@pytest.fixture(scope="module")
def specs(rep) -> dict[str, list[interactive.Plot]]:
    return interactive.plot_specs(rep)


@pytest.fixture(scope="module")
def plots(specs) -> list[interactive.Plot]:
    return [p for figure in specs.values() for p in figure]


def _strict_loads(text: str):
    def refuse(token):
        raise ValueError(f"non-JSON constant {token}")
    return json.loads(text, parse_constant=refuse)


def _by_name(plot: interactive.Plot) -> dict[str, dict]:
    return {t["name"]: t for t in plot.data if t.get("yaxis", "y") == "y"}


# --- the specs ----------------------------------------------------------------------------


def test_every_figure_has_interactive_plots(specs, plots):
    assert list(specs) == NAMES
    assert all(specs[name] for name in NAMES)
    divs = [p.div for p in plots]
    assert len(divs) == len(set(divs)) and all(d.startswith("plot-") for d in divs)
    assert all(p.figure == name for name in NAMES for p in specs[name])
    assert len(specs["fig4_rate_coupling"]) == 2 and len(specs["digital_floor"]) == 2


def test_specs_are_strict_json_and_safe_in_a_script(plots):
    text = page.plots_json(plots)
    assert "<" not in text  # no "</script>" can end the element early
    loaded = _strict_loads(text)
    assert [s["div"] for s in loaded] == [p.div for p in plots]
    assert not re.search(r"\b(NaN|-?Infinity)\b", text)
    # the json is the specs, with null where a value is not finite
    assert loaded[0]["data"][0]["y"] == plots[0].data[0]["y"]


def test_specs_are_the_same_every_time(rep, plots):
    again = [p for figure in interactive.plot_specs(rep).values() for p in figure]
    assert page.plots_json(again) == page.plots_json(plots)


def test_axes_are_titled_with_units_and_frequency_is_logarithmic(plots):
    unit = re.compile(r"\(.+\)")
    for p in plots:
        axes = {k: v for k, v in p.layout.items() if re.fullmatch(r"[xy]axis\d*", k)}
        titled = [v for v in axes.values() if "title" in v]
        assert titled, p.div
        for key, axis in axes.items():
            if "title" in axis and axis["title"]["text"]:
                assert unit.search(axis["title"]["text"]), (p.div, key, axis["title"])
        if p.figure != "pole_map":
            assert p.layout["xaxis"]["type"] == "log", p.div
            assert unit.search(p.layout["xaxis"]["title"]["text"]), p.div


def test_every_trace_has_a_legend_name_and_a_hover(plots):
    for p in plots:
        assert any(t.get("showlegend", True) for t in p.data), p.div
        for trace in p.data:
            assert trace["name"].strip(), p.div
            assert "hovertemplate" in trace, (p.div, trace["name"])
            assert len(trace["x"]) == len(trace["y"]), (p.div, trace["name"])


def test_pole_map_has_every_loop_and_marks_hidden_modes(rep, specs):
    """A subplot per loop with a stability report: the four configurations in both
    formulations and the rigid body's full loop with its own O, flagged marginal."""
    from mesg.figures.studies import loop_name

    (plot,) = specs["pole_map"]
    xaxes = [k for k in plot.layout if re.fullmatch(r"xaxis\d*", k)]
    assert len(xaxes) == len(rep.stability) == 9
    assert len([k for k in plot.layout if k.startswith("yaxis")]) == 9
    titles = [a["text"] for a in plot.layout["annotations"] if a["yref"] == "paper"]
    assert len(titles) == 9
    kinds = {t["name"] for t in plot.data}
    assert {"loop mode", "hidden", "exogenous (case angle)"} <= kinds
    panels = [title.split("<br>")[0] for title in titles]
    assert sorted(panels) == sorted(loop_name(options) for options in rep.stability)
    assert panels[:5] == [name for name in panels if "rigid-body" in name]  # the top row
    for options, report in rep.stability.items():
        n = panels.index(loop_name(options))
        assert titles[n] == f"{loop_name(options)}<br>{report.verdict}"
        traces = [t for t in plot.data if t["xaxis"] == f"x{n + 1}"]
        assert sum(len(t["x"]) for t in traces) == len(report.poles)
        hidden = sum(len(t["x"]) for t in traces if t["name"] == "hidden")
        assert hidden == sum(p.hidden and not p.exogenous for p in report.poles)
    assert "full, rigid-body, rigid-body O(s)<br>marginal" in titles
    # the Re axis: a symmetric log, its ticks in order and labelled with the real values
    ticks = plot.layout["xaxis"]["tickvals"]
    assert ticks == sorted(ticks) and 0.0 in ticks
    symlog = interactive._symlog
    assert symlog(-1e4) == -symlog(1e4) and symlog(0.0) == 0.0
    assert symlog(-1e4) in ticks and "−1e4" in plot.layout["xaxis"]["ticktext"]
    assert all(plot.layout[k]["tickvals"] == ticks for k in xaxes)
    # every pole inside its panel's ranges
    for options, report in rep.stability.items():
        n = panels.index(loop_name(options)) + 1
        suffix = "" if n == 1 else str(n)
        (low, high), (bottom, top) = (plot.layout[f"xaxis{suffix}"]["range"],
                                      plot.layout[f"yaxis{suffix}"]["range"])
        for p in report.poles:
            assert low < symlog(p.value.real) < high and bottom < p.value.imag / 2 / math.pi < top


# --- the floating-point floor -------------------------------------------------------------


def test_floor_values_are_drawn_on_a_labelled_strip_not_as_data(specs, plots):
    in_db = [p for p in plots if p.figure != "pole_map" and p.layout["yaxis"]["type"] == "linear"
             and "dB" in p.layout["yaxis"]["title"]["text"]]
    # all but the pole map, Fig. 11, the scale factor and its deviation (%), the excitation
    assert len(in_db) == len(plots) - 5
    for p in in_db:
        for trace in p.data:
            values = [y for y in trace["y"] if y is not None]
            if trace.get("yaxis", "y") == "y":
                assert all(abs(y) < FLOOR_DB for y in values), (p.div, trace["name"])
            else:  # the floor strips
                assert set(values) == {-FLOOR_DB if trace["yaxis"] == "y2" else FLOOR_DB}
        low, high = p.layout["yaxis"]["range"]
        assert -FLOOR_DB < low < high < FLOOR_DB, p.div
    # Table 1's exact decouplings: the paper formulation's full loop, D's positions
    fig4_paper, fig4_rigid = specs["fig4_rate_coupling"]
    assert fig4_paper.layout["yaxis"]["range"][0] >= -200.0  # the seed's -146 dB, not -364
    strip = fig4_paper.layout["yaxis2"]
    assert strip["ticktext"] == [f"≤ −{FLOOR_DB:.0f}"] and strip["fixedrange"]
    assert any("floating-point floor" in a["text"] for a in fig4_paper.layout["annotations"])
    exact = [t for t in fig4_paper.data if t.get("yaxis") == "y2"]
    assert [t["name"] for t in exact] == ["inner + seed O(s) (Eq. 9): exact"]
    assert exact[0]["showlegend"]  # it has no point on the main axis: the strip's is named
    (fig6,) = specs["fig6_position_coupling"]
    assert "yaxis2" in fig6.layout and "yaxis3" not in fig6.layout
    attenuation = specs["digital_floor"][0]
    assert "yaxis3" in attenuation.layout  # an exact decoupling is a floor above


def test_a_curve_mostly_at_the_floor_is_all_floor():
    """Rounding noise just short of the floor (other_gyro's -246 dB beside ≤ -250 dB) is
    the floor too: the curve is drawn on the strip whole, under one name, and the y-range
    comes from the physical curve."""
    f = np.geomspace(0.1, 2000.0, 50)
    noise = np.full(50, -np.inf)
    noise[[3, 7]] = -246.0
    physical = np.linspace(-60.0, 10.0, 50)
    physical[10] = np.nan  # undefined: a gap
    panel = db_panel("", [Curve("physical", f, physical, "model", Style("#000000")),
                          Curve("removed", f, noise, "removed", Style("#ff0000"))],
                     Axis("frequency (Hz)", "log"), "coupling (dB)")
    (plot,) = interactive.plots_of(FigureModel("fig8_outer_coupling", "t", (panel,)))
    assert plot.layout["yaxis"]["range"] == [-70.0, 20.0]
    main = _by_name(plot)
    assert main["physical"]["y"][10] is None
    assert "removed: exact" not in main and len(main) == 1
    strip = [t for t in plot.data if t["yaxis"] == "y2"]
    assert len(strip) == 1 and strip[0]["y"].count(-FLOOR_DB) == 50
    assert strip[0]["name"] == "removed: exact" and strip[0]["showlegend"]
    assert plot.layout["xaxis"]["anchor"] == "y2"  # the x axis under the strip
    assert plot.layout["yaxis2"]["domain"] == [0.0, 0.07]
    assert any(a["text"] == FLOOR_BELOW_LABEL for a in plot.layout["annotations"])


def test_nice_limits():
    assert nice_limits(np.array([-43.7, 16.5])) == (-50.0, 20.0)
    assert nice_limits(np.array([-2.5, 2.4])) == (-3.0, 3.0)
    assert nice_limits(np.array([np.nan, -np.inf])) == (-1.0, 1.0)
    assert nice_limits(np.array([])) == (-1.0, 1.0)


# --- stability in the legends -------------------------------------------------------------


def test_unstable_and_marginal_loops_say_so_in_their_legend(rep, specs):
    rigid = _by_name(specs["fig4_rate_coupling"][1]) | {
        t["name"]: t for t in specs["fig4_rate_coupling"][1].data}
    assert any("inner + rigid-body O(s) (marginal)" in name for name in rigid)
    floor = rep.digital_floor
    for plot, loops in zip(specs["digital_floor"], (("stiffness", "inner"), ("full",)),
                           strict=True):
        names = [t["name"] for t in plot.data if t["mode"] == "lines"]
        for variant in floor.stability:
            if variant == "continuous":
                continue
            unstable = any(floor.stability[variant][k].unstable for k in loops)
            (name,) = [n for n in names if n.startswith(rep.digital_labels[variant])]
            assert (NOT_EVIDENCE in name) == unstable, name
            trace = next(t for t in plot.data if t["name"] == name)
            assert trace["opacity"] == (FAINT_OPACITY if unstable else 1.0)
            assert (trace["line"]["width"] <= FAINT_WIDTH) == unstable
    assert any(NOT_EVIDENCE in t["name"] for t in specs["digital_floor"][0].data)


def test_an_injected_unstable_loop_is_flagged_in_its_curve(rep):
    key = seed_loop("inner")
    injected = dataclasses.replace(rep, loops={**rep.loops, key: LoopStability(
        "continuous", "unstable", 444.0)})
    paper = interactive.plot_specs(injected)["fig4_rate_coupling"][0]
    names = [t["name"] for t in paper.data]
    assert f"inner D(s) ({NOT_EVIDENCE})" in names
    assert sum(NOT_EVIDENCE in n for n in names) == 1


# --- claims -> figures --------------------------------------------------------------------


def _check_mapping(claims) -> None:
    for claim in claims:
        name = page.figure_of(claim)
        assert name is None or name in NAMES, (claim.id, name)
        assert (name is None) == (claim.id in FORMULATION_ONLY), (claim.id, claim.where, name)
        expected = [f for prefix, f in EXPECTED.items() if claim.id.startswith(prefix)]
        if expected and name is not None:
            assert name == expected[0], (claim.id, name)
        assert expected or name is None, (claim.id, name)  # a new kind of claim: add it


def test_every_claim_links_to_its_figure(rep):
    _check_mapping(rep.claims)
    linked = {page.figure_of(c) for c in rep.claims} - {None}
    assert linked == set(NAMES) - {"pole_map"}


def test_figure_of_rules():
    def claim(claim_id: str, where: str):
        return make_claim(claim_id, "", None, 1.0, "dB", where, "both", "")

    assert page.figure_of(claim("x", "§3.2, Fig. 12 (measured)")) is None  # no Fig. 12 here
    assert page.figure_of(claim("x", "§3.2, Fig. 12; 1 Hz: Figs. 6, 12")) == \
        "fig6_position_coupling"
    assert page.figure_of(claim("x", "abstract, Fig. 4, Eq. 6, 10")) == "fig4_rate_coupling"
    assert page.figure_of(claim("x", "Eq. 10, Fig. 11")) == "fig11_stiffness"
    assert page.figure_of(claim("x", "Table 1, Eq. 3")) is None
    assert page.figure_of(claim("x", "§2.1")) == "scale_factor"
    # the id's prefix comes first, whatever the seed figure named
    assert page.figure_of(claim("digital_x", "§2.4, Fig. 6")) == "digital_floor"
    assert page.figure_of(claim("mismatch_x", "Fig. 6")) == "mismatch"
    # only figures there are
    assert page.figure_of(claim("digital_x", "Fig. 6"), names=("fig6_position_coupling",)) \
        == "fig6_position_coupling"
    assert page.figure_of(claim("x", "Fig. 4"), names=()) is None


# --- the claims table ---------------------------------------------------------------------


class _Table(HTMLParser):
    """The claims table: its attributes, header cells and rows (cells' attributes, text
    and links)."""

    def __init__(self):
        super().__init__()
        self.table: dict | None = None
        self.head: list[dict] = []
        self.rows: list[dict] = []
        self._cell: dict | None = None
        self._in = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "table" and attrs.get("id") == "claims":
            self.table, self._in = attrs, True
        elif not self._in:
            return
        elif tag == "tr" and attrs.get("data-i") is not None:
            self.rows.append({"attrs": attrs, "cells": []})
        elif tag in ("td", "th"):
            self._cell = {"attrs": attrs, "text": "", "href": None, "button": False}
            (self.head if tag == "th" else self.rows[-1]["cells"]).append(self._cell)
        elif tag == "a" and self._cell is not None:
            self._cell["href"] = attrs.get("href")
        elif tag == "button" and self._cell is not None:
            self._cell["button"] = True

    def handle_endtag(self, tag):
        if tag == "table":
            self._in = False
        if tag in ("td", "th"):
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data


@pytest.fixture(scope="module")
def table(rep) -> _Table:
    parser = _Table()
    parser.feed(page.claims_table(rep.claims, _fmt, {"fig4_rate_coupling": "Fig. 4"}))
    return parser


def test_claims_table_is_sortable(rep, table):
    assert table.table == {"id": "claims", "class": "sortable"}
    header = [c["text"] for c in table.head]
    assert header == ["id", "seed", "mesg", "unit", "model", "loop", "where", "figure", "note"]
    kinds = {c["text"]: c["attrs"]["data-type"] for c in table.head}
    assert kinds["seed"] == kinds["mesg"] == "num" and kinds["id"] == kinds["note"] == "text"
    assert all(c["button"] and c["attrs"]["aria-sort"] == "none" for c in table.head)
    assert [int(r["attrs"]["data-i"]) for r in table.rows] == list(range(len(rep.claims)))
    assert [r["cells"][0]["text"] for r in table.rows] == [c.id for c in rep.claims]


def test_number_cells_carry_their_sort_key(rep, table):
    for row, claim in zip(table.rows, rep.claims, strict=True):
        seed, ours = row["cells"][1]["attrs"]["data-v"], row["cells"][2]["attrs"]["data-v"]
        assert (seed == "") == (claim.seed_value is None), claim.id
        if claim.unit == "dB" and abs(claim.value) >= FLOOR_DB:  # the floor, printed as such
            assert ours == ("-Infinity" if claim.value < 0 else "Infinity"), claim.id
            assert "(floor)" in row["cells"][2]["text"]
        elif math.isfinite(claim.value):
            assert float(ours) == claim.value, claim.id
    floors = [r for r, c in zip(table.rows, rep.claims, strict=True)
              if "(floor)" in r["cells"][2]["text"]]
    assert len(floors) >= 3


def test_sort_value():
    assert page.sort_value(None, "dB") == "" and page.sort_value(math.nan, "") == ""
    assert page.sort_value(-364.0, "dB") == "-Infinity"
    assert page.sort_value(307.0, "dB") == "Infinity"
    assert page.sort_value(-math.inf, "dB") == "-Infinity"
    assert page.sort_value(300.0, "Hz") == "300.0"  # only a figure in dB is a floor
    assert page.sort_value(-43.66, "dB") == "-43.66"


def test_each_claim_row_links_to_its_figure(rep, table):
    for row, claim in zip(table.rows, rep.claims, strict=True):
        cell = row["cells"][7]
        name = page.figure_of(claim)
        if name is None:
            assert cell["href"] is None and cell["text"] == "—", claim.id
        else:
            assert cell["href"] == f"#{name}" and cell["text"] == name, claim.id


# --- the HTML fragments -------------------------------------------------------------------


def test_figure_section(specs):
    png = b"\x89PNG\r\n\x1a\nfake"
    text = page.figure_section("fig6_position_coupling", "Fig. <6>",
                               specs["fig6_position_coupling"], png, "a & b")
    assert text.startswith("<section id='fig6_position_coupling'>")
    assert "<h3>Fig. &lt;6&gt;</h3>" in text and "<p>a &amp; b</p>" in text
    assert "<div class=plot id='plot-fig6_position_coupling-0'></div>" in text
    assert "<details class=static open>" in text  # the PNG, open until the plot is drawn
    assert base64.b64encode(png).decode() in text
    bare = page.figure_section("x", "X", [], png, "")
    assert "<details" not in bare and "<img" in bare


def test_scripts_embed_plotly_and_no_source(plots):
    text = page.scripts(plots[:2])
    assert not re.search(r"<script[^>]*\ssrc\s*=", text)
    blocks = re.findall(r"<script([^>]*)>(.*?)</script>", text, flags=re.S)
    assert len(blocks) == 4  # the specs, plotly.js, drawing, sorting
    assert "application/json" in blocks[0][0]
    assert [s["div"] for s in _strict_loads(blocks[0][1])] == [p.div for p in plots[:2]]
    assert re.match(r"/\*\*\s*\* plotly\.js v\d+\.\d+\.\d+", blocks[1][1])
    assert "Plotly.newPlot" in blocks[2][1] and "aria-sort" in blocks[3][1]
    for _, body in blocks[2:]:
        assert "http" not in body
    assert len(page.plotly_js()) > 3_000_000


def test_the_scale_factor_has_its_deviation_plot(specs):
    """As the PNG: the deviation from H/Kv_y in %, where the rigid body (0 %) and the
    seed's 16.05 (−0.72 %) part, on an axis that holds both."""
    absolute, deviation = specs["scale_factor"]
    assert absolute.layout["yaxis"]["type"] == "log"
    assert deviation.layout["yaxis"]["title"]["text"] == "deviation (%)"
    traces = {t["name"]: t for t in deviation.data}
    rigid = traces["rigid-body formulation"]
    low = [y for x, y in zip(rigid["x"], rigid["y"], strict=True) if x < 1.0]
    assert max(abs(y) for y in low) < 0.05
    seed = next(t for name, t in traces.items() if name.startswith("seed"))
    assert seed["y"][0] == pytest.approx(-0.72, abs=0.02)
    low_limit, high_limit = deviation.layout["yaxis"]["range"]
    assert low_limit < seed["y"][0] < 0.0 < high_limit and high_limit == -low_limit
