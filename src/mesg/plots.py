"""Figures of the reproduction drawn with matplotlib, one function per seed figure.

Each function takes a :class:`~mesg.reproduction.Reproduction` and returns a
``matplotlib.figure.Figure`` of that figure's model (:mod:`mesg.figures`): its curves,
labels, stability flags, floor bands and markers are the model's, the same that
:mod:`mesg.report.interactive` draws; this module adds only what is matplotlib's —
figure sizes, where each legend goes, the floor band's geometry, tick labels.
Figures are built without pyplot (no global figure state) and laid out with
``tight_layout`` (constrained layout and minor log grids double the rendering time of
a report). :data:`FIGURES` lists them in report order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from mesg.figures import FIGURE_NAMES, curves, studies
from mesg.figures.curves import fig4_loops
from mesg.figures.model import FigureModel, Panel, Style, flagged_label, floor_mask
from mesg.figures.studies import overlapping, pole_kind, variant_label
from mesg.reproduction import Reproduction

__all__ = ["FIGURES", "digital_floor", "draw", "fig4_loops", "fig4_rate_coupling",
           "fig6_position_coupling", "fig8_outer_coupling", "fig10_closed_loop",
           "fig11_stiffness", "flagged_label", "floor_mask", "max_excitation", "mismatch",
           "overlapping", "pole_kind", "pole_map", "robust_design", "scale_factor",
           "variant_label"]

_DASHES = {"solid": "-", "dash": "--", "dot": (0, (1, 2)), "dashdot": "-.",
           "longdash": (0, (8, 3))}
_SYMBOLS = {"circle": ("o", True), "square": ("s", True), "triangle-down": ("v", True),
            "triangle-up": ("^", True), "x": ("x", False), "circle-open": ("o", False),
            "diamond-open": ("D", False), "square-open": ("s", False),
            "x-thin": ("x", False)}
_MARKER_SIZE = {"pole": 7, "hypothesis": 7, "minimum": 5}


@dataclass(frozen=True)
class _Layout:
    """Where a figure's legends go: ``"below"`` the axes in ``columns`` columns, or a
    matplotlib ``loc`` inside them; and its size in inches."""

    size: tuple[float, float]
    legend: str = "best"
    columns: int = 1


_LAYOUTS = {"fig4_rate_coupling": _Layout((12.8, 5.6), "below", 2),
            "fig6_position_coupling": _Layout((7.0, 4.2), "upper left"),
            "fig8_outer_coupling": _Layout((7.0, 4.2), "upper left"),
            "fig10_closed_loop": _Layout((7.0, 4.2), "lower left"),
            "scale_factor": _Layout((12.8, 4.2), "upper right"),
            "pole_map": _Layout((15.0, 7.0)),
            # inside, the mismatch legend hid the seed's lines and the hypotheses
            "mismatch": _Layout((12.8, 5.6), "below", 3),
            # one column: the labels of unstable variants are long ("… — not evidence")
            "digital_floor": _Layout((12.8, 7.2), "below", 1),
            "robust_design": _Layout((7.0, 4.2), "upper right")}  # off the minima's corner


def _decade(value: float, _position=None) -> str:
    """A decade tick as plain text (0.1, 1, 10, 100, 1000, 1e+04): matplotlib's default
    mathtext labels cost a third of a report's rendering time."""
    size = abs(value)
    if size == 0.0:
        return "0"
    text = f"{size:g}" if 1e-3 <= size < 1e4 else f"{size:.0e}"
    return f"−{text}" if value < 0 else text


def _finish(figure: Figure, bottom: float = 0.0) -> Figure:
    from matplotlib import rc_context
    from matplotlib.ticker import FuncFormatter, NullFormatter

    for ax in figure.axes:
        for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            low, high = sorted(limits)
            # an axis spanning less than a decade keeps its labelled minor ticks
            if axis.get_scale() == "symlog" or (axis.get_scale() == "log" and low > 0
                                                and high / low >= 10.0):
                axis.set_major_formatter(FuncFormatter(_decade))
                axis.set_minor_formatter(NullFormatter())
    # A rect makes tight_layout measure every axes twice; the whole figure's needs once.
    figure.tight_layout(rect=(0.0, bottom, 1.0, 1.0) if bottom else None)
    # tight_layout leaves a placeholder engine behind, and savefig gives a figure with any
    # engine a whole dry draw first (two of five layout passes, for the same bytes). None
    # alone would mean the rc's engine, which a user's figure.autolayout sets.
    with rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
        figure.set_layout_engine(None)
    return figure


def _line(style: Style) -> dict:
    return {"color": style.color, "linestyle": _DASHES[style.dash], "lw": style.width,
            "alpha": style.opacity}


def _scale(ax, which: str, axis) -> None:
    set_scale = ax.set_xscale if which == "x" else ax.set_yscale
    if axis.scale == "symlog":
        set_scale("symlog", linthresh=axis.linthresh)
    elif axis.scale == "log":
        set_scale("log")


