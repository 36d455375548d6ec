"""Both renderers draw one figure model (:mod:`mesg.figures`).

For every figure, on Table 1 and on ``tests/data/other_gyro.toml`` (another rotor whose
Tustin DSP loop is unstable), the matplotlib figure (:mod:`mesg.plots`) and the plotly
specs (:mod:`mesg.report.interactive`) are read back and compared with each other and
with the model: the same curves, markers and reference lines (labels, counts, data),
the same legend entries, floor bands, stability flags, titles and axes; the pole map
has a panel for each of its nine loops in both, the marginal one flagged; the seed's
figures are drawn on Table 1's figures and on no other gyro's, in both.

The specs keep :data:`~mesg.report.interactive.DIGITS` significant digits (the page's
size): a spec's number is compared with the exact rounding of the static figure's.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from mesg.claims import FLOOR_DB, NOT_EVIDENCE
from mesg.errors import ConfigurationError, NotFoundError
from mesg.figures import FIGURE_NAMES, FIGURES, figure_model
from mesg.figures import model as fm
from mesg.figures.curves import shows_seed
from mesg.figures.model import FAINT_OPACITY, FigureModel, Panel, db_panel
from mesg.figures.studies import loop_name
from mesg.guard import LoopStability
from mesg.plots import FIGURES as STATIC
from mesg.plots import draw
from mesg.report import interactive
from mesg.reproduction import seed_loop
from mesg.seed import is_table1

OTHER = Path(__file__).resolve().parent.parent / "data" / "other_gyro.toml"


@pytest.fixture(scope="module", params=["table1", "other_gyro"])
def rep(request, table1_reproduction):
    """Table 1's reproduction (the session's) and the other gyro's (once per module)."""
    if request.param == "table1":
        return table1_reproduction
    from mesg.params import load_params
    from mesg.reproduction import reproduce

    return reproduce(load_params(OTHER))


@pytest.fixture(scope="module")
def drawn(rep) -> dict[str, tuple[FigureModel, object, list[interactive.Plot]]]:
    """Per figure: its model, its matplotlib figure, its plotly plots."""
    specs = interactive.plot_specs(rep)
    static = dict(STATIC)
    return {name: (build(rep), static[name](rep), specs[name]) for name, build in FIGURES}


# --- reading the renderings back ------------------------------------------------------------


def _rounded(values) -> list:
    """``values`` as the page keeps them: DIGITS significant digits, None where not finite."""
    return [float(f"{v:.{interactive.DIGITS}g}") if math.isfinite(v) else None
            for v in np.asarray(values, dtype=float).tolist()]


def _static_items(ax) -> dict[str, tuple[str, np.ndarray, np.ndarray]]:
    """A matplotlib axes' labelled artists: label -> (kind, x, y); kind ``line``,
    ``points`` (markers without a line) or ``span``."""
    items: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
    for line in ax.get_lines():
        label = line.get_label()
        if not label or label.startswith("_"):
            continue
        kind = "points" if line.get_linestyle() in ("None", "none", "") else "line"
        assert label not in items, f"{label!r} twice on one axes"
        items[label] = (kind, np.asarray(line.get_xdata(), float),
                        np.asarray(line.get_ydata(), float))
    for patch in ax.patches:
        if patch.get_label() and not patch.get_label().startswith("_"):
            items[patch.get_label()] = ("span", np.array([]), np.array([]))
    return items


def _spec_items(traces: list[dict], shapes: list[dict]) -> dict[str, tuple[str, list, list]]:
    """A plot's (or subplot's) traces and named shapes: name -> (kind, x, y)."""
    items: dict[str, tuple[str, list, list]] = {}
    for trace in traces:
        kind = "points" if trace["mode"].startswith("markers") else "line"
        assert trace["name"] not in items, f"{trace['name']!r} twice on one plot"
        items[trace["name"]] = (kind, trace["x"], trace["y"])
    for shape in shapes:
        if "name" in shape:
            kind = "line" if shape["type"] == "line" else "span"
            items[shape["name"]] = (kind, [shape["x0"], shape["x1"]], [])
    return items


