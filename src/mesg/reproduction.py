"""The seed paper's analysis, rebuilt: every number it states beside ours.

:func:`reproduce` runs the analyses behind the seed's figures and claims on one
parameter set (Table 1 by default) and returns a :class:`Reproduction`: the claims
(seed value, ours, where in the seed, which rotor model, why they differ, and the
stability of the loops each came from), the frequency responses behind each figure, the
stability of every configuration, the mismatch study and the DSP's decoupling floor.
Rendering (figures, report files) lives in :mod:`mesg.plots` and :mod:`mesg.report`;
this module only computes.

Results are keyed by the :class:`~mesg.loop.LoopOptions` of the loop they came from
(:func:`seed_loop` builds them, :meth:`Reproduction.response`,
:meth:`Reproduction.loop_status` and :meth:`Reproduction.stability_report` read them);
the seed's numbers come from :mod:`mesg.seed`. The claims are the registry
:data:`CLAIMS` (:class:`mesg.claims.ClaimRegistry`): one decorated function per claim or
family, in table order, each reading the results; the DSP's and the design
comparison's claims are included from :mod:`mesg.reproduction_digital` and
:mod:`mesg.reproduction_design`. To add a claim, write one function here (or there)::

    @CLAIMS.register
    def my_claim(rep: Reproduction) -> Claim:
        value = ...  # from rep.response(seed_loop("inner")), rep.params, ...
        return make_claim("my_claim", "what it is", SEED["..."].value, value, "dB",
                          "§2.4", "both", "why it differs", [rep.loop_status(...)])

Choices the seed leaves open, made here and stated in the claims' notes:

* The seed's D (Eq. 7) and O (Eq. 9) are used throughout (``inner="seed"``,
  ``outer="paper"``), whatever mesg's default decouplers are.
* "No decoupling" in the seed's Fig. 4 has accurate stiffness compensation (its
  §2.3; Eq. 4 has no Kn): our ``stiffness`` configuration, the ``kc_only`` claims.
  The ``plain`` claims are the loop without any compensation (k = 0). The coupling is
  the cross-axis-to-sensing ratio of the rate output,
  |rate_x -> rate_out_x| / |rate_x -> rate_out_y|.
* Fig. 10's C1/C2/C3 are k = 0, 1, 2 (:data:`STIFFNESS_CASES`; :func:`stiffness_case`
  is the one place where k = 0 means the ``plain`` loop): C1 is the uncompensated loop
  against which the stiffness increase is defined, C3 is over-compensated by the same
  amount.
* The mismatch study (:mod:`mesg.mismatch`) keeps Gc designed on the true set and
  mis-estimates one nominal parameter of Kc and D at a time, both signs.

Every note is built from the numbers of the parameter set actually used; a comparison
with the seed is stated as agreement only when the numbers agree, and a claim from an
unstable loop is flagged and carries no conclusion (:func:`mesg.claims.make_claim`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from mesg.blocks.controller import ControllerDesign, design_controller
from mesg.blocks.controller import suspension_stiffness as stiffness_of
from mesg.blocks.rotor import Formulation, rotor_statespace
from mesg.claims import NOT_EVIDENCE, Claim, ClaimRegistry, at_floor, make_claim
from mesg.digital.analyses import DecouplingFloor, MaxExcitation
from mesg.errors import NotFoundError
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
from mesg.reproduction_design import (
    DECOUPLERS,
    DESIGN_CLAIMS,
    DesignComparison,
    comparison_of,
    design_row,
)
from mesg.reproduction_digital import DIGITAL_CLAIMS, digital_results
from mesg.reproduction_loops import (
    CONFIGURATIONS,
    FIGURE_LOOPS,
    MODELS,
    STIFFNESS_CASES,
    STIFFNESS_RATIOS,
    StiffnessCase,
    loop_label,
    normalized,
    seed_loop,
    stiffness_case,
)
from mesg.response import (
    FrequencyResponse,
    db,
    position_attenuation_db,
    rate_coupling_db,
)
from mesg.seed import SEED, agrees, is_table1
from mesg.stability import StabilityReport, stability

__all__ = ["CLAIMS", "CONFIGURATIONS", "FIGURE_LOOPS", "FREQUENCY_HZ", "MISMATCH_PARAMETERS",
           "MISMATCH_RANGE", "MODELS", "NOT_EVIDENCE", "SEED_POSITION_ATTENUATION_DB",
           "STIFFNESS_CASES", "STIFFNESS_RATIOS", "Claim", "Hypothesis", "MismatchResult",
           "Reproduction", "StiffnessCase", "loop_label", "mismatch_attenuation",
           "open_loop_poles", "rate_coupling_db", "reproduce", "seed_loop",
           "stiffness_case", "suspension_stiffness"]

FREQUENCY_HZ = np.geomspace(0.1, 2000.0, 1200)
DESIGN_POINTS = 800  # return-difference curves of the design comparison, 1 Hz to Nyquist
@dataclass(frozen=True)
class Reproduction:
    """Everything :func:`reproduce` computed.

    ``responses`` and ``loops`` are keyed by the (normalised, :func:`seed_loop`)
    :class:`~mesg.loop.LoopOptions` of each loop: the frequency response on
    :data:`FREQUENCY_HZ` and the :class:`~mesg.guard.LoopStability`; ``stability``
    holds the :class:`~mesg.stability.StabilityReport` of each of :data:`FIGURE_LOOPS`.
    Read them with :meth:`response`, :meth:`loop_status` and :meth:`stability_report`.
    ``digital_labels`` names each DSP variant of ``digital_floor``; ``excitation`` is
    the largest excitation of the inner loop in the DSP on
    ``digital_floor.frequency_hz``; ``open_loop`` the free rotor's poles at speed with
    the torquer's negative spring (rad/s); ``design_comparison`` the seed's D beside
    mesg's damped default on the DSP loop.
    """

    params: GyroParams
    design: ControllerDesign
    claims: tuple[Claim, ...]
    responses: dict[LoopOptions, FrequencyResponse]
    stability: dict[LoopOptions, StabilityReport]
    loops: dict[LoopOptions, LoopStability]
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
        raise NotFoundError(f"claim {claim_id!r}: not a claim of the reproduction; ids: "
                            + ", ".join(c.id for c in self.claims))

    def response(self, options: LoopOptions) -> FrequencyResponse:
        """The closed-loop response of the loop ``options`` on :data:`FREQUENCY_HZ`."""
        return self.responses[_known(self.responses, options)]

    def loop_status(self, options: LoopOptions) -> LoopStability:
        """The stability of the loop ``options`` (continuous)."""
        return self.loops[_known(self.loops, options)]

    def stability_report(self, options: LoopOptions) -> StabilityReport:
        """The pole-by-pole stability report of one of :data:`FIGURE_LOOPS`."""
        return self.stability[_known(self.stability, options)]

    def loop(self, options: LoopOptions) -> Loop:
        """The loop ``options`` on these parameters with this design."""
        return Loop.build(self.params, options, design=self.design)

    @property
    def digital_verdicts(self) -> dict[str, str]:
        """The DSP inner loop's verdict per digital variant."""
        return {name: status["inner"].verdict
                for name, status in self.digital_floor.stability.items()
                if name != "continuous"}


