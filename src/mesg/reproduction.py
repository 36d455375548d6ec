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

Which axis a claim is. mesg's convention (:class:`~mesg.reproduction_loops.Axis`):
axis x is a rate about x, rebalanced by the y torquer and read on rate_out_y (H/Kv_y,
Ka_y Kv_y), and the excitation excite_x, read directly on pos_x and across on pos_y.
On an isotropic set both axes have the same numbers: each claim keeps its seed id and is
computed on axis x. On an anisotropic set a claim that is a property of one axis becomes
one claim per axis (ids ending ``_x``, ``_y``: :func:`mesg.claims.axis_ids`), and a
claim of the whole loop stays one and says which of its loops sets it:

* Per tilt channel (a parameter of one axis; no axis is "worse"): ``lambda``
  (C_i omega), ``Kc`` (Kn_i/(Ks_i Kv_i Ka_i)), ``negative_stiffness_hz``
  (sqrt(Kn_i/Je_i)/2 pi), ``stiffness_increase_pct`` (axis i's own Ks Ka Kv and Kn
  with the one Gc, which mesg designs on the two axes' geometric mean).
* Per rate axis (a datasheet states both, and the seed's comparisons hold within one
  axis: the coupling removed by O, plain against Kc only): ``scale_factor_mv_per_dps``,
  ``range_dps`` and ``measuring_range_digital_dps`` (the other axis's torquer: axis x's
  range is Ka_y dac Kv_y/H), every ``coupling_1hz_db_*`` and
  ``digital_coupling_1hz_db_*`` (rate_x -> rate_out_x over rate_x -> rate_out_y for axis
  x; axis y the mirror).
* Per excitation axis (the path excite_i -> pos_i, or -> pos_j across): the flatness
  and resonance peaks (Fig. 10), the position attenuation (Figs. 6, 12), its mismatch
  hypotheses, the outer attenuation (Fig. 8), the DSP's position attenuation, the
  excitation limit, the design comparison's position coupling.
* One claim for both axes: ``H``; ``nutation_hz`` (one whirl mode, H/sqrt(Je_x Je_y));
  ``open_loop_growth_per_s`` and ``open_loop_whirl_hz`` (modes of the whole rotor; the
  undamped rotor's gyroscopic-stabilisation bound is H^2 > (sqrt(Je_x Kn_y) +
  sqrt(Je_y Kn_x))^2, 4 Je Kn when isotropic); the design comparison's margins (the
  worst of the x, y and whirl loops, named), box corners and pole damping (of the whole
  loop).

mesg's x-only analyses (the mismatch study, the DSP's decoupling floor, the excitation
limit, the simulated range) give axis y as axis x of
:func:`~mesg.reproduction_loops.swapped_axes` (:attr:`Reproduction.axis_y`); a skewed
pick-off has no such mirror: its axis-y claims of those analyses are nan and say so, and
it has no axis-y mismatch hypotheses.

The nutation's damping is quoted as what it is, the same number wherever the same
thing is meant (:func:`free_nutation_pole`, :class:`~mesg.reproduction_design.DesignRow`):
the free rotor's nutation pole, the root of det M(s) = 0 near iH/Je (damping ratio
-Re(s)/|s|; lambda = C omega included, it moves the real part from -C/Je to about
-C/Je + C/Jz); with the seed's D the continuous loop keeps exactly that pole as a hidden
mode; the 20 kHz DSP moves it (s = ln z / T); the damped D moves it further, tracked
from the seed's D by continuation (:func:`mesg.reproduction_design.nutation_modes`).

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
from mesg.claims import NOT_EVIDENCE, Claim, ClaimRegistry, at_floor, axis_ids, make_claim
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
    free_nutation_pole,
    mode_text,
)
from mesg.reproduction_digital import DIGITAL_CLAIMS, digital_results
from mesg.reproduction_loops import (
    AXES,
    AXIS,
    CONFIGURATIONS,
    FIGURE_LOOPS,
    MODELS,
    STIFFNESS_CASES,
    STIFFNESS_RATIOS,
    Axis,
    StiffnessCase,
    loop_label,
    normalized,
    seed_loop,
    stiffness_case,
    swapped_axes,
)
from mesg.response import (
    FrequencyResponse,
    db,
    rate_coupling_db,
)
from mesg.seed import SEED, agrees, is_table1
from mesg.stability import StabilityReport, stability

