"""The reproduction's DSP claims: decoupling floors, simulated range, largest excitation.

The seed's loop runs in a 20 kHz DSP. :func:`digital_results` computes the decoupling
floor of the inner and full loops for each implementation in :func:`digital_variants`
(Tustin without prewarp, prewarped at the crossover — mesg's default — and at the
nutation frequency; zero-order hold; matched pole-zero), each with the stability of its
DSP loops, and the largest excitation of the inner loop. The claims registry
:data:`DIGITAL_CLAIMS` (included in :data:`mesg.reproduction.CLAIMS`) turns them into
claims; a number from an unstable DSP loop is flagged, never quoted as evidence.

Axes: mesg's DSP analyses (:mod:`mesg.digital.analyses`) excite x and apply a rate
about x; on an anisotropic set axis y's claims are those analyses on the axes-swapped
set (:attr:`mesg.reproduction.Reproduction.axis_y`,
:func:`mesg.reproduction_loops.swapped_axes`), one claim per axis (ids ``_x``, ``_y``).
The floors and the excitation limit are properties of one excitation axis, the range of
one rate axis (the other axis's DAC saturates), so none is "the worse axis" of the
other: each is stated for both.

"Tustin without prewarp" is the bilinear transform prewarped at
:data:`PLAIN_PREWARP_HZ`, which differs from the unwarped one by (2 pi f T)^2 / 12
relative (about 8e-15 at 1 mHz and 20 kHz).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from mesg.blocks.controller import ControllerDesign
from mesg.claims import NOT_EVIDENCE, Claim, ClaimRegistry, at_floor, make_claim
from mesg.digital.analyses import (
    DecouplingFloor,
    MaxExcitation,
    decoupling_floor,
    max_excitation,
    measuring_range_dps,
)
from mesg.digital.discretize import Method
from mesg.digital.model import DigitalOptions
from mesg.errors import ConfigurationError
from mesg.guard import DIGITAL, loop_stability
from mesg.loop import Loop
from mesg.params import GyroParams, derived
from mesg.reproduction_loops import Axis, seed_loop, swapped_axes
from mesg.seed import SEED

if TYPE_CHECKING:
    from mesg.reproduction import Reproduction

DIGITAL_FREQUENCY_HZ = np.geomspace(0.1, 2000.0, 240)
PLAIN_PREWARP_HZ = 1e-3
DEFAULT = "tustin"
TUSTIN_VARIANTS = ("tustin", "tustin_plain", "tustin_nutation")  # claim order
TUSTIN_ORDER = ("tustin_plain", "tustin", "tustin_nutation")  # order in the notes

Build = Callable[..., Loop]
DIGITAL_CLAIMS = ClaimRegistry("digital")


def digital_variants(params: GyroParams, design: ControllerDesign
                     ) -> dict[str, tuple[str, DigitalOptions]]:
    """Name -> (label, DigitalOptions) of every DSP implementation compared."""
    nyquist = params.electronics.sample_rate_hz / 2
    nutation = derived(params).nutation_hz
    variants = {
        "tustin_plain": ("Tustin without prewarp",
                         DigitalOptions(prewarp_hz=PLAIN_PREWARP_HZ)),
        DEFAULT: (f"Tustin prewarped at the {design.crossover_hz:.4g} Hz crossover (mesg's "
                  "default)", DigitalOptions()),
    }
    if nutation < nyquist:
        variants["tustin_nutation"] = (f"Tustin prewarped at the {nutation:.4g} Hz nutation",
                                       DigitalOptions(prewarp_hz=nutation))
    variants["zoh"] = ("zero-order hold", DigitalOptions(method=Method.ZOH))
    variants["matched"] = ("matched pole-zero",
                           DigitalOptions(method=Method.MATCHED))
    return variants


def digital_results(params: GyroParams, design: ControllerDesign, inner: Loop
                    ) -> tuple[DecouplingFloor, dict[str, str], MaxExcitation]:
    """The decoupling floor per variant, the variants' labels, and the largest
    excitation of the ``inner`` loop (default DSP) on :data:`DIGITAL_FREQUENCY_HZ`."""
    variants = digital_variants(params, design)
    floor = decoupling_floor(inner, DIGITAL_FREQUENCY_HZ,
                             variants={name: options for name, (_, options) in variants.items()})
    labels = {name: label for name, (label, _) in variants.items()}
    return floor, labels, max_excitation(inner, DIGITAL_FREQUENCY_HZ)


def _at(floor: DecouplingFloor, values: np.ndarray, f_hz: float) -> float:
    return float(np.interp(math.log(f_hz), np.log(floor.frequency_hz), values))


def _stable(floor: DecouplingFloor, name: str, keys: tuple[str, ...]) -> bool:
    return all(floor.stability[name][key].stable for key in keys)


def _others(floor, labels, table, keys, f_hz, this: str) -> str:
    """The other variants' values at ``f_hz`` (stable ones) and the unstable ones."""
    shown = [f"{labels[name]}: {_at(floor, table[name], f_hz):.1f} dB" for name in labels
             if name != this and _stable(floor, name, keys)]
    unstable = [labels[name] for name in labels if not _stable(floor, name, keys)]
    text = "; ".join(shown)
    if unstable:
        text += ("; " if text else "") + f"{' and '.join(unstable)}: {NOT_EVIDENCE}"
    return text


