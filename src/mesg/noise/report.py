"""What ``mesg noise`` and ``mesg datasheet`` write: figures, JSON, Markdown, CSV.

Figures are built without pyplot, PNG and SVG with fixed metadata (identical bytes for
identical numbers):

* ``rate_psd``: each source's rate-equivalent density through the digital loop, the
  digital and continuous totals and the simulated record's Welch estimate, with the
  loop's nutation mode and O's nutation pole marked above the curves;
* ``allan``: the record's overlapping Allan deviation with its confidence intervals, the
  exact analytic curve and the fitted IEEE 952 model with its N, B, K asymptotes;
* ``tilt_psd``: the rotor's tilt density per source and in the record.

Each legend sits under its axes, where it hides no curve, and each figure is laid out
once (:func:`_freeze_layout`).

``noise.json`` holds every number (strict JSON, NaN as null), ``noise.md`` the summary
(the disturbance tones with the two nutation poles, and the angular vibration apart: a
rate input, the measurand),
``spectra.csv`` the analytic spectra; the datasheet adds ``datasheet.json`` and
``datasheet.md``. Every figure title and table names the loop and its stability, every
interval its coverage. Units are spelled one way everywhere (console, Markdown, JSON,
figure labels and legends): those of :mod:`mesg.noise.datasheet` (IEEE Std 952's).
"""

from __future__ import annotations

import io
import math
import textwrap
from dataclasses import asdict
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from mesg.guard import LoopStability
from mesg.io.strict_json import dumps
from mesg.noise.allan import TERMS, model_adev
from mesg.noise.analysis import NoiseAnalysis
from mesg.noise.datasheet import (
    DENSITY_UNIT,
    IEEE952_UNITS,
    RATE_UNIT,
    Datasheet,
    Row,
)
from mesg.noise.disturbances import (
    LOOP_NUTATION,
    OUTER_NUTATION,
    RESONANCE_GAIN,
    RINGING_SHARE,
    DisturbanceReport,
)
from mesg.noise.merit import NOTCH_MAX_WIDTH
from mesg.noise.propagate import SENSING

#: The rate channel the figures and tables show: the rate about x (read on rate_out_y).
X = SENSING["x"]
_X_AXIS = "rate about x (rate_out_y)"

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
            "tab:pink", "tab:olive", "tab:cyan")


def _title(text: str) -> str:
    """A figure title wrapped to the figure's width (the loop's name is long)."""
    return textwrap.fill(text, 100, break_on_hyphens=False)


def _figure(width_in: float, height_in: float) -> tuple[Figure, object]:
    """A figure with one axes, laid out so that a legend below it fits
    (:func:`_legend_below`)."""
    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    return figure, figure.subplots()


def _legend_below(figure: Figure, ax, columns: int) -> None:
    """The axes' legend under the axes and their label, outside the data area, where it
    hides no curve (the constrained layout makes room for it)."""
    handles, labels = ax.get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncol=columns, fontsize=7,
                  frameon=False)


def _freeze_layout(figure: Figure) -> Figure:
    """Lay the figure out once and keep it: the constrained layout starts from the
    previous positions, so a PNG drawn before the SVG would move the SVG's by rounding
    (and change its bytes)."""
    figure.draw_without_rendering()
    figure.set_layout_engine("none")
    return figure


def _flag(status: LoopStability) -> str:
    return "" if status.stable else f" — {status.describe().upper()}"


