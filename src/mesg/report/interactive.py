"""The interactive plots of ``report.html``: plotly.js specs of every figure's model.

Every figure of :data:`mesg.figures.FIGURES` is drawn a second time, from the same
renderer-neutral model as :mod:`mesg.plots` draws (:mod:`mesg.figures`), as one or
more interactive plots (zoom, pan, hover values, legend toggles): a plot per panel,
or one plot with a subplot per panel for a figure whose panels share a legend (the
pole map). The curves, labels, stability flags, floor bands and markers are the
model's; this module adds only what is plotly's: hover texts, the legend's place,
axis types and the plots' sizes. The specs are plain JSON (traces and layout);
plotly's Python API is not used (:mod:`mesg.report.page` embeds the plotly.js bundle
and draws them). Numbers are rounded to :data:`DIGITS` significant digits, which
keeps the page small (hover shows 4).

A panel's floor band (the floating-point floor, |dB| >= :data:`~mesg.claims.FLOOR_DB`)
is a separate shaded strip below (couplings) or above (attenuations) the plot, its
own y axis at ±FLOOR_DB, where the model's floor pieces are drawn.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mesg.claims import FLOOR_DB
from mesg.errors import ConfigurationError
from mesg.figures import FIGURE_NAMES, FIGURES
from mesg.figures.model import (
    Axis,
    Curve,
    FigureModel,
    Key,
    Markers,
    Panel,
    Reference,
)
from mesg.reproduction import Reproduction

__all__ = ["DIGITS", "FIGURE_NAMES", "Plot", "plot_specs", "plots_of"]

DIGITS = 6  # significant digits of the plotted numbers
_WIDTH_PX = 1040  # the plots' width in the page (max-width 1100 px)
_SYMBOLS = {"circle": "circle", "square": "square", "triangle-down": "triangle-down",
            "triangle-up": "triangle-up", "x": "x-open", "circle-open": "circle-open",
            "diamond-open": "diamond-open", "square-open": "square-open",
            "x-thin": "x-thin-open"}
_STRIP = {"below": "y2", "above": "y3"}  # the floor strips' y axes


@dataclass(frozen=True)
class Plot:
    """One interactive plot.

    Attributes
    ----------
    figure : str
        The name of the figure it belongs to (:data:`mesg.figures.FIGURES`).
    div : str
        The id of the element it is drawn in.
    data : tuple of dict
        plotly.js traces.
    layout : dict
        plotly.js layout.
    """

    figure: str
    div: str
    data: tuple[dict, ...]
    layout: dict


def _series(values) -> list[float | None]:
    """Rounded to :data:`DIGITS` significant digits; nan and infinities as None."""
    return [float(f"{v:.{DIGITS}g}") if math.isfinite(v) else None
            for v in np.asarray(values, dtype=float).ravel().tolist()]


def _unit(title: str) -> str:
    """The unit of an axis title: ``"coupling (dB)"`` -> ``dB``, ``"(dB, V/V)"`` -> ``dB``."""
    found = re.search(r"\(((?:[^()]|\([^()]*\))*)\)$", title)
    return found.group(1).split(",")[0].replace(" peak", "") if found else ""


def _text(text: str) -> str:
    return text.replace("\n", "<br>")


def _symlog(value: float, linthresh: float = 10.0) -> float:
    """Re p on a symlog axis: linear within ±``linthresh``, logarithmic beyond."""
    return math.copysign(math.log10(1.0 + abs(value) / linthresh), value)


def _coordinate(axis: Axis, value: float) -> float:
    """Where ``value`` is on ``axis`` in plotly's units (log10 on a log axis)."""
    if axis.scale == "log":
        return math.log10(value)
    return _symlog(value, axis.linthresh) if axis.scale == "symlog" else value


def _xs(axis: Axis, values) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    if axis.scale == "symlog":
        return np.sign(values) * np.log10(1.0 + np.abs(values) / axis.linthresh)
    return values


def _axis(axis: Axis) -> dict:
    """A plotly axis: type, title, range; a symlog axis as a linear one of transformed
    values, ticked with the real ones."""
    out = {"showline": True, "linecolor": "#444", "mirror": True, "ticks": "outside",
           "gridcolor": "#e4e4e4", "zeroline": False, "title": {"text": axis.title},
           "type": "log" if axis.scale == "log" else "linear"}
    if axis.scale == "log":
        out["exponentformat"] = "power"
    if axis.limits is not None:
        out["range"] = [_coordinate(axis, v) for v in axis.limits]
    if axis.ticks is not None:
        out["tickvals"] = [_coordinate(axis, t) for t in axis.ticks]
        out["ticktext"] = [("−" if t < 0 else "") + (f"{abs(t):g}" if abs(t) < 1e4 else
                                                     f"1e{math.log10(abs(t)):.0f}")
                           for t in axis.ticks]
    return out