def _spec_panels(model: FigureModel, plots: list[interactive.Plot]):
    """(traces, shapes, annotations, layout, subtitle) of each panel's plot or subplot."""
    if not model.shared_legend:
        assert len(plots) == len(model.panels)
        for plot in plots:
            yield (list(plot.data), plot.layout.get("shapes", []),
                   plot.layout.get("annotations", []), plot.layout,
                   plot.layout["title"].get("subtitle", {}).get("text", ""))
        return
    (plot,) = plots
    for n in range(1, len(model.panels) + 1):
        ref = "x" if n == 1 else f"x{n}"
        title = [a for a in plot.layout["annotations"] if a["yref"] == "paper"][n - 1]
        yield ([t for t in plot.data if t["xaxis"] == f"x{n}"],
               [s for s in plot.layout["shapes"] if s["xref"] == ref],
               [a for a in plot.layout["annotations"] if a["xref"].split()[0] == ref],
               {"xaxis": plot.layout["xaxis" if n == 1 else f"xaxis{n}"],
                "yaxis": plot.layout["yaxis" if n == 1 else f"yaxis{n}"]},
               title["text"])


def _panels(drawn, name):
    model, figure, plots = drawn[name]
    assert len(figure.axes) == len(model.panels)
    return list(zip(model.panels, figure.axes, _spec_panels(model, plots), strict=True))


def _model_items(panel: Panel) -> Counter:
    """What the model says a panel shows: (label, kind) with their counts."""
    items = [(c.label, "line") for c in panel.curves]
    items += [(r.label, "line") for r in panel.references]
    items += [(s.label, "span") for s in panel.spans]
    items += [(m.label, "points") for m in panel.markers]
    items += [(k.label, "points" if k.symbol else "line") for k in panel.keys]
    return Counter(items)


# --- the same curves -------------------------------------------------------------------------


