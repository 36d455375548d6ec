"""The seed paper's analysis, rebuilt: every number it states beside ours.

:func:`reproduce` runs the analyses behind the seed's figures and claims on one
parameter set (Table 1 by default) and returns a :class:`Reproduction`: the claims
(seed value, ours, where in the seed, which rotor model, why they differ), the
frequency responses behind each figure, the stability of every configuration and the
mismatch study. Rendering (figures, report files) lives in :mod:`mesg.plots` and
:mod:`mesg.report`; this module only computes.

Choices the seed leaves open, made here and stated in the claims' notes:

* "No decoupling" in the seed's Fig. 4 has accurate stiffness compensation (its
  §2.3): our ``stiffness`` configuration. The coupling is the cross-axis-to-sensing
  ratio of the rate output, |rate_x -> rate_out_x| / |rate_x -> rate_out_y|.
* Fig. 10's C1/C2/C3 are k = 0, 1, 2 in the ``stiffness`` configuration: C1 is the
  uncompensated loop against which the 30.3 % stiffness increase is defined, C3
  is over-compensated by the same amount.
* The mismatch study keeps Gc designed on the true set and mismatches one nominal
  parameter at a time in Kc and D (the parameters of the decouplers), so that it shows
  what the decoupler's knowledge of the plant alone does.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from mesg.blocks.controller import ControllerDesign, design_controller
from mesg.blocks.controller import suspension_stiffness as stiffness_of
from mesg.digital.analyses import (
    DecouplingFloor,
    decoupling_floor,
    max_excitation_v,
    measuring_range_dps,
)
from mesg.digital.discretize import Method
from mesg.digital.model import DigitalOptions
from mesg.digital.stability import digital_stability
from mesg.errors import MesgWarning
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params import GyroParams, derived, params_from_mapping
from mesg.response import (
    FrequencyResponse,
    db,
    position_attenuation_db,
    rate_coupling_db,
)
from mesg.stability import StabilityReport, stability

FREQUENCY_HZ = np.geomspace(0.1, 2000.0, 1200)
DIGITAL_FREQUENCY_HZ = np.geomspace(0.1, 2000.0, 240)
MISMATCH_PARAMETERS = ("Je", "C", "H", "lambda", "Kn", "Ks")
MISMATCH_RANGE = (1e-6, 10.0)  # relative over-estimate searched, +0.0001 % to +1000 %
SEED_POSITION_ATTENUATION_DB = {"simulated": 16.85, "measured": 14.36}
STIFFNESS_RATIOS = {"C1": 0.0, "C2": 1.0, "C3": 2.0}
MODELS = ("paper", "rigid-body")


@dataclass(frozen=True)
class Claim:
    """One number of the seed beside ours.

    Attributes
    ----------
    id : str
    description : str
    seed_value : float or None
        What the seed states (None where it states no number).
    value : float
        What mesg computes.
    unit : str
    where : str
        Section, table, figure or equation of the seed.
    model : str
        "paper", "rigid-body" or "both" (formulation-independent).
    note : str
        Why the two differ where they do, in one line.
    """

    id: str
    description: str
    seed_value: float | None
    value: float
    unit: str
    where: str
    model: str
    note: str


@dataclass(frozen=True)
class MismatchResult:
    """Position-coupling attenuation at 1 Hz against one nominal parameter's error.

    Attributes
    ----------
    parameter : str
    relative_error : ndarray
        Over-estimates searched (nominal = true (1 + e)).
    attenuation_db : ndarray
        Attenuation at 1 Hz for each.
    at_seed : dict
        {"simulated": e or None, "measured": e or None}: the error giving the seed's
        16.85 dB and 14.36 dB, None when no error in the range reaches it.
    """

    parameter: str
    relative_error: np.ndarray
    attenuation_db: np.ndarray
    at_seed: dict[str, float | None]


@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`reproduce` computed."""

    params: GyroParams
    design: ControllerDesign
    claims: tuple[Claim, ...]
    responses: dict[str, FrequencyResponse]
    stability: dict[str, StabilityReport]
    mismatch: tuple[MismatchResult, ...]
    digital_floor: DecouplingFloor
    digital_verdicts: dict[str, str]
    max_excitation_v: np.ndarray  # on digital_floor.frequency_hz, inner loop, DSP

    def claim(self, claim_id: str) -> Claim:
        """The claim with id ``claim_id``."""
        for claim in self.claims:
            if claim.id == claim_id:
                return claim
        raise KeyError(claim_id)