def _versus(value: float, low: float, high: float) -> str:
    """'more than', 'less than' or 'between' the seed's two figures."""
    if value > high:
        return "more than"
    if value < low:
        return "less than"
    return "between"


def _not_run(claim_id: str, description: str, seed: float, unit: str, where: str,
             model: str, params: GyroParams) -> Claim:
    """A claim of axis y that mesg's x-only analysis could not give (a skewed pick-off)."""
    return make_claim(claim_id, description, seed, math.nan, unit, where, model,
                      "not run for axis y: mesg's analysis excites x only, and the pick-off "
                      f"skew ({params.electronics.pickoff_skew_rad:g} rad, on y) has no "
                      "axes-swapped mirror")


@DIGITAL_CLAIMS.register
def _position_claims(rep: Reproduction) -> list[Claim]:
    claims = []
    for axis in rep.claim_axes:
        analyses = rep.analyses(axis)
        if analyses is None:
            claims += [_not_run(rep.axis_id(f"digital_position_attenuation_{f:g}hz_db", axis),
                                f"inner-loop position-coupling attenuation at {f:g} Hz, "
                                f"{axis.excite} -> {axis.pos_cross}, DSP", seed, "dB",
                                "§2.4, §3.2", "both", rep.params)
                       for f, seed in ((1.0, SEED["position_attenuation_1hz_simulated_db"]
                                        .value),
                                       (10.0, SEED["position_attenuation_10hz_measured_db"]
                                        .value))]
            continue
        claims += _axis_position_claims(rep, axis, analyses.digital_floor,
                                        analyses.digital_labels)
    return claims


def _axis_position_claims(rep: Reproduction, axis: Axis, floor: DecouplingFloor,
                          labels: dict[str, str]) -> list[Claim]:
    """The DSP's position attenuation of ``axis`` from ``floor`` (axis x of the set it
    was computed on)."""
    fs = rep.params.electronics.sample_rate_hz
    simulated = SEED["position_attenuation_1hz_simulated_db"].value
    measured = SEED["position_attenuation_1hz_measured_db"].value
    measured_10 = SEED["position_attenuation_10hz_measured_db"].value
    position = ("stiffness", "inner")
    status = floor.stability[DEFAULT]
    att = floor.position_attenuation_db
    att1, att10 = _at(floor, att[DEFAULT], 1.0), _at(floor, att[DEFAULT], 10.0)
    where_1 = (f"§2.4, Fig. 6 ({simulated:g} simulated); §3.2, Fig. 12 ({measured:g} "
               "measured)")
    path = f"{axis.excite} -> {axis.pos_cross}"
    return [
        make_claim(
            rep.axis_id("digital_position_attenuation_1hz_db", axis), "inner-loop "
            f"position-coupling attenuation at 1 Hz, {path}, {fs / 1e3:g} kHz DSP: "
            f"{labels[DEFAULT]}", simulated, att1,
            "dB", where_1, "both",
            f"digitisation alone leaves {att1:.0f} dB, "
            f"{_versus(att1, measured, simulated)} the seed's {simulated:g} / {measured:g} dB; "
            + _others(floor, labels, att, position, 1.0, DEFAULT),
            [status[key] for key in position]),
        make_claim(
            rep.axis_id("digital_position_attenuation_10hz_db", axis), "inner-loop "
            f"position-coupling attenuation at 10 Hz, {path}, {fs / 1e3:g} kHz DSP: "
            f"{labels[DEFAULT]}", measured_10,
            att10, "dB", SEED["position_attenuation_10hz_measured_db"].where + " (measured)",
            "both", f"{att1 - att10:.0f} dB below the 1 Hz figure; "
            + (f"the measured {measured_10:g} dB needs more than digitisation"
               if att10 > measured_10 + 1.0
               else f"{att10 - measured_10:+.1f} dB from the measured {measured_10:g} dB"),
            [status[key] for key in position]),
    ]