def test_every_figure_has_one_model_drawn_by_both(drawn):
    assert tuple(drawn) == FIGURE_NAMES == tuple(name for name, _ in STATIC)
    for name, (model, figure, plots) in drawn.items():
        assert model.name == name and all(p.figure == name for p in plots)
        assert figure.get_suptitle() == model.title
        assert all(p.layout["title"]["text"] == model.title.replace("\n", "<br>")
                   for p in plots), name


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_both_draw_the_same_curves_markers_and_lines(drawn, name):
    for panel, ax, (traces, shapes, _, _, _) in _panels(drawn, name):
        static, spec = _static_items(ax), _spec_items(traces, shapes)
        counted = Counter((label, kind) for label, (kind, _, _) in static.items())
        assert counted == Counter((label, kind) for label, (kind, _, _) in spec.items())
        assert counted == _model_items(panel), (name, panel.title)


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_both_draw_the_same_data(drawn, name):
    """Every curve's and marker's values: the static figure's are the model's (within
    1e-12), the spec's are the same rounded to the page's digits; floor pieces are drawn
    where the model has them, in the band (static) or on the strip at ±FLOOR_DB (spec)."""
    for panel, ax, (traces, shapes, _, _, _) in _panels(drawn, name):
        static, spec = _static_items(ax), _spec_items(traces, shapes)
        for item in list(panel.data_curves) + list(panel.markers):
            _, x, y = static[item.label]
            _, spec_x, spec_y = spec[item.label]
            np.testing.assert_allclose(y, item.y, rtol=1e-12, atol=1e-12, equal_nan=True)
            np.testing.assert_allclose(x, item.x, rtol=1e-12, atol=1e-12)
            assert spec_y == _rounded(y), (name, item.label)
            assert spec_x == _rounded(interactive._xs(panel.x, x))
        for piece in panel.floor_curves:
            at = np.isfinite(piece.y)
            assert at.any() and np.all(np.abs(piece.y[at]) == FLOOR_DB)
            _, _, y = static[piece.label]
            assert np.array_equal(np.isfinite(y), at) and np.ptp(y[at]) == 0.0
            assert abs(y[at][0]) < FLOOR_DB  # in the band beyond the axis, not at ±250 dB
            _, _, spec_y = spec[piece.label]
            assert spec_y == _rounded(piece.y)
        for ref in panel.references:
            kind, x, y = static[ref.label]
            _, spec_x, spec_y = spec[ref.label]
            if ref.axis == "y":
                assert list(y) == [ref.value] * 2 and spec_y == _rounded([ref.value] * 2)
            else:
                assert list(x) == [ref.value] * 2 and spec_x == [ref.value] * 2


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_both_name_the_same_legend_entries(drawn, name):
    model, figure, plots = drawn[name]
    if model.shared_legend:
        (legend,) = figure.legends
        static = {t.get_text() for t in legend.get_texts()}
        (plot,) = plots
        spec = {t["name"] for t in plot.data if t["showlegend"]}
        assert static == spec == {m.label for p in model.panels for m in p.markers}
        assert legend.get_title().get_text() == model.legend_title
        assert plot.layout["legend"]["title"]["text"].startswith(model.legend_title)
        return
    for panel, ax, (traces, shapes, _, layout, _) in _panels(drawn, name):
        legend = ax.get_legend()
        static = [t.get_text() for t in legend.get_texts()] if legend else []
        spec = [t["name"] for t in traces if t["showlegend"]] + [
            s["name"] for s in shapes if s.get("showlegend")]
        assert Counter(static) == Counter(spec), (name, panel.title)
        assert (legend.get_title().get_text() if legend else "") == (panel.legend_title or "")
        assert layout["legend"].get("title", {}).get("text") == panel.legend_title


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_both_draw_the_same_floor_bands(drawn, name):
    for panel, ax, (traces, _, notes_and_labels, layout, _) in _panels(drawn, name):
        static_texts = [t.get_text() for t in ax.texts]
        spec_texts = [a["text"] for a in notes_and_labels]
        if panel.floor is None:
            assert not panel.floor_curves
            assert not any("floating-point floor" in t for t in static_texts + spec_texts)
            assert "yaxis2" not in layout and "yaxis3" not in layout
            continue
        strip = "y2" if panel.floor.side == "below" else "y3"
        assert static_texts.count(panel.floor.label) == spec_texts.count(panel.floor.label) == 1
        assert f"yaxis{strip[1:]}" in layout
        assert {t["name"] for t in traces if t["yaxis"] == strip} == {
            c.label for c in panel.floor_curves}
        low, high = ax.get_ylim()
        band_low, band_high = panel.y.limits
        # the band beyond the data's range, on the side the model says
        assert (low < band_low and high == band_high) if panel.floor.side == "below" else (
            high > band_high and low == band_low)
        assert layout["yaxis"]["range"] == [band_low, band_high]


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_both_flag_the_same_loops(drawn, name):
    """A curve from an unstable loop says so and is faint in both; a marginal one says so;
    a stable one is neither."""
    for panel, ax, (traces, _, _, _, _) in _panels(drawn, name):
        lines = {line.get_label(): line for line in ax.get_lines()}
        spec = {t["name"]: t for t in traces}
        for c in panel.curves:
            if c.status is not None:
                assert (NOT_EVIDENCE in c.label) == c.status.unstable, c.label
                assert c.label.endswith("(marginal)") == (c.status.verdict == "marginal") or \
                    c.floor, c.label
            faint = c.status is not None and c.status.unstable
            assert ((lines[c.label].get_alpha() or 1.0) == FAINT_OPACITY) == faint, c.label
            assert (spec[c.label]["opacity"] == FAINT_OPACITY) == faint, c.label


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_both_have_the_same_titles_and_axes(drawn, name):
    for panel, ax, (_, _, notes_and_labels, layout, subtitle) in _panels(drawn, name):
        assert ax.get_title() == panel.title
        assert subtitle == panel.title.replace("\n", "<br>") or (
            len(drawn[name][0].panels) == 1 and subtitle == "")
        for which, axis in (("x", panel.x), ("y", panel.y)):
            static_title = ax.get_xlabel() if which == "x" else ax.get_ylabel()
            spec_axis = layout[f"{which}axis"]
            assert static_title == axis.title
            assert spec_axis["title"]["text"] in (axis.title, "")  # a grid's inner panels
            scale = ax.get_xscale() if which == "x" else ax.get_yscale()
            assert scale == axis.scale
            assert spec_axis["type"] == ("log" if axis.scale == "log" else "linear")
        if panel.floor is None and panel.y.limits is not None:
            np.testing.assert_allclose(ax.get_ylim(), panel.y.limits, rtol=1e-12)
            expected = [math.log10(v) for v in panel.y.limits] if panel.y.scale == "log" \
                else list(panel.y.limits)
            np.testing.assert_allclose(layout["yaxis"]["range"], expected, rtol=1e-12)
        labels = [t.get_text() for t in ax.texts if t.get_text().startswith("×")]
        assert sorted(labels) == sorted(p.text for p in panel.point_labels) == sorted(
            a["text"] for a in notes_and_labels if a["text"].startswith("×"))
        for note in panel.notes:
            assert note.text in [t.get_text() for t in ax.texts]
            assert note.text in [a["text"] for a in notes_and_labels]


