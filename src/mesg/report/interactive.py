"""The interactive plots of ``report.html``: plotly.js specs of every reproduction figure.

Every figure of :data:`mesg.plots.FIGURES` is drawn a second time as one or more
interactive plots (zoom, pan, hover values, legend toggles). The specs are plain JSON
(traces and layout) built here from the :class:`~mesg.reproduction.Reproduction`, from
the same data as :mod:`mesg.plots`; plotly's Python API is not used
(:mod:`mesg.report.page` embeds the plotly.js bundle and draws them).

A value at the floating-point floor (|dB| >= :data:`~mesg.claims.FLOOR_DB`, an exact
zero or an exact decoupling) is no data point: it is drawn on a separate shaded strip
below (couplings) or above (attenuations) the plot, labelled as the floor, and the
y-range is set by the other values: a curve that is mostly at the floor does not
widen it either (its few points just short of the floor are rounding noise too).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mesg.claims import FLOOR_DB, NOT_EVIDENCE
from mesg.mismatch import SEED_ATTENUATION_10HZ_DB
from mesg.plots import (
    FIGURES,
    fig4_loops,
    flagged_label,
    floor_mask,
    pole_kind,
    variant_label,
)
from mesg.reproduction import (
    CONFIGURATIONS,
    SEED_POSITION_ATTENUATION_DB,
    STIFFNESS_CASES,
    Reproduction,
    seed_loop,
    suspension_stiffness,
)
from mesg.response import db, rate_coupling_db
from mesg.seed import SEED

FIGURE_NAMES = tuple(name for name, _ in FIGURES)
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")
_ABSTRACT = (SEED["coupling_kc_only_abstract_db"].value, SEED["coupling_full_abstract_db"].value)
_CONCLUSION = (SEED["coupling_kc_only_conclusion_db"].value,
               SEED["coupling_full_conclusion_db"].value)
_DIGITS = 6  # significant digits of the plotted numbers (hover shows 4)
_WIDTH_PX = 1040  # the plots' width in the page (max-width 1100 px)


@dataclass(frozen=True)
class Plot:
    """One interactive plot.

    Attributes
    ----------
    figure : str
        The name of the figure it belongs to (:data:`mesg.plots.FIGURES`).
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


@dataclass(frozen=True)
class Curve:
    """One line: its legend name, values and style."""

    name: str
    x: np.ndarray
    y: np.ndarray
    color: str
    dash: str = "solid"
    width: float = 1.8
    legend: bool = True
    group: str | None = None


def _series(values: np.ndarray) -> list[float | None]:
    """Rounded to :data:`_DIGITS` significant digits; nan and infinities as None."""
    return [float(f"{v:.{_DIGITS}g}") if math.isfinite(v) else None
            for v in np.asarray(values, dtype=float).ravel().tolist()]


def _line(curve: Curve, y: np.ndarray, unit: str, axis: str = "y",
          hover: str | None = None) -> dict:
    group = curve.group or curve.name
    faint = NOT_EVIDENCE in curve.name  # an unstable loop's curve: no data to read
    return {"type": "scatter", "mode": "lines", "name": curve.name, "legendgroup": group,
            "showlegend": curve.legend, "x": _series(curve.x), "y": _series(y), "yaxis": axis,
            # (a hoverformat on a log axis would format its tick labels too: per trace)
            "xhoverformat": ".4g", "opacity": 0.5 if faint else 1.0,
            "line": {"color": curve.color, "dash": curve.dash,
                     "width": min(curve.width, 1.0) if faint else curve.width},
            "hovertemplate": (hover or f"%{{y:.4g}} {unit}") + f"<extra>{curve.name}</extra>"}


def _marks(name: str, x: Sequence[float], y: Sequence[float], symbol: str, color: str,
           text: Sequence[str] | None = None, x_unit: str = "Hz") -> dict:
    """Markers (the seed's figures, hypotheses): ``text`` names each in the hover."""
    return {"type": "scatter", "mode": "markers", "name": name, "x": _series(np.array(x)),
            "y": _series(np.array(y)), "text": list(text or [name] * len(x)),
            "marker": {"symbol": symbol, "color": color, "size": 9,
                       "line": {"color": color, "width": 1.5}},
            "hovertemplate": f"%{{text}}: %{{y:.4g}} dB at %{{x:.3g}} {x_unit}<extra></extra>"}