def rate_psd_figure(analysis: NoiseAnalysis, label: str) -> Figure:
    """Rate-equivalent densities of the rate about x (the y axis is in noise.json and
    spectra.csv)."""
    d, c = analysis.digital, analysis.continuous
    figure, ax = _figure(7.6, 6.2)
    per_source = d.rate_asd_dph()
    floor = np.max(d.rate_asd_dph(d.total)[:, X]) * 1e-4
    for k, name in enumerate(d.sources):
        curve = per_source[k, :, X]
        if np.max(curve) > floor:
            ax.loglog(d.frequency_hz, curve, lw=1.0, color=_COLOURS[k % len(_COLOURS)],
                      label=name)
    if analysis.run_rate_psd is not None:
        ax.loglog(analysis.run.frequency_hz, np.sqrt(analysis.run_rate_psd[:, X]),
                  color="0.6", lw=0.5, alpha=0.8,
                  label=f"simulated record (Welch, {analysis.run.segments} segments)")
    ax.loglog(d.frequency_hz, d.rate_asd_dph(d.total)[:, X], color="black", lw=1.8,
              label="total, digital loop (exact)")
    ax.loglog(c.frequency_hz, c.rate_asd_dph(c.total)[:, X], color="black", lw=1.0, ls="--",
              label="total, continuous loop")
    # a decade of room above the highest curve for the two nutation poles' marks (one
    # above the other: they are often a few per cent apart), where they hide no curve
    top = max(np.max(line.get_ydata()) for line in ax.get_lines())
    ax.set_ylim(floor, 10 * top)
    r = analysis.disturbances
    for pole, face, height in ((r.nutation, "none", 0.96), (r.outer_nutation, "0.2", 0.9)):
        if pole is not None:
            ax.plot([pole.frequency_hz], [height], "v", ms=6, color="0.2", mfc=face,
                    transform=ax.get_xaxis_transform(), ls="none",
                    label=f"{pole.name}: {_pole_text(pole)}")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"rate noise, one-sided ({DENSITY_UNIT})")
    ax.grid(True, which="major", alpha=0.3)
    _legend_below(figure, ax, 2)
    ax.set_title(_title(f"rate-output noise, {_X_AXIS}: {label}{_flag(d.stability)}"),
                 fontsize=9)
    return _freeze_layout(figure)


def allan_figure(analysis: NoiseAnalysis, label: str) -> Figure:
    """Allan deviation of the record (rate about x) with intervals, analytic and fitted."""
    figure, ax = _figure(7.0, 5.6)
    tau = analysis.tau_s
    ax.loglog(tau, analysis.analytic_adev[:, X], color="black", lw=1.6,
              label="exact, from the digital loop's PSD")
    if analysis.run is not None:
        adev = analysis.run_adev[X]
        ax.errorbar(adev.tau_s, adev.adev, yerr=[adev.adev - adev.lower,
                                                  adev.upper - adev.adev],
                    fmt="o", ms=3, color="tab:blue", capsize=2,
                    label=f"simulated record ({coverage_text(adev.confidence)} "
                    "intervals)")
        fit = analysis.run_fit[X]
        fine = np.geomspace(analysis.fit_from_tau_s, tau[-1], 200)
        ax.loglog(fine, model_adev(dict(zip(fit.terms, fit.fitted, strict=True)), fine),
                  color="tab:red", ls="--", lw=1.0,
                  label=f"IEEE 952 fit (tau >= {analysis.fit_from_tau_s:.2g} s)")
        for term, style in (("N", ":"), ("B", "-."), ("K", ":")):
            value, _, _, determined = fit.value(term)
            if determined:
                scale, unit, name = IEEE952_UNITS[term]
                ax.loglog(fine, model_adev({term: value}, fine), color="0.5", ls=style,
                          lw=0.8, label=f"{name} ({term}) {value * scale:.3g} {unit}")
    ax.set_xlabel("averaging time τ (s)")
    ax.set_ylabel(f"Allan deviation ({RATE_UNIT})")
    ax.grid(True, which="major", alpha=0.3)
    _legend_below(figure, ax, 2)
    ax.set_title(_title(f"Allan deviation, {_X_AXIS}: {label}"
                        f"{_flag(analysis.digital.stability)}"), fontsize=9)
    return _freeze_layout(figure)


def tilt_figure(analysis: NoiseAnalysis, label: str) -> Figure:
    """The rotor's tilt density per source (axis x)."""
    d = analysis.digital
    figure, ax = _figure(7.6, 5.4)
    tilt = d.tilt_asd()
    total = d.tilt_asd(d.total)[:, 0]
    floor = np.max(total) * 1e-4
    for k, name in enumerate(d.sources):
        if np.max(tilt[k, :, 0]) > floor:
            ax.loglog(d.frequency_hz, tilt[k, :, 0], lw=1.0,
                      color=_COLOURS[k % len(_COLOURS)], label=name)
    if analysis.run is not None:
        ax.loglog(analysis.run.frequency_hz,
                  np.sqrt(analysis.run.psd[:, 2]) / d.ks[0], color="0.6", lw=0.5,
                  label="simulated record")
    ax.loglog(d.frequency_hz, total, color="black", lw=1.6, label="total, digital loop")
    ax.set_ylim(bottom=floor)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("rotor tilt, one-sided (rad/sqrt(Hz))")
    ax.grid(True, which="major", alpha=0.3)
    _legend_below(figure, ax, 3)
    ax.set_title(_title(f"rotor tilt noise, x axis: {label}{_flag(d.stability)}"),
                 fontsize=9)
    return _freeze_layout(figure)


