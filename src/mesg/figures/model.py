"""The renderer-neutral figure model: what a figure shows, not how a library draws it.

A :class:`FigureModel` is a grid of :class:`Panel` s; each panel has its axes
(:class:`Axis`: title, scale, limits, ticks), its curves (:class:`Curve`: x, y, label,
role, style, the stability of the loop behind it), markers (:class:`Markers`: the
seed's figures, hypotheses, poles), reference lines and bands (:class:`Reference`,
:class:`Span`), point labels, notes, legend keys and the floating-point floor band
(:class:`FloorBand`). :mod:`mesg.figures.curves` builds one per figure from a
:class:`~mesg.reproduction.Reproduction`; :mod:`mesg.plots` (matplotlib) and
:mod:`mesg.report.interactive` (plotly.js) only draw it, so the two renderings show
the same curves, labels, flags, floors and markers.

The floor rule (:func:`db_panel`): a value at the floating-point floor (|dB| >=
:data:`~mesg.claims.FLOOR_DB`: an exact zero, an exact decoupling) is no data point. It
is cut out of its curve, and the curve gets a second piece (``floor=True``) where it is
at the floor, labelled ``"<label>: exact"`` (``": exact where in the band"`` when the
curve has data too), drawn in a band beyond the axis labelled
:data:`FLOOR_BELOW_LABEL` or :data:`FLOOR_ABOVE_LABEL`. The y limits are set by the
other values.

Styles are neutral: colours as ``#rrggbb``, dashes from :data:`DASHES`, widths in points,
marker symbols from :data:`SYMBOLS`; each renderer maps them to its own names.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from mesg.claims import FLOOR_DB, NOT_EVIDENCE
from mesg.errors import ConfigurationError
from mesg.guard import LoopStability

DASHES = ("solid", "dash", "dot", "dashdot", "longdash")
SYMBOLS = ("circle", "square", "triangle-down", "triangle-up", "x", "circle-open",
           "diamond-open", "square-open", "x-thin")
SCALES = ("linear", "log", "symlog")
CURVE_ROLES = ("model", "removed", "unstable", "reference")
MARKER_ROLES = ("seed", "hypothesis", "minimum", "pole")
FLOOR_SIDES = ("below", "above")
FLOOR_BELOW_LABEL = f"exact: below −{FLOOR_DB:.0f} dB (floating-point floor)"
FLOOR_ABOVE_LABEL = f"exact: above {FLOOR_DB:.0f} dB (floating-point floor)"
FAINT_OPACITY = 0.45  # an unstable loop's curve: drawn, but not to be read as data
FAINT_WIDTH = 0.9
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2")


def _array(values) -> np.ndarray:
    """A read-only float copy: a model is data, and nobody draws on it."""
    out = np.array(values, dtype=float).ravel()
    out.flags.writeable = False
    return out


def _check(value: str, allowed: tuple[str, ...], what: str) -> None:
    if value not in allowed:
        raise ConfigurationError(f"figure model: {what} = {value!r}; expected one of "
                                 + ", ".join(allowed))


@dataclass(frozen=True)
class Style:
    """A line's look: colour ``#rrggbb``, dash (:data:`DASHES`), width (pt), opacity."""

    color: str
    dash: str = "solid"
    width: float = 1.6
    opacity: float = 1.0

    def __post_init__(self) -> None:
        _check(self.dash, DASHES, "dash")

    def faint(self) -> Style:
        """This style thin and light: an unstable loop's curve."""
        return replace(self, width=min(self.width, FAINT_WIDTH), opacity=FAINT_OPACITY)


@dataclass(frozen=True)
class Axis:
    """One axis: title (with its unit), scale (:data:`SCALES`), limits in data units
    (None: the renderer's autoscale over what is drawn), tick positions (None: the
    renderer's), and the linear half-width of a ``symlog`` axis."""

    title: str
    scale: str = "linear"
    limits: tuple[float, float] | None = None
    ticks: tuple[float, ...] | None = None
    linthresh: float = 10.0

    def __post_init__(self) -> None:
        _check(self.scale, SCALES, "scale")


@dataclass(frozen=True, eq=False)
class Curve:
    """One line.

    Attributes
    ----------
    label : str
        Its legend name, with the loop's flag (:func:`flagged_label`).
    x, y : ndarray
        Read-only; NaN is a gap. A floor piece has y = ±FLOOR_DB where it is at the
        floor, NaN elsewhere.
    role : str
        What it is: ``"model"`` (computed by mesg), ``"removed"`` (a path a decoupler
        removes), ``"unstable"`` (a curve's points from unstable loops too), ``"reference"``.
    style : Style
    status : LoopStability or None
        The loop the curve came from (the worst of them); None for no loop.
    legend : bool
        Named in the legend.
    group : str
        Curves shown and hidden together (the label by default).
    floor : bool
        A piece drawn in the panel's floor band.
    """

    label: str
    x: np.ndarray
    y: np.ndarray
    role: str
    style: Style
    status: LoopStability | None = None
    legend: bool = True
    group: str = ""
    floor: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _array(self.x))
        object.__setattr__(self, "y", _array(self.y))
        if self.x.size != self.y.size:
            raise ConfigurationError(f"figure model: curve {self.label!r} has {self.x.size} "
                                     f"x values and {self.y.size} y values")
        object.__setattr__(self, "group", self.group or self.label)
        _check(self.role, CURVE_ROLES, "curve role")