def _nice_range(values: np.ndarray) -> list[float]:
    """The span of ``values`` widened by 5 % and rounded out to 10 dB (5 dB under 30 dB
    of span, 1 dB under 6 dB)."""
    if not values.size:
        return [-1.0, 1.0]
    low, high = float(values.min()), float(values.max())
    span = max(high - low, 1.0)
    step = 10.0 if span >= 30.0 else 5.0 if span >= 6.0 else 1.0
    return [step * math.floor((low - 0.05 * span) / step),
            step * math.ceil((high + 0.05 * span) / step)]


def _legend_rows(names: Sequence[str]) -> int:
    """How many rows a horizontal legend of ``names`` takes across the plot (estimate)."""
    rows, used = 1, 0.0
    for name in names:
        width = 6.6 * len(name) + 48.0
        if used and used + width > _WIDTH_PX - 80:
            rows, used = rows + 1, 0.0
        used += width
    return rows


def _layout(title: str, x_title: str, y_title: str, legend: Sequence[str], *,
            height: int = 430, x_log: bool = True, y_log: bool = False,
            hovermode: str = "x unified") -> dict:
    axis = {"showline": True, "linecolor": "#444", "mirror": True, "ticks": "outside",
            "gridcolor": "#e4e4e4", "zeroline": False}
    rows = _legend_rows(legend)
    unit = re.search(r"\((.+)\)$", x_title)
    # the legend in the bottom margin, under the x axis' title; the plot's height grows
    # with its rows, so that the axes keep theirs
    return {"title": {"text": title, "x": 0.0, "xanchor": "left", "font": {"size": 14}},
            "height": height + 24 * rows,
            "margin": {"l": 72, "r": 24, "t": 46, "b": 66 + 24 * rows},
            "paper_bgcolor": "white", "plot_bgcolor": "white", "hovermode": hovermode,
            "font": {"family": "sans-serif", "size": 12},
            "legend": {"orientation": "h", "x": 0.0, "xanchor": "left", "yref": "container",
                       "y": 0.0, "yanchor": "bottom", "font": {"size": 11}},
            "xaxis": {**axis, "type": "log" if x_log else "linear", "title": {"text": x_title},
                      "unifiedhovertitle": {"text": f"%{{x:.4g}} {unit.group(1) if unit else ''}"}},
            "yaxis": {**axis, "type": "log" if y_log else "linear",
                      "title": {"text": y_title}}}


def _floor_strip(layout: dict, axis: str, side: str) -> None:
    """A shaded strip of the layout, below (``side="below"``) or above the plot, on
    y axis ``axis``: the floating-point floor."""
    bound = -FLOOR_DB if side == "below" else FLOOR_DB
    layout[f"yaxis{axis[1:]}"] = {
        "domain": [0.0, 0.07] if side == "below" else [0.93, 1.0],
        "range": [bound - 1.0, bound + 1.0], "fixedrange": True, "anchor": "x",
        "tickvals": [bound], "ticktext": [f"{'≤ −' if side == 'below' else '≥ '}{FLOOR_DB:.0f}"],
        "showgrid": False, "zeroline": False, "showline": True, "linecolor": "#444",
        "mirror": True}
    text = (f"exact: {'below −' if side == 'below' else 'above '}{FLOOR_DB:.0f} dB "
            "(floating-point floor)")
    layout.setdefault("shapes", []).append(
        {"type": "rect", "xref": "paper", "x0": 0, "x1": 1, "yref": f"{axis} domain",
         "y0": 0, "y1": 1, "fillcolor": "#ececec", "line": {"width": 0}, "layer": "below"})
    layout.setdefault("annotations", []).append(
        {"text": text, "xref": "paper", "x": 0.995, "xanchor": "right", "yref":
         f"{axis} domain", "y": 0.5, "yanchor": "middle", "showarrow": False,
         "font": {"size": 10, "color": "#333"}, "bgcolor": "rgba(255,255,255,0.75)"})