def figure_bytes(figure: Figure, fmt: str) -> bytes:
    """PNG or SVG bytes with fixed metadata."""
    import matplotlib

    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "mesg"}):
        figure.savefig(buffer, format=fmt, dpi=110,
                       metadata={"Software": None} if fmt == "png" else
                       {"Date": None, "Creator": None})
    return buffer.getvalue()


def noise_document(analysis: NoiseAnalysis, label: str) -> dict:
    """Every number of the analysis, JSON-ready."""
    d, c = analysis.digital, analysis.continuous
    per_source_d, per_source_c = d.rate_asd_dph(), c.rate_asd_dph()
    sources = {}
    for k, name in enumerate(d.sources):
        sources[name] = {
            f"rate_asd_dph_at_{f:g}hz": {"digital": per_source_d[k, d.index_at(f)].tolist(),
                                         "continuous": per_source_c[k, c.index_at(f)].tolist()}
            for f in (0.01, 1.0, 100.0)}
    document = {
        "loop": label,
        # the unit of every key that holds (or starts with) each of these names
        "units": {"rate_asd_dph": DENSITY_UNIT, "adev_dph": RATE_UNIT,
                  "rate_equivalent_dph": RATE_UNIT, "tilt_rad": "rad", "rate_out_v": "V",
                  "tau_s": "s", "frequency_hz": "Hz", "scale_factor_v_per_rad_s": "V/(rad/s)",
                  "ieee952": {t: IEEE952_UNITS[t][1] for t in TERMS}},
        "stability": {"continuous": c.stability.to_dict(), "digital": d.stability.to_dict()},
        "noise_model": {"source": analysis.spec.source, **asdict(analysis.spec.noise)},
        "scale_factor_v_per_rad_s": d.scale_factor.tolist(),
        "sources": sources,
        "total_rate_asd_dph_at_1hz": {
            "digital": d.rate_asd_dph(d.total)[d.index_at(1.0)].tolist(),
            "continuous": c.rate_asd_dph(c.total)[c.index_at(1.0)].tolist()},
        "quantiser_dither_steps": analysis.dither,
        "analytic_allan": {"tau_s": analysis.tau_s.tolist(),
                           "adev_dph": analysis.analytic_adev.T.tolist(),
                           "ieee952": [_analytic_fit_dict(f) for f in analysis.analytic_fit]},
        "disturbances": _disturbances(analysis),
    }
    if analysis.run is not None:
        run = analysis.run
        document["run"] = {
            "duration_s": run.duration_s, "sample_rate_hz": run.sample_rate_hz,
            "welch_segments": run.segments, "decimation": run.decimation,
            "saturated_samples": run.saturated_samples, "lost_at_s": run.lost_at_s,
            "allan": [{"tau_s": a.tau_s.tolist(), "adev_dph": a.adev.tolist(),
                       "lower": a.lower.tolist(), "upper": a.upper.tolist(),
                       "edf": a.edf.tolist(), "confidence": a.confidence,
                       "unit": RATE_UNIT}
                      for a in analysis.run_adev],
            "ieee952": [_fit_dict(f) for f in analysis.run_fit]}
    return document


def _fit_dict(fit) -> dict:
    """An IEEE 952 fit as JSON: per term its value (null when not determined), interval
    and name in the datasheet's unit (:data:`~mesg.noise.datasheet.IEEE952_UNITS`)."""
    out = {}
    for term in fit.terms:
        value, lower, upper, determined = fit.value(term)
        scale, unit, name = IEEE952_UNITS[term]
        out[term] = {"name": name, "value": value * scale if determined else None,
                     "lower": lower * scale, "upper": upper * scale,
                     "determined": determined, "unit": unit}
    out["confidence"] = fit.confidence
    out["n_bootstrap"] = fit.n_bootstrap
    out["fitted_from_tau_s"] = float(fit.tau_s[0])
    return out


