"""The figure of a time run (``mesg simulate --plot``).

Five panels against time: the input driven (deg/s for a rate, mV for an excitation),
then the position, drive, rate output and DAC signals of both axes. The two axes' signals
share a scale when they are comparable; when one spans less than 1/:data:`OWN_SCALE_RATIO`
of the other (the cross-axis output of a decoupled loop, tens of dB below the direct
one), the y axis's signal gets its own scale on the right, in its colour, so that
neither draws as a flat line. When the rotor was
lost, the time axis ends shortly after the loss, which a vertical line marks on every
panel; so does the first rotor contact. The run-up to a loss (the DAC saturated until
the rotor reached its stops: the loop no longer acts, the DSP's numbers grow without
bound) does not set the scale: each panel is scaled to the run before it, the blow-up
is shaded, and a panel whose signal leaves that scale says how far it went.

:func:`run_figure` builds the :class:`matplotlib.figure.Figure` (no pyplot, no global
state); :func:`to_png` renders it with no date or version in the file, so the same run
gives the same bytes.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mesg.digital.simulate import SimulationResult
from mesg.loop.config import INPUTS

__all__ = ["FIGURE_FORMATS", "OWN_SCALE_RATIO", "BlowUp", "blow_up", "figure_format",
           "own_scales", "render", "run_figure", "to_png", "wrapped_suptitle"]

#: Saturated samples closer than this are one episode of a blow-up, s (several periods
#: of the nutation and of the crossover).
EPISODE_GAP_S = 0.02
#: A panel is clipped when its signal after the blow-up's onset leaves the range before
#: it by more than this factor of that range.
CLIP_FACTOR = 2.0
#: The x and y signals of a panel get a scale each when the larger's span exceeds the
#: smaller's by more than this factor (on a shared scale the smaller would fill under a
#: tenth of the panel).
OWN_SCALE_RATIO = 10.0
_COLORS = {"x": "tab:blue", "y": "tab:orange"}

_GROUPS = (("pos", "pos (V)"), ("drive", "drive (V)"), ("rate_out", "rate_out (V)"),
           ("dac", "dac (V)"))


@dataclass(frozen=True)
class BlowUp:
    """The run-up to a lost rotor.

    Attributes
    ----------
    onset_s : float
        The first sample of the DAC's last saturated episode before the loss (episodes
        closer than :data:`EPISODE_GAP_S` merged).
    lost_s : float
        When the rotor was lost.
    onset_index, lost_index : int
    """

    onset_s: float
    lost_s: float
    onset_index: int
    lost_index: int


def blow_up(result: SimulationResult) -> BlowUp | None:
    """The blow-up before the rotor was lost: None when it was not lost, when the DAC
    was not saturated up to the loss (nothing to clip: the signals until the loss are
    the loop's), or when the saturation started with the run (the whole run is the
    blow-up)."""
    if result.lost_at_s is None or result.time_s.size < 2:
        return None
    t = result.time_s
    period = float(t[1] - t[0])
    lost = min(int(round(result.lost_at_s / period)), t.size)
    gap = max(int(round(EPISODE_GAP_S / period)), 1)
    saturated = np.flatnonzero(result.saturated[:lost])
    if not saturated.size or lost - saturated[-1] > gap:
        return None
    jumps = np.flatnonzero(np.diff(saturated) > gap)
    onset = int(saturated[jumps[-1] + 1] if jumps.size else saturated[0])
    if onset < max(10, lost // 20):
        return None
    return BlowUp(float(t[onset]), float(result.lost_at_s), onset, lost)


def _driven(result: SimulationResult, input_name: str | None) -> list[str]:
    if input_name is not None:
        return [input_name]
    return [n for n in INPUTS if n in result.signals and np.any(result.signals[n] != 0)]


def _range(values: np.ndarray) -> tuple[float, float] | None:
    finite = values[np.isfinite(values)]
    if not finite.size:
        return None
    return float(finite.min()), float(finite.max())


def _clip(ax, series: list[np.ndarray], up: BlowUp, unit: str, label: str,
          row: int = 0) -> None:
    """Scale ``ax`` to the run before ``up``'s onset when the signals leave that range
    by more than :data:`CLIP_FACTOR`, and say how far they went (the note on text row
    ``row`` from the panel's bottom: a panel's two scales each have their own)."""
    before = [_range(s[:up.onset_index]) for s in series]
    after = [_range(s[up.onset_index:up.lost_index]) for s in series]
    before = [b for b in before if b is not None]
    after = [a for a in after if a is not None]
    if not before or not after:
        return
    lo, hi = min(b[0] for b in before), max(b[1] for b in before)
    span = max(hi - lo, 1e-12 * max(abs(lo), abs(hi), 1e-300))
    far_lo, far_hi = min(a[0] for a in after), max(a[1] for a in after)
    if far_hi - hi <= CLIP_FACTOR * span and lo - far_lo <= CLIP_FACTOR * span:
        return
    margin = 0.15 * span
    ax.set_ylim(lo - margin, hi + margin)
    extreme = far_hi if abs(far_hi) >= abs(far_lo) else far_lo
    ax.text(0.01, 0.04 + 0.1 * row,
            f"clipped: {label} reaches {extreme:.3g} {unit} in the blow-up",
            transform=ax.transAxes, fontsize=7, color="darkred", va="bottom")


def _span(values: np.ndarray, up: BlowUp | None) -> float:
    """The span of a signal's finite values before the blow-up (the whole run without
    one): what its scale must show."""
    found = _range(values[:up.onset_index] if up is not None else values)
    return 0.0 if found is None else found[1] - found[0]


def own_scales(x: np.ndarray, y: np.ndarray, up: BlowUp | None = None) -> bool:
    """Whether the x and y signals of a panel need a scale each: both vary, and one's
    span exceeds the other's by more than :data:`OWN_SCALE_RATIO`."""
    a, b = sorted((_span(x, up), _span(y, up)))
    return a > 0 and b > OWN_SCALE_RATIO * a