def _db_plot(figure: str, index: int, title: str, curves: Sequence[Curve], y_title: str, *,
             marks: Sequence[dict] = (), shapes: Sequence[dict] = (),
             x_title: str = "frequency (Hz)") -> Plot:
    """Curves in dB, the floating-point floor on strips of its own (module docstring)."""
    data: list[dict] = []
    finite: list[np.ndarray] = [np.array([y for m in marks for y in m["y"] if y is not None])]
    strips = {"below": False, "above": False}
    companions: list[tuple[Curve, np.ndarray, str]] = []
    for curve in curves:
        y = np.asarray(curve.y, dtype=float)
        # nan is neither: a gap; a curve mostly at the floor is there wherever it is finite
        below, above = floor_mask(y, "below"), floor_mask(y, "above") & ~floor_mask(y, "below")
        shown = np.where(below | above, np.nan, y)
        floor = below | above
        finite.append(shown[np.isfinite(shown)])
        name = curve.name
        if floor.any():
            name += (": exact where on the floor strip" if np.isfinite(shown).any()
                     else ": exact (floor)")
        named = Curve(name, curve.x, y, curve.color, curve.dash, curve.width, curve.legend,
                      curve.group or name)
        if np.isfinite(shown).any():
            data.append(_line(named, shown, "dB"))
        for side, mask in (("below", below), ("above", above)):
            if mask.any():
                strips[side] = True
                bound = -FLOOR_DB if side == "below" else FLOOR_DB
                companions.append((named, np.where(mask, bound, np.nan), side))
    layout = _layout(title, x_title, y_title, [c.name for c in curves if c.legend]
                     + [m["name"] for m in marks])
    axes = {"below": "y2", "above": "y3"}
    for side in ("below", "above"):
        if strips[side]:
            _floor_strip(layout, axes[side], side)
    shown_names = {t["name"] for t in data}
    for curve, y, side in companions:
        bound = "≤ −" if side == "below" else "≥ "
        trace = _line(curve, y, "dB", axes[side], f"{bound}{FLOOR_DB:.0f} dB, exact")
        trace["showlegend"] = curve.legend and curve.name not in shown_names
        shown_names.add(curve.name)
        data.append(trace)
    layout["yaxis"]["range"] = _nice_range(np.concatenate(finite))
    layout["yaxis"]["domain"] = [0.1 if strips["below"] else 0.0,
                                 0.9 if strips["above"] else 1.0]
    layout["xaxis"]["anchor"] = "y2" if strips["below"] else "y"
    layout.setdefault("shapes", []).extend(shapes)
    return Plot(figure, f"plot-{figure}-{index}", tuple(data) + tuple(marks), layout)


def _log_plot(figure: str, index: int, title: str, curves: Sequence[Curve], y_title: str,
              unit: str, *, shapes: Sequence[dict] = ()) -> Plot:
    """Curves on log-log axes (values <= 0 or infinite left out)."""
    layout = _layout(title, "frequency (Hz)", y_title,
                     [c.name for c in curves] + [s["name"] for s in shapes if "name" in s],
                     y_log=True)
    layout["yaxis"]["exponentformat"] = "power"
    layout["shapes"] = list(shapes)
    data = [_line(c, np.where(np.asarray(c.y) > 0, c.y, np.nan), unit) for c in curves]
    return Plot(figure, f"plot-{figure}-{index}", tuple(data), layout)


def _vertical(x0: float, x1: float | None, name: str) -> dict:
    """A vertical line (``x1`` None) or band across the plot, named in the legend."""
    shape = {"type": "line" if x1 is None else "rect", "xref": "x", "x0": x0,
             "x1": x0 if x1 is None else x1, "yref": "paper", "y0": 0, "y1": 1,
             "showlegend": True, "name": name, "layer": "below"}
    if x1 is None:
        shape["line"] = {"color": "#000", "width": 1, "dash": "dot"}
    else:
        shape.update(fillcolor="#e8e8e8", line={"width": 0})
    return shape