def _analytic_fit_dict(fit: dict[str, float]) -> dict:
    """The exact curve's IEEE 952 coefficients as JSON, in the datasheet's units."""
    return {term: {"name": IEEE952_UNITS[term][2], "value": value * IEEE952_UNITS[term][0],
                   "unit": IEEE952_UNITS[term][1]} for term, value in fit.items()}


def _pole_dict(pole) -> dict | None:
    if pole is None:
        return None
    return {"name": pole.name, "frequency_hz": pole.frequency_hz, "damping": pole.damping,
            "in_feedback": pole.in_feedback}


def _term_dict(term) -> dict | None:
    if term is None:
        return None
    return {"tilt_term_rad": term.tilt_rad.tolist(), "tilt_share": term.tilt_share.tolist(),
            "rate_out_term_v": term.rate_out_v.tolist(),
            "rate_out_share": term.rate_out_share.tolist(),
            "resonance_gain": term.resonance_gain}


def _tone_dict(t) -> dict:
    out = {"name": t.name, "frequency_hz": t.frequency_hz, "amplitude": t.amplitude,
           "unit": t.unit, "rate_out_v": t.rate_out_v.tolist(),
           "rate_equivalent_dph": t.rate_equivalent_dph.tolist(),
           "tilt_rad": t.tilt_rad.tolist(), "loop_nutation_mode": _term_dict(t.nutation),
           "outer_nutation_pole": _term_dict(t.outer)}
    if t.rate_input:
        out.update(reading_gain=t.reading_gain, reading_phase_deg=t.reading_phase_deg)
    else:
        out.update(rings_through=t.rings_through,
                   tilt_cancelled_by_hz=t.tilt_cancelled_by_hz,
                   tilt_cancelled_share=t.tilt_cancelled_share)
    return out


def _disturbances(analysis: NoiseAnalysis) -> dict:
    r = analysis.disturbances
    return {"nutation_hz": r.nutation_hz, "nutation_damping": r.nutation_damping,
            "loop_nutation_mode": _pole_dict(r.nutation),
            "outer_nutation_pole": _pole_dict(r.outer_nutation),
            "definitions": {"share": _SHARE_DEFINITION, "rings_through": _RINGING_DEFINITION},
            "stability": r.stability.to_dict(),
            "tones": [_tone_dict(t) for t in r.disturbance_tones],
            "rate_inputs": [_tone_dict(t) for t in r.rate_inputs]}


def noise_markdown(analysis: NoiseAnalysis, label: str) -> str:
    """The summary: sources at 1 Hz, the IEEE 952 coefficients, the tones."""
    d, c = analysis.digital, analysis.continuous
    i, j = d.index_at(1.0), c.index_at(1.0)
    lines = [f"# Noise of {label}", "",
             f"- digital loop: {d.stability.describe()}; continuous: {c.stability.describe()}",
             f"- noise model: {analysis.spec.source}", "",
             f"## Rate-equivalent noise at 1 Hz ({DENSITY_UNIT}, one-sided, {_X_AXIS})", "",
             "| source | digital | continuous |", "| --- | ---: | ---: |"]
    for k, name in enumerate(d.sources):
        lines.append(f"| {name} | {d.rate_asd_dph()[k, i, X]:.4g} | "
                     f"{c.rate_asd_dph()[k, j, X]:.4g} |")
    lines.append(f"| **total** | **{d.rate_asd_dph(d.total)[i, X]:.4g}** | "
                 f"**{c.rate_asd_dph(c.total)[j, X]:.4g}** |")
    if analysis.run is not None and analysis.run.saturated_samples:
        lines += ["", f"**The DAC clipped at {analysis.run.saturated_samples} samples of the "
                  "record: the linear analysis does not hold there.**"]
    lines += ["", "## Quantisers", ""]
    for name, steps in analysis.dither.items():
        verdict = "dithered: the additive model holds" if steps >= 1 else \
            "NOT dithered: a dead band, the additive model does not hold"
        lines.append(f"- {name.upper()}: the noise above 1 Hz spans {steps:.3g} steps "
                     f"({verdict})")
    coverage = "" if analysis.run is None else \
        f" ({coverage_text(analysis.run_fit[X].confidence)})"
    lines += ["", f"## IEEE 952 coefficients ({_X_AXIS}; fitted from tau = "
              f"{analysis.fit_from_tau_s:.3g} s, where the model describes the exact Allan "
              f"deviation within {100 * analysis.fit_residual:.2g} %)", "",
              f"| term | record | interval{coverage} | exact analytic | unit |",
              "| --- | ---: | --- | ---: | --- |"]
    for t in TERMS:
        scale, unit, name = IEEE952_UNITS[t]
        analytic = analysis.analytic_fit[X].get(t, math.nan) * scale
        if analysis.run is None:
            lines.append(f"| {name} ({t}) | — | — | {analytic:.4g} | {unit} |")
            continue
        value, lo, hi, determined = analysis.run_fit[X].value(t)
        shown = f"{value * scale:.4g}" if determined else "not determined"
        interval = f"{lo * scale:.3g} – {hi * scale:.3g}" if determined else \
            f"< {hi * scale:.3g}"
        lines.append(f"| {name} ({t}) | {shown} | {interval} | {analytic:.4g} | {unit} |")
    lines += ["", _IEEE952_NOTE]
    lines += _disturbance_lines(analysis.disturbances)
    return "\n".join(lines) + "\n"


