"""The seed's bench procedures as named presets, a turntable and a vibration table.

Swept-sine presets (seed §2.4 and §3, Figs. 5, 7, 10–12), each a loop configuration,
a source and the channels measured:

==============  ===============  =========  ===================================
preset          configuration    source     channel 2
==============  ===============  =========  ===================================
inner-verify    inner            excite_x   pos_y (coupling), pos_x
outer-verify    full             excite_x   drive_y, rate_out_y (and x)
closed-loop     stiffness (k)    excite_x   pos_x
stiffness       stiffness (k)    excite_x   drive_x, pos_x -> suspension stiffness
==============  ===============  =========  ===================================

The presets add a minimum settle time of 0.2 s to the analyzer's 5 cycles: above
about 25 Hz five cycles are shorter than the loop's slowest time constant (80 ms, the
lag) and the previous point's transient would bias the small coupling paths.

The suspension stiffness is computed from the two measured channels as the seed's
stiffness test does: Ka Gc = drive / (pos - excite) (the error signal is pos - excite),
so S = |Ks Kv drive/(pos - excite) - (1 - k) Kn| (DESIGN §2).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from mesg.bench.analyzer import SweepResult, SweepSettings, swept_sine
from mesg.blocks.controller import suspension_stiffness
from mesg.choices import PRESET_CONFIGURATIONS
from mesg.digital.inputs import Sine, SmoothStep, tone
from mesg.digital.model import DigitalOptions
from mesg.digital.simulate import MAX_STEPS, simulate, simulate_runs
from mesg.errors import ConfigurationError, NonFiniteResultError
from mesg.finite import real_array, real_number, require_finite, require_instance
from mesg.guard import LoopStability, loop_stability
from mesg.loop import Loop, LoopOptions
from mesg.response import check_frequency_axis

if TYPE_CHECKING:
    from mesg.dsp.compiled import CompiledDsp

PRESET_SETTLE_MIN_S = 0.2

#: Largest table rate and vibration amplitude, deg/s: 1e6 deg/s (about 2800 rev/s) is
#: beyond any rate table and far past the loop's range (a few hundred deg/s); larger
#: values only overflow the simulation.
MAX_TABLE_RATE_DPS = 1e6
#: Smallest vibration amplitude, deg/s: below it the outputs underflow toward the
#: denormal range and their ratio is no longer a coupling.
MIN_TABLE_AMPLITUDE_DPS = 1e-12
#: Smallest misalignment, dB (-300 dB: practically none; 10^(-300/20) = 1e-15 of the
#: table rate); the largest is 0 dB (the whole rate about the other axis).
MIN_MISALIGNMENT_DB = -300.0


def _check_bench(function: str, loop, options) -> None:
    """The argument types every bench procedure checks first."""
    require_instance(function, "loop", loop, Loop,
                     "a mesg.Loop (mesg.Loop.build(params, options))")
    if options is not None:
        require_instance(function, "options", options, DigitalOptions,
                         "a mesg.digital.DigitalOptions or None")


def _coupling_db(cross: complex, sensing: complex | float, f_hz: float, amplitude_dps: float,
                 what: str = "the coupling") -> float:
    """20 log10 |cross / sensing|, refused when the sensing output is 0 or a value is
    not finite (an underflow or overflow), rather than divided into inf or NaN."""
    num, den = abs(cross), abs(sensing)
    if not (math.isfinite(num) and math.isfinite(den) and den > 0 and num > 0):
        raise NonFiniteResultError(
            f"vibration_table at {f_hz:g} Hz, {amplitude_dps:g} deg/s: {what} is "
            f"|{num:g}| / |{den:g}|: not a finite ratio (the outputs overflowed or "
            "underflowed); bring the amplitude into a physical range")
    return 20 * math.log10(num / den)


@dataclass(frozen=True)
class Preset:
    """A named swept-sine procedure."""

    name: str
    configuration: str
    source: str
    outputs: tuple[str, ...]
    description: str


PRESETS = {
    "inner-verify": Preset("inner-verify", PRESET_CONFIGURATIONS["inner-verify"], "excite_x",
                           ("pos_y", "pos_x"),
                           "seed Figs. 5, 12: position coupling with D(s)"),
    "outer-verify": Preset("outer-verify", PRESET_CONFIGURATIONS["outer-verify"], "excite_x",
                           ("drive_y", "rate_out_y", "drive_x", "rate_out_x"),
                           "seed Figs. 7, 8: drive and rate output with O(s)"),
    "closed-loop": Preset("closed-loop", PRESET_CONFIGURATIONS["closed-loop"], "excite_x",
                          ("pos_x",),
                          "seed Fig. 10: closed loop for a stiffness-compensation ratio"),
    "stiffness": Preset("stiffness", PRESET_CONFIGURATIONS["stiffness"], "excite_x",
                        ("drive_x", "pos_x"),
                        "seed Fig. 11: suspension stiffness"),
}


def preset_options(options: LoopOptions, preset: Preset,
                   stiffness_comp: float | None = None) -> LoopOptions:
    """``options`` (formulation, decouplers) in the preset's configuration; k = 0 of a
    stiffness test measures the plain loop."""
    configuration = preset.configuration
    if stiffness_comp == 0 and configuration == "stiffness":
        configuration = "plain"
        stiffness_comp = None
    return LoopOptions(configuration, options.formulation, stiffness_comp, options.outer,
                       options.outer_damping, options.inner)


def preset_loop(loop: Loop, preset: Preset, stiffness_comp: float | None = None) -> Loop:
    """``loop`` (plant, nominal, design, formulation) in the preset's configuration."""
    return replace(loop, options=preset_options(loop.options, preset, stiffness_comp))