# --- the figures ------------------------------------------------------------------------


def _fig4(rep: Reproduction) -> list[Plot]:
    plots = []
    for index, model in enumerate(("paper", "rigid-body")):
        dashes = ("dot", "solid", "dash", "dashdot", "longdash")
        curves = []
        for color, dash, (label, options) in zip(COLORS, dashes, fig4_loops(model),
                                                 strict=False):
            frf = rep.response(options)
            curves.append(Curve(flagged_label(label, rep.loop_status(options)), frf.frequency_hz,
                                rate_coupling_db(frf), color, dash))
        marks = [_marks("seed abstract (1 Hz)", [1.0, 1.0], _ABSTRACT, "triangle-down", "#000",
                        text=["seed abstract, Kc only", "seed abstract, full"]),
                 _marks("seed conclusion (1 Hz)", [1.0, 1.0], _CONCLUSION, "triangle-up",
                        "#d62728", text=["seed conclusion, Kc only", "seed conclusion, full"])]
        plots.append(_db_plot("fig4_rate_coupling", index,
                              f"Fig. 4, {model} formulation: |rate_x→rate_out_x| / "
                              "|rate_x→rate_out_y|", curves, "coupling (dB)", marks=marks))
    return plots


def _fig6(rep: Reproduction) -> list[Plot]:
    i1, i2 = rep.response(seed_loop("stiffness")), rep.response(seed_loop("inner"))

    def named(label: str, configuration: str) -> str:
        return flagged_label(label, rep.loop_status(seed_loop(configuration)))

    curves = [Curve(named("I1: without D(s)", "stiffness"), i1.frequency_hz,
                    db(i1.path("excite_x", "pos_y")), COLORS[0]),
              Curve(named("I2: with D(s) (Eq. 12)", "inner"), i2.frequency_hz,
                    db(i2.path("excite_x", "pos_y")), COLORS[1], "dash")]
    return [_db_plot("fig6_position_coupling", 0, "Fig. 6: position coupling excite_x → pos_y",
                     curves, "|pos_y / excite_x| (dB, V/V)")]


def _fig8(rep: Reproduction) -> list[Plot]:
    inner, full = rep.response(seed_loop("inner")), rep.response(seed_loop("full"))
    f = inner.frequency_hz

    def named(label: str, configuration: str) -> str:
        return flagged_label(label, rep.loop_status(seed_loop(configuration)))

    curves = [Curve(named("O1: excite_x → drive_y (no O)", "inner"), f,
                    db(inner.path("excite_x", "drive_y")), COLORS[0], width=3.5),
              Curve(named("O2: excite_x → rate_out_y (seed O), on O1", "full"), f,
                    db(full.path("excite_x", "rate_out_y")), COLORS[1], "dash"),
              Curve(named("excite_x → drive_x (no O)", "inner"), f,
                    db(inner.path("excite_x", "drive_x")), COLORS[2], "dot"),
              Curve(named("excite_x → rate_out_x (seed O): removed", "full"), f,
                    db(full.path("excite_x", "rate_out_x")), COLORS[3], "dashdot")]
    return [_db_plot("fig8_outer_coupling", 0, "Fig. 8: the outer decoupler on the excitation "
                     "path", curves, "|output / excite_x| (dB, V/V)")]


def _fig10(rep: Reproduction) -> list[Plot]:
    curves = []
    for color, case in zip(COLORS, STIFFNESS_CASES, strict=False):
        frf = rep.response(case.options)
        curves.append(Curve(flagged_label(f"{case.name}: k = {case.k:g}",
                                     rep.loop_status(case.options)),
                            frf.frequency_hz, db(frf.path("excite_x", "pos_x")), color))
    return [_db_plot("fig10_closed_loop", 0, "Fig. 10: closed loop excite_x → pos_x (no "
                     "decoupler)", curves, "|pos_x / excite_x| (dB, V/V)",
                     shapes=[_vertical(10.0, 100.0, "10–100 Hz")])]


