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

import numpy as np
from matplotlib.figure import Figure

from mesg.claims import FLOOR_DB, NOT_EVIDENCE, at_floor
from mesg.guard import LoopStability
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

_BOTTOM_DB = -FLOOR_DB - 20.0  # the axis' bottom: room below the floor line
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


def _finish(figure: Figure) -> Figure:
    from matplotlib.ticker import FuncFormatter, NullFormatter

    for ax in figure.axes:
        for axis, limits in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            low, high = sorted(limits)
            # an axis spanning less than a decade keeps its labelled minor ticks
            if axis.get_scale() == "symlog" or (axis.get_scale() == "log" and low > 0
                                                and high / low >= 10.0):
                axis.set_major_formatter(FuncFormatter(_decade))
                axis.set_minor_formatter(NullFormatter())
    figure.tight_layout()
    return figure


def _clip(values: np.ndarray) -> np.ndarray:
    """Couplings beyond the floating-point floor (exact zeros included) drawn on it."""
    return np.maximum(values, -FLOOR_DB)


def _flagged(label: str, status: LoopStability) -> str:
    """``label``, with the verdict appended unless the loop is stable."""
    if status.unstable:
        return f"{label} ({NOT_EVIDENCE})"
    return label if status.stable else f"{label} ({status.verdict})"


def fig4_rate_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 4: cross-axis rate coupling without decoupling, inner, inner + outer."""
    figure, (left, right) = _figure("Seed Fig. 4 — cross-axis rate coupling "
                                    "|rate_x→rate_out_x| / |rate_x→rate_out_y|", 2)
    for ax, model in ((left, "paper"), (right, "rigid-body")):
        plain = stiffness_case(0.0, model)
        curves = [(f"plain: no compensation (k = {plain.k:g})", plain, (0, (1, 3))),
                  ("no decoupling, Kc on (the seed's curve)", seed_loop("stiffness", model),
                   "-"),
                  ("inner D(s)", seed_loop("inner", model), "--"),
                  ("inner + seed O(s) (Eq. 9)", seed_loop("full", model), "-.")]
        if model == "rigid-body":
            curves.append(("inner + rigid-body O(s)",
                           seed_loop("full", model, outer="rigid-body"), ":"))
        for label, options, style in curves:
            frf = rep.response(options)
            ax.semilogx(frf.frequency_hz, _clip(rate_coupling_db(frf)), linestyle=style,
                        label=_flagged(label, rep.loop_status(options)))
        # Abstract and conclusion both at 1 Hz: drawn a little apart so they stay legible.
        ax.plot([0.9, 0.9], _ABSTRACT, "kv", ms=6, label="seed abstract (1 Hz)")
        ax.plot([1.1, 1.1], _CONCLUSION, "r^", ms=6, label="seed conclusion (1 Hz)")
        ax.set_title(f"{model} formulation", fontsize=10)
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("coupling (dB)")
        ax.set_ylim(_BOTTOM_DB, 20)
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=7, loc="center right")
    return _finish(figure)


def fig6_position_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 6: position coupling excite_x → pos_y without (I1) and with (I2) D."""
    figure, (ax,) = _figure("Seed Fig. 6 — position coupling excite_x → pos_y")
    i1, i2 = rep.response(seed_loop("stiffness")), rep.response(seed_loop("inner"))
    exact = at_floor(rep.claim("position_attenuation_1hz_db").value)
    ax.semilogx(i1.frequency_hz, db(i1.path("excite_x", "pos_y")), label="I1: without D(s)")
    ax.semilogx(i2.frequency_hz, _clip(db(i2.path("excite_x", "pos_y"))), "--",
                label="I2: with D(s)" + (" (floating-point floor, Eq. 12)" if exact else ""))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|pos_y / excite_x| (dB, V/V)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(figure)


def fig8_outer_coupling(rep: Reproduction) -> Figure:
    """Seed Fig. 8: excitation to the drive (O1) and to the rate output (O2)."""
    figure, (ax,) = _figure("Seed Fig. 8 — outer decoupler on the excitation path")
    inner, full = rep.response(seed_loop("inner")), rep.response(seed_loop("full"))
    f = inner.frequency_hz
    removed = db(full.path("excite_x", "rate_out_x"))
    ax.semilogx(f, db(inner.path("excite_x", "drive_y")), label="O1: excite_x → drive_y (no O)")
    ax.semilogx(f, db(full.path("excite_x", "rate_out_y")), "--",
                label="O2: excite_x → rate_out_y (seed O)")
    ax.semilogx(f, db(inner.path("excite_x", "drive_x")), ":", label="excite_x → drive_x (no O)")
    ax.semilogx(f, np.maximum(removed, -119.0), "-.",
                label="excite_x → rate_out_x (seed O)"
                + (": removed (below the axis)" if np.all(removed < -119.0) else ""))
    ax.set_ylim(-120, 60)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|output / excite_x| (dB, V/V)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(figure)


