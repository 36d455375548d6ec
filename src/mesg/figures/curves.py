"""The figure model of each reproduction figure, from a
:class:`~mesg.reproduction.Reproduction`: one function per figure name, in report order
(:data:`mesg.figures.FIGURES`), each returning a :class:`~mesg.figures.model.FigureModel` that both
renderers draw (:mod:`mesg.plots`, :mod:`mesg.report.interactive`).

Every curve is labelled with the stability of the loop it came from
(:func:`~mesg.figures.model.flagged_label`; an unstable loop's curve is faint), every
dB panel follows the floor rule (:func:`~mesg.figures.model.db_panel`), and the seed's
figures are markers where the seed states them. The pole map and the studies (mismatch,
DSP, excitation, design comparison) are in :mod:`mesg.figures.studies`.

The seed's figures (its measured and simulated couplings, attenuations, scale factor,
excitation limit, and the mismatch hypotheses that aim at them) are drawn only when the
parameter set is the seed's Table 1 (:func:`shows_seed`, comparing the rotor's and
electronics' values, not the file's name). They were measured or simulated on the
seed's gyro: beside another gyro's curves they would invite a comparison that means
nothing, and would widen the axes to values that gyro never reaches. The claims table
keeps its seed column for every set (a comparison asked for, and labelled as such); a
figure is read by eye, so it shows only what belongs to the gyro it draws.
"""

from __future__ import annotations

import math

import numpy as np

from mesg.figures.model import (
    PALETTE,
    Axis,
    FigureModel,
    Markers,
    Panel,
    Reference,
    Span,
    Style,
    curve,
    db_panel,
    log_panel,
)
from mesg.loop import LoopOptions
from mesg.reproduction import (
    STIFFNESS_CASES,
    Reproduction,
    seed_loop,
    stiffness_case,
    suspension_stiffness,
)
from mesg.response import db, rate_coupling_db
from mesg.seed import SEED, is_table1

FREQUENCY = Axis("frequency (Hz)", "log")
ABSTRACT_DB = (SEED["coupling_kc_only_abstract_db"].value,
               SEED["coupling_full_abstract_db"].value)
CONCLUSION_DB = (SEED["coupling_kc_only_conclusion_db"].value,
                 SEED["coupling_full_conclusion_db"].value)
BLACK, RED = "#000000", "#d62728"


def shows_seed(rep: Reproduction) -> bool:
    """The seed's figures belong on ``rep``'s figures: its parameter set is the seed's
    Table 1 (:func:`mesg.seed.is_table1`: the rotor and electronics values; the controller
    specification and the DSP may differ, since the seed's numbers are still of the
    same gyro)."""
    return is_table1(rep.params)


def seed_markers(label: str, x: tuple[float, ...], y: tuple[float, ...], symbol: str,
                 color: str, notes: tuple[str, ...] = ()) -> Markers:
    """The seed's figures at the frequencies where the seed states them."""
    return Markers(label, x, y, symbol, color, "seed", notes or (label,) * len(x))


# --- Fig. 4 ---------------------------------------------------------------------------------


def fig4_loops(model: str) -> list[tuple[str, LoopOptions]]:
    """The loops of seed Fig. 4 in one formulation, with their legend names, in drawing
    order: no compensation, Kc on (the seed's curve), D, D with the seed's O, and on the
    rigid body its own O."""
    plain = stiffness_case(0.0, model)
    loops = [(f"plain: no compensation (k = {plain.k:g})", plain),
             ("no decoupling, Kc on (the seed's curve)", seed_loop("stiffness", model)),
             ("inner D(s)", seed_loop("inner", model)),
             ("inner + seed O(s) (Eq. 9)", seed_loop("full", model))]
    if model == "rigid-body":
        loops.append(("inner + rigid-body O(s)", seed_loop("full", model, outer="rigid-body")))
    return loops


# the plain loop thick and light: it runs under the Kc-on curve
_FIG4_STYLES = (Style(PALETTE[0], "dot", 3.2, 0.5), Style(PALETTE[1]),
                Style(PALETTE[2], "dash"), Style(PALETTE[3], "dashdot"),
                Style(PALETTE[4], "dot"))