def _panel(ax, result: SimulationResult, group: str, label: str, up: BlowUp | None,
           dac_limit_v: float | None) -> list:
    """One output panel: ``group``'s x and y signals, on one scale or (see
    :func:`own_scales`) the y signal on its own scale on the right; returns the panel's
    scales (``ax``, and the right one when there is one)."""
    signals = {axis: result.signals[f"{group}_{axis}"] for axis in "xy"}
    split = own_scales(signals["x"], signals["y"], up)
    scales = {"x": ax, "y": ax.twinx() if split else ax}
    for axis, values in signals.items():
        scales[axis].plot(result.time_s, values, lw=0.8, color=_COLORS[axis],
                          label=f"{group}_{axis}")
    unit = label[len(group):].strip()
    if split:
        for axis, scale in scales.items():
            scale.set_ylabel(f"{group}_{axis} {unit}", color=_COLORS[axis])
            scale.tick_params(axis="y", colors=_COLORS[axis])
    else:
        ax.set_ylabel(label)
    if up is not None and group != "dac":
        if split:
            for row, (axis, scale) in enumerate(scales.items()):
                _clip(scale, [signals[axis]], up, "V", f"{group}_{axis}", row)
        else:
            _clip(ax, list(signals.values()), up, "V", group)
    if group == "dac" and dac_limit_v is not None:
        drawn = False
        for scale, series in ((ax, [signals["x"]] if split else list(signals.values())),
                              *(((scales["y"], [signals["y"]]),) if split else ())):
            peak = max(float(np.max(np.abs(v), initial=0.0)) for v in series)
            if peak >= 0.2 * dac_limit_v:  # near enough to matter: the limit on the axis
                for sign in (1, -1):
                    scale.axhline(sign * dac_limit_v, color="gray", ls="--", lw=0.8)
                drawn = True
        if not drawn:  # far below it: named, not drawn, so the command keeps its scale
            ax.set_ylabel(f"{'dac_x' if split else 'dac'} (V; limit ±{dac_limit_v:g})",
                          color=_COLORS["x"] if split else "black")
    return list(dict.fromkeys(scales.values()))


def _mark(ax, t: float, color: str, style: str) -> None:
    ax.axvline(t, color=color, ls=style, lw=1.0)