def suspension_stiffness(design: ControllerDesign, params: GyroParams, k: float,
                         frequency_hz: np.ndarray) -> np.ndarray:
    """|Ks Ka Kv Gc(jw) - (1 - k) Kn| per axis x, N m/rad (seed Fig. 11)."""
    e = params.electronics
    gc = design.controller(2j * np.pi * np.asarray(frequency_hz))
    return stiffness_of(e.Ks[0] * e.Ka[0] * e.Kv[0] * gc, e.Kn[0], k)


def _key(configuration: str, model: str, outer: str = "paper", k: float | None = None) -> str:
    key = f"{configuration}/{model}"
    if configuration == "full":
        key += f"/outer={outer}"
    if k is not None:
        key += f"/k={k:g}"
    return key


def _value_at(loop: Loop, f_hz: float, metric: Callable[[FrequencyResponse], np.ndarray]
              ) -> float:
    return float(metric(closed_loop_frf(loop, np.array([f_hz])))[0])


def _mismatched(params: GyroParams, parameter: str, relative_error: float) -> GyroParams:
    mapping = params.to_mapping()
    section = "rotor" if parameter in ("Je", "C", "H", "lambda") else "electronics"
    value = mapping[section][parameter]
    scale = 1.0 + relative_error
    mapping[section][parameter] = [v * scale for v in value] if isinstance(value, list) \
        else value * scale
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)  # a grossly wrong Je is odd but wanted
        return params_from_mapping({}, base=mapping, source=f"{parameter} x {scale:g}")


def mismatch_attenuation(params: GyroParams, design: ControllerDesign, parameter: str,
                         relative_error: float, f_hz: float = 1.0) -> float:
    """Position-coupling attenuation at ``f_hz`` when the nominal ``parameter`` is
    over-estimated by ``relative_error`` (Gc kept from ``design``), dB."""
    nominal = _mismatched(params, parameter, relative_error)
    without_d = Loop.build(params, LoopOptions("stiffness"), nominal=nominal, design=design)
    with_d = Loop.build(params, LoopOptions("inner"), nominal=nominal, design=design)
    f = np.array([f_hz])
    return float(position_attenuation_db(closed_loop_frf(without_d, f),
                                         closed_loop_frf(with_d, f))[0])


def _mismatch_study(params: GyroParams, design: ControllerDesign) -> tuple[MismatchResult, ...]:
    grid = np.geomspace(*MISMATCH_RANGE, 49)
    results = []
    for parameter in MISMATCH_PARAMETERS:
        values = np.array([mismatch_attenuation(params, design, parameter, e) for e in grid])
        at_seed: dict[str, float | None] = {}
        for label, target in SEED_POSITION_ATTENUATION_DB.items():
            excess = values - target
            crossings = np.flatnonzero(np.sign(excess[:-1]) != np.sign(excess[1:]))
            if crossings.size == 0:
                at_seed[label] = None
                continue
            i = int(crossings[0])
            root = brentq(lambda x, t=target, name=parameter: mismatch_attenuation(
                params, design, name, math.exp(x)) - t,
                math.log(grid[i]), math.log(grid[i + 1]), xtol=1e-12)
            at_seed[label] = math.exp(root)
        results.append(MismatchResult(parameter, grid, values, at_seed))
    return tuple(results)