def fig10_closed_loop(rep: Reproduction) -> Figure:
    """Seed Fig. 10: closed loop excite_x → pos_x for under/proper/over compensation."""
    figure, (ax,) = _figure("Seed Fig. 10 — closed loop excite_x → pos_x (Kc only)")
    for case in STIFFNESS_CASES:
        frf = rep.response(case.options)
        ax.semilogx(frf.frequency_hz, db(frf.path("excite_x", "pos_x")),
                    label=f"{case.name}: k = {case.k:g}")
    ax.axvspan(10, 100, color="0.9", label="10–100 Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|pos_x / excite_x| (dB, V/V)")
    ax.set_ylim(-40, 6)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(figure)


def fig11_stiffness(rep: Reproduction) -> Figure:
    """Seed Fig. 11: suspension stiffness with and without compensation."""
    figure, (ax,) = _figure("Seed Fig. 11 — suspension stiffness |Ks Ka Kv Gc − (1 − k) Kn|")
    f = rep.response(STIFFNESS_CASES[0].options).frequency_hz
    for case in STIFFNESS_CASES:
        ax.loglog(f, suspension_stiffness(rep.design, rep.params, case.k, f),
                  label=f"{case.name}: k = {case.k:g}")
    ref = rep.design.reference_hz
    ax.axvline(ref, color="k", lw=0.8, ls=":",
               label=f"+{rep.design.stiffness_increase_pct:.1f} % at {ref:.3g} Hz")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("stiffness (N m/rad)")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(figure)