# --- the pole map ---------------------------------------------------------------------------


def test_the_pole_map_has_nine_loops_in_both(rep, drawn):
    model, figure, (plot,) = drawn["pole_map"]
    assert len(model.panels) == len(figure.axes) == len(rep.stability) == 9
    xaxes = [k for k in plot.layout if k.startswith("xaxis")]
    assert len(xaxes) == 9
    ninth = seed_loop("full", "rigid-body", outer="rigid-body")
    assert ninth in rep.stability
    status = rep.loop_status(ninth)
    index = [p.title.split("\n")[0] for p in model.panels].index(loop_name(ninth))
    panel, ax = model.panels[index], figure.axes[index]
    assert panel.cell == (0, 4)  # the rigid body's row, after its four configurations
    title = [a for a in plot.layout["annotations"] if a["yref"] == "paper"][index]["text"]
    assert panel.status == status and status.verdict == "marginal"  # both gyros
    assert panel.title == ax.get_title() == "full, rigid-body, rigid-body O(s)\nmarginal"
    assert title == panel.title.replace("\n", "<br>")
    # its poles, every one in both
    poles = rep.stability_report(ninth).poles
    assert sum(m.x.size for m in panel.markers) == len(poles)
    traces = [t for t in plot.data if t["xaxis"] == f"x{index + 1}"]
    assert sum(len(t["x"]) for t in traces) == len(poles)
    static = sum(len(line.get_xdata()) for line in ax.get_lines()
                 if not line.get_label().startswith("_"))
    assert static == len(poles)
    # on the imaginary axis: the marginal pair
    assert any(abs(p.value.real) < 1e-6 and abs(p.value.imag) > 1.0 for p in poles)
    # every loop's panel, row by row, its title saying its verdict
    titles = {p.title for p in model.panels}
    for options, report in rep.stability.items():
        verdict = NOT_EVIDENCE if rep.loop_status(options).unstable else report.verdict
        assert f"{loop_name(options)}\n{verdict}" in titles
    assert [p.cell for p in model.panels] == sorted(p.cell for p in model.panels)


# --- the seed's figures: on Table 1's figures only -------------------------------------------

#: per figure, how many seed figures (markers and lines, role "seed") each panel has on
#: Table 1: Fig. 4's abstract and conclusion; the scale factor's seed line; the mismatch
#: study's simulated and measured attenuations; the DSP floor's attenuations (1 Hz, 10 Hz)
#: and rate couplings; the excitation limit. None on another gyro.
SEED_ITEMS = {"fig4_rate_coupling": [2, 2], "scale_factor": [1, 1], "mismatch": [2, 2],
              "digital_floor": [3, 2], "max_excitation": [1]}