def _mismatch_note(results: tuple[MismatchResult, ...]) -> str:
    reached = [f"{r.parameter} +{100 * r.at_seed['simulated']:.3g} %" for r in results
               if r.at_seed["simulated"] is not None]
    unreached = [f"{r.parameter} (never below {np.min(r.attenuation_db):.0f} dB up to +1000 %)"
                 for r in results if r.at_seed["simulated"] is None]
    text = "ideal continuous model decouples positions to the floating-point floor (Eq. 12); "
    if reached:
        text += "16.85 dB needs a nominal " + ", ".join(reached)
    if unreached:
        text += "; no error in " + ", ".join(unreached) + " gets there"
    return text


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
        return Loop.build(params, LoopOptions(configuration, model, k, outer), design=design)

    responses: dict[str, FrequencyResponse] = {}
    reports: dict[str, StabilityReport] = {}
    for model in MODELS:
        for configuration in ("plain", "stiffness", "inner", "full"):
            loop = build(configuration, model)
            key = _key(configuration, model)
            responses[key] = closed_loop_frf(loop, f)
            reports[key] = stability(loop)
    rigid_outer = build("full", "rigid-body", "rigid-body")
    responses[_key("full", "rigid-body", "rigid-body")] = closed_loop_frf(rigid_outer, f)
    reports[_key("full", "rigid-body", "rigid-body")] = stability(rigid_outer)
    for name, k in STIFFNESS_RATIOS.items():
        configuration = "plain" if k == 0 else "stiffness"
        responses[name] = closed_loop_frf(build(configuration, k=None if k == 0 else k), f)
    mismatch = _mismatch_study(params, design)
    floor = decoupling_floor(build("inner"), DIGITAL_FREQUENCY_HZ)
    verdicts = {m.value: digital_stability(build("inner"), DigitalOptions(method=m)).verdict
                for m in Method}
    claims = _claims(params, design, build, responses, reports, mismatch)
    claims += _digital_claims(params, build, floor, verdicts)
    excitation = max_excitation_v(build("inner"), DIGITAL_FREQUENCY_HZ)
    return Reproduction(params, design, tuple(claims), responses, reports, mismatch, floor,
                        verdicts, excitation)


def _digital_claims(params, build, floor: DecouplingFloor, verdicts: dict[str, str]
                    ) -> tuple[Claim, ...]:
    f = floor.frequency_hz
    fs = params.electronics.sample_rate_hz
    delay = params.electronics.compute_delay_samples

    def at(values: np.ndarray, f_hz: float) -> float:
        return float(np.interp(math.log(f_hz), np.log(f), values))

    unstable = [m for m, v in verdicts.items() if v != "stable"]
    stab_note = (f"; with {' and '.join(unstable)} discretisation the inner loop's hidden "
                 "nutation mode goes unstable" if unstable else "")
    where_1 = "§2.4, Fig. 6 (16.85 simulated); §3.2, Fig. 12 (14.36 measured)"
    claims = [
        Claim("digital_position_attenuation_1hz_db", "inner-loop position-coupling "
              f"attenuation at 1 Hz, {fs / 1e3:g} kHz DSP (Tustin)", 16.85,
              at(floor.position_attenuation_db["tustin"], 1.0), "dB", where_1, "both",
              "digitisation alone leaves far more attenuation than the seed's figures "
              f"(zoh {at(floor.position_attenuation_db['zoh'], 1.0):.1f}, matched "
              f"{at(floor.position_attenuation_db['matched'], 1.0):.1f} dB){stab_note}"),
        Claim("digital_position_attenuation_10hz_db", "inner-loop position-coupling "
              f"attenuation at 10 Hz, {fs / 1e3:g} kHz DSP (Tustin)", 8.58,
              at(floor.position_attenuation_db["tustin"], 10.0), "dB",
              "§3.2, Fig. 12 (measured)", "both",
              "falls 20 dB/decade; the measured 8.58 dB needs more than digitisation"),
        Claim("digital_coupling_1hz_db_full_paper", "rate coupling at 1 Hz, full loop, "
              "paper formulation, DSP (Tustin)", -102.0,
              at(floor.rate_db["tustin"], 1.0), "dB", "abstract; conclusion -146", "paper",
              "the exact continuous decoupling becomes a finite floor in the DSP, the same "
              f"order as the seed's Simulink figures (zoh {at(floor.rate_db['zoh'], 1.0):.1f}"
              f" dB)"),
        Claim("measuring_range_digital_dps", "measuring range from simulated constant rates "
              f"(DSP, DAC +-{params.electronics.dac_limit_v:g} V, {delay:g} sample delay)",
              196.1, measuring_range_dps(build("inner", "rigid-body")), "deg/s", "§2.1",
              "rigid-body",
              "a DAC limit of +-1.25 V at the controller output reproduces the seed's range"),
        Claim("max_excitation_10hz_mv", "largest excite_x amplitude at 10 Hz without DAC "
              "saturation (steady state, inner loop)", 10.0,
              1e3 * float(max_excitation_v(build("inner"), np.array([10.0]))[0]), "mV",
              "§3.2", "both",
              "our lag-lead saturates only near 1 V; the seed's 10 mV limit points to a "
              "higher-gain controller, which it does not give"),
    ]
    return tuple(claims)


