"""The seed paper's analysis, rebuilt: every number it states beside ours.

:func:`reproduce` runs the analyses behind the seed's figures and claims on one
parameter set (Table 1 by default) and returns a :class:`Reproduction`: the claims
(seed value, ours, where in the seed, which rotor model, why they differ, and the
stability of the loops each came from), the frequency responses behind each figure, the
stability of every configuration, the mismatch study and the DSP's decoupling floor.
Rendering (figures, report files) lives in :mod:`mesg.plots` and :mod:`mesg.report`;
this module only computes.

Choices the seed leaves open, made here and stated in the claims' notes:

* The seed's D (Eq. 7) and O (Eq. 9) are used throughout (``inner="seed"``,
  ``outer="paper"``), whatever mesg's default decouplers are.
* "No decoupling" in the seed's Fig. 4 has accurate stiffness compensation (its
  §2.3; Eq. 4 has no Kn): our ``stiffness`` configuration, the ``kc_only`` claims.
  The ``plain`` claims are the loop without any compensation (k = 0). The coupling is
  the cross-axis-to-sensing ratio of the rate output,
  |rate_x -> rate_out_x| / |rate_x -> rate_out_y|.
* Fig. 10's C1/C2/C3 are k = 0, 1, 2: C1 is the uncompensated (``plain``) loop against
  which the 30.3 % stiffness increase is defined, C3 is over-compensated by the same
  amount.
* The mismatch study (:mod:`mesg.mismatch`) keeps Gc designed on the true set and
  mis-estimates one nominal parameter of Kc and D at a time, both signs.

Every note is built from the numbers of the parameter set actually used; a claim from
an unstable loop is flagged and carries no conclusion (:func:`mesg.claims.make_claim`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mesg.blocks.controller import ControllerDesign, design_controller
from mesg.blocks.controller import suspension_stiffness as stiffness_of
from mesg.blocks.rotor import Formulation, rotor_statespace
from mesg.claims import NOT_EVIDENCE, Claim, make_claim
from mesg.digital.analyses import DecouplingFloor, MaxExcitation
from mesg.guard import LoopStability, loop_stability
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.mismatch import (
    MISMATCH_PARAMETERS,
    MISMATCH_RANGE,
    SEED_ATTENUATION_10HZ_DB,
    SEED_POSITION_ATTENUATION_DB,
    Hypothesis,
    MismatchResult,
    mismatch_attenuation,
    mismatch_study,
)
from mesg.params import GyroParams, derived
from mesg.reproduction_design import DesignComparison, design_comparison
from mesg.reproduction_digital import digital_claims, digital_results
from mesg.response import (
    FrequencyResponse,
    db,
    position_attenuation_db,
    rate_coupling_db,
)
from mesg.stability import StabilityReport, stability

__all__ = ["FREQUENCY_HZ", "MISMATCH_PARAMETERS", "MISMATCH_RANGE", "MODELS",
           "NOT_EVIDENCE", "SEED_POSITION_ATTENUATION_DB", "STIFFNESS_RATIOS", "Claim",
           "Hypothesis", "MismatchResult", "Reproduction", "mismatch_attenuation",
           "open_loop_poles", "rate_coupling_db", "reproduce", "suspension_stiffness"]

FREQUENCY_HZ = np.geomspace(0.1, 2000.0, 1200)
DESIGN_POINTS = 800  # return-difference curves of the design comparison, 1 Hz to Nyquist
STIFFNESS_RATIOS = {"C1": 0.0, "C2": 1.0, "C3": 2.0}
MODELS = ("paper", "rigid-body")
SEED_H = 1.80e-9  # Table 1's rounded H = Jz omega
SEED_RANGE_DPS = 196.1


@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`reproduce` computed.

    ``loops`` holds the :class:`~mesg.guard.LoopStability` of every response in
    ``responses`` (same keys); ``digital_labels`` names each DSP variant of
    ``digital_floor``; ``excitation`` is the largest excitation of the inner loop in the
    DSP on ``digital_floor.frequency_hz``; ``open_loop`` the free rotor's poles at speed
    with the torquer's negative spring (rad/s); ``design_comparison`` the seed's D
    beside mesg's damped default on the DSP loop.
    """

    params: GyroParams
    design: ControllerDesign
    claims: tuple[Claim, ...]
    responses: dict[str, FrequencyResponse]
    stability: dict[str, StabilityReport]
    loops: dict[str, LoopStability]
    mismatch: tuple[MismatchResult, ...]
    digital_floor: DecouplingFloor
    digital_labels: dict[str, str]
    excitation: MaxExcitation
    open_loop: np.ndarray
    design_comparison: DesignComparison

    def claim(self, claim_id: str) -> Claim:
        """The claim with id ``claim_id``."""
        for claim in self.claims:
            if claim.id == claim_id:
                return claim
        raise KeyError(claim_id)

    @property
    def digital_verdicts(self) -> dict[str, str]:
        """The DSP inner loop's verdict per digital variant."""
        return {name: status["inner"].verdict
                for name, status in self.digital_floor.stability.items()
                if name != "continuous"}


