"""The figure models of the pole map and of the studies beyond the seed's figures: the
mismatch study, the DSP's decoupling floor, the largest excitation and the design
comparison (the coupling figures are in :mod:`mesg.figures.curves`).

The pole map has a panel for every loop with a stability report
(:attr:`~mesg.reproduction.Reproduction.stability`: the four configurations in both
formulations and the full loop of the rigid body with its own O, which is marginal),
one row per formulation; each panel's title carries its loop's verdict, flagged as
the curves' labels are.

As in :mod:`mesg.figures.curves`, the seed's figures (the attenuations it simulated and
measured, its rate couplings, its excitation limit) and the mismatch hypotheses that aim
at them are drawn only for the seed's Table 1 (:func:`~mesg.figures.curves.shows_seed`):
they are numbers of the seed's gyro, not of another one.
"""

from __future__ import annotations

import math

import numpy as np

from mesg.claims import NOT_EVIDENCE
from mesg.figures.curves import (
    ABSTRACT_DB,
    BLACK,
    CONCLUSION_DB,
    FREQUENCY,
    RED,
    seed_markers,
    shows_seed,
)
from mesg.figures.model import (
    PALETTE,
    Axis,
    FigureModel,
    Key,
    Markers,
    Note,
    Panel,
    PointLabel,
    Reference,
    Style,
    curve,
    db_panel,
    flagged_label,
    log_panel,
    worst,
)
from mesg.loop import LoopOptions
from mesg.mismatch import SEED_ATTENUATION_10HZ_DB
from mesg.reproduction import SEED_POSITION_ATTENUATION_DB, Reproduction
from mesg.response import db
from mesg.seed import SEED

# --- the pole map ---------------------------------------------------------------------------

POLE_KINDS = (("loop mode", "x-thin", BLACK), ("hidden", "circle-open", PALETTE[0]),
              ("rotor mode kept by a cancellation", "diamond-open", PALETTE[1]),
              ("exogenous (case angle)", "square-open", PALETTE[2]))
POLE_ROWS = ("rigid-body", "paper")  # the formulations' rows, top first
LINTHRESH = 10.0  # rad/s: the Re axis is linear within ±LINTHRESH, logarithmic beyond


def pole_kind(pole) -> str:
    """The pole map's name for a closed-loop pole's kind."""
    if pole.exogenous:
        return "exogenous (case angle)"
    if pole.hidden:
        return "hidden"
    return "rotor mode kept by a cancellation" if pole.note else "loop mode"


def _symlog(values, linthresh: float = LINTHRESH) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    return np.sign(values) * np.log10(1.0 + np.abs(values) / linthresh)


def _symlog_inverse(values, linthresh: float = LINTHRESH) -> np.ndarray:
    values = np.asarray(values, dtype=float)
    return np.sign(values) * linthresh * (10.0 ** np.abs(values) - 1.0)


def overlap_groups(values: np.ndarray, y_span_hz: float,
                   linthresh: float = LINTHRESH) -> list[list[int]]:
    """The poles (indices into ``values``) that each marker of the pole map covers: within
    0.03 of Re p on the symlog axis (linear within ``linthresh`` rad/s, decades beyond) and
    within 1.5 % of ``y_span_hz`` in Im p / 2π; every pole in one group, first poles in
    order."""
    values = np.asarray(values, dtype=complex)
    x = _symlog(values.real, linthresh)
    y = values.imag / (2 * np.pi)
    taken = np.zeros(values.size, dtype=bool)
    groups = []
    for i in range(values.size):
        if not taken[i]:
            same = ~taken & (np.abs(x - x[i]) <= 0.03) & (np.abs(y - y[i]) <= 0.015 * y_span_hz)
            taken |= same
            groups.append(np.flatnonzero(same).tolist())
    return groups


def overlapping(values: np.ndarray, y_span_hz: float, linthresh: float = LINTHRESH
                ) -> list[tuple[complex, int]]:
    """Each group of two or more poles under one marker (:func:`overlap_groups`) as its
    first pole and its size (the x and y axes of a decoupled loop give every pole twice)."""
    values = np.asarray(values, dtype=complex)
    return [(complex(values[group[0]]), len(group))
            for group in overlap_groups(values, y_span_hz, linthresh) if len(group) > 1]


def symlog_ticks(values: np.ndarray, linthresh: float = LINTHRESH) -> tuple[float, ...]:
    """Ticks at 0 and every second decade of |Re p| beyond ``linthresh``, down from the
    largest decade the poles reach (small panels: a tick a decade would crowd them)."""
    values = np.asarray(values, dtype=float)
    top = max(float(np.max(np.abs(values))) if values.size else 0.0, 10 * linthresh)
    decades = range(int(math.floor(math.log10(top))), int(math.log10(linthresh)), -2)
    ticks = [0.0]
    if np.any(values < 0):
        ticks = [-(10.0 ** k) for k in decades] + ticks
    if np.any(values > 0):
        ticks += [10.0 ** k for k in reversed(decades)]
    return tuple(ticks)