_SHARE_DEFINITION = (
    "a pole pair's term is its part of the steady response in the modal expansion over "
    "the closed loop's right and left eigenvectors (docs/noise.md); its share is the "
    "term's projection on the whole response, Re(term conj(y)) / |y|^2. The shares of "
    "all pairs (and of a direct feedthrough) add up to 100 %, but the terms are not "
    "orthogonal: a term can be larger than the whole (a share above 100 %) where other "
    "pairs' terms cancel part of it")
_RINGING_DEFINITION = (
    f"a tone's rate output rings through a pole when the pole pair's term carries at "
    f"least {100 * RINGING_SHARE:.3g} % of it and the tone is in the pole's resonance: "
    f"the pair's gain re DC, 1 / |1 - r^2 + 2j zeta r| (r = f / f_n), is at least "
    f"{RESONANCE_GAIN:g} (a term can carry most of an output off its resonance: a "
    "partial fraction, no ringing)")


def _pole_text(pole) -> str:
    """A pole as ``mesg stability`` prints it: 582.77 Hz, damping 0.004228."""
    return f"{pole.frequency_hz:.5g} Hz, damping {pole.damping:.4g}"


def _percent(share: float) -> str:
    return "—" if not math.isfinite(share) else f"{100 * share:.3g} %"


def _value(value: float) -> str:
    return "—" if not math.isfinite(value) else f"{value:.3g}"


def _rings_cell(tone) -> str:
    if tone.rings_through is None:
        return "neither"
    term = tone.outer if tone.rings_through == OUTER_NUTATION else tone.nutation
    name = "O's nutation pole" if tone.rings_through == OUTER_NUTATION else \
        "the loop's nutation mode"
    return f"{name} (gain {term.resonance_gain:.3g})"