def _known(table: dict, options: LoopOptions) -> LoopOptions:
    key = normalized(options)
    if key not in table:
        raise NotFoundError(f"{loop_label(options)}: not a loop of the reproduction (it has "
                            + ", ".join(loop_label(o) for o in table) + ")")
    return key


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


def reproduce(params: GyroParams, *, pool: Executor | None = None,
              progress: Callable[[str], None] | None = None) -> Reproduction:
    """Rebuild the seed's analysis on ``params``.

    Parameters
    ----------
    params : GyroParams
        Usually the embedded Table 1.
    pool : concurrent.futures.Executor, optional
        Worker processes (:func:`mesg.report.workers.worker_pool`): the design
        comparison's two rows (their box searches, the longest part) run in them while
        this process computes the rest; the result is the same.
    progress : callable, optional
        Called with one line as each stage ends, naming it and its time (a first run
        also compiles the numba kernels and the engine's C, seconds per stage).

    Returns
    -------
    Reproduction
    """
    import time

    say = progress or (lambda line: None)
    clock = [time.perf_counter()]

    def done(stage: str) -> None:
        now = time.perf_counter()
        say(f"{stage} ({now - clock[0]:.1f} s)")
        clock[0] = now

    design = design_controller(params)
    done(f"controller designed: crossover {design.crossover_hz:.4g} Hz")
    nyquist = params.electronics.sample_rate_hz / 2
    comparison_grid = np.geomspace(1.0, 0.999 * nyquist, DESIGN_POINTS)
    from mesg.report.workers import result_or_compute, submit_or_none

    pending = [submit_or_none(pool, design_row, params, design, inner, comparison_grid)
               for inner in DECOUPLERS]
    responses: dict[LoopOptions, FrequencyResponse] = {}
    reports: dict[LoopOptions, StabilityReport] = {}
    loops: dict[LoopOptions, LoopStability] = {}
    for options in FIGURE_LOOPS + tuple(case.options for case in STIFFNESS_CASES):
        if options in responses:
            continue  # C1, C2 are the plain and stiffness loops of the figures
        loop = Loop.build(params, options, design=design)
        responses[options] = closed_loop_frf(loop, FREQUENCY_HZ)
        loops[options] = loop_stability(loop)
        if options in FIGURE_LOOPS:
            reports[options] = stability(loop)
    done(f"responses and stability of {len(responses)} loops")
    mismatch = mismatch_study(params, design)
    done(f"mismatch study: {len(mismatch)} nominal parameters")
    floor, labels, excitation = digital_results(
        params, design, Loop.build(params, seed_loop("inner"), design=design))
    done(f"the {params.electronics.sample_rate_hz / 1e3:g} kHz DSP: {len(labels)} "
         "implementations, the excitation limit")
    comparison = comparison_of(
        [result_or_compute(future, design_row, params, design, inner, comparison_grid)
         for inner, future in zip(DECOUPLERS, pending, strict=True)], comparison_grid)
    done(f"design comparison: {' and '.join(DECOUPLERS)} D over the parameter box"
         + ("; run in worker processes beside the stages above, waited for"
            if pool is not None else ""))
    rep = Reproduction(params, design, (), responses, reports, loops, mismatch, floor,
                       labels, excitation, open_loop_poles(params), comparison)
    rep = dataclasses.replace(rep, claims=CLAIMS.evaluate(rep))
    done(f"{len(rep.claims)} claims")
    return rep