def run_preset(loop: Loop, name: str, settings: SweepSettings | None = None, *,
               stiffness_comp: float | None = None, options: DigitalOptions | None = None,
               rng: np.random.Generator | None = None,
               progress: Callable[[int, int], None] | None = None,
               controller: CompiledDsp | None = None
               ) -> tuple[Loop, SweepResult]:
    """Run a preset; returns the loop it measured and the sweep (whose ``stability`` is
    that of the measured loop's DSP, unstable or not: the caller decides what to refuse).

    ``controller``: the compiled C code of an export as the DSP (see
    :func:`mesg.bench.analyzer.swept_sine`); it must be the DSP of the preset's loop (an
    export of the inner loop for inner-verify, of the full loop for outer-verify)."""
    try:
        preset = PRESETS[name]
    except KeyError:
        raise ConfigurationError(f"test {name!r}: expected one of {', '.join(PRESETS)}") \
            from None
    measured = preset_loop(loop, preset, stiffness_comp)
    settings = settings or SweepSettings()
    if settings.settle_min_s < PRESET_SETTLE_MIN_S:
        settings = replace(settings, settle_min_s=PRESET_SETTLE_MIN_S)
    result = swept_sine(measured, preset.source, preset.outputs, settings, options=options,
                        rng=rng, progress=progress, controller=controller)
    return measured, result


def suspension_stiffness_from_sweep(loop: Loop, result: SweepResult) -> np.ndarray:
    """S(f) = |Ks Kv drive/(pos - excite) - (1 - k) Kn| from a ``stiffness`` sweep."""
    e = loop.plant.electronics
    drive = result.frf.path("excite_x", "drive_x")
    pos = result.frf.path("excite_x", "pos_x")
    with np.errstate(invalid="ignore"):  # the points after a lost rotor are NaN: stay NaN
        ka_gc = drive / (pos - 1.0)
    return suspension_stiffness(e.Ks[0] * e.Kv[0] * ka_gc, e.Kn[0], loop.options.k)


@dataclass(frozen=True)
class TurntableResult:
    """Constant-rate tests about x (sensed on y).

    Attributes
    ----------
    rates_dps : ndarray
    outputs_v : ndarray
        Steady drive_y at each rate.
    scale_factor_mv_per_dps : float
        Least-squares slope.
    nonlinearity_pct_fs : float
        Largest residual from the straight line, % of the full-scale output.
    asymmetry_pct : float
        Difference of the positive- and negative-rate slopes over their mean, %.
    range_dps : float
        Largest rate rebalanced without DAC saturation
        (:func:`mesg.digital.analyses.measuring_range_dps`).
    saturated : ndarray of bool
        Whether the DAC saturated at each rate.
    contact : ndarray of bool
        Whether the rotor's rim touched the electrodes at each rate (radius |theta| >=
        gap; all False without ``[rotor] gap_m`` and ``radius_m``). Like saturated rates,
        those are left out of the fit.
    stability : LoopStability or None
        The stability of the DSP loop run (:func:`mesg.guard.loop_stability`).
    """

    rates_dps: np.ndarray
    outputs_v: np.ndarray
    scale_factor_mv_per_dps: float
    nonlinearity_pct_fs: float
    asymmetry_pct: float
    range_dps: float
    saturated: np.ndarray
    contact: np.ndarray
    stability: LoopStability | None = None