def _seed_labels(panel: Panel) -> list[str]:
    return ([m.label for m in panel.markers if m.role == "seed"]
            + [r.label for r in panel.references if r.role == "seed"])


SEED_FIGURE_LABEL = re.compile(r"^seed (abstract|conclusion|simulated|measured|[0-9.]+ )"
                               r"|^seed:|^hypothesis|for the seed's")


def _seedlike(label: str) -> bool:
    """A label that names a seed figure or a hypothesis aimed at one (not "the seed's
    curve", "seed D" or "seed O(s)", which name loops and designs)."""
    return SEED_FIGURE_LABEL.search(label) is not None


@pytest.mark.parametrize("name", FIGURE_NAMES)
def test_the_seed_figures_are_drawn_for_table1_only_in_both(rep, drawn, name):
    """Table 1: each figure's seed figures, in the model and drawn by both renderers at
    the model's values; another gyro (tests/data/other_gyro.toml): none in the model,
    no hypothesis aimed at them, and no such label in either rendering."""
    table1 = is_table1(rep.params)
    expected = SEED_ITEMS.get(name, [0] * len(drawn[name][0].panels))
    for count, (panel, ax, (traces, shapes, _, _, _)) in zip(expected, _panels(drawn, name),
                                                            strict=True):
        static, spec = _static_items(ax), _spec_items(traces, shapes)
        labels = _seed_labels(panel)
        assert len(labels) == (count if table1 else 0), (name, panel.title, labels)
        for label in labels:
            assert label in static and label in spec, (name, label)
        legend = [t.get_text() for t in ax.get_legend().get_texts()] if ax.get_legend() else []
        drawn_seedlike = {label for label in [*static, *spec, *legend] if _seedlike(label)}
        if table1:
            assert set(labels) <= drawn_seedlike
        else:
            assert not drawn_seedlike, (name, drawn_seedlike)
            assert not [m for m in panel.markers if m.role == "hypothesis"]
    if name == "mismatch" and table1:  # Table 1's hypotheses are marked, and keyed
        assert any(m.role == "hypothesis" for p in drawn[name][0].panels for m in p.markers)
        assert all(any(k.label.startswith("hypothesis") for k in p.keys)
                   for p in drawn[name][0].panels)


def test_the_seed_figures_follow_the_values_not_the_file_name(table1_reproduction):
    """Table 1's values under another name still get the seed's markers; Table 1 with one
    value moved by 1e-6 does not."""
    params = table1_reproduction.params
    renamed = dataclasses.replace(params, source="elsewhere/my_gyro.toml")
    assert is_table1(renamed) and shows_seed(dataclasses.replace(table1_reproduction,
                                                                 params=renamed))
    moved = dataclasses.replace(params, electronics=dataclasses.replace(
        params.electronics, Kv=tuple(v * (1 + 1e-6) for v in params.electronics.Kv)))
    moved_rep = dataclasses.replace(table1_reproduction, params=moved)
    assert not shows_seed(moved_rep)
    for build in (dict(FIGURES)["fig4_rate_coupling"], dict(FIGURES)["max_excitation"]):
        model = build(moved_rep)
        assert not any(_seed_labels(p) for p in model.panels)
        ax = draw(model).axes[0]
        assert not [line for line in ax.get_lines() if _seedlike(line.get_label())]
        assert not [t for t in interactive.plots_of(model)[0].data if _seedlike(t["name"])]


# --- injected cases: both renderers follow the model ------------------------------------------


