"""The figure of a stability map (:class:`mesg.robustness.StabilityMap`).

The map colours the smallest pole damping ratio -Re(p)/|p| of the loop (its
:func:`~mesg.robustness.worst_damping`) over two box dimensions, each as a percentage
error: on a ``true.NAME`` axis, of the true plant's NAME (the ``--params`` set) and on
an ``estimate.NAME`` axis, of the estimate that builds Kc, D and O (the ``--nominal``
set). What the colour means is fixed, whatever the gyro: 0 (the stability boundary)
is the middle of the colour map, yellow; positive (stable) runs to green, negative
(unstable) to red. The scale starts at 0 when every point is stable, so that a
negative value is on it only when some point is unstable, and its levels and ticks
are round numbers (:func:`colour_levels`).

The markers say what each point is (:func:`reference_points`). The origin is the loop
as it is, zero error: the true plant with the design's estimates. The design's other
set lies elsewhere: on a map of two true-plant dimensions, the design's nominal set is
where the true plant's two mapped parameters equal the nominal set's (the others stay
the true plant's); on a map of two estimates, the point where the two estimates equal
the true plant's values. When the two sets differ per rotor axis the point is two
points (axis x's values, axis y's); one off the map's range is named in the legend
only. A map that mixes a true and an estimate dimension has no such point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from mesg.errors import ConfigurationError
from mesg.io.atomic import write_atomic
from mesg.params.model import GyroParams
from mesg.robustness import BOX_PARAMETERS, StabilityMap

TRUE_PLANT_LABEL = "true plant"
NOMINAL_SET_LABEL = "design's nominal set"
DAMPING_LABEL = ("smallest pole damping ratio −Re p/|p|\n"
                 "(0: the stability boundary; ≤ 0 unstable)")
NICE_STEPS = (1, 2, 2.5, 5, 10)
MAX_LEVELS = 60  # colour bands on the scale: enough to resolve a narrow data range
DATA_BANDS = 8  # bands wanted across the data's own range
CONTOUR_LINES = 4  # labelled contour lines across the data's range
SAME_FACTOR = 1e-9  # relative: two sets' values this close are the same point


@dataclass(frozen=True)
class MapPoint:
    """A marked point of the map.

    Attributes
    ----------
    label : str
        Its legend name: what the point is.
    x, y : float
        Its position, as the axes' percentage errors.
    symbol : str
        A matplotlib marker.
    on_map : bool
        Inside the map's range (else named in the legend only).
    """

    label: str
    x: float
    y: float
    symbol: str
    on_map: bool


def _nice_step(low: float, high: float, bands: int) -> float:
    """The step of about ``bands`` round intervals (1, 2, 2.5, 5 x 10^k) over [low, high]."""
    from matplotlib.ticker import MaxNLocator

    ticks = MaxNLocator(nbins=bands, steps=list(NICE_STEPS)).tick_values(low, high)
    return float(ticks[1] - ticks[0])


def colour_levels(damping: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The contour levels and the colour-bar ticks of a map of damping ratios.

    The scale runs from min(0, smallest value) to max(0, largest value), rounded out to
    a level: from 0 when every point is stable, so that negative values appear only
    when some point is unstable. The levels are a round step fine enough for about
    :data:`DATA_BANDS` bands across the data's own range (at most :data:`MAX_LEVELS`
    over the scale); the ticks are round numbers (about six), 0 among them.

    Parameters
    ----------
    damping : ndarray
        The map's smallest damping ratios (finite, in [-1, 1]).

    Returns
    -------
    levels, ticks : ndarray
        Increasing; the ticks lie within the levels' span.

    Raises
    ------
    ConfigurationError
        No value, or a value that is not finite.
    """
    values = np.asarray(damping, dtype=float)
    if not values.size or not np.all(np.isfinite(values)):
        raise ConfigurationError("stability map: expected finite damping ratios, got "
                                 f"{values.size} values, {np.sum(~np.isfinite(values))} not "
                                 "finite")
    smallest, largest = float(values.min()), float(values.max())
    low, high = min(0.0, smallest), max(0.0, largest)
    if high - low < 1e-6:  # every point at the boundary
        high = low + 0.01
    spread = largest - smallest
    step = _nice_step(smallest, largest, DATA_BANDS) if spread > 1e-6 * (high - low) else 0.0
    if step <= 0.0 or (high - low) / step > MAX_LEVELS:
        step = _nice_step(low, high, MAX_LEVELS)
    first, last = math.floor(low / step + 1e-9), math.ceil(high / step - 1e-9)
    # integer multiples of the step, rounded: no 0.30000000000000004 on a tick
    levels = np.round(np.arange(first, last + 1) * step, 12)
    tick_step = _nice_step(levels[0], levels[-1], 6)
    ticks = np.round(np.arange(math.ceil(levels[0] / tick_step - 1e-9),
                               math.floor(levels[-1] / tick_step + 1e-9) + 1) * tick_step, 12)
    return levels, ticks