def fig4_rate_coupling(rep: Reproduction) -> FigureModel:
    """Seed Fig. 4: cross-axis rate coupling without decoupling, inner, inner + outer, in
    both formulations, and for Table 1 the seed's abstract and conclusion figures at 1 Hz."""
    marks = ()
    if shows_seed(rep):
        marks = (seed_markers("seed abstract (1 Hz)", (1.0, 1.0), ABSTRACT_DB, "triangle-down",
                              BLACK, ("seed abstract, Kc only", "seed abstract, full")),
                 seed_markers("seed conclusion (1 Hz)", (1.0, 1.0), CONCLUSION_DB,
                              "triangle-up", RED,
                              ("seed conclusion, Kc only", "seed conclusion, full")))
    panels = []
    for column, model in enumerate(("paper", "rigid-body")):
        curves = []
        for style, (label, options) in zip(_FIG4_STYLES, fig4_loops(model), strict=False):
            frf = rep.response(options)
            curves.append(curve(label, frf.frequency_hz, rate_coupling_db(frf), style,
                                rep.loop_status(options)))
        panels.append(db_panel(f"{model} formulation", curves, FREQUENCY, "coupling (dB)",
                               markers=marks, cell=(0, column)))
    return FigureModel("fig4_rate_coupling", "Seed Fig. 4 — cross-axis rate coupling "
                       "|rate_x→rate_out_x| / |rate_x→rate_out_y|", tuple(panels), (1, 2))


# --- Figs. 6, 8 -----------------------------------------------------------------------------


def fig6_position_coupling(rep: Reproduction) -> FigureModel:
    """Seed Fig. 6: position coupling excite_x → pos_y without (I1) and with (I2) D."""
    curves = []
    for label, configuration, style in (("I1: without D(s)", "stiffness", Style(PALETTE[0])),
                                        ("I2: with D(s) (Eq. 12)", "inner",
                                         Style(PALETTE[1], "dash"))):
        options = seed_loop(configuration)
        frf = rep.response(options)
        curves.append(curve(label, frf.frequency_hz, db(frf.path("excite_x", "pos_y")), style,
                            rep.loop_status(options)))
    panel = db_panel("", curves, FREQUENCY, "|pos_y / excite_x| (dB, V/V)")
    return FigureModel("fig6_position_coupling", "Seed Fig. 6 — position coupling "
                       "excite_x → pos_y", (panel,))


def fig8_outer_coupling(rep: Reproduction) -> FigureModel:
    """Seed Fig. 8: excitation to the drive (O1) and to the rate output (O2), and the
    cross paths the seed's O removes."""
    paths = (("O1: excite_x → drive_y (no O)", "inner", "drive_y", "model",
              Style(PALETTE[0], width=2.6, opacity=0.6)),
             ("O2: excite_x → rate_out_y (seed O), on O1", "full", "rate_out_y", "model",
              Style(PALETTE[1], "dash")),
             ("excite_x → drive_x (no O)", "inner", "drive_x", "model", Style(PALETTE[2], "dot")),
             ("excite_x → rate_out_x (seed O): removed", "full", "rate_out_x", "removed",
              Style(PALETTE[3], "dashdot")))
    curves = []
    for label, configuration, output, role, style in paths:
        options = seed_loop(configuration)
        frf = rep.response(options)
        curves.append(curve(label, frf.frequency_hz, db(frf.path("excite_x", output)), style,
                            rep.loop_status(options), role=role))
    panel = db_panel("", curves, FREQUENCY, "|output / excite_x| (dB, V/V)")
    return FigureModel("fig8_outer_coupling", "Seed Fig. 8 — outer decoupler on the "
                       "excitation path", (panel,))


# --- Figs. 10, 11 ---------------------------------------------------------------------------

_CASE_NAMES = {0.0: "no compensation", 1.0: "proper", 2.0: "over-compensated"}


def _case_name(k: float) -> str:
    return _CASE_NAMES.get(k, "under-compensated" if k < 1 else "over-compensated")


def fig10_closed_loop(rep: Reproduction) -> FigureModel:
    """Seed Fig. 10: closed loop excite_x → pos_x for under/proper/over compensation."""
    curves = []
    for color, case in zip(PALETTE, STIFFNESS_CASES, strict=False):
        frf = rep.response(case.options)
        curves.append(curve(f"{case.name}: k = {case.k:g} ({_case_name(case.k)})",
                            frf.frequency_hz, db(frf.path("excite_x", "pos_x")), Style(color),
                            rep.loop_status(case.options)))
    panel = db_panel("", curves, FREQUENCY, "|pos_x / excite_x| (dB, V/V)",
                     references=(Reference("y", 0.0, "0 dB", Style(BLACK, width=0.6),
                                           legend=False),),
                     spans=(Span(10.0, 100.0, "10–100 Hz"),))
    return FigureModel("fig10_closed_loop", "Seed Fig. 10 — closed loop excite_x → pos_x at "
                       "k = 0, 1, 2 (no decoupler)", (panel,))