def test_an_injected_unstable_loop_is_flagged_and_faint_in_both(rep):
    key = seed_loop("inner")
    injected = dataclasses.replace(rep, loops={**rep.loops, key: LoopStability(
        "continuous", "unstable", 444.0)})
    model = dict(FIGURES)["fig4_rate_coupling"](injected)
    ax = draw(model).axes[0]  # the paper formulation
    plot = interactive.plots_of(model)[0]
    name = f"inner D(s) ({NOT_EVIDENCE})"
    (line,) = [line for line in ax.get_lines() if line.get_label() == name]
    (trace,) = [t for t in plot.data if t["name"] == name]
    assert line.get_alpha() == trace["opacity"] == FAINT_OPACITY
    assert line.get_linewidth() == trace["line"]["width"] < 1.0
    flagged = [line.get_label() for line in ax.get_lines() if NOT_EVIDENCE in line.get_label()]
    assert flagged == [name] == [t["name"] for t in plot.data if NOT_EVIDENCE in t["name"]]


def test_no_whirl_modes_is_said_in_both(rep):
    """An anisotropic set has no whirl modes: no return-difference curve, the panel says
    why, in both."""
    comparison = dataclasses.replace(rep.design_comparison, return_difference={})
    model = dict(FIGURES)["robust_design"](dataclasses.replace(rep,
                                                               design_comparison=comparison))
    (panel,) = model.panels
    assert not panel.curves and not panel.markers and panel.message
    (ax,) = draw(model).axes
    (plot,) = interactive.plots_of(model)
    assert ax.get_legend() is None and list(_static_items(ax)) == ["0 dB"]
    assert panel.message in [t.get_text() for t in ax.texts]
    assert panel.message in [a["text"] for a in plot.layout["annotations"]]
    assert all(t["name"] == "0 dB" for t in plot.data)


# --- the model's rules, on synthetic data -----------------------------------------------------

F = np.geomspace(0.1, 1000.0, 40)


def test_the_floor_rule_splits_a_curve_and_labels_its_pieces():
    partly = np.where(F < 100.0, -60.0, -400.0)  # three quarters data
    panel = db_panel("", [fm.Curve("partly", F, partly, "model", fm.Style("#000000")),
                          fm.Curve("whole", F, np.full(F.size, -np.inf), "removed",
                                   fm.Style("#ff0000"))],
                     fm.Axis("frequency (Hz)", "log"), "coupling (dB)")
    assert [c.label for c in panel.data_curves] == ["partly"]
    assert [c.label for c in panel.floor_curves] == ["partly: exact where in the band",
                                                     "whole: exact"]
    data = panel.data_curves[0].y
    assert np.all(data[F < 100.0] == -60.0) and np.all(np.isnan(data[F >= 100.0]))
    piece = panel.floor_curves[0].y
    assert np.all(piece[F >= 100.0] == -FLOOR_DB) and np.all(np.isnan(piece[F < 100.0]))
    assert panel.floor_curves[0].group == "partly"  # shown and hidden with its data
    assert panel.floor == fm.FloorBand("below", fm.FLOOR_BELOW_LABEL)
    assert panel.y.limits == (-61.0, -59.0)  # the data alone (flat: 1 dB), rounded out
    assert "−250 dB (floating-point floor)" in fm.FLOOR_BELOW_LABEL


def test_the_floor_above_the_markers_in_the_limits_and_a_top_cut():
    attenuation = fm.Curve("a", F, np.linspace(10.0, 300.0, F.size), "model",
                           fm.Style("#000000"))
    seed = fm.Markers("seed", [1.0], [-12.0], "circle", "#000000", "seed")
    panel = db_panel("", [attenuation], fm.Axis("f (Hz)", "log"), "attenuation (dB)",
                     floor_side="above", markers=[seed], max_db=160.0)
    assert panel.floor.side == "above" and panel.floor.label == fm.FLOOR_ABOVE_LABEL
    (piece,) = panel.floor_curves
    assert np.array_equal(np.isfinite(piece.y), attenuation.y >= FLOOR_DB)
    low, high = panel.y.limits
    assert low <= -12.0 and high == 160.0