def suspension_stiffness(design: ControllerDesign, params: GyroParams, k: float,
                         frequency_hz: np.ndarray) -> np.ndarray:
    """|Ks Ka Kv Gc(jw) - (1 - k) Kn| per axis x, N m/rad (seed Fig. 11)."""
    e = params.electronics
    gc = design.controller(2j * np.pi * np.asarray(frequency_hz))
    return stiffness_of(e.Ks[0] * e.Ka[0] * e.Kv[0] * gc, e.Kn[0], k)


def open_loop_poles(params: GyroParams) -> np.ndarray:
    """Poles of the spinning rotor with the torquer's negative spring and no control,
    rad/s: eig(A + B_T Kn C) of the rigid-body rotor state space (the paper formulation
    has the same rotor modes, plus its case-angle integrator). Sorted by real part,
    largest first."""
    rotor = rotor_statespace(params, Formulation.RIGID_BODY)
    A = rotor.A + rotor.B[:, :2] @ np.diag(params.electronics.Kn) @ rotor.C
    poles = np.linalg.eigvals(A)
    return poles[np.lexsort((-poles.imag, -poles.real))]


def _key(configuration: str, model: str, outer: str = "paper", k: float | None = None) -> str:
    key = f"{configuration}/{model}"
    if configuration == "full":
        key += f"/outer={outer}"
    if k is not None:
        key += f"/k={k:g}"
    return key


def reproduce(params: GyroParams) -> Reproduction:
    """Rebuild the seed's analysis on ``params``.

    Parameters
    ----------
    params : GyroParams
        Usually the embedded Table 1.

    Returns
    -------
    Reproduction
    """
    design = design_controller(params)
    f = FREQUENCY_HZ

    def build(configuration: str, model: str = "paper", outer: str = "paper",
              k: float | None = None) -> Loop:
        return Loop.build(params, LoopOptions(configuration, model, k, outer, inner="seed"),
                          design=design)

    responses: dict[str, FrequencyResponse] = {}
    reports: dict[str, StabilityReport] = {}
    loops: dict[str, LoopStability] = {}
    for model in MODELS:
        for configuration in ("plain", "stiffness", "inner", "full"):
            loop = build(configuration, model)
            key = _key(configuration, model)
            responses[key] = closed_loop_frf(loop, f)
            reports[key] = stability(loop)
            loops[key] = loop_stability(loop)
    rigid_outer = build("full", "rigid-body", "rigid-body")
    key = _key("full", "rigid-body", "rigid-body")
    responses[key] = closed_loop_frf(rigid_outer, f)
    reports[key] = stability(rigid_outer)
    loops[key] = loop_stability(rigid_outer)
    for name, k in STIFFNESS_RATIOS.items():
        loop = build("plain") if k == 0 else build("stiffness", k=k)
        responses[name] = closed_loop_frf(loop, f)
        loops[name] = loop_stability(loop)
    mismatch = mismatch_study(params, design)
    floor, labels, excitation = digital_results(params, design, build)
    claims = _claims(params, design, build, responses, loops, mismatch)
    claims += digital_claims(params, design, build, floor, labels)
    nyquist = params.electronics.sample_rate_hz / 2
    comparison = design_comparison(params, design,
                                   np.geomspace(1.0, 0.999 * nyquist, DESIGN_POINTS))
    claims += comparison.claims
    return Reproduction(params, design, tuple(claims), responses, reports, loops, mismatch,
                        floor, labels, excitation, open_loop_poles(params), comparison)