def scale_factor_fit(rates_dps: np.ndarray, outputs_v: np.ndarray
                     ) -> tuple[float, float, float]:
    """Scale factor, nonlinearity and asymmetry of steady outputs at constant rates
    (IEEE Std 528/1431 definitions).

    Parameters
    ----------
    rates_dps : ndarray
        The rates, deg/s (at least 2 different).
    outputs_v : ndarray
        The steady outputs there, V.

    Returns
    -------
    slope_v_per_dps : float
        The least-squares line's slope.
    nonlinearity_pct_fs : float
        The largest deviation from that line, % of the largest |output| (full scale).
    asymmetry_pct : float
        (SF+ - SF-) / mean(SF+, SF-) in %, SF+ and SF- the slopes of the least-squares
        fit y = SF+ max(r, 0) + SF- min(r, 0) + bias (IEEE 528: the scale factor is the
        ratio of an output change to an input change, so a bias is no asymmetry); NaN
        without both signs or with fewer than 3 different rates (too few for the fit).

    Raises
    ------
    ConfigurationError
        Fewer than 2 different rates.
    NonFiniteResultError
        Every output is 0 V (no scale factor to measure).
    """
    rates = np.asarray(rates_dps, dtype=float)
    outputs = np.asarray(outputs_v, dtype=float)
    if np.unique(rates).size < 2:
        raise ConfigurationError(f"scale_factor_fit: rates_dps = {rates.tolist()}: a scale "
                                 "factor needs at least 2 different rates")
    slope, offset = np.polyfit(rates, outputs, 1)
    residual = outputs - (slope * rates + offset)
    full_scale = np.max(np.abs(outputs))
    if not full_scale > 0:
        raise NonFiniteResultError("turntable: the steady drive_y is 0 V at every rate: no "
                                   "scale factor to measure (the output underflowed)")
    asymmetry = math.nan
    # SF+, SF- and the bias need 3 different rates, of both signs
    if np.any(rates > 0) and np.any(rates < 0) and np.unique(rates).size >= 3:
        basis = np.column_stack([np.maximum(rates, 0.0), np.minimum(rates, 0.0),
                                 np.ones_like(rates)])
        (s_pos, s_neg, _), *_ = np.linalg.lstsq(basis, outputs, rcond=None)
        asymmetry = 100.0 * (s_pos - s_neg) / (0.5 * (s_pos + s_neg))
    return (float(slope), 100.0 * float(np.max(np.abs(residual))) / full_scale,
            float(asymmetry))


def check_turntable(loop: Loop, rates_dps, options: DigitalOptions | None, rise_s: float,
                    hold_s: float) -> tuple[np.ndarray, float, float]:
    """The turntable's loop and arguments checked (whichever axis it rates about): the
    rates as an array of at least 3 finite values, 2 different and not all 0, within
    :data:`MAX_TABLE_RATE_DPS`; ``rise_s`` and ``hold_s`` positive."""
    _check_bench("turntable", loop, options)
    rates = real_array("turntable", "rates_dps", rates_dps)
    if rates.ndim != 1 or rates.size < 3:
        raise ConfigurationError(f"turntable: rates_dps: {rates.size} rates: give at least "
                                 "3 (a 1-D list)")
    if np.unique(rates).size < 2 or not np.any(rates):
        raise ConfigurationError(f"turntable: rates_dps = {rates.tolist()}: a scale factor "
                                 "needs at least 2 different rates, not all 0 deg/s")
    if np.max(np.abs(rates)) > MAX_TABLE_RATE_DPS:
        raise ConfigurationError(f"turntable: rates_dps: {np.max(np.abs(rates)):g} deg/s: "
                                 f"expected |rate| <= {MAX_TABLE_RATE_DPS:g} deg/s")
    rise_s = real_number("turntable", "rise_s", rise_s, positive=True, unit="s")
    hold_s = real_number("turntable", "hold_s", hold_s, positive=True, unit="s")
    return rates, rise_s, hold_s