def test_log_panels_leave_gaps_where_a_value_cannot_be_drawn():
    values = np.linspace(1.0, 100.0, F.size)
    values[[0, 1, 2]] = [0.0, -1.0, np.inf]
    panel = fm.log_panel("", [fm.Curve("c", F, values, "model", fm.Style("#000000"))],
                         fm.Axis("f (Hz)", "log"), "amplitude (mV)",
                         references=[fm.Reference("y", 0.5, "seed", fm.Style("#ff0000"),
                                                  role="seed")])
    (c,) = panel.curves
    assert np.all(np.isnan(c.y[:3])) and np.array_equal(c.y[3:], values[3:])
    low, high = panel.y.limits
    assert low < 0.5 and high > 100.0 and low > 0.3  # the reference in, 5 % of decades
    assert fm.log_limits([np.nan, -1.0]) is None


def test_flags_and_the_worst_of_several_loops():
    stable = LoopStability("continuous", "stable", -3.0)
    marginal = LoopStability("continuous", "marginal", 0.0)
    unstable = LoopStability("digital", "unstable", 1.01, "zoh")
    assert fm.worst([stable, marginal, unstable]) is unstable
    assert fm.worst([stable, marginal]) is marginal and fm.worst([]) is None
    assert fm.flagged_label("x", stable) == fm.flagged_label("x", None) == "x"
    assert fm.flagged_label("x", marginal) == "x (marginal)"
    assert fm.flagged_label("x", unstable) == f"x ({NOT_EVIDENCE})"
    faint = fm.curve("x", F, F, fm.Style("#000000", width=3.0), unstable)
    assert faint.style.opacity == FAINT_OPACITY and faint.style.width == fm.FAINT_WIDTH
    kept = fm.curve("x", F, F, fm.Style("#000000", width=3.0), marginal)
    assert kept.style.opacity == 1.0 and kept.style.width == 3.0 and kept.label == "x (marginal)"


def test_a_model_is_read_only_and_refuses_what_cannot_be_drawn():
    c = fm.Curve("c", [1.0, 2.0], [3.0, 4.0], "model", fm.Style("#000000"))
    with pytest.raises(ValueError):
        c.y[0] = 0.0  # read-only
    cases = [lambda: fm.Curve("c", [1.0], [1.0, 2.0], "model", fm.Style("#000")),
             lambda: fm.Curve("c", [1.0], [1.0], "data", fm.Style("#000")),
             lambda: fm.Style("#000", dash="wavy"),
             lambda: fm.Axis("t", "logit"),
             lambda: fm.Markers("m", [1.0], [1.0], "star", "#000", "seed"),
             lambda: fm.Reference("z", 0.0, "r", fm.Style("#000")),
             lambda: db_panel("", [c], fm.Axis("t"), "dB", floor_side="left"),
             lambda: fm.FigureModel("f", "t", (fm.Panel("", fm.Axis("t"), fm.Axis("t"),
                                                        cell=(0, 1)),))]
    for case in cases:
        with pytest.raises(ConfigurationError) as error:
            case()
        assert "\n" not in str(error.value) and "figure model" in str(error.value)
    with pytest.raises(NotFoundError, match="fig5_nothing"):
        figure_model(None, "fig5_nothing")


def test_a_grid_without_a_free_cell_puts_its_legend_under_the_panels():
    def panel(cell):
        marks = fm.Markers("poles", [-1.0], [0.0], "x-thin", "#000000", "pole")
        return fm.Panel(f"p{cell}", fm.Axis("Re (rad/s)", "symlog", (-10.0, 1.0)),
                        fm.Axis("Im (Hz)", limits=(-1.0, 1.0)), markers=(marks,), cell=cell)

    full = fm.FigureModel("g", "grid", (panel((0, 0)), panel((0, 1))), (1, 2),
                          shared_legend=True, legend_title="kinds")
    figure = draw(full)
    (legend,) = figure.legends
    assert [t.get_text() for t in legend.get_texts()] == ["poles"]
    assert legend.get_title().get_text() == "kinds"
    (plot,) = interactive.plots_of(full)
    assert [t["showlegend"] for t in plot.data] == [True, False]  # one entry for both
    assert plot.layout["xaxis2"]["matches"] == "x"
