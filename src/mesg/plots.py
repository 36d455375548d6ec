"""Figures of the reproduction, one function per seed figure.

Each function takes a :class:`~mesg.reproduction.Reproduction` and returns a
``matplotlib.figure.Figure`` built without pyplot (no global figure state), laid out
with ``tight_layout`` (constrained layout and minor log grids double the rendering
time of a report), titled
with the seed figure it corresponds to, axes labelled with units, a legend, and a log
frequency axis where the seed uses one. :data:`FIGURES` lists them in report order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from matplotlib.figure import Figure

from mesg.claims import FLOOR_DB, NOT_EVIDENCE
from mesg.guard import LoopStability
from mesg.loop import LoopOptions
from mesg.mismatch import SEED_ATTENUATION_10HZ_DB
from mesg.reproduction import (
    CONFIGURATIONS,
    SEED_POSITION_ATTENUATION_DB,
    STIFFNESS_CASES,
    Reproduction,
    seed_loop,
    stiffness_case,
    suspension_stiffness,
)
from mesg.response import db, rate_coupling_db
from mesg.seed import SEED

_ABSTRACT = (SEED["coupling_kc_only_abstract_db"].value, SEED["coupling_full_abstract_db"].value)
_CONCLUSION = (SEED["coupling_kc_only_conclusion_db"].value,
               SEED["coupling_full_conclusion_db"].value)


def _figure(title: str, panels: int = 1, height: float = 4.2) -> tuple[Figure, list]:
    figure = Figure(figsize=(6.4 * min(panels, 2) if panels > 1 else 7.0, height))
    axes = figure.subplots(1, panels, squeeze=False)[0].tolist()
    figure.suptitle(title, fontsize=11)
    return figure, axes


def _decade(value: float, _position=None) -> str:
    """A decade tick as plain text (0.1, 1, 10, 100, 1000, 1e+04): matplotlib's default
    mathtext labels cost a third of a report's rendering time."""
    size = abs(value)
    if size == 0.0:
        return "0"
    text = f"{size:g}" if 1e-3 <= size < 1e4 else f"{size:.0e}"
    return f"−{text}" if value < 0 else text


def _finish(figure: Figure, bottom: float = 0.0) -> Figure:
    from matplotlib.ticker import FuncFormatter, NullFormatter

    for ax in figure.axes:
        for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            low, high = sorted(limits)
            # an axis spanning less than a decade keeps its labelled minor ticks
            if axis.get_scale() == "symlog" or (axis.get_scale() == "log" and low > 0
                                                and high / low >= 10.0):
                axis.set_major_formatter(FuncFormatter(_decade))
                axis.set_minor_formatter(NullFormatter())
    figure.tight_layout(rect=(0.0, bottom, 1.0, 1.0))
    return figure


@dataclass(frozen=True)
class _Curve:
    """One curve in dB: its legend label and matplotlib line style."""

    label: str
    frequency_hz: np.ndarray
    values_db: np.ndarray
    style: dict = field(default_factory=dict)


_CYCLE = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


def _nice_limits(low: float, high: float) -> tuple[float, float]:
    """``low``, ``high`` widened by a margin and rounded out to 10 dB (5 dB for a span
    under 30 dB, 1 dB under 6 dB)."""
    span = max(high - low, 1.0)
    step = 10.0 if span >= 30.0 else 5.0 if span >= 6.0 else 1.0
    margin = 0.04 * span
    return step * math.floor((low - margin) / step), step * math.ceil((high + margin) / step)


def floor_mask(values_db: np.ndarray, side: str) -> np.ndarray:
    """Where a curve in dB is at the floating-point floor on ``side`` (``"below"``:
    <= -FLOOR_DB, a coupling's exact zero; ``"above"``: >= FLOOR_DB, an exact
    attenuation); a NaN is a gap, never the floor. A curve at the floor at half its
    points or more is at the floor wherever it is finite: its few points short of it
    are rounding noise too (another gyro's -246 dB beside <= -250 dB)."""
    values_db = np.asarray(values_db, dtype=float)
    at = values_db <= -FLOOR_DB if side == "below" else values_db >= FLOOR_DB
    if at.mean() >= 0.5:
        at = at | np.isfinite(values_db)
    return at