def turntable(loop: Loop, rates_dps: np.ndarray, *, options: DigitalOptions | None = None,
              rise_s: float = 0.5, hold_s: float = 0.3,
              rng: np.random.Generator | None = None) -> TurntableResult:
    """Constant rates about x, each reached smoothly and held; the steady drive_y is the
    mean over the last half of the hold."""
    from mesg.digital.analyses import measuring_range_dps

    rates, rise_s, hold_s = check_turntable(loop, rates_dps, options, rise_s, hold_s)
    status = loop_stability(loop, options or DigitalOptions())
    outputs, saturated, contact = [], [], []
    stimuli = [{"rate_x": SmoothStep(math.radians(rate), rise_s)} for rate in rates]
    # 64 rates at a time in one batch: memory bounded whatever the list, noise still
    # drawn rate after rate
    for first in range(0, len(stimuli), 64):
        for run in simulate_runs(loop, rise_s + hold_s, stimuli[first:first + 64],
                                 options=options, rng=rng):
            tail = run.time_s >= rise_s + hold_s / 2
            outputs.append(float(np.mean(run.signals["drive_y"][tail])))
            saturated.append(run.any_saturated or run.lost_at_s is not None)
            contact.append(run.contact)
    outputs = np.array(outputs)
    ok = ~np.array(saturated) & ~np.array(contact)
    if ok.sum() < 3 or np.unique(rates[ok]).size < 2:
        raise ConfigurationError("turntable: fewer than 3 rates (2 different) without DAC "
                                 "saturation or rotor contact")
    require_finite("turntable: the steady drive_y", outputs[ok], where=rates[ok],
                   unit="deg/s")
    slope, nonlinearity, asymmetry = scale_factor_fit(rates[ok], outputs[ok])
    result = TurntableResult(rates, outputs, 1e3 * slope, nonlinearity, asymmetry,
                             measuring_range_dps(loop, options, rng=rng),
                             np.array(saturated), contact=np.array(contact), stability=status)
    for name in ("scale_factor_mv_per_dps", "nonlinearity_pct_fs", "range_dps"):
        require_finite(f"turntable: {name}", getattr(result, name))
    return result


@dataclass(frozen=True)
class VibrationTableResult:
    """Sinusoidal rate about x with installation misalignment.

    Attributes
    ----------
    frequency_hz : ndarray
    amplitude_dps : float
    coupling_db : ndarray
        Measured cross-axis coupling |rate_out_x| / |rate_out_y| with the misalignment.
    loop_coupling_db : ndarray
        The loop's own coupling: same measurement without misalignment and without
        noise.
    misalignment_db : float
        The table's coupling, 20 log10 of the cross-rate fraction (seed §2.3: about -80).
    noise_db : ndarray
        The pick-off noise read as a coupling: the noise-only cross output at f over the
        sensing output, same window (-inf without noise). It falls as the amplitude
        rises.
    visible : ndarray of bool
        The loop's coupling is at least 6 dB above both the misalignment and the noise
        floors, and the DAC did not saturate: a change of the decoupling can be seen on
        this table at this amplitude (and the rotor did not touch the electrodes).
    saturated : ndarray of bool
    contact : ndarray of bool
        The rotor's rim touched the electrodes during the misaligned run at that
        frequency (radius |theta| >= gap; all False without ``[rotor] gap_m`` and
        ``radius_m``).
    stability : LoopStability or None
        The stability of the DSP loop run (:func:`mesg.guard.loop_stability`).
    """

    frequency_hz: np.ndarray
    amplitude_dps: float
    coupling_db: np.ndarray
    loop_coupling_db: np.ndarray
    misalignment_db: float
    noise_db: np.ndarray
    visible: np.ndarray
    saturated: np.ndarray
    contact: np.ndarray
    stability: LoopStability | None = None


