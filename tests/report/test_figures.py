"""The reproduction's figures show the physics (issue 10): exact decouplings as a labelled
floor band instead of −400 dB noise, axes scaled to the curves, the seed's figures at
their frequency, unstable loops faint and named, poles under one marker counted."""

from __future__ import annotations

import numpy as np
import pytest

from mesg.claims import FLOOR_DB, NOT_EVIDENCE
from mesg.figures.model import Axis, Curve, FigureModel, Markers, Style, db_panel
from mesg.plots import (
    digital_floor,
    draw,
    fig4_rate_coupling,
    fig6_position_coupling,
    fig8_outer_coupling,
    fig10_closed_loop,
    overlapping,
    pole_map,
    scale_factor,
)

F = np.logspace(-1, 3, 50)


def _curve(label: str, values) -> Curve:
    return Curve(label, F, np.broadcast_to(values, F.shape), "model", Style("#1f77b4"))


def _draw_db(curves: list[Curve], marks: tuple[float, ...] = (), *,
             exact_side: str = "below"):
    """The axes of a one-panel figure model of ``curves`` in dB (the floor rule of
    :func:`mesg.figures.model.db_panel`), ``marks`` as the seed's markers at 1 Hz."""
    markers = [Markers("seed", [1.0] * len(marks), marks, "circle", "#000000", "seed")
               ] if marks else []
    panel = db_panel("", curves, Axis("frequency (Hz)", "log"), "coupling (dB)",
                     floor_side=exact_side, markers=markers)
    (ax,) = draw(FigureModel("synthetic", "synthetic", (panel,))).axes
    return ax


def _data_lines(ax) -> list:
    return [line for line in ax.get_lines() if not line.get_label().startswith("_")]


# --- the floor band, on synthetic curves ----------------------------------------------


def test_an_exact_coupling_goes_to_a_band_below_the_data_not_to_minus_400_db():
    noise = -330.0 - 70.0 * np.random.default_rng(1).random(F.size)  # an exact zero's dB
    ax = _draw_db([_curve("physics", -40.0 + 10 * np.log10(F)), _curve("exact", noise)])
    low, high = ax.get_ylim()
    # the data span −50…−10 dB: axis −60…0 dB rounded out, then the band below −60 dB
    assert -90.0 <= low < -60.0 and high == 0.0
    assert all(-60.0 <= t <= high for t in ax.get_yticks())  # no tick inside the band
    lines = {line.get_label(): line for line in _data_lines(ax)}
    assert set(lines) == {"physics", "exact: exact"}
    band_line = lines["exact: exact"].get_ydata()
    assert np.all(band_line < -60.0) and np.all(band_line > low)  # inside the band
    assert np.ptp(band_line) == 0.0  # drawn flat: no noise
    texts = [t.get_text() for t in ax.texts]
    assert any(f"below −{FLOOR_DB:.0f} dB" in t for t in texts), texts


def test_an_exact_attenuation_goes_to_a_band_above():
    ax = _draw_db([_curve("finite", 80.0 - 20 * np.log10(F)),
                   _curve("continuous", np.full(F.size, np.inf))], exact_side="above")
    low, high = ax.get_ylim()
    assert high > 120.0 and high < FLOOR_DB and low >= 10.0 - 20
    assert any(f"above {FLOOR_DB:.0f} dB" in t.get_text() for t in ax.texts)


def test_a_curve_partly_at_the_floor_keeps_its_finite_part():
    values = np.where(F < 100, -60.0, -300.0)  # three quarters data
    ax = _draw_db([_curve("partly", values)])
    lines = {line.get_label(): line for line in _data_lines(ax)}
    data = np.asarray(lines["partly"].get_ydata(), dtype=float)
    assert np.all(data[F < 100] == -60.0) and np.all(np.isnan(data[F >= 100]))
    assert "partly: exact where in the band" in lines


def test_a_curve_mostly_at_the_floor_sets_no_range():
    values = np.full(F.size, -320.0)
    values[[10, 11]] = -246.0  # rounding noise just short of the floor
    ax = _draw_db([_curve("data", np.full(F.size, -30.0)), _curve("exact", values)])
    assert ax.get_ylim()[0] > -100.0
    # its two points short of the floor are drawn in the band with the rest, one entry
    labels = [line.get_label() for line in _data_lines(ax)]
    assert labels == ["data", "exact: exact"]
    band = np.asarray(_data_lines(ax)[1].get_ydata(), dtype=float)
    assert np.all(np.isfinite(band)) and np.ptp(band) == 0.0