def _draw_db(ax, curves: list[_Curve], marks: tuple[float, ...] = (), *,
             exact_side: str = "below") -> None:
    """Draw dB curves on a log frequency axis scaled to what they show.

    A value at the floating-point floor (|dB| >= :data:`FLOOR_DB`: an exact zero or an
    exact decoupling) is no data point: it is left out of the curve, and a curve that has
    any is also drawn, in its own style, inside a hatched band beyond the axis' range
    (below it for couplings, ``exact_side="below"``; above it for attenuations), which
    says "exact: below −250 dB". The axis spans the curves' other values and ``marks``
    (e.g. the seed's figures); its ticks stop before the band.
    """
    from matplotlib.ticker import MaxNLocator

    floors = [floor_mask(c.values_db, exact_side) for c in curves]
    shown = [np.where(floor, np.nan, c.values_db) for c, floor in zip(curves, floors,
                                                                      strict=True)]
    data = np.concatenate([v[np.isfinite(v)] for v in shown]
                          + [np.asarray(marks, dtype=float)])
    low, high = _nice_limits(float(data.min()), float(data.max())) if data.size else (-1, 1)
    for c, values in zip(curves, shown, strict=True):
        if np.any(np.isfinite(values)):
            ax.semilogx(c.frequency_hz, values, label=c.label, **c.style)
    ticks = [t for t in MaxNLocator(nbins=8, steps=[1, 2, 2.5, 5, 10]).tick_values(low, high)
             if low <= t <= high]
    exact = [(c, floor, np.any(np.isfinite(values)))
             for c, floor, values in zip(curves, floors, shown, strict=True) if floor.any()]
    if exact:
        band = 0.14 * (high - low) + 2.0 * len(exact)
        edge, far = (low, low - band) if exact_side == "below" else (high, high + band)
        ax.axhspan(min(edge, far), max(edge, far), facecolor="0.93", edgecolor="0.6",
                   hatch="///", lw=0.0, zorder=0)
        bound = f"below −{FLOOR_DB:.0f} dB" if exact_side == "below" else \
            f"above {FLOOR_DB:.0f} dB"
        # the label in the band's outer part, the curves in its inner part: none hidden
        ax.text(0.01, edge + 0.78 * (far - edge), f"exact: {bound} (floating-point floor)",
                transform=ax.get_yaxis_transform(), ha="left", va="center", fontsize=7,
                color="0.25")
        for index, (c, floor, partly) in enumerate(exact):
            level = edge + 0.5 * (far - edge) * (index + 1) / (len(exact) + 1)
            ax.semilogx(c.frequency_hz, np.where(floor, level, np.nan),
                        label=f"{c.label}: exact{' where in the band' if partly else ''}",
                        **c.style)
        low, high = (far, high) if exact_side == "below" else (low, far)
    ax.set_ylim(low, high)
    ax.set_yticks(ticks)


def flagged_label(label: str, status: LoopStability) -> str:
    """``label``, with the verdict appended unless the loop is stable."""
    if status.unstable:
        return f"{label} ({NOT_EVIDENCE})"
    return label if status.stable else f"{label} ({status.verdict})"


def _legend_below(ax, columns: int, title: str | None = None) -> None:
    """The legend under the axes, where it hides no curve (``tight_layout`` makes room)."""
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=columns,
              title=title, title_fontsize=7, frameon=False)


def _seed_marks(ax, values: tuple[float, ...], marker: str, label: str) -> None:
    """The seed's figures at 1 Hz, where the seed states them."""
    ax.plot([1.0] * len(values), values, marker, ms=6, ls="none", label=label)


def fig4_loops(model: str) -> list[tuple[str, LoopOptions]]:
    """The loops of seed Fig. 4 in one formulation, with their legend names, in drawing
    order (both renderers, :mod:`mesg.report.interactive` too): no compensation, Kc on
    (the seed's curve), D, D with the seed's O, and on the rigid body its own O."""
    plain = stiffness_case(0.0, model)
    loops = [(f"plain: no compensation (k = {plain.k:g})", plain),
             ("no decoupling, Kc on (the seed's curve)", seed_loop("stiffness", model)),
             ("inner D(s)", seed_loop("inner", model)),
             ("inner + seed O(s) (Eq. 9)", seed_loop("full", model))]
    if model == "rigid-body":
        loops.append(("inner + rigid-body O(s)", seed_loop("full", model, outer="rigid-body")))
    return loops