@dataclass(frozen=True, eq=False)
class Markers:
    """Points without a line: the seed's figures, hypotheses, minima, poles.

    ``notes`` has one description per point (a renderer may show it on hover);
    ``symbol`` is one of :data:`SYMBOLS` (the ``-open`` ones and ``x`` are unfilled)."""

    label: str
    x: np.ndarray
    y: np.ndarray
    symbol: str
    color: str
    role: str
    notes: tuple[str, ...] = ()
    legend: bool = True
    status: LoopStability | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _array(self.x))
        object.__setattr__(self, "y", _array(self.y))
        _check(self.symbol, SYMBOLS, "symbol")
        _check(self.role, MARKER_ROLES, "marker role")
        if self.x.size != self.y.size or (self.notes and len(self.notes) != self.x.size):
            raise ConfigurationError(f"figure model: markers {self.label!r}: {self.x.size} x, "
                                     f"{self.y.size} y, {len(self.notes)} notes")


@dataclass(frozen=True)
class Reference:
    """A horizontal (``"y"``) or vertical (``"x"``) line across the panel at ``value``."""

    axis: str
    value: float
    label: str
    style: Style
    role: str = "reference"
    legend: bool = True

    def __post_init__(self) -> None:
        _check(self.axis, ("x", "y"), "reference axis")
        _check(self.role, ("reference", "seed"), "reference role")


@dataclass(frozen=True)
class Span:
    """A shaded band across the panel between ``x0`` and ``x1``."""

    x0: float
    x1: float
    label: str
    color: str = "#e6e6e6"


@dataclass(frozen=True)
class PointLabel:
    """A short text just above the point (x, y): e.g. ``×2`` where one marker covers two
    poles."""

    x: float
    y: float
    text: str


@dataclass(frozen=True)
class Note:
    """A line of text about the panel, shown in a free corner."""

    text: str
    color: str = "#000000"


@dataclass(frozen=True)
class Key:
    """A legend entry that explains a style, not a curve: a marker ``symbol`` or, with
    ``symbol`` None, a line of ``style``."""

    label: str
    color: str
    symbol: str | None = None
    style: Style | None = None


@dataclass(frozen=True)
class FloorBand:
    """The band beyond the axis (``side`` ``"below"`` or ``"above"``) where the curves at
    the floating-point floor are drawn, and its label."""

    side: str
    label: str

    def __post_init__(self) -> None:
        _check(self.side, FLOOR_SIDES, "floor side")


@dataclass(frozen=True)
class Panel:
    """One axes of a figure; ``cell`` is its (row, column) in the figure's grid."""

    title: str
    x: Axis
    y: Axis
    curves: tuple[Curve, ...] = ()
    markers: tuple[Markers, ...] = ()
    references: tuple[Reference, ...] = ()
    spans: tuple[Span, ...] = ()
    point_labels: tuple[PointLabel, ...] = ()
    notes: tuple[Note, ...] = ()
    keys: tuple[Key, ...] = ()
    floor: FloorBand | None = None
    status: LoopStability | None = None
    legend_title: str | None = None
    message: str | None = None
    cell: tuple[int, int] = (0, 0)

    @property
    def data_curves(self) -> tuple[Curve, ...]:
        """The curves on the axis, not in the floor band."""
        return tuple(c for c in self.curves if not c.floor)

    @property
    def floor_curves(self) -> tuple[Curve, ...]:
        """The pieces in the floor band."""
        return tuple(c for c in self.curves if c.floor)


@dataclass(frozen=True)
class FigureModel:
    """A figure: its name (:data:`mesg.figures.FIGURES`), title, panels on a
    ``grid`` of (rows, columns), and whether its panels share one legend (then its
    title is ``legend_title``)."""

    name: str
    title: str
    panels: tuple[Panel, ...]
    grid: tuple[int, int] = (1, 1)
    shared_legend: bool = False
    legend_title: str | None = None

    def __post_init__(self) -> None:
        rows, columns = self.grid
        cells = [p.cell for p in self.panels]
        if len(set(cells)) != len(cells) or any(not (0 <= r < rows and 0 <= c < columns)
                                               for r, c in cells):
            raise ConfigurationError(f"figure model {self.name!r}: panel cells {cells} do "
                                     f"not fit a {rows} x {columns} grid once each")


# --- rules shared by every figure ---------------------------------------------------------


def flagged_label(label: str, status: LoopStability | None) -> str:
    """``label``, with the verdict appended unless the loop is stable (or there is none)."""
    if status is None or status.stable:
        return label
    return f"{label} ({NOT_EVIDENCE})" if status.unstable else f"{label} ({status.verdict})"