def _fig11(rep: Reproduction) -> list[Plot]:
    f = rep.response(STIFFNESS_CASES[0].options).frequency_hz
    curves = [Curve(flagged_label(f"{case.name}: k = {case.k:g}", rep.loop_status(case.options)), f,
                    suspension_stiffness(rep.design, rep.params, case.k, f), color)
              for color, case in zip(COLORS, STIFFNESS_CASES, strict=False)]
    ref = rep.design.reference_hz
    line = _vertical(ref, None, f"+{rep.design.stiffness_increase_pct:.1f} % at {ref:.3g} Hz")
    return [_log_plot("fig11_stiffness", 0, "Fig. 11: suspension stiffness "
                      "|Ks Ka Kv Gc − (1 − k) Kn|", curves, "stiffness (N m/rad)", "N m/rad",
                      shapes=[line])]


def _scale_factor(rep: Reproduction) -> list[Plot]:
    to_dps = math.pi / 180 * 1e3
    curves = []
    for color, dash, width, model in ((COLORS[0], "solid", 1.8, "paper"),
                                      (COLORS[1], "dash", 3.0, "rigid-body")):
        options = seed_loop("stiffness", model)
        frf = rep.response(options)
        curves.append(Curve(flagged_label(f"{model} formulation", rep.loop_status(options)),
                            frf.frequency_hz, np.abs(frf.path("rate_x", "drive_y")) * to_dps,
                            color, dash, width))
    kv = rep.params.electronics.Kv
    ideal = rep.params.rotor.H / kv[1] * to_dps  # rate_x is rebalanced by the y torquer
    seed = SEED["scale_factor_mv_per_dps"].value
    f = curves[0].x
    reference = "H/Kv" if kv[0] == kv[1] else "H/Kv_y"
    curves += [Curve(f"{reference} = {ideal:.2f}", f[[0, -1]], np.array([ideal, ideal]),
                     "#000", "dot", 1.2),
               Curve(f"seed {seed:g}", f[[0, -1]], np.array([seed, seed]), "#d62728", "dash",
                     1.2)]
    absolute = _log_plot("scale_factor", 0, "Scale factor (seed §2.1): |rate_x → drive_y|, "
                         "stiffness compensation, no decoupler", curves,
                         "scale factor (mV/(°/s))", "mV/(°/s)")
    # where the formulations and the seed part: the deviation from the reference, in %
    deviations = [Curve(c.name, c.x, 100.0 * (c.y / ideal - 1.0), c.color, c.dash, c.width)
                  for c in curves]
    rigid = deviations[1]
    spread = [abs(100.0 * (seed / ideal - 1.0)),
              float(np.max(np.abs(rigid.y[rigid.x <= 10.0]), initial=0.0))]
    limit = max(5.0, 5.0 * math.ceil(1.3 * max(spread) / 5.0))
    layout = _layout(f"Deviation from {reference} (±{limit:g} %)", "frequency (Hz)",
                     "deviation (%)", [c.name for c in deviations])
    layout["yaxis"]["range"] = [-limit, limit]
    deviation = Plot("scale_factor", "plot-scale_factor-1",
                     tuple(_line(c, c.y, "%") for c in deviations), layout)
    return [absolute, deviation]


def _symlog(x: float) -> float:
    """Re p on the pole map's axis: linear within ±10 rad/s, logarithmic beyond."""
    return math.copysign(math.log10(1.0 + abs(x) / 10.0), x)


_POLE_KINDS = (("loop mode", "x-thin-open", "#000"), ("hidden", "circle-open", "#1f77b4"),
               ("rotor mode kept by a cancellation", "diamond-open", "#ff7f0e"),
               ("exogenous (case angle)", "square-open", "#2ca02c"))


def _pole_text(pole, count: int) -> str:
    p = pole.value
    parts = [f"p = {p.real:.5g} {'+' if p.imag >= 0 else '−'} {abs(p.imag):.5g}j rad/s",
             f"{pole.frequency_hz:.4g} Hz, ζ = {pole.damping:.3g}, block: {pole.block}"]
    parts += [pole.note] if pole.note else []
    parts += [f"{count} poles at this place"] if count > 1 else []
    return "<br>".join(parts)


