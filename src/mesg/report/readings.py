"""One-paragraph readings of each figure, and the report's prose on defaults.

Every number quoted comes from the reproduction itself, and every conclusion is drawn
from the numbers of the parameter set actually used, so the text cannot drift from the
results. A paragraph whose claims come from an unstable loop states no conclusion: it
says which loops are unstable instead (:func:`readings`).

Axes: the figures draw axis x (a rate about x read on rate_out_y, the excitation
excite_x); on an anisotropic set each paragraph says so and quotes axis x's claims (the
``_x`` ids), the ``_y`` claims giving axis y (:meth:`Reproduction.axis_claim`), and its
conclusions rest on both axes' claims (:data:`EVIDENCE` names the isotropic ids). The
nutation's damping is quoted as :mod:`mesg.reproduction_design` names it: the free
rotor's nutation pole in the continuous loop, the DSP's mode apart.
"""

from __future__ import annotations

import math

import numpy as np

from mesg.claims import FLOOR_DB, NOT_EVIDENCE, at_floor
from mesg.loop import LoopOptions
from mesg.mismatch import MISMATCH_RANGE, SEED_ATTENUATION_10HZ_DB
from mesg.params import derived
from mesg.reproduction import (
    STIFFNESS_CASES,
    Reproduction,
    loop_label,
    seed_loop,
    stiffness_case,
)
from mesg.reproduction_design import mode_text
from mesg.reproduction_loops import AXIS
from mesg.response import rate_coupling_db
from mesg.seed import SEED, TABLE1, agrees

_SIMULATED = SEED["position_attenuation_1hz_simulated_db"].value
_MEASURED = SEED["position_attenuation_1hz_measured_db"].value
_PLAIN_K = stiffness_case(0.0).k

TITLES = {
    "fig4_rate_coupling": "Seed Fig. 4: cross-axis rate coupling",
    "fig6_position_coupling": "Seed Fig. 6: position coupling with and without D(s)",
    "fig8_outer_coupling": "Seed Fig. 8: the outer decoupler on the excitation path",
    "fig10_closed_loop": "Seed Fig. 10: closed loop under, proper and over compensation",
    "fig11_stiffness": "Seed Fig. 11: suspension stiffness",
    "scale_factor": "Scale factor in both formulations (seed §2.1)",
    "pole_map": "Closed-loop poles of every configuration",
    "mismatch": f"Which imperfection gives the seed's {_SIMULATED:g} / {_MEASURED:g} dB?",
    "digital_floor": "The decoupling floor of the DSP",
    "max_excitation": "How large may the verification excitation be?",
    "robust_design": "Why mesg's default D is not the seed's",
}

# The claims each paragraph draws its conclusions from (isotropic ids; on an anisotropic
# set both axes' claims, _evidence).
EVIDENCE = {
    "fig4_rate_coupling": [f"coupling_1hz_db_{c}_{m}" for c in ("plain", "kc_only", "inner",
                                                                 "full")
                           for m in ("paper", "rigid_body")],
    "fig6_position_coupling": ["position_attenuation_1hz_db"],
    "fig8_outer_coupling": ["outer_attenuation_10hz_db"],
    "fig10_closed_loop": ["closed_loop_flatness_db", "resonance_peak_db_c1",
                          "resonance_peak_db_c2", "resonance_peak_db_c3"],
    "fig11_stiffness": ["stiffness_increase_pct"],
    "scale_factor": ["scale_factor_mv_per_dps"],
    "pole_map": [],
    "mismatch": ["position_attenuation_1hz_db"],
    "digital_floor": ["digital_position_attenuation_1hz_db",
                      "digital_position_attenuation_10hz_db",
                      "digital_coupling_1hz_db_full_paper"],
    "max_excitation": ["max_excitation_10hz_mv"],
    # The design comparison names each loop's verdict itself (_robust_design).
    "robust_design": [],
}


def _evidence(rep: Reproduction, name: str) -> list:
    """The claims paragraph ``name`` rests on: :data:`EVIDENCE`'s, each for every axis it
    is made for."""
    return [rep.axis_claim(claim_id, axis) for claim_id in EVIDENCE[name]
            for axis in rep.claim_axes]


def _c(rep: Reproduction, claim_id: str):
    """Axis x's claim ``claim_id`` (its isotropic id): what the figures draw."""
    return rep.axis_claim(claim_id, "x")