def fig4_rate_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 4: cross-axis rate coupling without decoupling, inner, inner + outer."""
    figure, (left, right) = _figure("Seed Fig. 4 — cross-axis rate coupling "
                                    "|rate_x→rate_out_x| / |rate_x→rate_out_y|", 2, height=5.6)
    for ax, model in ((left, "paper"), (right, "rigid-body")):
        plain = stiffness_case(0.0, model)
        styles = ((0, (1, 3)), "-", "--", "-.", ":")
        curves = []
        for color, style, (label, options) in zip(_CYCLE, styles, fig4_loops(model),
                                                  strict=False):
            frf = rep.response(options)
            line = {"linestyle": style, "color": color}
            if options == plain:  # thick and light: it runs under the Kc-on curve
                line.update(lw=3.2, alpha=0.5)
            curves.append(_Curve(flagged_label(label, rep.loop_status(options)), frf.frequency_hz,
                                 rate_coupling_db(frf), line))
        _draw_db(ax, curves, _ABSTRACT + _CONCLUSION)
        _seed_marks(ax, _ABSTRACT, "kv", "seed abstract (1 Hz)")
        _seed_marks(ax, _CONCLUSION, "r^", "seed conclusion (1 Hz)")
        ax.set_title(f"{model} formulation", fontsize=10)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("coupling (dB)")
        ax.grid(True, which="major", alpha=0.3)
        _legend_below(ax, 2)
    return _finish(figure)


def fig6_position_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 6: position coupling excite_x → pos_y without (I1) and with (I2) D."""
    figure, (ax,) = _figure("Seed Fig. 6 — position coupling excite_x → pos_y")
    i1, i2 = rep.response(seed_loop("stiffness")), rep.response(seed_loop("inner"))
    without, with_d = (flagged_label(label, rep.loop_status(seed_loop(configuration)))
                       for label, configuration in (("I1: without D(s)", "stiffness"),
                                                    ("I2: with D(s) (Eq. 12)", "inner")))
    _draw_db(ax, [_Curve(without, i1.frequency_hz, db(i1.path("excite_x", "pos_y")),
                         {"color": _CYCLE[0]}),
                  _Curve(with_d, i2.frequency_hz,
                         db(i2.path("excite_x", "pos_y")),
                         {"color": _CYCLE[1], "linestyle": "--"})])
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|pos_y / excite_x| (dB, V/V)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return _finish(figure)