__all__ = ["AXES", "CLAIMS", "CONFIGURATIONS", "FIGURE_LOOPS", "FREQUENCY_HZ",
           "MISMATCH_PARAMETERS", "MISMATCH_RANGE", "MODELS", "NOT_EVIDENCE",
           "SEED_POSITION_ATTENUATION_DB", "STIFFNESS_CASES", "STIFFNESS_RATIOS", "Axis",
           "AxisAnalyses", "Claim", "Hypothesis", "MismatchResult", "Reproduction",
           "StiffnessCase", "axis_analyses", "free_nutation_pole", "gyroscopic_bound",
           "loop_label", "mismatch_attenuation", "open_loop_poles", "rate_coupling_db",
           "reproduce", "seed_loop", "stiffness_case", "suspension_stiffness"]

FREQUENCY_HZ = np.geomspace(0.1, 2000.0, 1200)
DESIGN_POINTS = 800  # return-difference curves of the design comparison, 1 Hz to Nyquist


@dataclass(frozen=True)
class AxisAnalyses:
    """mesg's x-only analyses for one measuring axis.

    For axis y they are run on :func:`~mesg.reproduction_loops.swapped_axes` (``params``
    is then the swapped set, whose axis x is this set's axis y).

    Attributes
    ----------
    params : GyroParams
        The set the analyses ran on.
    mismatch : tuple of MismatchResult
    digital_floor : DecouplingFloor
    digital_labels : dict
    """

    params: GyroParams
    mismatch: tuple[MismatchResult, ...]
    digital_floor: DecouplingFloor
    digital_labels: dict[str, str]


def axis_analyses(params: GyroParams, design: ControllerDesign) -> AxisAnalyses:
    """The mismatch study and the DSP's decoupling floor of ``params``'s axis x (with Gc
    from ``design``): axis y's when ``params`` is a swapped set."""
    floor, labels, _ = digital_results(
        params, design, Loop.build(params, seed_loop("inner"), design=design))
    return AxisAnalyses(params, mismatch_study(params, design), floor, labels)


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
    mesg's damped default on the DSP loop; ``axis_y`` the x-only analyses for axis y on
    an anisotropic set (None on an isotropic one, where axis x holds for both, and with a
    skewed pick-off, which has no swapped mirror). Per-axis claims are read with
    :meth:`axis_claim`.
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
    axis_y: AxisAnalyses | None = None

    def claim(self, claim_id: str) -> Claim:
        """The claim with id ``claim_id``."""
        for claim in self.claims:
            if claim.id == claim_id:
                return claim
        raise NotFoundError(f"claim {claim_id!r}: not a claim of the reproduction; ids: "
                            + ", ".join(c.id for c in self.claims))

    @property
    def claim_axes(self) -> tuple[Axis, ...]:
        """The axes a per-axis claim is made for: x alone on an isotropic set (it holds
        for both), x and y otherwise."""
        return tuple(AXIS[name] for name in axis_ids("", self.params.isotropic))

    def axis_id(self, claim_id: str, axis: Axis | str) -> str:
        """The id of the per-axis claim ``claim_id`` for ``axis`` on this set
        (:func:`mesg.claims.axis_ids`)."""
        name = axis.name if isinstance(axis, Axis) else axis
        ids = axis_ids(claim_id, self.params.isotropic)
        if name not in ids:
            name = "x"  # an isotropic set: axis x's claim holds for y
        return ids[name]

    def axis_claim(self, claim_id: str, axis: Axis | str = "x") -> Claim:
        """The per-axis claim ``claim_id`` (its isotropic id) of ``axis``."""
        return self.claim(self.axis_id(claim_id, axis))

    def analyses(self, axis: Axis) -> AxisAnalyses | None:
        """The x-only analyses for ``axis``; None for axis y when none could be run (a
        skewed pick-off)."""
        if axis.name == "x" or self.params.isotropic:
            return AxisAnalyses(self.params, self.mismatch, self.digital_floor,
                                self.digital_labels)
        return self.axis_y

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
                         frequency_hz: np.ndarray, axis: str = "x") -> np.ndarray:
    """|Ks Ka Kv Gc(jw) - (1 - k) Kn| of the tilt channel ``axis`` ("x" or "y": its own
    Ks, Ka, Kv, Kn), N m/rad (seed Fig. 11)."""
    e, i = params.electronics, AXIS[axis].index
    gc = design.controller(2j * np.pi * np.asarray(frequency_hz))
    return stiffness_of(e.Ks[i] * e.Ka[i] * e.Kv[i] * gc, e.Kn[i], k)


