"""Plain-data summaries of a parameter set, a controller design and a stability
report, and their text rendering — what ``mesg params`` and ``mesg stability`` print.

The dictionaries are JSON-ready (floats, strings, lists); the text forms are for a
terminal.
"""

from __future__ import annotations

import math

from mesg.blocks.controller import ControllerDesign
from mesg.lti import DiskMargin, SisoMargins
from mesg.margins import BreakPointMargins, gain_margins
from mesg.params import GyroParams, derived, parameter_units
from mesg.stability import StabilityReport
from mesg.verification import DesignVerification


def _clean(value: float) -> float | None:
    return None if value is None or (isinstance(value, float) and not math.isfinite(value)) \
        else value


def _margins(m: SisoMargins) -> dict:
    return {"phase_margin_deg": _clean(m.phase_margin_deg),
            "gain_margin_db": _clean(m.gain_margin_db),
            "gain_crossings": [{"frequency_hz": c.frequency_hz, "phase_margin_deg": c.margin}
                               for c in m.gain_crossings],
            "phase_crossings": [{"frequency_hz": c.frequency_hz, "gain_margin_db": c.margin}
                                for c in m.phase_crossings]}


def _disk(d: DiskMargin) -> dict:
    return {"alpha": d.alpha, "frequency_hz": d.frequency_hz,
            "gain_margin_db": [_clean(d.gain_margin_db[0]), _clean(d.gain_margin_db[1])],
            "phase_margin_deg": d.phase_margin_deg}


def break_point_summary(m: BreakPointMargins, gain_db: float = 6.0,
                        phase_deg: float = 30.0) -> dict:
    """Margins at one break point, JSON-ready (inf as null: no crossing on that side);
    ``worst`` is relative to the specification ``gain_db`` both ways / ``phase_deg``."""
    loops = [("x", m.axes[0]), ("y", m.axes[1])]
    if m.whirl is not None:
        loops += [("forward whirl", m.whirl[0]), ("backward whirl", m.whirl[1])]
    name, what, value = m.worst(gain_db, phase_deg)
    return {"point": m.point, "domain": m.domain,
            "gain_margin_down_db": _clean(m.gain_margin_down_db),
            "gain_margin_up_db": _clean(m.gain_margin_up_db),
            "phase_margin_deg": _clean(m.phase_margin_deg),
            "worst": {"loop": name, "quantity": what, "value": _clean(value)},
            "loops": [{"loop": n, "gain_margin_down_db": _clean(gain_margins(x)[0]),
                       "gain_margin_up_db": _clean(gain_margins(x)[1]), **_margins(x)}
                      for n, x in loops],
            "disk": _disk(m.disk)}


def format_break_points(rows: list[dict], title: str) -> list[str]:
    """Lines of a break-point margin table (rows of :func:`break_point_summary`)."""
    def value(v, unit):
        return "inf" if v is None else f"{v:.2f} {unit}"

    lines = [title,
             f"  {'domain':<10} {'break point':<11} {'GM down':>10} {'GM up':>10} "
             f"{'PM':>10} {'disk':>6}  worst"]
    for r in rows:
        w = r["worst"]
        lines.append(f"  {r['domain']:<10} {r['point']:<11} "
                     f"{value(r['gain_margin_down_db'], 'dB'):>10} "
                     f"{value(r['gain_margin_up_db'], 'dB'):>10} "
                     f"{value(r['phase_margin_deg'], 'deg'):>10} {r['disk']['alpha']:>6.3f}  "
                     f"{w['loop']}: {w['quantity']}")
    return lines


def with_break_points(summary: dict, margins: tuple[BreakPointMargins, ...],
                      gain_db: float = 6.0, phase_deg: float = 30.0) -> dict:
    """A stability summary with the margins at every break point (worst first relative
    to the specification ``gain_db`` both ways / ``phase_deg``) added; an empty
    ``margins`` (an unstable loop has none) is kept as an empty list."""
    return {**summary, "break_points": [break_point_summary(m, gain_db, phase_deg)
                                        for m in margins]}


def verification_summary(v: DesignVerification) -> dict:
    """What :func:`mesg.verification.verify_design` found, JSON-ready."""
    box = v.box
    return {
        "meets_specs": v.meets_specs,
        "failures": list(v.failures),
        "inner_decoupler": v.inner,
        "stability": [s.to_dict() for s in v.stability],
        "specs": {"min_gain_margin_db": v.min_gain_margin_db,
                  "min_phase_margin_deg": v.min_phase_margin_deg},
        "break_points": [break_point_summary(m, v.min_gain_margin_db,
                                             v.min_phase_margin_deg) for m in v.margins],
        "box": None if box is None else {
            "ranges": box.box.describe(), "domain": box.domain, "vertices": box.vertices,
            "unstable_vertices": box.unstable_vertices,
            "worst_point": box.worst_point, "worst_damping": box.worst_damping,
            "nominal_damping": box.nominal_damping, "stable": box.stable},
        "largest_box_scale": v.largest_box_scale,
    }