def _drawn(rep: Reproduction, what: str) -> str:
    """On an anisotropic set, the opening that says the paragraph is axis x's."""
    if rep.params.isotropic:
        return ""
    return f"For {what} (axis x, as drawn; the claims ending _y give axis y): "


def _v(rep: Reproduction, claim_id: str, digits: str = ".1f") -> str:
    """Axis x's claim's value as the text quotes it; a figure in dB at the floating-point
    floor as its bound (the number itself is rounding noise)."""
    claim = _c(rep, claim_id)
    if claim.floor_bound_db is not None:
        return _floor_text(claim.value)
    return format(claim.value, digits)


def _floor_text(value_db: float) -> str:
    return f"≤ −{FLOOR_DB:.0f}" if value_db < 0 else f"≥ {FLOOR_DB:.0f}"


def _at(rep: Reproduction, options: LoopOptions, f_hz: float) -> float:
    frf = rep.response(options)
    return float(np.interp(math.log(f_hz), np.log(frf.frequency_hz), rate_coupling_db(frf)))


def _guarded(rep: Reproduction, name: str, text: str) -> str:
    """``text``, unless a claim it rests on is not evidence."""
    bad = [c for c in _evidence(rep, name) if not c.evidence]
    if not bad:
        return text
    return (f"{NOT_EVIDENCE}: on these parameters the loops behind "
            + ", ".join(c.id for c in bad) + " are unstable ("
            + "; ".join(dict.fromkeys(s.describe() for c in bad for s in c.stability
                                      if s.unstable))
            + "), so their curves have no steady state and no conclusion is drawn from them.")


def _fig4(rep: Reproduction) -> str:
    slope = _at(rep, seed_loop("stiffness"), 10.0) - _at(rep, seed_loop("stiffness"), 1.0)
    full_paper = _c(rep, "coupling_1hz_db_full_paper").value
    inner_rb = _c(rep, "coupling_1hz_db_inner_rigid_body").value
    full_rb = _c(rep, "coupling_1hz_db_full_rigid_body").value
    d_alone = (_c(rep, "coupling_1hz_db_inner_paper").value
               - _c(rep, "coupling_1hz_db_kc_only_paper").value)
    text = _drawn(rep, "a rate about x") + (
            "With stiffness compensation and no decoupling (the seed's curve) the rate "
            f"coupling at 1 Hz is {_v(rep, 'coupling_1hz_db_kc_only_paper')} dB (paper "
            f"formulation) and {_v(rep, 'coupling_1hz_db_kc_only_rigid_body')} dB (rigid "
            f"body), changing by {slope:+.1f} dB from 1 to 10 Hz (paper); without any "
            f"compensation (plain, k = {_PLAIN_K:g}) it is "
            f"{_v(rep, 'coupling_1hz_db_plain_paper')} and "
            f"{_v(rep, 'coupling_1hz_db_plain_rigid_body')} dB. D(s) alone moves it by "
            f"{d_alone:+.1f} dB (paper). ")
    if at_floor(full_paper):
        text += ("With the seed's O(s) the paper formulation is decoupled exactly (Eq. 10): "
                 f"the curve is the floating-point floor ({_floor_text(full_paper)} dB), not "
                 "the "
                 f"seed's Simulink {SEED['coupling_full_abstract_db'].value:g} dB (abstract) "
                 f"or {SEED['coupling_full_conclusion_db'].value:g} dB (conclusion). ")
    else:
        text += f"With the seed's O(s) the paper formulation reaches {full_paper:.0f} dB. "
    text += (f"On the rigid body the seed's O(s) leaves {full_rb:.1f} dB against "
             f"{inner_rb:.1f} dB with D alone")
    if abs(full_rb - inner_rb) < 3.0:
        text += (" — almost nothing removed, which matches the seed's experimental 'no "
                 "obvious improvement'")
    rigid = _c(rep, "coupling_1hz_db_full_rigid_body_rigid_outer")
    return text + (f"; the rigid-body O(s) gives "
                   f"{_v(rep, 'coupling_1hz_db_full_rigid_body_rigid_outer', '.0f')} dB, and "
                   "its loop "
                   f"is {rigid.verdict} (undamped poles at the nutation frequency).")