def worst(statuses: Iterable[LoopStability]) -> LoopStability | None:
    """The least stable of ``statuses`` (unstable, then marginal), None for none."""
    rank = {"unstable": 0, "marginal": 1, "stable": 2}
    ordered = sorted(statuses, key=lambda s: rank.get(s.verdict, 0))
    return ordered[0] if ordered else None


def curve(label: str, x, y, style: Style, status: LoopStability | None = None, *,
          role: str = "model", legend: bool = True, group: str = "") -> Curve:
    """A curve of a loop: its label flagged with the loop's verdict, drawn faint when the
    loop is unstable (its values are no steady state)."""
    faint = status is not None and status.unstable
    return Curve(flagged_label(label, status), x, y, role, style.faint() if faint else style,
                 status, legend, group)


def floor_mask(values_db: np.ndarray, side: str) -> np.ndarray:
    """Where a curve in dB is at the floating-point floor on ``side`` (``"below"``:
    <= -FLOOR_DB, a coupling's exact zero; ``"above"``: >= FLOOR_DB, an exact
    attenuation); a NaN is a gap, never the floor. A curve at the floor at half its
    points or more is at the floor wherever it is finite: its few points short of it
    are rounding noise too (another gyro's -246 dB beside <= -250 dB)."""
    values_db = np.asarray(values_db, dtype=float)
    at = values_db <= -FLOOR_DB if side == "below" else values_db >= FLOOR_DB
    if at.size and at.mean() >= 0.5:
        at = at | np.isfinite(values_db)
    return at


def nice_limits(values: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The span of the finite ``values`` widened by 5 % and rounded out to 10 (5 under a
    span of 30, 1 under 6): a dB axis; (-1, 1) for no value."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if not values.size:
        return -1.0, 1.0
    low, high = float(values.min()), float(values.max())
    span = max(high - low, 1.0)
    step = 10.0 if span >= 30.0 else 5.0 if span >= 6.0 else 1.0
    return (step * math.floor((low - 0.05 * span) / step),
            step * math.ceil((high + 0.05 * span) / step))


def log_limits(values: Sequence[float] | np.ndarray) -> tuple[float, float] | None:
    """The span of the positive finite ``values`` widened by 5 % of its decades (a tenth
    of a decade at least) on a log axis; None for no such value."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values) & (values > 0)]
    if not values.size:
        return None
    low, high = np.log10(values.min()), np.log10(values.max())
    margin = 0.05 * max(high - low, 2.0)
    return float(10.0 ** (low - margin)), float(10.0 ** (high + margin))


def _drawn_values(curves: Sequence[Curve], markers: Sequence[Markers],
                  references: Sequence[Reference]) -> np.ndarray:
    return np.concatenate([c.y for c in curves] + [m.y for m in markers]
                          + [np.array([r.value for r in references if r.axis == "y"])])


def db_panel(title: str, curves: Sequence[Curve], x: Axis, y_title: str, *,
             floor_side: str = "below", markers: Sequence[Markers] = (),
             references: Sequence[Reference] = (), max_db: float | None = None,
             **extra) -> Panel:
    """A panel of curves in dB with the floor rule of the module docstring on
    ``floor_side``: the floor pieces follow the curves, and the y limits
    (:func:`nice_limits`) span the other values, the markers and the horizontal
    references, up to ``max_db`` if given. ``extra`` goes to :class:`Panel`."""
    _check(floor_side, FLOOR_SIDES, "floor side")
    data, pieces = [], []
    for c in curves:
        at = floor_mask(c.y, floor_side)
        shown = np.where(at, np.nan, c.y)
        partly = bool(np.isfinite(shown).any())
        if partly or not at.any():  # a curve with no value at all keeps its legend entry
            data.append(replace(c, y=shown))
        if at.any():
            bound = -FLOOR_DB if floor_side == "below" else FLOOR_DB
            pieces.append(replace(c, label=f"{c.label}: exact"
                                  + (" where in the band" if partly else ""),
                                  y=np.where(at, bound, np.nan), floor=True,
                                  group=c.group))
    low, high = nice_limits(_drawn_values(data, markers, references))
    if max_db is not None:
        high = min(high, max_db)
    band = None
    if pieces:
        band = FloorBand(floor_side, FLOOR_BELOW_LABEL if floor_side == "below"
                         else FLOOR_ABOVE_LABEL)
    return Panel(title, x, Axis(y_title, limits=(low, high)), tuple(data + pieces),
                 tuple(markers), tuple(references), floor=band, **extra)


def log_panel(title: str, curves: Sequence[Curve], x: Axis, y_title: str, *,
              references: Sequence[Reference] = (), **extra) -> Panel:
    """A panel on a log y axis: a value that is not positive and finite is a gap; the
    limits (:func:`log_limits`) span the curves and the horizontal references."""
    kept = [replace(c, y=np.where(np.isfinite(c.y) & (c.y > 0), c.y, np.nan)) for c in curves]
    limits = log_limits(_drawn_values(kept, (), references))
    return Panel(title, x, Axis(y_title, "log", limits), tuple(kept),
                 references=tuple(references), **extra)