def _agree(value: float, seed: float, tolerance: float) -> str:
    """'agrees' within ``tolerance`` relative, else the relative difference."""
    difference = value / seed - 1.0
    if abs(difference) <= tolerance:
        return "agrees to Table 1's rounding"
    return f"differs by {100 * difference:+.2g} % (these parameters are not Table 1's)"


def _formulation_claims(params: GyroParams) -> list[Claim]:
    d = derived(params)
    r, e = params.rotor, params.electronics
    h_note = (f"Table 1 rounds Jz omega = {d.H:.4g} to 1.80e-9"
              if abs(d.H / SEED_H - 1) < 5e-3 else _agree(d.H, SEED_H, 0.005))
    poles = open_loop_poles(params)
    growing = poles[0]
    h2, spring = r.H ** 2, 4.0 * r.Je[0] * e.Kn[0]
    spin = (f"spin does not stabilise it: H^2 = {h2:.3g} < 4 Je Kn = {spring:.3g}"
            if h2 < spring else f"H^2 = {h2:.3g} > 4 Je Kn = {spring:.3g}")
    at_speed = (f"{growing.real:+.4g} ± j·2π·{abs(growing.imag) / (2 * math.pi):.4g} rad/s"
                if growing.imag else f"{growing.real:+.4g} rad/s")
    return [
        make_claim("H", "spin angular momentum H = Jz omega", SEED_H, d.H, "N m s",
                   "Table 1", "both", h_note),
        make_claim("lambda", "orthogonal-damping elastic coefficient lambda = C omega "
                   "(x axis)", 5.29e-8, d.lam[0], "N m/rad", "Table 1", "both",
                   _agree(d.lam[0], 5.29e-8, 0.005)),
        make_claim("Kc", "stiffness-compensation coefficient Kn/(Ks Kv Ka)", 1.16, d.Kc[0],
                   "V/V", "Table 1, Eq. 3", "both", _agree(d.Kc[0], 1.16, 0.005)
                   + "; dimensionless (Table 1 writes V/rad)"),
        make_claim("nutation_hz", "nutation frequency H/Je", 400.0, d.nutation_hz, "Hz",
                   "§2.4, §3.2", "both", "the seed reads 400 Hz off its figures"
                   if abs(d.nutation_hz / 400 - 1) < 0.01
                   else _agree(d.nutation_hz, 400.0, 0.01)),
        make_claim("negative_stiffness_hz", "the negative spring's unstable pole without "
                   "spin, sqrt(Kn/Je)", None, d.negative_stiffness_hz[0], "Hz", "Eq. 2",
                   "both", f"not stated by the seed; at {r.spin_rpm:g} rpm the open-loop "
                   f"rotor's poles are {at_speed} (open_loop_growth_per_s)"),
        make_claim("open_loop_growth_per_s", "largest real part of the spinning rotor's "
                   "poles with the negative spring and no control", None, growing.real,
                   "1/s", "Eq. 1, 2", "both",
                   f"poles {at_speed} from the rotor's state space with Kn; {spin}"),
        make_claim("open_loop_whirl_hz", "frequency of that growing whirl", None,
                   abs(growing.imag) / (2 * math.pi), "Hz", "Eq. 1, 2", "both",
                   "the rotor's least stable open-loop mode; "
                   + ("it grows: stiffness compensation or the loop must hold the rotor"
                      if growing.real > 0 else "it decays: the spin alone holds the rotor")),
    ]