_FLOOR_IDS = {"tustin": "digital_coupling_1hz_db_full_paper",
              "tustin_plain": "digital_coupling_1hz_db_full_paper_no_prewarp",
              "tustin_nutation": "digital_coupling_1hz_db_full_paper_prewarp_nutation"}


@DIGITAL_CLAIMS.register
def _floor_claims(rep: Reproduction) -> list[Claim]:
    claims = []
    for axis in rep.claim_axes:
        analyses = rep.analyses(axis)
        if analyses is None:
            claims += [_not_run(rep.axis_id(_FLOOR_IDS[name], axis), "rate coupling at 1 Hz, "
                                f"{axis.text()}, full loop, paper formulation, DSP",
                                SEED["coupling_full_abstract_db"].value, "dB", "abstract",
                                "paper", rep.params)
                       for name in TUSTIN_VARIANTS if name in rep.digital_floor.rate_db]
            continue
        claims += _axis_floor_claims(rep, axis, analyses.digital_floor,
                                     analyses.digital_labels)
    return claims


def _axis_floor_claims(rep: Reproduction, axis: Axis, floor: DecouplingFloor,
                       labels: dict[str, str]) -> list[Claim]:
    """The DSP's rate-coupling floor of ``axis`` from ``floor`` (axis x of the set it was
    computed on)."""
    seed = SEED["coupling_full_abstract_db"].value
    nearest_1hz = int(np.argmin(np.abs(np.log(floor.frequency_hz))))
    continuous = float(floor.rate_db["continuous"][nearest_1hz])  # may be -inf: exact
    exact = ("the exact continuous decoupling becomes a finite floor" if at_floor(continuous)
             else f"the continuous loop's {continuous:.0f} dB becomes a floor")
    rate = floor.rate_db
    tustin = [name for name in TUSTIN_VARIANTS if name in rate]
    values = {name: _at(floor, rate[name], 1.0) for name in tustin}
    stable = [name for name in tustin if floor.stability[name]["full"].stable]
    spread = (max(values[n] for n in stable) - min(values[n] for n in stable)
              if stable else math.nan)
    summary = "; ".join(f"{labels[n]}: {values[n]:.0f} dB"
                        for n in sorted(stable, key=TUSTIN_ORDER.index))
    unstable = [labels[n] for n in labels if not floor.stability[n]["full"].stable]
    excluded = f"; {' and '.join(unstable)}: {NOT_EVIDENCE}" if unstable else ""
    ids = {name: rep.axis_id(claim_id, axis) for name, claim_id in _FLOOR_IDS.items()}
    claims = []
    for name in tustin:
        note = (f"{exact} set by where Gc, D "
                f"and O are prewarped ({summary}), a spread of {spread:.0f} dB from that "
                f"choice alone; the seed's {seed:g} dB (Simulink) names no such choice"
                + excluded) if name == DEFAULT else (
                f"the same loop with another prewarp; mesg's default gives "
                f"{values[DEFAULT]:.1f} dB ({ids[DEFAULT]})")
        claims.append(make_claim(
            ids[name], f"rate coupling at 1 Hz, {axis.text()}, full loop, paper formulation, "
            f"DSP: {labels[name]}", seed, values[name], "dB", "abstract; conclusion "
            f"{SEED['coupling_full_conclusion_db'].value:g}",
            "paper", note, [floor.stability[name]["full"]]))
    return claims


def _mirrored(rep: Reproduction, axis: Axis) -> GyroParams | None:
    """The set whose axis x is ``axis`` of ``rep``'s (None when there is none: a skewed
    pick-off)."""
    if axis.name == "x" or rep.params.isotropic:
        return rep.params
    return None if rep.params.electronics.pickoff_skew_rad != 0.0 else \
        swapped_axes(rep.params)