def _line(c: Curve, unit: str, x: Axis, axis: str = "y", hover: str | None = None) -> dict:
    return {"type": "scatter", "mode": "lines", "name": c.label, "legendgroup": c.group,
            "showlegend": c.legend, "x": _series(_xs(x, c.x)), "y": _series(c.y),
            "yaxis": axis,
            # (a hoverformat on a log axis would format its tick labels too: per trace)
            "xhoverformat": ".4g", "opacity": c.style.opacity,
            "line": {"color": c.style.color, "dash": c.style.dash, "width": c.style.width},
            "hovertemplate": (hover or f"%{{y:.4g}} {unit}") + f"<extra>{c.label}</extra>"}


def _markers(m: Markers, x: Axis, unit: str) -> dict:
    """Markers: each point's note in its hover."""
    return {"type": "scatter", "mode": "markers", "name": m.label, "legendgroup": m.label,
            "showlegend": m.legend, "x": _series(_xs(x, m.x)), "y": _series(m.y),
            "customdata": [_text(n) for n in (m.notes or (m.label,) * m.x.size)],
            "marker": {"symbol": _SYMBOLS[m.symbol], "color": m.color, "size": 9,
                       "line": {"color": m.color, "width": 1.5}},
            "hovertemplate": ("%{customdata}<extra></extra>" if m.role == "pole" else
                              f"%{{customdata}}: %{{y:.4g}} {unit} at %{{x:.3g}} "
                              f"{_unit(x.title)}<extra></extra>")}


def _reference(ref: Reference, x_range: tuple[float, float], unit: str) -> dict:
    """A horizontal reference as a two-point line across the curves' x range (hover and
    legend like a curve)."""
    return {"type": "scatter", "mode": "lines", "name": ref.label, "legendgroup": ref.label,
            "showlegend": ref.legend, "x": _series(x_range), "y": _series([ref.value] * 2),
            "xhoverformat": ".4g", "opacity": ref.style.opacity,
            "line": {"color": ref.style.color, "dash": ref.style.dash,
                     "width": ref.style.width},
            "hovertemplate": f"%{{y:.4g}} {unit}<extra>{ref.label}</extra>"}


def _key(key: Key) -> dict:
    """A legend entry that explains a style: a trace with no point."""
    trace = {"type": "scatter", "name": key.label, "showlegend": True, "x": [None],
             "y": [None], "hoverinfo": "skip", "hovertemplate": "<extra></extra>"}
    if key.symbol is not None:
        trace.update(mode="markers", marker={"symbol": _SYMBOLS[key.symbol], "size": 9,
                                             "color": key.color})
    else:
        trace.update(mode="lines", line={"color": key.style.color, "dash": key.style.dash,
                                         "width": key.style.width})
    return trace


def _x_range(panel: Panel) -> tuple[float, float]:
    xs = np.concatenate([c.x for c in panel.curves] + [np.array([1.0])])
    xs = xs[np.isfinite(xs)]
    return float(xs.min()), float(xs.max())


def _shapes(panel: Panel, n: str = "") -> list[dict]:
    """Vertical references and spans, named in the legend."""
    shapes = []
    for ref in panel.references:
        if ref.axis == "x":
            shapes.append({"type": "line", "xref": f"x{n}", "x0": ref.value, "x1": ref.value,
                           "yref": f"y{n} domain", "y0": 0, "y1": 1,
                           "showlegend": ref.legend, "name": ref.label, "layer": "below",
                           "line": {"color": ref.style.color, "dash": ref.style.dash,
                                    "width": ref.style.width}})
    for span in panel.spans:
        shapes.append({"type": "rect", "xref": f"x{n}", "x0": span.x0, "x1": span.x1,
                       "yref": f"y{n} domain", "y0": 0, "y1": 1, "showlegend": True,
                       "name": span.label, "layer": "below", "fillcolor": span.color,
                       "line": {"width": 0}})
    return shapes