def _claims(params, design, build, responses, loops, mismatch) -> list[Claim]:
    d = derived(params)
    e = params.electronics
    claims = _formulation_claims(params)
    rigid = loops["stiffness/rigid-body"]
    sf = abs(responses["stiffness/rigid-body"].path("rate_x", "drive_y")[0])
    sf_mv = 1e3 * sf * math.pi / 180
    h_over_kv = d.scale_factor_mv_per_dps[0]
    claims += [
        make_claim(
            "scale_factor_mv_per_dps", "scale factor at the drive voltage, rigid body, "
            f"{FREQUENCY_HZ[0]:g} Hz", 16.05, sf_mv, "mV/(deg/s)", "§2.1", "rigid-body",
            f"H/Kv = {h_over_kv:.2f} with H = Jz omega; the seed's 16.05 is "
            f"{100 * abs(16.05 / h_over_kv - 1):.2g} % "
            f"{'lower' if 16.05 < h_over_kv else 'higher'}", [rigid]),
        make_claim(
            "range_dps", f"measuring range: rate that drives the DAC to "
            f"+-{e.dac_limit_v:g} V, Ka dac Kv/H", SEED_RANGE_DPS, d.range_dps[0], "deg/s",
            "§2.1", "rigid-body", _range_note(params), [rigid]),
    ]
    ref = params.controller.stiffness_ref_hz
    c1, c2 = loops["C1"], loops["C2"]
    claims.append(make_claim(
        "stiffness_increase_pct", "suspension-stiffness increase, proper vs no compensation",
        30.3, design.stiffness_increase_pct, "%", "§3.1, Fig. 11", "both",
        f"a specification of mesg's controller design, met at {ref:.4g} Hz; the seed's "
        "controller is not given", [c1, c2]))
    band = np.geomspace(10.0, 100.0, 401)
    flat = float(np.max(np.abs(db(closed_loop_frf(build("stiffness"), band).path(
        "excite_x", "pos_x")))))
    claims.append(make_claim(
        "closed_loop_flatness_db", "C2 (proper) closed loop excite_x -> pos_x: largest "
        "deviation from 0 dB in 10-100 Hz", 0.0, flat, "dB", "§3.1, Fig. 10", "both",
        f"within {flat:.2g} dB of 0 dB" + (", flat as the seed says" if flat < 0.5
                                            else ": not flat, unlike the seed's C2"), [c2]))
    claims += _peak_claims(responses, loops)
    claims += _coupling_claims(params, build, loops)
    claims += _position_claims(build, loops, mismatch)
    return claims


def _range_note(params: GyroParams) -> str:
    d, r, e = derived(params), params.rotor, params.electronics
    note = (f"rigid body only: the paper formulation's scale factor rises as lambda/s "
            f"below C/(2 pi Jz) = {d.precession_corner_hz[0]:.3g} Hz, so no constant rate "
            "is rebalanced there")
    if abs(r.H / SEED_H - 1) < 5e-3:
        rounded = e.Ka[0] * e.dac_limit_v * e.Kv[0] / SEED_H / (math.pi / 180)
        note += (f"; Table 1's rounded H = 1.80e-9 gives {rounded:.2f}, Jz omega gives "
                 f"{d.range_dps[0]:.1f}")
    return note


def _peak_claims(responses, loops) -> list[Claim]:
    peaks = {name: float(np.max(db(responses[name].path("excite_x", "pos_x"))))
             for name in STIFFNESS_RATIOS}
    smallest = min(peaks, key=peaks.get)
    claims = []
    for name, k in STIFFNESS_RATIOS.items():
        note = "the seed gives no number"
        if name == "C2":
            note = ("seed: proper compensation has the smallest peak; reproduced"
                    if smallest == "C2" else
                    f"not reproduced: {smallest} (k = {STIFFNESS_RATIOS[smallest]:g}) peaks "
                    "lower with our lag-lead; extra positive spring adds loop stiffness")
        claims.append(make_claim(
            f"resonance_peak_db_{name.lower()}", f"{name} (k = {k:g}) closed-loop resonance "
            "peak, excite_x -> pos_x", None, peaks[name], "dB", "§3.1, Fig. 10", "both",
            note, [loops[name]]))
    return claims


def _value_at(loop: Loop, f_hz: float, metric: Callable[[FrequencyResponse], np.ndarray]
              ) -> float:
    return float(metric(closed_loop_frf(loop, np.array([f_hz])))[0])