# ----------------------------------------------------------------------------------
# The claims, in table order
# ----------------------------------------------------------------------------------

CLAIMS = ClaimRegistry("reproduction")


def _agree(value: float, seed: float, tolerance: float) -> str:
    """'agrees' within ``tolerance`` relative, else the relative difference."""
    if agrees(value, seed, tolerance):
        return "agrees to Table 1's rounding"
    return (f"differs by {100 * (value / seed - 1.0):+.2g} % (these parameters are not "
            "Table 1's)")


def _at_speed(poles: np.ndarray) -> str:
    growing = poles[0]
    return (f"{growing.real:+.4g} ± j·2π·{abs(growing.imag) / (2 * math.pi):.4g} rad/s"
            if growing.imag else f"{growing.real:+.4g} rad/s")


@CLAIMS.register
def _momentum(rep: Reproduction) -> Claim:
    d, seed = derived(rep.params), SEED["H"]
    note = (f"Table 1 rounds Jz omega = {d.H:.4g} to 1.80e-9" if is_table1(rep.params)
            else _agree(d.H, seed.value, 0.005))
    return make_claim("H", "spin angular momentum H = Jz omega", seed.value, d.H, "N m s",
                      seed.where, "both", note)


@CLAIMS.register
def _lambda(rep: Reproduction) -> Claim:
    d, seed = derived(rep.params), SEED["lambda"]
    return make_claim("lambda", "orthogonal-damping elastic coefficient lambda = C omega "
                      "(x axis)", seed.value, d.lam[0], "N m/rad", seed.where, "both",
                      _agree(d.lam[0], seed.value, 0.005))


@CLAIMS.register
def _kc(rep: Reproduction) -> Claim:
    d, seed = derived(rep.params), SEED["Kc"]
    return make_claim("Kc", "stiffness-compensation coefficient Kn/(Ks Kv Ka)", seed.value,
                      d.Kc[0], "V/V", seed.where, "both", _agree(d.Kc[0], seed.value, 0.005)
                      + "; dimensionless (Table 1 writes V/rad)")