def _pole_map(rep: Reproduction) -> list[Plot]:
    data: list[dict] = []
    layout = _layout("Closed-loop poles of the whole interconnection (proper compensation; "
                     "plain: none)", "", "", [k for k, _, _ in _POLE_KINDS] + ["×" * 60],
                     height=720,
                     x_log=False, hovermode="closest")
    axis = {key: layout.pop(key) for key in ("xaxis", "yaxis")}
    layout["annotations"] = []
    reals, imags = [], []
    legend: set[str] = set()
    for row, model in enumerate(("rigid-body", "paper")):
        for col, configuration in enumerate(CONFIGURATIONS):
            n = 4 * row + col + 1
            options = seed_loop(configuration, model)
            report = rep.stability_report(options)
            values = np.array([p.value for p in report.poles])
            reals += [p.real for p in values]
            imags += [abs(p.imag) / (2 * math.pi) for p in values]
            for kind, symbol, color in _POLE_KINDS:
                chosen = [(p, int(np.sum(np.abs(values - p.value)
                                         <= 1e-6 * abs(p.value) + 1e-9)))
                          for p in report.poles if pole_kind(p) == kind]
                if not chosen:
                    continue
                data.append({
                    "type": "scatter", "mode": "markers+text", "name": kind,
                    "legendgroup": kind, "showlegend": kind not in legend,
                    "x": _series(np.array([_symlog(p.value.real) for p, _ in chosen])),
                    "y": _series(np.array([p.value.imag / (2 * math.pi) for p, _ in chosen])),
                    "text": [f"×{c}" if c > 1 else "" for _, c in chosen],
                    "textposition": "top center", "textfont": {"size": 9},
                    "customdata": [_pole_text(p, c) for p, c in chosen],
                    "marker": {"symbol": symbol, "color": color, "size": 9,
                               "line": {"color": color, "width": 1.5}},
                    "xaxis": f"x{n}", "yaxis": f"y{n}",
                    "hovertemplate": f"%{{customdata}}<extra>{kind}</extra>"})
                legend.add(kind)
            x0, y0 = col * 0.2575, 0.57 if row == 0 else 0.0
            suffix = "" if n == 1 else str(n)
            layout[f"xaxis{suffix}"] = {**axis["xaxis"], "domain": [x0, x0 + 0.2275],
                                        "anchor": f"y{n}", "title": {"text": "Re (rad/s)"}}
            layout[f"yaxis{suffix}"] = {**axis["yaxis"], "domain": [y0, y0 + 0.38],
                                        "anchor": f"x{n}",
                                        "title": {"text": "Im / 2π (Hz)" if col == 0 else ""}}
            if n > 1:  # zoom one panel, zoom them all
                layout[f"xaxis{suffix}"]["matches"] = "x"
                layout[f"yaxis{suffix}"]["matches"] = "y"
            title = flagged_label(f"{configuration}, {model}", rep.loop_status(options))
            layout["annotations"].append(
                {"text": title if report.verdict in title else f"{title}: {report.verdict}",
                 "xref": "paper", "yref": "paper", "x": x0 + 0.11375, "y": y0 + 0.385,
                 "xanchor": "center", "yanchor": "bottom", "showarrow": False,
                 "font": {"size": 11}})
    biggest = max(max(abs(x) for x in reals), 10.0)
    decades = [10.0 ** k for k in range(1, int(math.log10(biggest)) + 1)]
    ticks = ([-d for d in reversed(decades)] if min(reals) < 0 else []) + [0.0] + (
        decades if max(reals) > 0 else [])
    top = 1.2 * max(max(imags), 100.0)
    for key, value in layout.items():
        if key.startswith("xaxis"):
            value["tickvals"] = [_symlog(t) for t in ticks]
            value["ticktext"] = [("−" if t < 0 else "") + (
                f"{abs(t):g}" if abs(t) < 1e4 else f"1e{math.log10(abs(t)):.0f}") for t in ticks]
        elif key.startswith("yaxis"):
            value["range"] = [-top, top]
    layout["legend"]["title"] = {"text": "×n: n poles at one place; Re axis linear within "
                                 "±10 rad/s, logarithmic beyond.  "}
    return [Plot("pole_map", "plot-pole_map-0", tuple(data), layout)]