def loop_name(options: LoopOptions) -> str:
    """A pole-map panel's loop, e.g. ``full, rigid-body, rigid-body O(s)`` (the seed's O
    is the default and not named)."""
    name = f"{options.configuration.value}, {options.formulation.value}"
    if options.configuration.has_outer and options.outer.value != "paper":
        name += f", {options.outer.value} O(s)"
    return name


def _pole_note(pole, count: int) -> str:
    p = pole.value
    lines = [f"p = {p.real:.5g} {'+' if p.imag >= 0 else '−'} {abs(p.imag):.5g}j rad/s",
             f"{pole.frequency_hz:.4g} Hz, ζ = {pole.damping:.3g}, block: {pole.block}"]
    lines += [pole.note] if pole.note else []
    lines += [f"{count} poles under this marker"] if count > 1 else []
    return "\n".join(lines)


def _pole_panel(rep: Reproduction, options: LoopOptions, cell: tuple[int, int],
                x: Axis) -> Panel:
    report = rep.stability_report(options)
    status = rep.loop_status(options)
    values = np.array([p.value for p in report.poles], dtype=complex)
    top = max(float(np.max(np.abs(values.imag), initial=0.0)) / (2 * np.pi), 100.0)
    groups = overlap_groups(values, 2.5 * top)
    counts = np.ones(values.size, dtype=int)
    for group in groups:
        counts[group] = len(group)
    markers = []
    for kind, symbol, color in POLE_KINDS:
        chosen = [i for i, p in enumerate(report.poles) if pole_kind(p) == kind]
        if chosen:
            markers.append(Markers(kind, values.real[chosen], values.imag[chosen] / (2 * np.pi),
                                   symbol, color, "pole",
                                   tuple(_pole_note(report.poles[i], counts[i]) for i in chosen),
                                   status=status))
    labels = tuple(PointLabel(values[g[0]].real, values[g[0]].imag / (2 * np.pi), f"×{len(g)}")
                   for g in groups if len(g) > 1)
    verdict = NOT_EVIDENCE if status.unstable else report.verdict
    return Panel(f"{loop_name(options)}\n{verdict}", x,
                 Axis("Im / 2π (Hz)", limits=(-1.25 * top, 1.25 * top)), markers=tuple(markers),
                 point_labels=labels, status=status, cell=cell)


def pole_map(rep: Reproduction) -> FigureModel:
    """Closed-loop poles of every loop with a stability report, one row per formulation,
    hidden and cancelled modes marked, the number of poles where one marker covers
    several (:func:`overlap_groups`); one Re axis for all panels."""
    loops = list(rep.stability)
    rows = [f for f in POLE_ROWS if any(o.formulation.value == f for o in loops)]
    rows += sorted({o.formulation.value for o in loops} - set(rows))
    cells = {}
    for options in loops:
        row = rows.index(options.formulation.value)
        cells[options] = (row, sum(r == row for r, _ in cells.values()))
    reals = np.array([p.value.real for o in loops for p in rep.stability_report(o).poles])
    low, high = (_symlog(min(float(reals.min()), 0.0)), _symlog(max(float(reals.max()), 0.0))
                 ) if reals.size else (0.0, 1.0)
    margin = 0.05 * max(high - low, 0.1)
    left, right = (float(v) for v in _symlog_inverse([low - margin, high + margin]))
    x = Axis("Re (rad/s)", "symlog", (left, right),
             tuple(t for t in symlog_ticks(reals) if left <= t <= right), LINTHRESH)
    panels = tuple(_pole_panel(rep, options, cells[options], x)
                   for options in sorted(loops, key=cells.get))  # row by row
    columns = 1 + max(column for _, column in cells.values())
    return FigureModel("pole_map", "Closed-loop poles of the whole interconnection (proper "
                       "compensation; plain: none)", panels, (len(rows), columns),
                       shared_legend=True, legend_title="×n: n poles under one marker")


# --- the mismatch study ---------------------------------------------------------------------

MISMATCH_MAX_DB = 160.0  # attenuation beyond this is no error the seed's 14-17 dB approach
_HYPOTHESIS_KEYS = (Key("hypothesis, stable loops", BLACK, symbol="circle"),
                    Key(f"hypothesis, {NOT_EVIDENCE}", BLACK, symbol="x"))
_UNSTABLE_KEY = Key("unstable loop", BLACK, style=Style(BLACK, "dot", 0.9))