def run_figure(result: SimulationResult, title: str, *, input_name: str | None = None,
               dac_limit_v: float | None = None):
    """The figure of ``result``.

    Parameters
    ----------
    result : SimulationResult
    title : str
    input_name : str, optional
        The input driven (default: every input that is not identically 0).
    dac_limit_v : float, optional
        Drawn as dashed lines on the DAC panel (default: none).

    Returns
    -------
    matplotlib.figure.Figure
        Five axes, top to bottom: input, pos, drive, rate_out, dac (``figure.axes[:5]``);
        then the right-hand scale of each output panel whose y signal has its own
        (:func:`own_scales`).
    """
    from matplotlib.figure import Figure

    t = result.time_s
    figure = Figure(figsize=(8, 9))
    axes = figure.subplots(5, 1, sharex=True,
                           gridspec_kw={"height_ratios": [0.8, 1, 1, 1, 1]})
    driven = _driven(result, input_name)
    top = axes[0]
    rate = any(n.startswith("rate") for n in driven)
    for name in driven:
        values = result.signals[name]
        values = np.degrees(values) if name.startswith("rate") else 1e3 * values
        top.plot(t, values, lw=0.9, color="k" if len(driven) == 1 else None, label=name)
    top.set_ylabel("input (deg/s)" if rate else "input (mV)")
    if driven:
        top.legend(fontsize=7, loc="upper right")
    up = blow_up(result)
    panels = [_panel(ax, result, group, label, up, dac_limit_v)
              for ax, (group, label) in zip(axes[1:], _GROUPS, strict=True)]
    dac = axes[-1]
    if result.any_saturated:
        dac.fill_between(t, 0, 1, where=result.saturated, color="r", alpha=0.2,
                         transform=dac.get_xaxis_transform(), label="DAC saturated")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if up is not None:
            ax.axvspan(up.onset_s, up.lost_s, color="r", alpha=0.08)
        if result.lost_at_s is not None:
            _mark(ax, result.lost_at_s, "darkred", "--")
        if result.contact_at_s is not None:
            _mark(ax, result.contact_at_s, "darkorange", ":")
    for scales in panels:  # one legend a panel, for both of its scales
        scales[0].legend(handles=[h for scale in scales
                                  for h in scale.get_legend_handles_labels()[0]],
                         fontsize=7, loc="upper right")
    notes = []
    if result.lost_at_s is not None:
        notes.append(f"rotor lost at {result.lost_at_s:g} s (dashed)")
        if up is not None:
            notes.append(f"DAC saturated from {up.onset_s:g} s to the loss (shaded)")
        end = result.lost_at_s
        top.set_xlim(t[0], end + 0.04 * max(end - t[0], 2 * (t[1] - t[0])))
    if result.contact_at_s is not None:
        notes.append(f"rotor contact at {result.contact_at_s:g} s (dotted)")
    if notes:
        top.set_title("; ".join(notes), fontsize=8, color="darkred")
    axes[-1].set_xlabel("time (s)")
    wrapped_suptitle(figure, title, fontsize=10)
    figure.tight_layout()
    return figure


def wrapped_suptitle(figure, text: str, *, fontsize: float = 10, width_fraction: float = 0.96):
    """Set ``text`` as the figure's title, wrapped at word boundaries so that every line
    fits within ``width_fraction`` of the figure's width (a line break in ``text`` is
    kept). Lay the figure out afterwards (``tight_layout``), which leaves room for it.

    Returns
    -------
    matplotlib.text.Text
        The title.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.font_manager import FontProperties

    canvas = figure.canvas if isinstance(figure.canvas, FigureCanvasAgg) else \
        FigureCanvasAgg(figure)
    renderer = canvas.get_renderer()
    font = FontProperties(size=fontsize)
    room = width_fraction * figure.bbox.width

    def width(line: str) -> float:
        return renderer.get_text_width_height_descent(line, font, ismath=False)[0]

    lines = []
    for paragraph in text.split("\n"):
        line = ""
        for word in paragraph.split():
            candidate = f"{line} {word}" if line else word
            if line and width(candidate) > room:
                lines.append(line)
                line = word
            else:
                line = candidate
        lines.append(line)
    return figure.suptitle("\n".join(lines), fontsize=fontsize)


#: The figure files mesg writes, by extension.
FIGURE_FORMATS = {".png": "png", ".svg": "svg"}


def figure_format(path) -> str | None:
    """``png`` or ``svg`` for a file named so (any case), None for another name."""
    return FIGURE_FORMATS.get(Path(str(path)).suffix.lower())


def render(figure, fmt: str = "png", dpi: int = 100) -> bytes:
    """``figure`` as PNG or SVG bytes, without a date or version and with fixed SVG ids
    (the same figure, the same bytes)."""
    import matplotlib

    buffer = io.BytesIO()
    metadata = {"Software": None} if fmt == "png" else {"Date": None, "Creator": None}
    with matplotlib.rc_context({"svg.hashsalt": "mesg"}):
        figure.savefig(buffer, format=fmt, dpi=dpi, metadata=metadata)
    return buffer.getvalue()


def to_png(figure, dpi: int = 100) -> bytes:
    """``figure`` as PNG bytes (:func:`render`)."""
    return render(figure, "png", dpi)