def _mismatch(rep: Reproduction) -> list[Plot]:
    plots = []
    for index, (sign, side) in enumerate(((-1.0, "under"), (1.0, "over"))):
        curves, marks = [], []
        for color, result in zip(COLORS, rep.mismatch, strict=False):
            keep = np.sign(result.relative_error) == sign
            x = 100 * np.abs(result.relative_error[keep])
            y = result.attenuation_db[keep]
            curves += [Curve(result.parameter, x, np.where(result.stable[keep], y, np.nan),
                             color, group=result.parameter),
                       Curve(f"{result.parameter} (unstable loop)", x, y, color, "dot", 0.9,
                             legend=False, group=result.parameter)]
            for stable in (True, False):
                chosen = [h for h in result.hypotheses
                          if np.sign(h.relative_error) == sign and h.stable == stable]
                if chosen:
                    marks.append(_marks(
                        f"{result.parameter} hypothesis" + ("" if stable else
                                                            f" ({NOT_EVIDENCE})"),
                        [100 * abs(h.relative_error) for h in chosen],
                        [h.attenuation_1hz_db for h in chosen],
                        "circle" if stable else "x-open", color,
                        text=[f"{h.parameter} {100 * h.relative_error:+.3g} % for the seed's "
                              f"{h.target} ({'stable' if stable else NOT_EVIDENCE})"
                              for h in chosen], x_unit="%"))
        x = curves[0].x if curves else np.array([1.0, 1000.0])
        for (label, value), dash in zip(SEED_POSITION_ATTENUATION_DB.items(), ("dash", "dot"),
                                        strict=False):
            curves.append(Curve(f"seed {label} {value} dB", x[[0, -1]], np.array([value, value]),
                                "#000", dash, 1.0))
        plots.append(_db_plot("mismatch", index, f"nominal {side}-estimated: attenuation at "
                              "1 Hz (solid: stable loops, dotted: unstable)", curves,
                              "attenuation at 1 Hz (dB)", marks=marks,
                              x_title=f"nominal {side}-estimate (%)"))
    return plots


def _digital(rep: Reproduction) -> list[Plot]:
    floor = rep.digital_floor
    styles = {"continuous": ("#000", "solid"), "tustin": ("#1f77b4", "solid"),
              "tustin_plain": ("#2ca02c", "dash"), "tustin_nutation": ("#9467bd", "dashdot"),
              "zoh": ("#d62728", "dot"), "matched": ("#ff7f0e", "dot")}
    panels = (("inner loop: position-coupling attenuation by D(s)", "attenuation (dB)",
               floor.position_attenuation_db, ("stiffness", "inner"),
               [_marks("seed (1 Hz)", [1.0, 1.0], list(SEED_POSITION_ATTENUATION_DB.values()),
                       "triangle-down", "#000",
                       text=[f"seed {k}" for k in SEED_POSITION_ATTENUATION_DB]),
                _marks("seed measured, 10 Hz", [10.0], [SEED_ATTENUATION_10HZ_DB], "square",
                       "#000")]),
              ("full loop, paper formulation, seed O(s): rate coupling", "coupling (dB)",
               floor.rate_db, ("full",),
               [_marks("seed abstract (1 Hz)", [1.0], [_ABSTRACT[1]], "triangle-down", "#000"),
                _marks("seed conclusion (1 Hz)", [1.0], [_CONCLUSION[1]], "triangle-up",
                       "#d62728")]))
    fs = rep.params.electronics.sample_rate_hz
    plots = []
    for index, (title, y_title, values, loops, marks) in enumerate(panels):
        curves = []
        for n, (name, y) in enumerate(values.items()):
            color, dash = styles.get(name, (COLORS[n % len(COLORS)], "solid"))
            curves.append(Curve(variant_label(rep, name, loops), floor.frequency_hz, y,
                                color, dash))
        plots.append(_db_plot("digital_floor", index, f"{fs / 1e3:g} kHz DSP, {title}",
                              curves, y_title, marks=marks))
    return plots