def params_summary(params: GyroParams, nominal: GyroParams, design: ControllerDesign,
                   verification: DesignVerification | None = None) -> dict:
    """Parameters, derived values, the controller and (given) the design's verification
    on the DSP loop, JSON-ready."""
    d = derived(params)
    c = design.controller
    return {
        "source": params.source,
        "nominal_source": nominal.source,
        "parameters": params.to_mapping(),
        "nominal_parameters": nominal.to_mapping(),
        "units": parameter_units(),
        "derived": {
            "H": d.H, "lambda": list(d.lam), "Kc": list(d.Kc), "nutation_hz": d.nutation_hz,
            "negative_stiffness_hz": list(d.negative_stiffness_hz),
            "precession_corner_hz": list(d.precession_corner_hz),
            "scale_factor_mv_per_dps": list(d.scale_factor_mv_per_dps),
            "range_dps": list(d.range_dps),
        },
        "controller": {
            "num": [float(x) for x in c.num.real], "den": [float(x) for x in c.den.real],
            "zeros_rad_s": [[z.real, z.imag] for z in c.zeros],
            "poles_rad_s": [[p.real, p.imag] for p in c.poles],
            "designed": design.designed,
            "specs": nominal.to_mapping()["controller"],
            "achieved": {
                "crossover_hz": _clean(design.crossover_hz),
                "lead_center_hz": _clean(design.lead_center_hz),
                "stiffness_increase_pct": _clean(design.stiffness_increase_pct),
                "reference_hz": design.reference_hz,
                "stiffness_ratio_kn": _clean(design.stiffness_ratio),
                "delay_s": design.delay_s,
                "continuous": _margins(design.margins),
                "with_delay": _margins(design.margins_with_delay),
                "decoupled_axis_meets_phase_spec": design.meets_specs,
            },
        },
        "verification": None if verification is None else verification_summary(verification),
    }


def _pair_text(values) -> str:
    values = list(values) if isinstance(values, list | tuple) else [values]
    if len(values) == 2 and values[0] == values[1]:
        values = values[:1]
    return ", ".join(f"{v:.6g}" for v in values)


def format_params_text(summary: dict) -> str:
    """Render :func:`params_summary` for a terminal."""
    lines = [f"parameters: {summary['source']}"]
    if summary["nominal_source"] != summary["source"]:
        lines.append(f"nominal (designs Gc, Kc, D, O): {summary['nominal_source']}")
    for section, body in summary["parameters"].items():
        if section == "controller":
            continue
        lines.append(f"[{section}]")
        for key, value in body.items():
            unit = summary["units"][section].get(key, "")
            lines.append(f"  {key:<24} {_pair_text(value):<28} {unit}")
    dv = summary["derived"]
    lines += ["derived",
              f"  {'H':<24} {_pair_text(dv['H']):<28} N m s",
              f"  {'lambda':<24} {_pair_text(dv['lambda']):<28} N m/rad",
              f"  {'Kc':<24} {_pair_text(dv['Kc']):<28} V/V (Table 1: V/rad)",
              f"  {'nutation':<24} {_pair_text(dv['nutation_hz']):<28} Hz",
              f"  {'negative stiffness pole':<24} {_pair_text(dv['negative_stiffness_hz']):<28} Hz",
              f"  {'precession corner':<24} {_pair_text(dv['precession_corner_hz']):<28} Hz",
              f"  {'scale factor':<24} {_pair_text(dv['scale_factor_mv_per_dps']):<28} mV/(deg/s)",
              f"  {'measuring range':<24} {_pair_text(dv['range_dps']):<28} deg/s (+-)"]
    c = summary["controller"]
    a = c["achieved"]
    lines.append("controller Gc(s) " + ("(designed from the specs below)" if c["designed"]
                                        else "(explicit num/den)"))
    for key in ("num", "den"):
        lines.append(f"  {key} [" + ", ".join(f"{x:.10g}" for x in c[key]) + "]")
    if c["designed"]:
        for key, value in c["specs"].items():
            unit = summary["units"]["controller"].get(key, "")
            lines.append(f"  spec {key:<24} {value:<12.6g} {unit}")
    v = summary.get("verification")
    flag = _loop_flag(v)
    lines += [
        "  achieved on the nominal decoupled axis"
        + (" (a design model; the loop itself is not stable, see the verification below)"
           if flag else ":") + flag,
        f"    crossover                {_num(a['crossover_hz'])} Hz{flag}",
        f"    phase margin             {_num(a['continuous']['phase_margin_deg'])} deg "
        f"continuous, {_num(a['with_delay']['phase_margin_deg'])} deg with "
        f"{a['delay_s'] * 1e6:.2f} us sampling delay{flag}",
        f"    gain margin with delay   {_gm(a['with_delay']['gain_margin_db'])} dB{flag}",
        f"    stiffness increase       {_num(a['stiffness_increase_pct'])} % at "
        f"{a['reference_hz']:.4g} Hz (loop stiffness {_num(a['stiffness_ratio_kn'])} Kn){flag}",
    ]
    if v is not None:
        lines += _format_verification(v)
    return "\n".join(lines) + "\n"