def mismatch(rep: Reproduction) -> FigureModel:
    """Position-coupling attenuation at 1 Hz vs error of each nominal parameter, under-
    and over-estimates; stable loops solid, every loop dotted; for Table 1 the seed's
    attenuations and the hypotheses (the errors that give them) marked."""
    seed = shows_seed(rep)
    panels = []
    for column, (sign, side) in enumerate(((-1.0, "under"), (1.0, "over"))):
        curves, markers = [], []
        for color, result in zip(PALETTE, rep.mismatch, strict=False):
            keep = np.sign(result.relative_error) == sign
            x = 100 * np.abs(result.relative_error[keep])
            y = result.attenuation_db[keep]
            curves += [curve(result.parameter, x, np.where(result.stable[keep], y, np.nan),
                             Style(color)),
                       curve(f"{result.parameter} (unstable loop)", x, y,
                             Style(color, "dot", 0.9), role="unstable", legend=False,
                             group=result.parameter)]
            for h in result.hypotheses if seed else ():  # aimed at the seed's figures
                if np.sign(h.relative_error) == sign:
                    status = worst(h.stability)
                    markers.append(Markers(
                        flagged_label(f"{h.parameter} {100 * h.relative_error:+.3g} % for the "
                                      f"seed's {h.target}", status),
                        (100 * abs(h.relative_error),), (h.attenuation_1hz_db,),
                        "circle" if h.stable else "x", color, "hypothesis", legend=False,
                        status=status))
        seeds = tuple(Reference("y", value, f"seed {label} {value} dB",
                                Style(BLACK, "dash" if label == "simulated" else "dot", 0.8),
                                role="seed")
                      for label, value in SEED_POSITION_ATTENUATION_DB.items() if seed)
        panels.append(db_panel(f"nominal {side}-estimated", curves,
                               Axis(f"nominal {side}-estimate (%)", "log"),
                               "attenuation at 1 Hz (dB)", floor_side="above",
                               markers=markers, references=seeds, max_db=MISMATCH_MAX_DB,
                               keys=(*(_HYPOTHESIS_KEYS if seed else ()), _UNSTABLE_KEY),
                               cell=(0, column)))
    return FigureModel("mismatch", "Seed Figs. 6, 12 — position-coupling attenuation at 1 Hz "
                       "vs nominal error (solid: stable loops)", tuple(panels), (1, 2))


# --- the DSP --------------------------------------------------------------------------------

DIGITAL_STYLES = {"continuous": Style(BLACK), "tustin": Style(PALETTE[0]),
                  "tustin_plain": Style(PALETTE[2], "dash"),
                  "tustin_nutation": Style(PALETTE[4], "dashdot"),
                  "zoh": Style(PALETTE[3], "dot"), "matched": Style(PALETTE[1], "dot")}


def variant_label(rep: Reproduction, name: str, loops: tuple[str, ...]) -> str:
    """A DSP variant's legend name, flagged with the worst of its ``loops``."""
    if name == "continuous":
        return "continuous"
    return flagged_label(rep.digital_labels[name],
                         worst(rep.digital_floor.stability[name][key] for key in loops))


def _variant_curves(rep: Reproduction, values: dict[str, np.ndarray],
                    loops: tuple[str, ...]) -> list:
    out = []
    for n, (name, y) in enumerate(values.items()):
        status = None if name == "continuous" else worst(
            rep.digital_floor.stability[name][key] for key in loops)
        label = "continuous" if name == "continuous" else rep.digital_labels[name]
        style = DIGITAL_STYLES.get(name, Style(PALETTE[n % len(PALETTE)]))
        out.append(curve(label, rep.digital_floor.frequency_hz, y, style, status))
    return out


def _seed_floor_markers() -> tuple[tuple[Markers, ...], tuple[Markers, ...]]:
    """The seed's figures on the DSP-floor panels: its position-coupling attenuations
    (simulated and measured at 1 Hz, measured at 10 Hz) and its full-loop rate couplings
    (abstract and conclusion, 1 Hz)."""
    simulated, measured = SEED_POSITION_ATTENUATION_DB.values()
    position = (seed_markers("seed simulated (1 Hz)", (1.0,), (simulated,), "triangle-down",
                             BLACK),
                seed_markers("seed measured (1 Hz)", (1.0,), (measured,), "triangle-up", RED),
                seed_markers("seed measured, 10 Hz", (10.0,), (SEED_ATTENUATION_10HZ_DB,),
                             "square", BLACK))
    rate = (seed_markers("seed abstract (1 Hz)", (1.0,), (ABSTRACT_DB[1],), "triangle-down",
                         BLACK),
            seed_markers("seed conclusion (1 Hz)", (1.0,), (CONCLUSION_DB[1],), "triangle-up",
                         RED))
    return position, rate