def _max_excitation(rep: Reproduction) -> list[Plot]:
    limit = rep.excitation
    dac = rep.params.electronics.dac_limit_v
    f = limit.frequency_hz
    with np.errstate(divide="ignore"):
        paths = [(f"mesg (DAC ±{dac:g} V)", 1e3 * limit.dac_limited_v, "solid"),
                 ("stiffness path k Kc pos alone", 1e3 * dac / limit.stiffness_path_v, "dash"),
                 ("controller path Gc D e alone", 1e3 * dac / limit.controller_path_v, "dot")]
    if limit.contact_limited_v is not None:
        paths.append(("rotor rim touches", 1e3 * limit.contact_limited_v, "dashdot"))
    curves = [Curve(flagged_label(label, limit.stability), f, y, color, dash)
              for color, (label, y, dash) in zip(COLORS, paths, strict=False)]
    seed = SEED["max_excitation_mv"].value
    curves.append(Curve(f"seed: keep below {seed:g} mV", f[[0, -1]], np.array([seed, seed]),
                        "#d62728", "dash", 1.2))
    title = "Seed §3.2: largest excitation without DAC saturation (inner loop, DSP)"
    return [_log_plot("max_excitation", 0, title if limit.stability.stable else
                      f"{title}: {NOT_EVIDENCE}", curves, "amplitude (mV peak)", "mV")]


def _robust_design(rep: Reproduction) -> list[Plot]:
    comparison = rep.design_comparison
    colors = {"seed": "#d62728", "damped": "#2ca02c"}
    curves = []
    for (inner, whirl), values in comparison.return_difference.items():
        label = "seed's D (Eq. 7)" if inner == "seed" else "damped D (mesg's default)"
        curves.append(Curve(flagged_label(f"{label}, {whirl} whirl", comparison.stability[inner]),
                            comparison.frequency_hz, db(values), colors.get(inner, COLORS[0]),
                            "solid" if whirl == "forward" else "dash"))
    marks = []
    for (inner, whirl), curve in zip(comparison.return_difference, curves, strict=True):
        if whirl == "forward":
            worst = int(np.argmin(curve.y))
            label = "seed's D" if inner == "seed" else "damped D"
            marks.append(_marks(flagged_label(f"smallest |1 + L|, {label}",
                                              comparison.stability[inner]),
                                [curve.x[worst]], [curve.y[worst]], "circle", curve.color))
    zero = {"type": "line", "xref": "paper", "x0": 0, "x1": 1, "yref": "y", "y0": 0, "y1": 0,
            "line": {"color": "#000", "width": 0.8}, "layer": "below"}
    plot = _db_plot("robust_design", 0, "Seed Eq. 7 D(s) vs mesg's damped D: return "
                    "difference at the torquer command (DSP)", curves, "|1 + L| (dB)",
                    marks=marks, shapes=[zero])
    if not curves:
        plot.layout["annotations"] = [{"text": "anisotropic set: no whirl modes",
                                       "xref": "paper", "yref": "paper", "x": 0.5, "y": 0.5,
                                       "showarrow": False}]
    return [plot]


SPECS: dict[str, Callable[[Reproduction], list[Plot]]] = {
    "fig4_rate_coupling": _fig4, "fig6_position_coupling": _fig6,
    "fig8_outer_coupling": _fig8, "fig10_closed_loop": _fig10, "fig11_stiffness": _fig11,
    "scale_factor": _scale_factor, "pole_map": _pole_map, "mismatch": _mismatch,
    "digital_floor": _digital, "max_excitation": _max_excitation,
    "robust_design": _robust_design}


def plot_specs(rep: Reproduction) -> dict[str, list[Plot]]:
    """The interactive plots of each figure.

    Parameters
    ----------
    rep : Reproduction

    Returns
    -------
    dict
        Figure name (in :data:`mesg.plots.FIGURES` order) -> its plots.
    """
    return {name: SPECS[name](rep) for name in FIGURE_NAMES if name in SPECS}