def _floor_band(ax, panel: Panel) -> list[tuple[str, object]]:
    """The floor pieces in a hatched band beyond the axis' range (below it for
    couplings, above it for attenuations), the band labelled in its outer part and the
    pieces in its inner part (none hidden); ticks only on the data's range."""
    from matplotlib.ticker import MaxNLocator

    low, high = panel.y.limits
    pieces = panel.floor_curves
    band = 0.14 * (high - low) + 2.0 * len(pieces)
    edge, far = (low, low - band) if panel.floor.side == "below" else (high, high + band)
    ax.axhspan(min(edge, far), max(edge, far), facecolor="0.93", edgecolor="0.6",
               hatch="///", lw=0.0, zorder=0)
    ax.text(0.01, edge + 0.78 * (far - edge), panel.floor.label,
            transform=ax.get_yaxis_transform(), ha="left", va="center", fontsize=7,
            color="0.25")
    entries = []
    for index, piece in enumerate(pieces):
        level = edge + 0.5 * (far - edge) * (index + 1) / (len(pieces) + 1)
        (handle,) = ax.plot(piece.x, np.where(np.isfinite(piece.y), level, np.nan),
                            label=piece.label, **_line(piece.style))
        entries.append((piece.label, handle))
    ticks = [t for t in MaxNLocator(nbins=8, steps=[1, 2, 2.5, 5, 10]).tick_values(low, high)
             if low <= t <= high]
    ax.set_ylim(*((far, high) if panel.floor.side == "below" else (low, far)))
    ax.set_yticks(ticks)
    return entries


def _draw_panel(ax, panel: Panel, title_size: float = 10) -> list[tuple[str, object]]:
    """Draw ``panel`` on ``ax``; its legend entries, (label, artist), in legend order."""
    curves, references, spans, markers, keys = [], [], [], [], []
    for c in panel.data_curves:
        (handle,) = ax.plot(c.x, c.y, label=c.label, **_line(c.style))
        curves.append((c.label, handle) if c.legend else None)
    for ref in panel.references:
        draw = ax.axhline if ref.axis == "y" else ax.axvline
        handle = draw(ref.value, label=ref.label, zorder=1.5, **_line(ref.style))
        references.append((ref.label, handle) if ref.legend else None)
    for span in panel.spans:
        spans.append((span.label, ax.axvspan(span.x0, span.x1, color=span.color, zorder=0,
                                             label=span.label)))
    for m in panel.markers:
        marker, filled = _SYMBOLS[m.symbol]
        (handle,) = ax.plot(m.x, m.y, marker, color=m.color, mfc=m.color if filled else "none",
                            ms=_MARKER_SIZE.get(m.role, 6), ls="none", label=m.label)
        markers.append((m.label, handle) if m.legend else None)
    for key in panel.keys:
        if key.symbol is not None:
            marker, filled = _SYMBOLS[key.symbol]
            (handle,) = ax.plot([], [], marker, color=key.color, ls="none", label=key.label,
                                mfc=key.color if filled else "none")
        else:
            (handle,) = ax.plot([], [], label=key.label, **_line(key.style))
        keys.append((key.label, handle))
    for point in panel.point_labels:
        ax.annotate(point.text, (point.x, point.y), textcoords="offset points", xytext=(0, 6),
                    ha="center", fontsize=6)
    # the notes in the lower-left corner, the first at the top
    for index, note in enumerate(panel.notes):
        ax.text(0.02, 0.05 + 0.07 * (len(panel.notes) - 1 - index), note.text,
                transform=ax.transAxes, fontsize=8, color=note.color)
    if panel.message:
        ax.text(0.5, 0.5, panel.message, transform=ax.transAxes, ha="center")
    _scale(ax, "x", panel.x)
    _scale(ax, "y", panel.y)
    if panel.x.limits is not None:
        ax.set_xlim(*panel.x.limits)
    if panel.x.ticks is not None:
        ax.set_xticks(list(panel.x.ticks))
    floor = _floor_band(ax, panel) if panel.floor is not None else []
    if panel.floor is None and panel.y.limits is not None:
        ax.set_ylim(*panel.y.limits)
    if panel.title:
        ax.set_title(panel.title, fontsize=title_size)
    ax.set_xlabel(panel.x.title)
    ax.set_ylabel(panel.y.title)
    ax.grid(True, which="major", alpha=0.3)
    return [entry for entry in curves + floor + references + spans + markers + keys
            if entry is not None]


def _legend(ax, entries: list[tuple[str, object]], layout: _Layout, title: str | None) -> None:
    if not entries:  # nothing to name (and matplotlib warns)
        return
    labels, handles = zip(*entries, strict=True)
    if layout.legend == "below":  # under the axes, where it hides no curve
        ax.legend(handles, labels, fontsize=7, loc="upper center",
                  bbox_to_anchor=(0.5, -0.16), ncol=layout.columns, title=title,
                  title_fontsize=7, frameon=False)
    else:
        ax.legend(handles, labels, fontsize=8, loc=layout.legend, title=title,
                  title_fontsize=8)