def _loop_flag(v: dict | None) -> str:
    """`` (UNSTABLE LOOP)`` / `` (MARGINAL LOOP)`` when the verified loop is not stable in
    a domain (unstable first), else empty (also without a verification)."""
    verdicts = {s["verdict"] for s in v["stability"]} if v is not None else set()
    for verdict in ("unstable", "marginal"):
        if verdict in verdicts:
            return f" ({verdict.upper()} LOOP)"
    return ""


def _format_verification(v: dict) -> list[str]:
    specs = v["specs"]
    lines = [f"verification on the DSP loop (inner decoupler: {v['inner_decoupler']}):"]
    lines += [f"  {s['domain']} loop {s['verdict']}" for s in v["stability"]]
    if v["break_points"]:
        lines += format_break_points(
            v["break_points"], f"  margins at every break point, worst first (specs: "
            f"{specs['min_gain_margin_db']:g} dB both ways, {specs['min_phase_margin_deg']:g}"
            " deg, in the DSP):")
    box = v["box"]
    if box is not None:
        lines.append(f"  box {box['ranges']}: {box['vertices']} corners, "
                     f"{box['unstable_vertices']} unstable; smallest pole damping "
                     f"{box['worst_damping']:.3g} (nominal {box['nominal_damping']:.3g})")
        lines.append("  the design holds the whole box (mesg robustness searches beyond it)"
                     if v["largest_box_scale"] >= 1.0 else
                     f"  largest box held: {v['largest_box_scale']:.3g} x the box's log-ranges")
    lines.append(f"meets specs: {'yes' if v['meets_specs'] else 'no'}")
    lines += [f"  - {reason}" for reason in v["failures"]]
    return lines


def _num(value) -> str:
    return "none" if value is None else f"{value:.3f}"


def _gm(value) -> str:
    """A gain margin: None means no phase crossing, i.e. unbounded."""
    return "inf (no phase crossing)" if value is None else f"{value:.3f}"


def stability_summary(report: StabilityReport) -> dict:
    """Poles, verdict and margins, JSON-ready."""
    return {
        "verdict": report.verdict,
        "max_real_rad_s": report.max_real,
        "poles": [{"re": p.value.real, "im": p.value.imag, "frequency_hz": p.frequency_hz,
                   "damping": p.damping, "block": p.block, "hidden": p.hidden,
                   "excited_by": list(p.excited_by), "exogenous": p.exogenous,
                   "note": p.note} for p in report.poles],
        "margins": {
            "break_point": "Gc output, before D (see break_points for every point)",
            "delay_s": report.delay_s,
            "decoupled": report.decoupled,
            "axes": [{"axis": a.axis, "continuous": _margins(a.continuous),
                      "with_delay": _margins(a.with_delay)} for a in report.axes],
            "disk": _disk(report.disk),
            "disk_with_delay": _disk(report.disk_with_delay),
        },
    }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def digital_stability_summary(report) -> dict:
    """Discrete poles, verdict and exact sampled-data margins, JSON-ready (same pole
    fields as :func:`stability_summary`, plus each pole's z)."""
    return {
        "domain": "digital",
        "method": report.method,
        "sample_rate_hz": report.sample_rate_hz,
        "verdict": report.verdict,
        "max_abs_z": report.max_abs_z,
        "poles": [{"z_re": p.z.real, "z_im": p.z.imag, "re": _finite(p.value.real),
                   "im": p.value.imag, "frequency_hz": _finite(p.frequency_hz),
                   "damping": p.damping, "block": p.block, "hidden": p.hidden,
                   "excited_by": list(p.excited_by), "exogenous": p.exogenous,
                   "note": p.note} for p in report.poles],
        "margins": {
            "break_point": "Gc output in the DSP, before D (see break_points for every point)",
            "axes": [{"axis": axis, "digital": _margins(m)} for axis, m in report.axes],
            "disk": _disk(report.disk),
        },
    }