def vibration_table(loop: Loop, frequency_hz: np.ndarray, amplitude_dps: float, *,
                    misalignment_db: float = -80.0, options: DigitalOptions | None = None,
                    rng: np.random.Generator | None = None, cycles: float = 10.0,
                    settle_s: float = 0.3) -> VibrationTableResult:
    """An angular vibration table driving rate_x = A sin(2 pi f t), mounted with a
    misalignment that adds a fraction 10^(misalignment_db/20) of it about y.

    The misaligned table's cross rate enters the same loop input a real cross rate
    would; the coupling read on the outputs is then the loop's own plus the table's.
    """
    _check_bench("vibration_table", loop, options)
    amplitude_dps = real_number("vibration_table", "amplitude_dps", amplitude_dps,
                                positive=True, maximum=MAX_TABLE_RATE_DPS, unit="deg/s")
    if amplitude_dps < MIN_TABLE_AMPLITUDE_DPS:
        raise ConfigurationError(f"vibration_table: amplitude_dps = {amplitude_dps!r} deg/s: "
                                 f"expected >= {MIN_TABLE_AMPLITUDE_DPS:g} deg/s")
    cycles = real_number("vibration_table", "cycles", cycles, minimum=1)
    settle_s = real_number("vibration_table", "settle_s", settle_s, minimum=0, unit="s")
    misalignment_db = real_number("vibration_table", "misalignment_db", misalignment_db,
                                  minimum=MIN_MISALIGNMENT_DB, maximum=0.0, unit="dB")
    f = check_frequency_axis(real_array("vibration_table", "frequency_hz",
                                        np.atleast_1d(frequency_hz)), "frequency_hz")
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    longest = MAX_STEPS * loop.plant.electronics.sample_period_s - settle_s
    if f[-1] >= nyquist:
        raise ConfigurationError(f"vibration_table: frequency {f[-1]:g} Hz: must lie below "
                                 f"the Nyquist frequency {nyquist:g} Hz of the DSP")
    if f[0] * longest < cycles:  # cycles / f would exceed one run's length
        raise ConfigurationError(f"vibration_table: frequency {f[0]:g} Hz: {cycles:g} cycles "
                                 f"take longer than the {longest:g} s a run allows; expected "
                                 f">= {cycles / longest:g} Hz")
    status = loop_stability(loop, options or DigitalOptions())
    epsilon = 10 ** (misalignment_db / 20)
    amplitude = math.radians(amplitude_dps)
    noisy = options is not None and options.noise_v_per_rthz > 0
    measured, own, saturated, noise, contact = [], [], [], [], []
    for f_hz in f:
        duration = settle_s + cycles / f_hz
        values = []
        sensing = math.nan
        for index, cross in enumerate((epsilon, 0.0)):
            stimuli = {"rate_x": Sine(amplitude, f_hz)}
            if cross:
                stimuli["rate_y"] = Sine(cross * amplitude, f_hz)
            # The loop's own coupling is read without noise; the table's with it.
            run_options = options if index == 0 or not noisy else \
                replace(options, noise_v_per_rthz=0.0)
            run = simulate(loop, duration, stimuli, options=run_options, rng=rng)
            tail = run.time_s >= settle_s
            t = run.time_s[tail]
            x = tone(t, run.signals["rate_out_x"][tail], f_hz, periods=int(cycles))
            y = tone(t, run.signals["rate_out_y"][tail], f_hz, periods=int(cycles))
            # a lost rotor (outputs NaN from there) has no coupling: NaN, flagged saturated
            values.append(math.nan if run.lost_at_s is not None else
                          _coupling_db(x, y, f_hz, amplitude_dps))
            sensing = abs(y)
            if index == 0:
                saturated.append(run.any_saturated or run.lost_at_s is not None)
                contact.append(run.contact)
        if noisy:
            quiet = simulate(loop, duration, {}, options=options, rng=rng)
            tail = quiet.time_s >= settle_s
            x = tone(quiet.time_s[tail], quiet.signals["rate_out_x"][tail], f_hz,
                     periods=int(cycles))
            noise.append(math.nan if quiet.lost_at_s is not None or not math.isfinite(sensing)
                         else _coupling_db(x, sensing, f_hz, amplitude_dps,
                                           "the noise floor"))
        else:
            noise.append(-math.inf)
        measured.append(values[0])
        own.append(values[1])
    own, noise, saturated = np.array(own), np.array(noise), np.array(saturated, dtype=bool)
    contact = np.array(contact, dtype=bool)
    held = ~saturated  # saturated includes a lost rotor, whose couplings are NaN
    for name, values in (("the measured coupling", measured), ("the loop's own coupling",
                                                               own)):
        require_finite(f"vibration_table at {amplitude_dps:g} deg/s: {name}, dB",
                       np.asarray(values)[held], where=f[held], unit="Hz")
    visible = (own >= np.maximum(misalignment_db, noise) + 6.0) & ~saturated & ~contact
    return VibrationTableResult(f, amplitude_dps, np.array(measured), own, misalignment_db,
                                noise, visible, saturated, contact=contact, stability=status)