def fig11_stiffness(rep: Reproduction) -> FigureModel:
    """Seed Fig. 11: suspension stiffness with and without compensation, and the stiffness
    increase at the design's reference frequency."""
    f = rep.response(STIFFNESS_CASES[0].options).frequency_hz
    curves = [curve(f"{case.name}: k = {case.k:g}", f,
                    suspension_stiffness(rep.design, rep.params, case.k, f), Style(color),
                    rep.loop_status(case.options))
              for color, case in zip(PALETTE, STIFFNESS_CASES, strict=False)]
    ref = rep.design.reference_hz
    marker = Reference("x", ref, f"+{rep.design.stiffness_increase_pct:.1f} % at {ref:.3g} Hz",
                       Style(BLACK, "dot", 0.8))
    panel = log_panel("", curves, FREQUENCY, "stiffness (N m/rad)", references=(marker,))
    return FigureModel("fig11_stiffness", "Seed Fig. 11 — suspension stiffness "
                       "|Ks Ka Kv Gc − (1 − k) Kn|", (panel,))


# --- the scale factor -----------------------------------------------------------------------

_SCALE_STYLES = {"paper": Style(PALETTE[0], width=1.4),
                 "rigid-body": Style(PALETTE[1], width=3.0, opacity=0.55)}


def scale_factor(rep: Reproduction) -> FigureModel:
    """Scale factor |rate_x → drive_y| in both formulations (the paper form's λ/s), and
    each one's deviation from H/Kv_y (the y torquer rebalances a rate about x), where
    the formulations (and, for Table 1, the seed's figure) part."""
    to_dps = math.pi / 180 * 1e3
    kv = rep.params.electronics.Kv
    ideal = rep.params.rotor.H / kv[1] * to_dps
    name = "H/Kv" if kv[0] == kv[1] else "H/Kv_y"
    seed = SEED["scale_factor_mv_per_dps"].value if shows_seed(rep) else None
    seed_pct = 0.0 if seed is None else 100 * (seed / ideal - 1)
    absolute, deviation = [], []
    rigid_flat = 0.0
    for model in ("paper", "rigid-body"):  # the rigid body drawn last: on top
        options = seed_loop("stiffness", model)
        frf = rep.response(options)
        values = np.abs(frf.path("rate_x", "drive_y")) * to_dps
        relative = 100 * (values / ideal - 1)
        for out, y in ((absolute, values), (deviation, relative)):
            out.append(curve(f"{model} formulation", frf.frequency_hz, y, _SCALE_STYLES[model],
                             rep.loop_status(options)))
        if model == "rigid-body":  # its flat part, below the loop's dynamics
            rigid_flat = float(np.max(np.abs(relative[frf.frequency_hz <= 10.0]), initial=0.0))
    limit = max(5.0, 5.0 * math.ceil(1.3 * max(abs(seed_pct), rigid_flat) / 5.0))

    def references(reference: float, seed_value: float | None) -> tuple[Reference, ...]:
        ideal_line = Reference("y", reference, f"{name} = {ideal:.2f}", Style(BLACK, "dot", 0.9))
        if seed is None:
            return (ideal_line,)
        return (ideal_line, Reference("y", seed_value, f"seed {seed:g} ({seed_pct:+.2f} %)",
                                      Style(RED, "dash", 0.9), role="seed"))

    panels = (log_panel("scale factor", absolute, FREQUENCY, "scale factor (mV/(°/s))",
                        references=references(ideal, seed), cell=(0, 0)),
              Panel(f"deviation from {name} (±{limit:g} %)", FREQUENCY,
                    Axis("deviation (%)", limits=(-limit, limit)), tuple(deviation),
                    references=references(0.0, seed_pct), cell=(0, 1)))
    return FigureModel("scale_factor", "Scale factor (seed §2.1): |rate_x → drive_y| with "
                       "stiffness compensation, no decoupler", panels, (1, 2))