def open_loop_poles(params: GyroParams) -> np.ndarray:
    """Poles of the spinning rotor with the torquer's negative spring and no control,
    rad/s: eig(A + B_T Kn C) of the rigid-body rotor state space (the paper formulation
    has the same rotor modes, plus its case-angle integrator). Sorted by real part,
    largest first."""
    rotor = rotor_statespace(params, Formulation.RIGID_BODY)
    A = rotor.A + rotor.B[:, :2] @ np.diag(params.electronics.Kn) @ rotor.C
    poles = np.linalg.eigvals(A)
    return poles[np.lexsort((-poles.imag, -poles.real))]


def gyroscopic_bound(params: GyroParams) -> float:
    """(sqrt(Je_x Kn_y) + sqrt(Je_y Kn_x))^2, N^2 m^2 s^2: the undamped rotor (C = lambda
    = 0) with the torquer's negative springs Kn is held by its spin alone when H^2 exceeds
    it (4 Je Kn for an isotropic rotor): det(M(s) - diag(Kn)) = 0 is then a quadratic in
    s^2 with two negative real roots."""
    r, e = params.rotor, params.electronics
    return (math.sqrt(r.Je[0] * e.Kn[1]) + math.sqrt(r.Je[1] * e.Kn[0])) ** 2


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
    from mesg.report.workers import result_or_compute, submit_soon

    # Axis y of mesg's x-only analyses is axis x of the swapped set (module docstring).
    swapped = (swapped_axes(params) if not params.isotropic
               and params.electronics.pickoff_skew_rad == 0.0 else None)
    # axis y first: the longest piece (a mismatch study and the DSP's analyses)
    calls = [] if swapped is None else [(axis_analyses, swapped, design)]
    calls += [(design_row, params, design, inner, comparison_grid) for inner in DECOUPLERS]
    futures = submit_soon(pool, calls)
    pending_y = None if swapped is None else futures[0]
    pending = futures[-len(DECOUPLERS):]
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
    axis_y = None
    if swapped is not None:
        axis_y = result_or_compute(pending_y, axis_analyses, swapped, design)
        done("axis y: the mismatch study and the DSP on the axes-swapped set"
             + ("; run in a worker process" if pool is not None else ""))
    comparison = comparison_of(
        [result_or_compute(future, design_row, params, design, inner, comparison_grid)
         for inner, future in zip(DECOUPLERS, pending, strict=True)], comparison_grid)
    done(f"design comparison: {' and '.join(DECOUPLERS)} D over the parameter box"
         + ("; run in worker processes beside the stages above, waited for"
            if pool is not None else ""))
    rep = Reproduction(params, design, (), responses, reports, loops, mismatch, floor,
                       labels, excitation, open_loop_poles(params), comparison, axis_y)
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
def _lambda(rep: Reproduction) -> list[Claim]:
    d, seed = derived(rep.params), SEED["lambda"]
    return [make_claim(rep.axis_id("lambda", axis), "orthogonal-damping elastic coefficient "
                       f"lambda = C omega ({axis.name} axis)", seed.value, d.lam[axis.index],
                       "N m/rad", seed.where, "both",
                       _agree(d.lam[axis.index], seed.value, 0.005))
            for axis in rep.claim_axes]