def _fig6(rep: Reproduction) -> str:
    i1 = rep.response(seed_loop("stiffness"))
    curve = np.abs(i1.path("excite_x", "pos_y"))
    peak_hz = float(i1.frequency_hz[int(np.argmax(curve))])
    nutation = derived(rep.params).nutation_hz
    text = _drawn(rep, "an x excitation") + (
            "Without D(s) an x excitation moves the y position through the gyroscopic "
            "coupling, " + ("with a peak near the nutation frequency" if abs(
                peak_hz / nutation - 1.0) < 0.2 else f"with a peak at {peak_hz:.0f} Hz "
                f"(nutation {nutation:.0f} Hz)") + "; with D(s) built from the true parameters ")
    attenuation = _c(rep, "position_attenuation_1hz_db").value
    if at_floor(attenuation):
        return text + ("the y position does not move at all (Eq. 12): the I2 curve is rounding "
                       f"noise, an attenuation of {_floor_text(attenuation)} dB at 1 Hz. The "
                       "seed's "
                       f"{_SIMULATED:g} dB (simulated) and {_MEASURED:g} dB (measured) "
                       "therefore measure imperfections, studied in the mismatch figure.")
    return text + (f"the attenuation is {attenuation:.0f} dB at 1 Hz (the seed's "
                   f"{_SIMULATED:g} dB simulated, {_MEASURED:g} dB measured); the mismatch "
                   "figure studies imperfections on top of it.")


def _fig11(rep: Reproduction) -> str:
    design, seed = rep.design, SEED["stiffness_increase_pct"].value
    text = _drawn(rep, "the x channel") + (
            "The suspension stiffness |Ks Ka Kv Gc - (1 - k) Kn| rises by "
            f"{_v(rep, 'stiffness_increase_pct')} % from no to proper compensation at "
            f"{design.reference_hz:.3g} Hz")
    if not design.designed:
        return text + (f" with the parameter file's explicit Gc(s) (the seed's figure is "
                       f"{seed:g} %).")
    spec = rep.params.controller.stiffness_increase_pct
    target = f"the seed's {seed:g} %" if spec == seed else \
        f"{spec:g} % (the seed's figure is {seed:g} %)"
    return text + (f": the controller was designed to meet {target}, which needs a loop "
                   f"stiffness of {design.stiffness_ratio:.2f} Kn.")


def _fig8(rep: Reproduction) -> str:
    value = _c(rep, "outer_attenuation_10hz_db").value
    exact = abs(value) < 0.01
    text = _drawn(rep, "an x excitation") + ("With D(s) in the loop an x excitation produces "
                                             "a y drive D21 Gc e_x. ")
    if exact:
        text += ("The seed's O(s) maps the drive pair (1, -b/a) Ka Gc e_x to (0, -b/a) Ka Gc "
                 "e_x: it removes the x output and leaves the y output exactly as it was, so "
                 "O1 and O2 coincide ")
    else:
        text += "O1 and O2 differ "
    return text + (f"({abs(value) if exact else value:.2f} dB at 10 Hz against the seed's "
                   f"{SEED['outer_attenuation_10hz_db'].value:g} dB). The seed's figure calls "
                   "the y output the coupling axis; in its "
                   "own §2.3 convention the direct (x) axis is the coupling loop, and that one "
                   "O(s) removes.")


def _fig10(rep: Reproduction) -> str:
    flat = _c(rep, "closed_loop_flatness_db").value
    peaks = {n: _c(rep, f"resonance_peak_db_{n}").value for n in ("c1", "c2", "c3")}
    text = _drawn(rep, "excite_x -> pos_x") + (
            f"Proper compensation (C2) stays within {flat:.2f} dB of 0 dB from 10 to 100 Hz"
            + (", as the seed shows" if flat < 0.5 else ", not flat as in the seed")
            + f". Peaks: C1 {peaks['c1']:.2f} dB, C2 {peaks['c2']:.2f} dB, C3 "
            f"{peaks['c3']:.2f} dB. ")
    if min(peaks, key=peaks.get) == "c2":
        return text + "Proper compensation has the smallest peak, as the seed says."
    return text + ("The seed's 'smallest peak with proper compensation' is not reproduced "
                   "with mesg's lag-lead (it depends on the seed's unpublished controller).")