def test_marks_widen_the_axis_and_no_band_without_an_exact_curve():
    ax = _draw_db([_curve("a", np.full(F.size, -20.0))], marks=(-146.0,))
    low, high = ax.get_ylim()
    assert low <= -146.0 and high >= -20.0 and low > -FLOOR_DB
    assert not ax.texts and not ax.patches


def test_overlapping_counts_the_poles_one_marker_covers():
    # a double pole, a conjugate pair 0.05 Hz apart on a 1000 Hz axis, two poles far apart
    pair = -185.0 + 2j * np.pi * np.array([0.05, -0.05])
    poles = np.array([-1e4 + 2j * np.pi * 400, -1e4 + 2j * np.pi * 400, *pair, -5.0, -5000.0])
    groups = overlapping(poles, 1000.0)
    assert [count for _, count in groups] == [2, 2]
    assert groups[0][0] == poles[0] and groups[1][0] == pair[0]
    # a tenth of a decade apart on the symlog axis is two markers
    assert overlapping(np.array([-1000.0, -1260.0]), 1000.0) == []
    assert overlapping(np.array([-1000.0, -1010.0]), 1000.0) == [(-1000 + 0j, 2)]


def test_nan_is_a_gap_and_the_far_side_of_the_floor_is_data():
    values = np.full(F.size, -40.0)
    values[5] = np.nan
    values[6] = 300.0  # a coupling of +300 dB is no exact zero
    ax = _draw_db([_curve("data", values)])
    assert [line.get_label() for line in _data_lines(ax)] == ["data"]
    assert not ax.patches  # no band
    assert ax.get_ylim()[1] >= 300.0


# --- the reproduction's figures -------------------------------------------------------


@pytest.fixture(scope="module")
def rep(table1_reproduction):
    return table1_reproduction