@CLAIMS.register
def _kc(rep: Reproduction) -> list[Claim]:
    d, seed = derived(rep.params), SEED["Kc"]
    return [make_claim(rep.axis_id("Kc", axis), "stiffness-compensation coefficient "
                       f"Kn/(Ks Kv Ka) ({axis.name} channel)", seed.value, d.Kc[axis.index],
                       "V/V", seed.where, "both", _agree(d.Kc[axis.index], seed.value, 0.005)
                       + "; dimensionless (Table 1 writes V/rad)")
            for axis in rep.claim_axes]


@CLAIMS.register
def _nutation(rep: Reproduction) -> Claim:
    d, seed = derived(rep.params), SEED["nutation_hz"]
    note = (f"the seed reads {seed.value:g} Hz off its figures"
            if agrees(d.nutation_hz, seed.value, 0.01)
            else _agree(d.nutation_hz, seed.value, 0.01))
    note += (f"; the free rotor's nutation pole (det M(s) = 0, lambda included): "
             f"{mode_text(free_nutation_pole(rep.params))}")
    formula = ("H/Je" if rep.params.isotropic
               else "H/sqrt(Je_x Je_y), one whirl mode of both axes")
    return make_claim("nutation_hz", f"nutation frequency {formula}", seed.value,
                      d.nutation_hz, "Hz", seed.where, "both", note)