def scale_factor(rep: Reproduction) -> Figure:
    """Scale factor |rate_x → drive_y| in both formulations (the paper form's λ/s)."""
    figure, (ax,) = _figure("Scale factor (seed §2.1): |rate_x → drive_y|, Kc only")
    to_dps = math.pi / 180 * 1e3
    for model, style in (("paper", "-"), ("rigid-body", "--")):
        frf = rep.response(seed_loop("stiffness", model))
        ax.loglog(frf.frequency_hz, np.abs(frf.path("rate_x", "drive_y")) * to_dps, style,
                  label=f"{model} formulation")
    e = rep.params.electronics
    ax.axhline(rep.params.rotor.H / e.Kv[0] * to_dps, color="k", lw=1.2, ls=":",
               label=f"H/Kv = {rep.params.rotor.H / e.Kv[0] * to_dps:.2f}")
    seed = SEED["scale_factor_mv_per_dps"].value
    ax.axhline(seed, color="r", lw=1.2, ls="--", label=f"seed {seed:g}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("scale factor (mV/(°/s))")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8)
    return _finish(figure)


def pole_map(rep: Reproduction) -> Figure:
    """Closed-loop poles of each configuration, hidden and cancelled modes marked."""
    figure = Figure(figsize=(12.0, 6.4))
    figure.suptitle("Closed-loop poles of the whole interconnection (proper compensation; "
                    "plain: none)", fontsize=11)
    axes = figure.subplots(2, 4)
    for row, model in enumerate(("rigid-body", "paper")):
        for col, configuration in enumerate(CONFIGURATIONS):
            ax = axes[row][col]
            report = rep.stability_report(seed_loop(configuration, model))
            poles = report.poles
            kinds = (("loop mode", lambda p: not (p.hidden or p.note or p.exogenous), "x", "k"),
                     ("hidden", lambda p: p.hidden, "o", "tab:blue"),
                     ("rotor mode kept by a cancellation", lambda p: bool(p.note) and not
                      p.hidden, "D", "tab:orange"),
                     ("exogenous (case angle)", lambda p: p.exogenous, "s", "tab:green"))
            for label, keep, marker, color in kinds:
                chosen = [p for p in poles if keep(p)]
                if chosen:
                    ax.plot([p.value.real for p in chosen],
                            [p.value.imag / (2 * np.pi) for p in chosen], marker,
                            color=color, mfc="none", ms=7, ls="none", label=label)
            ax.set_xscale("symlog", linthresh=10.0)
            ax.set_ylim(-1600, 2300)  # room above the poles for the legend
            ax.set_title(f"{configuration}, {model}: {report.verdict}", fontsize=9)
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("Re (rad/s)")
            ax.set_ylabel("Im / 2π (Hz)")
            ax.legend(fontsize=7, loc="upper left")
    return _finish(figure)


def mismatch(rep: Reproduction) -> Figure:
    """Position-coupling attenuation at 1 Hz vs error of each nominal parameter, under-
    and over-estimates; stable loops solid, unstable dotted, hypotheses marked."""
    figure, axes = _figure("Seed Figs. 6, 12 — position-coupling attenuation at 1 Hz vs "
                           "nominal error (solid: stable loops)", 2, height=4.8)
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
        ax.legend(fontsize=6, ncol=2, loc="lower left")
    return _finish(figure)


_DIGITAL_STYLES = {"continuous": ("k", "-"), "tustin": ("tab:blue", "-"),
                   "tustin_plain": ("tab:green", "--"), "tustin_nutation": ("tab:purple", "-."),
                   "zoh": ("tab:red", ":"), "matched": ("tab:orange", ":")}


def _variant_label(rep: Reproduction, name: str, loops: tuple[str, ...]) -> str:
    if name == "continuous":
        return "continuous"
    status = [rep.digital_floor.stability[name][key] for key in loops]
    label = rep.digital_labels[name]
    if any(s.unstable for s in status):
        return f"{label} ({NOT_EVIDENCE})"
    return label


def digital_floor(rep: Reproduction) -> Figure:
    """Decoupling floor of the DSP against the continuous loop, per implementation:
    Tustin without prewarp, at the crossover and at the nutation; ZOH; matched."""
    fs = rep.params.electronics.sample_rate_hz
    figure, (left, right) = _figure(f"Seed Figs. 4, 6 in the {fs / 1e3:g} kHz DSP — "
                                    "decoupling floor per implementation", 2, height=5.0)
    floor = rep.digital_floor
    for name, values in floor.position_attenuation_db.items():
        color, style = _DIGITAL_STYLES.get(name, (None, "-"))
        left.semilogx(floor.frequency_hz, np.minimum(values, FLOOR_DB), color=color,
                      linestyle=style, label=_variant_label(rep, name, ("stiffness", "inner")))
    for label, value in SEED_POSITION_ATTENUATION_DB.items():
        left.plot(0.9 if label == "simulated" else 1.1, value,
                  "kv" if label == "simulated" else "r^", label=f"seed {label} (1 Hz)")
    left.plot(10.0, SEED_ATTENUATION_10HZ_DB, "ks", label="seed measured, 10 Hz")
    left.set_title("inner loop: position-coupling attenuation by D(s)", fontsize=10)
    left.set_ylabel("attenuation (dB)")
    for name, values in floor.rate_db.items():
        color, style = _DIGITAL_STYLES.get(name, (None, "-"))
        right.semilogx(floor.frequency_hz, _clip(values), color=color, linestyle=style,
                       label=_variant_label(rep, name, ("full",)))
    right.plot(0.9, _ABSTRACT[1], "kv", label="seed abstract (1 Hz)")
    right.plot(1.1, _CONCLUSION[1], "r^", label="seed conclusion (1 Hz)")
    right.set_title("full loop, paper formulation, seed O(s): rate coupling", fontsize=10)
    right.set_ylabel("coupling (dB)")
    for ax in (left, right):
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=6)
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
                    label=_flagged(f"{label}, {whirl} whirl", status))
        if whirl == "forward":
            ax.plot(f[worst], db(values[worst]), "o", color=styles[inner], ms=5)
            ax.annotate(f"|1 + L| = {values[worst]:.2g} ({db(values[worst]):.0f} dB) at "
                        f"{f[worst]:.0f} Hz", (f[worst], db(values[worst])),
                        textcoords="offset points", xytext=(8, 2), fontsize=8,
                        color=styles[inner])
    if not comparison.return_difference:
        ax.text(0.5, 0.5, "anisotropic set: no whirl modes", transform=ax.transAxes,
                ha="center")
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|1 + L| (dB)")
    ax.grid(True, which="major", alpha=0.3)
    if comparison.return_difference:  # else there is nothing to name (and matplotlib warns)
        ax.legend(fontsize=8)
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