def _pole_map(rep: Reproduction) -> str:
    by_verdict: dict[str, list[str]] = {}
    for options, report in rep.stability.items():
        by_verdict.setdefault(report.verdict, []).append(loop_label(options))
    text = "Verdicts from every pole of the interconnection: " + "; ".join(
        f"{verdict}: {', '.join(keys)}" for verdict, keys in sorted(by_verdict.items())) + ". "
    nutation = [p for p in rep.stability_report(seed_loop("inner")).poles
                if p.note == "rotor nutation"]
    if nutation:
        sampled = rep.design_comparison.rows["seed"].nutation_digital
        fs_khz = rep.params.electronics.sample_rate_hz / 1e3
        text += ("D(s) cancels the rotor's nutation and precession modes; they stay in the "
                 "continuous loop with the free rotor's own poles (nutation: "
                 f"{mode_text(nutation[0].value)}), hidden from the inputs they are "
                 "cancelled for, so only the poles of the whole interconnection show them"
                 + (f"; in the {fs_khz:g} kHz DSP (rigid body, s = ln z / T) the nutation "
                    f"mode moves to {mode_text(sampled)}" if np.isfinite(sampled) else "")
                 + ". ")
    return text + ("The paper formulation's two poles at 0 are the case-angle integrator of "
                   "-Omega/s, driven by the input alone.")


def _mismatch(rep: Reproduction) -> str:
    low, high = MISMATCH_RANGE
    d_params = [r for r in rep.mismatch if r.parameter in ("Je", "C", "H", "lambda")]
    hypotheses = [h for r in rep.mismatch for h in r.hypotheses]
    stable = [h for h in hypotheses if h.stable]
    excluded = [h for h in hypotheses if not h.stable]
    text = _drawn(rep, "excite_x -> pos_y") + (
            f"One nominal parameter mis-estimated at a time, {100 * low:+.0f} % to "
            f"{100 * high:+.0f} %; solid curves are stable loops. ")
    minima = [r.stable_minimum_db for r in d_params if math.isfinite(r.stable_minimum_db)]
    if minima and not any(h.stable for r in d_params for h in r.hypotheses):
        text += (f"Mismatching D(s) alone (Je, C, H, lambda) leaves at least {min(minima):.0f}"
                 " dB of attenuation at 1 Hz in every stable loop. ")
    if stable:
        text += ("The seed's 1 Hz figures come from stable loops with " + ", ".join(
            f"{h.label} ({h.target}; {h.attenuation_10hz_db:.1f} dB at 10 Hz)" for h in stable)
            + ". ")
        if {h.parameter for h in stable} <= {"Kn", "Ks"}:
            text += "Only the stiffness compensation's error (a residual spring) gets there. "
    else:
        text += "No stable single-parameter error gives the seed's 1 Hz figures. "
    if excluded:
        text += ("Excluded (" + NOT_EVIDENCE + "): "
                 + ", ".join(f"{h.label} ({h.target})" for h in excluded) + ". ")
    both = [h.label for h in hypotheses if h.fits_both]
    return text + (f"Fitting both the 1 Hz figure and the measured {SEED_ATTENUATION_10HZ_DB}"
                   " dB at 10 Hz: " + (", ".join(both) if both else
                                       "no stable single-parameter hypothesis") + ".")


def _digital(rep: Reproduction) -> str:
    floor, labels = rep.digital_floor, rep.digital_labels
    att1 = _c(rep, "digital_position_attenuation_1hz_db").value
    att10 = _c(rep, "digital_position_attenuation_10hz_db").value
    text = _drawn(rep, "excite_x and a rate about x") + (
            f"In the DSP, with {labels['tustin']}, D(s) attenuates the position coupling by "
            f"{att1:.1f} dB at 1 Hz and {att10:.1f} dB at 10 Hz"
            + (f", above the seed's {_SIMULATED:g} / {_MEASURED:g} / "
               f"{SEED_ATTENUATION_10HZ_DB:g} dB, so digitisation alone does not explain them"
               if att1 > _SIMULATED + 1 and att10 > SEED_ATTENUATION_10HZ_DB + 1 else "")
            + ". ")
    rates = [f"{labels[n]}: "
             f"{float(np.interp(0.0, np.log(floor.frequency_hz), floor.rate_db[n])):.0f} dB"
             for n in ("tustin_plain", "tustin", "tustin_nutation")
             if n in floor.rate_db and floor.stability[n]["full"].stable]
    if rates:
        text += ("The full loop's exact rate decoupling becomes a floor at 1 Hz that the "
                 "prewarp choice sets: " + "; ".join(rates) + ". ")
    unstable = [labels[n] for n, verdict in rep.digital_verdicts.items() if verdict != "stable"]
    if unstable:
        worst = "; ".join(floor.stability[n]["inner"].describe()
                          for n, verdict in rep.digital_verdicts.items() if verdict != "stable")
        text += ("With " + " and ".join(unstable) + f" the DSP inner loop is unstable ({worst})"
                 f": their curves are drawn faint and labelled {NOT_EVIDENCE}. ")
    return text + f"Tustin is mesg's default; its inner loop is {rep.digital_verdicts['tustin']}."