def _format_digital(summary: dict) -> str:
    lines = [f"verdict: {summary['verdict']} (digital, {summary['method']}, "
             f"{summary['sample_rate_hz']:g} Hz; largest |z| of a loop pole "
             f"{summary['max_abs_z']:.6f})",
             f"{'|z|':>10} {'arg z (deg)':>12} {'f (Hz)':>11} {'damping':>9}  block       flags"]
    for p in summary["poles"]:
        z = complex(p["z_re"], p["z_im"])
        flags = ["exogenous (case-angle integrator)"] if p["exogenous"] else \
            (["hidden"] if p["hidden"] else [])
        if p["note"]:
            flags.append(p["note"])
        f = "inf" if p["frequency_hz"] is None else f"{p['frequency_hz']:.5g}"
        lines.append(f"{abs(z):>10.6f} {math.degrees(math.atan2(z.imag, z.real)):>12.4f} "
                     f"{f:>11} {p['damping']:>9.4g}  {p['block']:<11} {'; '.join(flags)}")
    if "break_points" in summary:
        return "\n".join(lines + _break_point_lines(summary, "exact sampled-data")) + "\n"
    m = summary["margins"]
    lines.append(f"exact sampled-data margins, loop broken at the {m['break_point']}:")
    for a in m["axes"]:
        d = a["digital"]
        lines.append(f"  axis {a['axis']} loop-at-a-time: PM {_num(d['phase_margin_deg'])} deg, "
                     f"GM {_gm(d['gain_margin_db'])} dB")
    dm = m["disk"]
    lines.append(f"  MIMO disk margin: alpha {dm['alpha']:.4g} at {dm['frequency_hz']:.5g} Hz, "
                 f"gain {_num(dm['gain_margin_db'][0])}/+{_num(dm['gain_margin_db'][1])} dB, "
                 f"phase +-{dm['phase_margin_deg']:.2f} deg")
    return "\n".join(lines) + "\n"


def _break_point_lines(summary: dict, kind: str) -> list[str]:
    rows = summary["break_points"]
    if not rows:
        return [f"no margins: the loop is {summary['verdict']} (margins are defined about a "
                "stable closed loop)"]
    worst = rows[0]
    lines = format_break_points(rows, f"{kind} margins at every break point, worst first "
                                "(GM = the smallest gain decrease / increase that "
                                "destabilises; per axis with the other closed, per whirl):")
    w = worst["worst"]
    lines.append(f"worst: {w['loop']} {w['quantity']} margin at the {worst['point']} "
                 f"({worst['domain']})")
    return lines


def format_stability_text(summary: dict) -> str:
    """Render :func:`stability_summary` or :func:`digital_stability_summary`."""
    if summary.get("domain") == "digital":
        return _format_digital(summary)
    lines = [f"verdict: {summary['verdict']} (largest real part of a loop pole "
             f"{summary['max_real_rad_s']:.4g} rad/s)",
             f"{'re (rad/s)':>14} {'im (rad/s)':>14} {'f (Hz)':>11} {'damping':>9}  block"
             "       flags"]
    for p in summary["poles"]:
        flags = []
        if p["exogenous"]:
            flags.append("exogenous (case-angle integrator)")
        elif p["hidden"]:
            flags.append("hidden")
        elif p["excited_by"] != ["rate", "excite"]:
            flags.append("not excited by " + ", ".join(
                g for g in ("rate", "excite") if g not in p["excited_by"]))
        if p["note"]:
            flags.append(p["note"])
        lines.append(f"{p['re']:>14.6g} {p['im']:>14.6g} {p['frequency_hz']:>11.5g} "
                     f"{p['damping']:>9.4g}  {p['block']:<11} {'; '.join(flags)}")
    if "break_points" in summary:
        return "\n".join(lines + _break_point_lines(summary, "continuous")) + "\n"
    m = summary["margins"]
    lines.append(f"margins, loop broken at the {m['break_point']}"
                 f"{' (axes decoupled)' if m['decoupled'] else ''}:")
    for a in m["axes"]:
        c, d = a["continuous"], a["with_delay"]
        lines.append(f"  axis {a['axis']} loop-at-a-time: PM {_num(c['phase_margin_deg'])} deg, "
                     f"GM {_gm(c['gain_margin_db'])} dB continuous; PM "
                     f"{_num(d['phase_margin_deg'])} deg, GM {_gm(d['gain_margin_db'])} dB with "
                     f"{m['delay_s'] * 1e6:.2f} us delay")
    for key, label in (("disk", "continuous"), ("disk_with_delay", "with delay")):
        dm = m[key]
        lines.append(f"  MIMO disk margin ({label}): alpha {dm['alpha']:.4g} at "
                     f"{dm['frequency_hz']:.5g} Hz, gain {_num(dm['gain_margin_db'][0])}/"
                     f"+{_num(dm['gain_margin_db'][1])} dB, phase +-{dm['phase_margin_deg']:.2f}"
                     " deg")
    return "\n".join(lines) + "\n"