def _coupling_claims(params, build, loops) -> list[Claim]:
    d = derived(params)
    je_s_over_h = 20 * math.log10(params.rotor.Je[0] * 2 * math.pi / d.H)
    rows = (("plain", "plain", None), ("stiffness", "kc_only", -56.2),
            ("inner", "inner", None), ("full", "full", -102.0))
    values = {(label, model): _value_at(build(configuration, model), 1.0, rate_coupling_db)
              for configuration, label, _ in rows for model in MODELS}
    claims = []
    for configuration, label, seed in rows:
        for model in MODELS:
            value = values[label, model]
            described = {"plain": "no compensation at all (plain, k = 0)",
                         "kc_only": "no decoupling, stiffness compensation on (Kc only, "
                                    "the seed's Fig. 4 curve)",
                         "inner": "inner decoupler D(s)",
                         "full": "inner D(s) and the seed's O(s)"}[label]
            claims.append(make_claim(
                f"coupling_1hz_db_{label}_{model.replace('-', '_')}",
                f"rate coupling at 1 Hz, {described}", seed, value, "dB",
                "abstract, Fig. 4, Eq. 6, 10", model,
                _coupling_note(label, model, value, values, je_s_over_h),
                [loops[_key(configuration, model)]]))
    value = _value_at(build("full", "rigid-body", "rigid-body"), 1.0, rate_coupling_db)
    status = loops[_key("full", "rigid-body", "rigid-body")]
    claims.append(make_claim(
        "coupling_1hz_db_full_rigid_body_rigid_outer", "rate coupling at 1 Hz, full loop with "
        "the rigid-body outer decoupler", None, value, "dB", "Fig. 4", "rigid-body",
        _floor_note(value, "exact decoupling") + f"; its O has undamped poles at the "
        f"nutation frequency: the loop is {status.verdict}", [status]))
    return claims


def _floor_note(value: float, exact: str) -> str:
    if value < -250.0:
        return f"{exact}: the floating-point floor"
    return f"{exact} for an isotropic rotor; {value:.0f} dB here (anisotropic or mismatched set)"


def _coupling_note(label: str, model: str, value: float,
                   values: dict[tuple[str, str], float], je_s_over_h: float) -> str:
    if label == "plain":
        return ("without Kc the torquer's negative spring stays in the loop; the seed's "
                f"Fig. 4 has Kc on (Eq. 4 has no Kn): {values['kc_only', model]:.1f} dB, "
                "the kc_only claim")
    if label == "kc_only":
        return ("the seed's abstract says -56.2 dB, its conclusion -90.24 dB for the same "
                "curve; " + ("ours is Eq. 6's exact (1 + c G11)/(c G12)" if model == "paper"
                             else "the rigid body's N(s) feeds the rate without the C, "
                                  "lambda terms of the paper form"))
    if label == "inner":
        return ("D alone does not decouple the rate outputs (seed §2.3)" +
                (f"; ~ Je s/H = {je_s_over_h:.1f} dB at 1 Hz, +20 dB/decade"
                 if model == "rigid-body" else ""))
    if model == "paper":
        return (_floor_note(value, "exact in the paper formulation (Eq. 10)") + ", not the "
                "seed's -102 dB (abstract) or -146 dB (conclusion) from Simulink")
    removed = values["inner", model] - value
    return (f"the seed's O is exact only for the paper formulation; on the rigid body it "
            f"removes {removed:.2g} dB of the inner loop's coupling"
            + (", almost nothing, as the seed's experiment found" if abs(removed) < 3.0
               else ""))


def _mismatch_note(results: tuple[MismatchResult, ...]) -> str:
    low, high = MISMATCH_RANGE
    hypotheses = [h for r in results for h in r.hypotheses]
    parts = [f"ideal continuous model decouples positions to the floating-point floor "
             f"(Eq. 12); one nominal error at a time, {100 * low:+.0f} % to "
             f"{100 * high:+.0f} %, stable loops only (continuous and DSP):"]
    for label, target in SEED_POSITION_ATTENUATION_DB.items():
        stable = [h for h in hypotheses if h.target == label and h.stable]
        excluded = [h for h in hypotheses if h.target == label and not h.stable]
        text = f"{target} dB ({label}) from " + (", ".join(
            f"{h.label} (10 Hz: {h.attenuation_10hz_db:.1f} dB)" for h in stable)
            or "no stable error")
        if excluded:
            text += f"; excluded, {NOT_EVIDENCE}: " + ", ".join(h.label for h in excluded)
        parts.append(text)
    both = [h.label for h in hypotheses if h.fits_both]
    parts.append(f"fitting 1 Hz and the measured {SEED_ATTENUATION_10HZ_DB} dB at 10 Hz "
                 "(±1 dB): " + (", ".join(both) or "no stable hypothesis"))
    unreached = [r for r in results if not any(h.stable for h in r.hypotheses)]
    if unreached:
        parts.append("no stable error in " + ", ".join(
            f"{r.parameter} (stable minimum {r.stable_minimum_db:.0f} dB)" for r in unreached)
            + " gets there")
    return parts[0] + " " + "; ".join(parts[1:])