def _segments(frequency_hz: np.ndarray, labels: tuple[str, ...]) -> str:
    """"the stiffness path from 0.1 to 350 Hz, the controller path from 361 to 2000 Hz"."""
    parts, start = [], 0
    for i in range(1, len(labels) + 1):
        if i == len(labels) or labels[i] != labels[start]:
            parts.append(f"the {labels[start]} path from {frequency_hz[start]:.3g} to "
                         f"{frequency_hz[i - 1]:.3g} Hz")
            start = i
    return ", ".join(parts)


def _max_excitation(rep: Reproduction) -> str:
    claim = _c(rep, "max_excitation_10hz_mv")
    limit = rep.excitation
    return _drawn(rep, "excite_x") + (
            f"The steady-state DAC command per volt of excitation sets the largest sine that "
            f"does not clip: {claim.value:.0f} mV at 10 Hz. The path with the larger share "
            f"of the DAC command is {_segments(limit.frequency_hz, limit.limiting_path)}. "
            f"At 10 Hz: {claim.note}.")


def _robust_design(rep: Reproduction) -> str:
    """The seed's D beside the damped D. Each loop's own verdict is the finding here, so
    an unstable one is named as such (not the whole paragraph withheld), margins are
    quoted only for a stable loop, and whether they meet the specifications is said."""
    rows = rep.design_comparison.rows
    spec = rep.params.controller
    text = []
    for inner, label in (("seed", "With the seed's D"), ("damped", "With the damped D")):
        row = rows[inner]
        if not row.status.stable:
            text.append(f"{label} the DSP loop is {row.status.verdict} "
                        f"({row.status.describe()}): it has no margins; "
                        f"{row.unstable_corners} of the {row.corners} corners of the default "
                        "parameter box are unstable.")
            continue
        meets = (min(row.down, row.up) >= spec.min_gain_margin_db
                 and row.pm >= spec.min_phase_margin_deg)
        text.append(
            f"{label} the DSP loop tolerates a gain decrease of {row.down:.2f} dB and an "
            f"increase of {row.up:.2f} dB at the torquer command, has {row.pm:.1f} deg of "
            f"phase margin there ({'meeting' if meets else 'missing'} the specifications), "
            f"and {row.unstable_corners} of the {row.corners} corners of the default "
            "parameter box are unstable.")
    text.append(f"The specifications are {spec.min_gain_margin_db:g} dB both ways and "
                f"{spec.min_phase_margin_deg:g} deg at every break point.")
    if all(row.status.stable for row in rows.values()):
        cost = (_c(rep, "design_position_coupling_100hz_db_damped").value
                - _c(rep, "design_position_coupling_100hz_db_seed").value)
        text.append(_return_difference(rep) + f"at a cost of {cost:+.1f} dB of position "
                    "coupling at 100 Hz in the DSP"
                    + ("" if rep.params.isotropic else " (axis x, excite_x -> pos_y)") + ".")
    else:
        text.append(f"The two are not compared further: one of them is unstable ({NOT_EVIDENCE}).")
    return " ".join(text) + (" The reproduction's other figures use the seed's D and O, as "
                             "the seed does.")


