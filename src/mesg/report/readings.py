"""One-paragraph readings of each figure, and the report's fixed prose.

Every number quoted comes from the reproduction itself, so the text cannot drift from
the results.
"""

from __future__ import annotations

from mesg.reproduction import Reproduction

TITLES = {
    "fig4_rate_coupling": "Seed Fig. 4: cross-axis rate coupling",
    "fig6_position_coupling": "Seed Fig. 6: position coupling with and without D(s)",
    "fig8_outer_coupling": "Seed Fig. 8: the outer decoupler on the excitation path",
    "fig10_closed_loop": "Seed Fig. 10: closed loop under, proper and over compensation",
    "fig11_stiffness": "Seed Fig. 11: suspension stiffness",
    "scale_factor": "Scale factor in both formulations (seed §2.1)",
    "pole_map": "Closed-loop poles of every configuration",
    "mismatch": "Which imperfection gives the seed's 16.85 / 14.36 dB?",
    "digital_floor": "The decoupling floor of the 20 kHz DSP",
    "max_excitation": "How large may the verification excitation be?",
}


def _v(rep: Reproduction, claim_id: str, digits: str = ".1f") -> str:
    return format(rep.claim(claim_id).value, digits)


def readings(rep: Reproduction) -> dict[str, str]:
    """A paragraph per figure name of :data:`mesg.plots.FIGURES`."""
    found = {r.parameter: r.at_seed for r in rep.mismatch}
    reached = ", ".join(f"{p} over-estimated by {100 * at['simulated']:.0f} % "
                        f"({100 * at['measured']:.0f} % for 14.36 dB)"
                        for p, at in found.items() if at["simulated"] is not None)
    unreached = ", ".join(p for p, at in found.items() if at["simulated"] is None)
    nutation = [p for p in rep.stability["inner/paper"].poles if p.note == "rotor nutation"]
    d_floor = min(float(r.attenuation_db.min()) for r in rep.mismatch
                  if r.parameter in ("Je", "C", "H", "lambda"))
    return {
        "fig4_rate_coupling": (
            "Without decoupling the rate coupling at 1 Hz is "
            f"{_v(rep, 'coupling_1hz_db_plain_paper')} dB (paper formulation) and "
            f"{_v(rep, 'coupling_1hz_db_plain_rigid_body')} dB (rigid body), rising 20 dB per "
            "decade as Eq. 6 predicts. D(s) alone changes little. With the seed's O(s) the "
            "paper formulation is decoupled exactly (Eq. 10): the curve is the floating-point "
            f"floor ({_v(rep, 'coupling_1hz_db_full_paper', '.0f')} dB), not the seed's "
            "Simulink -102 dB (abstract) or -146 dB (conclusion). On the rigid body the seed's "
            f"O(s) leaves {_v(rep, 'coupling_1hz_db_full_rigid_body')} dB — almost nothing "
            "removed, which matches the seed's experimental 'no obvious improvement'; the "
            "rigid-body O(s) decouples it exactly, at the price of undamped poles at the "
            "nutation frequency."),
        "fig6_position_coupling": (
            "Without D(s) an x excitation moves the y position through the gyroscopic "
            "coupling, with a peak near the nutation frequency; with D(s) built from the true "
            "parameters the y position does not move at all (Eq. 12): the I2 curve is "
            f"rounding noise, an attenuation of {_v(rep, 'position_attenuation_1hz_db', '.0f')}"
            " dB at 1 Hz. The seed's 16.85 dB (simulated) and 14.36 dB (measured) therefore "
            "measure imperfections, studied in the last figure."),
        "fig8_outer_coupling": (
            "With D(s) in the loop an x excitation produces a y drive D21 Gc e_x. The seed's "
            "O(s) maps the drive pair (1, -b/a) Ka Gc e_x to (0, -b/a) Ka Gc e_x: it removes "
            "the x output and leaves the y output exactly as it was, so O1 and O2 coincide "
            f"({_v(rep, 'outer_attenuation_10hz_db')} dB at 10 Hz against the seed's 6.3 dB). "
            "The seed's figure calls the y output the coupling axis; in its own §2.3 "
            "convention the direct (x) axis is the coupling loop, and that one O(s) removes."),
        "fig10_closed_loop": (
            "Proper compensation (C2) is flat within "
            f"{_v(rep, 'closed_loop_flatness_db', '.2f')} dB from 10 to 100 Hz, as the seed "
            "shows; no compensation (C1) and double compensation (C3) deviate. Peaks: "
            f"C1 {_v(rep, 'resonance_peak_db_c1', '.2f')} dB, C2 "
            f"{_v(rep, 'resonance_peak_db_c2', '.2f')} dB, C3 "
            f"{_v(rep, 'resonance_peak_db_c3', '.2f')} dB. The seed's 'smallest peak with "
            "proper compensation' depends on its unpublished controller: with ours, extra "
            "positive spring keeps lowering the peak."),
        "fig11_stiffness": (
            "The suspension stiffness |Ks Ka Kv Gc - (1 - k) Kn| rises by "
            f"{_v(rep, 'stiffness_increase_pct')} % from no to proper compensation at "
            f"{rep.design.reference_hz:.3g} Hz: the controller was designed to meet the "
            "seed's 30.3 %, which needs a loop stiffness of "
            f"{rep.design.stiffness_ratio:.2f} Kn."),
        "scale_factor": (
            "The rigid body's scale factor is flat at H/Kv = "
            f"{_v(rep, 'scale_factor_mv_per_dps', '.2f')} mV/(°/s) down to DC. The paper "
            "formulation's -Omega/s feeds the case rate through the lambda term too, so its "
            "scale factor rises as lambda/s below C/(2 pi Jz) ≈ "
            f"{rep.params.rotor.C[0] / (2 * 3.141592653589793 * rep.params.rotor.Jz):.1f} Hz:"
            " an artefact of the block form, not physics."),
        "pole_map": (
            "Every configuration is stable with proper compensation. D(s) cancels the rotor's "
            "nutation and precession modes; they stay in the loop (nutation at "
            f"{nutation[0].frequency_hz:.1f} Hz, damping ratio {nutation[0].damping:.4f}) and "
            "are hidden from every input in the paper formulation and from the excitation in "
            "the rigid body, so only the poles of the whole interconnection show them. The "
            "paper formulation's two poles at 0 are the case-angle integrator of -Omega/s, "
            "driven by the input alone."),
        "mismatch": (
            "Mismatching one parameter of D(s) (Je, C, H, lambda) by as much as +1000 % "
            f"still leaves at least {d_floor:.0f} dB of attenuation at 1 Hz: D's errors are "
            "suppressed by the loop gain, which is very large at 1 Hz. The seed's figures are "
            "reached "
            f"only through the stiffness compensation: {reached or 'none'}"
            f"{'; not by ' + unreached if unreached else ''}. A residual spring, not D(s), "
            "limits the measured position decoupling in the continuous model; the digital "
            "implementation is the other candidate (next figure)."),
        "digital_floor": (
            "In the DSP the exact decouplings become finite floors: D(s) still attenuates "
            f"the position coupling by {_v(rep, 'digital_position_attenuation_1hz_db')} dB "
            f"at 1 Hz and {_v(rep, 'digital_position_attenuation_10hz_db')} dB at 10 Hz "
            "(Tustin), falling 20 dB per decade — far above the seed's 16.85 / 14.36 / "
            "8.58 dB, so digitisation alone does not explain them either. The full loop's "
            f"rate coupling becomes {_v(rep, 'digital_coupling_1hz_db_full_paper')} dB at "
            "1 Hz, of the order of the seed's Simulink -102 dB. Zero-order-hold and matched "
            "discretisation of D(s) leave its zeros off the rotor's nutation poles, and the "
            "hidden nutation mode then grows: the inner loop is "
            f"{rep.digital_verdicts['zoh']} with zoh and {rep.digital_verdicts['matched']} "
            "with matched, stable with Tustin, which is why Tustin is mesg's default."),
        "max_excitation": (
            "The steady-state DAC command per volt of excitation sets the largest sine that "
            f"does not clip: {_v(rep, 'max_excitation_10hz_mv', '.0f')} mV at 10 Hz with "
            "mesg's lag-lead, falling towards the crossover where the controller's gain "
            "is highest. The seed's 10 mV limit is two orders of magnitude lower: its own "
            "controller must have had far more gain at the DAC (it is not given), so the "
            "figure is a property of that design, not of the rotor."),
    }