@DIGITAL_CLAIMS.register
def _range_claim(rep: Reproduction) -> list[Claim]:
    e, seed = rep.params.electronics, SEED["range_dps"]
    claims = []
    for axis in rep.claim_axes:
        claim_id = rep.axis_id("measuring_range_digital_dps", axis)
        description = (f"measuring range, {axis.text()}, from simulated constant rates "
                       f"(DSP, DAC +-{e.dac_limit_v:g} V, {e.compute_delay_samples:g} sample "
                       "delay)")
        params = _mirrored(rep, axis)
        if params is None:
            claims.append(_not_run(claim_id, description, seed.value, "deg/s", seed.where,
                                   "rigid-body", rep.params))
            continue
        loop = Loop.build(params, seed_loop("inner", "rigid-body"), design=rep.design)
        claims.append(_simulated_range(claim_id, description, loop))
    return claims


def _simulated_range(claim_id: str, description: str, loop: Loop) -> Claim:
    """The range claim from simulated rates about x of ``loop``."""
    e, seed = loop.plant.electronics, SEED["range_dps"]
    status = loop_stability(loop, DigitalOptions(), DIGITAL)
    value, note = math.nan, ""
    if status.stable:
        try:
            value = measuring_range_dps(loop)
        except ConfigurationError as exc:
            note = str(exc)
        else:
            off = value / seed.value - 1.0
            note = (f"the DAC limit of +-{e.dac_limit_v:g} V at the controller output gives "
                    + ("the seed's range within 0.5 %" if abs(off) < 5e-3
                       else f"{100 * off:+.2g} % from the seed's range"))
    return make_claim(claim_id, description, seed.value, value, "deg/s", seed.where,
                      "rigid-body", note, [status])


@DIGITAL_CLAIMS.register
def _excitation(rep: Reproduction) -> list[Claim]:
    claims = []
    for axis in rep.claim_axes:
        claim_id = rep.axis_id("max_excitation_10hz_mv", axis)
        params = _mirrored(rep, axis)
        if params is None:
            claims.append(_not_run(claim_id, f"largest {axis.excite} amplitude at 10 Hz "
                                   "without DAC saturation", SEED["max_excitation_mv"].value,
                                   "mV", SEED["max_excitation_mv"].where, "both", rep.params))
            continue
        claims.append(_excitation_claim(
            params, lambda *options, p=params: Loop.build(p, seed_loop(*options),
                                                          design=rep.design),
            claim_id, axis))
    return claims


def _excitation_claim(params: GyroParams, build: Build,
                      claim_id: str = "max_excitation_10hz_mv",
                      axis: Axis | None = None) -> Claim:
    """The excitation-limit claim of axis x of ``params`` (``axis``: the axis of the
    reproduction's set it stands for, named in the description; default x)."""
    limit = max_excitation(build("inner"), np.array([10.0]))
    e, r = params.electronics, params.rotor
    kkc = build("inner").stiffness_gain[0]
    amplitude = float(limit.dac_limited_v[0])
    share = float(limit.stiffness_share[0])
    tilt = float(limit.tilt_at_limit_rad[0])
    path = limit.limiting_path[0]
    note = (f"set by the {path} path: the stiffness-compensation term k Kc pos carries "
            f"{100 * share:.0f} % of the DAC command (|k Kc pos| {limit.stiffness_path_v[0]:.3g},"
            f" |Gc D e| {limit.controller_path_v[0]:.3g} V per volt of excitation)")
    if kkc > 0:
        note += f"; DAC limit / (k Kc) = {1e3 * e.dac_limit_v / kkc:.0f} mV"
    note += f"; the rotor tilts {1e3 * tilt:.3g} mrad at that amplitude"
    if r.max_tilt_rad is None:
        note += " (no gap_m and radius_m given: contact not checked)"
    else:
        touches = tilt >= r.max_tilt_rad
        note += (f", {'beyond' if touches else 'within'} the gap/radius = "
                 f"{1e3 * r.max_tilt_rad:.3g} mrad: the rim "
                 f"{'touches the electrodes first' if touches else 'clears the electrodes'}")
    seed = SEED["max_excitation_mv"]
    ratio = 1e3 * amplitude / seed.value
    note += (f"; the seed's {seed.value:g} mV is {ratio:.3g} times smaller" if ratio > 1.0
             else f"; below the seed's {seed.value:g} mV ({ratio:.3g} of it)")
    excite = "excite_x" if axis is None else axis.excite
    return make_claim(
        claim_id, f"largest {excite} amplitude at 10 Hz without DAC "
        "saturation (steady state, inner loop, DSP)", seed.value, 1e3 * amplitude, "mV",
        seed.where, "both", note, [limit.stability])