@CLAIMS.register
def _nutation(rep: Reproduction) -> Claim:
    d, seed = derived(rep.params), SEED["nutation_hz"]
    note = (f"the seed reads {seed.value:g} Hz off its figures"
            if agrees(d.nutation_hz, seed.value, 0.01)
            else _agree(d.nutation_hz, seed.value, 0.01))
    return make_claim("nutation_hz", "nutation frequency H/Je", seed.value, d.nutation_hz,
                      "Hz", seed.where, "both", note)


@CLAIMS.register
def _open_loop(rep: Reproduction) -> list[Claim]:
    d, r, e = derived(rep.params), rep.params.rotor, rep.params.electronics
    growing = rep.open_loop[0]
    h2, spring = r.H ** 2, 4.0 * r.Je[0] * e.Kn[0]
    spin = (f"spin does not stabilise it: H^2 = {h2:.3g} < 4 Je Kn = {spring:.3g}"
            if h2 < spring else f"H^2 = {h2:.3g} > 4 Je Kn = {spring:.3g}")
    at_speed = _at_speed(rep.open_loop)
    return [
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


@CLAIMS.register
def _scale_factor(rep: Reproduction) -> Claim:
    options, seed = seed_loop("stiffness", "rigid-body"), SEED["scale_factor_mv_per_dps"]
    sf = abs(rep.response(options).path("rate_x", "drive_y")[0])
    sf_mv = 1e3 * sf * math.pi / 180
    # rate_x -> drive_y is rebalanced by the y torquer: H / Kv_y
    h_over_kv = derived(rep.params).scale_factor_mv_per_dps[1]
    return make_claim(
        "scale_factor_mv_per_dps", "scale factor at the drive voltage, rigid body, "
        f"{FREQUENCY_HZ[0]:g} Hz", seed.value, sf_mv, "mV/(deg/s)", seed.where, "rigid-body",
        f"H/Kv = {h_over_kv:.2f} with H = Jz omega; the seed's {seed.value:g} is "
        f"{100 * abs(seed.value / h_over_kv - 1):.2g} % "
        f"{'lower' if seed.value < h_over_kv else 'higher'}", [rep.loop_status(options)])


@CLAIMS.register
def _range(rep: Reproduction) -> Claim:
    params, seed = rep.params, SEED["range_dps"]
    d, e = derived(params), params.electronics
    note = (f"rigid body only: the paper formulation's scale factor rises as lambda/s "
            f"below C/(2 pi Jz) = {d.precession_corner_hz[0]:.3g} Hz, so no constant rate "
            "is rebalanced there")
    if is_table1(params):
        rounded = e.Ka[0] * e.dac_limit_v * e.Kv[0] / SEED["H"].value / (math.pi / 180)
        note += (f"; Table 1's rounded H = 1.80e-9 gives {rounded:.2f}, Jz omega gives "
                 f"{d.range_dps[0]:.1f}")
    return make_claim(
        "range_dps", f"measuring range: rate that drives the DAC to "
        f"+-{e.dac_limit_v:g} V, Ka dac Kv/H", seed.value, d.range_dps[0], "deg/s",
        seed.where, "rigid-body", note, [rep.loop_status(seed_loop("stiffness", "rigid-body"))])


def _case(name: str) -> StiffnessCase:
    return next(case for case in STIFFNESS_CASES if case.name == name)


@CLAIMS.register
def _stiffness_increase(rep: Reproduction) -> Claim:
    design, seed = rep.design, SEED["stiffness_increase_pct"]
    ref = design.reference_hz
    if not design.designed:
        note = (f"from the parameter file's explicit Gc(s) at {ref:.4g} Hz, not designed for "
                "it; the seed's controller is not given")
    else:
        spec = rep.params.controller.stiffness_increase_pct
        met = math.isfinite(design.stiffness_increase_pct) and \
            abs(design.stiffness_increase_pct - spec) <= 0.01 * max(abs(spec), 1.0)
        note = ("a specification of mesg's controller design" if spec == seed.value else
                f"mesg's controller is designed for {spec:g} % (the seed's figure is "
                f"{seed.value:g} %)")
        note += (f", met at {ref:.4g} Hz" if met else f", missed at {ref:.4g} Hz")
        note += "; the seed's controller is not given"
    return make_claim(
        "stiffness_increase_pct", "suspension-stiffness increase, proper vs no compensation",
        seed.value, design.stiffness_increase_pct, "%", seed.where, "both", note,
        [rep.loop_status(_case("C1").options), rep.loop_status(_case("C2").options)])


@CLAIMS.register
def _flatness(rep: Reproduction) -> Claim:
    band = np.geomspace(10.0, 100.0, 401)
    options, seed = _case("C2").options, SEED["flatness_db"]
    flat = float(np.max(np.abs(db(closed_loop_frf(
        rep.loop(options), band, inputs=("excite_x",), outputs=("pos_x",)).path(
        "excite_x", "pos_x")))))
    return make_claim(
        "closed_loop_flatness_db", "C2 (proper) closed loop excite_x -> pos_x: largest "
        "deviation from 0 dB in 10-100 Hz", seed.value, flat, "dB", seed.where, "both",
        f"within {flat:.2g} dB of 0 dB" + (", flat as the seed says" if flat < 0.5
                                            else ": not flat, unlike the seed's C2"),
        [rep.loop_status(options)])


def resonance_peaks_db(rep: Reproduction) -> dict[str, float]:
    """The largest excite_x -> pos_x of each stiffness case on :data:`FREQUENCY_HZ`."""
    return {case.name: float(np.max(db(rep.response(case.options).path("excite_x",
                                                                      "pos_x"))))
            for case in STIFFNESS_CASES}


@CLAIMS.register
def _peaks(rep: Reproduction) -> list[Claim]:
    peaks = resonance_peaks_db(rep)
    smallest = min(peaks, key=peaks.get)
    claims = []
    for case in STIFFNESS_CASES:
        note = "the seed gives no number"
        if case.name == "C2":
            note = ("seed: proper compensation has the smallest peak; reproduced"
                    if smallest == "C2" else
                    f"not reproduced: {smallest} (k = {_case(smallest).k:g}) peaks "
                    "lower with our lag-lead; extra positive spring adds loop stiffness")
        claims.append(make_claim(
            f"resonance_peak_db_{case.name.lower()}", f"{case.name} (k = {case.k:g}) "
            "closed-loop resonance peak, excite_x -> pos_x", None, peaks[case.name], "dB",
            "§3.1, Fig. 10", "both", note, [rep.loop_status(case.options)]))
    return claims


def _value_at(loop: Loop, f_hz: float, metric: Callable[[FrequencyResponse], np.ndarray]
              ) -> float:
    return float(metric(closed_loop_frf(loop, np.array([f_hz])))[0])


# The coupling claims' rows: (configuration, claim label, seed value at 1 Hz).
_COUPLING_ROWS = (("plain", "plain", None),
                  ("stiffness", "kc_only", SEED["coupling_kc_only_abstract_db"].value),
                  ("inner", "inner", None),
                  ("full", "full", SEED["coupling_full_abstract_db"].value))
_PLAIN_K = LoopOptions("plain").k
_COUPLING_DESCRIBED = {
    "plain": f"no compensation at all (plain, k = {_PLAIN_K:g})",
    "kc_only": "no decoupling, stiffness compensation on (Kc only, the seed's Fig. 4 curve)",
    "inner": "inner decoupler D(s)",
    "full": "inner D(s) and the seed's O(s)"}


@CLAIMS.register
def _coupling(rep: Reproduction) -> list[Claim]:
    d = derived(rep.params)
    je_s_over_h = 20 * math.log10(rep.params.rotor.Je[0] * 2 * math.pi / d.H)
    values = {(label, model): _value_at(rep.loop(seed_loop(configuration, model)), 1.0,
                                        rate_coupling_db)
              for configuration, label, _ in _COUPLING_ROWS for model in MODELS}
    claims = []
    for configuration, label, seed in _COUPLING_ROWS:
        for model in MODELS:
            value = values[label, model]
            claims.append(make_claim(
                f"coupling_1hz_db_{label}_{model.replace('-', '_')}",
                f"rate coupling at 1 Hz, {_COUPLING_DESCRIBED[label]}", seed, value, "dB",
                "abstract, Fig. 4, Eq. 6, 10", model,
                _coupling_note(label, model, value, values, je_s_over_h,
                               why_not_exact(rep.params)),
                [rep.loop_status(seed_loop(configuration, model))]))
    rigid = seed_loop("full", "rigid-body", outer="rigid-body")
    value = _value_at(rep.loop(rigid), 1.0, rate_coupling_db)
    status = rep.loop_status(rigid)
    claims.append(make_claim(
        "coupling_1hz_db_full_rigid_body_rigid_outer", "rate coupling at 1 Hz, full loop with "
        "the rigid-body outer decoupler", None, value, "dB", "Fig. 4", "rigid-body",
        _floor_note(value, "exact decoupling", why_not_exact(rep.params))
        + f"; its O has undamped poles at the "
        f"nutation frequency: the loop is {status.verdict}", [status]))
    return claims


def why_not_exact(params: GyroParams) -> str:
    """What in ``params`` keeps the seed's exact decouplings (Eq. 10, 12) from holding to
    the floating-point floor: per-axis differences, the pick-off anti-alias filter (it
    lags the stiffness path, so Kc no longer cancels the negative spring), or neither
    (then rounding of the parameters themselves).

    Parameters
    ----------
    params : GyroParams

    Returns
    -------
    str
        A short phrase for the claims' notes.
    """
    reasons = []
    if not params.isotropic:
        reasons.append("an anisotropic set")
    if params.electronics.antialias_hz is not None:
        reasons.append(f"the {params.electronics.antialias_hz:g} Hz pick-off filter, which "
                       "lags the stiffness path so that Kc no longer cancels Kn")
    return " and ".join(reasons) if reasons else "rounding of this parameter set"


def _floor_note(value: float, exact: str, why: str) -> str:
    if at_floor(value):
        return f"{exact}: the floating-point floor"
    return f"{exact} for an isotropic rotor; {value:.0f} dB here ({why})"


def _coupling_note(label: str, model: str, value: float,
                   values: dict[tuple[str, str], float], je_s_over_h: float, why: str) -> str:
    abstract, conclusion = (SEED["coupling_kc_only_abstract_db"].value,
                            SEED["coupling_kc_only_conclusion_db"].value)
    if label == "plain":
        return ("without Kc the torquer's negative spring stays in the loop; the seed's "
                f"Fig. 4 has Kc on (Eq. 4 has no Kn): {values['kc_only', model]:.1f} dB, "
                "the kc_only claim")
    if label == "kc_only":
        return (f"the seed's abstract says {abstract:g} dB, its conclusion {conclusion:g} dB "
                "for the same curve; " + ("ours is Eq. 6's exact (1 + c G11)/(c G12)"
                                          if model == "paper" else
                                          "the rigid body's N(s) feeds the rate without the "
                                          "C, lambda terms of the paper form"))
    if label == "inner":
        text = "D alone does not decouple the rate outputs (seed §2.3)"
        if model == "rigid-body":
            text += (f"; ~ Je s/H = {je_s_over_h:.1f} dB at 1 Hz, +20 dB/decade"
                     if abs(value - je_s_over_h) < 1.0 else
                     f"; Je s/H would give {je_s_over_h:.1f} dB at 1 Hz, "
                     f"{value - je_s_over_h:+.1f} dB from it here")
        return text
    full_abstract, full_conclusion = (SEED["coupling_full_abstract_db"].value,
                                      SEED["coupling_full_conclusion_db"].value)
    if model == "paper":
        text = _floor_note(value, "exact in the paper formulation (Eq. 10)", why)
        if any(abs(value - s) < 1.0 for s in (full_abstract, full_conclusion)):
            return text + (f", at the seed's {full_abstract:g} dB (abstract) / "
                           f"{full_conclusion:g} dB (conclusion) from Simulink")
        return text + (f", not the seed's {full_abstract:g} dB (abstract) or "
                       f"{full_conclusion:g} dB (conclusion) from Simulink")
    removed = values["inner", model] - value
    return (f"the seed's O is exact only for the paper formulation; on the rigid body it "
            f"removes {removed:.2g} dB of the inner loop's coupling"
            + (", almost nothing, as the seed's experiment found" if abs(removed) < 3.0
               else ""))


def _exact_positions(attenuation_db: float, why: str) -> str:
    """The continuous model's position decoupling, as the notes state it."""
    if at_floor(attenuation_db):
        return ("ideal continuous model decouples positions to the floating-point floor "
                "(Eq. 12)")
    return (f"the continuous model with D from the true set leaves {attenuation_db:.1f} dB "
            f"(not the floating-point floor of Eq. 12: {why})")


def _mismatch_note(results: tuple[MismatchResult, ...], attenuation_db: float, why: str
                   ) -> str:
    low, high = MISMATCH_RANGE
    hypotheses = [h for r in results for h in r.hypotheses]
    parts = [f"{_exact_positions(attenuation_db, why)}; one nominal error at a time, "
             f"{100 * low:+.0f} % to {100 * high:+.0f} %, stable loops only (continuous and "
             "DSP):"]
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


@CLAIMS.register
def _position(rep: Reproduction) -> list[Claim]:
    without_d, with_d = seed_loop("stiffness"), seed_loop("inner")
    status = [rep.loop_status(without_d), rep.loop_status(with_d)]
    stable_10 = [h for r in rep.mismatch for h in r.hypotheses if h.stable]
    rows = ((1.0, SEED["position_attenuation_1hz_simulated_db"].value,
             "§2.4, Fig. 6 (simulated); "
             f"{SEED['position_attenuation_1hz_measured_db'].value:g} measured, Fig. 12"),
            (10.0, SEED["position_attenuation_10hz_measured_db"].value,
             "§3.2, Fig. 12 (measured)"))
    claims = []
    for f_hz, seed, where in rows:
        f = np.array([f_hz])
        att = float(position_attenuation_db(closed_loop_frf(rep.loop(without_d), f),
                                            closed_loop_frf(rep.loop(with_d), f))[0])
        why = why_not_exact(rep.params)
        note = (_mismatch_note(rep.mismatch, att, why) if f_hz == 1.0 else
                f"{_exact_positions(att, why)}; the measured {SEED_ATTENUATION_10HZ_DB} dB "
                "reflects imperfections: the stable single-parameter hypotheses give "
                + (", ".join(f"{h.attenuation_10hz_db:.1f} dB ({h.label})"
                             for h in stable_10) or "nothing to compare"))
        claims.append(make_claim(
            f"position_attenuation_{f_hz:g}hz_db", f"inner-loop position-coupling attenuation "
            f"at {f_hz:g} Hz, excite_x -> pos_y without vs with D", seed, att, "dB", where,
            "both", note, status))
    return claims


@CLAIMS.register
def _hypotheses(rep: Reproduction) -> list[Claim]:
    claims = []
    for h in (h for r in rep.mismatch for h in r.hypotheses):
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


@CLAIMS.register
def _outer_attenuation(rep: Reproduction) -> Claim:
    inner, full, seed = seed_loop("inner"), seed_loop("full"), SEED["outer_attenuation_10hz_db"]
    f10 = np.array([10.0])
    o1 = closed_loop_frf(rep.loop(inner), f10).path("excite_x", "drive_y")[0]
    o2 = closed_loop_frf(rep.loop(full), f10).path("excite_x", "rate_out_y")[0]
    outer = float(db(o1 / o2))
    return make_claim(
        "outer_attenuation_10hz_db", "outer-loop attenuation at 10 Hz, excite_x -> drive_y "
        "(O1) vs rate_out_y (O2)", seed.value, outer, "dB", seed.where, "both",
        ("O maps D's column (1, -b/a) to (0, -b/a): the y output of an x excitation is "
         f"unchanged, the x output vanishes; the seed's {seed.value:g} dB is not "
         "reproducible") if abs(outer) < 0.01 else
        f"{outer:.2f} dB against the seed's {seed.value:g} dB",
        [rep.loop_status(inner), rep.loop_status(full)])


CLAIMS.include(DIGITAL_CLAIMS)
CLAIMS.include(DESIGN_CLAIMS)