def _legend_texts(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_fig4_is_scaled_to_the_physics_and_names_the_exact_curves(rep):
    figure = fig4_rate_coupling(rep)
    for ax in figure.axes:
        low, high = ax.get_ylim()
        assert -200.0 < low < -146.0 and 10.0 < high < 40.0, ax.get_title()
        assert any(t.endswith(": exact") for t in _legend_texts(ax)), ax.get_title()
        # the seed's abstract and conclusion figures are at 1 Hz, where the seed states them
        for line in ax.get_lines():
            if line.get_label().startswith("seed"):
                assert np.all(np.asarray(line.get_xdata()) == 1.0)
    assert all(np.all(np.asarray(line.get_ydata(), float)[np.isfinite(
        np.asarray(line.get_ydata(), float))] > -FLOOR_DB) for ax in figure.axes
        for line in ax.get_lines())


def test_fig6_and_fig8_draw_the_removed_paths_in_the_band(rep):
    for figure in (fig6_position_coupling(rep), fig8_outer_coupling(rep)):
        (ax,) = figure.axes
        assert ax.get_ylim()[0] > -200.0
        exact = [t for t in _legend_texts(ax) if t.endswith(": exact")]
        assert len(exact) == 1, _legend_texts(ax)


def test_fig10_fills_its_axis_with_the_three_cases(rep):
    (ax,) = fig10_closed_loop(rep).axes
    low, high = ax.get_ylim()
    values = np.concatenate([np.asarray(line.get_ydata(), float) for line in ax.get_lines()
                             if line.get_label().startswith("C")])
    assert high - low <= (values.max() - values.min()) * 1.6 + 2.0
    assert low <= values.min() and high >= values.max()
    title = fig10_closed_loop(rep).get_suptitle()
    assert "Kc only" not in title and "k = 0, 1, 2" in title


def test_scale_factor_shows_both_formulations_apart_from_the_reference_lines(rep):
    figure = scale_factor(rep)
    absolute, deviation = figure.axes
    assert deviation.get_ylabel() == "deviation (%)"
    lines = {line.get_label(): line for line in deviation.get_lines()}
    rigid = np.asarray(lines["rigid-body formulation"].get_ydata())
    f = np.asarray(lines["rigid-body formulation"].get_xdata())
    seed = lines[next(k for k in lines if k.startswith("seed"))].get_ydata()[0]
    # below 1 Hz the rigid body's scale factor is H/Kv: 0 % deviation; the seed sits at −0.72 %
    assert np.max(np.abs(rigid[f < 1.0])) < 0.05
    assert seed == pytest.approx(-0.72, abs=0.02)
    low, high = deviation.get_ylim()
    assert low < seed < high


def test_pole_map_counts_overlapping_poles_and_keeps_legends_off_the_poles(rep):
    figure = pole_map(rep)
    # every loop with a stability report, the rigid body's full loop with its own O too
    assert len(figure.axes) == len(rep.stability) == 9 and len(figure.legends) == 1
    assert all(ax.get_legend() is None for ax in figure.axes)
    counts = [t.get_text() for ax in figure.axes for t in ax.texts]
    # the decoupled loops are two identical axes: their real poles are double
    assert sum(t == "×2" for t in counts) >= 10
    legend = [t.get_text() for t in figure.legends[0].get_texts()]
    assert {"loop mode", "hidden", "exogenous (case angle)"} <= set(legend)
    # the legend sits in the grid's free cell (the paper row has a panel fewer), inside
    # the figure and clear of every panel
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    box = figure.legends[0].get_window_extent(FigureCanvasAgg(figure).get_renderer())
    frame = figure.bbox
    assert frame.x0 <= box.x0 < box.x1 <= frame.x1 and frame.y0 <= box.y0 < box.y1 <= frame.y1
    assert not any(box.overlaps(ax.get_window_extent()) for ax in figure.axes)
    titles = [ax.get_title() for ax in figure.axes]
    assert "full, rigid-body, rigid-body O(s)\nmarginal" in titles
    assert sum(t.endswith("\nstable") for t in titles) == 8
    # row by row: the rigid body's five loops on top, the paper formulation's four under
    assert all("rigid-body" in t for t in titles[:5])
    assert not any("rigid-body" in t for t in titles[5:])
    for ax in figure.axes[5:]:  # the bottom row has a free cell, and the legend in it
        assert ax.get_subplotspec().rowspan.start == 1
    # one Re axis: the same limits and ticks in every panel, all poles inside
    limits = {ax.get_xlim() for ax in figure.axes}
    assert len(limits) == 1
    (low, high), reals = limits.pop(), [p.value.real for r in rep.stability.values()
                                        for p in r.poles]
    assert low < min(reals) and max(reals) < high


def test_digital_floor_draws_unstable_implementations_faint(rep):
    figure = digital_floor(rep)
    unstable = [line for ax in figure.axes for line in ax.get_lines()
                if NOT_EVIDENCE in line.get_label()]
    stable = [line for ax in figure.axes for line in ax.get_lines()
              if "Tustin" in line.get_label()]
    assert unstable and stable
    assert all((line.get_alpha() or 1.0) < 0.5 for line in unstable)
    assert all((line.get_alpha() or 1.0) == 1.0 for line in stable)
    for ax in figure.axes:
        assert ax.get_legend().get_title().get_text().startswith("stability:")
        assert abs(ax.get_ylim()[0]) < FLOOR_DB and abs(ax.get_ylim()[1]) < FLOOR_DB


@pytest.mark.parametrize("build", [fig10_closed_loop, digital_floor],
                         ids=["legend inside", "legend below"])
def test_a_drawn_figure_is_laid_out_once_and_saved_in_one_draw(rep, build):
    """tight_layout's margins stay, but no layout engine is left on the figure: with one
    (even tight_layout's placeholder) savefig draws the whole figure twice per file."""
    import io

    figure = build(rep)
    assert figure.get_layout_engine() is None
    params = figure.subplotpars  # tight_layout's, not matplotlib's 0.125 / 0.9 / 0.11
    assert 0.0 < params.left < 0.125 and 0.9 < params.right < 1.0 and 0.0 < params.bottom < 0.5
    draws = []
    original = figure.draw
    figure.draw = lambda renderer: (draws.append(1), original(renderer))[1]
    figure.savefig(io.BytesIO(), format="png", dpi=110)
    figure.savefig(io.BytesIO(), format="svg")
    assert len(draws) == 2


def test_a_users_autolayout_setting_brings_no_layout_engine_back(rep):
    import matplotlib

    with matplotlib.rc_context({"figure.autolayout": True}):
        figure = fig10_closed_loop(rep)
    assert figure.get_layout_engine() is None