def _hypothesis_claims(mismatch: tuple[MismatchResult, ...]) -> list[Claim]:
    claims = []
    for h in (h for r in mismatch for h in r.hypotheses):
        off = h.attenuation_10hz_db - SEED_ATTENUATION_10HZ_DB
        sign = "under" if h.relative_error < 0 else "over"
        claims.append(make_claim(
            f"mismatch_{h.parameter.lower()}_{sign}_{h.target}_10hz_db",
            f"position-coupling attenuation at 10 Hz with the nominal {h.label}, the error "
            f"that gives the seed's {h.target} {SEED_POSITION_ATTENUATION_DB[h.target]} dB "
            "at 1 Hz", SEED_ATTENUATION_10HZ_DB, h.attenuation_10hz_db, "dB",
            "§3.2, Fig. 12; 1 Hz: Figs. 6, 12", "both",
            f"fits the measured {SEED_ATTENUATION_10HZ_DB} dB too ({off:+.1f} dB)"
            if h.fits_10hz else f"{off:+.1f} dB from the measured "
            f"{SEED_ATTENUATION_10HZ_DB} dB: does not fit both figures", h.stability))
    return claims


def _position_claims(build, loops, mismatch) -> list[Claim]:
    without_d, with_d = build("stiffness"), build("inner")
    status = [loops["stiffness/paper"], loops["inner/paper"]]
    stable_10 = [h for r in mismatch for h in r.hypotheses if h.stable]
    notes = {1.0: _mismatch_note(mismatch),
             10.0: "ideal continuous model decouples positions to the floating-point floor "
                   f"(Eq. 12); the measured {SEED_ATTENUATION_10HZ_DB} dB reflects "
                   "imperfections: the stable single-parameter hypotheses give "
                   + (", ".join(f"{h.attenuation_10hz_db:.1f} dB ({h.label})"
                                for h in stable_10) or "nothing to compare")}
    claims = []
    for f_hz, seed, where in ((1.0, 16.85, "§2.4, Fig. 6 (simulated); 14.36 measured, Fig. 12"),
                              (10.0, 8.58, "§3.2, Fig. 12 (measured)")):
        f = np.array([f_hz])
        att = float(position_attenuation_db(closed_loop_frf(without_d, f),
                                            closed_loop_frf(with_d, f))[0])
        claims.append(make_claim(
            f"position_attenuation_{f_hz:g}hz_db", f"inner-loop position-coupling attenuation "
            f"at {f_hz:g} Hz, excite_x -> pos_y without vs with D", seed, att, "dB", where,
            "both", notes[f_hz], status))
    claims += _hypothesis_claims(mismatch)
    inner, full = build("inner"), build("full")
    f10 = np.array([10.0])
    o1 = closed_loop_frf(inner, f10).path("excite_x", "drive_y")[0]
    o2 = closed_loop_frf(full, f10).path("excite_x", "rate_out_y")[0]
    outer = float(db(o1 / o2))
    claims.append(make_claim(
        "outer_attenuation_10hz_db", "outer-loop attenuation at 10 Hz, excite_x -> drive_y "
        "(O1) vs rate_out_y (O2)", 6.3, outer, "dB", "§2.4, Fig. 8", "both",
        ("O maps D's column (1, -b/a) to (0, -b/a): the y output of an x excitation is "
         "unchanged, the x output vanishes; the seed's 6.3 dB is not reproducible")
        if abs(outer) < 0.01 else f"{outer:.2f} dB against the seed's 6.3 dB",
        [loops["inner/paper"], loops["full/paper/outer=paper"]]))
    return claims