def _agree(value: float, seed: float, tolerance: float) -> str:
    """'agrees' within ``tolerance`` relative, else the relative difference."""
    difference = value / seed - 1.0
    if abs(difference) <= tolerance:
        return "agrees to Table 1's rounding"
    return f"differs by {100 * difference:+.2g} % (these parameters are not Table 1's)"


def _floor_note(value: float, exact: str) -> str:
    if value < -250.0:
        return f"{exact}: the floating-point floor"
    return f"{exact} for an isotropic rotor; {value:.0f} dB here (anisotropic or mismatched set)"


def _claims(params, design, build, responses, reports, mismatch) -> list[Claim]:
    d = derived(params)
    h_note = ("Table 1 rounds Jz omega = 1.797e-9 to 1.80e-9"
              if abs(d.H / 1.797e-9 - 1) < 1e-3 else _agree(d.H, 1.80e-9, 0.005))
    claims = [
        Claim("H", "spin angular momentum H = Jz omega", 1.80e-9, d.H, "N m s", "Table 1",
              "both", h_note),
        Claim("lambda", "orthogonal-damping elastic coefficient lambda = C omega (x axis)",
              5.29e-8, d.lam[0], "N m/rad", "Table 1", "both",
              _agree(d.lam[0], 5.29e-8, 0.005)),
        Claim("Kc", "stiffness-compensation coefficient Kn/(Ks Kv Ka)", 1.16, d.Kc[0], "V/V",
              "Table 1, Eq. 3", "both", _agree(d.Kc[0], 1.16, 0.005) + "; dimensionless "
              "(Table 1 writes V/rad)"),
        Claim("nutation_hz", "nutation frequency H/Je", 400.0, d.nutation_hz, "Hz",
              "§2.4, §3.2", "both", "the seed reads 400 Hz off its figures"
              if abs(d.nutation_hz / 400 - 1) < 0.01 else _agree(d.nutation_hz, 400.0, 0.01)),
        Claim("negative_stiffness_hz", "unstable pole of the negative spring alone sqrt(Kn/Je)",
              None, d.negative_stiffness_hz[0], "Hz", "Eq. 2", "both",
              "not stated by the seed; why compensation matters"),
    ]
    sf = abs(responses[_key("stiffness", "rigid-body")].path("rate_x", "drive_y")[0])
    claims += [
        Claim("scale_factor_mv_per_dps", "scale factor at the drive voltage, rigid body, "
              f"{FREQUENCY_HZ[0]:g} Hz", 16.05, 1e3 * sf * math.pi / 180, "mV/(deg/s)", "§2.1",
              "rigid-body", "H/Kv = 16.17 with H = Jz omega; the seed's 16.05 is 0.7 % lower "
              "(not derivable from Table 1)"),
        Claim("range_dps", "measuring range: rate that drives the DAC to +-1.25 V",
              196.1, d.range_dps[0], "deg/s", "§2.1", "both",
              "196.06 with Table 1's rounded H = 1.80e-9; Jz omega gives 196.4"),
    ]
    ref = params.controller.stiffness_ref_hz
    claims.append(Claim(
        "stiffness_increase_pct", "suspension-stiffness increase, proper vs no compensation",
        30.3, design.stiffness_increase_pct, "%", "§3.1, Fig. 11", "both",
        f"a specification of mesg's controller design, met at {ref:.4g} Hz; the seed's "
        "controller is "
        "not given"))
    band = np.geomspace(10.0, 100.0, 401)
    c2 = db(closed_loop_frf(build("stiffness"), band).path("excite_x", "pos_x"))
    claims.append(Claim(
        "closed_loop_flatness_db", "C2 (proper) closed loop excite_x -> pos_x: largest "
        "deviation from 0 dB in 10-100 Hz", 0.0, float(np.max(np.abs(c2))), "dB",
        "§3.1, Fig. 10", "both", "flat to a fraction of a dB, as the seed says"))
    peaks = {name: float(np.max(db(responses[name].path("excite_x", "pos_x"))))
             for name in STIFFNESS_RATIOS}
    smallest = min(peaks, key=peaks.get)
    for name, k in STIFFNESS_RATIOS.items():
        note = ("seed: proper compensation has the smallest peak" if name == "C2" else "")
        if name == "C2" and smallest != "C2":
            note = (f"not reproduced: {smallest} (k = {STIFFNESS_RATIOS[smallest]:g}) peaks "
                    "lower with our lag-lead; extra positive spring adds loop stiffness")
        claims.append(Claim(
            f"resonance_peak_db_{name.lower()}", f"{name} (k = {k:g}) closed-loop resonance "
            "peak, excite_x -> pos_x", None, peaks[name], "dB", "§3.1, Fig. 10", "both",
            note or "the seed gives no number"))
    seed_coupling = {"plain": -56.2, "inner": None, "full": -102.0}
    for configuration, label in (("stiffness", "plain"), ("inner", "inner"), ("full", "full")):
        for model in MODELS:
            value = _value_at(build(configuration, model), 1.0, rate_coupling_db)
            claims.append(Claim(
                f"coupling_1hz_db_{label}_{model.replace('-', '_')}",
                f"rate coupling at 1 Hz, {'no decoupling (Kc only)' if label == 'plain' else label}"
                f"{', seed O(s)' if label == 'full' else ''}",
                seed_coupling[label], value, "dB", "abstract, Fig. 4, Eq. 6, 10", model,
                _coupling_note(label, model, value)))
    value = _value_at(build("full", "rigid-body", "rigid-body"), 1.0, rate_coupling_db)
    claims.append(Claim(
        "coupling_1hz_db_full_rigid_body_rigid_outer", "rate coupling at 1 Hz, full loop with "
        "the rigid-body outer decoupler", None, value, "dB", "Fig. 4", "rigid-body",
        _floor_note(value, "exact decoupling") + "; its O has undamped poles at the nutation "
        "frequency (marginal)"))
    notes = {1.0: _mismatch_note(mismatch),
             10.0: "ideal continuous model decouples positions to the floating-point floor "
                   "(Eq. 12); the measured 8.58 dB reflects imperfections (see the 1 Hz claim)"}
    for f_hz, seed, where in ((1.0, 16.85, "§2.4, Fig. 6 (simulated); 14.36 measured, Fig. 12"),
                              (10.0, 8.58, "§3.2, Fig. 12 (measured)")):
        att = _value_at_pair(build("stiffness"), build("inner"), f_hz)
        claims.append(Claim(
            f"position_attenuation_{f_hz:g}hz_db", f"inner-loop position-coupling attenuation "
            f"at {f_hz:g} Hz, excite_x -> pos_y without vs with D", seed, att, "dB", where,
            "both", notes[f_hz]))
    inner, full = build("inner"), build("full")
    f10 = np.array([10.0])
    o1 = closed_loop_frf(inner, f10).path("excite_x", "drive_y")[0]
    o2 = closed_loop_frf(full, f10).path("excite_x", "rate_out_y")[0]
    claims.append(Claim(
        "outer_attenuation_10hz_db", "outer-loop attenuation at 10 Hz, excite_x -> drive_y "
        "(O1) vs rate_out_y (O2)", 6.3, float(db(o1 / o2)), "dB", "§2.4, Fig. 8", "both",
        "O maps D's column (1, -b/a) to (0, -b/a): the y output of an x excitation is "
        "unchanged, the x output vanishes; the seed's 6.3 dB is not reproducible"))
    return claims


def _value_at_pair(without_d: Loop, with_d: Loop, f_hz: float) -> float:
    f = np.array([f_hz])
    return float(position_attenuation_db(closed_loop_frf(without_d, f),
                                         closed_loop_frf(with_d, f))[0])


def _coupling_note(label: str, model: str, value: float) -> str:
    if label == "plain":
        return ("the seed's abstract says -56.2 dB, its conclusion -90.24 dB for the same "
                "curve; " + ("ours is Eq. 6's exact (1 + c G11)/(c G12)" if model == "paper"
                             else "the rigid body's N(s) feeds the rate without the C, "
                                  "lambda terms of the paper form"))
    if label == "inner":
        return ("D alone does not decouple the rate outputs (seed §2.3)" +
                ("; ~ Je s/H = -52 dB, +20 dB/decade" if model == "rigid-body" else ""))
    if model == "paper":
        return (_floor_note(value, "exact in the paper formulation (Eq. 10)") + ", not the "
                "seed's -102 dB (abstract) or -146 dB (conclusion) from Simulink")
    return ("the seed's O is exact only for the paper formulation; on the rigid body it "
            "removes almost nothing, as the seed's experiment found")
