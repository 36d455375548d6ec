"""What ``mesg quantize`` prints and writes: a table, JSON, CSV and one figure.

Every number comes from :class:`~mesg.dsp.wordlength.WordLengthStudy`; a format whose
closed loop is unstable shows UNSTABLE and no coupling or noise (null in JSON, empty in
CSV), never a number.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from mesg.dsp.wordlength import FormatResult, WordLengthStudy
from mesg.io.atomic import OutputFolder
from mesg.io.strict_json import dumps


def _row(r: FormatResult) -> dict:
    return {"format": r.arithmetic.name, "floating": r.arithmetic.floating,
            "bits": r.arithmetic.bits, "stable": r.stable,
            "spectral_radius": r.spectral_radius,
            "hidden_mode_radius": r.hidden_mode_radius, "hidden_mode_hz": r.hidden_mode_hz,
            "hidden_mode_damping": r.hidden_mode_damping,
            "position_coupling_db": r.position_coupling_db,
            "rate_coupling_db": r.rate_coupling_db,
            "position_attenuation_db": r.position_attenuation_db,
            "noise_v_per_rthz": r.noise_v_rthz, "noise_dph_per_rthz": r.noise_dph_rthz}


def quantize_document(study: WordLengthStudy, best: FormatResult | None,
                      specs: Mapping[str, float]) -> dict:
    """The study as a JSON-shaped mapping."""
    sc = study.scaling
    return {"frequency_hz": study.frequency_hz, "structure": study.structure.value,
            "coefficients": study.coefficients.value,
            "scaling": None if sc is None else {
                "norm": sc.norm.value, "envelope": sc.envelope.value,
                "adc_range_v": sc.input_range_v,
                "largest_sinusoidal_rate_rad_s": sc.rate_range,
                "largest_sinusoidal_rate_hz": sc.rate_range_hz,
                "largest_sinusoidal_excitation_v": sc.excite_range_v,
                "largest_sinusoidal_excitation_hz": sc.excite_range_hz},
            "scale_factor_v_per_rad_s": study.scale_factor_v_per_rad_s,
            "specs": dict(specs), "exact": _row(study.reference),
            "formats": [_row(r) for r in study.results],
            "shortest_meeting_specs": None if best is None else best.arithmetic.name}


def quantize_json(study: WordLengthStudy, best: FormatResult | None,
                  specs: Mapping[str, float]) -> str:
    return dumps(quantize_document(study, best, specs))


def _cell(value: float | None, fmt: str) -> str:
    """``value`` formatted, or "-" right-aligned in the same width."""
    width = int(fmt.split(".")[0].rstrip("fg") or 0)
    return "-".rjust(width) if value is None else format(value, fmt)


def quantize_table(study: WordLengthStudy, best: FormatResult | None,
                   specs: Mapping[str, float]) -> str:
    """The study as a text table."""
    sc = study.scaling
    lines = [f"mesg quantize: {study.structure.value} sections, coefficients per "
             f"{study.coefficients.value}; scaling {sc.norm.value} over the "
             f"{sc.envelope.value} envelope; couplings, attenuation by D and the noise "
             f"density at {study.frequency_hz:g} Hz",
             "(couplings and attenuation with the format's coefficients, without its "
             "roundoff, which the noise column gives; float32's noise at the envelope's "
             "edge)",
             f"{'format':>10s} {'max|z|':>10s} {'hidden |z|':>10s} {'at Hz':>7s} "
             f"{'zeta':>8s} {'pos dB':>8s} {'atten dB':>8s} {'rate dB':>8s} "
             f"{'noise deg/h/rtHz':>17s}"]
    for r in (study.reference,) + study.results:
        name = "exact" if r is study.reference else r.arithmetic.name
        verdict = "" if r.stable else "  UNSTABLE"
        lines.append(f"{name:>10s} {r.spectral_radius:10.7f} {r.hidden_mode_radius:10.7f} "
                     f"{r.hidden_mode_hz:7.1f} {r.hidden_mode_damping:8.2e} "
                     f"{_cell(r.position_coupling_db, '8.2f')} "
                     f"{_cell(r.position_attenuation_db, '8.2f')} "
                     f"{_cell(r.rate_coupling_db, '8.2f')} "
                     f"{_cell(r.noise_dph_rthz, '17.4g')}{verdict}")
    spec = (f"stable, each floor within {specs['max_coupling_loss_db']:g} dB of the exact "
            f"DSP's, noise <= {specs['max_noise_dph']:g} deg/h/sqrt(Hz)")
    if best is None:
        lines.append(f"no fixed-point word length studied meets the specs from it up to "
                     f"the longest ({spec})")
    else:
        lines.append(f"shortest fixed-point word from which every longer one studied meets "
                     f"the specs ({spec}): {best.arithmetic.bits} bits "
                     f"({best.arithmetic.name})")
    return "\n".join(lines) + "\n"


def quantize_csv(study: WordLengthStudy) -> str:
    rows = [_row(study.reference) | {"format": "exact"}] + [_row(r) for r in study.results]
    keys = list(rows[0])
    out = [",".join(keys)]
    for row in rows:
        out.append(",".join("" if row[k] is None else (f"{row[k]:.10g}" if isinstance(
            row[k], float) else str(row[k])) for k in keys))
    return "\n".join(out) + "\n"


def quantize_figure(study: WordLengthStudy, best: FormatResult | None,
                    specs: Mapping[str, float]):
    """Three panels against word length: the stability margin of the loop and of its
    hidden mode, the decoupling floors, the roundoff noise."""
    from matplotlib.figure import Figure

    fixed = [r for r in study.results if not r.arithmetic.floating]
    bits = np.array([r.arithmetic.bits for r in fixed])
    figure = Figure(figsize=(12.0, 4.0))
    ax = figure.subplots(1, 3)
    ref = study.reference
    margin = np.array([1 - r.spectral_radius for r in fixed])
    hidden = np.array([1 - r.hidden_mode_radius for r in fixed])
    ax[0].semilogy(bits, np.where(margin > 0, margin, np.nan), "o-", label="whole loop")
    ax[0].semilogy(bits, np.where(hidden > 0, hidden, np.nan), "s-",
                   label=f"hidden mode (~{ref.hidden_mode_hz:.0f} Hz)")
    ax[0].axhline(1 - ref.spectral_radius, color="C0", ls=":", lw=1, label="exact DSP")
    ax[0].axhline(1 - ref.hidden_mode_radius, color="C1", ls=":", lw=1)
    for r, m in zip(fixed, margin, strict=True):
        if m <= 0:
            ax[0].axvline(r.arithmetic.bits, color="r", alpha=0.25, lw=6)
    ax[0].set_title("stability margin 1 - |z| (red: unstable)", fontsize=9)
    ax[0].set_xlabel("word length, bits")
    ax[0].legend(fontsize=7)
    for key, label, style in (("position_coupling_db", "position |pos_y/pos_x|", "o-"),
                              ("rate_coupling_db", "rate |rate_out_x/rate_out_y|", "s-")):
        values = np.array([np.nan if getattr(r, key) is None else getattr(r, key)
                           for r in fixed])
        line = ax[1].plot(bits, values, style, label=label)[0]
        ax[1].axhline(getattr(ref, key), color=line.get_color(), ls=":", lw=1)
    ax[1].set_title(f"decoupling floors at {study.frequency_hz:g} Hz (dotted: exact DSP)",
                    fontsize=9)
    ax[1].set_xlabel("word length, bits")
    ax[1].set_ylabel("dB")
    ax[1].legend(fontsize=7)
    noise = np.array([np.nan if r.noise_dph_rthz is None else r.noise_dph_rthz for r in fixed])
    ax[2].semilogy(bits, noise, "o-", label="roundoff at the rate output")
    ax[2].axhline(specs["max_noise_dph"], color="k", ls="--", lw=1, label="spec")
    ax[2].set_title(f"roundoff noise at {study.frequency_hz:g} Hz, deg/h/sqrt(Hz)",
                    fontsize=9)
    ax[2].set_xlabel("word length, bits")
    ax[2].legend(fontsize=7)
    if best is not None:
        for a in ax:
            a.axvline(best.arithmetic.bits, color="g", ls="--", lw=1)
    for a in ax:
        a.grid(True, alpha=0.3)
    figure.suptitle(f"mesg quantize: {study.structure.value} sections, coefficients per "
                    f"{study.coefficients.value}, {study.scaling.envelope.value} envelope"
                    + ("" if best is None else f"; green: shortest meeting the specs "
                       f"({best.arithmetic.bits} bits)"), fontsize=10)
    figure.tight_layout()
    return figure


def write_quantize(study: WordLengthStudy, best: FormatResult | None,
                   specs: Mapping[str, float], folder: str | Path) -> Path:
    """quantize.csv, quantize.json and quantize.png in ``folder`` (replaced whole)."""
    figure = quantize_figure(study, best, specs)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110)
    with OutputFolder(folder) as out:
        (out.path / "quantize.csv").write_text(quantize_csv(study), encoding="utf-8")
        (out.path / "quantize.json").write_text(quantize_json(study, best, specs),
                                                encoding="utf-8")
        (out.path / "quantize.png").write_bytes(buffer.getvalue())
    return Path(folder)