def draw(model: FigureModel) -> Figure:
    """A figure model drawn with matplotlib.

    Parameters
    ----------
    model : FigureModel

    Returns
    -------
    matplotlib.figure.Figure
    """
    rows, columns = model.grid
    layout = _LAYOUTS.get(model.name, _Layout((7.0 if columns == 1 else 6.4 * columns,
                                               4.2 * rows)))
    figure = Figure(figsize=layout.size)
    figure.suptitle(model.title, fontsize=11)
    grid = figure.add_gridspec(rows, columns)
    shared: dict[str, object] = {}
    for panel in model.panels:
        ax = figure.add_subplot(grid[panel.cell])
        entries = _draw_panel(ax, panel, title_size=9 if model.shared_legend else 10)
        if model.shared_legend:  # small panels
            ax.tick_params(labelsize=8)
        if model.shared_legend:
            for label, handle in entries:
                shared.setdefault(label, handle)
        else:
            _legend(ax, entries, layout, panel.legend_title)
    if not model.shared_legend:
        return _finish(figure)
    free = sorted({(r, c) for r in range(rows) for c in range(columns)}
                  - {p.cell for p in model.panels})
    legend = {"fontsize": 8, "frameon": False, "title": model.legend_title,
              "title_fontsize": 8}
    if free:  # the one legend in a free cell of the grid, where it hides no point
        _finish(figure)
        figure.legend(list(shared.values()), list(shared), loc="center",
                      bbox_to_anchor=grid[free[-1]].get_position(figure).bounds, **legend)
        return figure
    # else under the panels
    figure.legend(list(shared.values()), list(shared), loc="lower center", ncol=len(shared),
                  **legend)
    return _finish(figure, bottom=0.08)


def fig4_rate_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 4: cross-axis rate coupling, drawn: the model of
    :func:`mesg.figures.curves.fig4_rate_coupling`."""
    return draw(curves.fig4_rate_coupling(rep))


def fig6_position_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 6: position coupling excite_x → pos_y, drawn: the model of
    :func:`mesg.figures.curves.fig6_position_coupling`."""
    return draw(curves.fig6_position_coupling(rep))


def fig8_outer_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 8: the outer decoupler on the excitation path, drawn: the model of
    :func:`mesg.figures.curves.fig8_outer_coupling`."""
    return draw(curves.fig8_outer_coupling(rep))


def fig10_closed_loop(rep: Reproduction) -> Figure:
    """Seed Fig. 10: closed loop excite_x → pos_x at k = 0, 1, 2, drawn: the model of
    :func:`mesg.figures.curves.fig10_closed_loop`."""
    return draw(curves.fig10_closed_loop(rep))


def fig11_stiffness(rep: Reproduction) -> Figure:
    """Seed Fig. 11: suspension stiffness, drawn: the model of
    :func:`mesg.figures.curves.fig11_stiffness`."""
    return draw(curves.fig11_stiffness(rep))


def scale_factor(rep: Reproduction) -> Figure:
    """The scale factor and its deviation from H/Kv_y, drawn: the model of
    :func:`mesg.figures.curves.scale_factor`."""
    return draw(curves.scale_factor(rep))


def pole_map(rep: Reproduction) -> Figure:
    """Closed-loop poles of every loop with a stability report, drawn: the model of
    :func:`mesg.figures.studies.pole_map`."""
    return draw(studies.pole_map(rep))


def mismatch(rep: Reproduction) -> Figure:
    """Position-coupling attenuation at 1 Hz vs nominal error, drawn: the model of
    :func:`mesg.figures.studies.mismatch`."""
    return draw(studies.mismatch(rep))


def digital_floor(rep: Reproduction) -> Figure:
    """The DSP's decoupling floor per implementation, drawn: the model of
    :func:`mesg.figures.studies.digital_floor`."""
    return draw(studies.digital_floor(rep))


def max_excitation(rep: Reproduction) -> Figure:
    """Largest excitation without DAC saturation, drawn: the model of
    :func:`mesg.figures.studies.max_excitation`."""
    return draw(studies.max_excitation(rep))


def robust_design(rep: Reproduction) -> Figure:
    """The seed's D beside the damped D: return difference, drawn: the model of
    :func:`mesg.figures.studies.robust_design`."""
    return draw(studies.robust_design(rep))


#: (name, function of a Reproduction returning its matplotlib Figure), in report order.
FIGURES: tuple[tuple[str, Callable[[Reproduction], Figure]], ...] = (
    ("fig4_rate_coupling", fig4_rate_coupling),
    ("fig6_position_coupling", fig6_position_coupling),
    ("fig8_outer_coupling", fig8_outer_coupling),
    ("fig10_closed_loop", fig10_closed_loop),
    ("fig11_stiffness", fig11_stiffness),
    ("scale_factor", scale_factor),
    ("pole_map", pole_map),
    ("mismatch", mismatch),
    ("digital_floor", digital_floor),
    ("max_excitation", max_excitation),
    ("robust_design", robust_design),
)
if tuple(name for name, _ in FIGURES) != FIGURE_NAMES:  # one list of figures, in one order
    raise ImportError("mesg.plots.FIGURES is not mesg.figures.FIGURES")