def _annotations(panel: Panel, n: str = "") -> list[dict]:
    """Point labels above their points, notes in the lower-left corner (the first at the
    top), the panel's message in its middle."""
    out = [{"text": p.text, "xref": f"x{n}", "yref": f"y{n}",
            "x": _coordinate(panel.x, p.x), "y": _coordinate(panel.y, p.y), "yshift": 9,
            "showarrow": False, "font": {"size": 9}} for p in panel.point_labels]
    out += [{"text": note.text, "xref": f"x{n} domain", "yref": f"y{n} domain", "x": 0.01,
             "y": 0.03 + 0.08 * (len(panel.notes) - 1 - i), "xanchor": "left",
             "yanchor": "bottom", "showarrow": False,
             "font": {"size": 11, "color": note.color}} for i, note in enumerate(panel.notes)]
    if panel.message:
        out.append({"text": panel.message, "xref": f"x{n} domain", "yref": f"y{n} domain",
                    "x": 0.5, "y": 0.5, "showarrow": False})
    return out


def _traces(panel: Panel, n: str = "") -> list[dict]:
    """The panel's traces on axes x{n}, y{n} (floor pieces on the strips'), in legend
    order: curves, floor pieces, references, markers, keys."""
    unit = _unit(panel.y.title)
    data = [_line(c, unit, panel.x, f"y{n}") for c in panel.data_curves]
    if panel.floor is not None:
        bound = "≤ −" if panel.floor.side == "below" else "≥ "
        data += [_line(c, unit, panel.x, _STRIP[panel.floor.side],
                       f"{bound}{FLOOR_DB:.0f} dB, exact") for c in panel.floor_curves]
    x_range = _x_range(panel)
    data += [_reference(r, x_range, unit) | {"yaxis": f"y{n}"} for r in panel.references
             if r.axis == "y"]
    data += [_markers(m, panel.x, unit) | {"yaxis": f"y{n}"} for m in panel.markers]
    data += [_key(k) | {"yaxis": f"y{n}"} for k in panel.keys]
    if n:
        for trace in data:
            trace["xaxis"] = f"x{n}"
    return data


def _legend_rows(names: Sequence[str]) -> int:
    """How many rows a horizontal legend of ``names`` takes across the plot (estimate)."""
    rows, used = 1, 0.0
    for name in names:
        width = 6.6 * len(name) + 48.0
        if used and used + width > _WIDTH_PX - 80:
            rows, used = rows + 1, 0.0
        used += width
    return rows


def _layout(title: str, subtitle: str, names: Sequence[str], *, height: int = 430,
            hovermode: str = "x unified", legend_title: str | None = None) -> dict:
    rows = _legend_rows(names) + (legend_title is not None)
    top = 70 if subtitle else 46
    # the legend in the bottom margin, under the x axis' title; the plot's height grows
    # with its rows, so that the axes keep theirs
    layout = {"title": {"text": _text(title), "x": 0.0, "xanchor": "left",
                        "font": {"size": 14}},
              "height": height + 24 * rows + top - 46,
              "margin": {"l": 72, "r": 24, "t": top, "b": 66 + 24 * rows},
              "paper_bgcolor": "white", "plot_bgcolor": "white", "hovermode": hovermode,
              "font": {"family": "sans-serif", "size": 12},
              "legend": {"orientation": "h", "x": 0.0, "xanchor": "left", "yref": "container",
                         "y": 0.0, "yanchor": "bottom", "font": {"size": 11}}}
    if subtitle:
        layout["title"]["subtitle"] = {"text": _text(subtitle), "font": {"size": 12}}
    if legend_title:
        layout["legend"]["title"] = {"text": legend_title, "side": "top"}
    return layout


def _floor_strip(layout: dict, panel: Panel) -> None:
    """The shaded strip of the floor band, below or above the plot, on its own y axis."""
    side, axis = panel.floor.side, _STRIP[panel.floor.side]
    bound = -FLOOR_DB if side == "below" else FLOOR_DB
    layout[f"yaxis{axis[1:]}"] = {
        "domain": [0.0, 0.07] if side == "below" else [0.93, 1.0],
        "range": [bound - 1.0, bound + 1.0], "fixedrange": True, "anchor": "x",
        "tickvals": [bound], "ticktext": [f"{'≤ −' if side == 'below' else '≥ '}{FLOOR_DB:.0f}"],
        "showgrid": False, "zeroline": False, "showline": True, "linecolor": "#444",
        "mirror": True}
    layout.setdefault("shapes", []).append(
        {"type": "rect", "xref": "paper", "x0": 0, "x1": 1, "yref": f"{axis} domain",
         "y0": 0, "y1": 1, "fillcolor": "#ececec", "line": {"width": 0}, "layer": "below"})
    layout.setdefault("annotations", []).append(
        {"text": panel.floor.label, "xref": "paper", "x": 0.995, "xanchor": "right",
         "yref": f"{axis} domain", "y": 0.5, "yanchor": "middle", "showarrow": False,
         "font": {"size": 10, "color": "#333"}, "bgcolor": "rgba(255,255,255,0.75)"})


