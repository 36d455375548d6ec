"""Plain-data summaries of a parameter set, a controller design and a stability
report, and their text rendering — what ``mesg params`` and ``mesg stability`` print.

The dictionaries are JSON-ready (floats, strings, lists); the text forms are for a
terminal.
"""

from __future__ import annotations

import math

from mesg.blocks.controller import ControllerDesign
from mesg.blocks.decouplers import added_damping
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


def _derived_summary(params: GyroParams) -> dict:
    d = derived(params)
    return {"H": d.H, "lambda": list(d.lam), "Kc": list(d.Kc), "nutation_hz": d.nutation_hz,
            "negative_stiffness_hz": list(d.negative_stiffness_hz),
            "precession_corner_hz": list(d.precession_corner_hz),
            "scale_factor_mv_per_dps": list(d.scale_factor_mv_per_dps),
            "range_dps": list(d.range_dps)}


def _per_axis(value) -> list | None:
    if value is None or isinstance(value, str):
        return None
    return list(value) if isinstance(value, list | tuple) else [value, value]


def relative_error(true, nominal) -> float | list | None:
    """(nominal - true) / true of one parameter (a number, or ``[x, y]`` when either
    value is per axis); 0 where they are equal, None where it does not apply (a
    missing value, a true value of 0 that the nominal one differs from)."""
    t, n = _per_axis(true), _per_axis(nominal)
    if t is None or n is None:
        return None
    errors = [0.0 if b == a else (None if a == 0 else _clean((b - a) / a))
              for a, b in zip(t, n, strict=True)]
    scalar = not isinstance(true, list | tuple) and not isinstance(nominal, list | tuple)
    return errors[0] if scalar or errors[0] == errors[1] and t[0] == t[1] and n[0] == n[1] \
        else errors


def nominal_errors(true: dict, nominal: dict) -> dict:
    """Relative error of every nominal parameter against the true one, by section (the
    rotor and the electronics: what the true plant has; the controller section is the
    design's specification, not a physical value): :func:`relative_error`."""
    out = {}
    for section in ("rotor", "electronics"):
        t, n = true.get(section, {}), nominal.get(section, {})
        out[section] = {key: relative_error(t.get(key), n.get(key))
                        for key in [*t, *(k for k in n if k not in t)]}
    return out