@CLAIMS.register
def _open_loop(rep: Reproduction) -> list[Claim]:
    d, r = derived(rep.params), rep.params.rotor
    growing = rep.open_loop[0]
    h2, bound = r.H ** 2, gyroscopic_bound(rep.params)
    name = "4 Je Kn" if rep.params.isotropic else "(sqrt(Je_x Kn_y) + sqrt(Je_y Kn_x))^2"
    spin = (f"spin does not stabilise it: H^2 = {h2:.3g} < {name} = {bound:.3g}"
            if h2 < bound else f"H^2 = {h2:.3g} > {name} = {bound:.3g}")
    at_speed = _at_speed(rep.open_loop)
    still = [make_claim(rep.axis_id("negative_stiffness_hz", axis), "the negative spring's "
                        f"unstable pole without spin, sqrt(Kn/Je) ({axis.name} axis)", None,
                        d.negative_stiffness_hz[axis.index], "Hz", "Eq. 2", "both",
                        f"not stated by the seed; at {r.spin_rpm:g} rpm the open-loop "
                        f"rotor's poles are {at_speed} (open_loop_growth_per_s)")
             for axis in rep.claim_axes]
    return still + [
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


def _named(rep: Reproduction, symbol: str, index: int) -> str:
    """``symbol`` as the notes write it: bare on an isotropic set, else with the axis of
    entry ``index`` (e.g. Kv_y)."""
    return symbol if rep.params.isotropic else f"{symbol}_{AXES[index]}"


@CLAIMS.register
def _scale_factor(rep: Reproduction) -> list[Claim]:
    options, seed = seed_loop("stiffness", "rigid-body"), SEED["scale_factor_mv_per_dps"]
    frf = rep.response(options)
    claims = []
    for axis in rep.claim_axes:
        sf_mv = 1e3 * abs(frf.path(axis.rate, axis.drive)[0]) * math.pi / 180
        # a rate about x is rebalanced by the y torquer: H / Kv_y
        h_over_kv = derived(rep.params).scale_factor_mv_per_dps[axis.torquer]
        kv = _named(rep, "Kv", axis.torquer)
        claims.append(make_claim(
            rep.axis_id("scale_factor_mv_per_dps", axis), "scale factor at the drive "
            f"voltage, rigid body, {FREQUENCY_HZ[0]:g} Hz, {axis.rate} -> {axis.drive}",
            seed.value, sf_mv, "mV/(deg/s)", seed.where, "rigid-body",
            f"H/{kv} = {h_over_kv:.2f} with H = Jz omega; the seed's {seed.value:g} is "
            f"{100 * abs(seed.value / h_over_kv - 1):.2g} % "
            f"{'lower' if seed.value < h_over_kv else 'higher'}",
            [rep.loop_status(options)]))
    return claims


@CLAIMS.register
def _range(rep: Reproduction) -> list[Claim]:
    params, seed = rep.params, SEED["range_dps"]
    d, e = derived(params), params.electronics
    claims = []
    for axis in rep.claim_axes:
        t = axis.torquer  # the torquer that rebalances this axis's rate
        note = (f"rigid body only: the paper formulation's scale factor rises as "
                f"{_named(rep, 'lambda', t)}/s below {_named(rep, 'C', t)}/(2 pi Jz) = "
                f"{d.precession_corner_hz[t]:.3g} Hz, so no constant rate is rebalanced "
                "there")
        if is_table1(params):
            rounded = e.Ka[t] * e.dac_limit_v * e.Kv[t] / SEED["H"].value / (math.pi / 180)
            note += (f"; Table 1's rounded H = 1.80e-9 gives {rounded:.2f}, Jz omega gives "
                     f"{d.range_dps[t]:.1f}")
        claims.append(make_claim(
            rep.axis_id("range_dps", axis), f"measuring range, {axis.text()}: the rate that "
            f"drives the DAC to +-{e.dac_limit_v:g} V, {_named(rep, 'Ka', t)} dac "
            f"{_named(rep, 'Kv', t)}/H", seed.value, d.range_dps[t], "deg/s", seed.where,
            "rigid-body", note, [rep.loop_status(seed_loop("stiffness", "rigid-body"))]))
    return claims


def _case(name: str) -> StiffnessCase:
    return next(case for case in STIFFNESS_CASES if case.name == name)


def axis_stiffness_increase_pct(design: ControllerDesign, params: GyroParams,
                                axis: str) -> float:
    """100 (S_1/S_0 - 1) at the design's reference frequency with the tilt channel
    ``axis``'s own Ks, Ka, Kv and Kn (:func:`suspension_stiffness`), %."""
    f = np.array([design.reference_hz])
    proper, none = (float(suspension_stiffness(design, params, k, f, axis)[0])
                    for k in (1.0, 0.0))
    return 100.0 * (proper / none - 1.0)


@CLAIMS.register
def _stiffness_increase(rep: Reproduction) -> list[Claim]:
    design, seed = rep.design, SEED["stiffness_increase_pct"]
    ref = design.reference_hz
    where = "" if rep.params.isotropic else " on the two axes' geometric mean"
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
        note += where + (f", met at {ref:.4g} Hz" if met else f", missed at {ref:.4g} Hz")
        note += "; the seed's controller is not given"
    claims = []
    for axis in rep.claim_axes:
        if rep.params.isotropic:  # the design's decoupled axis is either axis
            value, own = design.stiffness_increase_pct, ""
        else:
            value = axis_stiffness_increase_pct(design, rep.params, axis.name)
            own = (f"; axis {axis.name}'s own Ks Ka Kv and Kn give {value:.3g} % with that "
                   f"Gc (the design's axis: {design.stiffness_increase_pct:.3g} %)")
        claims.append(make_claim(
            rep.axis_id("stiffness_increase_pct", axis), "suspension-stiffness increase, "
            f"proper vs no compensation ({axis.name} channel)", seed.value, value, "%",
            seed.where, "both", note + own,
            [rep.loop_status(_case("C1").options), rep.loop_status(_case("C2").options)]))
    return claims


@CLAIMS.register
def _flatness(rep: Reproduction) -> list[Claim]:
    band = np.geomspace(10.0, 100.0, 401)
    options, seed = _case("C2").options, SEED["flatness_db"]
    claims = []
    for axis in rep.claim_axes:
        flat = float(np.max(np.abs(db(closed_loop_frf(
            rep.loop(options), band, inputs=(axis.excite,), outputs=(axis.pos,)).path(
            axis.excite, axis.pos)))))
        claims.append(make_claim(
            rep.axis_id("closed_loop_flatness_db", axis), f"C2 (proper) closed loop "
            f"{axis.excite} -> {axis.pos}: largest deviation from 0 dB in 10-100 Hz",
            seed.value, flat, "dB", seed.where, "both",
            f"within {flat:.2g} dB of 0 dB" + (", flat as the seed says" if flat < 0.5
                                                else ": not flat, unlike the seed's C2"),
            [rep.loop_status(options)]))
    return claims


def resonance_peaks_db(rep: Reproduction, axis: str = "x") -> dict[str, float]:
    """The largest excite -> pos of axis ``axis`` (excite_x -> pos_x for x) of each
    stiffness case on :data:`FREQUENCY_HZ`."""
    a = AXIS[axis]
    return {case.name: float(np.max(db(rep.response(case.options).path(a.excite, a.pos))))
            for case in STIFFNESS_CASES}


@CLAIMS.register
def _peaks(rep: Reproduction) -> list[Claim]:
    claims = []
    for axis in rep.claim_axes:
        peaks = resonance_peaks_db(rep, axis.name)
        smallest = min(peaks, key=peaks.get)
        for case in STIFFNESS_CASES:
            note = "the seed gives no number"
            if case.name == "C2":
                note = ("seed: proper compensation has the smallest peak; reproduced"
                        if smallest == "C2" else
                        f"not reproduced: {smallest} (k = {_case(smallest).k:g}) peaks "
                        "lower with our lag-lead; extra positive spring adds loop stiffness")
            claims.append(make_claim(
                rep.axis_id(f"resonance_peak_db_{case.name.lower()}", axis),
                f"{case.name} (k = {case.k:g}) closed-loop resonance peak, {axis.excite} -> "
                f"{axis.pos}", None, peaks[case.name], "dB", "§3.1, Fig. 10", "both", note,
                [rep.loop_status(case.options)]))
    return claims


def axis_rate_coupling_db(frf: FrequencyResponse, axis: Axis) -> np.ndarray:
    """Cross-axis-to-sensing ratio of the rate output for a rate about ``axis``, dB:
    rate_x -> rate_out_x over rate_x -> rate_out_y for x
    (:func:`mesg.response.rate_coupling_db`), its mirror for y."""
    return db(frf.path(axis.rate, axis.cross) / frf.path(axis.rate, axis.sensing))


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


def inner_coupling_reference_db(params: GyroParams, axis: Axis, f_hz: float = 1.0) -> float:
    """What the rigid body's inner loop leaves of axis ``axis``'s rate coupling, dB: with
    the positions held, the rate about x needs Je_x s Omega_x of torque on x and H Omega_x
    on y, i.e. drives in the ratio Je_x s Kv_y / (H Kv_x) (Je s/H when isotropic)."""
    r, kv = params.rotor, params.electronics.Kv
    return 20 * math.log10(r.Je[axis.index] * 2 * math.pi * f_hz * kv[axis.torquer]
                           / (r.H * kv[axis.index]))


@CLAIMS.register
def _coupling(rep: Reproduction) -> list[Claim]:
    at_1hz = {(configuration, model): closed_loop_frf(rep.loop(seed_loop(configuration, model)),
                                                      np.array([1.0]))
              for configuration, _, _ in _COUPLING_ROWS for model in MODELS}
    rigid = seed_loop("full", "rigid-body", outer="rigid-body")
    rigid_frf = closed_loop_frf(rep.loop(rigid), np.array([1.0]))
    status = rep.loop_status(rigid)
    why = why_not_exact(rep.params)
    claims = []
    for axis in rep.claim_axes:
        reference = (inner_coupling_reference_db(rep.params, axis),
                     "Je s/H" if rep.params.isotropic else
                     f"Je_{axis.name} s Kv_{axis.other}/(H Kv_{axis.name})")
        values = {(label, model): float(axis_rate_coupling_db(at_1hz[configuration, model],
                                                              axis)[0])
                  for configuration, label, _ in _COUPLING_ROWS for model in MODELS}
        for configuration, label, seed in _COUPLING_ROWS:
            for model in MODELS:
                value = values[label, model]
                claims.append(make_claim(
                    rep.axis_id(f"coupling_1hz_db_{label}_{model.replace('-', '_')}", axis),
                    f"rate coupling at 1 Hz, {axis.text()}, {_COUPLING_DESCRIBED[label]}",
                    seed, value, "dB", "abstract, Fig. 4, Eq. 6, 10", model,
                    _coupling_note(label, model, value, values, reference, why),
                    [rep.loop_status(seed_loop(configuration, model))]))
        value = float(axis_rate_coupling_db(rigid_frf, axis)[0])
        claims.append(make_claim(
            rep.axis_id("coupling_1hz_db_full_rigid_body_rigid_outer", axis), "rate coupling "
            f"at 1 Hz, {axis.text()}, full loop with the rigid-body outer decoupler", None,
            value, "dB", "Fig. 4", "rigid-body",
            _floor_note(value, "exact decoupling", why) + "; its O has undamped poles at the "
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
                   values: dict[tuple[str, str], float], reference: tuple[float, str],
                   why: str) -> str:
    """The note of one coupling claim; ``values`` are the same axis's other couplings,
    ``reference`` the rigid body's inner-loop coupling in closed form and its name."""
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
            closed, name = reference
            text += (f"; ~ {name} = {closed:.1f} dB at 1 Hz, +20 dB/decade"
                     if abs(value - closed) < 1.0 else
                     f"; {name} would give {closed:.1f} dB at 1 Hz, "
                     f"{value - closed:+.1f} dB from it here")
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


def _no_mirror(params: GyroParams) -> str:
    """Why axis y of mesg's x-only analyses was not run."""
    return (f"not run for axis y: mesg's analysis excites x only, and the pick-off skew "
            f"({params.electronics.pickoff_skew_rad:g} rad, on y) has no axes-swapped "
            "mirror")


def _position_attenuation_db(without_d: FrequencyResponse, with_d: FrequencyResponse,
                             axis: Axis) -> float:
    """How much D reduces axis ``axis``'s position coupling (excite_x -> pos_y for x), dB
    (:func:`mesg.response.position_attenuation_db` for x)."""
    return float(db(without_d.path(axis.excite, axis.pos_cross)
                    / with_d.path(axis.excite, axis.pos_cross))[0])


@CLAIMS.register
def _position(rep: Reproduction) -> list[Claim]:
    without_d, with_d = seed_loop("stiffness"), seed_loop("inner")
    status = [rep.loop_status(without_d), rep.loop_status(with_d)]
    rows = ((1.0, SEED["position_attenuation_1hz_simulated_db"].value,
             "§2.4, Fig. 6 (simulated); "
             f"{SEED['position_attenuation_1hz_measured_db'].value:g} measured, Fig. 12"),
            (10.0, SEED["position_attenuation_10hz_measured_db"].value,
             "§3.2, Fig. 12 (measured)"))
    responses = {f_hz: [closed_loop_frf(rep.loop(options), np.array([f_hz]))
                        for options in (without_d, with_d)] for f_hz, _, _ in rows}
    why = why_not_exact(rep.params)
    claims = []
    for axis in rep.claim_axes:
        analyses = rep.analyses(axis)
        stable_10 = ([] if analyses is None else
                     [h for r in analyses.mismatch for h in r.hypotheses if h.stable])
        for f_hz, seed, where in rows:
            att = _position_attenuation_db(*responses[f_hz], axis)
            if analyses is None:
                note = f"{_exact_positions(att, why)}; the mismatch study {_no_mirror(rep.params)}"
            elif f_hz == 1.0:
                note = _mismatch_note(analyses.mismatch, att, why)
            else:
                note = (f"{_exact_positions(att, why)}; the measured "
                        f"{SEED_ATTENUATION_10HZ_DB} dB reflects imperfections: the stable "
                        "single-parameter hypotheses give "
                        + (", ".join(f"{h.attenuation_10hz_db:.1f} dB ({h.label})"
                                     for h in stable_10) or "nothing to compare"))
            claims.append(make_claim(
                rep.axis_id(f"position_attenuation_{f_hz:g}hz_db", axis), "inner-loop "
                f"position-coupling attenuation at {f_hz:g} Hz, {axis.excite} -> "
                f"{axis.pos_cross} without vs with D", seed, att, "dB", where, "both", note,
                status))
    return claims


@CLAIMS.register
def _hypotheses(rep: Reproduction) -> list[Claim]:
    claims = []
    for axis in rep.claim_axes:
        analyses = rep.analyses(axis)
        if analyses is None:  # the attenuation claim's note says why
            continue
        for h in (h for r in analyses.mismatch for h in r.hypotheses):
            off = h.attenuation_10hz_db - SEED_ATTENUATION_10HZ_DB
            sign = "under" if h.relative_error < 0 else "over"
            claims.append(make_claim(
                rep.axis_id(f"mismatch_{h.parameter.lower()}_{sign}_{h.target}_10hz_db", axis),
                f"position-coupling attenuation at 10 Hz ({axis.excite} -> {axis.pos_cross}) "
                f"with the nominal {h.label}, the error that gives the seed's {h.target} "
                f"{SEED_POSITION_ATTENUATION_DB[h.target]} dB at 1 Hz",
                SEED_ATTENUATION_10HZ_DB, h.attenuation_10hz_db, "dB",
                "§3.2, Fig. 12; 1 Hz: Figs. 6, 12", "both",
                f"fits the measured {SEED_ATTENUATION_10HZ_DB} dB too ({off:+.1f} dB)"
                if h.fits_10hz else f"{off:+.1f} dB from the measured "
                f"{SEED_ATTENUATION_10HZ_DB} dB: does not fit both figures", h.stability))
    return claims


@CLAIMS.register
def _outer_attenuation(rep: Reproduction) -> list[Claim]:
    inner, full, seed = seed_loop("inner"), seed_loop("full"), SEED["outer_attenuation_10hz_db"]
    f10 = np.array([10.0])
    inner_frf, full_frf = (closed_loop_frf(rep.loop(options), f10) for options in (inner, full))
    claims = []
    for axis in rep.claim_axes:
        rate_out = f"rate_out_{axis.other}"
        o1 = inner_frf.path(axis.excite, axis.drive)[0]
        o2 = full_frf.path(axis.excite, rate_out)[0]
        outer = float(db(o1 / o2))
        claims.append(make_claim(
            rep.axis_id("outer_attenuation_10hz_db", axis), "outer-loop attenuation at 10 Hz, "
            f"{axis.excite} -> {axis.drive} (O1) vs {rate_out} (O2)", seed.value, outer, "dB",
            seed.where, "both",
            ("O maps D's column (1, -b/a) to (0, -b/a): the "
             f"{axis.other} output of {'an' if axis.name == 'x' else 'a'} {axis.name} "
             "excitation is unchanged, the "
             f"{axis.name} output vanishes; the seed's {seed.value:g} dB is not "
             "reproducible") if abs(outer) < 0.01 else
            f"{outer:.2f} dB against the seed's {seed.value:g} dB",
            [rep.loop_status(inner), rep.loop_status(full)]))
    return claims


CLAIMS.include(DIGITAL_CLAIMS)
CLAIMS.include(DESIGN_CLAIMS)