def contour_values(damping: np.ndarray) -> np.ndarray:
    """The round values (about :data:`CONTOUR_LINES` steps of 1, 2, 2.5, 5 x 10^k across
    the data's range) at which the map draws labelled contour lines, strictly inside the
    range and other than 0 (the boundary has its own line); none for a flat map."""
    values = np.asarray(damping, dtype=float)
    smallest, largest = float(values.min()), float(values.max())
    if largest - smallest <= 1e-9:
        return np.array([])
    step = _nice_step(smallest, largest, CONTOUR_LINES)
    candidates = np.round(np.arange(math.floor(smallest / step), math.ceil(largest / step) + 1)
                          * step, 12)
    return candidates[(candidates > smallest) & (candidates < largest) & (candidates != 0.0)]


def _values(params: GyroParams, parameter: str) -> tuple[float, ...]:
    """The values a box factor on ``parameter`` multiplies (one per rotor axis; spin one)."""
    rotor, electronics = params.rotor, params.electronics
    if parameter == "spin_rpm":
        return (rotor.spin_rpm,)
    if parameter in ("Je", "C"):
        return tuple(getattr(rotor, parameter))
    return tuple(getattr(electronics, parameter))


def _short(source: str) -> str:
    """A set's source with its files' folders left out: ``g.toml + nom18k.toml``."""
    return " + ".join(Path(part).name for part in source.split(" + "))


def _percent(value: float) -> str:
    return f"{value:+.3g} %".replace("-", "−")


def reference_points(result: StabilityMap, plant: GyroParams | None = None,
                     nominal: GyroParams | None = None) -> list[MapPoint]:
    """The marked points of a map: its origin and, where the map has it, the design's
    other set (the module docstring says which).

    Parameters
    ----------
    result : StabilityMap
    plant : GyroParams, optional
        The true plant (what the ``true`` factors multiply).
    nominal : GyroParams, optional
        The design's nominal set (what the ``estimate`` factors multiply). Without both
        sets only the origin is marked, as the zero error.

    Returns
    -------
    list of MapPoint
        The origin first.

    Raises
    ------
    ConfigurationError
        A map dimension that is not ``true.NAME`` or ``estimate.NAME`` of a box parameter.
    """
    targets, parameters = [], []
    for name in result.names:
        target, _, parameter = name.partition(".")
        if target not in ("true", "estimate") or parameter not in BOX_PARAMETERS:
            raise ConfigurationError(f"stability map dimension {name!r}: expected "
                                     "true.NAME or estimate.NAME of a box parameter")
        targets.append(target)
        parameters.append(parameter)
    if plant is None or nominal is None:
        return [MapPoint("zero error", 0.0, 0.0, "+", True)]
    plant_name, nominal_name = _short(plant.source), _short(nominal.source)
    if targets == ["true", "true"]:
        origin = f"{TRUE_PLANT_LABEL} ({plant_name})"
        other, base, moved = f"{NOMINAL_SET_LABEL} ({nominal_name})", plant, nominal
    elif targets == ["estimate", "estimate"]:
        origin = f"{NOMINAL_SET_LABEL} ({nominal_name}): the estimates"
        other, base, moved = f"estimates = {TRUE_PLANT_LABEL} ({plant_name})", nominal, plant
    else:
        return [MapPoint(f"{TRUE_PLANT_LABEL} ({plant_name}), estimates from the "
                         f"{NOMINAL_SET_LABEL} ({nominal_name})", 0.0, 0.0, "+", True)]
    # per rotor axis, the factor that takes the origin's value to the other set's
    factors = [np.array(_values(moved, p)) / np.array(_values(base, p)) for p in parameters]
    per_axis = np.array(np.broadcast_arrays(*factors)).T  # (axes, 2)
    distinct = [per_axis[0]]
    if not np.allclose(per_axis[-1], per_axis[0], rtol=SAME_FACTOR, atol=0.0):
        distinct.append(per_axis[-1])
    if len(distinct) == 1 and np.allclose(distinct[0], 1.0, rtol=0.0, atol=SAME_FACTOR):
        return [MapPoint(f"{origin} = {other}", 0.0, 0.0, "+", True)]
    points = [MapPoint(f"{origin}, zero error", 0.0, 0.0, "+", True)]
    low = [float(f[0]) for f in result.factors]
    high = [float(f[-1]) for f in result.factors]
    for index, (fx, fy) in enumerate(distinct):
        label = f"{other}: its {parameters[0]}, {parameters[1]}"
        if len(distinct) == 2:
            label += f", rotor axis {'xy'[index]}"
        x, y = 100.0 * (fx - 1.0), 100.0 * (fy - 1.0)
        on_map = bool(low[0] * (1 - SAME_FACTOR) <= fx <= high[0] * (1 + SAME_FACTOR)
                      and low[1] * (1 - SAME_FACTOR) <= fy <= high[1] * (1 + SAME_FACTOR))
        if not on_map:
            label += f" (off the map, at {_percent(x)}, {_percent(y)})"
        points.append(MapPoint(label, x, y, "x" if index == 0 else "D", on_map))
    return points