def fig8_outer_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 8: excitation to the drive (O1) and to the rate output (O2)."""
    figure, (ax,) = _figure("Seed Fig. 8 — outer decoupler on the excitation path")
    inner, full = rep.response(seed_loop("inner")), rep.response(seed_loop("full"))
    f = inner.frequency_hz

    def no_o(label: str) -> str:
        return flagged_label(label, rep.loop_status(seed_loop("inner")))

    def seed_o(label: str) -> str:
        return flagged_label(label, rep.loop_status(seed_loop("full")))

    _draw_db(ax, [
        _Curve(no_o("O1: excite_x → drive_y (no O)"), f, db(inner.path("excite_x", "drive_y")),
               {"color": _CYCLE[0], "lw": 2.4, "alpha": 0.6}),
        _Curve(seed_o("O2: excite_x → rate_out_y (seed O), on O1"), f,
               db(full.path("excite_x", "rate_out_y")), {"color": _CYCLE[1], "ls": "--"}),
        _Curve(no_o("excite_x → drive_x (no O)"), f, db(inner.path("excite_x", "drive_x")),
               {"color": _CYCLE[2], "ls": ":"}),
        _Curve(seed_o("excite_x → rate_out_x (seed O): removed"), f,
               db(full.path("excite_x", "rate_out_x")), {"color": _CYCLE[3], "ls": "-."})])
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|output / excite_x| (dB, V/V)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return _finish(figure)


_CASE_NAMES = {0.0: "no compensation", 1.0: "proper", 2.0: "over-compensated"}


def fig10_closed_loop(rep: Reproduction) -> Figure:
    """Seed Fig. 10: closed loop excite_x → pos_x for under/proper/over compensation."""
    figure, (ax,) = _figure("Seed Fig. 10 — closed loop excite_x → pos_x at k = 0, 1, 2 "
                            "(no decoupler)")
    curves = []
    for case in STIFFNESS_CASES:
        frf = rep.response(case.options)
        name = _CASE_NAMES.get(case.k, "under-compensated" if case.k < 1 else
                               "over-compensated")
        curves.append(_Curve(flagged_label(f"{case.name}: k = {case.k:g} ({name})",
                                           rep.loop_status(case.options)),
                             frf.frequency_hz, db(frf.path("excite_x", "pos_x"))))
    _draw_db(ax, curves)
    ax.axvspan(10, 100, color="0.9", zorder=0, label="10–100 Hz")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|pos_x / excite_x| (dB, V/V)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    return _finish(figure)


def fig11_stiffness(rep: Reproduction) -> Figure:
    """Seed Fig. 11: suspension stiffness with and without compensation."""
    figure, (ax,) = _figure("Seed Fig. 11 — suspension stiffness |Ks Ka Kv Gc − (1 − k) Kn|")
    f = rep.response(STIFFNESS_CASES[0].options).frequency_hz
    for case in STIFFNESS_CASES:
        ax.loglog(f, suspension_stiffness(rep.design, rep.params, case.k, f),
                  label=flagged_label(f"{case.name}: k = {case.k:g}",
                                      rep.loop_status(case.options)))
    ref = rep.design.reference_hz
    ax.axvline(ref, color="k", lw=0.8, ls=":",
               label=f"+{rep.design.stiffness_increase_pct:.1f} % at {ref:.3g} Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("stiffness (N m/rad)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(figure)


def scale_factor(rep: Reproduction) -> Figure:
    """Scale factor |rate_x → drive_y| in both formulations (the paper form's λ/s), and
    each one's deviation from H/Kv, where the formulations and the seed's figure part."""
    figure, (ax, deviation) = _figure("Scale factor (seed §2.1): |rate_x → drive_y| with "
                                      "stiffness compensation, no decoupler", 2)
    to_dps = math.pi / 180 * 1e3
    e = rep.params.electronics
    # rate_x is rebalanced by the y torquer: its reference is H / Kv_y
    ideal = rep.params.rotor.H / e.Kv[1] * to_dps
    name = "H/Kv" if e.Kv[0] == e.Kv[1] else "H/Kv_y"
    seed = SEED["scale_factor_mv_per_dps"].value
    styles = {"paper": {"color": "tab:blue", "lw": 1.4},
              "rigid-body": {"color": "tab:orange", "lw": 3.0, "alpha": 0.55, "zorder": 3}}
    for panel in (ax, deviation):
        panel.axhline(ideal if panel is ax else 0.0, color="k", lw=0.9, ls=":", zorder=1,
                      label=f"{name} = {ideal:.2f}")
        panel.axhline(seed if panel is ax else 100 * (seed / ideal - 1), color="r", lw=0.9,
                      ls="--", zorder=1,
                      label=f"seed {seed:g} ({100 * (seed / ideal - 1):+.2f} %)")
    spread = [abs(100 * (seed / ideal - 1))]
    for model in ("rigid-body", "paper"):
        options = seed_loop("stiffness", model)
        frf = rep.response(options)
        values = np.abs(frf.path("rate_x", "drive_y")) * to_dps
        label = flagged_label(f"{model} formulation", rep.loop_status(options))
        ax.loglog(frf.frequency_hz, values, label=label, **styles[model])
        relative = 100 * (values / ideal - 1)
        deviation.semilogx(frf.frequency_hz, relative, label=label, **styles[model])
        if model == "rigid-body":  # its flat part, below the loop's dynamics
            spread.append(float(np.max(np.abs(relative[frf.frequency_hz <= 10.0]),
                                       initial=0.0)))
    limit = max(5.0, 5.0 * math.ceil(1.3 * max(spread) / 5.0))
    deviation.set_ylim(-limit, limit)
    deviation.set_title(f"deviation from {name} (±{limit:g} %)", fontsize=10)
    deviation.set_ylabel("deviation (%)")
    ax.set_title("scale factor", fontsize=10)
    ax.set_ylabel("scale factor (mV/(°/s))")
    for panel in (ax, deviation):
        panel.set_xlabel("frequency (Hz)")
        panel.grid(True, which="major", alpha=0.3)
        panel.legend(fontsize=8, loc="upper right")
    return _finish(figure)


_POLE_KINDS = (("loop mode", "x", "k"), ("hidden", "o", "tab:blue"),
               ("rotor mode kept by a cancellation", "D", "tab:orange"),
               ("exogenous (case angle)", "s", "tab:green"))


def pole_kind(pole) -> str:
    """The pole map's name for a closed-loop pole's kind (both renderers)."""
    if pole.exogenous:
        return "exogenous (case angle)"
    if pole.hidden:
        return "hidden"
    return "rotor mode kept by a cancellation" if pole.note else "loop mode"


def overlapping(values: np.ndarray, y_span_hz: float, linthresh: float = 10.0
                ) -> list[tuple[complex, int]]:
    """Groups of poles that one marker of the pole map covers: within 0.03 of Re p on
    the symlog axis (linear within ``linthresh`` rad/s, decades beyond) and within 1.5 %
    of ``y_span_hz`` in Im p / 2π. Each group of two or more as its first pole and its
    size (the x and y axes of a decoupled loop give every pole twice)."""
    values = np.asarray(values, dtype=complex)
    x = np.sign(values.real) * np.log10(1.0 + np.abs(values.real) / linthresh)
    y = values.imag / (2 * np.pi)
    taken = np.zeros(values.size, dtype=bool)
    groups = []
    for i in range(values.size):
        if taken[i]:
            continue
        same = ~taken & (np.abs(x - x[i]) <= 0.03) & (np.abs(y - y[i]) <= 0.015 * y_span_hz)
        taken |= same
        if same.sum() > 1:
            groups.append((complex(values[i]), int(same.sum())))
    return groups


def _symlog_ticks(values: np.ndarray, linthresh: float) -> list[float]:
    """Ticks at every second decade of |Re p| beyond ``linthresh``, and 0."""
    top = max(float(np.max(np.abs(values))) if values.size else 0.0, 10 * linthresh)
    decades = range(int(math.ceil(math.log10(top))), int(math.log10(linthresh)), -2)
    ticks = [0.0]
    if np.any(values < 0):
        ticks = [-(10.0 ** k) for k in decades] + ticks
    if np.any(values > 0):
        ticks += [10.0 ** k for k in reversed(decades)]
    return ticks


def pole_map(rep: Reproduction) -> Figure:
    """Closed-loop poles of each configuration, hidden and cancelled modes marked, and
    the number of poles where one marker covers several (:func:`overlapping`)."""
    figure = Figure(figsize=(12.0, 6.8))
    figure.suptitle("Closed-loop poles of the whole interconnection (proper compensation; "
                    "plain: none)", fontsize=11)
    axes = figure.subplots(2, 4)
    handles: dict[str, object] = {}
    for row, model in enumerate(("rigid-body", "paper")):
        for col, configuration in enumerate(CONFIGURATIONS):
            ax = axes[row][col]
            report = rep.stability_report(seed_loop(configuration, model))
            poles = report.poles
            for label, marker, color in _POLE_KINDS:
                chosen = [p.value for p in poles if pole_kind(p) == label]
                if chosen:
                    handles[label] = ax.plot(np.real(chosen), np.imag(chosen) / (2 * np.pi),
                                             marker, color=color, mfc="none", ms=7, ls="none",
                                             label=label)[0]
            values = np.array([p.value for p in poles])
            top = max(float(np.max(np.abs(values.imag))) / (2 * np.pi), 100.0)
            for value, count in overlapping(values, 2.5 * top):
                ax.annotate(f"×{count}", (value.real, value.imag / (2 * np.pi)),
                            textcoords="offset points", xytext=(0, 6), ha="center",
                            fontsize=6)
            ax.set_xscale("symlog", linthresh=10.0)
            ax.set_xticks(_symlog_ticks(values.real, 10.0))
            ax.set_ylim(-1.25 * top, 1.25 * top)
            ax.set_title(f"{configuration}, {model}: {report.verdict}", fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("Re (rad/s)")
            ax.set_ylabel("Im / 2π (Hz)")
    # one legend for the eight panels, under them, where it hides no pole
    figure.legend(list(handles.values()), list(handles), loc="lower center",
                  ncol=len(handles), fontsize=8, frameon=False,
                  title="×n: n poles under one marker", title_fontsize=8)
    return _finish(figure, bottom=0.08)


def mismatch(rep: Reproduction) -> Figure:
    """Position-coupling attenuation at 1 Hz vs error of each nominal parameter, under-
    and over-estimates; stable loops solid, unstable dotted, hypotheses marked."""
    figure, axes = _figure("Seed Figs. 6, 12 — position-coupling attenuation at 1 Hz vs "
                           "nominal error (solid: stable loops)", 2, height=5.6)
    for ax, sign, side in ((axes[0], -1.0, "under"), (axes[1], 1.0, "over")):
        for result in rep.mismatch:
            keep = np.sign(result.relative_error) == sign
            x = 100 * np.abs(result.relative_error[keep])
            y = result.attenuation_db[keep]
            stable = result.stable[keep]
            line, = ax.semilogx(x, np.where(stable, y, np.nan), label=result.parameter)
            ax.semilogx(x, y, ":", color=line.get_color(), lw=0.9)
            for h in result.hypotheses:
                if np.sign(h.relative_error) == sign:
                    ax.plot(100 * abs(h.relative_error), h.attenuation_1hz_db,
                            "o" if h.stable else "x", color=line.get_color(),
                            mfc=line.get_color() if h.stable else "none", ms=7)
        for label, value in SEED_POSITION_ATTENUATION_DB.items():
            ax.axhline(value, color="k", lw=0.8, ls="--" if label == "simulated" else ":",
                       label=f"seed {label} {value} dB")
        ax.plot([], [], "ko", label="hypothesis, stable loops")
        ax.plot([], [], "kx", label=f"hypothesis, {NOT_EVIDENCE}")
        ax.plot([], [], "k:", lw=0.9, label="unstable loop")
        ax.set_title(f"nominal {side}-estimated", fontsize=10)
        ax.set_xlabel(f"nominal {side}-estimate (%)")
        ax.set_ylabel("attenuation at 1 Hz (dB)")
        ax.set_ylim(-30, 160)
        ax.grid(True, which="major", alpha=0.3)
        _legend_below(ax, 3)  # inside, it hid the seed's lines and the hypotheses
    return _finish(figure)


_DIGITAL_STYLES = {"continuous": ("k", "-"), "tustin": ("tab:blue", "-"),
                   "tustin_plain": ("tab:green", "--"), "tustin_nutation": ("tab:purple", "-."),
                   "zoh": ("tab:red", ":"), "matched": ("tab:orange", ":")}


def variant_label(rep: Reproduction, name: str, loops: tuple[str, ...]) -> str:
    if name == "continuous":
        return "continuous"
    status = [rep.digital_floor.stability[name][key] for key in loops]
    label = rep.digital_labels[name]
    if any(s.unstable for s in status):
        return f"{label} ({NOT_EVIDENCE})"
    return label


def _digital_curve(rep: Reproduction, name: str, values: np.ndarray,
                   loops: tuple[str, ...]) -> _Curve:
    """A DSP variant's curve; one whose loop is unstable is drawn faint and thin, so that
    it does not read as data (its legend says why)."""
    color, style = _DIGITAL_STYLES.get(name, (None, "-"))
    line = {"color": color, "linestyle": style}
    if name != "continuous" and any(rep.digital_floor.stability[name][key].unstable
                                    for key in loops):
        line.update(lw=0.8, alpha=0.45)
    return _Curve(variant_label(rep, name, loops), rep.digital_floor.frequency_hz, values,
                  line)


def digital_floor(rep: Reproduction) -> Figure:
    """Decoupling floor of the DSP against the continuous loop, per implementation:
    Tustin without prewarp, at the crossover and at the nutation; ZOH; matched."""
    fs = rep.params.electronics.sample_rate_hz
    figure, (left, right) = _figure(f"Seed Figs. 4, 6 in the {fs / 1e3:g} kHz DSP — "
                                    "decoupling floor per implementation", 2, height=7.2)
    floor = rep.digital_floor
    seed_positions = tuple(SEED_POSITION_ATTENUATION_DB.values()) + (SEED_ATTENUATION_10HZ_DB,)
    _draw_db(left, [_digital_curve(rep, name, values, ("stiffness", "inner"))
                    for name, values in floor.position_attenuation_db.items()],
             seed_positions, exact_side="above")
    for label, value in SEED_POSITION_ATTENUATION_DB.items():
        left.plot(1.0, value, "kv" if label == "simulated" else "r^", ls="none",
                  label=f"seed {label} (1 Hz)")
    left.plot(10.0, SEED_ATTENUATION_10HZ_DB, "ks", label="seed measured, 10 Hz")
    left.set_title("inner loop: position-coupling attenuation by D(s)", fontsize=10)
    left.set_ylabel("attenuation (dB)")
    _draw_db(right, [_digital_curve(rep, name, values, ("full",))
                     for name, values in floor.rate_db.items()],
             (_ABSTRACT[1], _CONCLUSION[1]))
    right.plot(1.0, _ABSTRACT[1], "kv", ls="none", label="seed abstract (1 Hz)")
    right.plot(1.0, _CONCLUSION[1], "r^", ls="none", label="seed conclusion (1 Hz)")
    right.set_title("full loop, paper formulation, seed O(s): rate coupling", fontsize=10)
    right.set_ylabel("coupling (dB)")
    for ax, loops in ((left, "the stiffness and inner loops"), (right, "the full loop")):
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="major", alpha=0.3)
        # one column: the labels of unstable variants are long ("… — not evidence")
        _legend_below(ax, 1, title=f"stability: {loops} in each DSP")
    return _finish(figure)


def max_excitation(rep: Reproduction) -> Figure:
    """Largest excitation without DAC saturation vs frequency, its two paths, contact,
    against the seed's 10 mV."""
    limit = rep.excitation
    title = "Seed §3.2 — largest excitation without DAC saturation (inner loop, DSP)"
    figure, (ax,) = _figure(title if limit.stability.stable else
                            f"{title}: {NOT_EVIDENCE}")
    f = limit.frequency_hz
    dac = rep.params.electronics.dac_limit_v
    ax.loglog(f, 1e3 * limit.dac_limited_v, label=f"mesg (DAC ±{dac:g} V)")
    with np.errstate(divide="ignore"):
        ax.loglog(f, 1e3 * dac / limit.stiffness_path_v, "--", lw=0.9,
                  label="stiffness path k Kc pos alone")
        ax.loglog(f, 1e3 * dac / limit.controller_path_v, ":", lw=0.9,
                  label="controller path Gc D e alone")
    if limit.contact_limited_v is not None:
        ax.loglog(f, 1e3 * limit.contact_limited_v, "-.", label="rotor rim touches")
    seed = SEED["max_excitation_mv"].value
    ax.axhline(seed, color="r", lw=1.2, ls="--", label=f"seed: keep below {seed:g} mV")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("amplitude (mV peak)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(figure)


def robust_design(rep: Reproduction) -> Figure:
    """The seed's D beside the damped D: the return difference |1 + L| of each whirl mode
    at the torquer command of the DSP loop, and where it is smallest."""
    comparison = rep.design_comparison
    figure, (ax,) = _figure("Seed Eq. 7 D(s) vs mesg's damped D — return difference at the "
                            "torquer command (DSP)")
    f = comparison.frequency_hz
    styles = {"seed": "tab:red", "damped": "tab:green"}
    for (inner, whirl), values in comparison.return_difference.items():
        label = "seed's D (Eq. 7)" if inner == "seed" else "damped D (mesg's default)"
        status = comparison.stability[inner]
        worst = int(np.argmin(values))
        ax.semilogx(f, db(values), color=styles[inner], ls="-" if whirl == "forward" else "--",
                    label=flagged_label(f"{label}, {whirl} whirl", status))
        if whirl == "forward":
            ax.plot(f[worst], db(values[worst]), "o", color=styles[inner], ms=5)
            # the minima listed in the empty low-frequency corner, not beside the curves
            ax.text(0.02, 0.05 + 0.07 * (inner == "seed"), flagged_label(
                    f"● {'seed' if inner == 'seed' else 'damped'} D: min |1 + L| = "
                    f"{values[worst]:.2g} ({db(values[worst]):.0f} dB) at {f[worst]:.0f} Hz",
                    status), transform=ax.transAxes, fontsize=8, color=styles[inner])
    if not comparison.return_difference:
        ax.text(0.5, 0.5, "anisotropic set: no whirl modes", transform=ax.transAxes,
                ha="center")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|1 + L| (dB)")
    ax.grid(True, which="major", alpha=0.3)
    if comparison.return_difference:  # else there is nothing to name (and matplotlib warns)
        ax.legend(fontsize=8, loc="upper right")  # off the minima's corner, lower left
    return _finish(figure)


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