def _return_difference(rep: Reproduction) -> str:
    """What the return-difference curves show, from their minima."""
    comparison = rep.design_comparison
    curves = comparison.return_difference
    if not curves:
        return ("The return difference per whirl mode is not defined for an anisotropic set; "
                "the damping comes ")
    f = comparison.frequency_hz

    def smallest(inner: str) -> tuple[float, float]:
        values = np.minimum(curves[inner, "forward"], curves[inner, "backward"])
        i = int(np.argmin(values))
        return float(values[i]), float(f[i])

    (seed_min, seed_f), (damped_min, _) = smallest("seed"), smallest("damped")
    nutation = derived(rep.params).nutation_hz
    near = abs(seed_f / nutation - 1.0) < 0.2
    text = ("The seed's D cancels the nutation, so the return difference |1 + L| dips "
            + ("there" if near else f"at {seed_f:.0f} Hz (nutation {nutation:.0f} Hz)")
            + f" to {seed_min:.2g}" + (", a fraction of 1" if seed_min < 1.0 else "") + "; ")
    if damped_min > seed_min:
        return text + f"damping placed inside D lifts it to {damped_min:.2g}, "
    return text + f"damping placed inside D does not lift it ({damped_min:.2g}), "


def readings(rep: Reproduction) -> dict[str, str]:
    """A paragraph per figure name of :data:`mesg.figures.FIGURE_NAMES`."""
    d = derived(rep.params)
    sf = _c(rep, "scale_factor_mv_per_dps")
    x = AXIS["x"]  # the figure's rate_x, rebalanced by the y torquer
    y = "" if rep.params.isotropic else "_y"
    paragraphs = {
        "fig4_rate_coupling": _fig4(rep),
        "fig6_position_coupling": _fig6(rep),
        "fig8_outer_coupling": _fig8(rep),
        "fig10_closed_loop": _fig10(rep),
        "fig11_stiffness": _fig11(rep),
        "scale_factor": _drawn(rep, "a rate about x") + (
            f"The rigid body's scale factor is {sf.value:.2f} mV/(°/s) at "
            f"{rep.response(seed_loop('stiffness', 'rigid-body')).frequency_hz[0]:g} Hz against "
            "H/Kv_y = "
            f"{d.scale_factor_mv_per_dps[x.torquer]:.2f} (the y torquer rebalances a rate "
            "about x). The paper formulation's -Omega/s feeds the "
            f"case rate through the lambda term too, so its scale factor rises as lambda{y}/s "
            f"below C{y}/(2 pi Jz) = {d.precession_corner_hz[x.torquer]:.2f} Hz: an artefact "
            "of the block form, not physics."),
        "pole_map": _pole_map(rep),
        "mismatch": _mismatch(rep),
        "digital_floor": _digital(rep),
        "max_excitation": _max_excitation(rep),
        "robust_design": _robust_design(rep),
    }
    return {name: _guarded(rep, name, text) for name, text in paragraphs.items()}