def map_figure(result: StabilityMap, title: str, plant: GyroParams | None = None,
               nominal: GyroParams | None = None) -> Figure:
    """The map as a matplotlib figure: the damping ratio in colour on round levels
    (:func:`colour_levels`), labelled contours at the colour bar's ticks, the unstable
    region hatched beyond the stability boundary (damping 0, a black line), and the
    points of :func:`reference_points`.

    Parameters
    ----------
    result : StabilityMap
    title : str
        The first line of the title (the sets and the design).
    plant, nominal : GyroParams, optional
        As in :func:`reference_points`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib import patheffects
    from matplotlib.colors import TwoSlopeNorm

    x, y = (100.0 * (f - 1.0) for f in result.factors)
    damping = np.asarray(result.damping, dtype=float)
    levels, ticks = colour_levels(damping)
    # 0 in the middle of the colour map, whatever the scale's span: yellow is the boundary
    norm = TwoSlopeNorm(0.0, vmin=min(levels[0], -levels[-1]), vmax=max(levels[-1], 1e-12))
    figure = Figure(figsize=(6.4, 5.6), dpi=120)
    axes = figure.add_subplot()
    mesh = axes.contourf(x, y, damping, levels=levels, cmap="RdYlGn", norm=norm)
    bar = figure.colorbar(mesh, ax=axes, label=DAMPING_LABEL, ticks=ticks)
    bar.ax.set_yticklabels([f"{t:g}".replace("-", "−") for t in ticks])
    labelled = contour_values(damping)
    if labelled.size:
        lines = axes.contour(x, y, damping, levels=labelled, colors="0.25", linewidths=0.6)
        labels = axes.clabel(lines, fmt=lambda v: f"{v:g}".replace("-", "−"), fontsize=7)
        for text in labels:  # readable on the dark and the light ends of the colours
            text.set_path_effects([patheffects.withStroke(linewidth=2.0, foreground="w")])
    unstable = damping <= 0
    if unstable.any():
        axes.contourf(x, y, damping, levels=[levels[0], 0.0], colors="none", hatches=["//"])
        if not unstable.all():
            axes.contour(x, y, damping, levels=[0.0], colors="k", linewidths=1.5)
        bar.ax.axhline(0.0, color="k", linewidth=1.5)
    for point in reference_points(result, plant, nominal):
        shown = ([point.x], [point.y]) if point.on_map else ([], [])
        axes.plot(*shown, point.symbol, color="k", markerfacecolor="none",
                  markersize=9 if point.symbol == "D" else 12, markeredgewidth=1.5,
                  linestyle="none", label=point.label)
    axes.set_xlabel(f"{result.names[0]} error (%)")
    axes.set_ylabel(f"{result.names[1]} error (%)")
    if unstable.any():
        state = (f"{int(unstable.sum())} of {unstable.size} points unstable (hatched; "
                 "black line: damping 0)")
    else:
        state = f"every point stable (smallest damping ratio {damping.min():.3g})"
    axes.set_title(f"{title}\n{result.domain}: {state}", fontsize=9)
    axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=8, frameon=False)
    figure.tight_layout()
    return figure


def write_map_png(result: StabilityMap, path: str, title: str, *,
                  plant: GyroParams | None = None, nominal: GyroParams | None = None) -> None:
    """Draw the map (:func:`map_figure`) and write it as a PNG atomically.

    Parameters
    ----------
    result : StabilityMap
    path : str
    title : str
    plant, nominal : GyroParams, optional
        The true plant (``--params``) and the design's nominal set (``--nominal``), to
        mark where each lies (:func:`reference_points`).
    """
    import io

    buffer = io.BytesIO()
    map_figure(result, title, plant, nominal).savefig(buffer, format="png")
    write_atomic(path, buffer.getvalue())