def _disturbance_lines(r: DisturbanceReport) -> list[str]:
    """The disturbance tones' table and the rate inputs' (the measurand), with the
    poles they are split on and what a share means."""
    lines = ["", "## Disturbance tones", ""]
    if r.nutation is not None:
        lines.append(f"- {LOOP_NUTATION} (in the feedback): {_pole_text(r.nutation)}")
    else:
        lines.append(f"- {LOOP_NUTATION}: none found (no closed-loop pole near the free "
                     "rotor's nutation with a share in the rotor's states)")
    if r.outer_nutation is not None:
        lines.append(f"- {OUTER_NUTATION}: {_pole_text(r.outer_nutation)}; outside the "
                     "feedback, in the rate output only (not in the tilt, not a margin)")
    else:
        lines.append("- no outer decoupler O: the rate output has no pole outside the "
                     "feedback")
    if r.disturbance_tones:
        lines += ["", "| tone | Hz | amplitude | rate output (deg/h) | rate output rings "
                  "through | tilt (rad) | the loop's nutation mode's term in the tilt "
                  "(rad) | its share of the tilt |",
                  "| --- | ---: | ---: | ---: | --- | ---: | ---: | ---: |"]
        for t in r.disturbance_tones:
            lines.append(f"| {t.name} | {t.frequency_hz:.4g} | {t.amplitude:.3g} {t.unit} | "
                         f"{np.max(t.rate_equivalent_dph):.4g} | {_rings_cell(t)} | "
                         f"{np.max(t.tilt_rad):.3g} | {_value(t.nutation_tilt_rad)} | "
                         f"{_percent(t.nutation_tilt_share)} |")
        lines += ["", "Rate output and tilt: the larger axis.", "",
                  f"- rings through: {_RINGING_DEFINITION}; in brackets the pole's gain "
                  "at the tone;",
                  f"- share: {_SHARE_DEFINITION}."]
        for t in r.disturbance_tones:
            if math.isfinite(t.tilt_cancelled_by_hz):
                lines.append(f"- {t.name}: the loop's nutation mode's term is "
                             f"{_percent(t.nutation_tilt_share)} of the tilt because the "
                             f"{t.tilt_cancelled_by_hz:.5g} Hz pair's term "
                             f"({_percent(t.tilt_cancelled_share)}) cancels part of it.")
    if r.rate_inputs:
        sense, cross = SENSING["x"], SENSING["y"]
        lines += ["", "## Angular vibration: a rate input (the measurand)", "",
                  f"A case rate is what the gyro measures: its output on rate_out_"
                  f"{'xy'[sense]} is the reading, not an error. What it disturbs is the "
                  f"other channel (rate_out_{'xy'[cross]}) and the rotor's tilt.", "",
                  f"| input | Hz | amplitude | reading on rate_out_{'xy'[sense]} (deg/s) | "
                  "gain re 1 Hz | phase re 1 Hz (deg) | "
                  f"cross axis, rate_out_{'xy'[cross]} (deg/h) | tilt (rad) |",
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
        for t in r.rate_inputs:
            lines.append(f"| {t.name} (about x) | {t.frequency_hz:.4g} | {t.amplitude:.3g} "
                         f"{t.unit} | {t.rate_equivalent_dph[sense] / 3600:.4g} | "
                         f"{t.reading_gain:.5g} | {t.reading_phase_deg:.3g} | "
                         f"{t.rate_equivalent_dph[cross]:.4g} | {np.max(t.tilt_rad):.3g} |")
    return lines


_IEEE952_NOTE = ("IEEE Std 952's coefficients of a rate in deg/h against tau in s: angle "
                 "random walk N/60 deg/sqrt(h), rate random walk 60 K deg/h/sqrt(h), bias "
                 "instability B deg/h (the Allan deviation's flat floor is 0.664 B), angle "
                 "quantisation Q in arcsec, rate ramp 3600 R deg/h^2.")


def coverage_text(coverage: float) -> str:
    """A coverage probability as the tables print it: 0.95 -> ``95 %``, 0.683 ->
    ``68.3 %``."""
    return f"{100 * coverage:.3g} %"


def interval_text(row: Row, dash: str = " – ") -> str:
    """The row's interval with its coverage (``""`` without one): ``lo – hi (95 %)``, or
    ``< hi (95 %)`` under a bound."""
    if row.upper is None:
        return ""
    coverage = "" if row.coverage is None else f" ({coverage_text(row.coverage)})"
    if row.value is None:
        return f"< {row.upper:.3g}{coverage}"
    return f"{row.lower:.3g}{dash}{row.upper:.3g}{coverage}"


def row_line(row: Row) -> str:
    """One datasheet row as the console prints it: ``label: value unit``, then its
    interval and coverage."""
    if row.value is None:
        bound = "" if row.upper is None else f" (< {row.upper:.3g} {row.unit}" + (
            "" if row.coverage is None else f", {coverage_text(row.coverage)}") + ")"
        return f"{row.label}: not determined{bound}"
    interval = "" if row.upper is None else (
        f" ({row.lower:.3g}-{row.upper:.3g}" + (
            "" if row.coverage is None else f", {coverage_text(row.coverage)}") + ")")
    return f"{row.label}: {row.value:.4g} {row.unit}{interval}"


def _response_dict(sheet: Datasheet) -> dict:
    r = sheet.response
    axes = {}
    for a, axis in enumerate("xy"):
        edges = r.edges[a]
        axes[axis] = {
            "bandwidth_hz": edges.bandwidth_hz, "bandwidth_bounded": edges.bounded,
            "flat_to_hz": edges.flat_to_hz, "peak_db": edges.peak_db,
            "peak_hz": edges.peak_hz,
            "notches": [{**asdict(n), "width_hz": n.width_hz} for n in edges.notches],
            "regained_hz": [list(band) for band in edges.regained]}
    return {"domain": r.domain, "search_top_hz": r.top_hz, "nutation_hz": r.nutation_hz,
            "definition": "bandwidth: the last downward -3 dB crossing (the response stays "
                          "below -3 dB above it); notches: the dips below -3 dB beneath it "
                          f"at most {100 * NOTCH_MAX_WIDTH:.3g} % of their centre frequency "
                          "wide at -3 dB; depths in dB re the response at 1 Hz",
            "axes": axes}


def datasheet_document(sheet: Datasheet, label: str) -> dict:
    """The datasheet as JSON: the rows, the notes and the rate response's -3 dB
    features."""
    return {"loop": label, "notes": list(sheet.notes),
            "rows": [asdict(row) for row in sheet.rows],
            "response": _response_dict(sheet)}


def datasheet_markdown(sheet: Datasheet, label: str) -> str:
    """The datasheet as one Markdown table."""
    lines = [f"# Datasheet of {label}", "", "| figure of merit | value | interval (coverage) | "
             "exact analytic | unit | from | note |", "| --- | ---: | --- | ---: | --- | --- | "
             "--- |"]
    for row in sheet.rows:
        value = "not determined" if row.value is None else f"{row.value:.4g}"
        analytic = "" if row.analytic is None else f"{row.analytic:.4g}"
        lines.append(f"| {row.label} | {value} | {interval_text(row)} | {analytic} | "
                     f"{row.unit} | {row.source} | {row.note} |")
    if sheet.notes:
        lines += [""] + [f"- **{note}**" for note in sheet.notes]
    lines += ["", _IEEE952_NOTE]
    return "\n".join(lines) + "\n"


def write_noise_outputs(folder: Path, analysis: NoiseAnalysis, label: str,
                        sheet: Datasheet | None = None) -> list[str]:
    """Write the figures, JSON, Markdown and CSV into ``folder`` (an open
    :class:`mesg.io.atomic.OutputFolder`'s path); returns the file names."""
    names = []
    for stem, build in (("rate_psd", rate_psd_figure), ("allan", allan_figure),
                        ("tilt_psd", tilt_figure)):
        figure = build(analysis, label)
        for fmt in ("png", "svg"):
            (folder / f"{stem}.{fmt}").write_bytes(figure_bytes(figure, fmt))
            names.append(f"{stem}.{fmt}")
    (folder / "noise.json").write_text(dumps(noise_document(analysis, label)), encoding="utf-8")
    (folder / "noise.md").write_text(noise_markdown(analysis, label), encoding="utf-8")
    (folder / "spectra.csv").write_text(_spectra_csv(analysis), encoding="utf-8")
    names += ["noise.json", "noise.md", "spectra.csv"]
    if sheet is not None:
        (folder / "datasheet.json").write_text(dumps(datasheet_document(sheet, label)),
                                               encoding="utf-8")
        (folder / "datasheet.md").write_text(datasheet_markdown(sheet, label),
                                             encoding="utf-8")
        names += ["datasheet.json", "datasheet.md"]
    return names


def _spectra_csv(analysis: NoiseAnalysis) -> str:
    d, c = analysis.digital, analysis.continuous
    y = SENSING["y"]
    head = ["frequency_hz"] + [f"{n}_digital_dph_rthz_about_x" for n in d.sources] + \
        ["total_digital_dph_rthz_about_x", "total_digital_dph_rthz_about_y",
         "total_continuous_dph_rthz_about_x", "total_continuous_dph_rthz_about_y"]
    columns = [d.frequency_hz] + [d.rate_asd_dph()[k, :, X] for k in range(len(d.sources))] \
        + [d.rate_asd_dph(d.total)[:, X], d.rate_asd_dph(d.total)[:, y],
           c.rate_asd_dph(c.total)[:, X], c.rate_asd_dph(c.total)[:, y]]
    rows = [",".join(head)]
    for values in zip(*columns, strict=True):
        rows.append(",".join(f"{v:.10g}" for v in values))
    return "\n".join(rows) + "\n"