def _panel_plot(model: FigureModel, panel: Panel, index: int) -> Plot:
    """One panel as a plot of its own."""
    data = _traces(panel)
    shapes = _shapes(panel)
    names = [t["name"] for t in data if t["showlegend"]] + [s["name"] for s in shapes
                                                            if s["showlegend"]]
    subtitle = panel.title if len(model.panels) > 1 else ""
    layout = _layout(model.title, subtitle, names, legend_title=panel.legend_title)
    layout["xaxis"] = _axis(panel.x) | {"unifiedhovertitle": {
        "text": f"%{{x:.4g}} {_unit(panel.x.title)}"}}
    layout["yaxis"] = _axis(panel.y)
    if panel.floor is not None:
        _floor_strip(layout, panel)
        layout["xaxis"]["anchor"] = "y2" if panel.floor.side == "below" else "y"
    layout["yaxis"]["domain"] = [0.1 if panel.floor and panel.floor.side == "below" else 0.0,
                                 0.9 if panel.floor and panel.floor.side == "above" else 1.0]
    layout.setdefault("shapes", []).extend(shapes)
    layout.setdefault("annotations", []).extend(_annotations(panel))
    return Plot(model.name, f"plot-{model.name}-{index}", tuple(data), layout)


def _grid_plot(model: FigureModel) -> Plot:
    """All panels as subplots of one plot, on the model's grid, one legend (an entry
    once), the x axes zoomed together."""
    rows, columns = model.grid
    # gaps for the axis titles between panels; the top 5 % for the panels' titles
    gap_x, gap_y = 0.045, 0.19
    width = (1.0 - gap_x * (columns - 1)) / columns
    height = (0.95 - gap_y * (rows - 1)) / rows
    data: list[dict] = []
    layout = _layout(model.title, "", [], height=360 * rows, hovermode="closest",
                     legend_title=(f"{model.legend_title}; Re axis linear within ±10 rad/s, "
                                   "logarithmic beyond." if model.legend_title else None))
    layout["annotations"], layout["shapes"] = [], []
    named: set[str] = set()
    for number, panel in enumerate(model.panels, start=1):
        n = "" if number == 1 else str(number)
        row, column = panel.cell
        x0, y0 = column * (width + gap_x), (rows - 1 - row) * (height + gap_y)
        if panel.floor is not None:
            raise ConfigurationError(f"figure model {model.name!r}: a floor band is drawn on "
                                     "a plot of its own, not in a grid of shared legend")
        for trace in _traces(panel, n):
            trace.update(xaxis=f"x{number}", yaxis=f"y{number}",
                         showlegend=trace["showlegend"] and trace["name"] not in named)
            named.add(trace["name"])
            data.append(trace)
        layout[f"xaxis{n}"] = _axis(panel.x) | {"domain": [x0, x0 + width],
                                                "anchor": f"y{number}"}
        layout[f"yaxis{n}"] = _axis(panel.y) | {"domain": [y0, y0 + height],
                                                "anchor": f"x{number}"}
        if column:
            layout[f"yaxis{n}"]["title"] = {"text": ""}
        if number > 1:  # zoom one panel's Re axis, zoom them all
            layout[f"xaxis{n}"]["matches"] = "x"
        layout["annotations"].append(
            {"text": _text(panel.title), "xref": "paper", "yref": "paper",
             "x": x0 + width / 2, "y": y0 + height + 0.01, "xanchor": "center",
             "yanchor": "bottom", "showarrow": False, "font": {"size": 11}})
        layout["annotations"] += _annotations(panel, n)
        layout["shapes"] += _shapes(panel, n)
    return Plot(model.name, f"plot-{model.name}-0", tuple(data), layout)


def plots_of(model: FigureModel) -> list[Plot]:
    """The interactive plots of one figure model: a plot per panel, or one plot of
    subplots when its panels share a legend."""
    if model.shared_legend:
        return [_grid_plot(model)]
    return [_panel_plot(model, panel, index) for index, panel in enumerate(model.panels)]


def plot_specs(rep: Reproduction) -> dict[str, list[Plot]]:
    """The interactive plots of each figure.

    Parameters
    ----------
    rep : Reproduction

    Returns
    -------
    dict
        Figure name (in :data:`mesg.figures.FIGURES` order) -> its plots.
    """
    return {name: plots_of(build(rep)) for name, build in FIGURES}