def _by_verdict(verdicts: dict[str, str]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for name, verdict in verdicts.items():
        out.setdefault(verdict, []).append(name)
    return out


def defaults_text(rep: Reproduction) -> list[tuple[str, str]]:
    """The defaults the seed leaves out, as (name, text), from the parameters used."""
    design, e = rep.design, rep.params.electronics
    fs = e.sample_rate_hz
    lag_deg = math.degrees(2 * math.pi * design.crossover_hz * e.loop_delay_s)
    if design.designed:
        controller = (
            "The seed says only 'a lag-lead'. mesg designs one on the decoupled axis Kv Ka Ks "
            "Gc/(Je s^2 + C s): the mid-band gain meets the "
            f"{design.stiffness_increase_pct:.1f} % stiffness increase at "
            f"{design.reference_hz:.4g} Hz, a lead of ratio {design.lead_ratio:g} is centred "
            f"on the resulting {design.crossover_hz:.4g} Hz crossover, a lag (zero "
            f"{design.lag_zero_hz:g} Hz, boost {design.lag_ratio:g}) adds low-frequency "
            "stiffness.")
    else:
        controller = "An explicit Gc(s) from the parameter file (no design)."
    verdicts = rep.digital_verdicts
    rng = _c(rep, "measuring_range_digital_dps")
    seed_range, seed_lag = SEED["range_dps"].value, SEED["lag_at_crossover_deg"].value
    if not rng.evidence:
        dac = f"; the simulated range comes from an unstable DSP loop ({NOT_EVIDENCE})."
    elif not math.isfinite(rng.value):
        dac = f"; no simulated range ({rng.note})."
    elif agrees(rng.value, seed_range, 5e-3):
        dac = f": the value that reproduces the seed's ±{seed_range:g} °/s range."
    else:
        dac = f"; the simulated range is {rng.value:.1f} °/s against the seed's ±{seed_range:g}."
    if not rep.params.isotropic:
        other = rep.axis_claim("measuring_range_digital_dps", "y")
        dac = dac[:-1] + (f" (axis x, a rate about x on the y DAC; axis y: {other.value:.1f} "
                          "°/s).")
    cases = ", ".join(f"{case.k:g}" for case in STIFFNESS_CASES)
    return [
        ("Controller Gc(s)", controller),
        ("Decouplers", "The seed's D(s) (Eq. 7) and O(s) (Eq. 9) throughout, whatever "
         "mesg's default decouplers are."),
        ("Discretisation", "Tustin prewarped at the crossover for Gc, D and O (mesg's "
         "default). The DSP inner loop is " + "; ".join(
             f"{verdict} with " + ", ".join(rep.digital_labels[n] for n in names)
             for verdict, names in _by_verdict(verdicts).items()) + "."),
        ("Sampling delay", f"Half a sample of zero-order hold plus {e.compute_delay_samples:g}"
         f" sample of computation ({1e6 * e.loop_delay_s:.1f} µs at {fs / 1e3:g} kHz): "
         f"{lag_deg:.0f}° of lag at the crossover, "
         + ("above" if lag_deg >= seed_lag else "below") + f" the at least {seed_lag:g}° the "
         "seed group reported."),
        ("DAC limit", f"±{e.dac_limit_v:g} V at the controller output" + dac),
        ("C1/C2/C3", f"k = {cases}: none, proper and double stiffness compensation."),
        ("Coupling", "The cross-axis-to-sensing ratio of the rate output for a rate about x "
         "(axis x: rate_x -> rate_out_x over rate_x -> rate_out_y)"
         + ("." if rep.params.isotropic else
            "; axis y's claims (ids ending _y) are the mirror, rate_y -> rate_out_y over "
            "rate_y -> rate_out_x.")),
        ("Mismatch study", "One nominal parameter mis-estimated at a time in Kc and D, "
         f"{100 * MISMATCH_RANGE[0]:+.0f} % to {100 * MISMATCH_RANGE[1]:+.0f} %, with Gc "
         "kept from the true set; a hypothesis counts only when its loops are stable, "
         "continuous and in the DSP."),
    ]


def _sci(x: float, digits: int) -> str:
    """1.797e-9 rather than 1.797e-09."""
    mantissa, exponent = f"{x:.{digits}e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def _seed_range(h: float) -> float:
    """The seed's measuring range from Table 1 with angular momentum ``h``, deg/s."""
    return (TABLE1["Ka"].value * 1.25 * TABLE1["Kv"].value / h) / (math.pi / 180)


_TABLE1_H = TABLE1["Jz"].value * TABLE1["spin_rpm"].value * 2 * math.pi / 60
_RANGE_FROM = ("the rounded value" if abs(_seed_range(SEED["H"].value) - SEED["range_dps"].value)
               < abs(_seed_range(_TABLE1_H) - SEED["range_dps"].value) else "Jz omega")
# Facts about the seed itself (true whatever parameters are used), from mesg.seed; the
# 1.25 V DAC limit is the one inferred from the seed's range (DESIGN §1).
INCONSISTENCIES = [
    "Eq. 2's second line reads V_x for V_y.",
    "Eq. 4 and Eq. 10 lack the amplifier gain Ka that Eq. 8 carries (mesg's drive is after "
    "the amplifier everywhere).",
    "'I_e' in §2.2 stands for J_e.",
    f"Table 1 rounds H = Jz omega = {_sci(_TABLE1_H, 3)} to {_sci(SEED['H'].value, 2)}; the "
    f"±{SEED['range_dps'].value:g} °/s range follows from {_RANGE_FROM}.",
    f"The abstract ({SEED['coupling_kc_only_abstract_db'].value:g} → "
    f"{SEED['coupling_full_abstract_db'].value:g} dB) and the conclusion "
    f"({SEED['coupling_kc_only_conclusion_db'].value:g} → "
    f"{SEED['coupling_full_conclusion_db'].value:g} dB) give different coupling figures at "
    "1 Hz for the same claim.",
    "Fig. 8 names the y output the coupling axis of an x excitation, while §2.3 calls the "
    "direct axis the coupling loop.",
]