def params_summary(params: GyroParams, nominal: GyroParams, design: ControllerDesign,
                   verification: DesignVerification | None = None, *,
                   inner: str | None = None) -> dict:
    """Parameters, derived values, the controller and (given) the design's verification
    on the DSP loop, JSON-ready.

    ``params`` is the true plant (``parameters``, ``derived``), ``nominal`` the set the
    design believes (``nominal_parameters``, ``nominal_derived``); ``nominal_errors``
    holds (nominal - true) / true of each rotor and electronics parameter and
    ``built_from_nominal`` what the nominal set builds: Kc, the net spring it leaves at
    k = 1 in the true plant, and the damped inner decoupler's c_d and corner (``inner``,
    default the verification's decoupler, else ``damped``)."""
    c = design.controller
    inner = inner or (verification.inner if verification is not None else "damped")
    true_map, nominal_map = params.to_mapping(), nominal.to_mapping()
    true_e, nom_e = params.electronics, nominal.electronics
    # k Kv Ka Kc Ks - Kn at k = 1 (as mesg.loop.Loop.net_stiffness writes it)
    net = [nom_e.Kn[i] * (true_e.Kv[i] * true_e.Ka[i] * true_e.Ks[i])
           / (nom_e.Kv[i] * nom_e.Ka[i] * nom_e.Ks[i]) - true_e.Kn[i] for i in range(2)]
    c_d, w_h = added_damping(nominal, inner)
    return {
        "source": params.source,
        "nominal_source": nominal.source,
        "parameters": true_map,
        "nominal_parameters": nominal_map,
        "nominal_errors": nominal_errors(true_map, nominal_map),
        "units": parameter_units(),
        "derived": _derived_summary(params),
        "nominal_derived": _derived_summary(nominal),
        "built_from_nominal": {
            "Kc": list(derived(nominal).Kc),
            "net_stiffness_at_k1_n_m_per_rad": [_clean(x) for x in net],
            "net_stiffness_at_k1_of_kn": [_clean(n / kn) if kn else None
                                          for n, kn in zip(net, true_e.Kn, strict=True)],
            "inner_decoupler": inner,
            "inner_damping_c_d_n_m_s_per_rad": c_d,
            "inner_damping_corner_hz": w_h / (2.0 * math.pi),
        },
        "controller": {
            "num": [float(x) for x in c.num.real], "den": [float(x) for x in c.den.real],
            "zeros_rad_s": [[z.real, z.imag] for z in c.zeros],
            "poles_rad_s": [[p.real, p.imag] for p in c.poles],
            "designed": design.designed,
            "specs": nominal_map["controller"],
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
    if values is None:
        return "-"
    values = list(values) if isinstance(values, list | tuple) else [values]
    if len(values) == 2 and values[0] == values[1]:
        values = values[:1]
    return ", ".join("n/a" if v is None else f"{v:.6g}" for v in values)


def _error_text(error) -> str:
    """A relative error for the text: blank when 0 (equal), ``n/a`` when it does not
    apply, else signed per cent (per axis when they differ)."""
    errors = error if isinstance(error, list) else [error]
    if all(e == 0.0 for e in errors):
        return ""
    if len(errors) == 2 and errors[0] == errors[1]:
        errors = errors[:1]
    return ", ".join("n/a" if e is None else f"{100 * e:+.3g} %" for e in errors)


#: (key of the derived summary, label, unit) in the order printed.
_DERIVED_ROWS = (("Kc", "Kc = Kn/(Ks Kv Ka)", "V/V (Table 1: V/rad)"),
                 ("nutation_hz", "nutation", "Hz"),
                 ("negative_stiffness_hz", "negative stiffness pole", "Hz"),
                 ("precession_corner_hz", "precession corner", "Hz"),
                 ("scale_factor_mv_per_dps", "scale factor", "mV/(deg/s)"),
                 ("range_dps", "measuring range", "deg/s (+-)"))

#: Notes on the resolved H and lambda of a parameter table.
_RESOLVED = {"H": ("Jz x spin", lambda r: r["Jz"] * r["spin_rpm"] * math.pi / 30.0),
             "lambda": ("C x spin", lambda r: [c * r["spin_rpm"] * math.pi / 30.0
                                               for c in _per_axis(r["C"])])}


def _resolved_note(body: dict, key: str) -> str:
    """`` (= Jz x spin)`` after H (`` (= C x spin)`` after lambda) when the set derives
    it; `` (given)`` when a file gave another value."""
    if key not in _RESOLVED:
        return ""
    what, value = _RESOLVED[key]
    derived_value = value(body)
    given = _per_axis(body[key])
    same = all(math.isclose(a, b, rel_tol=1e-12) for a, b in
               zip(given, _per_axis(derived_value), strict=True))
    return f" (= {what})" if same else " (given, not " + what + ")"


def _parameter_rows(summary: dict, two_sets: bool) -> list[str]:
    true, nominal = summary["parameters"], summary["nominal_parameters"]
    errors = summary.get("nominal_errors") or nominal_errors(true, nominal)
    lines = []
    for section in ("rotor", "electronics"):
        lines.append(f"[{section}]")
        t, n = true[section], nominal.get(section, {})
        for key in [*t, *(k for k in n if k not in t)]:
            unit = summary["units"][section].get(key, "")
            if two_sets:
                note = _resolved_note(t, key) if key in t else ""
                other = _resolved_note(n, key) if key in n else note
                if other != note:  # the sets resolve it differently: say which does what
                    note = f" (true: {note[2:-1]}; nominal: {other[2:-1]})"
                lines.append(f"  {key:<24} {_pair_text(t.get(key)):<22} "
                             f"{_pair_text(n.get(key)):<22} "
                             f"{_error_text(errors[section].get(key)):<14} {unit}{note}")
            else:
                lines.append(f"  {key:<24} {_pair_text(t[key]):<28} {unit}"
                             f"{_resolved_note(t, key)}")
    return lines


def _derived_rows(summary: dict, two_sets: bool) -> list[str]:
    true, nominal = summary["derived"], summary.get("nominal_derived", summary["derived"])
    lines = []
    for key, label, unit in _DERIVED_ROWS:
        if two_sets:
            lines.append(f"  {label:<24} {_pair_text(true[key]):<22} "
                         f"{_pair_text(nominal[key]):<22} "
                         f"{_error_text(relative_error(true[key], nominal[key])):<14} {unit}")
        else:
            lines.append(f"  {label:<24} {_pair_text(true[key]):<28} {unit}")
    return lines


_KC_LABEL = "Kc (the loop's, k = 1)"


def _built_lines(summary: dict, two_sets: bool) -> list[str]:
    """What the nominal set builds in the loop (Kc, D, O) and, when it is not the true
    plant, the net spring its Kc leaves there."""
    built = summary.get("built_from_nominal")
    if built is None:
        return []
    whose = "the nominal set's" if two_sets else "this set's"
    if two_sets:
        net, share = built["net_stiffness_at_k1_n_m_per_rad"], \
            built["net_stiffness_at_k1_of_kn"]
        share_text = "" if all(x is None for x in share) else \
            ": " + ", ".join("n/a" if x is None else f"{100 * x:+.3g} %" for x in
                             (share[:1] if share[0] == share[1] else share)) + " of Kn"
        lines = ["the loop that runs: the true plant, with Gc designed from and Kc, D(s) and "
                 "O(s) built from the nominal set:",
                 f"  {_KC_LABEL:<24} {_pair_text(built['Kc']):<28} V/V, {whose}",
                 f"  {'net spring at k = 1':<24} {_pair_text(net):<28} N m/rad = k Kv Ka Kc "
                 f"Ks - Kn of the true plant{share_text} (0: proper compensation; < 0: "
                 "negative stiffness left)"]
    else:
        lines = ["the loop that runs: Gc designed from, and Kc, D(s) and O(s) built from, "
                 "this set (no --nominal: the designer knows the plant)"]
    lines.append(f"  D(s) (seed Eq. 7) and O(s) (Eq. 9, or the rigid-body O) from {whose} Je, "
                 "C, H, lambda (and Kv, Ka between the axes)")
    if built["inner_decoupler"] == "damped":
        lines.append(f"  damped D: c_d = inner_damping_ratio x H = "
                     f"{built['inner_damping_c_d_n_m_s_per_rad']:.4g} N m s/rad, high-pass "
                     f"corner w_h = inner_damping_corner x nutation = "
                     f"{built['inner_damping_corner_hz']:.4g} Hz ({whose})")
    return lines


def format_params_text(summary: dict) -> str:
    """Render :func:`params_summary` for a terminal: the true plant and, when another set
    designs the loop (``--nominal``), the nominal set beside it with each parameter's
    relative error; what the nominal set builds; the controller and its verification."""
    two_sets = summary["nominal_source"] != summary["source"]
    if two_sets:
        lines = [f"true plant (what runs): {summary['source']}",
                 f"nominal set (what the designer believes: designs Gc, builds Kc, D, O): "
                 f"{summary['nominal_source']}",
                 f"  {'':<24} {'true':<22} {'nominal':<22} {'nominal error':<14} unit"]
    else:
        lines = [f"parameters: {summary['source']} (the true plant and the nominal set)"]
    lines += _parameter_rows(summary, two_sets)
    lines.append("derived" + (" (true plant, nominal set, nominal error)" if two_sets else ""))
    lines += _derived_rows(summary, two_sets)
    lines += _built_lines(summary, two_sets)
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
                     f"{box['unstable_vertices']} unstable; smallest damping ratio of any "
                     f"pole of the {box['domain']} loop {box['worst_damping']:.3g} (nominal "
                     f"{box['nominal_damping']:.3g})")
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


LIGHT_DAMPING = 0.05
"""A pole pair less damped than this rings for more than about three cycles to 1/e:
the stability report names it beside the table, whatever the verdict."""


def lightly_damped_lines(poles: list[dict], period_s: float | None = None) -> list[str]:
    """One line per lightly damped (damping ratio below :data:`LIGHT_DAMPING`) or
    undamped oscillatory pole pair of a stability summary (``period_s``: a DSP's, whose
    ``re``/``im`` are ln(z)/T): where it is, how long it rings, what excites it, and
    whether the feedback sees it (O is outside the loop: its poles ring in the rate
    output and no margin measures them). A pole on the stability boundary within the
    verdict's tolerance is "undamped (marginal)", whatever the sign its rounding left."""
    import numpy as np

    from mesg.stability import pole_tolerance

    lines = []
    for p in poles:
        re, im, damping = p["re"], p["im"], p["damping"]
        if re is None or im is None or not im > 0 or p["exogenous"]:
            continue
        tolerance = float(pole_tolerance(np.array([complex(re, im)]), period_s)[0])
        marginal = abs(re) <= tolerance
        if not marginal and not 0 < damping < LIGHT_DAMPING:
            continue  # well damped, or unstable (the verdict says so)
        inputs = " and ".join(p["excited_by"])
        if p["hidden"]:
            where = "a hidden mode: no input or output of the loop shows it"
        elif p["block"] == "outer":
            where = ("in O, outside the feedback: it rings in the rate output"
                     + (f" after every change of {inputs}" if inputs else "")
                     + ", and no margin measures it")
        else:
            where = f"in the loop ({p['block']})"
        excited = "" if p["block"] == "outer" and not p["hidden"] else (
            f"; excited by {inputs}" if inputs else "; excited by no input")
        if marginal:
            lines.append(f"undamped (marginal): {p['frequency_hz']:.5g} Hz, does not decay; "
                         f"{where}{excited}")
            continue
        tau_ms = 1e3 / -re
        cycles = p["frequency_hz"] * tau_ms * 1e-3
        lines.append(f"lightly damped: {p['frequency_hz']:.5g} Hz, damping {damping:.3g}, "
                     f"decays as exp(-t/{tau_ms:.3g} ms) ({cycles:.3g} cycles); {where}"
                     f"{excited}")
    return lines


def _format_digital(summary: dict) -> str:
    lines = [f"verdict: {summary['verdict']} (digital, {summary['method']}, "
             f"{summary['sample_rate_hz']:g} Hz; largest |z| of a loop pole "
             f"{summary['max_abs_z']:.6f})",
             f"{'|z|':>10} {'arg z (deg)':>12} {'f_n (Hz)':>11} {'damping':>9}  block       "
             "flags   (f_n, damping: of s = ln(z)/T)"]
    for p in summary["poles"]:
        z = complex(p["z_re"], p["z_im"])
        flags = ["exogenous (case-angle integrator)"] if p["exogenous"] else \
            (["hidden"] if p["hidden"] else [])
        if p["note"]:
            flags.append(p["note"])
        f = "inf" if p["frequency_hz"] is None else f"{p['frequency_hz']:.5g}"
        lines.append(f"{abs(z):>10.6f} {math.degrees(math.atan2(z.imag, z.real)):>12.4f} "
                     f"{f:>11} {p['damping']:>9.4g}  {p['block']:<11} {'; '.join(flags)}")
    lines += lightly_damped_lines(summary["poles"], 1.0 / summary["sample_rate_hz"])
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
    if rows and "margins_note" in summary:
        return [summary["margins_note"], *_break_point_lines(
            {k: v for k, v in summary.items() if k != "margins_note"}, kind)]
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
            flags.append("excited by " + (" and ".join(p["excited_by"]) or "no input")
                         + " only" * bool(p["excited_by"]))
        if p["note"]:
            flags.append(p["note"])
        lines.append(f"{p['re']:>14.6g} {p['im']:>14.6g} {p['frequency_hz']:>11.5g} "
                     f"{p['damping']:>9.4g}  {p['block']:<11} {'; '.join(flags)}")
    lines += lightly_damped_lines(summary["poles"])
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
