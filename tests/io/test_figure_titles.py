"""Figure legibility: titles wrapped inside the figure (simulate, sweep/compare/fit), the
model drawn above dense measured points, and overlapping series told apart in the error
panels."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import SimulationResult
from mesg.io.bode_figure import DENSE_POINTS, MODEL_ZORDER, ComparedPath, comparison_figure
from mesg.io.run_plot import render, run_figure, wrapped_suptitle

#: As long as simulate's title of the trial's gyro (loop, DSP and parameter sets).
LONG_TITLE = ("rate_y ramp: the full loop (rigid-body, stiffness-comp 1, inner damped, "
              "outer paper), digital (tustin prewarped at 1533 Hz, the design's crossover; "
              "20000 Hz, compute delay 0.25 samples); true plant: a/very/long/path/g.toml; "
              "nominal (designs Gc, builds Kc, D, O): g.toml + nom18k.toml (UNSTABLE LOOP)")


def _inside(figure) -> None:
    """The title's box, once drawn, lies inside the figure's."""
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    box = figure._suptitle.get_window_extent(canvas.get_renderer())
    frame = figure.bbox
    assert box.x0 >= frame.x0 and box.x1 <= frame.x1, (box, frame)
    assert box.y0 >= frame.y0 and box.y1 <= frame.y1, (box, frame)


def _run() -> SimulationResult:
    t = 5e-5 * np.arange(2000)
    signals = {name: np.zeros(t.size) for name in ("rate_x", "rate_y", "excite_x",
                                                    "excite_y", *Y_NAMES)}
    signals["rate_y"] = 0.1 * t
    signals["drive_x"] = -0.2 * t
    return SimulationResult(t, signals, np.zeros(t.size, bool))


def _path(label: str, points: int, offset: float = 0.0) -> ComparedPath:
    f = np.logspace(0, 3, points)
    model = 1.0 / (1.0 + 1j * f / 100.0)
    measured = model * (1.0 + offset)
    dense = np.logspace(0, 3, 400)
    return ComparedPath(label, f, measured, model, dense, 1.0 / (1.0 + 1j * dense / 100.0))


def test_a_long_simulate_title_is_wrapped_inside_the_figure():
    figure = run_figure(_run(), LONG_TITLE, input_name="rate_y")
    _inside(figure)
    title = figure._suptitle.get_text()
    assert title.count("\n") >= 2  # 8 inches at 10 pt cannot hold it in two lines
    assert title.split() == LONG_TITLE.split()  # wrapped, nothing dropped


def test_the_unwrapped_title_would_not_fit():
    """The check itself: a title set without wrapping runs off the figure."""
    figure = run_figure(_run(), "short", input_name="rate_y")
    figure.suptitle(LONG_TITLE, fontsize=10)
    with pytest.raises(AssertionError):
        _inside(figure)


def test_a_comparison_title_is_wrapped_inside_the_figure():
    figure = comparison_figure([_path("excite_x→pos_x", 11), _path("excite_x→pos_y", 11)],
                               "mesg sweep --test inner-verify (virtual 35670A) vs digital "
                               "model; " + LONG_TITLE)
    _inside(figure)


def test_an_explicit_line_break_is_kept():
    figure = run_figure(_run(), "short", input_name="rate_y")
    title = wrapped_suptitle(figure, "first line\nsecond line")
    assert title.get_text() == "first line\nsecond line"


def test_the_model_is_drawn_above_dense_measured_points():
    figure = comparison_figure([_path("ch1→ch2", 401)], "fit")
    magnitude = figure.axes[0]
    model = next(line for line in magnitude.get_lines()
                 if line.get_label() == "model ch1→ch2")
    markers = [line for line in magnitude.get_lines() if line.get_marker() not in
               ("None", None, "")]
    assert markers
    assert model.get_zorder() == MODEL_ZORDER
    assert all(model.get_zorder() > m.get_zorder() for m in markers)
    # dense: smaller, thinner and half transparent, against a sparse sweep's
    sparse = comparison_figure([_path("ch1→ch2", 21)], "fit").axes[0]
    sparse_marker = next(line for line in sparse.get_lines()
                         if line.get_marker() not in ("None", None, ""))
    assert 401 > DENSE_POINTS
    assert markers[0].get_markersize() < sparse_marker.get_markersize()
    assert markers[0].get_alpha() < 1.0


def test_overlapping_error_series_differ_in_size_and_have_a_legend():
    figure = comparison_figure([_path("excite_x→pos_y", 11), _path("excite_x→pos_x", 11)],
                               "sweep")
    error_db = figure.axes[2]
    legend = error_db.get_legend()
    assert legend is not None
    assert [text.get_text() for text in legend.get_texts()] == ["excite_x→pos_y",
                                                                "excite_x→pos_x"]
    first, second = (line for line in error_db.get_lines()
                     if line.get_marker() not in ("None", None, ""))
    # the later series, drawn on top, is smaller: the earlier shows around it
    assert second.get_markersize() < 0.7 * first.get_markersize()
    assert second.get_marker() != first.get_marker()
    assert render(figure)[:4] == b"\x89PNG"


def test_a_split_panels_two_clip_notes_do_not_overlap():
    """drive_x and drive_y on scales of their own (1000x apart), both running away in
    the blow-up: each scale's note on a row of its own."""
    t = 5e-5 * np.arange(4000)
    signals = {name: np.zeros(t.size) for name in ("rate_x", "rate_y", "excite_x",
                                                    "excite_y", *Y_NAMES)}
    signals["drive_x"] = np.sin(2 * np.pi * 10 * t)
    signals["drive_y"] = 1e-3 * np.sin(2 * np.pi * 10 * t)
    saturated = t >= 0.15
    signals["drive_x"][saturated] = 400.0
    signals["drive_y"][saturated] = -300.0
    for name in Y_NAMES:
        signals[name][t >= 0.18] = np.nan
    result = SimulationResult(t, signals, saturated, lost_at_s=0.18)
    figure = run_figure(result, "test", input_name="rate_x")
    notes = [text for ax in figure.axes for text in ax.texts
             if text.get_text().startswith("clipped: drive_")]
    assert sorted(n.get_text().split()[1] for n in notes) == ["drive_x", "drive_y"]
    assert notes[0].get_position()[1] != notes[1].get_position()[1]