DEFAULTS_TEXT = [
    ("Controller Gc(s)", "The seed says only 'a lag-lead'. mesg designs one on the decoupled "
     "axis Kv Ka Ks Gc/(Je s^2 + C s): the mid-band gain meets the 30.3 % stiffness increase "
     "at the reference frequency, a lead of ratio 10 is centred on the resulting crossover, "
     "a lag (zero 2 Hz, boost 10) adds low-frequency stiffness."),
    ("Discretisation", "Tustin prewarped at the crossover for Gc, D and O: stable in every "
     "configuration, where zero-order hold and matched pole-zero destabilise the inner "
     "loop's hidden nutation mode."),
    ("Sampling delay", "Half a sample of zero-order hold plus 0.25 sample of computation "
     "(37.5 µs at 20 kHz): 17° of lag at the crossover, above the at least 15° the seed "
     "group reported."),
    ("DAC limit", "±1.25 V at the controller output: the value that reproduces the seed's "
     "±196.1 °/s range."),
    ("C1/C2/C3", "k = 0, 1, 2: none, proper and double stiffness compensation."),
    ("Coupling", "The cross-axis-to-sensing ratio of the rate output for a rate about x."),
    ("Mismatch study", "One nominal parameter over-estimated at a time in Kc and D, with Gc "
     "kept from the true set."),
]

INCONSISTENCIES = [
    "Eq. 2's second line reads V_x for V_y.",
    "Eq. 4 and Eq. 10 lack the amplifier gain Ka that Eq. 8 carries (mesg's drive is after "
    "the amplifier everywhere).",
    "'I_e' in §2.2 stands for J_e.",
    "Table 1 rounds H = Jz omega = 1.797e-9 to 1.80e-9; the ±196.1 °/s range follows from "
    "the rounded value.",
    "The abstract (-56.2 → -102 dB) and the conclusion (-90.24 → -146 dB) give different "
    "coupling figures at 1 Hz for the same claim.",
    "Fig. 8 names the y output the coupling axis of an x excitation, while §2.3 calls the "
    "direct axis the coupling loop.",
]