def digital_floor(rep: Reproduction) -> FigureModel:
    """Decoupling floor of the DSP against the continuous loop, per implementation:
    Tustin without prewarp, at the crossover and at the nutation; ZOH; matched; for
    Table 1 the seed's attenuations and rate couplings marked."""
    floor = rep.digital_floor
    position, rate = _seed_floor_markers() if shows_seed(rep) else ((), ())
    panels = (db_panel("inner loop: position-coupling attenuation by D(s)",
                       _variant_curves(rep, floor.position_attenuation_db, ("stiffness", "inner")),
                       FREQUENCY, "attenuation (dB)", floor_side="above", markers=position,
                       legend_title="stability: the stiffness and inner loops in each DSP",
                       cell=(0, 0)),
              db_panel("full loop, paper formulation, seed O(s): rate coupling",
                       _variant_curves(rep, floor.rate_db, ("full",)), FREQUENCY,
                       "coupling (dB)", markers=rate,
                       legend_title="stability: the full loop in each DSP", cell=(0, 1)))
    fs = rep.params.electronics.sample_rate_hz
    return FigureModel("digital_floor", f"Seed Figs. 4, 6 in the {fs / 1e3:g} kHz DSP — "
                       "decoupling floor per implementation", panels, (1, 2))


def max_excitation(rep: Reproduction) -> FigureModel:
    """Largest excitation without DAC saturation vs frequency, its two paths, contact,
    and for Table 1 the seed's 10 mV."""
    limit = rep.excitation
    dac = rep.params.electronics.dac_limit_v
    f = limit.frequency_hz
    with np.errstate(divide="ignore"):
        paths = [(f"mesg (DAC ±{dac:g} V)", 1e3 * limit.dac_limited_v, Style(PALETTE[0])),
                 ("stiffness path k Kc pos alone", 1e3 * dac / limit.stiffness_path_v,
                  Style(PALETTE[1], "dash", 0.9)),
                 ("controller path Gc D e alone", 1e3 * dac / limit.controller_path_v,
                  Style(PALETTE[2], "dot", 0.9))]
    if limit.contact_limited_v is not None:
        paths.append(("rotor rim touches", 1e3 * limit.contact_limited_v,
                      Style(PALETTE[3], "dashdot")))
    seed = SEED["max_excitation_mv"].value
    references = (Reference("y", seed, f"seed: keep below {seed:g} mV",
                            Style(RED, "dash", 1.2), role="seed"),) if shows_seed(rep) else ()
    panel = log_panel("", [curve(label, f, y, style, limit.stability)
                           for label, y, style in paths],
                      FREQUENCY, "amplitude (mV peak)", references=references)
    title = "Seed §3.2 — largest excitation without DAC saturation (inner loop, DSP)"
    if not limit.stability.stable:  # the flag on a line of its own: the title is long
        title += "\n" + flagged_label("", limit.stability).strip()
    return FigureModel("max_excitation", title, (panel,))


def robust_design(rep: Reproduction) -> FigureModel:
    """The seed's D beside the damped D: the return difference |1 + L| of each whirl mode
    at the torquer command of the DSP loop, and where it is smallest."""
    comparison = rep.design_comparison
    f = comparison.frequency_hz
    colors = {"seed": RED, "damped": PALETTE[2]}
    curves, markers, notes = [], [], []
    for (inner, whirl), values in comparison.return_difference.items():
        status = comparison.stability[inner]
        named = "seed's D (Eq. 7)" if inner == "seed" else "damped D (mesg's default)"
        color = colors.get(inner, PALETTE[0])
        curves.append(curve(f"{named}, {whirl} whirl", f, db(values),
                            Style(color, "solid" if whirl == "forward" else "dash"), status))
        if whirl == "forward":
            worst_at = int(np.argmin(values))
            text = flagged_label(f"{'seed' if inner == 'seed' else 'damped'} D: min |1 + L| = "
                                 f"{values[worst_at]:.2g} ({db(values[worst_at]):.0f} dB) at "
                                 f"{f[worst_at]:.0f} Hz", status)
            markers.append(Markers(text, (f[worst_at],), (db(values[worst_at]),), "circle",
                                   color, "minimum", legend=False, status=status))
            notes.append(Note(f"● {text}", color))
    panel = db_panel("", curves, FREQUENCY, "|1 + L| (dB)",
                     markers=markers,
                     references=(Reference("y", 0.0, "0 dB", Style(BLACK, width=0.6),
                                           legend=False),),
                     notes=tuple(notes),
                     message=None if curves else "anisotropic set: no whirl modes")
    return FigureModel("robust_design", "Seed Eq. 7 D(s) vs mesg's damped D — return "
                       "difference at the torquer command (DSP)", (panel,))
